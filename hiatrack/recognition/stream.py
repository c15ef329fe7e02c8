"""Continuous matching of a reference pattern over an unsegmented stream (§3.6).

At every frame ``t`` of the stream, the test pattern is the window of the
last N frames ``t - N + 1 … t`` (fewer at the start of the stream), matched
against the reference with :func:`hiatrack.recognition.dtw.dtw`: the path
ends at ``t`` and begins wherever it matches best. ``D(t)`` (eq. 3.22) is the
dissimilarity curve of Figure 3.20b; ``s(t)`` the frame where the best path
begins. A slope-constrained path covers at most ``2M - 1`` test frames, so
``N = 2M - 1`` is the default window (the dissertation: "N needs to be no
larger than 2M").

Engines, equal bit for bit (tests check it; the arguments are below):

``"plain"``
    One full :func:`~hiatrack.recognition.dtw.dtw` (forward stage,
    back-tracking) per frame: O(M N) numpy steps per frame.
``"windows"``
    All windows at once: the forward stage of
    :class:`~hiatrack.recognition.dtw.ForwardColumns` over a batch of
    windows, column by column, carrying the start of the best path instead of
    back-tracking. It performs the same operations as ``"plain"`` on the same
    numbers, so the costs are identical, and the carried start is the
    back-tracked one because ties are broken the same way. Any start weight
    and window.
``"incremental"``
    With ``start_weight="unit"`` and ``N >= 2M - 1`` the grid of window t is
    the same as the grid of the whole stream, restricted to the window: the
    start weight no longer depends on the window's position, and every path
    that ends at ``t`` lies inside the window. So one forward stage over the
    stream (O(M) per frame, Continuous DP in the manner of Oka, the
    dissertation's [93]) gives every ``D(t)``. Argument: a point ``(i, f)``
    lies on some path to ``(M-1, t)`` only if ``t - f <= 2(M-1-i)``; its
    predecessors lie on such paths too, so all of them are inside the window
    and their values are computed from the same inputs by the same
    operations in both grids; the window's own boundary (eq. 3.17–3.18 at
    its first column) only touches points with ``t - f >= 2M - 2``, which are
    in row 0, where eq. 3.19 is the same in both. For speed the stream is cut
    into chunks that are matched side by side, each started ``2M - 2``
    frames early, which by the same argument changes nothing.
``"numba"``
    The same two algorithms (``"incremental"`` where it applies, else
    ``"windows"``) compiled with numba (:mod:`hiatrack.recognition._kernels`),
    with the local distances and the pruning bound too: the same operations
    in the same order, so again equal bit for bit. Resolves to
    ``"numba-incremental"`` or ``"numba-windows"``.
``"fast"``
    ``"numba"`` when numba can be imported; else, in numpy,
    ``"incremental"`` where it applies, else ``"windows"``.

The dissertation's speed-ups, as options that every engine applies alike:

* ``every`` = t*: evaluate ``D(t)`` only at every t*-th frame;
* ``prune_above`` = X: skip frames whose window is far from the reference
  "in k-dimensional space, discarding the time component": a lower bound
  of ``D(t)`` from each reference frame's nearest window frame
  (:func:`lower_bound`) above X. ``D(t)`` is exact wherever it is ``<= X``.

Skipped and pruned frames, frames before the first complete match and frames
whose every path would use a lost frame have ``D(t) = NaN`` and start -1.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.recognition.dtw import (
    ForwardColumns,
    as_patterns,
    backtrack,
    check_start_weight,
    cumulative,
    feasible_lengths,
    local_distances,
    relevant_rows,
)

ENGINES = ("fast", "plain", "windows", "incremental", "numba")

#: Frames (or windows) per call of a compiled kernel, between progress reports.
_KERNEL_CHUNK = 16384


def compiled_kernels():
    """The numba kernels (:mod:`hiatrack.recognition._kernels`), or None when
    numba cannot be imported: the numpy engines then do the work
    (:func:`hiatrack.compiled.load_kernels`, on first use)."""
    from hiatrack.compiled import load_kernels

    return load_kernels("hiatrack.recognition._kernels")


@dataclasses.dataclass(frozen=True)
class StreamConfig:
    """How :func:`match_stream` searches.

    Attributes
    ----------
    window : int or None
        N, the frames searched backwards from each t; default ``2M - 1``
        (every slope-constrained path fits).
    start_weight : {"eq3.19", "unit"}
        Weight of a path's first point (:mod:`hiatrack.recognition.dtw`).
    every : int
        t*: evaluate every t*-th frame only (frames ``t`` with
        ``t % every == 0``).
    prune_above : float or None
        Skip frames whose lower bound of ``D(t)`` exceeds this.
    engine : {"fast", "plain", "windows", "incremental", "numba"}
    """

    window: int | None = None
    start_weight: str = "eq3.19"
    every: int = 1
    prune_above: float | None = None
    engine: str = "fast"

    def __post_init__(self):
        check_start_weight(self.start_weight)
        if self.window is not None and (isinstance(self.window, bool)
                                        or int(self.window) != self.window
                                        or self.window < 1):
            raise HiatrackError(f"window must be a whole number of frames >= 1, got "
                                f"{self.window!r}")
        if isinstance(self.every, bool) or int(self.every) != self.every or self.every < 1:
            raise HiatrackError(f"every must be a whole number >= 1, got {self.every!r}")
        if self.prune_above is not None and not self.prune_above >= 0:
            raise HiatrackError(f"prune_above must be >= 0, got {self.prune_above!r}")
        if self.engine not in ENGINES:
            raise HiatrackError(f"engine must be one of {', '.join(ENGINES)}, got "
                                f"{self.engine!r}")

    def window_for(self, n_reference: int) -> int:
        """N for a reference of ``n_reference`` frames."""
        return 2 * int(n_reference) - 1 if self.window is None else int(self.window)


@dataclasses.dataclass(frozen=True, eq=False)
class StreamMatch:
    """The dissimilarity curve of one reference over a stream.

    Attributes
    ----------
    dissimilarity : (T,) float64
        ``D(t)`` of eq. 3.22, NaN where not evaluated or no path exists.
    start : (T,) int64
        Row of the stream where the best path ending at ``t`` begins; -1
        where ``dissimilarity`` is NaN.
    cost : (T,) float64
        ``S(M, N)`` of that path, NaN likewise.
    evaluated : (T,) bool
        Frames whose window was matched (not skipped by ``every`` or the
        pruning bound).
    window : int
        N.
    engine : str
        The engine that ran: ``"plain"``, ``"windows"``, ``"incremental"``,
        ``"numba-windows"`` or ``"numba-incremental"`` (``"fast"`` and
        ``"numba"`` resolved).
    """

    dissimilarity: np.ndarray
    start: np.ndarray
    cost: np.ndarray
    evaluated: np.ndarray
    window: int
    engine: str


def resolve_engine(config: StreamConfig, n_reference: int) -> str:
    """The engine ``config.engine`` stands for with a reference of M frames."""
    N = config.window_for(n_reference)
    incremental_ok = config.start_weight == "unit" and N >= 2 * n_reference - 1
    algorithm = "incremental" if incremental_ok else "windows"
    if config.engine == "numba" and compiled_kernels() is None:
        raise HiatrackError("the numba engine needs the numba package (pip install numba); "
                            "engine 'fast' falls back to numpy without it")
    if config.engine == "numba" or (config.engine == "fast" and compiled_kernels() is not None):
        return "numba-" + algorithm
    if config.engine == "fast":
        return algorithm
    if config.engine == "incremental" and not incremental_ok:
        raise HiatrackError("the incremental engine needs start_weight='unit' and a window of "
                            f"at least 2M - 1 = {2 * n_reference - 1} frames")
    return config.engine


def match_stream(reference, stream, *, weights=None, config: StreamConfig = StreamConfig(),
                 progress: Callable[[int], None] | None = None) -> StreamMatch:
    """``D(t)`` of a reference at every frame of a stream (§3.6).

    Parameters
    ----------
    reference : (M, k) array_like, float, finite
    stream : (T, k) array_like, float
        Feature vectors per frame; rows holding a NaN are lost frames, which
        no warping path may use.
    weights : (k,) array_like, optional
        Dimension weights of eq. 3.16.
    config : StreamConfig
    progress : callable, optional
        Called with the number of frames just finished (for progress bars).

    Returns
    -------
    StreamMatch
    """
    reference, stream, w = as_patterns(reference, stream, weights)
    M, T = reference.shape[0], stream.shape[0]
    N = config.window_for(M)
    engine = resolve_engine(config, M)
    kernels = compiled_kernels() if engine.startswith("numba-") else None
    if kernels is not None:             # one signature per kernel: C-contiguous float64
        w = np.ascontiguousarray(w)
        lost = np.isnan(stream).any(axis=1)
    d_full = None
    if engine != "numba-incremental" or config.prune_above is not None:
        if kernels is not None:
            d_full = kernels.local_distances(np.ascontiguousarray(reference),
                                             np.ascontiguousarray(stream.T), w, lost)
        else:
            d_full = local_distances(reference, stream, w)
    evaluate = np.zeros(T, bool)
    evaluate[::config.every] = True
    if config.prune_above is not None:
        if kernels is not None:
            shortest, longest, _ = feasible_lengths(M)
            bound = kernels.lower_bound(d_full, N, float(w.sum()), shortest, longest)
        else:
            bound = lower_bound(d_full, N, float(w.sum()))
        # a margin for the rounding of the bound's running sums
        evaluate &= ~(bound > config.prune_above * (1 + 1e-9) + 1e-9)
    cost = np.full(T, np.nan)
    start = np.full(T, -1, np.int64)
    ts = np.flatnonzero(evaluate)
    if engine == "numba-windows":
        for a in range(0, len(ts), _KERNEL_CHUNK):
            chunk = ts[a:a + _KERNEL_CHUNK]
            kernels.match_windows(d_full, chunk, N, config.start_weight == "eq3.19", cost, start)
            if progress is not None:
                progress(len(chunk))
    elif engine == "numba-incremental":
        # carried from chunk to chunk: S and starts of three columns, d of two
        S, St, Dc = np.full((3, M), np.inf), np.full((3, M), -1.0), np.full((2, M), np.inf)
        reference_by_feature = np.ascontiguousarray(reference.T)
        stream_c = np.ascontiguousarray(stream)
        for f0 in range(0, T, _KERNEL_CHUNK):
            f1 = min(f0 + _KERNEL_CHUNK, T)
            kernels.match_incremental(reference_by_feature, stream_c, w, lost, f0, f1, S, St, Dc,
                                      cost, start)
            if progress is not None:
                progress(f1 - f0)
        cost[~evaluate] = np.nan
        start[~evaluate] = -1
    elif engine == "plain":
        _plain(d_full, stream, reference, w, N, config.start_weight, ts, cost, start, progress)
    elif engine == "windows":
        _windows(d_full, M, N, config.start_weight, ts, cost, start, progress, stream,
                 reference, w)
    else:
        _incremental(d_full, M, cost, start, progress)
        cost[~evaluate] = np.nan
        start[~evaluate] = -1
    bad = ~np.isfinite(cost) | (start < 0)
    cost[bad] = np.nan
    start[bad] = -1
    D = np.full(T, np.nan)
    ok = ~bad
    t = np.arange(T)
    D[ok] = cost[ok] / (float(w.sum()) * (t[ok] - start[ok] + M))   # eq. 3.22
    for a in (D, start, cost, evaluate):
        a.setflags(write=False)
    return StreamMatch(D, start, cost, evaluate, N, engine)


def _plain(d_full, stream, reference, w, N, start_weight, ts, cost, start, progress):
    """One complete DTW (forward stage and back-tracking) per frame."""
    from hiatrack.recognition.dtw import dtw

    for t in ts:
        lo = max(0, t - N + 1)
        res = dtw(reference, stream[lo:t + 1], weights=w, start_weight=start_weight)
        if res.matched:
            cost[t] = res.cost
            start[t] = lo + res.start
        if progress is not None:
            progress(1)


def _windows(d_full, M, N, start_weight, ts, cost, start, progress, stream, reference, w,
             *, batch: int = 512):
    """All complete windows side by side, column by column."""
    head = ts[ts < N - 1]        # windows cut short by the stream's start: one by one
    for t in head:
        d = d_full[:, :t + 1]
        S, P = cumulative(d, start_weight=start_weight)
        path, _ = backtrack(S, P, start_weight=start_weight)
        if len(path):
            cost[t], start[t] = S[-1, -1], path[0, 1]
    if progress is not None and len(head):
        progress(len(head))
    full = ts[ts >= N - 1]
    for b0 in range(0, len(full), batch):
        chunk = full[b0:b0 + batch]
        B = len(chunk)
        lo = chunk - (N - 1)
        step = int(chunk[1] - chunk[0]) if B > 1 else 1
        regular = B == 1 or np.all(np.diff(chunk) == step)
        fwd = ForwardColumns(M, B, start_weight=start_weight)
        for j in range(N):
            rows = relevant_rows(M, N - 1 - j)
            if regular:
                a = int(lo[0]) + j
                col = d_full[:, a:a + step * (B - 1) + 1:step]
            else:
                col = d_full[:, lo + j]
            fwd.step(col, rows=rows if rows[0] <= rows[1] else (M, M - 1))
        cost[chunk] = fwd.S[-1]
        st = fwd.start[-1]
        start[chunk] = np.where(st >= 0, lo + st, -1)
        if progress is not None:
            progress(B)


def _incremental(d_full, M, cost, start, progress, *, min_chunk: int = 64):
    """One forward stage over the whole stream (start weight 1, N >= 2M - 1),
    in chunks matched side by side, each started 2M - 2 frames early."""
    T = d_full.shape[1]
    warm = 2 * M - 2
    C = max(min_chunk, 4 * warm)
    B = -(-T // C)
    padded = np.full((M, warm + B * C), np.inf)
    padded[:, warm:warm + T] = d_full
    fwd = ForwardColumns(M, B, start_weight="unit")
    offsets = np.arange(B) * C          # padded column of each chunk's first step
    out_cost = np.empty((B, C))
    out_start = np.empty((B, C), np.int64)
    for s in range(C + warm):
        first = (offsets + s) == warm   # stream frame 0: eq. 3.17-3.18
        fwd.step(padded[:, s:s + (B - 1) * C + 1:C], column=offsets + s, first=first)
        if s >= warm:
            out_cost[:, s - warm] = fwd.S[-1]
            out_start[:, s - warm] = fwd.start[-1]
    cost[:] = out_cost.reshape(-1)[:T]
    st = out_start.reshape(-1)[:T]
    start[:] = np.where(st >= 0, st - warm, -1)
    if progress is not None:
        progress(T)


def lower_bound(d_full: np.ndarray, window: int, weight_sum: float) -> np.ndarray:
    """A lower bound of ``D(t)`` at every frame, from time-free distances of
    the window to the reference (§3.6's second speed-up).

    Two bounds of the cumulative distance ``S`` of any path ending at ``t``
    that covers the ``L`` frames ``t - L + 1 … t``:

    * every reference frame ``i`` is charged at least once, with weight at
      least 1 (rows 0 and 1) or 3/2 (rows 2 and up), by a frame ``f`` with
      ``ceil((M-2-i)/2) <= t - f <= 2(M-1-i) + 1`` (the frames a path ending
      at ``t`` can match to row ``i``): ``S >= sum_i w_i min_f d(i, f)``;
    * every covered frame is charged at least once, with weight at least 1:
      ``S >= sum_f min_i d(i, f)``.

    ``D = S / (W (L - 1 + M))``; the bound is the smallest value of
    ``max(both) / (W (L - 1 + M))`` over the lengths ``L`` a path can cover
    within the window.

    Parameters
    ----------
    d_full : (M, T) float64
        Local distances of the reference to every stream frame.
    window : int
        N.
    weight_sum : float
        Sum of the dimension weights (k when unweighted).

    Returns
    -------
    bound : (T,) float64
        ``<= D(t)`` wherever ``D(t)`` is defined (``inf`` where no path can
        exist).
    """
    M, T = d_full.shape
    N = int(window)
    rows = np.zeros(T)
    for i in range(M):
        near = max(0, -(-(M - 2 - i) // 2))
        far = min(2 * (M - 1 - i) + 1, N - 1)
        if far < near:
            return np.full(T, np.inf)
        m = sliding_min(d_full[i], far - near + 1)   # min over f in [t' - (far-near), t']
        shifted = np.full(T, np.inf)
        if near < T:
            shifted[near:] = m[:T - near]            # t' = t - near
        rows += (1.0 if i < 2 else 1.5) * shifted
    column = d_full.min(axis=0)
    prefix = np.concatenate([[0.0], np.cumsum(np.where(np.isfinite(column), column, 0.0))])
    lost_prefix = np.concatenate([[0], np.cumsum(~np.isfinite(column))])
    shortest, longest, _ = feasible_lengths(M)
    bound = np.full(T, np.inf)
    t = np.arange(T)
    for L in range(shortest, min(longest, N) + 1):
        ok = t - L + 1 >= 0
        tt = t[ok]
        cols = prefix[tt + 1] - prefix[tt + 1 - L]
        cols[lost_prefix[tt + 1] - lost_prefix[tt + 1 - L] > 0] = np.inf
        candidate = np.maximum(rows[ok], cols) / (weight_sum * (L - 1 + M))
        bound[ok] = np.minimum(bound[ok], candidate)
    return bound


def sliding_min(x: np.ndarray, width: int) -> np.ndarray:
    """``out[t] = min(x[t - width + 1 … t])``, frames before 0 ignored.

    Parameters
    ----------
    x : (T,) float64
    width : int >= 1

    Returns
    -------
    (T,) float64
    """
    x = np.asarray(x, dtype=np.float64)
    T = x.shape[0]
    # doubling: level[t] = min over the 2**p frames ending at t
    level = x.copy()
    span = 1
    while 2 * span <= width:
        nxt = level.copy()
        np.minimum(nxt[span:], level[:-span] if span < T else level[:0], out=nxt[span:])
        level, span = nxt, 2 * span
    if span == width:
        return level
    out = level.copy()
    rest = width - span      # combine with the block ending `rest` frames earlier
    if rest < T:
        np.minimum(out[rest:], level[:-rest], out=out[rest:])
    return out
