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
