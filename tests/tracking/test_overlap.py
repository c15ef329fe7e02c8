"""The silhouette overlap of the lost test: brute force on small label
images, the share of the foreground between people, and the bundled
recordings (the true pose covers its foreground, a drifted one does not)."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.body.pose import POSE_INDEX
from hiatrack.imaging.foreground import subtract_background
from hiatrack.render.synthesis import SynthView
from hiatrack.tracking.config import LostConfig, TrackConfig
from hiatrack.tracking.evaluate import silhouette_overlap
from hiatrack.tracking.tracker import Tracker
from tests.imaging.conftest import load_recording


def view(labels):
    return SynthView("c", np.asarray(labels, np.uint8), (), np.zeros((0, 11, 4), np.int32))


def test_one_person_is_the_intersection_over_union_of_every_camera():
    rng = np.random.default_rng(1)
    views, masks, want = [], [], []
    for _ in range(3):
        labels = np.where(rng.random((20, 30)) < 0.4, rng.integers(1, 12, (20, 30)), 0)
        mask = rng.random((20, 30)) < 0.5
        views.append(view(labels))
        masks.append(mask)
        sil = labels > 0
        want.append((sil & mask).sum() / (sil | mask).sum())
    got = silhouette_overlap(views, masks, 1)
    np.testing.assert_allclose(got, [np.mean(want)], rtol=1e-12)


def test_several_people_share_the_foreground_nobody_covers_by_distance():
    labels = np.zeros((10, 40), np.uint8)
    labels[2:8, 2:8] = 1  # person 0, part 0
    labels[2:8, 30:36] = 11 + 3  # person 1, part 2
    mask = labels > 0
    mask[4, 10:13] = True  # 3 px next to person 0
    mask[5, 25:29] = True  # 4 px next to person 1
    mask[2:8, 30:32] = False  # 12 px of person 1 not foreground
    got = silhouette_overlap([view(labels)], [mask], 2)
    np.testing.assert_allclose(got, [36 / (36 + 3), 24 / (36 + 4)], rtol=1e-12)
    # nobody in this camera: the person is left out, not counted as 0
    empty = np.zeros_like(labels)
    got = silhouette_overlap([view(labels), view(empty)], [mask, mask], 2)
    np.testing.assert_allclose(got, [36 / (36 + 3), 24 / (36 + 4)], rtol=1e-12)
    assert silhouette_overlap([view(empty)], [mask], 2).tolist() == [0.0, 0.0]


@pytest.fixture(scope="module")
def walk():
    return load_recording("turn-walk")


def masks_of(rec, t):
    return [subtract_background(rec.frame(c, t), rec.backgrounds[c]).mask for c in rec.rig.names]


def test_the_true_pose_covers_its_foreground_and_a_drifted_one_does_not(walk):
    tracker = Tracker(walk.model, walk.rig.cameras)
    t = 18
    masks = masks_of(walk, t)
    truth = walk.poses[t]
    assert tracker.overlaps(truth, masks)[0] > 0.9
    # A fit that lags the turn by 15 degrees and stands 5 cm off (0.62).
    drifted = truth.copy()
    drifted[0, POSE_INDEX["torso_twist"]] += 15
    drifted[0, POSE_INDEX["root_x"]] += 50
    assert tracker.overlaps(drifted, masks)[0] < LostConfig().overlap


def test_lost_when_the_overlap_falls_under_its_floor_or_its_recent_median(walk):
    tracker = Tracker(walk.model, walk.rig.cameras,
                      TrackConfig(lost=LostConfig(overlap=0.75, overlap_ratio=0.9)))
    assert not tracker._is_lost(1.0, 0.8, [1.0] * 5, [0.85] * 5)
    assert tracker._is_lost(1.0, 0.74, [1.0] * 5, [0.76] * 5)  # the floor
    assert tracker._is_lost(1.0, 0.8, [1.0] * 5, [0.95] * 5)  # 0.8 < 0.9 * 0.95
    assert not tracker._is_lost(1.0, 0.8, [1.0] * 5, [])  # no history yet
    # only the last ``window`` tracked frames count
    assert not tracker._is_lost(1.0, 0.8, [], [0.99] * 20 + [0.85] * 10)
    off = Tracker(walk.model, walk.rig.cameras,
                  TrackConfig(lost=LostConfig(overlap=0.0, overlap_ratio=0.0)))
    assert not off._is_lost(1.0, 0.01, [1.0] * 5, [0.95] * 5)


def test_a_fit_off_the_silhouette_is_lost_by_its_overlap_and_recovered(walk, monkeypatch):
    """A fit that lags the turn (the search held at the prediction, as when
    the edges follow the drifting pose) passes the chamfer tests, turned
    off here, but not the overlap test; the re-bootstrap recovers."""
    t = 18
    images = [walk.frame(c, t) for c in walk.rig.names]
    bgs = [walk.backgrounds[c] for c in walk.rig.names]
    drifted = walk.poses[t].copy()
    drifted[0, POSE_INDEX["torso_twist"]] += 15
    drifted[0, POSE_INDEX["root_x"]] += 50

    def tracker_with(**lost):
        tracker = Tracker(walk.model, walk.rig.cameras,
                          TrackConfig(lost=LostConfig(score_px=1e9, ratio=1e9, **lost)))
        search, calls = tracker.search, []

        def held(scene, poses, person, **kw):  # the frame's search: stays put
            calls.append(1)
            if len(calls) == 1:
                return np.array(poses[person], np.float64), 0
            return search(scene, poses, person, **kw)

        monkeypatch.setattr(tracker, "search", held)
        return tracker

    est = tracker_with(overlap=0.0, overlap_ratio=0.0).step(images, bgs, drifted, [[1.0] * 5])
    assert est.status[0] == 0 and est.overlaps[0] < 0.7
    est = tracker_with().step(images, bgs, drifted, [[1.0] * 5], recent_overlaps=[[0.9] * 5])
    assert est.status[0] == 1
    assert est.overlaps[0] > 0.85
    J = walk.model.joints(np.stack([est.poses[0], walk.poses[t, 0]]))
    assert np.linalg.norm(J[0] - J[1], axis=-1).mean() < 40
