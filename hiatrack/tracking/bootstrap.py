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
   corners of a room (as in §3.7), so the best direction and its three
   quarter turns are all kept as candidates;
6. the limbs by a coarse grid over each limb's 4 angles within the joint
   limits (each limb scored on its own edges, all grid poses of a limb in
   one batch), for every facing candidate; the candidate whose limbs fit
   best wins.

The tracker then refines the result with its ordinary decomposed search.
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
            "shoulder_twist": (-90, -45, 0, 45, 90),
            "elbow_flexion": (0, 45, 90, 135)}
LEG_GRID = {"hip_elevation": (0, 15, 30, 45, 60, 90),
            "hip_abduction": (-30, -15, 0, 15, 30, 90, 180),
            "hip_twist": (0,),
            "knee_flexion": (0, 30, 60, 90)}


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
    """

    pose: np.ndarray | None
    status: str
    views: tuple = ()
    evaluations: int = 0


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
                     limits=None, chamfer=None, rng=None, scene_for=None) -> Bootstrap:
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
        if units is None:
            views = synth.render_changed(base, person, unit, hyp)
            return score_changed(views, scene, person, UNIT_NAMES.index(unit), chamfer).total
        views = synth.render_changed_units(base, person, 0, hyp, units=units)
        return sum(score_changed(views[u], scene, person, u, chamfer).total for u in units)

    # Torso twist over the full circle, limbs at rest.
    twists = np.arange(-180.0, 180.0, 15.0)
    hyp = np.repeat(pose[None], len(twists), axis=0)
    hyp[:, POSE_INDEX["torso_twist"]] = twists
    twist_scores = scored(hyp, "torso_head", units=(0, 1, 2))
    best = twists[int(np.argmin(twist_scores))]
    candidates = []
    twist_scene = scene
    for turn in (0.0, 90.0, 180.0, 270.0):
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
    total, best_pose = min(candidates, key=lambda c: c[0])
    return Bootstrap(best_pose, "ok", used, evaluations)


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
