"""The tracker on the bundled synthetic recordings: incremental scoring
equals full re-synthesis, tracking from the true first pose stays close,
the bootstrap finds the person."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.body.pose import POSE_INDEX
from hiatrack.tracking.config import DEFAULT_STAGES, SearchConfig, SearchStage, TrackConfig
from hiatrack.tracking.evaluate import StageEvaluator, unit_scores
from hiatrack.tracking.tracker import Tracker
from tests.imaging.conftest import load_recording


def mpjpe(model, a, b):
    J = model.forward_kinematics(np.stack([a, b])).joints
    return float(np.linalg.norm(J[0] - J[1], axis=1).mean())


@pytest.fixture(scope="module")
def rec():
    return load_recording("two-elbow-rotation")


@pytest.fixture(scope="module")
def tracker(rec):
    small = SearchConfig(stages=tuple(SearchStage(s.name, s.parameters, b) for s, b in
                                      zip(DEFAULT_STAGES, (40, 80, 40))))
    return Tracker(rec.model, rec.rig.cameras, TrackConfig(search=small))


def frame(rec, t):
    return [rec.frame(c, t) for c in rec.rig.names], [rec.backgrounds[c] for c in rec.rig.names]


@pytest.mark.parametrize("exact", [True, False])
def test_incremental_scores_equal_full_resynthesis(rec, tracker, exact):
    images, bgs = frame(rec, 3)
    poses = rec.poses[2].copy()
    _, scene, _ = tracker.analyze(images, bgs, poses)
    stage = DEFAULT_STAGES[1]  # torso twist + both arms
    steps = np.array([5.0] * len(stage.parameters))
    ev = StageEvaluator(tracker.synth, scene, poses, 0, stage, steps, tracker.config.chamfer,
                        exact=exact)
    start = np.zeros(len(steps), np.int64)
    ev(None, start[None])
    eye = np.eye(len(steps), dtype=np.int64)
    children = np.concatenate([eye, -eye])
    got = ev(start, children)
    want = unit_scores(tracker.synth, scene, poses, 0, ev.pose_of(children), stage.units,
                       tracker.config.chamfer).sum(axis=1)
    # Incremental: only where an arm covers another unit's outline do the
    # other unit's pixels go unscored (a few parts in 10,000 here).
    np.testing.assert_allclose(got, want, rtol=1e-9 if exact else 1e-3)
    twist = [0, len(steps)]  # torso twist moves everything: always exact
    np.testing.assert_allclose(got[twist], want[twist], rtol=1e-9)


def test_search_recovers_a_perturbed_pose(rec, tracker):
    t = 5
    images, bgs = frame(rec, t)
    truth = rec.poses[t, 0]
    start = truth.copy()
    start[POSE_INDEX["l_elbow_flexion"]] += 10
    start[POSE_INDEX["r_shoulder_elevation"]] -= 10
    start[POSE_INDEX["root_x"]] += 50
    est = tracker.step(images, bgs, start[None])
    assert mpjpe(rec.model, est.poses[0], truth) < 0.5 * mpjpe(rec.model, start, truth)
    assert mpjpe(rec.model, est.poses[0], truth) < 25
    assert est.status[0] == 0 and est.scores[0] < 2.0
    assert est.evaluations[0] <= 160


def test_a_wrong_pose_is_judged_lost_and_the_bootstrap_recovers(rec):
    # The default budgets: telling front from back needs the full search.
    tracker = Tracker(rec.model, rec.rig.cameras)
    t = 0
    images, bgs = frame(rec, t)
    wrong = rec.poses[t, 0].copy()
    wrong[POSE_INDEX["root_x"]] += 600  # far from the person
    est = tracker.step(images, bgs, wrong[None], [[0.6] * 5])
    assert est.status[0] == 1  # re-initialized
    assert mpjpe(rec.model, est.poses[0], rec.poses[t, 0]) < 60


def test_a_rebootstrap_keeps_the_facing_of_the_lost_fit(rec, monkeypatch):
    """Only facing candidates within 90 degrees of ``facing`` are refined
    (a lost fit that drifted off the body still faces about the right way;
    the full circle would let a backwards fit win on one frame's edges)."""
    import hiatrack.tracking.bootstrap as bootstrap_module
    from hiatrack.tracking.bootstrap import Bootstrap
    from hiatrack.tracking.tracker import facing_angle_deg

    tracker = Tracker(rec.model, rec.rig.cameras)
    truth = rec.poses[0, 0]
    twist = POSE_INDEX["torso_twist"]
    turned = []
    for turn in range(0, 360, 45):
        cand = truth.copy()
        cand[twist] = (truth[twist] + turn + 180.0) % 360.0 - 180.0
        turned.append(cand)
    monkeypatch.setattr(bootstrap_module, "bootstrap_person",
                        lambda *a, **k: Bootstrap(turned[4], "ok", (0, 1), 8, tuple(turned[::-1])))
    refined = []

    def refine(plain, poses, person, score, rounds=3):
        refined.append(poses[person].copy())
        return poses[person], facing_angle_deg(poses[person], truth), 1

    monkeypatch.setattr(tracker, "_refine", refine)
    images, bgs = frame(rec, 0)
    backwards = turned[4]
    pose, _, _ = tracker.bootstrap(images, bgs, truth[None], 0, facing=backwards)
    assert refined and all(facing_angle_deg(p, backwards) <= 90.0 + 1e-6 for p in refined)
    # the refined score (here the angle to the truth) picks among those
    assert abs(facing_angle_deg(pose, truth) - 90.0) < 1e-6
    refined.clear()
    pose, _, _ = tracker.bootstrap(images, bgs, truth[None], 0)  # no prior: every facing
    assert facing_angle_deg(pose, truth) < 1e-6


def test_stage_poses_kept_equal_fresh_ones_and_follow_the_origin(rec, tracker):
    """A state's pose from the evaluator's memory equals the pose computed
    alone or in another batch; a new origin forgets them."""
    stage = DEFAULT_STAGES[1]
    steps = np.full(len(stage.parameters), 5.0)
    poses = rec.poses[2].copy()
    ev = StageEvaluator(tracker.synth, None, poses, 0, stage, steps, tracker.config.chamfer)
    states = np.random.default_rng(2).integers(-3, 4, (30, len(steps)))
    batch = ev.pose_of(states)
    fresh = StageEvaluator(tracker.synth, None, poses, 0, stage, steps, tracker.config.chamfer)
    for i in (0, 7, 29):
        np.testing.assert_array_equal(fresh.pose_of(states[i]), batch[i:i + 1])
    np.testing.assert_array_equal(ev.pose_of(states[::-1]), batch[::-1])
    moved = ev.origin.copy()
    moved[POSE_INDEX["root_x"]] += 10.0
    ev.origin = moved
    np.testing.assert_allclose(ev.pose_of(states)[:, POSE_INDEX["root_x"]],
                               batch[:, POSE_INDEX["root_x"]] + 10.0)
