"""Scoring pose hypotheses by synthesis and chamfer matching (Figure 3.4).

A :class:`StageEvaluator` scores the states of one search stage of one
person: each state is a pose (the stage's parameters moved by lattice steps
from the stage's origin), synthesized in every camera together with the
other people, and scored by the robust chamfer distance of its units'
contours against the scene edges assigned to those units
(:func:`hiatrack.imaging.score.score_changed`), summed over cameras and over
the stage's units.

Best-first expansion evaluates the neighbours of one parent, each changed in
one parameter. A neighbour that changes a limb parameter moves only that
limb: only its unit is re-scored, the other units' scores are the parent's.
That is exact except where the moved limb starts or stops covering another
unit's outline in some view (an arm in front of the torso hides part of the
torso's contour); those few pixels of the other unit are not re-scored
(``exact=True`` re-synthesizes every unit of the stage for every
neighbour, at several times the cost). A neighbour that changes a torso
parameter moves the whole person, and every unit of the stage is scored.
Either way the hypotheses are synthesized by ``Synthesizer.whole_points``
(every part drawn into a compiled z-buffer per hypothesis and camera, the
whole batch in one compiled call; the outlines of the parts that do not
move are computed once) and scored by
:func:`~hiatrack.imaging.score.score_points` (every camera in one compiled
call per unit); without numba, ``render_whole`` and ``score_changed``.
"""

from __future__ import annotations

import numpy as np

from hiatrack.body.pose import N_PARTS, N_POSE, POSE_INDEX, POSE_NAMES, UNIT_NAMES
from hiatrack.compiled import load_kernels
from hiatrack.imaging.score import score_changed, score_points
from hiatrack.tracking.config import unit_of_parameter

N_UNITS = len(UNIT_NAMES)


#: (elevation, abduction, twist) index triples of the Z-Y-Z rotations: the
#: torso, the shoulders and the hips.
EULER_TRIPLES = tuple((POSE_INDEX[f"{j}_elevation"], POSE_INDEX[f"{j}_abduction"],
                       POSE_INDEX[f"{j}_twist"])
                      for j in ("torso", "l_shoulder", "r_shoulder", "l_hip", "r_hip"))


def canonical_angles(poses) -> np.ndarray:
    """Poses with every negative Euler elevation folded back.

    ``Rz(a) Ry(-e) Rz(t) = Rz(a + 180) Ry(e) Rz(t - 180)`` (eq. 3.3), so a
    lattice state whose elevation steps below zero is the same rotation
    with elevation ``|e|`` and abduction and twist turned by half a turn
    (into [-180, 180)). Near zero elevation — the rest pose of arms and
    legs — abduction and twist are nearly one rotation (gimbal lock), and a
    limb swinging through the vertical (a walking leg) jumps in abduction by
    up to 180 degrees; the fold lets the local search follow it through
    the elevation alone.

    Parameters
    ----------
    poses : (*, 22) float

    Returns
    -------
    (*, 22) float64
    """
    out = np.array(poses, np.float64)
    for e, a, t in EULER_TRIPLES:
        neg = out[..., e] < 0
        if np.any(neg):
            out[..., e] = np.abs(out[..., e])
            out[..., a] = np.where(neg, (out[..., a] + 360.0) % 360.0 - 180.0, out[..., a])
            out[..., t] = np.where(neg, (out[..., t] + 360.0) % 360.0 - 180.0, out[..., t])
    return out


def local_chart_joints(parameters) -> tuple:
    """The Z-Y-Z joints a stage steps in the local chart: those whose
    elevation and abduction are both among ``parameters``.

    Returns
    -------
    tuple of ((3,) int, (3,) int)
        Per joint, the stage columns of its (elevation, abduction, twist)
        (-1 for a twist the stage does not search) and their pose indices.
    """
    parameters = list(parameters)
    out = []
    for triple in EULER_TRIPLES:
        names = [POSE_NAMES[i] for i in triple]
        if names[0] in parameters and names[1] in parameters:
            cols = np.array([parameters.index(n) if n in parameters else -1 for n in names])
            out.append((cols, np.array(triple)))
    return tuple(out)


