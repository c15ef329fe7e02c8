"""Continuous matching over a stream (hiatrack.recognition.stream): the fast
engines equal the plain one bit for bit (costs, D and starts, ties and lost
frames included), the lower bound and pruning, and detection of a template
replayed at 0.6x to 1.8x inside a random-pose stream (the acceptance test)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.errors import HiatrackError
from hiatrack.recognition import StreamConfig, detect, dtw, local_distances, match_stream
from hiatrack.recognition.stream import (
    compiled_kernels,
    lower_bound,
    resolve_engine,
    sliding_min,
)
from hiatrack.recognition.synthetic import smooth_random, stream_with_occurrences


def _same(a, b):
    assert np.array_equal(a.dissimilarity, b.dissimilarity, equal_nan=True)
    assert np.array_equal(a.cost, b.cost, equal_nan=True)
    assert np.array_equal(a.start, b.start)
    assert np.array_equal(a.evaluated, b.evaluated)


@st.composite
def streams(draw):
    M = draw(st.integers(1, 7))
    T = draw(st.integers(1, 50))
    k = draw(st.integers(1, 2))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    R, X = rng.random((M, k)), rng.random((T, k))
    if draw(st.booleans()):           # coarse values: ties between candidate steps
        R, X = np.round(R * 3) / 3, np.round(X * 3) / 3
    for t in draw(st.lists(st.integers(0, T - 1), max_size=3)):
        X[t] = np.nan                 # lost frames
    return R, X


@settings(max_examples=120, deadline=None)
@given(streams(), st.sampled_from(["eq3.19", "unit"]), st.sampled_from([None, 0, 1, 3]),
       st.sampled_from([1, 2]), st.sampled_from([None, 0.25]))
def test_fast_engines_equal_the_plain_one(pair, start_weight, window_extra, every, prune):
    R, X = pair
    M = len(R)
    window = None if window_extra is None else max(1, 2 * M - 2 + window_extra)
    cfg = dict(window=window, start_weight=start_weight, every=every, prune_above=prune)
    plain = match_stream(R, X, config=StreamConfig(engine="plain", **cfg))
    _same(plain, match_stream(R, X, config=StreamConfig(engine="windows", **cfg)))
    fast = match_stream(R, X, config=StreamConfig(engine="fast", **cfg))
    _same(plain, fast)
    # "fast" is the numba engine where numba is installed (tests/recognition/test_kernels.py)
    algorithm = fast.engine.removeprefix("numba-")
    if start_weight == "unit" and (window is None or window >= 2 * M - 1):
        assert algorithm == "incremental"
        _same(plain, match_stream(R, X, config=StreamConfig(engine="incremental", **cfg)))
    else:
        assert algorithm == "windows"


def test_plain_is_one_dtw_per_window():
    rng = np.random.default_rng(5)
    R, X = rng.random((6, 2)), rng.random((60, 2))
    m = match_stream(R, X, config=StreamConfig(engine="plain", window=9))
    for t in (0, 3, 5, 8, 20, 59):
        lo = max(0, t - 8)
        res = dtw(R, X[lo:t + 1])
        if res.matched:
            assert m.dissimilarity[t] == res.distance and m.start[t] == lo + res.start
        else:
            assert np.isnan(m.dissimilarity[t]) and m.start[t] == -1


def test_fast_engines_on_a_long_stream():
    rng = np.random.default_rng(6)
    R = smooth_random(rng, 30, 4)
    X = smooth_random(rng, 1500, 4) + rng.normal(0, 0.02, (1500, 4))
    X[700:703] = np.nan
    for sw in ("eq3.19", "unit"):
        cfg = dict(start_weight=sw)
        plain = match_stream(R, X[:400], config=StreamConfig(engine="plain", **cfg))
        fast = match_stream(R, X, config=StreamConfig(**cfg))
        _same(plain, match_stream(R, X[:400], config=StreamConfig(**cfg)))
        numpy_engine = "incremental" if sw == "unit" else "windows"
        _same(fast, match_stream(R, X, config=StreamConfig(engine=numpy_engine, **cfg)))
        assert np.all(np.isnan(fast.dissimilarity[700:703]))
        # no match crosses the lost frames
        ok = np.flatnonzero(np.isfinite(fast.dissimilarity[703:760])) + 703
        assert np.all(fast.start[ok] >= 703)


@settings(max_examples=80, deadline=None)
@given(streams(), st.sampled_from(["eq3.19", "unit"]), st.sampled_from([None, 2, 5]))
def test_lower_bound_never_exceeds_d(pair, start_weight, window):
    R, X = pair
    m = match_stream(R, X, config=StreamConfig(engine="plain", window=window,
                                               start_weight=start_weight))
    lb = lower_bound(local_distances(R, X, np.ones(R.shape[1])), m.window, R.shape[1])
    ok = np.isfinite(m.dissimilarity)
    assert np.all(lb[ok] <= m.dissimilarity[ok] * (1 + 1e-12))


def test_pruning_keeps_every_value_below_the_threshold():
    rng = np.random.default_rng(7)
    tmpl = smooth_random(rng, 25, 5)
    X, starts, _ = stream_with_occurrences(rng, tmpl, 800, (0.8, 1.5))
    full = match_stream(tmpl, X)
    X_threshold = 0.1
    pruned = match_stream(tmpl, X, config=StreamConfig(prune_above=X_threshold))
    below = full.dissimilarity <= X_threshold
    assert below.sum() > 0
    assert np.array_equal(pruned.dissimilarity[below], full.dissimilarity[below])
    assert np.array_equal(pruned.start[below], full.start[below])
    skipped = ~pruned.evaluated
    assert skipped.mean() > 0.5          # most of a random stream is far from the template
    assert np.all(np.isnan(pruned.dissimilarity[skipped]))
    every = match_stream(tmpl, X, config=StreamConfig(every=4))
    assert np.array_equal(every.dissimilarity[::4], full.dissimilarity[::4], equal_nan=True)
    assert np.all(np.isnan(every.dissimilarity[1::4]))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0, 10), min_size=1, max_size=40), st.integers(1, 45))
def test_sliding_min(values, width):
    x = np.array(values)
    expect = [x[max(0, t - width + 1):t + 1].min() for t in range(len(x))]
    assert np.array_equal(sliding_min(x, width), expect)


def test_engine_choice_and_config_errors():
    compiled = "numba-" if compiled_kernels() is not None else ""
    assert resolve_engine(StreamConfig(start_weight="unit"), 10) == compiled + "incremental"
    assert resolve_engine(StreamConfig(start_weight="unit", window=12), 10) == (
        compiled + "windows")
    assert resolve_engine(StreamConfig(), 10) == compiled + "windows"
    assert resolve_engine(StreamConfig(engine="windows", start_weight="unit"), 10) == "windows"
    with pytest.raises(HiatrackError, match="incremental"):
        resolve_engine(StreamConfig(engine="incremental"), 10)
    for bad in (dict(window=0), dict(every=0), dict(prune_above=-1.0), dict(engine="gpu"),
                dict(start_weight="x")):
        with pytest.raises(HiatrackError):
            StreamConfig(**bad)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_template_replayed_at_other_speeds_is_found_with_its_start(seed):
    """Acceptance: replays at 0.6x to 1.8x with noise inside a long random-pose
    stream are each detected once, start within +-2 frames, and nothing else
    is detected."""
    rng = np.random.default_rng(seed)
    tmpl = smooth_random(rng, 40, 8, key_every=10)
    speeds = (0.6, 0.8, 1.0, 1.25, 1.5, 1.8)
    X, starts, lengths = stream_with_occurrences(rng, tmpl, 3000, speeds, noise=0.02)
    m = match_stream(tmpl, X)
    found = detect(m.dissimilarity, m.start, 0.1)
    assert len(found) == len(speeds)
    for d, s, L in zip(found, starts, lengths):
        assert abs(d.start - s) <= 2
        assert abs(d.end - (s + L - 1)) <= 4
        assert d.dissimilarity < 0.06
