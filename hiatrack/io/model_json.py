"""``model.json``: the body model of FORMATS.md ("Body model").

```json
{"format": "hiatrack-body-model", "format_version": 1, "units": "mm",
 "name": "...",
 "parts": {"head": {"a": 1.0, "a1": ..., "a2": ..., "a3": ..., "e1": ..., "e2": ...,
                    "t1": ..., "t2": ...}, "neck": ..., "torso": ..., "upper_arm": ...,
           "lower_arm": ..., "upper_leg": ..., "lower_leg": ...},
 "skeleton": {"neck": [x, y, z], "head": [...], "neck_center": [...], "shoulder": [...],
              "hip": [...], "upper_arm_length": ..., "lower_arm_length": ...,
              "upper_leg_length": ..., "lower_leg_length": ...}}
```
Every key of ``skeleton`` is documented, with a figure, in
``docs/body_model.md``. Reading rejects unknown keys in ``parts`` and
``skeleton`` (a typo must not silently fall back to a default); at the top
level, the provenance keys we write (``name``, ``hiatrack_version``,
``created``, ``command``) are accepted and others rejected. ``t1`` and ``t2``
default to 0 when absent. Floats are written with their shortest round-trip
representation, so a model reads back bit for bit.
"""

from __future__ import annotations

import json
from pathlib import Path

from hiatrack.body.model import BodyModel, Skeleton
from hiatrack.body.pose import SHAPE_NAMES
from hiatrack.body.superquadric import SuperQuadric
from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import write_text_atomic

FORMAT = "hiatrack-body-model"
FORMAT_VERSION = 1
_TOP_KEYS = {"format", "format_version", "units", "parts", "skeleton", "name",
             "hiatrack_version", "created", "command"}


def read_model(path: str | Path) -> BodyModel:
    """Load a ``model.json``; errors name the file and the key."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise HiatrackError(f"{path}: model file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise HiatrackError(f"{path}: cannot read model file ({exc})") from None
    return loads_model(text, str(path))


def loads_model(text: str, source: str = "<model>") -> BodyModel:
    """Parse model JSON text (e.g. the ``model`` attribute of a track file)."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise HiatrackError(f"{source}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise HiatrackError(f"{source}: expected a JSON object")
    if doc.get("format") != FORMAT:
        raise HiatrackError(f"{source}: format must be {FORMAT!r}, got {doc.get('format')!r}")
    version = doc.get("format_version")
    if type(version) is not int or version != FORMAT_VERSION:
        raise HiatrackError(f"{source}: format_version {version!r} is not supported "
                            f"(this hiatrack reads {FORMAT_VERSION})")
    if doc.get("units", "mm") != "mm":
        raise HiatrackError(f"{source}: units must be \"mm\", got {doc.get('units')!r}")
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise HiatrackError(f"{source}: unknown key(s) {', '.join(unknown)}")
    parts = doc.get("parts")
    if not isinstance(parts, dict):
        raise HiatrackError(f"{source}: 'parts' must be an object")
    missing = [s for s in SHAPE_NAMES if s not in parts]
    extra = sorted(set(parts) - set(SHAPE_NAMES))
    if missing or extra:
        raise HiatrackError(f"{source}: parts must be {', '.join(SHAPE_NAMES)}"
                            + (f"; missing {', '.join(missing)}" if missing else "")
                            + (f"; unknown {', '.join(extra)}" if extra else ""))
    shapes = {}
    for name in SHAPE_NAMES:
        values = parts[name]
        if not isinstance(values, dict):
            raise HiatrackError(f"{source}: parts.{name} must be an object")
        shapes[name] = SuperQuadric.from_dict(values, source=f"{source}: parts.{name}")
    skeleton = doc.get("skeleton")
    if not isinstance(skeleton, dict):
        raise HiatrackError(f"{source}: 'skeleton' must be an object")
    return BodyModel(shapes, Skeleton.from_dict(skeleton, source=f"{source}: skeleton"),
                     name=str(doc.get("name", "")))


def model_to_dict(model: BodyModel) -> dict:
    """The JSON object of a model (without provenance)."""
    doc = {"format": FORMAT, "format_version": FORMAT_VERSION, "units": "mm"}
    if model.name:
        doc["name"] = model.name
    doc["parts"] = {name: model.shapes[name].to_dict() for name in SHAPE_NAMES}
    doc["skeleton"] = model.skeleton.to_dict()
    return doc


def dumps_model(model: BodyModel) -> str:
    """Model JSON text: one part or skeleton key per line, stable order."""
    doc = model_to_dict(model)
    lines = ["{"]
    head = [f"  {json.dumps(k)}: {json.dumps(v)}," for k, v in doc.items()
            if k not in ("parts", "skeleton")]
    lines += head
    lines.append('  "parts": {')
    items = list(doc["parts"].items())
    for i, (name, values) in enumerate(items):
        comma = "," if i < len(items) - 1 else ""
        lines.append(f"    {json.dumps(name)}: {json.dumps(values)}{comma}")
    lines.append("  },")
    lines.append('  "skeleton": {')
    items = list(doc["skeleton"].items())
    for i, (name, value) in enumerate(items):
        comma = "," if i < len(items) - 1 else ""
        lines.append(f"    {json.dumps(name)}: {json.dumps(value)}{comma}")
    lines.append("  }")
    lines.append("}")
    return "\n".join(lines) + "\n"


def write_model(path: str | Path, model: BodyModel) -> None:
    """Write ``model.json`` atomically."""
    write_text_atomic(path, dumps_model(model))
