"""3-D part axes, the body frame and the skeleton from two views (§3.3).

"First, the two longitudinal 2-D axes of a projected body part are used to
recover the 3-D major axis of the body part by triangulation" (§3.3). Each
2-D axis back-projects to a plane through its camera centre; two planes meet
in the 3-D axis (:func:`hiatrack.imaging.axis.triangulate_axis`). The ends
of the 3-D segment are where the rays through the 2-D end points meet that
line, averaged over the views with weights ``sin² γ`` (``γ`` the angle
between the ray and the line: an error along the 2-D axis moves the 3-D end
by ``1 / sin γ`` times as much).

A limb seen in one view only (the far-side limbs are hidden behind the body
in the side view) is placed by the front view's plane and the symmetry of
the stance: its 3-D axis lies in the plane through the mirror image of the
other side's axis that contains the body's lateral direction (same forward
offset and forward lean as the mirrored limb; the lateral angle is measured).

The **body frame** (the torso frame of ``docs/body_model.md``): z along the
torso's 3-D axis (up), x the horizontal direction towards the front camera
(the subject faces it, FORMATS.md), y = z × x (the subject's left).

Joints are reconciled where parts meet: an elbow or knee is the mean of the
upper part's lower end and the lower part's upper end; a shoulder or hip the
upper part's upper end; a wrist or ankle the lower part's lower end. The
skeleton is symmetric (``Skeleton.shoulder`` and ``hip`` are the left ones,
mirrored): left and right measurements are averaged in the body frame.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: Mirror through the body's sagittal plane (body frame y -> -y).
MIRROR = np.diag([1.0, -1.0, 1.0])

#: Limb chains: (side, upper part, lower part, top joint, middle, end, arm?)
LIMB_CHAINS = (
    ("l", "l_upper_arm", "l_lower_arm", "l_shoulder", "l_elbow", "l_wrist", True),
    ("r", "r_upper_arm", "r_lower_arm", "r_shoulder", "r_elbow", "r_wrist", True),
    ("l", "l_upper_leg", "l_lower_leg", "l_hip", "l_knee", "l_ankle", False),
    ("r", "r_upper_leg", "r_lower_leg", "r_hip", "r_knee", "r_ankle", False),
)


@dataclasses.dataclass(frozen=True, eq=False)
class Line3D:
    """A part's 3-D major axis segment.

    Attributes
    ----------
    point : (3,) float64, mm, world
        A point of the line (the middle of the segment).
    direction : (3,) float64, unit, world, pointing up (``z > 0``)
    endpoints : (2, 3) float64, mm, world
        Lower and upper end.
    views : tuple of str
        The views that measured it (one for a symmetric placement).
    """

    point: np.ndarray
    direction: np.ndarray
    endpoints: np.ndarray
    views: tuple

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.endpoints[1] - self.endpoints[0]))


def ray_line_parameter(origin, ray, point, direction):
    """Parameter ``s`` of the point ``point + s direction`` nearest to the
    ray ``origin + t ray`` (unit vectors), and the weight ``sin² γ``."""
    b = float(ray @ direction)
    den = 1.0 - b * b
    if den < 1e-9:
        return 0.0, 0.0
    w = point - origin
    return (b * float(ray @ w) - float(direction @ w)) / den, den


def _ends_on_line(point, direction, cams_segments):
    """Weighted ends (2, 3) of the line from each view's end-point rays."""
    lows, highs, weights = [], [], []
    for cam, seg in cams_segments:
        origins, rays = cam.rays(np.asarray(seg, dtype=np.float64))
        s = [ray_line_parameter(origins[i], rays[i], point, direction) for i in range(2)]
        lows.append(min(s[0][0], s[1][0]))
        highs.append(max(s[0][0], s[1][0]))
        weights.append(min(s[0][1], s[1][1]))
    w = np.asarray(weights)
    if w.sum() <= 0:
        w = np.ones_like(w)
    s0, s1 = float(np.average(lows, weights=w)), float(np.average(highs, weights=w))
    return point + np.outer([s0, s1], direction)


def _make_line(point, direction, ends, views):
    direction = direction / np.linalg.norm(direction)
    if direction[2] < 0:
        direction = -direction
        ends = ends[::-1]
    ends = np.asarray(ends)
    if (ends[1] - ends[0]) @ direction < 0:
        ends = ends[::-1]
    return Line3D(0.5 * (ends[0] + ends[1]), direction, ends, tuple(views))


