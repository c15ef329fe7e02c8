"""Reading TOML with errors that name the file (and line)."""

from __future__ import annotations

import numbers
import re
import sys
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


def load_toml(path: str | Path, what: str = "file") -> dict:
    """Parse a TOML file; a missing file or a syntax error is a
    :class:`HiatrackError` naming ``path``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise HiatrackError(f"{path}: {what} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise HiatrackError(f"{path}: cannot read {what}: {exc}") from None
    return loads_toml(text, str(path))


def loads_toml(text: str, source: str) -> dict:
    """Parse TOML text; syntax errors name ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise HiatrackError(f"{source}: malformed TOML: {exc}") from None


def format_value(value) -> str:
    """A Python scalar or (nested) list as a TOML value; floats keep their
    shortest round-trip repr, so written numbers read back bit for bit."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        value = float(value)
        if value != value:
            return "nan"
        if value in (float("inf"), float("-inf")):
            return "inf" if value > 0 else "-inf"
        r = repr(value)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        # TOML forbids raw control characters (other than tab) in a basic string
        escaped = re.sub(r"[\x00-\x08\x0b-\x1f\x7f]", lambda m: f"\\u{ord(m.group()):04x}",
                         escaped)
        return f'"{escaped}"'
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def dumps_toml(data: dict) -> str:
    """A nested dict as TOML text: scalars and lists first, then tables
    (``[a.b]``) and arrays of tables (``[[a.stage]]``); dict values inside
    tables become sub-tables, lists of dicts arrays of tables."""
    lines: list[str] = []

    def emit(table: dict, prefix: str) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)
                   and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
        for k, v in scalars.items():
            lines.append(f"{k} = {format_value(v)}")
        for k, v in table.items():
            name = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict):
                if any(not isinstance(x, dict) for x in v.values()) or not v:
                    lines.extend(["", f"[{name}]"])
                emit(v, name)
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for item in v:
                    lines.extend(["", f"[[{name}]]"])
                    emit(item, name)

    emit(data, "")
    return "\n".join(lines).lstrip("\n") + "\n"
