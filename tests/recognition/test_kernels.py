"""The compiled (numba) engine of the continuous matcher
(hiatrack.recognition._kernels): bit for bit the plain matcher and the numpy
engines (D, S, starts, evaluated frames) for both start weights, with ties,
lost frames, short windows, t*, pruning, weights, across kernel chunks and
SIMD batches; its local distances and pruning bound equal the numpy ones;
numpy takes over without numba; numba is never imported by the package
import or ``hiatrack --help``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.errors import HiatrackError
from hiatrack.recognition import StreamConfig, local_distances, match_stream
from hiatrack.recognition import stream as stream_module
from hiatrack.recognition.dtw import feasible_lengths
from hiatrack.recognition.stream import compiled_kernels, lower_bound, resolve_engine
from hiatrack.recognition.synthetic import smooth_random, stream_with_occurrences

pytest.importorskip("numba")
K = compiled_kernels()


def _same(a, b):
    assert np.array_equal(a.dissimilarity, b.dissimilarity, equal_nan=True)
    assert np.array_equal(a.cost, b.cost, equal_nan=True)
    assert np.array_equal(a.start, b.start)
    assert np.array_equal(a.evaluated, b.evaluated)


def _random_case(rng, M, T, k, *, coarse, n_lost):
    R, X = rng.random((M, k)), rng.random((T, k))
    if coarse:                        # few distinct values: ties between candidate steps
        R, X = np.round(R * 3) / 3, np.round(X * 3) / 3
    X[rng.integers(0, T, n_lost)] = np.nan
    return R, X


@st.composite
def cases(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    M = draw(st.integers(1, 8))
    return _random_case(rng, M, draw(st.integers(1, 60)), draw(st.integers(1, 3)),
                        coarse=draw(st.booleans()), n_lost=draw(st.integers(0, 3)))


@settings(max_examples=150, deadline=None)
@given(cases(), st.sampled_from(["eq3.19", "unit"]), st.sampled_from([None, 0, 1, 4]),
       st.sampled_from([1, 3]), st.sampled_from([None, 0.3]), st.booleans())
def test_numba_engine_equals_the_plain_one(pair, start_weight, window_extra, every, prune,
                                           weighted):
    R, X = pair
    M, k = R.shape
    window = None if window_extra is None else max(1, 2 * M - 2 + window_extra)
    cfg = dict(window=window, start_weight=start_weight, every=every, prune_above=prune)
    weights = np.linspace(0.5, 2.0, k) if weighted else None
    plain = match_stream(R, X, weights=weights, config=StreamConfig(engine="plain", **cfg))
    compiled = match_stream(R, X, weights=weights, config=StreamConfig(engine="numba", **cfg))
    _same(plain, compiled)
    incremental = start_weight == "unit" and (window is None or window >= 2 * M - 1)
    assert compiled.engine == ("numba-incremental" if incremental else "numba-windows")


@pytest.mark.parametrize("start_weight", ["eq3.19", "unit"])
def test_numba_engine_on_long_streams_equals_numpy(start_weight, monkeypatch):
    """Thousands of frames: several SIMD batches of windows (full, partial and
    irregular ones from t* and pruning) and, with chunks of 97 frames, state
    carried from kernel call to kernel call; lost frames and ties included."""
    monkeypatch.setattr(stream_module, "_KERNEL_CHUNK", 97)
    rng = np.random.default_rng(11)
    tmpl = smooth_random(rng, 12, 3)
    X, _, _ = stream_with_occurrences(rng, tmpl, 2500, (0.7, 1.0, 1.6), noise=0.02)
    X[[400, 401, 402, 1300]] = np.nan
    X[1800:2100] = np.round(X[1800:2100] * 4) / 4       # coarse values: ties
    tmpl_ties = tmpl.copy()
    tmpl_ties[::2] = np.round(tmpl[::2] * 4) / 4
    numpy_engine = "incremental" if start_weight == "unit" else "windows"
    for R in (tmpl, tmpl_ties):
        for cfg in (dict(), dict(every=3), dict(prune_above=0.08), dict(window=30)):
            cfg = dict(start_weight=start_weight, **cfg)
            engine = numpy_engine if "window" not in cfg else "windows"
            want = match_stream(R, X, config=StreamConfig(engine=engine, **cfg))
            _same(want, match_stream(R, X, config=StreamConfig(engine="numba", **cfg)))
    # and against the plain matcher on the first frames (a lost frame among them)
    for cfg in (dict(), dict(prune_above=0.08)):
        plain = match_stream(tmpl, X[:450], config=StreamConfig(
            engine="plain", start_weight=start_weight, **cfg))
        _same(plain, match_stream(tmpl, X[:450], config=StreamConfig(
            engine="numba", start_weight=start_weight, **cfg)))


@settings(max_examples=60, deadline=None)
@given(cases(), st.booleans())
def test_compiled_local_distances_equal_numpy(pair, weighted):
    R, X = pair
    k = R.shape[1]
    w = np.array([1.0, 0.3, 2.5][:k]) if weighted else np.ones(k)
    lost = np.isnan(X).any(axis=1)
    got = K.local_distances(R, np.ascontiguousarray(X.T), w, lost)
    assert np.array_equal(got, local_distances(R, X, w))


@settings(max_examples=80, deadline=None)
@given(cases(), st.sampled_from([None, 1, 3, 6, 40]))
def test_compiled_lower_bound_equals_numpy(pair, window):
    R, X = pair
    M, k = R.shape
    N = 2 * M - 1 if window is None else window
    d = local_distances(R, X, np.ones(k))
    shortest, longest, _ = feasible_lengths(M)
    assert np.array_equal(K.lower_bound(d, N, float(k), shortest, longest),
                          lower_bound(d, N, float(k)))


def test_compiled_lower_bound_equals_numpy_across_blocks():
    """Longer than the kernel's block of 2048 frames, lost frames inside."""
    rng = np.random.default_rng(3)
    R, X = rng.random((20, 2)), rng.random((5000, 2))
    X[[0, 2047, 2048, 4100]] = np.nan
    d = local_distances(R, X, np.ones(2))
    shortest, longest, _ = feasible_lengths(20)
    for N in (39, 50):
        assert np.array_equal(K.lower_bound(d, N, 2.0, shortest, longest),
                              lower_bound(d, N, 2.0))