def triangulate_part(cam_a, seg_a, cam_b, seg_b, views):
    """The 3-D axis of a part seen in two views; None if degenerate.

    Parameters
    ----------
    cam_a, cam_b : Camera
    seg_a, seg_b : (2, 2) float, pixels
        2-D axis end points.
    views : (str, str)

    Returns
    -------
    Line3D or None
    """
    from hiatrack.imaging.axis import triangulate_axis

    axis = triangulate_axis(cam_a, seg_a, cam_b, seg_b, min_angle_deg=5.0)
    if not axis.ok:
        return None
    ends = _ends_on_line(axis.point, axis.direction, ((cam_a, seg_a), (cam_b, seg_b)))
    return _make_line(axis.point, axis.direction, ends, views)


def line_in_plane(cam, seg, plane_point, plane_normal, view):
    """The 3-D axis of a part seen in one view, constrained to a plane.

    The back-projected plane of the 2-D axis ``seg`` is intersected with
    the plane ``(plane_point, plane_normal)``; the ends are where the end
    rays meet the line. None when the planes are (nearly) parallel.
    """
    origins, rays = cam.rays(np.asarray(seg, dtype=np.float64))
    n_v = np.cross(rays[0], rays[1])
    n_v /= np.linalg.norm(n_v)
    n_q = plane_normal / np.linalg.norm(plane_normal)
    u = np.cross(n_v, n_q)
    if np.linalg.norm(u) < 1e-3:
        return None
    u /= np.linalg.norm(u)
    A = np.stack([n_v, n_q, u])
    base = np.linalg.solve(A, [n_v @ origins[0], n_q @ plane_point, u @ plane_point])
    ends = _ends_on_line(base, u, ((cam, seg),))
    return _make_line(base, u, ends, (view,))


@dataclasses.dataclass(frozen=True, eq=False)
class BodyFrame:
    """The torso frame at acquisition: ``R`` (3, 3) body -> world (columns
    x forward, y left, z up) and ``origin`` (3,) mm, a point of the torso
    axis."""

    R: np.ndarray
    origin: np.ndarray

    def to_body(self, points_world):
        return (np.asarray(points_world, dtype=np.float64) - self.origin) @ self.R

    def to_world(self, points_body):
        return np.asarray(points_body, dtype=np.float64) @ self.R.T + self.origin


def body_frame(torso: Line3D, front_camera) -> BodyFrame:
    """Body frame from the torso's 3-D axis and the front camera: z up the
    axis, x towards the front camera (horizontal in the body), y = z × x."""
    z = torso.direction / np.linalg.norm(torso.direction)
    to_cam = front_camera.center - torso.point
    x = to_cam - (to_cam @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return BodyFrame(np.stack([x, y, z], axis=1), torso.point.copy())


def mirrored_plane(line: Line3D, frame: BodyFrame):
    """The plane through the mirror image of ``line`` (body sagittal plane)
    containing the body's lateral direction: ``(point, normal)``, world."""
    p = frame.to_world(frame.to_body(line.point) @ MIRROR)
    d = frame.R @ (MIRROR @ (frame.R.T @ line.direction))
    normal = np.cross(d, frame.R[:, 1])
    return p, normal


def limb_angles(d_upper_body, d_lower_body, *, right: bool, arm: bool):
    """Pose angles (degrees) of a limb from its unit *downward* directions
    in the body frame: ``(elevation, abduction, twist=0, flexion)``.

    Inverts :func:`hiatrack.body.model.limb_rotation` (twist 0) and
    :func:`~hiatrack.body.model.hinge_rotation`.
    """
    from hiatrack.body.model import limb_rotation

    d = np.asarray(d_upper_body, dtype=np.float64)
    d = d / np.linalg.norm(d)
    elevation = float(np.degrees(np.arccos(np.clip(-d[2], -1.0, 1.0))))
    lateral = -d[1] if right else d[1]
    abduction = float(np.degrees(np.arctan2(d[0], lateral))) if elevation > 1e-6 else 0.0
    R_up = limb_rotation(elevation, abduction, 0.0, right=right)
    x_u, down_u = R_up[:, 0], -R_up[:, 2]
    dl = np.asarray(d_lower_body, dtype=np.float64)
    dl = dl / np.linalg.norm(dl)
    sx = float(dl @ x_u)
    flexion = float(np.degrees(np.arctan2(sx if arm else -sx, float(dl @ down_u))))
    return elevation, abduction, 0.0, flexion
