"""Dynamic Time Warping with the slope-constrained steps of §3.6 (eq. 3.16–3.22).

Notation of the dissertation, 0-based in code: a reference pattern ``R``
(M frames) and a test pattern ``T`` (N frames) of k-dimensional feature
vectors; ``d[i, j]`` is the local distance of eq. 3.16 between ``R(i)`` and
``T(j)``; ``S[i, j]`` the cumulative distance. With 1-based ``(i, j)`` as
printed:

* eq. 3.17–3.18: ``S(i, 0) = inf`` and ``S(i, 1) = inf`` for ``i >= 2``
  (in code: column 0 holds only row 0; "column -1" is infinite);
* eq. 3.19: ``S(1, j) = j d(1, j)``: a path may begin at any test frame
  (open begin), the start cell weighted by its position ``j`` in the test
  pattern;
* eq. 3.20 (row 2) and eq. 3.21 (rows 3…M), for ``j >= 2``::

      S(i, j) = min( S(i-1, j-2) + 3/2 (d(i, j-1) + d(i, j)),     # slope 1/2
                     S(i-1, j-1) + 2 d(i, j),                      # slope 1
                     S(i-2, j-1) + 3/2 (d(i-1, j) + d(i, j)) )     # slope 2

  where row 2 replaces the third line by the vertical step
  ``S(1, j) + d(2, j)``;
* eq. 3.22: ``D = S(M, N) / (k (t - s + M))`` where the optimal path begins
  at test frame ``s`` and ends at ``t`` (the last test frame): with 0-based
  indices into the test pattern, ``t - s = N - 1 - s``.

Each step's weight is the number of grid points it advances (``Δi + Δj``),
shared among the points it charges: a step of slope 1/2 passes the point
``(i, j-1)`` and a step of slope 2 the point ``(i-1, j)``. The returned path
lists every point, intermediate ones included, with its weight, so
``S == sum(path_weight * d[path])``.

Ties between the three candidates go to the first one in the order printed
(slope 1/2, slope 1, slope 2), here and in every fast variant
(:mod:`hiatrack.recognition.stream`), so that their start frames agree.

Departures, each an option that defaults to the dissertation:

* ``start_weight="unit"`` charges the start cell once, ``S(1, j) = d(1, j)``.
  Every step charges ``Δi + Δj``, so a path from ``(1, s)`` to ``(M, N)``
  then has total weight ``M + N - s`` (1-based ``s``), which is exactly
  the normaliser ``t - s + M`` of eq. 3.22: ``D`` becomes the average local
  distance on the path, as the text under eq. 3.22 describes it. With the
  printed ``j d(1, j)`` the total weight is ``M + N - 1`` whatever the start,
  so eq. 3.22 overstates late-starting (faster) matches by up to a factor of
  about 2, and the values depend on the window length N. The unit weight also
  makes the continuous matcher incremental (O(M) per frame).
* ``open_begin=False`` fixes the start at ``(1, 1)`` (segmented patterns:
  :func:`hiatrack.recognition.classify.classify` and template clustering).
* With per-dimension ``weights`` (eq. 3.16 "unweighted" in the text), the
  ``k`` of eq. 3.22 becomes their sum, so ``D`` stays an average per
  dimension (unit weights: the sum is k).
* Test frames with a NaN feature (lost frames of a track) have infinite local
  distance: no warping path may use them.

References
----------
D. M. Gavrila, *Vision-based 3-D tracking of humans in action*, PhD thesis,
University of Maryland, 1996, §3.6, eq. 3.16–3.22.
C. Myers, L. Rabiner, A. Rosenberg, Performance tradeoffs in dynamic time
warping algorithms for isolated word recognition, IEEE Trans. ASSP 28(6),
1980 (the dissertation's [66]).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.errors import HiatrackError

#: The start-cell weights: ``"eq3.19"`` (``S(1, j) = j d(1, j)``, as printed)
#: and ``"unit"`` (``S(1, j) = d(1, j)``; see the module docstring).
START_WEIGHTS = ("eq3.19", "unit")

# predecessor codes, in tie-breaking order (eq. 3.20-3.21 top to bottom)
_SLOPE_HALF, _SLOPE_ONE, _SLOPE_TWO = 0, 1, 2


@dataclasses.dataclass(frozen=True, eq=False)
class DTWResult:
    """The optimal warping path of :func:`dtw`.

    Attributes
    ----------
    distance : float
        ``D`` of eq. 3.22: the cumulative distance over ``W (t - s + M)``,
        ``W`` the sum of the dimension weights (k when unweighted); ``inf``
        when no path exists.
    cost : float
        ``S(M, N)``, the cumulative distance (eq. 3.17–3.21).
    start : int
        0-based test frame where the path begins (``s``); -1 when no path.
    path : (L, 2) int64
        The path's grid points ``(i, j)`` (reference frame, test frame),
        0-based, from ``(0, start)`` to ``(M - 1, N - 1)``, intermediate
        points of the slope-1/2 and slope-2 steps included; empty when no
        path.
    path_weight : (L,) float64
        The weight of each point in ``cost``: ``cost == sum(path_weight *
        d[path[:, 0], path[:, 1]])``.
    """

    distance: float
    cost: float
    start: int
    path: np.ndarray
    path_weight: np.ndarray

    @property
    def matched(self) -> bool:
        """Whether a warping path exists (the slope constraint allows the
        lengths, and it avoids lost test frames)."""
        return self.start >= 0


def as_patterns(reference, test, weights=None):
    """Check and convert the inputs of the DTW functions.

    Parameters
    ----------
    reference : (M, k) or (M,) array_like, finite
    test : (N, k) or (N,) array_like; a row with a NaN is a lost frame
    weights : (k,) array_like, optional
        Non-negative, with a positive sum; default all ones.

    Returns
    -------
    reference : (M, k) float64
    test : (N, k) float64
    weights : (k,) float64
    """
    reference = _as_2d(reference, "reference")
    test = _as_2d(test, "test")
    if reference.shape[1] != test.shape[1]:
        raise HiatrackError(f"reference has {reference.shape[1]} feature(s) per frame, test "
                            f"{test.shape[1]}")
    if not np.all(np.isfinite(reference)):
        raise HiatrackError("reference pattern holds NaN or infinite values")
    if np.any(np.isinf(test)):
        raise HiatrackError("test pattern holds infinite values (use NaN for lost frames)")
    return reference, test, check_weights(weights, reference.shape[1])


def _as_2d(x, name):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0 or x.shape[1] == 0:
        raise HiatrackError(f"{name} pattern must have shape (frames, features) with at least "
                            f"one of each, got {x.shape}")
    return x


def check_weights(weights, k: int) -> np.ndarray:
    """(k,) float64 dimension weights (ones when None); checked."""
    if weights is None:
        return np.ones(k)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != (k,):
        raise HiatrackError(f"weights must hold one value per feature ({k}), got {w.size}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or not w.sum() > 0:
        raise HiatrackError("weights must be finite, non-negative and not all zero")
    return w


def check_start_weight(start_weight: str) -> str:
    if start_weight not in START_WEIGHTS:
        raise HiatrackError(f"start_weight must be one of {', '.join(START_WEIGHTS)}, "
                            f"got {start_weight!r}")
    return start_weight


def local_distances(reference: np.ndarray, test: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Eq. 3.16: the weighted L1 distance of every reference and test frame.

    Parameters
    ----------
    reference : (M, k) float64
    test : (N, k) float64, NaN rows for lost frames
    weights : (k,) float64

    Returns
    -------
    d : (M, N) float64
        ``d[i, j] = sum_k w_k |R_k(i) - T_k(j)|``; ``inf`` in the columns of
        lost test frames.

    Notes
    -----
    The dimensions are added one after the other, always in the same order,
    so that every matcher computes bit-identical distances whatever the
    shapes.
    """
    M, k = reference.shape
    N = test.shape[0]
    d = np.zeros((M, N))
    test_by_feature = np.ascontiguousarray(test.T)          # (k, N)
    chunk = max(256, 65536 // max(M, 1))                    # frames per block, cache-sized
    tmp = np.empty((M, min(chunk, N)))
    for a in range(0, N, chunk):
        b = min(a + chunk, N)
        block, t = d[:, a:b], tmp[:, :b - a]
        for c in range(k):
            np.subtract(reference[:, c, None], test_by_feature[c, None, a:b], out=t)
            np.abs(t, out=t)
            if weights[c] != 1.0:
                t *= weights[c]
            block += t
    lost = np.isnan(test).any(axis=1)
    if lost.any():
        d[:, lost] = np.inf
    return d


def first_row(d0: np.ndarray, start_weight: str, open_begin: bool = True) -> np.ndarray:
    """Row 1 of the cumulative distance, eq. 3.19.

    Parameters
    ----------
    d0 : (N,) float64
        ``d(1, j)`` for every test frame.

    Returns
    -------
    S0 : (N,) float64
        ``j d(1, j)`` (1-based ``j``; ``"eq3.19"``) or ``d(1, j)``
        (``"unit"``); with ``open_begin=False`` only the first test frame can
        start a path.
    """
    if start_weight == "eq3.19":
        S0 = np.arange(1, d0.shape[0] + 1, dtype=np.float64) * d0
    else:
        S0 = d0.copy()
    if not open_begin:
        S0[1:] = np.inf
    return S0


def cumulative(d: np.ndarray, *, start_weight: str = "eq3.19",
               open_begin: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The forward stage: eq. 3.17–3.21 over the whole grid.

    Parameters
    ----------
    d : (M, N) float64
        Local distances (eq. 3.16).
    start_weight : {"eq3.19", "unit"}
    open_begin : bool

    Returns
    -------
    S : (M, N) float64
        Cumulative distances, ``inf`` where no path reaches.
    predecessor : (M, N) int8
        Chosen candidate per point (0: slope 1/2, 1: slope 1, 2: slope 2 or,
        in row 1, the vertical step of eq. 3.20); -1 in row 0 and where
        ``S`` is infinite through eq. 3.17–3.18.
    """
    M, N = d.shape
    S = np.full((M, N), np.inf)
    P = np.full((M, N), -1, dtype=np.int8)
    S[0] = first_row(d[0], start_weight, open_begin)            # eq. 3.19
    if M == 1:
        return S, P
    rows = np.arange(M - 1)
    for j in range(1, N):                                       # column 0: eq. 3.17-3.18
        cand = np.full((3, M - 1), np.inf)
        if j >= 2:
            cand[_SLOPE_HALF] = S[:-1, j - 2] + 1.5 * (d[1:, j - 1] + d[1:, j])
        cand[_SLOPE_ONE] = S[:-1, j - 1] + 2.0 * d[1:, j]
        cand[_SLOPE_TWO, 0] = S[0, j] + d[1, j]                  # eq. 3.20, third line
        cand[_SLOPE_TWO, 1:] = S[:-2, j - 1] + 1.5 * (d[1:-1, j] + d[2:, j])  # eq. 3.21
        best = np.argmin(cand, axis=0)                          # first minimum on ties
        S[1:, j] = cand[best, rows]
        P[1:, j] = best
    return S, P


def backtrack(S: np.ndarray, P: np.ndarray, *, start_weight: str = "eq3.19",
              end: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The backward stage: the optimal path to ``(M - 1, end)``.

    Parameters
    ----------
    S, P : (M, N)
        From :func:`cumulative`.
    end : int, optional
        Test frame where the path ends (default the last, ``N - 1``).

    Returns
    -------
    path : (L, 2) int64
        Points ``(i, j)`` from the start to the end, intermediate points
        included (empty when ``S`` is infinite there).
    path_weight : (L,) float64
    """
    M, N = S.shape
    j = N - 1 if end is None else int(end)
    i = M - 1
    if not np.isfinite(S[i, j]):
        return np.zeros((0, 2), np.int64), np.zeros(0)
    points, weights = [], []
    while i > 0:
        code = P[i, j]
        if code == _SLOPE_HALF:        # (i-1, j-2) -> (i, j-1) -> (i, j)
            points += [(i, j), (i, j - 1)]
            weights += [1.5, 1.5]
            i, j = i - 1, j - 2
        elif code == _SLOPE_ONE:       # (i-1, j-1) -> (i, j)
            points.append((i, j))
            weights.append(2.0)
            i, j = i - 1, j - 1
        elif i == 1:                   # eq. 3.20: (1, j) -> (2, j)
            points.append((i, j))
            weights.append(1.0)
            i = 0
        else:                          # (i-2, j-1) -> (i-1, j) -> (i, j)
            points += [(i, j), (i - 1, j)]
            weights += [1.5, 1.5]
            i, j = i - 2, j - 1
    points.append((0, j))
    weights.append(float(j + 1) if start_weight == "eq3.19" else 1.0)
    return np.array(points[::-1], np.int64), np.array(weights[::-1])


def normalized(cost: float, start: int, n_test: int, n_reference: int,
               weight_sum: float) -> float:
    """Eq. 3.22: ``D = S / (W (t - s + M))`` with ``t = n_test - 1``."""
    if start < 0 or not np.isfinite(cost):
        return np.inf
    return cost / (weight_sum * (n_test - 1 - start + n_reference))


def dtw(reference, test, *, weights=None, start_weight: str = "eq3.19",
        open_begin: bool = True) -> DTWResult:
    """Match a test pattern against a reference pattern (§3.6, eq. 3.16–3.22).

    The path ends at the last frames of both patterns and may begin at any
    test frame (open begin, eq. 3.19); its slope lies between 1/2 and 2, so a
    path exists only when ``ceil((M - 1) / 2) + 1 <= N``, and it covers at
    most ``2M - 1`` test frames.

    Parameters
    ----------
    reference : (M, k) or (M,) array_like, float
        Reference pattern ``R``, finite (features normalized to [0, 1] in
        the dissertation; any units work).
    test : (N, k) or (N,) array_like, float
        Test pattern ``T``; rows with NaN are lost frames, which no path uses.
    weights : (k,) array_like, optional
        Per-dimension weights of the L1 distance (eq. 3.16); default ones.
    start_weight : {"eq3.19", "unit"}
        Weight of the start cell: ``j`` as printed in eq. 3.19, or 1 (see
        the module docstring).
    open_begin : bool
        False fixes the start at the first test frame (segmented patterns).

    Returns
    -------
    DTWResult
        ``distance`` (eq. 3.22), ``cost`` (``S(M, N)``), ``start``, ``path``
        and ``path_weight``; ``matched`` is False (distance ``inf``) when no
        path exists.
    """
    reference, test, w = as_patterns(reference, test, weights)
    check_start_weight(start_weight)
    d = local_distances(reference, test, w)
    S, P = cumulative(d, start_weight=start_weight, open_begin=open_begin)
    path, path_weight = backtrack(S, P, start_weight=start_weight)
    cost = float(S[-1, -1])
    start = int(path[0, 1]) if len(path) else -1
    M, N = d.shape
    return DTWResult(normalized(cost, start, N, M, float(w.sum())), cost, start,
                     _readonly(path), _readonly(path_weight))


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def feasible_lengths(n_reference: int) -> tuple[int, int, int]:
    """How many test frames a warping path covers, by the slope constraint.

    Returns
    -------
    (shortest, longest, least_test) : (int, int, int)
        A path covers ``t - s + 1`` test frames with ``shortest = 1 +
        ceil((M - 2) / 2)`` (the vertical step of eq. 3.20, then slopes of 2)
        and ``longest = 2M - 1`` (slopes of 1/2); a test pattern needs
        ``least_test = 1 + ceil((M - 1) / 2)`` frames for any path to exist
        (the vertical step cannot leave the first test frame, eq. 3.18).
        For ``M = 1``: 1, 1, 1.
    """
    M = int(n_reference)
    if M <= 1:
        return 1, 1, 1
    return 1 + (M - 1) // 2, 2 * M - 1, 1 + M // 2


# -- batched forward stage (no back-tracking: the start is carried along) --------------------
class ForwardColumns:
    """The forward stage of eq. 3.17–3.21, one test column at a time, for a
    batch of independent grids of the same reference length (B grids of M
    rows), carrying along the start of the best path to every point instead
    of the predecessors.

    Every fast matcher in :mod:`hiatrack.recognition.stream` and the batched
    distances below use it; it performs the same floating-point operations
    as :func:`cumulative` in the same order and resolves ties the same way
    (the first candidate in print order wins: a later candidate replaces the
    best only when strictly smaller), so its costs are bit-identical and its
    starts are those of :func:`backtrack`. The minimum is taken with
    ``np.minimum`` and the start chosen by arithmetic on the comparison (no
    data-dependent branches, which cost several times more on random data).

    Call :meth:`step` with the local distances of column 0, 1, 2, … of every
    grid; :attr:`S` and :attr:`start` then hold the newest column.

    Parameters
    ----------
    n_reference : int
        M.
    batch : int
        B.
    start_weight : {"eq3.19", "unit"}
    open_begin : bool

    Attributes
    ----------
    S : (M, B) float64
        Cumulative distances of the newest column (do not modify).
    start : (M, B) int32
        The column where the best path to each point begins (-1: none).
    """

    def __init__(self, n_reference: int, batch: int, *, start_weight: str = "eq3.19",
                 open_begin: bool = True):
        self.M, self.B = int(n_reference), int(batch)
        self.start_weight, self.open_begin = start_weight, open_begin
        shape = (self.M, self.B)
        # three rotating columns: j - 2, j - 1 and the new one
        self._S = [np.full(shape, np.inf) for _ in range(3)]
        self._st = [np.full(shape, -1, np.int32) for _ in range(3)]
        self._d1 = np.full(shape, np.inf)        # d of column j - 1
        rows = (max(self.M - 1, 0), self.B)
        self._c = np.empty(rows)
        self._t = np.empty(rows)
        self._cst = np.empty(rows, np.int32)
        self._ti = np.empty(rows, np.int32)
        self._mask = np.empty(rows, bool)
        self.steps = 0

    @property
    def S(self) -> np.ndarray:
        return self._S[2]

    @property
    def start(self) -> np.ndarray:
        return self._st[2]

    def _take(self, best_start, candidate_start, mask):
        """``best_start = where(mask, candidate_start, best_start)``, branch-free."""
        ti = self._ti[:best_start.shape[0]]
        np.subtract(candidate_start, best_start, out=ti)
        np.multiply(ti, mask, out=ti)
        np.add(best_start, ti, out=best_start)

    def step(self, d: np.ndarray, *, column=None, first=None, rows=None) -> None:
        """Advance by one test column.

        Parameters
        ----------
        d : (M, B) float64
            Local distances of the new column; kept (not copied) for the next
            step, so it must not change until then.
        column : int or (B,) int, optional
            The column's 0-based position in each grid: the weight ``j + 1``
            of eq. 3.19 and the start recorded for row 0 (default: the number
            of steps taken before).
        first : (B,) bool, optional
            Grids for which this column is column 0 (eq. 3.17-3.18: nothing
            but row 0 is reachable there); the first step is column 0 of
            every grid.
        rows : (int, int), optional
            Compute only rows ``lo … hi`` (inclusive) of this column; the
            others hold undefined values. Safe when every point outside is
            known to lie on no path of interest (see
            :func:`relevant_rows`), because the predecessors of a point on
            such a path are on it too.
        """
        j = self.steps if column is None else column
        self.steps += 1
        M = self.M
        lo, hi = (0, M - 1) if rows is None else rows
        # rotate the buffers: the oldest (j - 3) becomes the new column
        self._S = [self._S[1], self._S[2], self._S[0]]
        self._st = [self._st[1], self._st[2], self._st[0]]
        S2, S1, S = self._S
        st2, st1, start = self._st
        d_prev = self._d1
        self._d1 = d
        if lo == 0:
            # row 0, eq. 3.19 (the same expression as first_row)
            if self.start_weight == "eq3.19":
                np.multiply(np.asarray(j, np.float64) + 1.0, d[0], out=S[0])
            else:
                S[0] = d[0]
            start[0] = j
            if not self.open_begin:
                if np.ndim(j) == 0:
                    if j != 0:
                        S[0] = np.inf
                else:
                    S[0][np.asarray(j) != 0] = np.inf
        a, b = max(lo, 1), hi + 1          # rows a .. b-1 of eq. 3.20-3.21
        if a < b:
            n = b - a
            c, t, cst, mask = self._c[:n], self._t[:n], self._cst[:n], self._mask[:n]
            best, bst = S[a:b], start[a:b]
            # slope 1/2: S[i-1, j-2] + 1.5 (d[i, j-1] + d[i, j]); column -1 is infinite
            np.add(d_prev[a:b], d[a:b], out=t)
            np.multiply(1.5, t, out=t)
            np.add(S2[a - 1:b - 1], t, out=best)
            bst[...] = st2[a - 1:b - 1]
            # slope 1: S[i-1, j-1] + 2 d[i, j]
            np.multiply(2.0, d[a:b], out=t)
            np.add(S1[a - 1:b - 1], t, out=c)
            np.less(c, best, out=mask)
            np.minimum(best, c, out=best)
            self._take(bst, st1[a - 1:b - 1], mask)
            # slope 2: in row 1 the vertical step of eq. 3.20, in rows 2.. eq. 3.21
            r = 0
            if a == 1:
                np.add(S[0], d[1], out=c[0])
                cst[0] = start[0]
                r = 1
            if b > a + r:
                i0 = a + r                 # first row >= 2
                np.add(d[i0 - 1:b - 1], d[i0:b], out=t[r:])
                np.multiply(1.5, t[r:], out=t[r:])
                np.add(S1[i0 - 2:b - 2], t[r:], out=c[r:])
                cst[r:] = st1[i0 - 2:b - 2]
            np.less(c, best, out=mask)
            np.minimum(best, c, out=best)
            self._take(bst, cst, mask)
        if self.steps == 1:           # column 0 of every grid
            S[1:] = np.inf
            start[1:] = -1
        elif first is not None and np.any(first):
            S[1:, first] = np.inf
            start[1:, first] = -1


def relevant_rows(n_reference: int, remaining: int) -> tuple[int, int]:
    """The rows of a column from which the path can still reach the end.

    A point ``(i, j)`` of a DP node lies on a path to ``(M - 1, N - 1)``
    only if the ``r = N - 1 - j`` remaining columns allow the slopes 1/2 to
    2: ``ceil((M - 1 - i) / 2) <= r <= 2 (M - 1 - i)``; row 0 reaches row 1
    by the vertical step of eq. 3.20, so for it ``ceil((M - 2) / 2) <= r``.

    Returns
    -------
    (lo, hi) : (int, int)
        Inclusive; ``lo > hi`` when no row qualifies.
    """
    M, r = int(n_reference), int(remaining)
    hi = M - 1 - (r + 1) // 2
    lo = M - 1 - 2 * r
    lo = 0 if lo <= 1 else lo
    return lo, hi


def batched_distances(references, test, *, weights=None, start_weight: str = "eq3.19",
                      open_begin: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 3.22 for one test pattern against many references at once.

    The references may differ in length: they are stacked with padding rows
    at the end, which change nothing below them (a row depends on lower rows
    only), and each grid is read at its own last row.

    Parameters
    ----------
    references : (B, M, k) array or sequence of (M_b, k) arrays, finite
    test : (N, k) float64, NaN rows for lost frames
    weights : (k,), optional
    start_weight, open_begin
        As in :func:`dtw`.

    Returns
    -------
    distance : (B,) float64
        What :func:`dtw` returns as ``distance`` for each reference
        (bit-identical); ``inf`` where no path exists.
    start : (B,) int64
        The path's first test frame, -1 where no path exists.
    """
    refs = [np.asarray(r, dtype=np.float64) for r in references]
    B = len(refs)
    lengths = np.array([r.shape[0] for r in refs], np.int64)
    M, k = int(lengths.max()), refs[0].shape[1]
    test = np.asarray(test, dtype=np.float64)
    w = check_weights(weights, k)
    N = test.shape[0]
    padded = np.zeros((B, M, k))
    for b, r in enumerate(refs):
        padded[b, :len(r)] = r
    # (N, M, B): column j of every grid is contiguous
    d = np.ascontiguousarray(
        local_distances(padded.reshape(B * M, k), test, w).reshape(B, M, N).transpose(2, 1, 0))
    fwd = ForwardColumns(M, B, start_weight=start_weight, open_begin=open_begin)
    for j in range(N):
        fwd.step(d[j])
    cols = np.arange(B)
    cost = fwd.S[lengths - 1, cols].copy()
    start = fwd.start[lengths - 1, cols].astype(np.int64)
    ok = np.isfinite(cost) & (start >= 0)
    distance = np.full(B, np.inf)
    distance[ok] = cost[ok] / (float(w.sum()) * (N - 1 - start[ok] + lengths[ok]))
    start[~ok] = -1
    return distance, start
