"""Provenance shared by every output file (FORMATS.md: ``format``,
``format_version``, ``hiatrack_version``, ``created``, ``command``)."""

from __future__ import annotations

import datetime as _dt
import shlex
import sys

from hiatrack import __version__


def provenance(fmt: str, version: int, command: str | None = None) -> dict:
    """The provenance fields of an output file."""
    return {
        "format": fmt,
        "format_version": int(version),
        "hiatrack_version": __version__,
        "created": _dt.datetime.now(_dt.timezone.utc).astimezone().isoformat(timespec="seconds"),
        "command": command if command is not None else current_command(),
    }


def current_command() -> str:
    """This process's command line, shell-quoted."""
    argv = list(sys.argv)
    if argv and argv[0].endswith(("__main__.py", "hiatrack")):
        argv[0] = "hiatrack"
    return " ".join(shlex.quote(a) for a in argv)
