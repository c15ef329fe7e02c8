"""Placing parts by their labelled regions in both views (pose refinement).

The 2-D axes of :mod:`hiatrack.acquisition.measure` come from one view's
region each; with label noise (boundaries moved by 1–2 px at random) a
limb's 2-D axis turns by 1–3 degrees, and the side view's torso, which the
near arm covers in the middle (two strips left), by up to 4 degrees. That
tilt goes into the body frame (the skeleton's offsets) and the pose. So the
torso's placement (:func:`refine_placement`), and at the end every limb's
angles (:func:`refine_limbs`) and the root and torso tilt
(:func:`refine_body`) are refined by how well the parts, placed in 3-D,
explain their labelled regions in *both* views at once (an area measure,
which averages the boundary noise over the whole outline instead of
resting on the region's ends):

**Region cost** of a part placed by rotation ``R`` and centre ``c`` in one
view: every part is a convex super-quadric, so its projected silhouette is
the convex hull ``P`` of its projected surface points; with ``L`` the
part's labelled pixels and ``B`` the background pixels,

    cost = (|L \\ P| + |P ∩ B|) / |L|,

the part's pixels the silhouette misses plus the background it covers, per
labelled pixel. Pixels of *other* parts inside ``P`` cost nothing: the part
may be hidden there (the label image keeps the nearest part), so occlusion
boundaries again count as unknown, not as shape; except the parts known to
lie behind it (``behind`` of :func:`region_data`), which count as
background: it would hide them; and the neck's pixels inside the head's
silhouette above the height where the head's cross-section contains the
neck's (``hidden`` of :func:`region_cost`): the head hides the neck there.

The searches are coordinate (pattern) searches with halving steps
(:func:`hiatrack.acquisition.shape.coarse_to_fine`).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class RegionData:
    """One part's labelled region in one view.

    Attributes
    ----------
    camera : Camera
    mask : (H, W) bool
        The part's pixels.
    background : (H, W) bool
    area : int
    mask_rows, background_rows : (H, W + 1) int64
        Running sums along each row (a leading zero column): the count of
        a row's pixels ``c0 .. c1 - 1`` is ``rows[y, c1] - rows[y, c0]``.
    """

    camera: object
    mask: np.ndarray
    background: np.ndarray
    area: int
    mask_rows: np.ndarray
    background_rows: np.ndarray


def row_sums(a: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0], a.shape[1] + 1), np.int64)
    np.cumsum(a, axis=1, out=out[:, 1:])
    return out


def region_data(camera, labels, label: int, *, behind=(),
                min_area: int = 20) -> RegionData | None:
    """The region of label value ``label``; None with fewer than
    ``min_area`` pixels. The labels in ``behind`` (parts known to lie
    behind this one in this view) count as background: the part, were it
    there, would hide them."""
    lab = np.asarray(labels)
    mask = lab == label
    area = int(mask.sum())
    if area < min_area:
        return None
    background = (lab == 0) | np.isin(lab, np.asarray(behind, dtype=lab.dtype))
    return RegionData(camera, mask, background, area, row_sums(mask), row_sums(background))


def silhouette_px(shape, R, c, camera, *, n_u: int = 13, n_v: int = 16) -> np.ndarray:
    """Convex-hull vertices (M, 2), pixels, of a placed part's projection
    (points behind the camera are dropped)."""
    import cv2

    pts = shape.grid(n_u, n_v) @ np.asarray(R).T + np.asarray(c)
    front = camera.world_to_camera(pts)[:, 2] > 1.0
    px = camera.project(pts[front])
    return cv2.convexHull(px.astype(np.float32)).reshape(-1, 2).astype(np.float64)


def polygon_spans(poly: np.ndarray, size) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel rows and column spans whose pixel centres lie in a convex
    polygon (boundary included).

    Parameters
    ----------
    poly : (M, 2) float, pixels (x, y), convex, M >= 3
    size : (W, H)

    Returns
    -------
    rows : (R,) int64
    c0, c1 : (R,) int64
        Columns ``c0 .. c1 - 1`` of each row (``c1 <= c0``: none), clipped
        to the image.
    """
    w, h = size
    a = np.asarray(poly, dtype=np.float64)
    b = np.roll(a, -1, axis=0)
    y_lo = max(int(np.ceil(a[:, 1].min())), 0)
    y_hi = min(int(np.floor(a[:, 1].max())), h - 1)
    if y_hi < y_lo:
        empty = np.zeros(0, np.int64)
        return empty, empty, empty
    rows = np.arange(y_lo, y_hi + 1)
    ya, yb = a[:, 1], b[:, 1]
    lo, hi = np.minimum(ya, yb), np.maximum(ya, yb)
    y = rows[:, None].astype(np.float64)
    valid = (y >= lo) & (y <= hi) & (hi > lo)
    dy = np.where(hi > lo, yb - ya, 1.0)
    x = a[:, 0] + (y - ya) / dy * (b[:, 0] - a[:, 0])
    x_left = np.where(valid, x, np.inf).min(axis=1)
    x_right = np.where(valid, x, -np.inf).max(axis=1)
    c0 = np.clip(np.ceil(x_left), 0, w).astype(np.int64)
    c1 = np.clip(np.floor(x_right) + 1, 0, w).astype(np.int64)
    return rows, c0, c1


