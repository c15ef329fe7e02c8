"""Bootstrap: a first pose from the images alone (§3.4 "Initialization").

For one person standing upright, not overlapping others, against the
background:

1. the foreground region of every view (background subtraction);
2. its robust major axis by iterated PCA (eq. 3.15) — the axis of the
   torso-head configuration with the legs below it;
3. the 3-D body axis from the two views whose image-axis planes meet at the
   widest angle (:func:`~hiatrack.imaging.axis.triangulate_axis`), with its
   3-D end points (feet and top of the head);
4. the torso: elevation and abduction from the axis direction; the root on
   the axis below the top of the head by the model's own head-top height
   (the dissertation uses "a simple histogram technique" for the head's
   position along the axis; the top end point of the triangulated
   foreground axis serves the same purpose here, and the search refines
   it);
5. the torso twist by a scan over the full circle (every 15 degrees) scored
   on the torso and arm edges with the limbs at rest. The torso's outline
   hardly changes under a quarter turn when the cameras stand in the
   corners of a room (as in §3.7), and the scan's best is often 45 degrees
   off, so the best direction and its turns by every 45 degrees are all
   kept as candidates;
6. the limbs by a coarse grid over each limb's 4 angles within the joint
   limits (each limb scored on its own edges, all grid poses of a limb in
   one batch), for every facing candidate.

The tracker (:meth:`~hiatrack.tracking.tracker.Tracker.bootstrap`) ranks the
candidates by their whole-body score and refines the best two by its
decomposed search: front and back fit about equally well until elbows and
knees are bent. With several people, :func:`locate_people` finds them on
the floor and :func:`split_foreground` gives each its share of every view's
foreground first.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from hiatrack.body.pose import POSE_INDEX, UNIT_NAMES, UNIT_PARAMETERS, rest_pose
from hiatrack.imaging.score import score_changed

#: Coarse grids of the limb search: values per parameter (degrees).
ARM_GRID = {"shoulder_elevation": (0, 30, 60, 90, 120, 150, 180),
            "shoulder_abduction": (-45, 0, 45, 90, 135, 180),
            "shoulder_twist": (-90, 0, 90),
            "elbow_flexion": (0, 45, 90, 135)}
LEG_GRID = {"hip_elevation": (0, 15, 30, 45, 60, 90),
            "hip_abduction": (-30, -15, 0, 15, 30, 90, 180),
            "hip_twist": (0,),
            "knee_flexion": (0, 30, 60, 90)}

#: Facing candidates: the twist scan's best turned by these (degrees).
FACING_TURNS = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)

#: Hypotheses per call of the synthesis when scoring candidates (bounds the
#: kernel's inputs: 64 hypotheses in 4 cameras hold about 5 MB of outlines).
_CHUNK = 64


@dataclasses.dataclass(frozen=True)
class Bootstrap:
    """Outcome of the bootstrap of one person.

    Attributes
    ----------
    pose : (22,) float64 or None
    status : str
        ``"ok"``; ``"no_foreground"`` (fewer than two views with an axis);
        ``"degenerate"`` (no pair of views gives a 3-D axis).
    views : tuple of (int, int)
        The two cameras used.
    evaluations : int
    candidates : tuple of (22,) float64
        Every facing candidate with its limbs fitted, best limb fit first
        (``pose`` is the first).
    """

    pose: np.ndarray | None
    status: str
    views: tuple = ()
    evaluations: int = 0
    candidates: tuple = ()


def head_top_height(model) -> float:
    """Height (mm) of the top of the head above the root at rest."""
    vertices = model.mesh_arrays(rest_pose())[0]
    return float(vertices[:, 2].max())


def torso_from_axis(axis3d, model) -> np.ndarray:
    """Root position and torso elevation/abduction of a rest pose placed on a
    3-D body axis (twist 0, limbs at rest)."""
    d = axis3d.direction
    top = axis3d.endpoints[1]
    pose = rest_pose(tuple(top - d * head_top_height(model)))
    elevation = float(np.degrees(np.arccos(np.clip(d[2], -1.0, 1.0))))
    pose[POSE_INDEX["torso_elevation"]] = elevation
    pose[POSE_INDEX["torso_abduction"]] = (float(np.degrees(np.arctan2(d[1], d[0])))
                                           if elevation > 1e-6 else 0.0)
    return pose


def _limb_grid(side: str, unit: str, limits) -> np.ndarray:
    grid = ARM_GRID if unit.endswith("arm") else LEG_GRID
    names = [f"{side}_{k}" for k in grid]
    combos = np.array(list(itertools.product(*grid.values())), np.float64)
    lo = np.array([limits[n].low for n in names])
    hi = np.array([limits[n].high for n in names])
    return combos[np.all((combos >= lo) & (combos <= hi), axis=1)]


def bootstrap_person(analyses, cameras, model, synth, scene, *, person: int = 0, poses=None,
                     limits=None, chamfer=None, rng=None, scene_for=None,
                     turns=FACING_TURNS) -> Bootstrap:
    """A first pose of one person (see the module docstring).

    Parameters
    ----------
    analyses : sequence of ViewAnalysis
        Every camera's image analysis (the foreground is used).
    cameras : sequence of Camera
    model : BodyModel
    synth : Synthesizer
    scene : SceneEdges
        Scene edges for scoring, per unit (from an analysis with a rough
        prediction, e.g. the torso placed on the axis).
    person : int, keyword-only
    poses : (K, 22), optional, keyword-only
        Everybody's current poses (the others stay there).
    limits : JointLimits, keyword-only
    chamfer : ChamferConfig, keyword-only
    rng : np.random.Generator, keyword-only
    scene_for : callable, optional, keyword-only
        ``scene_for(poses (K, 22)) -> SceneEdges``: the scene edges assigned
        with these poses as the prediction; used per facing candidate for
        the limbs (else ``scene`` throughout).
    """
    from hiatrack.body.limits import DEFAULT_LIMITS
    from hiatrack.imaging.chamfer import DEFAULT_CHAMFER

    limits = DEFAULT_LIMITS if limits is None else limits
    chamfer = DEFAULT_CHAMFER if chamfer is None else chamfer
    rng = np.random.default_rng(0) if rng is None else rng
    torso = torso_axis(analyses, cameras, rng=rng)
    if torso.pose is None:
        return torso
    axis3d, used = torso.pose, torso.views
    pose = torso_from_axis(axis3d, model)
    others = (np.repeat(pose[None], person + 1, axis=0) if poses is None
              else np.array(poses, np.float64))
    others[person] = pose
    evaluations = 0

    def scored(hyp, unit, units=None):
        nonlocal evaluations
        evaluations += len(hyp)
        base = others.copy()
        base[person] = hyp[0]
        out = []
        for at in range(0, len(hyp), _CHUNK):     # the compiled synthesis, in chunks
            part = hyp[at:at + _CHUNK]
            if units is None:
                u = UNIT_NAMES.index(unit)
                views = synth.render_whole(base, person, part, unit=u)
                out.append(score_changed(views[u], scene, person, u, chamfer).total)
            else:
                views = synth.render_whole(base, person, part, units=units)
                out.append(sum(score_changed(views[u], scene, person, u, chamfer).total
                               for u in units))
        return np.concatenate(out)

    # Torso twist over the full circle, limbs at rest.
    twists = np.arange(-180.0, 180.0, 15.0)
    hyp = np.repeat(pose[None], len(twists), axis=0)
    hyp[:, POSE_INDEX["torso_twist"]] = twists
    twist_scores = scored(hyp, "torso_head", units=(0, 1, 2))
    best = twists[int(np.argmin(twist_scores))]
    candidates = []
    twist_scene = scene
    for turn in turns:
        twist = (best + turn + 180.0) % 360.0 - 180.0
        cand = pose.copy()
        cand[POSE_INDEX["torso_twist"]] = twist
        if scene_for is not None:
            # Edges assigned to the limbs of this facing direction (limbs at
            # rest): which arm an edge is nearest depends on the facing.
            base = others.copy()
            base[person] = cand
            scene = scene_for(base)
        total = 0.0
        for unit in ("l_arm", "r_arm", "l_leg", "r_leg"):
            side = unit[0]
            grid = _limb_grid(side, unit, limits)
            idx = [POSE_INDEX[n] for n in UNIT_PARAMETERS[unit]]
            hyp = np.repeat(cand[None], len(grid), axis=0)
            hyp[:, idx] = grid
            s = scored(hyp, unit)
            k = int(np.argmin(s))
            cand[idx] = grid[k]
            total += float(s[k])
        candidates.append((total, cand))
        import logging
        logging.getLogger(__name__).debug("bootstrap: twist %.0f limbs %.2f", twist, total)
    scene = twist_scene
    candidates.sort(key=lambda c: c[0])
    return Bootstrap(candidates[0][1], "ok", used, evaluations,
                     tuple(c[1] for c in candidates))


def torso_axis(analyses, cameras, *, rng=None, min_angle_deg: float = 10.0) -> Bootstrap:
    """The 3-D body axis from the views' foreground axes (steps 1–3).

    Returns
    -------
    Bootstrap
        With ``pose`` holding the :class:`~hiatrack.imaging.axis.Axis3D`
        (or None), ``views`` the two camera indices used.
    """
    from hiatrack.imaging.axis import robust_axis, triangulate_axis

    rng = np.random.default_rng(0) if rng is None else rng
    fits = []
    for a in analyses:
        fit = robust_axis(a.foreground.mask, rng=rng)
        fits.append(fit if fit.ok else None)
    ok = [i for i, f in enumerate(fits) if f is not None]
    if len(ok) < 2:
        return Bootstrap(None, "no_foreground")
    best = None
    for i, j in itertools.combinations(ok, 2):
        ax = triangulate_axis(cameras[i], fits[i].endpoints(), cameras[j], fits[j].endpoints(),
                              min_angle_deg=min_angle_deg)
        if ax.ok and (best is None or ax.angle_deg > best[0].angle_deg):
            best = (ax, (i, j))
    if best is None:
        return Bootstrap(None, "degenerate")
    return Bootstrap(best[0], "ok", best[1])


@dataclasses.dataclass(frozen=True)
class PeopleOnFloor:
    """Where people stand, from the views' foreground (:func:`locate_people`).

    Attributes
    ----------
    positions : (K, 2) float64, mm
        Floor positions (x, y), best first.
    support : (K,) float64
        Mean share of each person's column points that fall on foreground,
        over the cameras that see them (1: foreground everywhere).
    """

    positions: np.ndarray
    support: np.ndarray


def _columns(positions, height_mm: float, radius_mm: float) -> np.ndarray:
    """(G, S, 3) sample points of upright person-sized columns on the floor."""
    heights = np.linspace(0.08, 0.92, 10) * height_mm
    angles = np.linspace(0.0, 2 * np.pi, 4, endpoint=False)
    ring = np.concatenate([[[0.0, 0.0]], radius_mm * np.stack([np.cos(angles),
                                                               np.sin(angles)], 1)])
    offsets = np.array([[dx, dy, z] for z in heights for dx, dy in ring])  # (S, 3)
    pos = np.asarray(positions, np.float64)
    return np.concatenate([pos, np.zeros((len(pos), 1))], 1)[:, None, :] + offsets[None]


def _support(masks, cameras, points) -> np.ndarray:
    """(G,) mean over the cameras that see a column of its share of points on
    foreground (columns seen by fewer than two cameras get 0)."""
    G, S, _ = points.shape
    hits = np.zeros(G)
    seen = np.zeros(G)
    flat = points.reshape(-1, 3)
    for mask, cam in zip(masks, cameras):
        h, w = mask.shape
        depth = cam.world_to_camera(flat)[:, 2]
        px = np.rint(cam.project(flat)).astype(np.int64)
        inside = (depth > 0) & (px[:, 0] >= 0) & (px[:, 0] < w) & (px[:, 1] >= 0) & (px[:, 1] < h)
        on = np.zeros(len(flat), bool)
        on[inside] = mask[px[inside, 1], px[inside, 0]]
        inside = inside.reshape(G, S)
        visible = inside.mean(axis=1) > 0.8
        share = on.reshape(G, S).sum(axis=1) / np.maximum(inside.sum(axis=1), 1)
        hits += np.where(visible, share, 0.0)
        seen += visible
    return np.where(seen >= 2, hits / np.maximum(seen, 1), 0.0)


def locate_people(masks, cameras, n_people: int, *, height_mm: float = 1700.0,
                  radius_mm: float = 100.0, cell_mm: float = 100.0, fine_mm: float = 25.0,
                  separation_mm: float = 450.0) -> PeopleOnFloor:
    """Floor positions of ``n_people`` upright people from foreground masks.

    Upright person-sized columns (points on the vertical axis and on a ring
    of ``radius_mm`` around it, from the floor to ``height_mm``) are placed
    on a floor grid of ``cell_mm`` over the cameras' footprint; a column's
    support is the share of its points that project onto foreground,
    averaged over the cameras that see it. The best columns at least
    ``separation_mm`` apart are the people, each refined on a ``fine_mm``
    grid around it. The floor is z = 0 of the world (FORMATS.md: a floor
    frame).

    Parameters
    ----------
    masks : sequence of (H, W) bool
        Foreground per camera.
    cameras : sequence of Camera
    n_people : int

    Returns
    -------
    PeopleOnFloor
        Fewer than ``n_people`` rows if fewer columns have any support.
    """
    centers = np.array([c.center for c in cameras])
    lo, hi = centers[:, :2].min(axis=0), centers[:, :2].max(axis=0)
    if np.any(hi - lo < cell_mm):  # cameras in a line: a square around them
        mid, half = 0.5 * (lo + hi), 0.5 * max(float(np.max(hi - lo)), 4000.0)
        lo, hi = mid - half, mid + half
    xs = np.arange(lo[0], hi[0] + 1e-9, cell_mm)
    ys = np.arange(lo[1], hi[1] + 1e-9, cell_mm)
    grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    support = _support(masks, cameras, _columns(grid, height_mm, radius_mm))
    order = np.argsort(-support, kind="stable")
    chosen = []
    for g in order:
        if support[g] <= 0 or len(chosen) == n_people:
            break
        if all(np.hypot(*(grid[g] - grid[c])) >= separation_mm for c in chosen):
            chosen.append(g)
    fine = np.arange(-cell_mm, cell_mm + 1e-9, fine_mm)
    local = np.stack(np.meshgrid(fine, fine, indexing="ij"), -1).reshape(-1, 2)
    positions, best = [], []
    for g in chosen:
        cand = grid[g] + local
        s = _support(masks, cameras, _columns(cand, height_mm, radius_mm))
        top = np.flatnonzero(s >= s.max() - 1e-9)
        positions.append(cand[top].mean(axis=0))  # the middle of a plateau
        best.append(float(s.max()))
    return PeopleOnFloor(np.array(positions).reshape(-1, 2), np.array(best))


def split_foreground(masks, cameras, positions, *, height_mm: float = 1700.0) -> list:
    """Each camera's foreground split between people: a pixel goes to the
    person whose projected vertical axis (floor to ``height_mm``) is nearest
    in the image.

    Returns
    -------
    list (per person) of list (per camera) of (H, W) bool
    """
    out = [[] for _ in positions]
    for mask, cam in zip(masks, cameras):
        ys, xs = np.nonzero(mask)
        pix = np.stack([xs, ys], 1).astype(np.float64)
        dist = []
        for p in positions:
            ends = cam.project(np.array([[p[0], p[1], 0.0], [p[0], p[1], height_mm]]))
            a, b = ends
            ab = b - a
            s = np.clip(((pix - a) @ ab) / max(float(ab @ ab), 1e-9), 0.0, 1.0)
            dist.append(np.linalg.norm(pix - (a + s[:, None] * ab), axis=1))
        owner = np.argmin(np.stack(dist), axis=0) if dist else np.zeros(0, int)
        for k in range(len(positions)):
            m = np.zeros_like(mask, dtype=bool)
            sel = owner == k
            m[ys[sel], xs[sel]] = True
            out[k].append(m)
    return out


def with_foreground(analyses, masks) -> list:
    """Analyses whose foreground masks are replaced (for one person's
    bootstrap)."""
    out = []
    for a, m in zip(analyses, masks):
        m = np.asarray(m, bool).copy()
        out.append(dataclasses.replace(a, foreground=dataclasses.replace(a.foreground, mask=m)))
    return out
