"""1-NN classification with the DTW of §3.6 (hiatrack.recognition.classify)
and detections by threshold and non-maximum suppression
(hiatrack.recognition.detect)."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.recognition import classify, detect, distance_matrix, dtw


def cylinder_bell_funnel(rng, n_per_class, length=64):
    """Saito's Cylinder-Bell-Funnel series (a classic synthetic data set for
    time-series classification), with random onset, duration and amplitude."""
    series, labels = [], []
    t = np.arange(length)
    for label in ("cylinder", "bell", "funnel"):
        for _ in range(n_per_class):
            a = int(rng.integers(length // 8, length // 4))
            b = a + int(rng.integers(length // 4, 3 * length // 4))
            amp = 6 + rng.normal()
            inside = (t >= a) & (t <= b)
            shape = {"cylinder": np.ones(length),
                     "bell": (t - a) / max(b - a, 1),
                     "funnel": (b - t) / max(b - a, 1)}[label]
            series.append(amp * shape * inside + rng.normal(0, 1, length))
            labels.append(label)
    return series, labels


def test_distance_matrix_equals_dtw_and_handles_unequal_lengths():
    rng = np.random.default_rng(0)
    train = [rng.random((n, 2)) for n in (8, 10, 8, 13)]
    test = [rng.random((n, 2)) for n in (9, 6)]
    D = distance_matrix(test, train)
    for a, x in enumerate(test):
        for b, r in enumerate(train):
            assert D[a, b] == dtw(r, x, open_begin=False).distance
    # univariate series of shape (n,)
    U = distance_matrix([rng.random(7)], [rng.random(9), rng.random(30)])
    assert np.isfinite(U[0, 0]) and U[0, 1] == np.inf      # 30 vs 7: beyond slope 2


def test_classifies_cylinder_bell_funnel():
    rng = np.random.default_rng(1)
    train, train_labels = cylinder_bell_funnel(rng, 8)
    test, test_labels = cylinder_bell_funnel(rng, 10)
    res = classify(train, train_labels, test)
    accuracy = np.mean([p == t for p, t in zip(res.labels, test_labels)])
    assert accuracy >= 0.9
    assert np.all(res.nearest >= 0) and np.all(np.isfinite(res.distance))


def test_multivariate_and_unmatchable():
    rng = np.random.default_rng(2)
    base = [np.cumsum(rng.normal(size=(21, 3)), axis=0) for _ in range(3)]
    train = [b + rng.normal(0, 0.1, b.shape) for b in base]
    test = [b[::2] + rng.normal(0, 0.1, b[::2].shape) for b in base]   # half as long
    res = classify(train, ["a", "b", "c"], test)
    assert res.labels == ["a", "b", "c"]
    none = classify(train, ["a", "b", "c"], [np.zeros((3, 3))])
    assert none.labels == [None] and none.nearest[0] == -1 and none.distance[0] == np.inf
    with pytest.raises(HiatrackError, match="labels"):
        classify(train, ["a"], test)
    with pytest.raises(HiatrackError, match="features"):
        classify(train, ["a", "b", "c"], [np.zeros((10, 2))])


def test_detection_keeps_the_best_of_overlapping_candidates():
    D = np.full(30, np.nan)
    start = np.full(30, -1)
    D[5:12] = [0.5, 0.3, 0.2, 0.25, 0.4, 0.6, 0.9]
    start[5:12] = [1, 2, 3, 3, 4, 5, 6]
    D[20:24] = [0.35, 0.1, 0.2, 0.5]
    start[20:24] = [9, 15, 16, 16]        # frame 20's match overlaps the first one
    found = detect(D, start, 0.45, label="x")
    assert [(d.start, d.end, d.dissimilarity) for d in found] == [(3, 7, 0.2), (15, 21, 0.1)]
    assert detect(D, start, 0.05) == []
    with pytest.raises(HiatrackError, match="finite"):
        detect(D, start, np.nan)