def region_cost(shape, R, c, data: RegionData, *, hidden=None) -> float:
    """The region cost (module docstring) of a placed part in one view:
    pixel centres inside the silhouette polygon count as covered.

    ``hidden``, optional: ``(rows, y)``, the running row sums (as
    :attr:`RegionData.mask_rows`) of another part's pixels that the part
    must hide above image row ``y`` (rows ``< y``): those inside the
    silhouette count as background too (the neck inside the head)."""
    poly = silhouette_px(shape, R, c, data.camera)
    h, w = data.mask.shape
    if len(poly) < 3:
        return 1.0
    rows, c0, c1 = polygon_spans(poly, (w, h))
    c1 = np.maximum(c1, c0)
    inside = int(np.sum(data.mask_rows[rows, c1] - data.mask_rows[rows, c0]))
    extra = int(np.sum(data.background_rows[rows, c1] - data.background_rows[rows, c0]))
    if hidden is not None:
        other, y = hidden
        above = rows < y
        extra += int(np.sum(other[rows[above], c1[above]] - other[rows[above], c0[above]]))
    return (data.area - inside + extra) / data.area


def _rotation(rx: float, ry: float) -> np.ndarray:
    """Rotation by ``rx`` about x, then ``ry`` about y (degrees)."""
    a, b = np.radians(rx), np.radians(ry)
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    return Ry @ Rx


@dataclasses.dataclass(frozen=True, eq=False)
class PlacementFit:
    """Result of :func:`refine_placement`: the part's rotation ``R`` (part
    -> world) and centre ``c``, its shape, the cost and the number of
    evaluations."""

    R: np.ndarray
    c: np.ndarray
    shape: object
    cost: float
    evaluations: int


def refine_placement(shape, R0, c0, datas, *, tilt_deg: float = 8.0,
                     shift_mm: float = 40.0, levels: int = 5) -> PlacementFit:
    """Fit a part's centre and its tilt (about its own x and y axes; the
    shape fixed) to its regions in the views.

    Parameters
    ----------
    shape : SuperQuadric
    R0 : (3, 3) float
        Starting rotation, part -> world.
    c0 : (3,) float, mm
    datas : list of RegionData or None
    tilt_deg, shift_mm : float
        Search bounds around the start (the first steps are a quarter and
        a fifth of them).
    levels : int

    Returns
    -------
    PlacementFit
    """
    from hiatrack.acquisition.shape import Param, coarse_to_fine

    datas = [d for d in datas if d is not None]
    R0 = np.asarray(R0, dtype=np.float64)
    c0 = np.asarray(c0, dtype=np.float64)

    def build(v):
        R = R0 @ _rotation(v["rx"], v["ry"])
        c = c0 + R0 @ np.array([v["dx"], v["dy"], v["dz"]])
        return R, c

    def objective(v):
        R, c = build(v)
        return sum(region_cost(shape, R, c, d) for d in datas)

    params = [Param("dx", 0.0, -shift_mm, shift_mm, 0.2 * shift_mm),
              Param("dy", 0.0, -shift_mm, shift_mm, 0.2 * shift_mm),
              Param("dz", 0.0, -shift_mm, shift_mm, 0.2 * shift_mm),
              Param("rx", 0.0, -tilt_deg, tilt_deg, 0.25 * tilt_deg),
              Param("ry", 0.0, -tilt_deg, tilt_deg, 0.25 * tilt_deg)]
    res = coarse_to_fine(objective, params, levels=levels)
    R, c = build(res.values)
    return PlacementFit(R, c, shape, res.score, res.evaluations)


