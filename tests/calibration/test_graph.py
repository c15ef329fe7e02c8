"""The camera graph: connectivity, best chains (against brute force) and
the two-chain deviations of eq. 3.25-3.27."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.calibration.graph import (
    PairEstimate,
    best_chain,
    chain_deviation,
    chain_edges,
    chain_transform,
    connected_groups,
    pair_key,
)
from hiatrack.geometry import compose, invert, rodrigues_to_matrix


def _pair(a, b, R=None, t=None, rms=0.1, corners=100):
    R = np.eye(3) if R is None else R
    t = np.zeros(3) if t is None else t
    return PairEstimate(a, b, R, t, ("f",), corners, rms)


def _all_simple_paths(adj, src, dst):
    stack = [[src]]
    while stack:
        path = stack.pop()
        if path[-1] == dst:
            yield path
            continue
        for m in adj.get(path[-1], ()):
            if m not in path:
                stack.append(path + [m])


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_best_chain_is_the_cheapest_simple_path(data):
    n = data.draw(st.integers(2, 6))
    names = [f"c{i}" for i in range(n)]
    possible = list(itertools.combinations(names, 2))
    chosen = data.draw(st.lists(st.sampled_from(possible), unique=True, max_size=len(possible)))
    pairs = {}
    for a, b in chosen:
        rms = data.draw(st.floats(0.05, 2.0))
        corners = data.draw(st.integers(10, 500))
        pairs[pair_key(a, b)] = _pair(a, b, rms=rms, corners=corners)
    adj = {}
    for a, b in pairs:
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    src, dst = names[0], names[-1]
    paths = list(_all_simple_paths(adj, src, dst))
    chain = best_chain(pairs, src, dst)
    if not paths:
        assert chain is None
        return

    def cost(p):
        return sum(pairs[pair_key(a, b)].cost for a, b in zip(p, p[1:]))

    assert chain[0] == src and chain[-1] == dst
    assert abs(cost(chain) - min(cost(p) for p in paths)) < 1e-12
    # excluding the chain's edges gives the best edge-disjoint alternative
    other = best_chain(pairs, src, dst, excluded=chain_edges(chain))
    disjoint = [p for p in paths if not (chain_edges(p) & chain_edges(chain))]
    if disjoint:
        assert abs(cost(other) - min(cost(p) for p in disjoint)) < 1e-12
    else:
        assert other is None


def test_connected_groups():
    names = ["A", "B", "C", "D", "E"]
    pairs = {pair_key("A", "C"): _pair("A", "C"), pair_key("D", "B"): _pair("B", "D")}
    assert connected_groups(names, pairs) == [["A", "C"], ["B", "D"], ["E"]]
    pairs[pair_key("C", "D")] = _pair("C", "D")
    assert connected_groups(names, pairs) == [["A", "B", "C", "D"], ["E"]]


def _ring(perturb_deg=0.0, shift_mm=0.0):
    """Four cameras on a ring, each turned 90 degrees from the last, with
    consistent pair estimates, except that the D->A estimate is off by
    ``perturb_deg`` about its x axis and ``shift_mm`` along x."""
    names = ["A", "B", "C", "D"]
    poses = {}
    for i, n in enumerate(names):
        ang = np.radians(90.0 * i)
        R = rodrigues_to_matrix([0.0, ang, 0.0])  # world -> camera
        center = np.array([4000.0 * np.sin(ang), 0.0, -4000.0 * np.cos(ang)]) + [0, 0, 4000]
        poses[n] = (R, -R @ center)
    pairs = {}
    for a, b in [("A", "B"), ("B", "C"), ("C", "D"), ("A", "D")]:
        R_ab, t_ab = compose(*poses[b], *invert(*poses[a]))
        if (a, b) == ("A", "D"):
            dR = rodrigues_to_matrix([np.radians(perturb_deg), 0.0, 0.0])
            R_ab, t_ab = dR @ R_ab, dR @ t_ab + [shift_mm, 0.0, 0.0]
        pairs[pair_key(a, b)] = _pair(a, b, R_ab, t_ab)
    return names, poses, pairs


def test_chain_transform_composes_pairs():
    names, poses, pairs = _ring()
    for chain in (["A", "B", "C"], ["A", "D", "C"], ["C", "B", "A"]):
        R, t = chain_transform(pairs, chain)
        R_true, t_true = compose(*poses[chain[-1]], *invert(*poses[chain[0]]))
        np.testing.assert_allclose(R, R_true, atol=1e-12)
        np.testing.assert_allclose(t, t_true, atol=1e-9)


def test_chain_deviation_is_zero_for_consistent_pairs():
    names, poses, pairs = _ring()
    d = chain_deviation(pairs, "C", ["A", "B", "C"], ["A", "D", "C"])
    assert d.delta_t_normalized < 1e-12
    assert max(d.delta_rx_deg, d.delta_ry_deg, d.delta_rz_deg) < 1e-6


def test_chain_deviation_measures_a_known_error():
    """An error of 2 degrees about the x axis of camera D's frame in the
    D estimate turns C's y and z axes (seen from A) by 2 degrees and leaves
    the axis parallel to it alone (eq. 3.26)."""
    names, poses, pairs = _ring(perturb_deg=2.0)
    d = chain_deviation(pairs, "C", ("A", "B", "C"), ("A", "D", "C"))
    # D's x axis in C's frame: C = D turned 90 degrees about y, so D's x is
    # C's z axis: C's z is untouched, x and y turn by 2 degrees.
    R_dc = compose(*poses["C"], *invert(*poses["D"]))[0]
    axis_in_c = R_dc @ [1.0, 0, 0]
    untouched = int(np.argmax(np.abs(axis_in_c)))
    angles = np.array([d.delta_rx_deg, d.delta_ry_deg, d.delta_rz_deg])
    assert angles[untouched] < 1e-6
    np.testing.assert_allclose(np.delete(angles, untouched), 2.0, atol=1e-6)
    # position: |T - T'| / |T| with T = C's centre in A's frame
    T = invert(*compose(*poses["C"], *invert(*poses["A"])))[1]
    assert d.delta_t_normalized > 0
    assert abs(d.delta_t_normalized - _expected_dt(pairs, poses, T)) < 1e-9


def _expected_dt(pairs, poses, T):
    R_ac2, t_ac2 = chain_transform(pairs, ["A", "D", "C"])
    T2 = invert(R_ac2, t_ac2)[1]
    return np.linalg.norm(T - T2) / np.linalg.norm(T)


def test_pair_estimate_transform_both_ways():
    R = rodrigues_to_matrix([0.1, 0.2, 0.3])
    t = np.array([1.0, 2.0, 3.0])
    p = _pair("A", "B", R, t)
    R_ba, t_ba = p.transform("B", "A")
    R_id, t_id = compose(R_ba, t_ba, *p.transform("A", "B"))
    np.testing.assert_allclose(R_id, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(t_id, 0, atol=1e-12)


def test_second_chain_falls_back_to_an_overlapping_one():
    """REF-X-Y and REF-X-Z-Y share the pair REF-X: no pair-disjoint chain
    exists, so the comparison uses the best chain differing in one pair."""
    from hiatrack.calibration.rig_calibration import second_chain

    pairs = {pair_key(a, b): _pair(a, b) for a, b in
             [("REF", "X"), ("X", "Y"), ("X", "Z"), ("Z", "Y")]}
    chain = best_chain(pairs, "REF", "Y")
    assert chain == ["REF", "X", "Y"]
    assert best_chain(pairs, "REF", "Y", excluded=chain_edges(chain)) is None
    assert second_chain(pairs, "REF", "Y", chain) == ["REF", "X", "Z", "Y"]
    # a bridge: no second chain at all
    assert second_chain(pairs, "REF", "X", ["REF", "X"]) is None
