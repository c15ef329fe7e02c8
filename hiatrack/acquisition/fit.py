"""Body model acquisition from a front and a side view (§3.3), pure core.

:func:`acquire` takes the two label images and their cameras and returns
the fitted :class:`~hiatrack.body.model.BodyModel` and the acquisition pose
(the model placed as the subject stands in the views). Steps (``docs/
acquisition.md``):

1. 2-D axes, end points, widths and reliable contours per part and view
   (:mod:`hiatrack.acquisition.measure`).
2. The front view is the one in which the torso is widest relative to its
   length; 3-D axes by triangulation, the body frame, far-side limbs by
   symmetry, joints reconciled (:mod:`hiatrack.acquisition.geometry`).
3. Coarse-to-fine shape search per shape, torso first, then head, neck and
   the limbs (left and right jointly) (:mod:`hiatrack.acquisition.shape`);
   a part's borders with parts whose 3-D axes lie behind it in a view
   (:func:`behind_labels`) are occluding contour there, not rejected.
4. The skeleton (symmetric) and the pose from the fitted parts and joints.
5. After the first shape search, the torso's axis is refined by its
   labelled regions in both views (:func:`refine_torso`) and the body
   frame and far-side limbs follow; the joint refinement by synthesis; the
   final shape search; then the pose's limb angles, root and torso tilt by
   the regions of every part in both views
   (:mod:`hiatrack.acquisition.region`); last, the shoulders, the hips and
   the head, neck and torso's top by the labels where parts meet, rendered
   (:mod:`hiatrack.acquisition.junction`).

Conventions where two views cannot tell (documented in
``docs/acquisition.md``): ``a = 1`` (it only scales ``a1..a3``); ``e2``
(the squareness of the cross-section, invisible in two orthogonal
silhouettes) keeps the default model's value; a limb's super-quadric spans
its segment (``a3`` = half the joint-to-joint length, centred between the
joints, as in the default model); the torso's bottom lies between the hip
joints' height and :data:`TORSO_DROP` of its half-length below (searched:
it is hidden by the thighs but for its corners) and its top is the neck
joint;
the neck part, whose ends are hidden in the head and the torso, reaches
from 20 % of the head–torso gap below the neck joint to 25 % of it above
the head's lower end.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.acquisition.geometry import (
    LIMB_CHAINS,
    MIRROR,
    Line3D,
    body_frame,
    limb_angles,
    line_in_plane,
    mirrored_plane,
    triangulate_part,
)
from hiatrack.acquisition.junction import neck_extent, polish_junction, polish_limb_roots
from hiatrack.acquisition.measure import measure_view, reliable_contour
from hiatrack.acquisition.region import (
    refine_body,
    refine_limbs,
    refine_placement,
    region_data,
    row_sums,
)
from hiatrack.acquisition.shape import Param, coarse_to_fine, contour_score, plane_data
from hiatrack.body.pose import N_POSE, PART_NAMES, POSE_INDEX, SHAPE_OF_PART
from hiatrack.body.superquadric import SuperQuadric
from hiatrack.errors import HiatrackError

#: Shapes in the order they are fitted.
FIT_ORDER = ("torso", "head", "neck", "upper_arm", "lower_arm", "upper_leg", "lower_leg")
#: Prior squareness e2 of each shape (not observable in two orthogonal views).
E2_PRIOR = {"head": 1.0, "neck": 1.0, "torso": 0.8, "upper_arm": 1.0, "lower_arm": 1.0,
            "upper_leg": 1.0, "lower_leg": 1.0}
#: A limb whose measured elbow or knee flexion is smaller than this (degrees)
#: is placed straight, along the line from its top to its end joint (the
#: acquisition stance has straight limbs; lengths still use every joint).
STRAIGHT_BELOW_DEG = 10.0
#: How far (times its half-length) the torso's bottom may reach below the
#: hip joints (it is hidden by the thighs but for its corners).
TORSO_DROP = 0.12
#: The polishes by synthesis where parts meet, in order (name, function).
JUNCTION_STEPS = (
    ("shoulders", lambda *a: polish_limb_roots(*a, limb="arm")),
    ("hips", lambda *a: polish_limb_roots(*a, limb="leg")),
    ("head-neck junction", polish_junction),
)

#: e1 of the neck (both its ends are hidden).
NECK_E1 = 0.3


@dataclasses.dataclass(frozen=True, eq=False)
class PartFit:
    """The search result of one shape: its parameters, final score (mm),
    evaluations and the part instances that shared it."""

    shape: str
    superquadric: SuperQuadric
    score: float
    evaluations: int
    parts: tuple


@dataclasses.dataclass(frozen=True, eq=False)
class Acquisition:
    """Result of :func:`acquire`.

    Attributes
    ----------
    model : BodyModel
    pose : (22,) float64
        The acquisition pose (mm, degrees) of ``model`` in the views' world.
    front, side : str
        Names of the front and the side view.
    fits : dict of str to PartFit
    joints_world : dict of str to (3,) float64
        The reconciled joints measured from the axes (before the skeleton
        was made symmetric).
    lines : dict of str to Line3D
        3-D axes of the parts.
    view_angle_deg : float
        Angle between the two cameras' viewing directions (horizontal).
    """

    model: object
    pose: np.ndarray
    front: str
    side: str
    fits: dict
    joints_world: dict
    lines: dict
    view_angle_deg: float


def view_angle_deg(cam_a, cam_b, target) -> float:
    """Angle (degrees) between the horizontal directions from ``target`` to
    the two camera centres (90 for orthogonal views)."""
    a = (cam_a.center - target)[:2]
    b = (cam_b.center - target)[:2]
    c = a @ b / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _choose_front(measures, names) -> tuple[str, str]:
    ratio = {}
    for v in names:
        t = measures[v]["torso"]
        length = np.linalg.norm(t.endpoints[1] - t.endpoints[0])
        ratio[v] = t.half_width / max(length, 1e-9)
    a, b = names
    return (a, b) if ratio[a] >= ratio[b] else (b, a)


@dataclasses.dataclass(frozen=True, eq=False)
class Geometry:
    """What the 2-D axes give in 3-D: ``front``, ``side`` (view names),
    ``measures`` (view -> part -> PartMeasure), ``lines`` (part -> Line3D),
    ``joints`` (joint name -> (3,) world, reconciled, limbs only)."""

    front: str
    side: str
    measures: dict
    lines: dict
    joints: dict


def measure_geometry(labels: dict, cameras: dict, frame=None, front=None) -> Geometry:
    """Steps 1–2 of :func:`acquire`: measures, 3-D axes and joints.

    Parameters
    ----------
    labels, cameras : dict
        As :func:`acquire`.
    frame : BodyFrame, optional
        Body frame to use for the symmetric placement of far-side limbs
        (default: from this data's torso axis).
    front : str, optional
        The front view's name (default: chosen from the torso's widths).
    """
    names = tuple(labels)
    measures = {v: measure_view(labels[v]) for v in names}
    for v in names:
        for p in ("head", "torso"):
            if not measures[v][p].ok:
                raise HiatrackError(f"view {v}: no usable 2-D axis for part {p} "
                                    f"({measures[v][p].area} labelled pixels)")
    if front is None:
        front, side = _choose_front(measures, names)
    else:
        side = names[1] if names[0] == front else names[0]
    cam = cameras
    lines = {}

    def tri(part):
        mf, ms = measures[front][part], measures[side][part]
        if not (mf.ok and ms.ok):
            return None
        return triangulate_part(cam[front], mf.endpoints, cam[side], ms.endpoints,
                                (front, side))

    for p in ("torso", "head", "neck"):
        line = tri(p)
        if line is None and p != "neck":
            raise HiatrackError(f"part {p}: its 2-D axes in views {front} and {side} do not "
                                "triangulate (views too close to parallel?)")
        if line is not None:
            lines[p] = line
    if frame is None:
        frame = body_frame(lines["torso"], cam[front])
    # Limbs: triangulated where seen well in both views, else by symmetry.
    for _, upper, lower, *_ in LIMB_CHAINS:
        for part in (upper, lower):
            mf, ms = measures[front][part], measures[side][part]
            if ms.area >= 0.25 * max(mf.area, 1):
                line = tri(part)
                if line is not None:
                    lines[part] = line
    for _, upper, lower, *_ in LIMB_CHAINS:
        for part in (upper, lower):
            if part in lines:
                continue
            twin = ("r_" if part.startswith("l_") else "l_") + part[2:]
            if twin not in lines:
                continue
            if not measures[front][part].ok:
                continue  # the shape is fitted on the twin alone
            p0, n0 = mirrored_plane(lines[twin], frame)
            line = line_in_plane(cam[front], measures[front][part].endpoints, p0, n0, front)
            if line is not None:
                lines[part] = line
    joints = {}
    for _, upper, lower, top, middle, end, _ in LIMB_CHAINS:
        if upper in lines and lower in lines:
            joints[top] = lines[upper].endpoints[1]
            joints[middle] = 0.5 * (lines[upper].endpoints[0] + lines[lower].endpoints[1])
            joints[end] = lines[lower].endpoints[0]
    for limb, joint in (("arm", "shoulder"), ("leg", "hip")):
        if not any(f"{s}_{joint}" in joints for s in "lr"):
            raise HiatrackError(f"acquisition: neither {limb} could be placed in 3-D "
                                "(each needs its upper and lower part labelled)")
    return Geometry(front, side, measures, lines, joints)


def progress_steps(refine_iterations: int = 3, refine_junction: bool = True) -> int:
    """How many times :func:`acquire` calls ``progress``."""
    return (len(FIT_ORDER) * (2 if refine_iterations > 0 else 1)
            + (len(JUNCTION_STEPS) if refine_junction else 0))


def acquire(labels: dict, cameras: dict, *, progress=None, search_levels: int = 5,
            refine_iterations: int = 3, refine_pose: bool = True,
            refine_junction: bool = True) -> Acquisition:
    """Fit a body model to two labelled, calibrated views (§3.3).

    Parameters
    ----------
    labels : dict of str to (H, W) uint8
        Two views' label images (FORMATS.md values), keyed by camera name.
    cameras : dict of str to Camera
        The same keys.
    progress : callable, optional
        Called with ``"<shape> (first fit)"`` or ``"<shape> (final fit)"``
        after each shape's search and with the names of
        :data:`JUNCTION_STEPS` after each polish: :func:`progress_steps`
        calls in all.
    search_levels : int
        Levels of the pattern search (fewer: faster, coarser).
    refine_iterations : int
        Joint refinement by synthesis: the fitted model is rendered in both
        views, measured exactly like the data, and the difference between
        its measured and its true joints (the bias of the end-point
        measurement: rounded caps seen at an angle, label boundaries at
        joints) is taken off the data's joints. 0 turns it off.
    refine_pose : bool
        Refine the limbs' angles of the returned pose by their labelled
        regions in both views (:func:`hiatrack.acquisition.region.
        refine_limbs`).
    refine_junction : bool
        Last, refine where parts meet by the labels there, rendered against
        the given ones (:mod:`hiatrack.acquisition.junction`): the
        shoulders and the arms' swings, the hips and the legs' swings, then
        the head, the neck's radius and the torso's top.

    Returns
    -------
    Acquisition

    Raises
    ------
    HiatrackError
        When a part needed for the 3-D axes has no usable 2-D axis.
    """
    from hiatrack.render.synthesis import Synthesizer

    names = tuple(labels)
    if len(names) != 2:
        raise HiatrackError(f"acquisition needs exactly two views, got {len(names)}")
    cam = {v: cameras[v] for v in names}
    geo = measure_geometry(labels, cam)
    frame = body_frame(geo.lines["torso"], cam[geo.front])
    angle = view_angle_deg(cam[geo.front], cam[geo.side], geo.lines["torso"].point)
    joints = dict(geo.joints)
    shapes = None
    fits = {}
    stored = {}  # each shape's searched values, reused between refinement iterations
    for it in range(refine_iterations + 1):
        fit_shapes = shapes is None or it == refine_iterations
        report = None
        if fit_shapes and progress is not None:
            stage = "first fit" if it == 0 else "final fit"

            def report(name, stage=stage):
                progress(f"{name} ({stage})")
        model, pose, fits_it, placed = _fit(labels, cam, geo, frame, joints, shapes,
                                            report, search_levels, fit_shapes, stored)
        if fit_shapes:
            fits = fits_it
        shapes = dict(model.shapes)
        if it == 0 and refine_pose:
            # The torso's axis by its regions in both views, with its first
            # fitted shape: a new body frame, far-side limbs placed again.
            torso_line = refine_torso(labels, cam, geo, shapes["torso"], pose)
            frame = body_frame(torso_line, cam[geo.front])
            geo = measure_geometry(labels, cam, frame=frame, front=geo.front)
            geo = dataclasses.replace(geo, lines={**geo.lines, "torso": torso_line})
            joints = dict(geo.joints)
            model, pose, _, placed = _fit(labels, cam, geo, frame, joints, shapes, None,
                                          search_levels, False, stored)
            shapes = dict(model.shapes)
        if it == refine_iterations:
            break
        views = Synthesizer(model, [cam[v] for v in names]).render(pose)
        synth_labels = {v: views[i].labels for i, v in enumerate(names)}
        try:
            g_model = measure_geometry(synth_labels, cam, frame=frame, front=geo.front)
        except HiatrackError:
            break
        for name in list(joints):
            if name in g_model.joints and name in placed:
                joints[name] = geo.joints[name] - (g_model.joints[name] - placed[name])
    if refine_pose:
        limbs = _regions(labels, cam, names, LIMB_PARTS, geo.lines)
        pose, _ = refine_limbs(model, pose, limbs)
        pose, _ = refine_body(model, pose, _regions(labels, cam, names, PART_NAMES, geo.lines))
        pose, _ = refine_limbs(model, pose, limbs)
    if refine_junction:
        for what, polish in JUNCTION_STEPS:
            polished = polish(model, pose, labels, cam)
            model, pose = polished.model, polished.pose
            if progress is not None:
                progress(what)
        fits = {k: dataclasses.replace(f, superquadric=model.shapes[k]) if k in model.shapes
                else f for k, f in fits.items()}
    return Acquisition(model, pose, geo.front, geo.side, fits, joints, geo.lines, angle)


def _polish_by_regions(values, build, datas, steps, levels, hidden=None):
    """A pattern search from ``values`` over the parameters in ``steps``
    (first steps; bounds 4 steps either way) minimizing the region cost of
    the part ``build(values)`` places (one placement) in ``datas``;
    ``hidden(values, view index)``, optional, gives the ``hidden`` argument
    of :func:`~hiatrack.acquisition.region.region_cost` per view."""
    from hiatrack.acquisition.region import region_cost

    views = [i for i, d in enumerate(datas) if d is not None]
    if not views:
        return values

    def objective(v):
        v = {**values, **v}
        sq, placements = build(v)
        R, c = placements[0]
        return sum(region_cost(sq, R, c, datas[i],
                               hidden=None if hidden is None else hidden(v, i))
                   for i in views)

    res = coarse_to_fine(objective, [Param(k, values[k], values[k] - 4 * st, values[k] + 4 * st, st)
                                     for k, st in steps.items()], levels=levels)
    return {**values, **res.values}


#: A part whose 3-D axis midpoint is this much (mm) farther from a camera
#: than another part's counts as behind it in that view
#: (:func:`behind_labels`).
BEHIND_MM = 50.0


def behind_labels(camera, lines, part) -> tuple:
    """Label values of the parts that lie behind ``part`` in a view: their
    3-D axis midpoints at least :data:`BEHIND_MM` farther from the camera
    along the horizontal part of its viewing direction (the torso behind
    the near arm in the side view, the far leg behind the near one; the
    horizontal part, as the camera may look down or up at the body). Where
    ``part`` borders such a part, it occludes it: that border is the part's
    occluding contour, not an occlusion boundary of its own. Head, neck and
    torso are never behind one another (each may hide the other's end)."""
    if part not in lines:
        return ()
    axis = np.asarray(camera.R)[2].copy()
    axis[2] = 0.0
    norm = np.linalg.norm(axis)
    if norm < 1e-6:
        return ()
    axis /= norm
    depth = {p: float((line.point - camera.center) @ axis) for p, line in lines.items()}
    core = ("head", "neck", "torso")
    return tuple(PART_NAMES.index(q) + 1 for q, d in depth.items()
                 if q != part and d - depth[part] > BEHIND_MM
                 and not (q in core and part in core))


#: The parts whose angles :func:`acquire` refines by their regions.
LIMB_PARTS = tuple(p for p in PART_NAMES if p not in ("head", "neck", "torso"))


def _regions(labels, cam, names, parts, lines):
    """``{part: [RegionData or None per view]}``; the parts behind each
    (:func:`behind_labels`) count as background."""
    return {p: [region_data(cam[v], labels[v], PART_NAMES.index(p) + 1,
                            behind=behind_labels(cam[v], lines, p)) for v in names]
            for p in parts}


def _half_mm(measure, camera, center) -> float | None:
    """A part's measured half-width (pixels) as mm at ``center``'s depth."""
    if not measure.ok:
        return None
    depth = float(camera.world_to_camera(np.asarray(center)[None])[0, 2])
    return measure.half_width * depth / camera.fx


def refine_torso(labels, cam, geo, torso_shape, pose) -> Line3D:
    """The torso's 3-D axis refined by its regions in both views: its
    placement in ``pose`` moved and tilted
    (:func:`hiatrack.acquisition.region.refine_placement`, shape fixed);
    returns the line through the fitted centre along the fitted part z
    axis, its ends the triangulated ends' projections onto it. The side
    view's torso is two strips beside the near arm, whose 2-D axis label
    noise turns by degrees; the regions of both views together fix it far
    better."""
    from hiatrack.body.euler import euler_zyz_to_matrix

    line = geo.lines["torso"]
    names = (geo.front, geo.side)
    R0 = euler_zyz_to_matrix(np.radians(pose[4]), np.radians(pose[3]), np.radians(pose[5]))
    fit = refine_placement(torso_shape, R0, np.asarray(pose[:3], dtype=np.float64),
                           _regions(labels, cam, names, ("torso",), geo.lines)["torso"])
    z = fit.R[:, 2] / np.linalg.norm(fit.R[:, 2])
    origin = fit.c + float((line.point - fit.c) @ z) * z
    ends = origin + np.outer((line.endpoints - origin) @ z, z)
    return Line3D(origin, z, ends, line.views)


def _fit(labels, cam, geo, frame, joints, shapes_in, progress, search_levels, fit_shapes,
         stored):
    """Shapes (searched, or ``shapes_in`` with limb lengths updated),
    skeleton and pose from the joints; returns ``(model, pose, fits,
    fk_joints)`` with ``fk_joints`` the model's world joints by name.
    ``stored`` keeps each shape's searched values (written when
    ``fit_shapes``, read otherwise)."""
    from hiatrack.body.euler import matrix_to_euler_zyz
    from hiatrack.body.model import BodyModel, Skeleton, hinge_rotation, limb_rotation
    from hiatrack.body.pose import JOINT_NAMES

    names = tuple(labels)
    front, side, measures, lines = geo.front, geo.side, geo.measures, geo.lines
    sides_arm = [s for s in "lr" if f"{s}_shoulder" in joints]
    sides_leg = [s for s in "lr" if f"{s}_hip" in joints]

    def sym(joint):  # mirror-averaged body-frame position of a left joint
        vals = []
        for s in "lr":
            if f"{s}_{joint}" in joints:
                q = frame.to_body(joints[f"{s}_{joint}"])
                vals.append(q if s == "l" else MIRROR @ q)
        return np.mean(vals, axis=0)

    hip_body = sym("hip")
    z_axis = frame.R[:, 2]
    bottom = frame.origin + hip_body[2] * z_axis
    fits = {}
    shapes = {} if shapes_in is None else dict(shapes_in)

    def half_mm(view, part, center):
        m = measures[view][part]
        if not m.ok:
            return None
        depth = float(cam[view].world_to_camera(center[None])[0, 2])
        return m.half_width * depth / cam[view].fx

    def run(shape_name, params, build, parts, grid, prior=None):
        if not fit_shapes:
            return {k: v for k, v in stored[shape_name].items()}
        _, placements0 = build({p.name: p.start for p in params})
        datas = []
        for part, (_, c) in zip(parts, placements0):
            k = PART_NAMES.index(part) + 1
            row = []
            for v in names:
                behind = behind_labels(cam[v], lines, part)
                contour = (reliable_contour(labels[v], k, behind) if behind
                           else measures[v][part].contour)
                row.append(plane_data(cam[v], labels[v], k, contour, c, behind))
            datas.append(row)

        def objective(vals):
            sq, placements = build(vals)
            scores = [contour_score(sq, [pl], [d]) for pl, ds in zip(placements, datas)
                      for d in ds if d is not None]
            value = float(np.mean(scores)) if scores else 0.0
            return value + (prior(vals) if prior is not None else 0.0)

        res = coarse_to_fine(objective, params, grid=grid, levels=search_levels)
        sq, _ = build(res.values)
        fits[shape_name] = PartFit(shape_name, sq, res.score, res.evaluations, tuple(parts))
        shapes[shape_name] = sq
        stored[shape_name] = dict(res.values)
        if progress is not None:
            progress(shape_name)
        return res.values

    R_t = frame.R
    # -- torso: bottom between the hips' height and TORSO_DROP a3 below, a3 free.
    t_line = lines["torso"]
    top_s = float((t_line.endpoints[1] - bottom) @ z_axis)
    mid = bottom + 0.5 * top_s * z_axis
    a1_0 = half_mm(side, "torso", mid) or 100.0
    a2_0 = half_mm(front, "torso", mid) or 150.0
    a3_0 = 0.5 * top_s

    def build_torso(v):
        # Top at 2 a3 above the hips' height, bottom db below it.
        sq = SuperQuadric(1.0, v["a1"], v["a2"], v["a3"] + 0.5 * v["db"], v["e1"],
                          E2_PRIOR["torso"], v["t1"], v["t2"])
        return sq, [(R_t, bottom + (v["a3"] - 0.5 * v["db"]) * z_axis)]

    tv = run("torso", [Param("a1", a1_0, 0.4 * a1_0, 2 * a1_0, 0.12 * a1_0),
                       Param("a2", a2_0, 0.4 * a2_0, 2 * a2_0, 0.12 * a2_0),
                       Param("a3", a3_0, 0.8 * a3_0, 1.2 * a3_0, 0.04 * a3_0),
                       Param("e1", 0.5, 0.1, 1.2, 0.2),
                       Param("t1", 0.0, -0.5, 0.5, 0.12),
                       Param("t2", 0.0, -0.5, 0.5, 0.12),
                       Param("db", 0.0, -0.02 * a3_0, TORSO_DROP * a3_0, 0.03 * a3_0)],
             build_torso, ["torso"], ("a1", "a2"))
    root = bottom + (tv["a3"] - 0.5 * tv["db"]) * z_axis
    neck_joint = bottom + 2.0 * tv["a3"] * z_axis

    # -- head: centre along the torso axis direction, a3 and widths free.
    h_line = lines["head"]
    h_c0 = h_line.point
    h_a3 = 0.5 * h_line.length

    def head_offset(v):  # dx, dy: set by the polish only
        return v["dz"] * z_axis + v.get("dx", 0.0) * R_t[:, 0] + v.get("dy", 0.0) * R_t[:, 1]

    def build_head(v):
        sq = SuperQuadric(1.0, v["a1"], v["a2"], v["a3"], v["e1"], E2_PRIOR["head"], 0.0, 0.0)
        return sq, [(R_t, h_c0 + head_offset(v))]

    a1_0 = half_mm(side, "head", h_c0) or 90.0
    a2_0 = half_mm(front, "head", h_c0) or 80.0
    hv = run("head", [Param("a1", a1_0, 0.5 * a1_0, 2 * a1_0, 0.12 * a1_0),
                      Param("a2", a2_0, 0.5 * a2_0, 2 * a2_0, 0.12 * a2_0),
                      Param("a3", h_a3, 0.7 * h_a3, 1.3 * h_a3, 0.05 * h_a3),
                      Param("e1", 0.8, 0.2, 1.2, 0.2),
                      Param("dz", 0.0, -0.3 * h_a3, 0.3 * h_a3, 0.05 * h_a3)],
             build_head, ["head"], ("a1", "a2"))
    if fit_shapes:
        # Polish by the head's regions: nothing hides the head, but its
        # chamfer data leave a shallow valley along a3, e1 and dz (its lower
        # border is the neck's); its whole region in both views does not.
        # The regions also move the centre across the axis (dx, dy): the
        # triangulated axis' point is a centroid that label noise shifts by
        # pixels.
        # Where the head's cross-section contains the neck's (the neck's
        # radius as measured), the head hides the neck: neck pixels inside
        # the head's silhouette above that height count against it.
        r_neck = np.mean([half_mm(v, "neck", neck_joint) or 0.0 for v in (side, front)])
        neck_rows = [row_sums(labels[v] == PART_NAMES.index("neck") + 1) for v in names]

        def neck_hidden(v, i):
            inner = min(v["a1"], v["a2"])
            if r_neck <= 0.0 or r_neck >= inner:
                return None
            z = -v["a3"] * (1.0 - (r_neck / inner) ** (2.0 / v["e1"])) ** (v["e1"] / 2.0)
            point = h_c0 + head_offset(v) + z * z_axis
            return neck_rows[i], float(cam[names[i]].project(point[None])[0, 1])

        hv = _polish_by_regions({"dx": 0.0, "dy": 0.0, **hv}, build_head,
                                _regions(labels, cam, names, ("head",), lines)["head"],
            {"a1": 0.04 * hv["a1"], "a2": 0.04 * hv["a2"], "a3": 0.06 * hv["a3"],
             "e1": 0.08, "dz": 0.03 * hv["a3"], "dx": 0.03 * hv["a1"],
             "dy": 0.03 * hv["a2"]}, search_levels, hidden=neck_hidden)
        sq, _ = build_head(hv)
        fits["head"] = dataclasses.replace(fits["head"], superquadric=sq)
        shapes["head"] = sq
        stored["head"] = dict(hv)
    head_center = h_c0 + head_offset(hv)

    # -- neck: placement by convention, widths free.
    head_bottom = float((head_center - neck_joint) @ z_axis) - hv["a3"]
    n_up, n_a3 = neck_extent(head_bottom)
    n_center = neck_joint + n_up * z_axis
    # One radius: the neck's cross-section is close to round, and both its
    # ends are hidden, so each view shows a strip a few pixels high whose
    # label noise does not average out; the two views together fix it.
    r_0 = np.mean([half_mm(side, "neck", n_center) or 50.0,
                   half_mm(front, "neck", n_center) or 50.0])

    def build_neck(v):
        sq = SuperQuadric(1.0, v["r"], v["r"], n_a3, NECK_E1, E2_PRIOR["neck"], 0.0, 0.0)
        return sq, [(R_t, n_center)]

    nv = run("neck", [Param("r", r_0, 0.4 * r_0, 2.5 * r_0, 0.12 * r_0)],
             build_neck, ["neck"], ("r",))
    shapes["neck"] = SuperQuadric(1.0, nv["r"], nv["r"], n_a3, NECK_E1, E2_PRIOR["neck"])

    # -- limbs: left and right jointly; a3 = half the segment.
    limb_geom = {}
    angles = {}
    for s, upper, lower, top, middle, end, arm in LIMB_CHAINS:
        if top not in joints:
            continue
        d_up = frame.R.T @ (joints[middle] - joints[top])
        d_lo = frame.R.T @ (joints[end] - joints[middle])
        ang = limb_angles(d_up, d_lo, right=(s == "r"), arm=arm)
        if abs(ang[3]) < STRAIGHT_BELOW_DEG:
            # The stance has straight limbs: a small bend is measurement noise.
            d = frame.R.T @ (joints[end] - joints[top])
            ang = limb_angles(d, d, right=(s == "r"), arm=arm)
        angles[(s, arm)] = ang
        R_up = R_t @ limb_rotation(ang[0], ang[1], 0.0, right=(s == "r"))
        R_lo = R_up @ hinge_rotation(ang[3], forward=arm)
        limb_geom[upper] = (R_up, 0.5 * (joints[top] + joints[middle]),
                            float(np.linalg.norm(joints[middle] - joints[top])))
        limb_geom[lower] = (R_lo, 0.5 * (joints[middle] + joints[end]),
                            float(np.linalg.norm(joints[end] - joints[middle])))

    def limb_prior(v):
        # Two views barely see a limb's depth where it crosses the body: a
        # weak pull towards a round cross-section (mm of score per mm).
        return 0.1 * abs(v["a1"] - v["a2"]) + 5.0 * abs(v["t1"] - v["t2"])

    for shape_name in ("upper_arm", "lower_arm", "upper_leg", "lower_leg"):
        parts = [p for p in PART_NAMES if SHAPE_OF_PART[p] == shape_name and p in limb_geom]
        a3 = 0.5 * float(np.mean([limb_geom[p][2] for p in parts]))
        w2 = []
        for p in parts:
            hm = half_mm(front, p, limb_geom[p][1])
            if hm is not None and measures[front][p].area > 20:
                w2.append(hm)
        a2_0 = float(np.median(w2)) if w2 else 50.0
        a1_0 = a2_0

        def build_limb(v, parts=parts, a3=a3, e2=E2_PRIOR[shape_name]):
            sq = SuperQuadric(1.0, v["a1"], v["a2"], a3, v["e1"], e2,
                              v["t1"], v["t2"])
            return sq, [(limb_geom[p][0], limb_geom[p][1]) for p in parts]

        run(shape_name, [Param("a1", a1_0, 0.4 * a1_0, 2 * a1_0, 0.12 * a1_0),
                         Param("a2", a2_0, 0.4 * a2_0, 2 * a2_0, 0.12 * a2_0),
                         Param("e1", 0.5, 0.1, 1.2, 0.2),
                         Param("t1", 0.0, -0.6, 0.6, 0.12),
                         Param("t2", 0.0, -0.6, 0.6, 0.12)],
            build_limb, parts, ("a1", "a2"), prior=limb_prior)

    # -- skeleton and pose.
    root_b = frame.to_body(root)
    neck_b = frame.to_body(neck_joint) - root_b
    head_b = frame.to_body(head_center) - root_b - neck_b
    neck_c_b = frame.to_body(n_center) - root_b - neck_b
    neck_b[:2] = 0.0
    head_b[1] = 0.0
    neck_c_b[1] = 0.0

    def mean_len(a, b, sides):
        return float(np.mean([np.linalg.norm(joints[f"{s}_{b}"] - joints[f"{s}_{a}"])
                              for s in sides]))

    skeleton = Skeleton(
        neck=neck_b, head=head_b, neck_center=neck_c_b,
        shoulder=sym("shoulder") - root_b, hip=hip_body - root_b,
        upper_arm_length=mean_len("shoulder", "elbow", sides_arm),
        lower_arm_length=mean_len("elbow", "wrist", sides_arm),
        upper_leg_length=mean_len("hip", "knee", sides_leg),
        lower_leg_length=mean_len("knee", "ankle", sides_leg))
    lengths = {"upper_arm": skeleton.upper_arm_length, "lower_arm": skeleton.lower_arm_length,
               "upper_leg": skeleton.upper_leg_length, "lower_leg": skeleton.lower_leg_length}
    for name, L in lengths.items():  # one a3 for both sides: half the symmetric length
        shapes[name] = dataclasses.replace(shapes[name], a3=0.5 * L)
    model = BodyModel({k: shapes[k] for k in FIT_ORDER}, skeleton, name="acquired")

    pose = np.zeros(N_POSE)
    pose[0:3] = root
    phi, theta, psi = matrix_to_euler_zyz(R_t)
    pose[3], pose[4], pose[5] = np.degrees(theta), np.degrees(phi), np.degrees(psi)
    for (s, arm), ang in angles.items():
        prefix = f"{s}_shoulder" if arm else f"{s}_hip"
        hinge = f"{s}_elbow_flexion" if arm else f"{s}_knee_flexion"
        pose[POSE_INDEX[f"{prefix}_elevation"]] = ang[0]
        pose[POSE_INDEX[f"{prefix}_abduction"]] = ang[1]
        pose[POSE_INDEX[hinge]] = ang[3]
    for s, arm in (("l", True), ("r", True), ("l", False), ("r", False)):
        if (s, arm) not in angles:  # a limb placed nowhere: the other side's angles
            o = "r" if s == "l" else "l"
            j = "shoulder" if arm else "hip"
            hinge = "elbow_flexion" if arm else "knee_flexion"
            for what in ("elevation", "abduction", "twist"):
                pose[POSE_INDEX[f"{s}_{j}_{what}"]] = pose[POSE_INDEX[f"{o}_{j}_{what}"]]
            pose[POSE_INDEX[f"{s}_{hinge}"]] = pose[POSE_INDEX[f"{o}_{hinge}"]]
    fk = model.joints(pose)
    placed = {n: fk[i] for i, n in enumerate(JOINT_NAMES)}
    return model, pose, fits, placed