def limb_swing(elevation: float, abduction: float) -> tuple[float, float]:
    """``(p, q) = elevation (cos, sin) abduction``, degrees: a limb's swing
    without the degeneracy of the abduction angle near ``elevation = 0``."""
    a = np.radians(abduction)
    return float(elevation * np.cos(a)), float(elevation * np.sin(a))


def swing_angles(p: float, q: float) -> tuple[float, float]:
    """Inverse of :func:`limb_swing`: ``(elevation, abduction)``, degrees."""
    e = float(np.hypot(p, q))
    return e, (float(np.degrees(np.arctan2(q, p))) if e > 1e-9 else 0.0)


#: A limb whose upper part covers less than this fraction of its largest
#: region in another view counts as unseen in that view (the far-side limbs
#: behind the body in the side view).
SEEN_FRACTION = 0.25
#: Depth change (mm) of the joints of a limb seen in one view only that
#: costs as much as its whole region (its depth is the symmetric placement's).
DEPTH_SIGMA_MM = 5.0


def refine_limbs(model, pose, regions, *, step_deg: float = 2.0, bound_deg: float = 12.0,
                 levels: int = 5) -> tuple[np.ndarray, int]:
    """Refine every limb's shoulder or hip swing and elbow or knee flexion
    of ``pose`` by the region cost of its two parts in the views.

    A limb seen in one view only (its upper part's region smaller than
    :data:`SEEN_FRACTION` of the largest) cannot tell its depth in that
    view: moving its elbow or wrist (knee, ankle) along that camera's
    optical axis costs ``(Δ / DEPTH_SIGMA_MM)²`` each, which keeps the
    depth of its starting (symmetric) placement.

    Parameters
    ----------
    model : BodyModel
    pose : (22,) float
    regions : dict of str to list of RegionData or None
        Per part name, its regions in the views.
    step_deg, bound_deg : float
        First step and search bound (around the start) of each angle.
    levels : int

    Returns
    -------
    pose : (22,) float64
        With the limb angles refined (twist unchanged).
    evaluations : int
    """
    from hiatrack.acquisition.shape import Param, coarse_to_fine
    from hiatrack.body.pose import JOINT_NAMES, PART_NAMES, POSE_INDEX

    pose = np.array(pose, dtype=np.float64)
    n_eval = 0
    chains = (("l_shoulder", "l_elbow_flexion", "l_upper_arm", "l_lower_arm"),
              ("r_shoulder", "r_elbow_flexion", "r_upper_arm", "r_lower_arm"),
              ("l_hip", "l_knee_flexion", "l_upper_leg", "l_lower_leg"),
              ("r_hip", "r_knee_flexion", "r_upper_leg", "r_lower_leg"))
    for joint, hinge, upper, lower in chains:
        ups = [d for d in regions.get(upper, ()) if d is not None]
        if not ups:
            continue
        biggest = max(d.area for d in ups)
        seen = [i for i, d in enumerate(regions[upper])
                if d is not None and d.area >= SEEN_FRACTION * biggest]
        parts = [(PART_NAMES.index(p), model.part_shape(p), regions[p][i])
                 for p in (upper, lower) for i in seen
                 if i < len(regions.get(p, ())) and regions[p][i] is not None]
        depth_axis = (np.asarray(regions[upper][seen[0]].camera.R)[2]
                      if len(seen) == 1 else None)
        j_mid = JOINT_NAMES.index(joint.replace("shoulder", "elbow").replace("hip", "knee"))
        j_end = JOINT_NAMES.index(joint.replace("shoulder", "wrist").replace("hip", "ankle"))
        start_joints = model.joints(pose)[[j_mid, j_end]]
        i_e = POSE_INDEX[f"{joint}_elevation"]
        i_a = POSE_INDEX[f"{joint}_abduction"]
        i_f = POSE_INDEX[hinge]
        p0, q0 = limb_swing(pose[i_e], pose[i_a])
        f0 = pose[i_f]

        def with_angles(v, base=pose, i_e=i_e, i_a=i_a, i_f=i_f):
            out = base.copy()
            out[i_e], out[i_a] = swing_angles(v["p"], v["q"])
            out[i_f] = v["f"]
            return out

        def objective(v, parts=parts, with_angles=with_angles, depth_axis=depth_axis,
                      start_joints=start_joints, j=(j_mid, j_end)):
            kin = model.forward_kinematics(with_angles(v))
            cost = sum(region_cost(sq, kin.rotations[k], kin.centers[k], d)
                       for k, sq, d in parts)
            if depth_axis is not None:
                moved = (kin.joints[list(j)] - start_joints) @ depth_axis
                cost += float(np.sum((moved / DEPTH_SIGMA_MM) ** 2))
            return cost

        res = coarse_to_fine(objective, [
            Param("p", p0, p0 - bound_deg, p0 + bound_deg, step_deg),
            Param("q", q0, q0 - bound_deg, q0 + bound_deg, step_deg),
            Param("f", f0, f0 - bound_deg, f0 + bound_deg, step_deg)], levels=levels)
        n_eval += res.evaluations
        pose = with_angles(res.values)
    return pose, n_eval


