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
4. the lost-track test: a person whose final score is too high, or whose
   silhouette covers too little of the foreground (absolute, or against its
   recent frames), is bootstrapped again
   (:mod:`~hiatrack.tracking.bootstrap`) and searched from there; the better
   of the two fits is kept, with status 1 (re-initialized) or 2 (lost).
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from hiatrack.body.pose import N_POSE, POSE_INDEX, rest_pose
from hiatrack.errors import HiatrackError
from hiatrack.imaging.distance import MapCache
from hiatrack.tracking.config import SearchStage, TrackConfig
from hiatrack.tracking.evaluate import StageEvaluator, final_scores
from hiatrack.tracking.search import best_first

TRACKED, INITIALIZED, LOST = 0, 1, 2

#: Turns (degrees of torso twist) of :meth:`Tracker.bootstrap_people`'s
#: facing check.
PEOPLE_FACING_TURNS = (90.0, 180.0, 270.0)
#: A re-bootstrap keeps the facing candidates within this many degrees of
#: the lost fit's facing (:meth:`Tracker.bootstrap`).
REBOOT_FACING_DEG = 90.0
#: The fine refinement of :meth:`Tracker.facing_check`: coarse-to-fine
#: passes and the budgets' factor.
FINE_PASSES, FINE_BUDGET = 4, 2.0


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
    overlaps : (K,) float64 or None
        Silhouette overlap of every person's pose with the foreground
        (:func:`~hiatrack.tracking.evaluate.silhouette_overlap`).
    """

    poses: np.ndarray
    scores: np.ndarray
    status: np.ndarray
    evaluations: np.ndarray
    predicted: np.ndarray
    analyses: tuple
    predicted_views: tuple
    overlaps: np.ndarray | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class FacingAlternative:
    """The other facing of a person's facing check: its pose, its fine
    score and the winner's."""

    person: int
    pose: np.ndarray
    score: float
    best_score: float