def test_short_stream_long_template_with_pruning():
    """A stream shorter than the template (no match can end anywhere): every
    engine agrees, and the pruning bound needs no frames before the stream."""
    rng = np.random.default_rng(8)
    R, X = rng.random((30, 2)), rng.random((9, 2))
    for sw in ("eq3.19", "unit"):
        cfg = dict(start_weight=sw, prune_above=0.5)
        plain = match_stream(R, X, config=StreamConfig(engine="plain", **cfg))
        assert np.isnan(plain.dissimilarity).all()
        _same(plain, match_stream(R, X, config=StreamConfig(engine="numba", **cfg)))
        _same(plain, match_stream(R, X, config=StreamConfig(engine="windows", **cfg)))


def test_without_numba_numpy_takes_over(monkeypatch):
    rng = np.random.default_rng(4)
    R, X = rng.random((6, 2)), rng.random((200, 2))
    with_numba = [match_stream(R, X, config=StreamConfig(start_weight=sw))
                  for sw in ("eq3.19", "unit")]
    assert [m.engine for m in with_numba] == ["numba-windows", "numba-incremental"]
    monkeypatch.setattr(stream_module, "compiled_kernels", lambda: None)
    without = [match_stream(R, X, config=StreamConfig(start_weight=sw))
               for sw in ("eq3.19", "unit")]
    assert [m.engine for m in without] == ["windows", "incremental"]
    for a, b in zip(with_numba, without):
        _same(a, b)
    assert resolve_engine(StreamConfig(engine="windows"), 6) == "windows"
    with pytest.raises(HiatrackError, match="numba"):
        resolve_engine(StreamConfig(engine="numba"), 6)


@pytest.mark.parametrize("code", [
    "import hiatrack.recognition",
    "from cli.main import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass",
])
def test_numba_is_imported_only_when_matching(code):
    check = code + "\nimport sys\nassert 'numba' not in sys.modules, 'numba imported'\n"
    result = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True,
                            cwd=Path(__file__).resolve().parents[2])
    assert result.returncode == 0, result.stderr