def refine_body(model, pose, regions, *, shift_mm: float = 15.0, tilt_deg: float = 3.0,
                levels: int = 4) -> tuple[np.ndarray, int]:
    """Refine the root position and the torso's tilt of ``pose`` by the
    region costs of *every* part in the views (limb angles, skeleton and
    shapes kept): where each part was placed from its own measurements, the
    whole body's regions together place the body more firmly than the
    torso's alone.

    Parameters
    ----------
    model : BodyModel
    pose : (22,) float
    regions : dict of str to list of RegionData or None
        Per part name, its regions in the views.
    shift_mm, tilt_deg : float
        Search bounds (the first steps are a quarter of them).
    levels : int

    Returns
    -------
    pose : (22,) float64
    evaluations : int
    """
    from hiatrack.acquisition.shape import Param, coarse_to_fine
    from hiatrack.body.euler import euler_zyz_to_matrix, matrix_to_euler_zyz
    from hiatrack.body.pose import PART_NAMES

    pose = np.array(pose, dtype=np.float64)
    R0 = euler_zyz_to_matrix(np.radians(pose[4]), np.radians(pose[3]), np.radians(pose[5]))
    parts = [(PART_NAMES.index(p), model.part_shape(p), d)
             for p, ds in regions.items() for d in ds if d is not None]

    def with_values(v):
        out = pose.copy()
        out[0:3] = pose[0:3] + [v["dx"], v["dy"], v["dz"]]
        phi, theta, psi = matrix_to_euler_zyz(R0 @ _rotation(v["rx"], v["ry"]))
        out[3], out[4], out[5] = np.degrees(theta), np.degrees(phi), np.degrees(psi)
        return out

    def objective(v):
        kin = model.forward_kinematics(with_values(v))
        return sum(region_cost(sq, kin.rotations[k], kin.centers[k], d) for k, sq, d in parts)

    res = coarse_to_fine(objective, [
        Param("dx", 0.0, -shift_mm, shift_mm, 0.25 * shift_mm),
        Param("dy", 0.0, -shift_mm, shift_mm, 0.25 * shift_mm),
        Param("dz", 0.0, -shift_mm, shift_mm, 0.25 * shift_mm),
        Param("rx", 0.0, -tilt_deg, tilt_deg, 0.25 * tilt_deg),
        Param("ry", 0.0, -tilt_deg, tilt_deg, 0.25 * tilt_deg)], levels=levels)
    return with_values(res.values), res.evaluations
