"""Reference patterns (templates): cutting, clustering, dimension weights (§3.6).

"In practice one may have a set of P (segmented) training patterns of the
same class. A standard clustering approach can be used to divide this set in
K < P groups, based on distance measure D, from which K reference patterns
are chosen. Weighting of the k dimensions in the distance function d(i, j)
can be based on the variance of feature values of the different patterns of
a group, when warped to the reference pattern."

* The distance between two segmented patterns is eq. 3.22 with both ends
  fixed (``open_begin=False``), symmetrized: ``(D(a, b) + D(b, a)) / 2``.
* Clustering is k-medoids (PAM: greedy BUILD, then SWAP while a swap of a
  medoid and a non-medoid lowers the total distance); a group's reference is
  its medoid, a real training pattern.
* Each member is warped to its reference along the optimal path (the mean of
  the member frames matched to each reference frame). A dimension's weight is
  ``1 / (sigma_k + sigma_floor)``, ``sigma_k`` the standard deviation over the
  members, averaged over the reference frames; weights are scaled to mean 1.
  A dimension in which the members disagree counts less; ``sigma_floor``
  (0.02 of the normalized range) keeps a dimension that never varies from
  dominating.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.recognition.dtw import as_patterns, check_weights, dtw, feasible_lengths
from hiatrack.recognition.features import FeatureSpec

#: Standard-deviation floor of the variance weights (normalized units).
SIGMA_FLOOR = 0.02


@dataclasses.dataclass(frozen=True, eq=False)
class Template:
    """A labelled reference pattern.

    Attributes
    ----------
    label : str
        Class name (no ``/``: it names an HDF5 group of the match file).
    features : (M, k) float64
        Normalized feature vectors of the reference (M >= 2 frames).
    spec : FeatureSpec
        The features' names and the ranges that normalized them.
    weights : (k,) float64
        Dimension weights of eq. 3.16 (ones unless trained).
    source : str
        Where it was cut from (free text, e.g. ``"track.h5 human 0 frames
        10:25"``).
    members : int
        Training patterns of its group (1 for a single cut).
    threshold : float or None
        Suggested detection threshold on ``D``, if known.
    """

    label: str
    features: np.ndarray
    spec: FeatureSpec
    weights: np.ndarray | None = None
    source: str = ""
    members: int = 1
    threshold: float | None = None

    def __post_init__(self):
        check_label(self.label)
        f = np.array(self.features, dtype=np.float64)
        if f.ndim != 2 or f.shape[1] != self.spec.k:
            raise HiatrackError(f"template {self.label}: features must have shape (M, "
                                f"{self.spec.k}), got {f.shape}")
        if f.shape[0] < 2:
            raise HiatrackError(f"template {self.label}: needs at least 2 frames, got "
                                f"{f.shape[0]}")
        if not np.all(np.isfinite(f)):
            raise HiatrackError(f"template {self.label}: features hold NaN (lost frames)")
        w = check_weights(self.weights, self.spec.k).copy()
        f.setflags(write=False)
        w.setflags(write=False)
        object.__setattr__(self, "features", f)
        object.__setattr__(self, "weights", w)
        if self.threshold is not None:
            object.__setattr__(self, "threshold", float(self.threshold))

    @property
    def n_frames(self) -> int:
        return self.features.shape[0]


def check_label(label) -> str:
    """A label usable as an HDF5 group name."""
    if not isinstance(label, str) or not label.strip() or "/" in label or label in (".", ".."):
        raise HiatrackError(f"label must be a non-empty name without '/', got {label!r}")
    return label


def cut(features: np.ndarray, frames: np.ndarray, lost: np.ndarray, start: int,
        stop: int) -> np.ndarray:
    """The rows of a track between two frame numbers.

    Parameters
    ----------
    features : (T, k) float64
    frames : (T,) int64
        Frame number of each row (the track's ``/frames``).
    lost : (T,) bool
    start, stop : int
        Frame numbers, ``stop`` exclusive (``10:25`` is frames 10 … 24).

    Returns
    -------
    pattern : (M, k) float64

    Raises
    ------
    HiatrackError
        A range reaching outside the track, fewer than 2 frames in it, or a
        lost frame among them.
    """
    frames = np.asarray(frames)
    if len(frames) and (start < frames.min() or stop > frames.max() + 1):
        raise HiatrackError(f"frames {start}:{stop} reach outside the track, which holds "
                            f"frames {int(frames.min())}..{int(frames.max())}")
    rows = np.flatnonzero((frames >= start) & (frames < stop))
    if len(rows) < 2:
        raise HiatrackError(f"frames {start}:{stop}: {len(rows)} frame(s) of the track lie "
                            f"there (it holds frames {frames.min() if len(frames) else '-'}"
                            f"..{frames.max() if len(frames) else '-'}); a template needs 2 "
                            "or more")
    bad = rows[np.asarray(lost)[rows]]
    if len(bad):
        raise HiatrackError(f"frames {start}:{stop}: frame {int(frames[bad[0]])} is lost "
                            f"({len(bad)} lost in all); cut elsewhere or use --fill-gaps")
    return np.asarray(features, dtype=np.float64)[rows]


def pattern_distances(patterns, *, weights=None) -> np.ndarray:
    """Symmetrized eq. 3.22 between segmented patterns (both ends fixed).

    Parameters
    ----------
    patterns : sequence of (M_p, k) float64
    weights : (k,), optional

    Returns
    -------
    D : (P, P) float64, symmetric, zero diagonal

    Raises
    ------
    HiatrackError
        Two patterns whose lengths the slope constraint cannot align.
    """
    P = len(patterns)
    D = np.zeros((P, P))
    for a, b in itertools.combinations(range(P), 2):
        ab = dtw(patterns[a], patterns[b], weights=weights, open_begin=False).distance
        ba = dtw(patterns[b], patterns[a], weights=weights, open_begin=False).distance
        if not (np.isfinite(ab) and np.isfinite(ba)):
            raise HiatrackError(f"training patterns {a} ({len(patterns[a])} frames) and {b} "
                                f"({len(patterns[b])} frames): the lengths differ too much "
                                "for slopes between 1/2 and 2")
        D[a, b] = D[b, a] = 0.5 * (ab + ba)
    return D


@dataclasses.dataclass(frozen=True, eq=False)
class Clustering:
    """k-medoids result.

    Attributes
    ----------
    medoids : (K,) int64
        Indices of the reference patterns, ascending.
    assignment : (P,) int64
        Group of each pattern (an index into ``medoids``).
    cost : float
        Sum of the distances of every pattern to its medoid.
    """

    medoids: np.ndarray
    assignment: np.ndarray
    cost: float


def k_medoids(distances: np.ndarray, n_clusters: int, *, max_swaps: int = 1000) -> Clustering:
    """Partitioning Around Medoids (Kaufman and Rousseeuw), deterministic.

    Parameters
    ----------
    distances : (P, P) float64, symmetric, finite
    n_clusters : int, 1 <= K <= P

    Returns
    -------
    Clustering
        A local optimum: no exchange of one medoid with one other pattern
        lowers the cost. Ties go to the lower index.
    """
    D = np.asarray(distances, dtype=np.float64)
    P = D.shape[0]
    K = int(n_clusters)
    if not 1 <= K <= P:
        raise HiatrackError(f"clusters must lie in 1..{P} (the training patterns), got {K}")

    def cost_of(meds):
        return float(D[:, meds].min(axis=1).sum())

    # BUILD: the most central pattern, then the one that lowers the cost most
    medoids = [int(np.argmin(D.sum(axis=1)))]
    while len(medoids) < K:
        best, best_cost = -1, np.inf
        for o in range(P):
            if o in medoids:
                continue
            c = cost_of(medoids + [o])
            if c < best_cost:
                best, best_cost = o, c
        medoids.append(best)
    current = cost_of(medoids)
    # SWAP
    for _ in range(max_swaps):
        best_swap, best_cost = None, current
        for mi in range(K):
            for o in range(P):
                if o in medoids:
                    continue
                trial = medoids[:mi] + [o] + medoids[mi + 1:]
                c = cost_of(trial)
                if c < best_cost - 1e-12 * max(1.0, abs(best_cost)):
                    best_swap, best_cost = (mi, o), c
        if best_swap is None:
            break
        medoids[best_swap[0]] = best_swap[1]
        current = best_cost
    medoids = np.array(sorted(medoids), np.int64)
    assignment = np.argmin(D[:, medoids], axis=1).astype(np.int64)
    assignment[medoids] = np.arange(K)
    return Clustering(medoids, assignment, cost_of(list(medoids)))


def warp_to_reference(reference, pattern, *, weights=None) -> np.ndarray:
    """A pattern resampled onto the reference's frames along the optimal path.

    Parameters
    ----------
    reference : (M, k) float64
    pattern : (N, k) float64

    Returns
    -------
    warped : (M, k) float64
        Row i: the mean of the pattern frames that the path (both ends fixed,
        intermediate points included) matches to reference frame i.
    """
    reference, pattern, w = as_patterns(reference, pattern, weights)
    res = dtw(reference, pattern, weights=w, open_begin=False)
    if not res.matched:
        raise HiatrackError(f"a pattern of {len(pattern)} frames cannot be warped to a "
                            f"reference of {len(reference)} (slopes between 1/2 and 2)")
    M, k = reference.shape
    sums = np.zeros((M, k))
    counts = np.zeros(M)
    np.add.at(sums, res.path[:, 0], pattern[res.path[:, 1]])
    np.add.at(counts, res.path[:, 0], 1.0)
    return sums / counts[:, None]


def variance_weights(reference, members, *, sigma_floor: float = SIGMA_FLOOR) -> np.ndarray:
    """Dimension weights from the spread of a group's members (§3.6).

    Parameters
    ----------
    reference : (M, k) float64
    members : sequence of (N_p, k) float64
        The group's patterns (the reference itself may be among them).
    sigma_floor : float
        Added to each standard deviation.

    Returns
    -------
    weights : (k,) float64
        ``1 / (sigma_k + sigma_floor)`` scaled to mean 1; all ones for fewer
        than two members.
    """
    reference = np.asarray(reference, dtype=np.float64)
    k = reference.shape[1]
    if len(members) < 2:
        return np.ones(k)
    warped = np.stack([warp_to_reference(reference, m) for m in members])   # (P, M, k)
    sigma = np.sqrt(warped.var(axis=0).mean(axis=0))                        # (k,)
    w = 1.0 / (sigma + sigma_floor)
    return w * (k / w.sum())


def train_templates(patterns, label: str, spec: FeatureSpec, *, n_clusters: int = 1,
                    weighting: bool = True, sources=None) -> list[Template]:
    """K reference patterns of one class from P training patterns.

    Parameters
    ----------
    patterns : sequence of (M_p, k) float64
        Normalized training patterns (each >= 2 frames).
    label : str
        Class name; with K > 1 the templates are labelled ``label-1 …
        label-K`` (in medoid order).
    spec : FeatureSpec
    n_clusters : int
        K.
    weighting : bool
        Weight the dimensions by the members' variance (else ones).
    sources : sequence of str, optional
        Where each pattern came from (recorded in its template).

    Returns
    -------
    templates : list of Template, length K
        Each with ``members`` and a suggested ``threshold``
        (:func:`suggested_threshold`).
    """
    check_label(label)
    patterns = [np.asarray(p, dtype=np.float64) for p in patterns]
    if not patterns:
        raise HiatrackError("no training patterns")
    for p in patterns:
        if p.ndim != 2 or p.shape[1] != spec.k:
            raise HiatrackError(f"training patterns must have {spec.k} features per frame")
    D = pattern_distances(patterns) if len(patterns) > 1 else np.zeros((1, 1))
    clustering = k_medoids(D, n_clusters)
    out = []
    for g, m in enumerate(clustering.medoids):
        members = [patterns[p] for p in np.flatnonzero(clustering.assignment == g)]
        weights = (variance_weights(patterns[m], members) if weighting
                   else np.ones(spec.k))
        others = [D[m, p] for p in np.flatnonzero(clustering.assignment == g) if p != m]
        threshold = suggested_threshold(patterns[m], weights, others)
        name = label if len(clustering.medoids) == 1 else f"{label}-{g + 1}"
        source = sources[m] if sources is not None else ""
        out.append(Template(name, patterns[m], spec, weights, source, len(members), threshold))
    return out


#: Suggested threshold as a fraction of a template's spread (:func:`spread`).
THRESHOLD_OF_SPREAD = 0.5


def spread(features: np.ndarray, weights=None) -> float:
    """How far a pattern moves: ``D`` of the pattern against its own mean
    frame held still (the weighted L1 distance per dimension, averaged over
    the frames).

    Parameters
    ----------
    features : (M, k) float64
    weights : (k,), optional

    Returns
    -------
    float
        0 for a pattern that does not move.
    """
    f = np.asarray(features, dtype=np.float64)
    w = check_weights(weights, f.shape[1])
    return float((np.abs(f - f.mean(axis=0)) @ w).mean() / w.sum())


def suggested_threshold(features: np.ndarray, weights=None, member_distances=()) -> float:
    """A detection threshold on ``D`` for a template: half its
    :func:`spread` (a match must be much closer than holding still would
    be), and at least 1.5 times the farthest training pattern of its group.
    """
    t = THRESHOLD_OF_SPREAD * spread(features, weights)
    if len(member_distances):
        t = max(t, 1.5 * float(np.max(member_distances)))
    return t


def shortest_stream(template: Template) -> int:
    """The fewest frames a stream needs to hold one match (played at twice
    the template's speed)."""
    return feasible_lengths(template.n_frames)[2]
