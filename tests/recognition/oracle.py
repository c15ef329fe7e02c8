"""Brute force for the DTW of §3.6: every slope-constrained warping path
enumerated, with the step rules read off eq. 3.17-3.21 (0-based), written
independently of hiatrack.recognition.dtw."""

from __future__ import annotations

import numpy as np


def all_paths(M: int, N: int, *, open_begin: bool = True):
    """Every path from a start (0, j0) to (M-1, N-1), as a list of moves.

    Yields (start_column, [(kind, i, j), ...]) where (i, j) is the node a
    move arrives at and kind is "half" (from (i-1, j-2) via (i, j-1)), "one"
    (from (i-1, j-1)), "vertical" (from (0, j) to (1, j), j >= 1) or "two"
    (from (i-2, j-1) via (i-1, j)).
    """
    starts = range(N) if open_begin else range(1)

    def extend(i, j, moves):
        if (i, j) == (M - 1, N - 1):
            yield list(moves)
        # slope 1/2 into row i+1 (eq. 3.20/3.21, first line)
        if i + 1 < M and j + 2 < N:
            yield from extend(i + 1, j + 2, moves + [("half", i + 1, j + 2)])
        # slope 1
        if i + 1 < M and j + 1 < N:
            yield from extend(i + 1, j + 1, moves + [("one", i + 1, j + 1)])
        # eq. 3.20 third line: (0, j) -> (1, j), only for j >= 1 (eq. 3.18)
        if i == 0 and M > 1 and j >= 1:
            yield from extend(1, j, moves + [("vertical", 1, j)])
        # eq. 3.21 third line: (i, j) -> (i+2, j+1), arriving in rows >= 2
        if i + 2 < M and j + 1 < N:
            yield from extend(i + 2, j + 1, moves + [("two", i + 2, j + 1)])

    for j0 in starts:
        for moves in extend(0, j0, []):
            yield j0, moves


def path_cost(d, j0, moves, start_weight):
    cost = (j0 + 1) * d[0, j0] if start_weight == "eq3.19" else d[0, j0]
    points = [(0, j0)]
    for kind, i, j in moves:
        if kind == "half":
            cost += 1.5 * (d[i, j - 1] + d[i, j])
            points += [(i, j - 1), (i, j)]
        elif kind == "one":
            cost += 2.0 * d[i, j]
            points.append((i, j))
        elif kind == "vertical":
            cost += d[i, j]
            points.append((i, j))
        else:
            cost += 1.5 * (d[i - 1, j] + d[i, j])
            points += [(i - 1, j), (i, j)]
    return cost, points


def brute_force(d, *, start_weight="eq3.19", open_begin=True):
    """All paths with their costs, sorted by cost.

    Returns
    -------
    list of (cost, start, points)
    """
    M, N = d.shape
    out = []
    for j0, moves in all_paths(M, N, open_begin=open_begin):
        cost, points = path_cost(d, j0, moves, start_weight)
        if np.isfinite(cost):
            out.append((cost, j0, points))
    out.sort(key=lambda c: c[0])
    return out


def reachable_nodes(M: int, N: int):
    """DP nodes (i, j) on some path to (M-1, N-1), from any start."""
    nodes = set()
    for j0, moves in all_paths(M, N):
        nodes.add((0, j0))
        nodes.update((i, j) for _, i, j in moves)
    return nodes
