"""``calibration.toml``: one table per camera, Anipose / Pose2Sim layout.

Reading accepts what Anipose and Pose2Sim write: any table holding a
``matrix`` is a camera (in file order; ``[cam_0]``, ``[int_cam01_img]``, …),
``size`` as integers or floats, 4, 5, 8 or 12 distortion coefficients,
``rotation`` as a Rodrigues vector (or a 3×3 matrix), ``fisheye = false``.
``[metadata]`` is optional; its ``world`` is kept, other keys are ignored.

Writing follows FORMATS.md exactly, plus ``fisheye = false`` in each camera
table, which Pose2Sim expects and Anipose reads. Floats are written with their
shortest round-trip representation, so a file reads back bit for bit.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from hiatrack.camera import Camera
from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import write_text_atomic
from hiatrack.io.toml import format_value, load_toml, loads_toml
from hiatrack.rig import CameraRig

log = logging.getLogger(__name__)

_CAMERA_KEYS = {"name", "size", "matrix", "distortions", "rotation", "translation", "fisheye"}


def read_calibration(path: str | Path) -> CameraRig:
    """Load a ``calibration.toml`` (ours, Anipose's or Pose2Sim's).

    Raises
    ------
    HiatrackError
        Naming the file, the table and the key that is missing or malformed.
    """
    return _parse(load_toml(path, "calibration file"), str(path))


def loads_calibration(text: str, source: str = "<calibration>") -> CameraRig:
    """Parse calibration TOML text (e.g. the ``calibration`` attribute of a
    track file); errors name ``source``."""
    return _parse(loads_toml(text, source), source)


def _parse(doc: dict, source: str) -> CameraRig:
    cameras = []
    for table, body in doc.items():
        if table == "metadata" or not isinstance(body, dict):
            continue
        if not set(body) & {"matrix", "rotation", "translation", "distortions"}:
            continue  # not a camera table (e.g. another program's settings)
        cameras.append(_parse_camera(body, f"{source}: [{table}]", default_name=table))
    if not cameras:
        raise HiatrackError(f"{source}: no camera tables (a camera table holds 'matrix')")
    meta = doc.get("metadata", {})
    if not isinstance(meta, dict):
        raise HiatrackError(f"{source}: 'metadata' must be a table")
    units = meta.get("units", "mm")
    if units != "mm":
        raise HiatrackError(f"{source}: [metadata] units = {units!r}; hiatrack needs 'mm'")
    world = meta.get("world", "")
    if not isinstance(world, str):
        raise HiatrackError(f"{source}: [metadata] world must be a string")
    if "units" not in meta and cameras:
        spread = max(float(np.linalg.norm(c.center)) for c in cameras)
        if spread < 100.0:
            log.warning("%s: no [metadata] units and camera centres within %.3g of the origin: "
                        "this looks like metres (Pose2Sim); hiatrack reads millimetres", source,
                        spread)
    try:
        return CameraRig(tuple(cameras), world=world)
    except HiatrackError as exc:
        raise HiatrackError(f"{source}: {exc}") from None


def _parse_camera(body: dict, where: str, default_name: str) -> Camera:
    unknown = sorted(set(body) - _CAMERA_KEYS)
    if unknown:
        log.warning("%s: ignoring unknown key(s) %s", where, ", ".join(unknown))
    if body.get("fisheye", False):
        raise HiatrackError(f"{where}: fisheye = true; the fisheye model is not supported")

    def get(key, shape):
        if key not in body:
            raise HiatrackError(f"{where}: missing key '{key}'")
        try:
            arr = np.array(body[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise HiatrackError(f"{where}: key '{key}' must hold numbers") from None
        if shape is not None and arr.shape != shape:
            raise HiatrackError(f"{where}: key '{key}' must have shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise HiatrackError(f"{where}: key '{key}' holds a non-finite number")
        return arr

    name = body.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise HiatrackError(f"{where}: key 'name' must be a non-empty string")
    size = get("size", (2,))
    if np.any(size != np.round(size)) or np.any(size <= 0):
        raise HiatrackError(f"{where}: key 'size' must be two positive whole numbers")
    K = get("matrix", (3, 3))
    dist = get("distortions", None).ravel() if "distortions" in body else np.zeros(0)
    rot = get("rotation", None)
    if rot.shape not in ((3,), (3, 3)):
        raise HiatrackError(f"{where}: key 'rotation' must be a Rodrigues vector [rx, ry, rz]")
    t = get("translation", (3,))
    wh = (int(size[0]), int(size[1]))
    try:
        if rot.shape == (3,):
            return Camera.from_rvec(name, K, dist, rot, t, size=wh)
        return Camera(name=name, K=K, dist=dist, R=rot, t=t, size=wh)
    except HiatrackError as exc:
        raise HiatrackError(f"{where}: {exc}") from None


def dumps_calibration(rig: CameraRig) -> str:
    """The TOML text of ``rig`` in FORMATS.md's layout."""
    lines = []
    for i, cam in enumerate(rig.cameras):
        lines += [
            f"[cam_{i}]",
            f"name = {format_value(cam.name)}",
            f"size = {format_value([int(cam.size[0]), int(cam.size[1])])}",
            f"matrix = {format_value(cam.K.tolist())}",
            f"distortions = {format_value(_dist_out(cam.dist))}",
            f"rotation = {format_value(cam.rvec.tolist())}",
            f"translation = {format_value(cam.t.tolist())}",
            "fisheye = false",
            "",
        ]
    lines += ["[metadata]", 'units = "mm"', f"world = {format_value(rig.world)}", ""]
    return "\n".join(lines)


def _dist_out(dist) -> list:
    """Distortion as written: at least the 5 coefficients readers expect."""
    d = [float(v) for v in dist]
    return d + [0.0] * (5 - len(d)) if len(d) < 5 else d


def write_calibration(path: str | Path, rig: CameraRig) -> None:
    """Write ``rig`` to ``path`` atomically."""
    write_text_atomic(path, dumps_calibration(rig))
