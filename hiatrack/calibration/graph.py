"""The camera graph: pairwise extrinsics, connectivity, best chains to the
reference camera, and the chain-consistency check of §3.7 (eq. 3.23–3.27).

The dissertation calibrated the rig pair by pair ("the calibration pattern
was not visible from all cameras simultaneously") and judged the result by
computing camera BACK's pose relative to FRONT along two chains, via LEFT
and via RIGHT. Here every camera gets its pose from the best chain of pair
estimates, and every camera that a second, edge-disjoint chain also reaches
gets the same check.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from hiatrack.geometry import compose, invert


@dataclass(frozen=True, eq=False)
class PairEstimate:
    """Relative pose of two cameras from the frames in which both see the board.

    Attributes
    ----------
    a, b : str
        Camera names.
    R_ab : (3, 3) float64
        Rotation from camera a's frame to camera b's.
    t_ab : (3,) float64
        Translation from camera a's frame to camera b's, mm.
    frames : tuple of str
        The shared frames used.
    corners : int
        Corner observations shared (sum over frames of corners seen by both).
    rms_px : float
        RMS reprojection error of the two-camera refinement.
    """

    a: str
    b: str
    R_ab: np.ndarray
    t_ab: np.ndarray
    frames: tuple
    corners: int
    rms_px: float

    @property
    def cost(self) -> float:
        """Variance proxy of the estimate: RMS² / shared corners (px²); chains
        minimize the sum, as the variances of composed estimates add."""
        return (self.rms_px ** 2 + 1e-6) / max(self.corners, 1)

    def transform(self, source: str, target: str):
        """``(R, t)`` from ``source``'s camera frame to ``target``'s."""
        if (source, target) == (self.a, self.b):
            return self.R_ab, self.t_ab
        if (source, target) == (self.b, self.a):
            return invert(self.R_ab, self.t_ab)
        raise KeyError((source, target))


def pair_key(a: str, b: str) -> tuple[str, str]:
    return (a, b) if a <= b else (b, a)


def connected_groups(names: list[str], pairs: dict) -> list[list[str]]:
    """Connected components of the camera graph, each in the order of
    ``names``, largest first (then by first camera)."""
    parent = {n: n for n in names}

    def find(n):
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n

    for a, b in pairs:
        parent[find(a)] = find(b)
    groups: dict = {}
    for n in names:
        groups.setdefault(find(n), []).append(n)
    order = {n: i for i, n in enumerate(names)}
    return sorted(groups.values(), key=lambda g: (-len(g), order[g[0]]))


def best_chain(pairs: dict, source: str, target: str, *, excluded=frozenset()):
    """Cheapest chain of pairs from ``source`` to ``target`` (Dijkstra on
    :attr:`PairEstimate.cost`), avoiding the pair keys in ``excluded``.

    Returns
    -------
    list of str or None
        Camera names from source to target, or None when unreachable.
    """
    adj: dict = {}
    for key, p in pairs.items():
        if key in excluded:
            continue
        adj.setdefault(p.a, []).append((p.b, p.cost))
        adj.setdefault(p.b, []).append((p.a, p.cost))
    dist = {source: 0.0}
    prev: dict = {}
    heap = [(0.0, source)]
    while heap:
        d, n = heapq.heappop(heap)
        if n == target:
            break
        if d > dist.get(n, np.inf):
            continue
        for m, c in sorted(adj.get(n, [])):
            nd = d + c
            if nd < dist.get(m, np.inf):
                dist[m], prev[m] = nd, n
                heapq.heappush(heap, (nd, m))
    if target not in dist:
        return None
    chain = [target]
    while chain[-1] != source:
        chain.append(prev[chain[-1]])
    return chain[::-1]


def chain_edges(chain: list[str]) -> frozenset:
    return frozenset(pair_key(a, b) for a, b in zip(chain, chain[1:]))


def chain_transform(pairs: dict, chain: list[str]):
    """Compose pair estimates along ``chain``: ``(R, t)`` from the first
    camera's frame to the last one's."""
    R, t = np.eye(3), np.zeros(3)
    for a, b in zip(chain, chain[1:]):
        R_ab, t_ab = pairs[pair_key(a, b)].transform(a, b)
        R, t = compose(R_ab, t_ab, R, t)
    return R, t


@dataclass(frozen=True)
class ChainDeviation:
    """Eq. 3.25–3.27: one camera's pose relative to the reference camera,
    computed along two chains of pair estimates.

    Attributes
    ----------
    camera : str
    chain_a, chain_b : tuple of str
        The best chain and the best chain sharing no pair with it.
    delta_t_normalized : float
        ``|T - T'| / |T|`` (eq. 3.25), with T the camera's centre in the
        reference camera's frame.
    delta_rx_deg, delta_ry_deg, delta_rz_deg : float
        Angles between corresponding columns of the two rotations (the
        camera's axes in the reference frame), eq. 3.26.
    """

    camera: str
    chain_a: tuple
    chain_b: tuple
    delta_t_normalized: float
    delta_rx_deg: float
    delta_ry_deg: float
    delta_rz_deg: float


def chain_deviation(pairs: dict, camera: str, chain_a, chain_b) -> ChainDeviation:
    """Compare the two chains' poses of ``camera`` (eq. 3.25–3.27).

    The dissertation's ``H_{B-L-F}`` is the pose of camera BACK in camera
    FRONT's frame: its rotation's columns are BACK's axes and its
    translation BACK's centre, in FRONT coordinates; the same here.
    """
    H = [invert(*chain_transform(pairs, list(c))) for c in (chain_a, chain_b)]
    (R, T), (R2, T2) = H
    dT = float(np.linalg.norm(T - T2) / max(np.linalg.norm(T), 1e-12))
    angles = []
    for k in range(3):
        c = np.dot(R[:, k], R2[:, k]) / (np.linalg.norm(R[:, k]) * np.linalg.norm(R2[:, k]))
        angles.append(float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))))
    return ChainDeviation(camera, tuple(chain_a), tuple(chain_b), dT, *angles)
