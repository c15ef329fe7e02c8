"""1-nearest-neighbour classification of segmented sequences with the DTW of
§3.6 (eq. 3.16–3.22).

Each test sequence is the test pattern T, each training sequence a reference
R; the class is that of the training sequence with the smallest ``D``
(eq. 3.22). The sequences are segmented, so by default the warping path is
pinned to the first frames of both (``open_begin=False``) as well as to the
last. Sequences may have different lengths within the slope constraint (the
longer at most about twice the shorter: a pair outside it has ``D = inf``),
one feature (univariate, shape ``(n,)``) or several (``(n, k)``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.recognition.dtw import as_patterns, batched_distances, check_start_weight


@dataclasses.dataclass(frozen=True, eq=False)
class Classification:
    """What :func:`classify` found for each test sequence.

    Attributes
    ----------
    labels : list
        The predicted label (the nearest training sequence's), None where no
        training sequence can be aligned.
    nearest : (n_test,) int64
        Index of the nearest training sequence, -1 where none.
    distance : (n_test,) float64
        Its ``D``; ``inf`` where none.
    """

    labels: list
    nearest: np.ndarray
    distance: np.ndarray


def _series(x, name):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0:
        raise HiatrackError(f"{name} must have shape (frames,) or (frames, features)")
    return x


def distance_matrix(test_series, train_series, *, weights=None, start_weight: str = "eq3.19",
                    open_begin: bool = False) -> np.ndarray:
    """``D`` (eq. 3.22) of every test sequence against every training sequence.

    Parameters
    ----------
    test_series : sequence of (N_a,) or (N_a, k) array_like
    train_series : sequence of (M_b,) or (M_b, k) array_like
    weights : (k,), optional
    start_weight, open_begin
        As in :func:`hiatrack.recognition.dtw.dtw`.

    Returns
    -------
    D : (n_test, n_train) float64
        Equal to ``dtw(train_series[b], test_series[a], ...).distance``.
    """
    check_start_weight(start_weight)
    test = [_series(x, f"test sequence {a}") for a, x in enumerate(test_series)]
    train = [_series(x, f"training sequence {b}") for b, x in enumerate(train_series)]
    if not test or not train:
        raise HiatrackError("classification needs at least one training and one test sequence")
    k = train[0].shape[1]
    for group, what in ((train, "training"), (test, "test")):
        for i, x in enumerate(group):
            if x.shape[1] != k:
                raise HiatrackError(f"{what} sequence {i} has {x.shape[1]} features, the "
                                    f"first training sequence {k}")
    for x in train:
        as_patterns(x, x[:1], weights)   # finite references, valid weights
    D = np.empty((len(test), len(train)))
    for a, x in enumerate(test):
        D[a], _ = batched_distances(train, x, weights=weights, start_weight=start_weight,
                                    open_begin=open_begin)
    return D


def classify(train_series, train_labels, test_series, *, weights=None,
             start_weight: str = "eq3.19", open_begin: bool = False) -> Classification:
    """Label each test sequence by its nearest training sequence under DTW.

    Parameters
    ----------
    train_series : sequence of (M_b,) or (M_b, k) array_like, finite
    train_labels : sequence, one label per training sequence
    test_series : sequence of (N_a,) or (N_a, k) array_like (NaN rows: lost)
    weights : (k,), optional
        Dimension weights of eq. 3.16.
    start_weight, open_begin
        As in :func:`hiatrack.recognition.dtw.dtw`; ``open_begin=True`` lets
        a test sequence's match begin anywhere (it may hold a lead-in).

    Returns
    -------
    Classification
        Ties go to the first training sequence.
    """
    train_labels = list(train_labels)
    if len(train_labels) != len(train_series):
        raise HiatrackError(f"{len(train_series)} training sequences but "
                            f"{len(train_labels)} labels")
    D = distance_matrix(test_series, train_series, weights=weights,
                        start_weight=start_weight, open_begin=open_begin)
    nearest = np.argmin(D, axis=1).astype(np.int64)
    dist = D[np.arange(len(D)), nearest]
    nearest[~np.isfinite(dist)] = -1
    labels = [train_labels[n] if n >= 0 else None for n in nearest]
    return Classification(labels, nearest, dist)
