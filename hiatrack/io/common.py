"""Provenance shared by every output file (FORMATS.md: ``format``,
``format_version``, ``hiatrack_version``, ``created``, ``command``)."""

from __future__ import annotations

import datetime as _dt
import os
import shlex
import sys

from hiatrack import __version__
from hiatrack.errors import HiatrackError


def provenance(fmt: str, version: int, command: str | None = None) -> dict:
    """The provenance fields of an output file.

    ``created`` is the current time, or the time given by the environment
    variable ``SOURCE_DATE_EPOCH`` (seconds since 1970, UTC) when it is set:
    the reproducible-builds convention, which ``make fixtures`` uses so that
    regenerated files are identical bit for bit.
    """
    return {
        "format": fmt,
        "format_version": int(version),
        "hiatrack_version": __version__,
        "created": created_timestamp(),
        "command": command if command is not None else current_command(),
    }


def created_timestamp() -> str:
    """ISO 8601 time stamp: now, or ``SOURCE_DATE_EPOCH`` (UTC) when set."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch:
        try:
            when = _dt.datetime.fromtimestamp(int(epoch), _dt.timezone.utc)
        except (ValueError, OverflowError, OSError):
            raise HiatrackError(f"SOURCE_DATE_EPOCH={epoch!r} is not a number of seconds") \
                from None
        return when.isoformat(timespec="seconds")
    return _dt.datetime.now(_dt.timezone.utc).astimezone().isoformat(timespec="seconds")


def current_command() -> str:
    """This process's command line, shell-quoted."""
    argv = list(sys.argv)
    if argv and argv[0].endswith(("__main__.py", "hiatrack")):
        argv[0] = "hiatrack"
    return " ".join(shlex.quote(a) for a in argv)


def open_h5(path, fmt: str, what: str):
    """Open a hiatrack HDF5 file for reading, checking its ``format``.

    Parameters
    ----------
    path : path
    fmt : str
        The expected root attribute ``format`` (e.g. ``"hiatrack-track"``).
    what : str
        What the file is, for messages (``"track"``, ``"template"``, ...).

    Returns
    -------
    h5py.File
        Open for reading (use it as a context manager).

    Raises
    ------
    HiatrackError
        Naming the file: missing, not HDF5, or another format.
    """
    from pathlib import Path

    import h5py

    path = Path(path)
    if not path.is_file():
        raise HiatrackError(f"{path}: {what} file not found")
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise HiatrackError(f"{path}: not an HDF5 file ({exc})") from None
    found = h5.attrs.get("format")
    if isinstance(found, bytes):
        found = found.decode()
    if found != fmt:
        h5.close()
        raise HiatrackError(f"{path}: format is {found!r}, expected {fmt!r}")
    return h5