def facing_angle_deg(a, b) -> float:
    """Angle (degrees) between the torso's forward directions of two poses."""
    from hiatrack.body.euler import euler_zyz_to_matrix

    i = [POSE_INDEX[n] for n in ("torso_abduction", "torso_elevation", "torso_twist")]
    fa, fb = (euler_zyz_to_matrix(*np.radians(np.asarray(p, np.float64)[i]))[:, 0]
              for p in (a, b))
    return float(np.degrees(np.arccos(np.clip(fa @ fb, -1.0, 1.0))))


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
        # Distance maps by their points: a frame's re-analyses share most.
        self._maps = MapCache()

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
        analyses = [analyze_view(img, bg, self.config.analysis, predicted=v, camera=cam.name,
                                 maps=self._maps)
                    for img, bg, v, cam in zip(images, backgrounds, views, self.cameras)]
        return analyses, scene_edges(analyses, metric=self.config.analysis.metric,
                                     maps=self._maps), views

    def reanalyze(self, analyses, poses, *, views=None):
        """The filtering and assignment of ``analyses`` redone for ``poses``
        (K, 22), on the same edges and foreground (``views``: their
        synthesized views, if already rendered).

        Returns
        -------
        analyses : list of ViewAnalysis
        scene : SceneEdges
        """
        from hiatrack.imaging.analysis import reassign, scene_edges

        views = self.synth.render(poses) if views is None else views
        analyses = [reassign(a, v, self.config.analysis, maps=self._maps)
                    for a, v in zip(analyses, views)]
        return analyses, scene_edges(analyses, metric=self.config.analysis.metric,
                                     maps=self._maps)

    def search(self, scene, poses, person: int, *, stages=None, search=None, analyses=None):
        """The decomposed best-first search of one person (eq. 3.11–3.14).

        Parameters
        ----------
        scene : SceneEdges
        poses : (K, 22) float
            Everybody's current poses; ``person``'s is the prediction.
        person : int
        stages : sequence of SearchStage, optional
        search : SearchConfig, optional
        analyses : sequence of ViewAnalysis, optional
            The views ``scene`` came from; with ``search.reassign`` their
            edges are re-assigned with the pose found so far before every
            stage after the first.

        Returns
        -------
        pose : (22,) float64
        evaluations : int
        """
        search = self.config.search if search is None else search
        stages = search.stages if stages is None else stages
        poses = np.array(poses, np.float64)
        evaluations = 0
        for i, stage in enumerate(tuple(stages) * search.passes):
            if i and analyses is not None and search.reassign:
                analyses, scene = self.reanalyze(analyses, poses)
            run = i // len(stages)
            scale = search.refine ** run
            budget = max(1, stage.budget // search.passes
                         + int(run < stage.budget % search.passes))
            steps = scale * np.array([search.step_of(p) for p in stage.parameters])
            bounds = scale * np.array([search.bound_of(p) for p in stage.parameters])
            k = np.floor(bounds / steps + 1e-9).astype(np.int64)
            ev = StageEvaluator(self.synth, scene, poses, person, stage, steps,
                                self.config.chamfer, rotations=search.rotations)
            valid = lambda states, ev=ev: self.limits.contains(ev.pose_of(states))  # noqa: E731
            # A prediction outside the limits (e.g. extrapolated) is clipped first.
            ev.origin = self.limits.clip(ev.origin)
            result = best_first(ev, len(steps), -k, k, budget, valid=valid)
            poses[person] = ev.pose_of(result.best)[0]
            evaluations += result.evaluations
        return poses[person], evaluations

    def bootstrap(self, images, backgrounds, poses, person: int = 0, *, rng=None,
                  foreground=None, plain=None, starts: int = 2, rounds: int = 3,
                  facing=None):
        """Bootstrap one person from the images (§3.4 "Initialization"), then
        refine by the decomposed search.

        Parameters
        ----------
        images, backgrounds : sequence of (H, W, 3) uint8
        poses : (K, 22) float
            Everybody's current poses (the others stay there).
        person : int
        rng : np.random.Generator, optional, keyword-only
        foreground : sequence of (H, W) bool, optional, keyword-only
            This person's share of each view's foreground
            (:func:`~hiatrack.tracking.bootstrap.split_foreground`); default
            the whole foreground.
        plain : sequence of ViewAnalysis, optional, keyword-only
            The views analysed without a prediction, if already done.
        starts : int, keyword-only
            Facing candidates refined by the full search: the best by
            whole-body score after the limb grids (each also with the limbs
            at rest), and the best limb fit.
        rounds : int, keyword-only
            Searches per start at most, repeated while the score improves
            by more than 1 %.
        facing : (22,) float, optional, keyword-only
            A pose whose facing the result should keep: facing candidates
            turned more than :data:`REBOOT_FACING_DEG` from it are left out
            (unless that leaves none). A re-bootstrap passes the lost fit:
            one frame's edges hardly tell front from back, and a fit that
            drifted off the body still faces about the right way.

        Returns
        -------
        pose : (22,) float64 or None (no usable foreground axes)
        evaluations : int
        status : str
        """
        from hiatrack.imaging.analysis import analyze_view, reassign, scene_edges
        from hiatrack.tracking.bootstrap import (
            bootstrap_person,
            torso_axis,
            torso_from_axis,
            with_foreground,
        )

        rng = np.random.default_rng(0) if rng is None else rng
        if plain is None:
            plain = [analyze_view(img, bg, self.config.analysis, camera=cam.name)
                     for img, bg, cam in zip(images, backgrounds, self.cameras)]
        if foreground is not None:
            plain = with_foreground(plain, foreground)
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

        def scene_for(guess):  # the edges and foreground are the frame's: re-assign only
            views = self.synth.render(guess)
            return scene_edges([reassign(a, v, relaxed) for a, v in zip(plain, views)])

        boot = bootstrap_person(plain, self.cameras, self.model(person), self.synth,
                                scene_for(rough), person=person, poses=rough,
                                limits=self.limits, chamfer=self.config.chamfer, rng=rng,
                                scene_for=scene_for)
        if boot.pose is None:
            return None, boot.evaluations, boot.status
        candidates = boot.candidates
        if facing is not None:
            candidates = [c for c in candidates
                          if facing_angle_deg(c, facing) <= REBOOT_FACING_DEG] or candidates
        # Front and back (and quarter turns) fit the edges about equally well
        # with the limbs on a coarse grid; the full search tells them apart.
        # Refine the best ``starts`` candidates by whole-body score and the
        # best limb fit by the decomposed search, keep the best result.
        ranked = []
        for i, cand in enumerate(candidates):  # best limb fit first
            trial = rough.copy()
            trial[person] = cand
            ranked.append((self._score(plain, trial)[person], i, trial))
        evaluations = boot.evaluations + len(ranked)
        # The best whole-body scores, and the best limb fit (elbows and knees
        # bent on the grid tell front from back where they are bent).
        chosen = sorted(ranked, key=lambda r: r[0])[:max(1, starts)]
        best_fits = list(chosen)
        if all(r[1] != 0 for r in chosen):
            chosen.append(ranked[0])
        # The same facings with the limbs at rest: a grid pose a coarse step
        # off can hold the search in a wrong fit that the rest pose avoids.
        for _, _, trial in best_fits:
            resting = trial.copy()
            resting[person, 6:] = rest_pose()[6:]
            chosen.append((self._score(plain, resting)[person], -1, resting))
        best = None
        for before, _, trial in chosen:
            pose, score, n = self._refine(plain, trial, person, before, rounds=rounds)
            evaluations += n
            if best is None or score < best[0]:
                best = (score, pose)
        return best[1], evaluations, "ok"

    def _refine(self, plain, poses, person: int, score: float, *, rounds: int = 3,
                fine: bool = False):
        """The bootstrap's refining search of ``person`` from ``poses`` (K,
        22), whose score is ``score``: a "facing" stage (the torso twist
        alone within ±30°, scored on the torso-head outline) and then the
        decomposed search, repeated while the score improves by more than
        1 % (``rounds`` searches at most). ``fine``: :data:`FINE_PASSES`
        coarse-to-fine passes with :data:`FINE_BUDGET` times the budgets
        (the default's finest steps, 2.5 cm and 2.5°, leave a start 15 mm
        off and scored as a worse fit than a wrong facing's).

        Returns
        -------
        pose : (22,) float64
        score : float
        evaluations : int
        """
        # In the arms stage a twist step drags both arms off their edges, so
        # from 15° off the search would fit the arms to the wrong facing;
        # the facing stage turns the torso first.
        search = dataclasses.replace(self.config.search,
                                     bounds={"torso_twist": 30.0, **self.config.search.bounds})
        stages = (SearchStage("facing", ("torso_twist",), 26),) + tuple(search.stages)
        if fine:
            search = dataclasses.replace(search, passes=FINE_PASSES)
            stages = tuple(dataclasses.replace(s, budget=int(round(FINE_BUDGET * s.budget)))
                           for s in stages)
        trial, before, evaluations = np.array(poses, np.float64), score, 0
        for _ in range(rounds):  # searched again while it improves
            analyses, scene = self.reanalyze(plain, trial)
            pose, n = self.search(scene, trial, person, analyses=analyses, stages=stages,
                                  search=search)
            evaluations += n
            moved = trial.copy()
            moved[person] = pose
            new = self._score(plain, moved)[person]
            if new >= score:
                break
            improved, trial, score = score - new, moved, new
            if improved < 0.01 * score:
                break
        logging.getLogger(__name__).debug(
            "bootstrap person %d: start %s score %.3f -> %.3f", person,
            np.round(trial[person][:6], 1), before, score)
        return trial[person].copy(), float(score), evaluations

    def _score(self, analyses, poses) -> np.ndarray:
        """(K,) final scores of ``poses`` with the edges assigned to them."""
        _, scene = self.reanalyze(analyses, poses)
        return final_scores(self.synth, scene, poses, self.config.chamfer)

    def bootstrap_people(self, images, backgrounds, *, rng=None,
                         turns=PEOPLE_FACING_TURNS):
        """First poses of all ``n_people`` from the images: the people are
        found on the floor (:func:`~hiatrack.tracking.bootstrap.locate_people`),
        each view's foreground is split between them, and each is
        bootstrapped in turn (:meth:`bootstrap`) with the others at their
        rough or bootstrapped poses, so that they occlude each other in the
        synthesis.

        Then a facing check per person (:meth:`facing_check`), with
        everybody at their bootstrapped poses: the person turned by each of
        ``turns`` (degrees of torso twist, limbs at rest) and refined on the
        whole foreground; the best turn and the bootstrapped pose are
        refined finely, and the lower score wins. Those checked before
        someone turned (by more than 45°) are checked once more.
        Bootstrapped while the others stood at rest on their share of the
        foreground, people facing each other are easily fitted facing
        sideways or away.

        Returns
        -------
        poses : (K, 22) float64 or None (fewer people found than tracked)
        evaluations : (K,) int64
        status : str
        alternatives : tuple of FacingAlternative
            Per person checked, the other facing of the last check, when it
            faces more than 45° away (for :meth:`settle_facings`).
        """
        from hiatrack.imaging.analysis import analyze_view
        from hiatrack.tracking.bootstrap import head_top_height, locate_people, split_foreground

        rng = np.random.default_rng(0) if rng is None else rng
        plain = [analyze_view(img, bg, self.config.analysis, camera=cam.name)
                 for img, bg, cam in zip(images, backgrounds, self.cameras)]
        model = self.model(0)
        height = model.standing_root_z() + head_top_height(model)
        masks = [a.foreground.mask for a in plain]
        found = locate_people(masks, self.cameras, self.n_people, height_mm=height)
        if len(found.positions) < self.n_people:
            return None, np.zeros(self.n_people, np.int64), (
                f"found {len(found.positions)} of {self.n_people} people on the floor"), ()
        shares = split_foreground(masks, self.cameras, found.positions, height_mm=height)

        poses = np.stack([rest_pose((x, y, self.model(k).standing_root_z()))
                          for k, (x, y) in enumerate(found.positions)])
        evaluations = np.zeros(self.n_people, np.int64)
        for k in range(self.n_people):
            pose, n, how = self.bootstrap(images, backgrounds, poses, k, rng=rng,
                                          foreground=shares[k], plain=plain)
            evaluations[k] = n
            if pose is None:
                return None, evaluations, f"person {k}: {how}", ()
            poses[k] = pose
        pending = list(range(self.n_people if self.n_people > 1 else 0))
        others = {}
        for _ in range(2):  # again for those checked before someone turned
            turned = []
            for k in pending:
                pose, n, other = self.facing_check(plain, poses, k, turns=turns)
                evaluations[k] += n
                if facing_angle_deg(pose, poses[k]) > 45.0:
                    turned.append(k)
                poses[k] = pose
                others[k] = other
            pending = [k for k in range(self.n_people) if turned and k < max(turned)]
            if not pending:
                break
        return poses, evaluations, "ok", tuple(others[k] for k in sorted(others)
                                               if others[k] is not None)

    def facing_check(self, analyses, poses, person: int, *, turns=PEOPLE_FACING_TURNS):
        """``person`` turned by each of ``turns`` (degrees of torso twist,
        the limbs at rest) and refined (:meth:`_refine`) with the others at
        ``poses`` (K, 22), on ``analyses`` (views analysed without a
        prediction); the best turn and the current pose are then refined
        finely (``fine=True``) and the lower score wins.

        Returns
        -------
        pose : (22,) float64
        evaluations : int
        alternative : FacingAlternative or None
            The loser of the fine comparison, when it faces more than 45°
            away from the winner.
        """
        poses = np.array(poses, np.float64)
        twist = POSE_INDEX["torso_twist"]
        turned, evaluations = None, 0
        for turn in turns:
            trial = poses.copy()
            trial[person, twist] = (trial[person, twist] + turn + 180.0) % 360.0 - 180.0
            trial[person, 6:] = rest_pose()[6:]
            pose, score, n = self._refine(analyses, trial, person,
                                          self._score(analyses, trial)[person])
            evaluations += n + 1
            if turned is None or score < turned[0]:
                turned = (score, pose)
        # The current fit had the whole bootstrap, a turn only one
        # refinement: compared after the same fine refinement each.
        fits = []
        for pose in [poses[person]] + ([] if turned is None else [turned[1]]):
            trial = poses.copy()
            trial[person] = pose
            pose, score, n = self._refine(analyses, trial, person,
                                          self._score(analyses, trial)[person], fine=True)
            evaluations += n + 1
            fits.append((score, pose))
        fits.sort(key=lambda f: f[0])
        best = fits[0]
        other = None
        if len(fits) > 1 and facing_angle_deg(fits[1][1], best[1]) > 45.0:
            other = FacingAlternative(person, fits[1][1], fits[1][0], best[0])
        return best[1], evaluations, other

    def settle_facings(self, frames, backgrounds, poses, alternatives):
        """Choose between each person's facing and its close alternative
        by tracking both over the first frames.

        One frame's edges hardly tell a body's front from its back where
        its limbs are nearly straight (the model is front-back symmetric
        but for the bending of elbows and knees); a few frames of movement
        do. Every alternative whose score is within ``facing_margin`` of
        the winner's (:class:`FacingAlternative`, from
        :meth:`bootstrap_people`) is tracked over ``frames`` with the
        others at ``poses``, and so are ``poses`` themselves; a person
        takes the alternative when its mean score over the frames is lower.
        The lost test is off meanwhile.

        Parameters
        ----------
        frames : sequence of (sequence of (H, W, 3) uint8)
            The first frames' images, one list per frame.
        backgrounds : sequence of (H, W, 3) uint8
        poses : (K, 22) float
            The bootstrapped poses (of the first frame).
        alternatives : sequence of FacingAlternative

        Returns
        -------
        poses : (K, 22) float64
            The chosen first poses.
        evaluations : (K,) int64
        switched : list of int
            The people who took their alternative.
        """
        poses = np.array(poses, np.float64).reshape(self.n_people, N_POSE)
        evaluations = np.zeros(self.n_people, np.int64)
        close = [a for a in alternatives
                 if a.score <= self.config.facing_margin * a.best_score]
        if not close or not len(frames):
            return poses, evaluations, []

        def follow(start):
            histories, scores = [[p] for p in start], []
            for images in frames:
                est = self.step(images, backgrounds, self.predict(histories), check_lost=False)
                for h, p in zip(histories, est.poses):
                    h.append(p)
                scores.append(est.scores)
                evaluations[:] += est.evaluations
            return np.mean(scores, axis=0)

        base = follow(poses)
        chosen, switched = poses.copy(), []
        for alt in close:
            trial = poses.copy()
            trial[alt.person] = alt.pose
            mean = follow(trial)
            logging.getLogger(__name__).debug(
                "facing of person %d over %d frames: %.3f, other facing %.3f", alt.person,
                len(frames), base[alt.person], mean[alt.person])
            if mean[alt.person] < base[alt.person]:
                chosen[alt.person] = alt.pose
                switched.append(alt.person)
        return chosen, evaluations, switched

    def predict(self, histories) -> np.ndarray:
        """(K, 22) next poses from each person's past poses (a sequence of
        (22,) per person), by the configured prediction (§3.5,
        :func:`~hiatrack.tracking.predict.predict`)."""
        from hiatrack.tracking.predict import predict

        return np.stack([predict(np.array(h), mode=self.config.prediction,
                                 window=self.config.prediction_window) for h in histories])

    def step(self, images, backgrounds, predicted, recent_scores=None, *,
             recent_overlaps=None, check_lost: bool = True) -> FrameEstimate:
        """Track one frame from a prediction.

        Parameters
        ----------
        images, backgrounds : sequence of (H, W, 3) uint8, one per camera
        predicted : (K, 22) float
        recent_scores : sequence of (n,) float per person, optional
            Scores of the person's recent tracked frames (lost test).
        recent_overlaps : sequence of (n,) float per person, optional, keyword-only
            Silhouette overlaps of the person's recent tracked frames (lost
            test).
        check_lost : bool, keyword-only
            Run the lost test (and re-bootstrap a lost person).
        """
        predicted = np.array(predicted, np.float64).reshape(self.n_people, N_POSE)
        analyses, scene, views = self.analyze(images, backgrounds, predicted)
        poses = predicted.copy()
        evaluations = np.zeros(self.n_people, np.int64)
        for person in range(self.n_people):
            base, base_scene = analyses, scene
            if person and self.config.search.reassign:  # earlier people at their best
                base, base_scene = self.reanalyze(analyses, poses)
            poses[person], evaluations[person] = self.search(base_scene, poses, person,
                                                             analyses=base)
        final = self.synth.render(poses)
        if self.config.search.reassign:
            _, scene = self.reanalyze(analyses, poses, views=final)
        scores = final_scores(self.synth, scene, poses, self.config.chamfer)
        masks = [a.foreground.mask for a in analyses]
        overlaps = self.overlaps(poses, masks, views=final)
        status = np.zeros(self.n_people, np.int8)
        lost = self.config.lost

        def history(recent, person):
            return [] if recent is None else list(recent[person])

        for person in range(self.n_people):
            recent = history(recent_scores, person), history(recent_overlaps, person)
            if not (check_lost and lost.enabled) or not self._is_lost(
                    scores[person], overlaps[person], *recent):
                continue
            status[person] = LOST
            pose, n, how = self.bootstrap(images, backgrounds, poses, person,
                                          foreground=self._share(masks, poses, person),
                                          facing=poses[person])
            evaluations[person] += n
            if pose is None:
                continue
            trial = poses.copy()
            trial[person] = pose
            _, scene2, _ = self.analyze(images, backgrounds, trial)
            s2 = final_scores(self.synth, scene2, trial, self.config.chamfer)[person]
            if s2 < scores[person]:
                poses, scores[person] = trial, s2
                overlaps = self.overlaps(poses, masks)
                status[person] = (INITIALIZED if not self._is_lost(s2, overlaps[person], *recent)
                                  else LOST)
        return FrameEstimate(poses, scores, status, evaluations, predicted, tuple(analyses),
                             tuple(views), overlaps)

    def overlaps(self, poses, masks, *, views=None) -> np.ndarray:
        """(K,) silhouette overlap of every person's pose (``poses``, (K, 22))
        with the foreground ``masks`` (one (H, W) bool per camera), all
        synthesized together (``views``, if already rendered;
        :func:`~hiatrack.tracking.evaluate.silhouette_overlap`)."""
        from hiatrack.tracking.evaluate import silhouette_overlap

        views = self.synth.render(poses) if views is None else views
        return silhouette_overlap(views, masks, self.n_people)

    def _share(self, masks, poses, person):
        """With several people, ``person``'s share of the foreground
        ``masks`` (one per camera) for a re-bootstrap: split by the floor
        positions of the others' current fits and, for this person, of the
        located column (:func:`~hiatrack.tracking.bootstrap.locate_people`)
        nearest its current fit."""
        if self.n_people == 1:
            return None
        from hiatrack.tracking.bootstrap import head_top_height, locate_people, split_foreground

        model = self.model(person)
        height = model.standing_root_z() + head_top_height(model)
        found = locate_people(masks, self.cameras, self.n_people, height_mm=height)
        positions = np.array(poses, np.float64)[:, :2].copy()
        if len(found.positions):
            # the located column nearest to where this person was
            d = np.linalg.norm(found.positions - positions[person], axis=1)
            positions[person] = found.positions[int(np.argmin(d))]
        return split_foreground(masks, self.cameras, positions, height_mm=height)[person]

    def _is_lost(self, score: float, overlap: float, recent_scores=(),
                 recent_overlaps=()) -> bool:
        """The lost test of :class:`~hiatrack.tracking.config.LostConfig`."""
        lost = self.config.lost

        def median(recent):  # of the last ``window`` finite values; None if none
            recent = [s for s in recent if np.isfinite(s)][-lost.window:]
            return float(np.median(recent)) if recent else None

        ms, mo = median(recent_scores), median(recent_overlaps)
        return bool(score > lost.score_px or overlap < lost.overlap
                    or (ms is not None and score > lost.ratio * ms)
                    or (mo is not None and overlap < lost.overlap_ratio * mo))
