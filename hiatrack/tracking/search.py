"""Best-first search over a discretized pose neighbourhood (§3.4, eq. 3.11).

The search space Σ is the lattice ``p̂_i + k_i η_i`` with integer ``k_i``
and ``-Δ_i^- <= k_i η_i <= Δ_i^+`` around the prediction ``p̂``. Best-first
search keeps every evaluated state, and repeatedly expands the best state
not yet expanded: its neighbours (one step ``±η_i`` in one parameter, at
most ``2 N``) that are new, inside Σ and physically possible are evaluated
and added. States outside the joint limits are dismissed without
evaluation. The search stops when the evaluation budget is spent or no
state is left to expand.

The evaluation is a callback that scores a batch of neighbour states of one
parent at once, so that the synthesis can reuse what the parent and its
neighbours share.
"""

from __future__ import annotations

import dataclasses
import heapq

import numpy as np


@dataclasses.dataclass(frozen=True)
class SearchResult:
    """Outcome of one best-first search.

    Attributes
    ----------
    best : (P,) int64
        Lattice offsets ``k`` of the best state.
    best_score : float
    evaluations : int
        States evaluated (the start included).
    expansions : int
    """

    best: np.ndarray
    best_score: float
    evaluations: int
    expansions: int


def best_first(evaluate, n_params: int, k_low, k_high, budget: int, *, valid=None,
               start_score: float | None = None, start_state=None) -> SearchResult:
    """Best-first search on the integer lattice ``k_low <= k <= k_high``.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(parent, children) -> (M,) float``: scores (lower is
        better) of ``children`` (M, P) int64, each one step from ``parent``
        (P,) int64; called with ``parent=None`` for the start state alone.
    n_params : int
        P.
    k_low, k_high : (P,) int
        Lattice bounds (``k_low <= 0 <= k_high``).
    budget : int
        Evaluations at most (the start included).
    valid : callable, optional, keyword-only
        ``valid(states (M, P)) -> (M,) bool``: states that are physically
        possible; the others are dismissed unevaluated.
    start_score : float, optional, keyword-only
        Score of the start state when already known (not counted).
    start_state : (P,) int, optional, keyword-only
        Where to start (default the origin, the prediction).

    Returns
    -------
    SearchResult
    """
    k_low = np.asarray(k_low, np.int64)
    k_high = np.asarray(k_high, np.int64)
    start = (np.zeros(n_params, np.int64) if start_state is None
             else np.asarray(start_state, np.int64))
    evaluations = 0
    if start_score is None:
        start_score = float(evaluate(None, start[None])[0])
        evaluations = 1
    seen = {start.tobytes()}
    heap = [(start_score, 0, start)]
    best, best_score = start, start_score
    counter, expansions = 1, 0
    eye = np.eye(n_params, dtype=np.int64)
    steps = np.concatenate([eye, -eye])
    while heap and evaluations < budget:
        _, _, state = heapq.heappop(heap)
        children = state + steps
        inside = np.all((children >= k_low) & (children <= k_high), axis=1)
        children = children[inside]
        fresh = np.array([c.tobytes() not in seen for c in children], bool)
        children = children[fresh]
        for c in children:
            seen.add(c.tobytes())
        if valid is not None and len(children):
            children = children[np.asarray(valid(children), bool)]
        children = children[:budget - evaluations]
        if not len(children):
            continue
        scores = np.asarray(evaluate(state, children), np.float64)
        evaluations += len(children)
        expansions += 1
        for c, s in zip(children, scores):
            heapq.heappush(heap, (float(s), counter, c))
            counter += 1
            if s < best_score:
                best, best_score = c, float(s)
    return SearchResult(best, best_score, evaluations, expansions)
