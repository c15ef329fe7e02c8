"""``contour.json``: an initial contour for ``hiatrack snake`` (FORMATS.md,
"Contours (`snake`)").

```json
{"closed": true,
 "points": [[x, y], ...],
 "tangents": [[[tx_in, ty_in], [tx_out, ty_out]], ...]}
```

Points in pixels (``(x, y)``, origin at the centre of the top-left pixel).
``tangents`` is optional: one pair per point, the incoming ``τ_i^-`` and the
outgoing ``τ_i^+`` Hermite tangents of §4.2 (pixels per unit segment
parameter; a straight segment from ``p`` to ``q`` has both equal to
``q - p``). Without it the contour is smooth through the points
(Catmull-Rom tangents ``(p_{i+1} - p_{i-1}) / 2``). ``closed`` is required;
unknown keys are rejected (a typo must not be ignored).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hiatrack.contours.hermite import HermiteContour
from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import write_text_atomic

_KEYS = {"closed", "points", "tangents"}


def read_contour_json(path: str | Path) -> HermiteContour:
    """Load a ``contour.json``; errors name the file and the key.

    Raises
    ------
    HiatrackError
        Missing or unreadable file, invalid JSON, a missing, unknown or
        malformed key, too few points.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise HiatrackError(f"{path}: contour file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise HiatrackError(f"{path}: cannot read contour file ({exc})") from None
    return loads_contour_json(text, str(path))


def _number(value, source, where) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise HiatrackError(f"{source}: {where} must be a finite number, got {value!r}")
    return float(value)


def _pair(value, source, where) -> list:
    if not isinstance(value, list) or len(value) != 2:
        raise HiatrackError(f"{source}: {where} must be [x, y], got {value!r}")
    return [_number(v, source, where) for v in value]


def loads_contour_json(text: str, source: str = "<contour>") -> HermiteContour:
    """Parse contour JSON text.

    Parameters
    ----------
    text : str
    source : str
        Name used in error messages.

    Returns
    -------
    HermiteContour
    """
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise HiatrackError(f"{source}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise HiatrackError(f"{source}: expected a JSON object with 'closed' and 'points'")
    unknown = sorted(set(doc) - _KEYS)
    if unknown:
        raise HiatrackError(f"{source}: unknown key(s) {', '.join(unknown)} (expected closed, "
                            "points, tangents)")
    if "closed" not in doc:
        raise HiatrackError(f"{source}: missing key 'closed' (true or false)")
    closed = doc["closed"]
    if not isinstance(closed, bool):
        raise HiatrackError(f"{source}: 'closed' must be true or false, got {closed!r}")
    points = doc.get("points")
    if not isinstance(points, list):
        raise HiatrackError(f"{source}: missing key 'points' (a list of [x, y])")
    pts = [_pair(p, source, f"points[{i}]") for i, p in enumerate(points)]
    minimum = 3 if closed else 2
    if len(pts) < minimum:
        raise HiatrackError(f"{source}: a {'closed' if closed else 'open'} contour needs at "
                            f"least {minimum} points, got {len(pts)}")
    pts = np.array(pts)
    if "tangents" not in doc:
        return HermiteContour.from_points(pts, closed=closed)
    tangents = doc["tangents"]
    if not isinstance(tangents, list) or len(tangents) != len(pts):
        raise HiatrackError(f"{source}: 'tangents' must hold one [[tx_in, ty_in], [tx_out, "
                            f"ty_out]] per point ({len(pts)})")
    t_in, t_out = [], []
    for i, pair in enumerate(tangents):
        if not isinstance(pair, list) or len(pair) != 2:
            raise HiatrackError(f"{source}: tangents[{i}] must be [[tx_in, ty_in], "
                                f"[tx_out, ty_out]], got {pair!r}")
        t_in.append(_pair(pair[0], source, f"tangents[{i}][0]"))
        t_out.append(_pair(pair[1], source, f"tangents[{i}][1]"))
    return HermiteContour(pts, np.array(t_in), np.array(t_out), closed)


def dumps_contour_json(contour: HermiteContour, *, tangents: bool = True) -> str:
    """The JSON text of a contour (floats in shortest round-trip form, so it
    reads back bit for bit).

    Parameters
    ----------
    contour : HermiteContour
    tangents : bool
        Write the tangents (otherwise only points: a reader makes smooth
        Catmull-Rom tangents).
    """
    doc = {"closed": bool(contour.closed),
           "points": [[float(x), float(y)] for x, y in contour.points]}
    if tangents:
        doc["tangents"] = [[[float(a[0]), float(a[1])], [float(b[0]), float(b[1])]]
                           for a, b in zip(contour.tangents_in, contour.tangents_out)]
    return json.dumps(doc) + "\n"


def write_contour_json(path: str | Path, contour: HermiteContour, *,
                       tangents: bool = True) -> None:
    """Write a ``contour.json`` atomically."""
    write_text_atomic(path, dumps_contour_json(contour, tangents=tangents))
