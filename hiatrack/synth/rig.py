"""Virtual camera rigs for synthetic recordings and captures.

The default rig is the dissertation's (§3.7, Figure 3.9): four cameras
FRONT, RIGHT, BACK and LEFT in the corners of a room, facing its centre,
fields of view of about 30 degrees, 640 × 480 pixels. World frame: the room,
origin at the centre of the floor, +Z up, mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.camera import Camera
from hiatrack.rig import CameraRig


@dataclass(frozen=True)
class RigSpec:
    """Parameters of :func:`corner_rig`.

    Attributes
    ----------
    names : tuple of str
        Camera names, counter-clockwise seen from above, starting at azimuth
        ``first_azimuth_deg``.
    room_mm : float
        Side of the square room, mm.
    inset_mm : float
        How far each camera sits inside its corner, along both walls, mm.
    height_mm : float
        Camera height above the floor, mm.
    target_mm : (3,) float
        Point every camera looks at, mm.
    hfov_deg : tuple of float
        Horizontal field of view per camera, degrees (the dissertation's
        lenses gave 29.6, 29.2, 29.2 and 32.8).
    size : (int, int)
        Image width and height, pixels.
    spacing_deg : float or None
        Azimuth step between neighbouring cameras; None: evenly around the
        room (360 / n), except for two cameras, which sit in neighbouring
        corners (90) so that the board can face both.
    """

    names: tuple[str, ...] = ("FRONT", "RIGHT", "BACK", "LEFT")
    room_mm: float = 6000.0
    inset_mm: float = 200.0
    height_mm: float = 2300.0
    target_mm: tuple[float, float, float] = (0.0, 0.0, 1000.0)
    hfov_deg: tuple[float, ...] = (31.0, 30.0, 30.5, 33.0)
    first_azimuth_deg: float = 225.0
    size: tuple[int, int] = (640, 480)
    spacing_deg: float | None = None


def corner_rig(spec: RigSpec = RigSpec(), *, rng: np.random.Generator | None = None,
               distortion: bool = True) -> CameraRig:
    """Cameras in the corners of a square room, facing its centre.

    Parameters
    ----------
    spec : RigSpec
    rng : numpy.random.Generator, optional
        Draws each camera's principal-point offset (a few pixels), small
        roll and lens distortion; without it the cameras are ideal and
        centred.
    distortion : bool
        Give the lenses OpenCV distortion (k1, k2, p1, p2, k3 = 0) of the
        size seen on real 30-degree lenses.

    Returns
    -------
    CameraRig
        World frame: the room (floor centre, +Z up).
    """
    w, h = spec.size
    cams = []
    half = spec.room_mm / 2 - spec.inset_mm
    n = len(spec.names)
    for i, name in enumerate(spec.names):
        step = spec.spacing_deg if spec.spacing_deg is not None else (
            90.0 if n == 2 else 360.0 / n)
        az = np.radians(spec.first_azimuth_deg + step * i)
        center = np.array([np.cos(az) * half * np.sqrt(2), np.sin(az) * half * np.sqrt(2),
                           spec.height_mm])
        hfov = spec.hfov_deg[i % len(spec.hfov_deg)]
        f = (w / 2) / np.tan(np.radians(hfov) / 2)
        cx, cy = (w - 1) / 2, (h - 1) / 2
        dist = np.zeros(5)
        roll = 0.0
        if rng is not None:
            cx += rng.uniform(-8, 8)
            cy += rng.uniform(-6, 6)
            roll = rng.uniform(-1.5, 1.5)
            if distortion:
                dist = np.array([rng.uniform(-0.25, -0.05), rng.uniform(0.0, 0.2),
                                 rng.uniform(-5e-4, 5e-4), rng.uniform(-5e-4, 5e-4), 0.0])
        K = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
        cam = Camera.look_at(name, K, dist, center, spec.target_mm, size=spec.size)
        if roll:
            c, s = np.cos(np.radians(roll)), np.sin(np.radians(roll))
            Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
            cam = cam.with_pose(Rz @ cam.R, Rz @ cam.t)
        cams.append(cam)
    return CameraRig(tuple(cams), world="room")
