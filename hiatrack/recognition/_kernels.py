"""Compiled (numba) kernels of the continuous matcher (§3.6, eq. 3.16–3.22).

This module imports numba at its top: import it only through
:func:`hiatrack.recognition.stream.compiled_kernels`, which returns None when
numba cannot be imported (the numpy engines then run instead), so that
``import hiatrack.recognition`` and ``hiatrack --help`` never load numba.

Each kernel repeats, number for number, a numpy function of
:mod:`hiatrack.recognition.dtw` or :mod:`hiatrack.recognition.stream`: the
same floating-point operations on the same operands in the same order (no
``fastmath``, so LLVM neither reassociates nor fuses a multiply and an add),
and ties between the candidate steps broken the same way (a later candidate
replaces the best only when strictly smaller, as ``np.argmin`` keeps the
first). Their results are therefore bit-identical to the numpy engines',
which ``tests/recognition/test_kernels.py`` checks:

* :func:`local_distances` — :func:`hiatrack.recognition.dtw.local_distances`
  (eq. 3.16);
* :func:`lower_bound` — :func:`hiatrack.recognition.stream.lower_bound`;
* :func:`match_windows` — the ``"windows"`` engine: the forward stage of
  eq. 3.17–3.21 for every window, carrying each point's start, any start
  weight and window;
* :func:`match_incremental` — the ``"incremental"`` engine: one forward
  stage over the whole stream (start weight 1, ``N >= 2M - 1``).

Every kernel takes float64 C-contiguous arrays and int64/bool scalars only,
so each compiles once (one signature; ``cache=True`` keeps the machine code
in ``__pycache__`` between runs). ``error_model="numpy"`` drops Python's
zero-division checks, which would stop the vectorizer (no divisor here can
be zero: the weight sum is positive).

References
----------
D. M. Gavrila, *Vision-based 3-D tracking of humans in action*, PhD thesis,
University of Maryland, 1996, §3.6, eq. 3.16–3.22.
"""

from __future__ import annotations

import numba
import numpy as np

#: Windows matched side by side in :func:`match_windows`: the SIMD lanes of
#: its innermost loop (8 buffers of M x LANES float64 stay in the L2 cache;
#: 16 to 256 lanes measured alike).
LANES = 64


# Every loop that should run in SIMD lanes counts from 0 over 1-D views (a loop
# from a run-time start keeps numba's negative-index wrap-around, which stops
# LLVM's vectorizer) and loads every operand before it selects (a load under a
# condition cannot be vectorized).


@numba.njit(cache=True, error_model="numpy")
def local_distances(reference, stream_by_feature, weights, lost):
    """Eq. 3.16 for every reference and stream frame.

    The features are added one after the other to a zero, each term
    ``|R_c(i) - X_c(t)| * w_c``, as in
    :func:`hiatrack.recognition.dtw.local_distances` (which multiplies only
    when ``w_c != 1``; a product with 1.0 is exact, so the sums agree bit for
    bit); four features per pass over a block of frames, in the same order.

    Parameters
    ----------
    reference : (M, k) float64
    stream_by_feature : (k, T) float64
        The stream, one row per feature (NaN in lost frames).
    weights : (k,) float64
    lost : (T,) bool
        Lost frames: their column is ``inf``.

    Returns
    -------
    d : (M, T) float64
    """
    M, k = reference.shape
    T = stream_by_feature.shape[1]
    d = np.zeros((M, T))
    block = 1024                                # frames per pass: the block stays in L1/L2
    for a in range(0, T, block):
        n = min(block, T - a)
        for i in range(M):
            row = d[i, a:a + n]
            c = 0
            while c + 4 <= k:                   # four features per pass, added in order
                r0, r1, r2, r3 = (reference[i, c], reference[i, c + 1], reference[i, c + 2],
                                  reference[i, c + 3])
                w0, w1, w2, w3 = weights[c], weights[c + 1], weights[c + 2], weights[c + 3]
                x0, x1 = stream_by_feature[c, a:a + n], stream_by_feature[c + 1, a:a + n]
                x2, x3 = stream_by_feature[c + 2, a:a + n], stream_by_feature[c + 3, a:a + n]
                for q in range(n):
                    row[q] = ((((row[q] + abs(r0 - x0[q]) * w0) + abs(r1 - x1[q]) * w1)
                               + abs(r2 - x2[q]) * w2) + abs(r3 - x3[q]) * w3)
                c += 4
            while c < k:
                r, w = reference[i, c], weights[c]
                x = stream_by_feature[c, a:a + n]
                for q in range(n):
                    row[q] += abs(r - x[q]) * w
                c += 1
    for t in range(T):
        if lost[t]:
            for i in range(M):
                d[i, t] = np.inf
    return d


