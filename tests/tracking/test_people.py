"""Several people at the start: finding them on the floor and splitting the
foreground between them (tracking.bootstrap.locate_people, split_foreground)."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.imaging.analysis import analyze_view
from hiatrack.tracking.bootstrap import (
    head_top_height,
    locate_people,
    split_foreground,
    with_foreground,
)
from tests.imaging.conftest import load_recording


@pytest.fixture(scope="module")
def handshake():
    rec = load_recording("handshake")
    t = 10
    masks = [analyze_view(rec.frame(c, t), rec.backgrounds[c], camera=c).foreground.mask
             for c in rec.rig.names]
    height = rec.model.standing_root_z() + head_top_height(rec.model)
    return rec, t, masks, height


def test_two_people_are_found_where_they_stand(handshake):
    rec, t, masks, height = handshake
    found = locate_people(masks, rec.rig.cameras, 2, height_mm=height)
    truth = rec.poses[t, :, :2]
    assert found.positions.shape == (2, 2)
    # each true person has one located column within 6 cm (the root is the
    # torso centre, the column the body's vertical axis)
    d = np.linalg.norm(found.positions[:, None] - truth[None], axis=2)
    assert sorted(np.argmin(d, axis=0).tolist()) == [0, 1]
    assert np.all(d.min(axis=0) < 60.0)
    assert np.all(found.support > 0.7)


def test_one_person_asked_one_found_and_none_without_foreground(handshake):
    rec, _, masks, height = handshake
    assert len(locate_people(masks, rec.rig.cameras, 1, height_mm=height).positions) == 1
    empty = [np.zeros_like(m) for m in masks]
    assert len(locate_people(empty, rec.rig.cameras, 2, height_mm=height).positions) == 0


def test_the_foreground_is_split_by_person(handshake):
    rec, t, masks, height = handshake
    truth_views = rec.truth(t)
    shares = split_foreground(masks, rec.rig.cameras, rec.poses[t, :, :2], height_mm=height)
    for c, view in enumerate(truth_views):
        np.testing.assert_array_equal(shares[0][c] | shares[1][c], masks[c])
        assert not np.any(shares[0][c] & shares[1][c])
        for k in range(2):
            # labels: person * 11 + part + 1
            own = (view.labels > 11 * k) & (view.labels <= 11 * (k + 1))
            got = shares[k][c] & (view.labels > 0)
            assert np.count_nonzero(got & own) > 0.9 * np.count_nonzero(got)


def test_with_foreground_replaces_only_the_mask(handshake):
    rec, t, masks, _ = handshake
    c = rec.rig.names[0]
    a = analyze_view(rec.frame(c, t), rec.backgrounds[c], camera=c)
    b = with_foreground([a], [np.zeros_like(masks[0])])[0]
    assert not b.foreground.mask.any() and b.edges is a.edges
    np.testing.assert_array_equal(b.foreground.difference, a.foreground.difference)


def test_the_facing_check_compares_the_best_turn_and_the_fit_after_a_fine_refinement(
        handshake, monkeypatch):
    """The logic of Tracker.facing_check, with a stand-in refinement whose
    score depends on the facing only: every turn starts with the limbs at
    rest and the twist wrapped; the best turn and the current fit are then
    refined finely, and the lower fine score wins (experiments/
    tracking_on_recordings.py measures what it does on handshake)."""
    from hiatrack.body.pose import POSE_INDEX
    from hiatrack.tracking.tracker import Tracker

    rec, t, _, _ = handshake
    tracker = Tracker(rec.model, rec.rig.cameras, n_people=2)
    twist = POSE_INDEX["torso_twist"]
    calls = []

    def refine(plain, poses, person, score, *, rounds=3, fine=False):
        pose = np.array(poses[person])
        calls.append((pose.copy(), fine))
        # coarse: 90° scores best; fine: the current fit (10°) at 0.7, -170° at 0.5
        coarse = {100.0: 1.2, -170.0: 1.5, -80.0: 1.4}
        fine_score = {10.0: 0.7, -170.0: 0.5, 100.0: 0.6}
        value = (fine_score if fine else coarse)[round(float(pose[twist]), 6)]
        return pose, value, 10

    monkeypatch.setattr(tracker, "_refine", refine)
    monkeypatch.setattr(tracker, "_score", lambda analyses, poses: np.ones(len(poses)))
    poses = rec.poses[t].copy()
    poses[0, twist] = 10.0
    poses[0, 6:] = 7.0
    pose, n, other = tracker.facing_check([], poses, 0)
    coarse = [p for p, f in calls if not f]
    assert [float(p[twist]) for p in coarse] == [100.0, -170.0, -80.0]
    assert all(np.all(p[6:] == 0.0) for p in coarse)
    fine = [float(p[twist]) for p, f in calls if f]
    assert fine == [10.0, 100.0]  # the current fit and the best coarse turn
    assert float(pose[twist]) == 100.0 and n == 5 * 11
    # the loser, 90° away, is the alternative
    assert other.person == 0 and float(other.pose[twist]) == 10.0
    assert (other.score, other.best_score) == (0.7, 0.6)


def test_facing_angle_is_the_heading_difference():
    from hiatrack.body.pose import POSE_INDEX
    from hiatrack.tracking.tracker import facing_angle_deg

    a = np.zeros(22)
    b = a.copy()
    b[POSE_INDEX["torso_twist"]] = 180.0
    assert facing_angle_deg(a, b) == pytest.approx(180.0)
    # upright, abduction and twist turn about the same vertical axis
    b[POSE_INDEX["torso_abduction"]], b[POSE_INDEX["torso_twist"]] = 70.0, -70.0
    assert facing_angle_deg(a, b) == pytest.approx(0.0, abs=1e-6)
    b[POSE_INDEX["torso_twist"]] = -20.0
    assert facing_angle_deg(a, b) == pytest.approx(50.0)


def test_bootstrap_people_checks_again_those_checked_before_someone_turned(monkeypatch):
    """With stand-ins for the per-person bootstrap and the facing check:
    person 1 turns in the first sweep, so person 0 (checked before, while
    person 1 stood wrong) is checked once more, and nobody a third time."""
    from hiatrack.body.pose import POSE_INDEX
    from hiatrack.tracking.tracker import FacingAlternative, Tracker

    rec = load_recording("handshake")
    images = [rec.frame(c, 0) for c in rec.rig.names]
    backgrounds = [rec.backgrounds[c] for c in rec.rig.names]
    tracker = Tracker(rec.model, rec.rig.cameras, n_people=2)
    twist = POSE_INDEX["torso_twist"]
    monkeypatch.setattr(tracker, "bootstrap",
                        lambda images, bgs, poses, k, **kw: (np.asarray(poses)[k].copy(), 5, "ok"))
    checks = []

    def check(plain, poses, person, *, turns):
        checks.append((person, np.asarray(poses)[:, twist].copy()))
        pose = np.asarray(poses)[person].copy()
        if person == 1 and len(checks) == 2:
            pose[twist] = 180.0
        other = FacingAlternative(person, pose, 1.0, 0.9) if person == 0 else None
        return pose, 7, other

    monkeypatch.setattr(tracker, "facing_check", check)
    poses, evaluations, status, others = tracker.bootstrap_people(images, backgrounds)
    assert status == "ok"
    assert [a.person for a in others] == [0]  # the last check's, once per person
    assert [k for k, _ in checks] == [0, 1, 0]
    np.testing.assert_array_equal(checks[2][1], [0.0, 180.0])  # person 1 turned by then
    assert poses[1, twist] == 180.0
    np.testing.assert_array_equal(evaluations, [5 + 7 + 7, 5 + 7])


def test_settle_facings_tracks_close_alternatives_and_keeps_the_lower_mean(monkeypatch):
    """With a stand-in frame step whose score depends on the facing and
    the frame: person 0's alternative scores worse in the first frame and
    better over three, so it is taken; person 1's is outside the margin and
    never tracked; the lost test is off while following."""
    from hiatrack.body.pose import POSE_INDEX
    from hiatrack.tracking.tracker import FacingAlternative, FrameEstimate, Tracker

    rec = load_recording("handshake")
    tracker = Tracker(rec.model, rec.rig.cameras, n_people=2)
    twist = POSE_INDEX["torso_twist"]
    poses = rec.poses[0].copy()
    poses[:, twist] = (0.0, 0.0)
    followed = []

    def step(images, backgrounds, predicted, recent_scores=None, *, check_lost=True):
        assert not check_lost
        frame = int(images)
        facing = predicted[:, twist]
        followed.append((frame, facing.copy()))
        # facing 180: 0.8 in frame 0, then 0.5; facing 0: always 0.7
        scores = np.where(facing == 180.0, 0.8 if frame == 0 else 0.5, 0.7)
        return FrameEstimate(predicted.copy(), scores, np.zeros(2, np.int8),
                             np.full(2, 3, np.int64), predicted, (), ())

    monkeypatch.setattr(tracker, "step", step)
    turned0, turned1 = poses[0].copy(), poses[1].copy()
    turned0[twist] = turned1[twist] = 180.0
    others = [FacingAlternative(0, turned0, 0.75, 0.7),
              FacingAlternative(1, turned1, 0.9, 0.7)]  # 1.29 > 1.25: too far
    chosen, evaluations, switched = tracker.settle_facings([0, 1, 2], None, poses, others)
    assert switched == [0]
    assert chosen[0, twist] == 180.0 and chosen[1, twist] == 0.0
    # the bootstrapped poses and person 0's alternative, three frames each
    assert [f for f, _ in followed] == [0, 1, 2, 0, 1, 2]
    assert all(tw[0] == 180.0 for _, tw in followed[3:])
    np.testing.assert_array_equal(evaluations, [6 * 3, 6 * 3])
    # nothing close: nothing tracked
    followed.clear()
    same, evaluations, switched = tracker.settle_facings([0, 1, 2], None, poses, others[1:])
    assert not followed and switched == [] and np.all(evaluations == 0)
    np.testing.assert_array_equal(same, poses)


def test_a_rebootstraps_share_of_the_foreground_is_its_own_person():
    """``Tracker._share``: a part of the frame's foreground (one split per
    person asked for, by the located column nearest it), lying mostly
    under that person's true silhouette and covering most of it."""
    from hiatrack.tracking.tracker import Tracker

    rec = load_recording("handshake")
    tracker = Tracker(rec.model, rec.rig.cameras, n_people=2)
    t = 5
    images = [rec.frame(c, t) for c in rec.rig.names]
    bgs = [rec.backgrounds[c] for c in rec.rig.names]
    analyses, _, views = tracker.analyze(images, bgs, rec.poses[t])
    masks = [a.foreground.mask for a in analyses]
    shares = [tracker._share(masks, rec.poses[t], k) for k in (0, 1)]
    for c, (mask, view) in enumerate(zip(masks, views)):
        for k in (0, 1):
            share = shares[k][c]
            own = (view.labels > 0) & ((view.labels.astype(int) - 1) // 11 == k) & mask
            assert not (share & ~mask).any()
            assert (share & own).sum() > 0.8 * share.sum()
            assert (share & own).sum() > 0.8 * own.sum()
