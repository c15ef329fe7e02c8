"""Motion files (TOML) for ``hiatrack synth recording``; the language is
documented in ``docs/motions.md`` and :mod:`hiatrack.synth.motion`.

```toml
fps = 25.0
frames = 30
interpolation = "cubic"        # or "linear"

[[person]]
name = "A"                     # optional
on_floor = false               # optional: keep the lower ankle on the floor
keys = [
  {frame = 0, l_shoulder_elevation = 90.0, l_elbow_flexion = 90.0},
  {frame = 29, l_shoulder_abduction = 60.0},
]
```
``keys`` may also be written as ``[[person.keys]]`` tables. Unknown keys and
pose names are errors naming the file, the person and the key. Floats are
written with their shortest round-trip representation, so a motion reads
back bit for bit.
"""

from __future__ import annotations

from pathlib import Path

from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import write_text_atomic
from hiatrack.io.toml import format_value, load_toml, loads_toml

FORMAT = "hiatrack-motion"
FORMAT_VERSION = 1
_TOP_KEYS = {"format", "format_version", "name", "fps", "frames", "interpolation", "person"}
_PERSON_KEYS = {"name", "on_floor", "keys"}


def read_motion(path: str | Path):
    """Load a motion file; errors name the file (and person and key).

    Returns
    -------
    hiatrack.synth.motion.Motion
    """
    path = Path(path)
    return motion_from_dict(load_toml(path, "motion file"), str(path))


def loads_motion(text: str, source: str = "<motion>"):
    """Parse motion TOML text."""
    return motion_from_dict(loads_toml(text, source), source)


def motion_from_dict(doc: dict, source: str):
    """A :class:`~hiatrack.synth.motion.Motion` from the parsed TOML table."""
    from hiatrack.synth.motion import Motion, MotionKey, PersonMotion

    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise HiatrackError(f"{source}: unknown key(s) {', '.join(unknown)} (known: "
                            f"{', '.join(sorted(_TOP_KEYS))})")
    if doc.get("format", FORMAT) != FORMAT:
        raise HiatrackError(f"{source}: format must be {FORMAT!r}, got {doc['format']!r}")
    if doc.get("format_version", FORMAT_VERSION) != FORMAT_VERSION:
        raise HiatrackError(f"{source}: format_version {doc['format_version']!r} is not "
                            f"supported (this hiatrack reads {FORMAT_VERSION})")
    for key in ("fps", "frames"):
        if key not in doc:
            raise HiatrackError(f"{source}: missing key '{key}'")
    people_doc = doc.get("person")
    if not isinstance(people_doc, list) or not people_doc:
        raise HiatrackError(f"{source}: needs at least one [[person]] table")
    people = []
    for i, pdoc in enumerate(people_doc):
        if not isinstance(pdoc, dict):
            raise HiatrackError(f"{source}: person {i} must be a table")
        where = f"{source}: person {i}" + (f" ({pdoc['name']})" if "name" in pdoc else "")
        bad = sorted(set(pdoc) - _PERSON_KEYS)
        if bad:
            raise HiatrackError(f"{where}: unknown key(s) {', '.join(bad)} (known: "
                                f"{', '.join(sorted(_PERSON_KEYS))})")
        on_floor = pdoc.get("on_floor", False)
        if not isinstance(on_floor, bool):
            raise HiatrackError(f"{where}: on_floor must be true or false")
        keys_doc = pdoc.get("keys")
        if not isinstance(keys_doc, list) or not keys_doc:
            raise HiatrackError(f"{where}: needs a non-empty list 'keys'")
        keys = []
        for j, kdoc in enumerate(keys_doc):
            if not isinstance(kdoc, dict) or "frame" not in kdoc:
                raise HiatrackError(f"{where}, key {j}: must be a table with 'frame'")
            values = {k: v for k, v in kdoc.items() if k != "frame"}
            try:
                keys.append(MotionKey(kdoc["frame"], values))
            except HiatrackError as exc:
                raise HiatrackError(f"{where}, key {j}: {exc}") from None
        try:
            people.append(PersonMotion(tuple(keys), name=str(pdoc.get("name", "")),
                                       on_floor=on_floor))
        except HiatrackError as exc:
            raise HiatrackError(f"{source}: {exc}") from None
    try:
        return Motion(doc["fps"], doc["frames"], tuple(people),
                      doc.get("interpolation", "cubic"), str(doc.get("name", "")))
    except HiatrackError as exc:
        raise HiatrackError(f"{source}: {exc}") from None


def dumps_motion(motion) -> str:
    """The TOML text of a motion (one key per line)."""
    lines = [f"format = {format_value(FORMAT)}", f"format_version = {FORMAT_VERSION}"]
    if motion.name:
        lines.append(f"name = {format_value(motion.name)}")
    lines += [f"fps = {format_value(motion.fps)}", f"frames = {motion.n_frames}",
              f"interpolation = {format_value(motion.interpolation)}"]
    for person in motion.people:
        lines += ["", "[[person]]"]
        if person.name:
            lines.append(f"name = {format_value(person.name)}")
        lines.append(f"on_floor = {format_value(person.on_floor)}")
        lines.append("keys = [")
        for key in person.keys:
            items = [f"frame = {key.frame}"] + [f"{n} = {format_value(v)}"
                                                for n, v in key.values.items()]
            lines.append("  {" + ", ".join(items) + "},")
        lines.append("]")
    return "\n".join(lines) + "\n"


def write_motion(path: str | Path, motion) -> None:
    """Write a motion file atomically."""
    write_text_atomic(path, dumps_motion(motion))
