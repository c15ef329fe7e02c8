"""The DTW of §3.6 (hiatrack.recognition.dtw): equal to an exhaustive search
over every slope-constrained warping path (eq. 3.17-3.21), eq. 3.22, the
path and its weights, the batched forward stage, lost frames and errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.errors import HiatrackError
from hiatrack.recognition.dtw import (
    batched_distances,
    dtw,
    feasible_lengths,
    local_distances,
    relevant_rows,
)
from tests.recognition.oracle import all_paths, brute_force, reachable_nodes


@st.composite
def patterns(draw, max_m=5, max_n=9):
    M = draw(st.integers(1, max_m))
    N = draw(st.integers(1, max_n))
    k = draw(st.integers(1, 2))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    return rng.random((M, k)), rng.random((N, k))


@settings(max_examples=150, deadline=None)
@given(patterns(), st.sampled_from(["eq3.19", "unit"]), st.booleans())
def test_equals_exhaustive_search_over_all_warping_paths(pair, start_weight, open_begin):
    R, T = pair
    M, N = len(R), len(T)
    res = dtw(R, T, start_weight=start_weight, open_begin=open_begin)
    d = local_distances(R, T, np.ones(R.shape[1]))
    paths = brute_force(d, start_weight=start_weight, open_begin=open_begin)
    if not paths:
        assert not res.matched and res.distance == np.inf and res.start == -1
        assert res.path.shape == (0, 2)
        return
    best_cost, best_start, best_points = paths[0]
    assert res.matched
    assert res.cost == pytest.approx(best_cost, rel=1e-12, abs=1e-12)
    assert res.distance == pytest.approx(best_cost / (R.shape[1] * (N - 1 - best_start + M)),
                                         rel=1e-12, abs=1e-12)
    if len(paths) == 1 or paths[1][0] - best_cost > 1e-9:   # a unique optimum
        assert res.start == best_start
        assert [tuple(p) for p in res.path] == best_points


@settings(max_examples=60, deadline=None)
@given(patterns(max_m=8, max_n=16), st.sampled_from(["eq3.19", "unit"]))
def test_path_is_monotone_and_its_weights_sum_to_the_cost(pair, start_weight):
    R, T = pair
    res = dtw(R, T, start_weight=start_weight)
    if not res.matched:
        return
    M, N = len(R), len(T)
    path = res.path
    assert tuple(path[0]) == (0, res.start) and tuple(path[-1]) == (M - 1, N - 1)
    steps = {tuple(s) for s in np.diff(path, axis=0)}
    assert steps <= {(0, 1), (1, 0), (1, 1)}
    assert set(path[:, 0]) == set(range(M))          # every reference frame is matched
    d = local_distances(R, T, np.ones(R.shape[1]))
    assert res.cost == pytest.approx(float(res.path_weight @ d[path[:, 0], path[:, 1]]),
                                     rel=1e-12)
    # each step weighs delta i + delta j: the total is fixed by the start
    total = (M + N - 1) if start_weight == "eq3.19" else (M + N - 1 - res.start)
    assert res.path_weight.sum() == pytest.approx(total)
    if start_weight == "unit":  # eq. 3.22 is then exactly the mean over the path
        assert res.distance * R.shape[1] == pytest.approx(
            float(res.path_weight @ d[path[:, 0], path[:, 1]]) / res.path_weight.sum())


def test_first_row_is_eq_3_19_as_printed():
    R = np.array([[0.0], [1.0]])
    T = np.array([[5.0], [0.2], [1.0]])
    # the path must start in row 0 and take the vertical step or a slope step into row 1
    res = dtw(R, T)
    # best: start at j=1 (weight 2 * 0.2) then slope 1 to (1, 2): 2 * 0 -> cost 0.4
    assert res.cost == pytest.approx(0.4) and res.start == 1
    assert res.distance == pytest.approx(0.4 / (1 * (2 - 1 + 2)))
    unit = dtw(R, T, start_weight="unit")
    assert unit.cost == pytest.approx(0.2) and unit.start == 1


def test_identical_patterns_match_with_zero_distance():
    rng = np.random.default_rng(3)
    R = rng.random((12, 3))
    for sw in ("eq3.19", "unit"):
        res = dtw(R, R, start_weight=sw)
        assert res.distance == 0 and res.start == 0
        assert [tuple(p) for p in res.path] == [(i, i) for i in range(12)]


def test_feasible_lengths_follow_the_slope_constraint():
    rng = np.random.default_rng(0)
    for M in range(1, 9):
        shortest, longest, least = feasible_lengths(M)
        R = rng.random((M, 1))
        assert dtw(R, rng.random((least, 1))).matched
        assert least == 1 or not dtw(R, rng.random((least - 1, 1))).matched
        assert dtw(R, rng.random((longest, 1)), open_begin=False).matched
        assert not dtw(R, rng.random((longest + 1, 1)), open_begin=False).matched
        # the oracle agrees on the lengths a path can cover
        covered = {N - j0 for N in range(1, 2 * M + 2) for j0, _ in all_paths(M, N)}
        assert min(covered) == shortest and max(covered) == longest


def test_weights_scale_the_local_distance():
    rng = np.random.default_rng(1)
    R, T = rng.random((6, 3)), rng.random((10, 3))
    w = np.array([0.5, 2.0, 1.0])
    a = dtw(R, T, weights=w)
    b = dtw(R * w, T * w)
    assert a.cost == pytest.approx(b.cost, rel=1e-12) and a.start == b.start
    # eq. 3.22's k becomes the sum of the weights
    assert a.distance == pytest.approx(a.cost / (w.sum() * (len(T) - 1 - a.start + len(R))))


def test_lost_frames_are_never_on_the_path():
    rng = np.random.default_rng(2)
    R, T = rng.random((5, 2)), rng.random((12, 2))
    T[7] = np.nan
    res = dtw(R, T)
    assert res.matched and 7 not in res.path[:, 1]
    assert res.start > 7                     # the path ends at 11 and cannot cross frame 7
    d = local_distances(R, T, np.ones(2))
    assert np.all(np.isinf(d[:, 7]))
    best = brute_force(d)
    assert res.cost == pytest.approx(best[0][0], rel=1e-12)
    T[10] = np.nan
    T[9] = np.nan
    assert not dtw(R, T).matched             # too few frames after the gap


def test_closed_begin_starts_at_the_first_frame():
    rng = np.random.default_rng(4)
    R, T = rng.random((7, 2)), rng.random((9, 2))
    res = dtw(R, T, open_begin=False)
    assert res.start == 0 and tuple(res.path[0]) == (0, 0)
    d = local_distances(R, T, np.ones(2))
    assert res.cost == pytest.approx(brute_force(d, open_begin=False)[0][0], rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 6), st.integers(1, 12), st.integers(1, 4), st.integers(0, 2**31),
       st.sampled_from(["eq3.19", "unit"]), st.booleans())
def test_batched_forward_stage_is_bit_identical(M, N, B, seed, start_weight, open_begin):
    rng = np.random.default_rng(seed)
    refs = np.round(rng.random((B, M, 2)) * 4) / 4       # coarse values: many ties
    T = np.round(rng.random((N, 2)) * 4) / 4
    dist, start = batched_distances(refs, T, start_weight=start_weight, open_begin=open_begin)
    for b in range(B):
        res = dtw(refs[b], T, start_weight=start_weight, open_begin=open_begin)
        assert dist[b] == res.distance and start[b] == res.start


def test_relevant_rows_hold_every_node_of_every_path():
    for M in range(1, 7):
        for N in range(1, 2 * M + 2):
            nodes = reachable_nodes(M, N)
            for i, j in nodes:
                lo, hi = relevant_rows(M, N - 1 - j)
                assert lo <= i <= hi, (M, N, i, j)


@pytest.mark.parametrize("reference, test, message", [
    (np.zeros((0, 2)), np.zeros((3, 2)), "at least one"),
    (np.zeros((3, 2)), np.zeros((3, 3)), "feature"),
    (np.array([[np.nan]]), np.zeros((3, 1)), "NaN"),
    (np.zeros((3, 1)), np.array([[np.inf]]), "infinite"),
    (np.zeros((2, 2, 2)), np.zeros((3, 2)), "shape"),
])
def test_bad_patterns_are_user_errors(reference, test, message):
    with pytest.raises(HiatrackError, match=message):
        dtw(reference, test)


def test_bad_options_are_user_errors():
    R = np.zeros((3, 2))
    with pytest.raises(HiatrackError, match="start_weight"):
        dtw(R, R, start_weight="j")
    with pytest.raises(HiatrackError, match="weights"):
        dtw(R, R, weights=[1.0, -1.0])
    with pytest.raises(HiatrackError, match="one value per feature"):
        dtw(R, R, weights=[1.0])
