"""The tracking cycle of Figure 3.1: predict → synthesize → image analysis →
state estimation, frame by frame (§3.2, §3.4, §3.5).

Per frame:

1. prediction of every person's pose (:func:`~hiatrack.tracking.predict.predict`);
2. synthesis of the predicted poses in every camera, and the image analysis
   of every view guided by it (:func:`~hiatrack.imaging.analysis.analyze_view`):
   scene edges assigned to each person's body units;
3. state estimation: for person 1 … K in turn (people before at their best
   pose, people after at their prediction, all synthesized together so that
   occlusion between people is modelled), the stages of the search-space
   decomposition in order (eq. 3.12–3.14), each a best-first search
   (eq. 3.11) over its parameters scored on its units' edges;
4. the lost-track test: a person whose final score is too high (absolute,
   or against its recent scores) is bootstrapped again
   (:mod:`~hiatrack.tracking.bootstrap`) and searched from there; the better
   of the two fits is kept, with status 1 (re-initialized) or 2 (lost).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.body.pose import N_POSE
from hiatrack.errors import HiatrackError
from hiatrack.tracking.config import TrackConfig
from hiatrack.tracking.evaluate import StageEvaluator, final_scores
from hiatrack.tracking.search import best_first

TRACKED, INITIALIZED, LOST = 0, 1, 2


@dataclasses.dataclass(frozen=True)
class FrameEstimate:
    """One frame's result.

    Attributes
    ----------
    poses : (K, 22) float64
    scores : (K,) float64, px
        Mean undirected chamfer distance per unit and camera.
    status : (K,) int8
        0 tracked, 1 (re)initialized, 2 lost.
    evaluations : (K,) int64
        Hypotheses evaluated.
    predicted : (K, 22) float64
    analyses : tuple of ViewAnalysis
        The image analysis of every camera (guided by the prediction).
    predicted_views : tuple of SynthView
    """

    poses: np.ndarray
    scores: np.ndarray
    status: np.ndarray
    evaluations: np.ndarray
    predicted: np.ndarray
    analyses: tuple
    predicted_views: tuple


class Tracker:
    """Whole-body 3-D pose tracking of K people in a calibrated rig.

    Parameters
    ----------
    models : BodyModel or sequence of BodyModel
        The body (everybody), or one per person.
    cameras : sequence of Camera
    config : TrackConfig, optional
    limits : JointLimits, optional
        Physically possible poses (default Table 3.1).
    n_people : int
    """

    def __init__(self, models, cameras, config: TrackConfig | None = None, *, limits=None,
                 n_people: int = 1):
        from hiatrack.body.limits import DEFAULT_LIMITS
        from hiatrack.render.synthesis import Synthesizer

        self.models = tuple(models) if isinstance(models, (list, tuple)) else (models,)
        if len(self.models) not in (1, n_people):
            raise HiatrackError(f"{len(self.models)} body models for {n_people} people")
        self.cameras = tuple(cameras)
        self.config = TrackConfig() if config is None else config
        self.limits = DEFAULT_LIMITS if limits is None else limits
        self.n_people = int(n_people)
        self.synth = Synthesizer(list(self.models) if len(self.models) > 1 else self.models[0],
                                 self.cameras)

    def model(self, person: int):
        return self.models[person if len(self.models) > 1 else 0]

    # -- steps ---------------------------------------------------------------
    def analyze(self, images, backgrounds, poses):
        """Image analysis of every view guided by ``poses`` (K, 22).

        Returns
        -------
        analyses : list of ViewAnalysis
        scene : SceneEdges
        views : list of SynthView
        """
        from hiatrack.imaging.analysis import analyze_view, scene_edges

        views = self.synth.render(poses)
        analyses = [analyze_view(img, bg, self.config.analysis, predicted=v, camera=cam.name)
                    for img, bg, v, cam in zip(images, backgrounds, views, self.cameras)]
        return analyses, scene_edges(analyses, metric=self.config.analysis.metric), views

    def search(self, scene, poses, person: int, *, stages=None, search=None):
        """The decomposed best-first search of one person (eq. 3.11–3.14).

        Parameters
        ----------
        scene : SceneEdges
        poses : (K, 22) float
            Everybody's current poses; ``person``'s is the prediction.
        person : int
        stages : sequence of SearchStage, optional
        search : SearchConfig, optional

        Returns
        -------
        pose : (22,) float64
        evaluations : int
        """
        search = self.config.search if search is None else search
        stages = search.stages if stages is None else stages
        poses = np.array(poses, np.float64)
        evaluations = 0
        for stage in stages:
            steps = np.array([search.step_of(p) for p in stage.parameters])
            bounds = np.array([search.bound_of(p) for p in stage.parameters])
            k = np.floor(bounds / steps + 1e-9).astype(np.int64)
            ev = StageEvaluator(self.synth, scene, poses, person, stage, steps,
                                self.config.chamfer)
            valid = lambda states, ev=ev: self.limits.contains(ev.pose_of(states))  # noqa: E731
            # A prediction outside the limits (e.g. extrapolated) is clipped first.
            ev.origin = self.limits.clip(ev.origin)
            result = best_first(ev, len(steps), -k, k, stage.budget, valid=valid)
            poses[person] = ev.pose_of(result.best)[0]
            evaluations += result.evaluations
        return poses[person], evaluations

    def bootstrap(self, images, backgrounds, poses, person: int = 0, *, rng=None):
        """Bootstrap one person from the images (§3.4 "Initialization"), then
        refine by the decomposed search.

        Returns
        -------
        pose : (22,) float64 or None (no usable foreground axes)
        evaluations : int
        status : str
        """
        from hiatrack.imaging.analysis import analyze_view
        from hiatrack.tracking.bootstrap import bootstrap_person, torso_axis, torso_from_axis

        rng = np.random.default_rng(0) if rng is None else rng
        plain = [analyze_view(img, bg, self.config.analysis, camera=cam.name)
                 for img, bg, cam in zip(images, backgrounds, self.cameras)]
        axis = torso_axis(plain, self.cameras, rng=rng)
        if axis.pose is None:
            return None, 0, axis.status
        poses = np.array(poses, np.float64).reshape(-1, N_POSE)
        rough = poses.copy()
        rough[person] = torso_from_axis(axis.pose, self.model(person))
        # Scene edges assigned with the rough torso (limbs at rest) as the
        # prediction: generous filtering so that raised limbs' edges survive.
        relaxed = dataclasses.replace(self.config.analysis, filter_threshold_px=60.0,
                                      assignment_ratio=0.5)
        from hiatrack.imaging.analysis import scene_edges

        def scene_for(guess):
            views = self.synth.render(guess)
            return scene_edges([analyze_view(img, bg, relaxed, predicted=v, camera=cam.name)
                                for img, bg, v, cam in zip(images, backgrounds, views,
                                                           self.cameras)])

        boot = bootstrap_person(plain, self.cameras, self.model(person), self.synth,
                                scene_for(rough), person=person, poses=rough,
                                limits=self.limits, chamfer=self.config.chamfer, rng=rng,
                                scene_for=scene_for)
        if boot.pose is None:
            return None, boot.evaluations, boot.status
        rough[person] = boot.pose
        # Re-analyse with the bootstrap pose, then the ordinary search.
        _, scene, _ = self.analyze(images, backgrounds, rough)
        pose, n = self.search(scene, rough, person)
        return pose, boot.evaluations + n, "ok"

    def step(self, images, backgrounds, predicted, recent_scores=None) -> FrameEstimate:
        """Track one frame from a prediction.

        Parameters
        ----------
        images, backgrounds : sequence of (H, W, 3) uint8, one per camera
        predicted : (K, 22) float
        recent_scores : sequence of (n,) float per person, optional
            Scores of the person's recent tracked frames (lost test).
        """
        predicted = np.array(predicted, np.float64).reshape(self.n_people, N_POSE)
        analyses, scene, views = self.analyze(images, backgrounds, predicted)
        poses = predicted.copy()
        evaluations = np.zeros(self.n_people, np.int64)
        for person in range(self.n_people):
            poses[person], evaluations[person] = self.search(scene, poses, person)
        scores = final_scores(self.synth, scene, poses, self.config.chamfer)
        status = np.zeros(self.n_people, np.int8)
        lost = self.config.lost
        for person in range(self.n_people):
            recent = [] if recent_scores is None else list(recent_scores[person])
            if not lost.enabled or not self._is_lost(scores[person], recent):
                continue
            status[person] = LOST
            if self.n_people > 1:
                continue  # the bootstrap handles people who do not overlap only
            pose, n, how = self.bootstrap(images, backgrounds, poses, person)
            evaluations[person] += n
            if pose is None:
                continue
            trial = poses.copy()
            trial[person] = pose
            _, scene2, _ = self.analyze(images, backgrounds, trial)
            s2 = final_scores(self.synth, scene2, trial, self.config.chamfer)[person]
            if s2 < scores[person]:
                poses, scores[person] = trial, s2
                status[person] = INITIALIZED if not self._is_lost(s2, recent) else LOST
        return FrameEstimate(poses, scores, status, evaluations, predicted, tuple(analyses),
                             tuple(views))

    def _is_lost(self, score: float, recent) -> bool:
        lost = self.config.lost
        if score > lost.score_px:
            return True
        recent = [s for s in recent if np.isfinite(s)][-lost.window:]
        return bool(recent) and score > lost.ratio * float(np.median(recent))