def step_locally(origin, offsets, joints, *, frames=None) -> np.ndarray:
    """Poses whose chart joints are turned about their own axes.

    ``E = E_0 · exp([δ]×)`` (the Rodrigues rotation of ``δ``) with
    ``δ = (δ_abduction, δ_elevation, δ_twist)`` about the joint's local x,
    y and z axes (z along the limb, or up the torso), ``E_0`` the origin's
    Z-Y-Z rotation (eq. 3.3); back to Euler angles with elevation in
    [0, 180].

    Parameters
    ----------
    origin : (22,) float
    offsets : (M, P) float, degrees
        Lattice offsets ``k η`` of the stage's parameters.
    joints : from :func:`local_chart_joints`
    frames : sequence of (3, 3) float64, optional, keyword-only
        ``E_0`` of every joint, if already computed (:func:`joint_frames`).

    Returns
    -------
    (M, 22) float64
        ``origin`` with every chart joint's three angles replaced (other
        parameters untouched).
    """
    from hiatrack.body.euler import matrix_to_euler_zyz

    offsets = np.atleast_2d(offsets)
    if frames is None:
        frames = joint_frames(origin, joints)
    kern = load_kernels("hiatrack.tracking._kernels")
    if kern is None or not joints:
        return _step_locally_numpy(origin, offsets, joints, frames)
    # The same matrices as the numpy path (hiatrack/tracking/_kernels.py);
    # every joint's angles in one call.
    out = np.repeat(np.asarray(origin, np.float64)[None], len(offsets), axis=0)
    E = kern.chart_rotations(np.ascontiguousarray(offsets, np.float64),
                             np.array([cols for cols, _ in joints], np.int64),
                             np.array(frames, np.float64))
    phi, theta, psi = matrix_to_euler_zyz(E)
    triples = np.array([triple for _, triple in joints])
    out[:, triples[:, 1]] = np.degrees(phi).T
    out[:, triples[:, 0]] = np.degrees(theta).T
    out[:, triples[:, 2]] = np.degrees(psi).T
    return out


def _step_locally_numpy(origin, offsets, joints, frames) -> np.ndarray:
    """:func:`step_locally` by numpy, joint by joint."""
    from hiatrack.body.euler import matrix_to_euler_zyz
    from hiatrack.geometry import rodrigues_to_matrix

    out = np.repeat(np.asarray(origin, np.float64)[None], len(offsets), axis=0)
    for (cols, (e, a, t)), E0 in zip(joints, frames):
        delta = np.zeros((len(offsets), 3))
        delta[:, 1] = offsets[:, cols[0]]
        delta[:, 0] = offsets[:, cols[1]]
        if cols[2] >= 0:
            delta[:, 2] = offsets[:, cols[2]]
        phi, theta, psi = matrix_to_euler_zyz(E0 @ rodrigues_to_matrix(np.radians(delta)))
        out[:, a], out[:, e], out[:, t] = np.degrees(phi), np.degrees(theta), np.degrees(psi)
    return out


def joint_frames(origin, joints) -> list:
    """``E_0`` (3, 3) of every chart joint of :func:`step_locally` at
    ``origin`` (22,): its Z-Y-Z rotation (eq. 3.3)."""
    from hiatrack.body.euler import euler_zyz_to_matrix

    return [euler_zyz_to_matrix(*np.radians([origin[a], origin[e], origin[t]]))
            for _, (e, a, t) in joints]


def unit_scores(synth, scene, poses, person, hypotheses, units, chamfer, *,
                unit: int = 0) -> np.ndarray:
    """(N, len(units)) scores of hypotheses of one unit (default the whole
    person), per unit of ``units`` (sum over cameras of the undirected
    chamfer distance, px), every part redrawn per hypothesis
    (``Synthesizer.whole_points``, or ``render_whole`` without numba)."""
    hypotheses = np.atleast_2d(hypotheses)
    got = synth.whole_points(poses, person, hypotheses, units, unit=unit)
    if got is not None:
        xy, offsets, units = got
        return score_points(xy, offsets, scene, person, units, chamfer)
    views = synth.render_whole(poses, person, hypotheses, units=units, unit=unit)
    return np.stack([score_changed(views[u], scene, person, u, chamfer).total for u in units],
                    axis=1)