@numba.njit(cache=True, error_model="numpy")
def lower_bound(d, window, weight_sum, shortest, longest):
    """:func:`hiatrack.recognition.stream.lower_bound`, operation for
    operation: the row bounds added in row order, the column bound from a
    running sum in frame order as ``np.cumsum`` forms it, the bound the
    smallest over the lengths of the largest of the two. The sliding minima
    double their span pass by pass as
    :func:`hiatrack.recognition.stream.sliding_min` does, a block of frames
    at a time so that the passes run in the L1 cache (a minimum is exact,
    so any grouping gives the same numbers).

    Parameters
    ----------
    d : (M, T) float64
        Local distances.
    window : int
        N.
    weight_sum : float
    shortest, longest : int
        :func:`hiatrack.recognition.dtw.feasible_lengths` of M.

    Returns
    -------
    bound : (T,) float64
    """
    M, T = d.shape
    N = window
    bound = np.full(T, np.inf)
    rows = np.zeros(T)
    block = 2048
    work = np.empty((2, block + N))
    for i in range(M):
        near = max(0, -(-(M - 2 - i) // 2))
        far = min(2 * (M - 1 - i) + 1, N - 1)
        if far < near:
            return bound
        width = far - near + 1
        coef = 1.0 if i < 2 else 1.5
        for t in range(min(near, T)):
            rows[t] += coef * np.inf
        # m[t] = min(d[i, t - width + 1 … t]) is added to rows[t + near]
        for t0 in range(0, T - near, block):
            t1 = min(t0 + block, T - near)
            h0 = max(0, t0 - width + 1)        # the block and the frames before it
            n = t1 - h0
            src, first = d[i, h0:t1], work[0, :n]
            for q in range(n):
                first[q] = src[q]
            current, span = 0, 1
            while span < width:
                step = min(span if 2 * span <= width else width - span, n)
                old, new = work[current, :n], work[1 - current, :n]
                for q in range(step):
                    new[q] = old[q]
                late, out = old[step:], new[step:]
                for q in range(n - step):
                    u = late[q]
                    v = old[q]
                    out[q] = v if v < u else u
                current = 1 - current
                if 2 * span > width:
                    break
                span *= 2
            m = work[current, t0 - h0:t1 - h0]
            dst = rows[near + t0:near + t1]
            for q in range(t1 - t0):
                dst[q] += coef * m[q]
    column = np.full(T, np.inf)
    for i in range(M):
        row = d[i]
        for t in range(T):
            u = column[t]
            v = row[t]
            column[t] = v if v < u else u
    prefix = np.zeros(T + 1)
    lost_prefix = np.zeros(T + 1, np.int64)
    for t in range(T):
        finite = column[t] < np.inf
        prefix[t + 1] = prefix[t] + (column[t] if finite else 0.0)
        lost_prefix[t + 1] = lost_prefix[t] + (0 if finite else 1)
    for L in range(shortest, min(longest, N) + 1):
        n = T - L + 1
        if n <= 0:
            break
        high, low = prefix[L:L + n], prefix[:n]
        lost_high, lost_low = lost_prefix[L:L + n], lost_prefix[:n]
        r, b = rows[L - 1:L - 1 + n], bound[L - 1:L - 1 + n]
        denominator = weight_sum * (L - 1 + M)
        for q in range(n):
            cols = high[q] - low[q]
            cols = np.inf if lost_high[q] - lost_low[q] > 0 else cols
            x = r[q]
            candidate = (x if x >= cols else cols) / denominator
            y = b[q]
            b[q] = candidate if candidate < y else y
    return bound


@numba.njit(cache=True, error_model="numpy")
def _relevant_rows(M, remaining):
    """:func:`hiatrack.recognition.dtw.relevant_rows`."""
    hi = M - 1 - (remaining + 1) // 2
    lo = M - 1 - 2 * remaining
    if lo <= 1:
        lo = 0
    return lo, hi


@numba.njit(cache=True, error_model="numpy")
def match_windows(d, ts, window, eq319, cost, start):
    """The ``"windows"`` engine: ``S(M, N)`` and the start of the best path
    of the window ending at every frame of ``ts`` (eq. 3.17–3.21), the
    windows side by side in ``LANES`` SIMD lanes.

    Window ``b`` of a batch covers stream frames ``lo[b] … lo[b] + n - 1``;
    windows cut short by the stream's beginning (``t < N - 1``) are matched
    one to a batch with their own length. For column ``j`` of every window
    of a batch: the local distances are gathered into ``D[j % 2]``, then the
    cumulative distances ``S[j % 3]`` and the carried starts ``St[j % 3]``
    (window columns, as float64 so that every select has one width) of the
    rows that can still reach the end
    (:func:`hiatrack.recognition.dtw.relevant_rows`), as
    :class:`hiatrack.recognition.dtw.ForwardColumns` does. The three
    candidates are formed in print order, a later one taking over only when
    strictly smaller.

    Parameters
    ----------
    d : (M, T) float64
        Local distances.
    ts : (n,) int64
        Increasing frames to evaluate.
    window : int
        N.
    eq319 : bool
        Start weight of eq. 3.19 (else 1).
    cost : (T,) float64
    start : (T,) int64
        Filled at ``ts`` (start -1 where no path exists); the other entries
        are left alone.
    """
    M = d.shape[0]
    N = window
    B = LANES
    S = np.full((3, M, B), np.inf)
    St = np.full((3, M, B), -1.0)
    D = np.full((2, M, B), np.inf)
    lo = np.zeros(B, np.int64)
    k = 0
    while k < ts.shape[0]:
        if ts[k] < N - 1:                      # a short window at the stream's start
            nb, n = 1, ts[k] + 1
            lo[0] = 0
        else:
            nb, n = min(B, ts.shape[0] - k), N
            for b in range(nb):
                lo[b] = ts[k + b] - (N - 1)
        # lanes evenly spaced (every frame, or every t*-th): gathered by a strided view
        stride = lo[1] - lo[0] if nb > 1 else 1
        regular = stride >= 1 and lo[nb - 1] - lo[0] == stride * (nb - 1)
        for b in range(1, nb - 1):
            if regular and lo[b] - lo[b - 1] != stride:
                regular = False
        for j in range(n):
            c0, c1, c2 = j % 3, (j + 2) % 3, (j + 1) % 3    # columns j, j - 1, j - 2
            e0, e1 = j % 2, (j + 1) % 2
            r = n - 1 - j
            rlo, rhi = _relevant_rows(M, r)
            # gather the rows of d that this column and the next one read
            glo = max(rlo - 1, 0)
            ghi = M - 1 if r == 0 else _relevant_rows(M, r - 1)[1]
            for i in range(glo, ghi + 1):
                dst = D[e0, i]
                if regular:
                    src = d[i, lo[0] + j:lo[0] + j + stride * (nb - 1) + 1:stride]
                    for b in range(nb):
                        dst[b] = src[b]
                else:
                    for b in range(nb):
                        dst[b] = d[i, lo[b] + j]
            if j == 0:                         # eq. 3.17-3.18: only row 0 is reachable
                for b in range(nb):
                    S[c0, 0, b] = D[e0, 0, b]  # (0 + 1) d(0, 0), either start weight
                    St[c0, 0, b] = 0.0
                for i in range(1, M):
                    for b in range(nb):
                        S[c0, i, b] = np.inf
                        St[c0, i, b] = -1.0
                continue
            if rlo > rhi:
                continue
            half = j >= 2                      # column -1 is infinite (eq. 3.17)
            if rlo == 0:                       # row 1, eq. 3.19
                weight = np.float64(j) + 1.0 if eq319 else 1.0
                for b in range(nb):
                    S[c0, 0, b] = weight * D[e0, 0, b]      # weight 1.0: exactly d
                    St[c0, 0, b] = j
            if rlo <= 1 and rhi >= 1:          # row 2, eq. 3.20
                for b in range(nb):
                    x = D[e0, 1, b]
                    ta = St[c1, 0, b]
                    tb = St[c0, 0, b]
                    h = S[c2, 0, b] + 1.5 * (D[e1, 1, b] + x)
                    best = h if half else np.inf
                    bs = St[c2, 0, b]
                    c = S[c1, 0, b] + 2.0 * x
                    m = c < best
                    best = c if m else best
                    bs = ta if m else bs
                    c = S[c0, 0, b] + x
                    m = c < best
                    best = c if m else best
                    bs = tb if m else bs
                    S[c0, 1, b] = best
                    St[c0, 1, b] = bs
            for i in range(max(rlo, 2), rhi + 1):   # rows 3..M, eq. 3.21
                for b in range(nb):
                    x = D[e0, i, b]
                    ta = St[c1, i - 1, b]
                    tb = St[c1, i - 2, b]
                    h = S[c2, i - 1, b] + 1.5 * (D[e1, i, b] + x)     # slope 1/2
                    best = h if half else np.inf
                    bs = St[c2, i - 1, b]
                    c = S[c1, i - 1, b] + 2.0 * x                     # slope 1
                    m = c < best
                    best = c if m else best
                    bs = ta if m else bs
                    c = S[c1, i - 2, b] + 1.5 * (D[e0, i - 1, b] + x)  # slope 2
                    m = c < best
                    best = c if m else best
                    bs = tb if m else bs
                    S[c0, i, b] = best
                    St[c0, i, b] = bs
        c0 = (n - 1) % 3
        for b in range(nb):
            t = lo[b] + n - 1
            ok = S[c0, M - 1, b] < np.inf
            cost[t] = S[c0, M - 1, b]
            start[t] = lo[b] + np.int64(St[c0, M - 1, b]) if ok else -1
        k += nb


@numba.njit(cache=True, error_model="numpy")
def match_incremental(reference_by_feature, stream, weights, lost, f0, f1, S, St, D, cost,
                      start):
    """The ``"incremental"`` engine over frames ``f0 … f1 - 1``: one forward
    stage over the stream's own grid, column by column (start weight 1,
    Continuous DP), all M rows of a column side by side in SIMD lanes. The
    local distances of each frame are formed here, as
    :func:`local_distances` forms them.

    Parameters
    ----------
    reference_by_feature : (k, M) float64
        The reference, one row per feature.
    stream : (T, k) float64
    weights : (k,) float64
    lost : (T,) bool
    f0, f1 : int
        Frames to advance over; a call with ``f0 > 0`` continues the previous
        one (``S``, ``St``, ``D`` carried).
    S : (3, M) float64
        State: the cumulative distances of the columns ``f mod 3``.
    St : (3, M) float64
        State: their carried starts (stream frames).
    D : (2, M) float64
        State: the local distances of the columns ``f mod 2``.
    cost : (T,) float64
    start : (T,) int64
        ``S(M, f)`` and the start of its path, written for every frame in
        ``f0 … f1 - 1`` (start -1 where no path exists).
    """
    k, M = reference_by_feature.shape
    for f in range(f0, f1):
        c0, c1, c2 = f % 3, (f + 2) % 3, (f + 1) % 3     # columns f, f - 1, f - 2
        e0, e1 = f % 2, (f + 1) % 2
        if lost[f]:
            for i in range(M):
                D[e0, i] = np.inf
        else:
            for i in range(M):
                D[e0, i] = 0.0
            for c in range(k):
                x = stream[f, c]
                w = weights[c]
                for i in range(M):
                    D[e0, i] += abs(reference_by_feature[c, i] - x) * w
        S[c0, 0] = D[e0, 0]                    # eq. 3.19 with the unit weight
        St[c0, 0] = f
        if f == 0:                             # eq. 3.17-3.18
            for i in range(1, M):
                S[c0, i] = np.inf
                St[c0, i] = -1.0
        elif M > 1:
            half = f >= 2                      # column -1 is infinite (eq. 3.17)
            x = D[e0, 1]                       # row 2, eq. 3.20
            h = S[c2, 0] + 1.5 * (D[e1, 1] + x)
            best = h if half else np.inf
            bs = St[c2, 0]
            c = S[c1, 0] + 2.0 * x
            if c < best:
                best = c
                bs = St[c1, 0]
            c = S[c0, 0] + x
            if c < best:
                best = c
                bs = St[c0, 0]
            S[c0, 1] = best
            St[c0, 1] = bs
            for i in range(2, M):              # rows 3..M, eq. 3.21
                x = D[e0, i]
                ta = St[c1, i - 1]
                tb = St[c1, i - 2]
                h = S[c2, i - 1] + 1.5 * (D[e1, i] + x)
                best = h if half else np.inf
                bs = St[c2, i - 1]
                c = S[c1, i - 1] + 2.0 * x
                m = c < best
                best = c if m else best
                bs = ta if m else bs
                c = S[c1, i - 2] + 1.5 * (D[e0, i - 1] + x)
                m = c < best
                best = c if m else best
                bs = tb if m else bs
                S[c0, i] = best
                St[c0, i] = bs
        cost[f] = S[c0, M - 1]
        start[f] = np.int64(St[c0, M - 1]) if S[c0, M - 1] < np.inf else -1
