"""Edge assignment to body units and model-guided segment filtering (§3.5)."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.imaging.assign import assign_edges, unit_distance_maps, unit_map_list
from hiatrack.imaging.distance import distance_map


def brute_assign(points, unit_points, ratio):
    member = np.zeros((len(points), len(unit_points)), bool)
    for i, p in enumerate(points):
        d = np.array([np.hypot(*(u - p).T).min() if len(u) else np.inf for u in unit_points])
        order = np.argsort(d, kind="stable")
        member[i, order[0]] = True
        d1, d2 = d[order[0]], d[order[1]]
        if d1 == d2 or (d2 > 0 and d1 / d2 > ratio):
            member[i, order[1]] = True
    return member


@pytest.mark.parametrize("ratio", [0.5, 0.8, 1.0])
def test_assignment_equals_brute_force(ratio):
    rng = np.random.default_rng(1)
    shape = (50, 60)
    units = [np.stack([rng.integers(0, 60, 12), rng.integers(0, 50, 12)], 1) for _ in range(5)]
    maps = np.stack([distance_map(u, shape) for u in units])
    pts = np.stack([rng.integers(0, 60, 200), rng.integers(0, 50, 200)], 1)
    got = assign_edges(pts, maps, ratio=ratio)
    np.testing.assert_array_equal(got, brute_assign(pts, units, ratio))
    assert np.all(got.sum(axis=1) >= 1) and np.all(got.sum(axis=1) <= 2)
    # the maps as a list (reassign's): the same
    np.testing.assert_array_equal(assign_edges(pts, list(maps), ratio=ratio), got)


def test_assignment_limits():
    shape = (20, 20)
    units = [np.array([[2, 2]]), np.zeros((0, 2), int), np.array([[17, 17]])]
    maps = np.stack([distance_map(u, shape) for u in units])
    pts = np.array([[3, 2], [16, 17], [10, 10], [0, 19]])
    got = assign_edges(pts, maps, ratio=0.9, max_distance=5)
    np.testing.assert_array_equal(got, [[1, 0, 0], [0, 0, 1], [0, 0, 0], [0, 0, 0]])
    # the midpoint is equally far: both
    units = [np.array([[2, 10]]), np.array([[18, 10]])]
    maps = np.stack([distance_map(u, shape) for u in units])
    got = assign_edges(np.array([[10, 10], [9, 10]]), maps, ratio=1.0)
    np.testing.assert_array_equal(got, [[1, 1], [1, 0]])
    with pytest.raises(HiatrackError, match="ratio"):
        assign_edges(pts, maps, ratio=1.5)


def test_unit_distance_maps_of_a_synthesized_view():
    from tests.imaging.conftest import load_recording

    rec = load_recording("handshake")
    view = rec.truth(0)[0]
    maps = unit_distance_maps(view)
    assert maps.shape == (2, 5) + view.labels.shape
    listed = unit_map_list(view)
    assert len(listed) == 10
    for i, m in enumerate(listed):
        np.testing.assert_array_equal(m, maps[divmod(i, 5)])
    for k in range(2):
        for u in range(5):
            pts = view.contours[k][u]
            if len(pts):
                assert np.all(maps[k, u][pts[:, 1], pts[:, 0]] == 0)