class StageEvaluator:
    """The ``evaluate`` callback of :func:`~hiatrack.tracking.search.best_first`
    for one stage of one person.

    Parameters
    ----------
    synth : Synthesizer
    scene : SceneEdges
    poses : (K, 22) float
        Current poses of everybody (the person's is the stage's origin).
    person : int
    stage : SearchStage
    steps : (P,) float
        η of the stage's parameters.
    chamfer : ChamferConfig
    exact : bool, keyword-only
        Re-synthesize and re-score every unit of the stage for every state
        (see the module docstring).
    rotations : {"local", "euler"}, keyword-only
        How lattice steps move the Z-Y-Z joints whose elevation and
        abduction the stage searches (:class:`~hiatrack.tracking.config.SearchConfig`):
        small rotations about the joint's own axes (:func:`step_locally`),
        or added to the Euler angles.
    """

    def __init__(self, synth, scene, poses, person, stage, steps, chamfer, *,
                 exact: bool = False, rotations: str = "local"):
        self.exact = bool(exact)
        self.synth = synth
        self.scene = scene
        self.poses = np.array(poses, np.float64)
        self.person = int(person)
        self.index = stage.indices
        self.steps = np.asarray(steps, np.float64)
        self.units = stage.units
        self.param_unit = np.array([unit_of_parameter(p) for p in stage.parameters])
        self.chamfer = chamfer
        self.chart = local_chart_joints(stage.parameters) if rotations == "local" else ()
        self._additive = np.ones(len(self.index), bool)
        for cols, _ in self.chart:
            self._additive[cols[cols >= 0]] = False
        self.origin = self.poses[person]
        self.evaluations = 0

    @property
    def origin(self) -> np.ndarray:
        """(22,) the pose of state 0; setting it forgets every state's pose
        and score."""
        return self._origin

    @origin.setter
    def origin(self, pose):
        self._origin = np.array(pose, np.float64)
        self._scores: dict = {}
        self._poses: dict = {}   # pose of each state asked for
        self._frames = joint_frames(self._origin, self.chart)

    def pose_of(self, states) -> np.ndarray:
        """(M, 22) poses of lattice states (M, P): chart joints turned
        locally (:func:`step_locally`), other parameters moved by
        ``k η``, negative elevations folded (:func:`canonical_angles`).
        Each state's pose is kept (the search asks for it when it checks
        the limits, evaluates and expands the state; rows do not depend on
        their batch)."""
        states = np.atleast_2d(np.asarray(states, np.int64))
        keys = [s.tobytes() for s in states]
        todo = [i for i, k in enumerate(keys) if k not in self._poses]
        if todo:
            for i, pose in zip(todo, self._poses_of(states[todo])):
                self._poses[keys[i]] = pose
        return np.stack([self._poses[k] for k in keys])

    def _poses_of(self, states) -> np.ndarray:
        offsets = states * self.steps
        if self.chart:
            out = step_locally(self.origin, offsets, self.chart, frames=self._frames)
        else:
            out = np.repeat(self.origin[None], len(states), axis=0)
        add = self.index[self._additive]
        out[:, add] += offsets[:, self._additive]
        return canonical_angles(out)

    def _base(self, pose):
        base = self.poses.copy()
        base[self.person] = pose
        return base

    def __call__(self, parent, children) -> np.ndarray:
        children = np.atleast_2d(np.asarray(children, np.int64))
        hyp = self.pose_of(children)
        self.evaluations += len(children)
        if parent is None or self.exact:
            per_unit = unit_scores(self.synth, self.scene, self._base(hyp[0]), self.person, hyp,
                                   self.units, self.chamfer)
        else:
            parent = np.asarray(parent, np.int64)
            parent_pose = self.pose_of(parent)[0]
            per_unit = np.repeat(self._scores[parent.tobytes()][None], len(children), axis=0)
            changed = np.argmax(np.abs(children - parent), axis=1)
            groups = self.param_unit[changed]
            base = self._base(parent_pose)
            for u in np.unique(groups):
                sel = np.flatnonzero(groups == u)
                if u == 0:
                    per_unit[sel] = unit_scores(self.synth, self.scene, base, self.person,
                                                hyp[sel], self.units, self.chamfer)
                else:
                    col = self.units.index(int(u))
                    per_unit[sel, col] = unit_scores(self.synth, self.scene, base, self.person,
                                                     hyp[sel], (int(u),), self.chamfer,
                                                     unit=int(u))[:, 0]
        for c, s in zip(children, per_unit):
            self._scores[c.tobytes()] = s
        return per_unit.sum(axis=1)


def final_scores(synth, scene, poses, chamfer) -> np.ndarray:
    """(K,) score of every person's pose: the mean over units and cameras of
    the undirected chamfer distance, px (the track's ``score``)."""
    poses = np.asarray(poses, np.float64).reshape(-1, N_POSE)
    out = np.empty(len(poses))
    units = tuple(range(N_UNITS))
    for k in range(len(poses)):
        per_unit = unit_scores(synth, scene, poses, k, poses[k][None], units, chamfer)[0]
        out[k] = per_unit.sum() / (N_UNITS * scene.n_cameras)
    return out


def silhouette_overlap(views, masks, n_people: int) -> np.ndarray:
    """(K,) how well each person's synthesized silhouette covers the
    foreground: the intersection over union of the two, averaged over the
    cameras.

    With several people, person *i*'s share of the foreground is the
    foreground under its own silhouette plus the foreground that nobody's
    silhouette covers and that lies nearer to *i*'s silhouette than to
    anybody else's; the foreground under the others' silhouettes is theirs.
    With one person this is the plain intersection over union.

    Parameters
    ----------
    views : sequence of SynthView
        Everybody synthesized together, one view per camera.
    masks : sequence of (H, W) bool
        The foreground of each camera.
    n_people : int

    Returns
    -------
    (K,) float64 in [0, 1]; 0 for a person seen by no camera.
    """
    import cv2

    sums = np.zeros(n_people)
    seen = np.zeros(n_people)
    for view, mask in zip(views, masks):
        mask = np.asarray(mask, bool)
        person = np.where(view.labels > 0, (view.labels.astype(np.int64) - 1) // N_PARTS, -1)
        unexplained = mask & (person < 0)
        if n_people > 1:
            dist = np.stack([cv2.distanceTransform((person != k).astype(np.uint8), cv2.DIST_L2, 3)
                             for k in range(n_people)])
            nearest = np.argmin(dist, axis=0)
        for k in range(n_people):
            own = person == k
            area = int(own.sum())
            if not area:
                continue
            free = unexplained if n_people == 1 else unexplained & (nearest == k)
            sums[k] += (own & mask).sum() / (area + free.sum())
            seen[k] += 1
    return np.divide(sums, seen, out=np.zeros(n_people), where=seen > 0)
