"""Dynamic programming (§4.4, eq. 4.13-4.14): optimality against brute-force
enumeration, the candidate grids, pruning, and accuracy on our synthetic
square-and-mug images."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.contours.dp import (
    SearchConfig,
    build_candidates,
    dp_pass,
    grid_axes,
    optimize_contour,
    prune_candidates,
    refine_contour,
    solve_closed,
    solve_closed_single_pass,
    solve_open,
)
from hiatrack.contours.energies import (
    EnergyConfig,
    ShapePrior,
    contour_energy,
    prepare_energy_image,
    segment_sample_counts,
)
from hiatrack.contours.evaluation import boundary_error
from hiatrack.contours.hermite import HermiteContour
from hiatrack.contours.synthetic import perturb_contour
from hiatrack.errors import HiatrackError


# ---------------------------------------------------------------- recursions
def brute_chain(unary, tables, closed):
    best = np.inf
    for choice in itertools.product(*[range(len(u)) for u in unary]):
        e = sum(u[c] for u, c in zip(unary, choice))
        n = len(unary)
        for j in range(n if closed else n - 1):
            e += tables[j][choice[j], choice[(j + 1) % n]]
        best = min(best, e)
    return best


def chain_energy(unary, tables, choice, closed):
    n = len(unary)
    return sum(unary[i][choice[i]] for i in range(n)) + sum(
        tables[j][choice[j], choice[(j + 1) % n]] for j in range(n if closed else n - 1))


@given(st.integers(2, 5), st.lists(st.integers(1, 4), min_size=5, max_size=5),
       st.integers(0, 2**32 - 1))
@settings(max_examples=60, deadline=None)
def test_recursions_equal_enumeration(n, sizes, seed):
    rng = np.random.default_rng(seed)
    sizes = sizes[:n]
    unary = [rng.uniform(0, 3, s) for s in sizes]
    open_tables = [rng.uniform(0, 5, (sizes[j], sizes[j + 1])) for j in range(n - 1)]
    energy, choice = solve_open(unary, open_tables)
    assert energy == pytest.approx(brute_chain(unary, open_tables, False))
    assert energy == pytest.approx(chain_energy(unary, open_tables, choice, False))
    if n >= 3:
        tables = open_tables + [rng.uniform(0, 5, (sizes[-1], sizes[0]))]
        energy, choice = solve_closed(unary, tables)
        assert energy == pytest.approx(brute_chain(unary, tables, True))
        assert energy == pytest.approx(chain_energy(unary, tables, choice, True))
        approx, choice = solve_closed_single_pass(unary, tables)
        assert approx >= energy - 1e-9
        assert approx == pytest.approx(chain_energy(unary, tables, choice, True))


# ------------------------------------------------- whole passes on an image
def enumerate_contours(cands, expected, eimg, cfg, prior, sign, counts):
    """Minimum of eq. 4.12 over every contour of the candidate set, each
    evaluated directly by contour_energy."""
    N, T = cands.n_points, cands.tangents_in.shape[1]
    closed = cands.closed
    best = np.inf
    used_in = range(N) if closed else range(1, N)
    used_out = range(N) if closed else range(N - 1)
    for pc in itertools.product(*[range(len(p)) for p in cands.points]):
        points = np.array([cands.points[i][pc[i]] for i in range(N)])
        for ti in itertools.product(range(T), repeat=len(used_in)):
            t_in = cands.tangents_in[:, cands.tangent_centre].copy()
            t_in[list(used_in)] = cands.tangents_in[list(used_in), list(ti)]
            for to in itertools.product(range(T), repeat=len(used_out)):
                t_out = cands.tangents_out[:, cands.tangent_centre].copy()
                t_out[list(used_out)] = cands.tangents_out[list(used_out), list(to)]
                contour = HermiteContour(points, t_in, t_out, closed)
                e = contour_energy(contour, expected, eimg, cfg, prior, sign, counts).total
                best = min(best, e)
    return best


@pytest.mark.parametrize("kind,closed", [("direction", True), ("magnitude", False),
                                         ("region", True), ("direction", False)])
def test_dp_pass_equals_brute_force(small_scene, kind, closed):
    truth = small_scene.truth
    pts = truth.points[[0, 3, 5]] if closed else truth.points[[0, 2, 4]]
    rng = np.random.default_rng(7)
    start = HermiteContour.from_points(pts + rng.normal(0, 1.5, pts.shape), closed=closed)
    expected = HermiteContour(start.points + 0.7, start.tangents_in * 1.1,
                              start.tangents_out, closed)
    cfg = EnergyConfig(kind=kind)
    eimg = prepare_energy_image(small_scene.image, cfg)
    prior = ShapePrior(3.0, 0.3, 20.0)
    cands = build_candidates(start, SearchConfig(grid=(3, 1), n_lengths=1, n_directions=1),
                             step_px=2.0, length_range=0.0, direction_range_rad=0.0)
    # two tangents per slot: the current one and one turned by 0.4 rad, 20 % longer
    c, s = np.cos(0.4), np.sin(0.4)
    turn = 1.2 * np.array([[c, -s], [s, c]])
    cands = dataclasses.replace(
        cands, tangents_in=np.stack([start.tangents_in, start.tangents_in @ turn.T], 1),
        tangents_out=np.stack([start.tangents_out, start.tangents_out @ turn], 1))
    counts = segment_sample_counts(start, cfg)
    sol = dp_pass(cands, expected, eimg, cfg, prior, -1, counts)
    brute = enumerate_contours(cands, expected, eimg, cfg, prior, -1, counts)
    assert sol.energy == pytest.approx(brute, rel=1e-5)
    assert sol.moved  # a non-trivial optimum: not just the start
    direct = contour_energy(sol.contour, expected, eimg, cfg, prior, -1, counts).total
    assert sol.energy == pytest.approx(direct, rel=1e-5)
    if closed:
        approx = dp_pass(cands, expected, eimg, cfg, prior, -1, counts,
                         closed_mode="single-pass", start=1)
        assert approx.energy >= sol.energy - 1e-6
        assert approx.energy == pytest.approx(
            contour_energy(approx.contour, expected, eimg, cfg, prior, -1, counts).total,
            rel=1e-5)


def test_candidates_grid_and_tangents():
    c = HermiteContour.from_polygon([[0, 0], [40, 0], [40, 30], [0, 30]])
    search = SearchConfig(grid=(5, 3), n_lengths=3, n_directions=5)
    cands = build_candidates(c, search, step_px=2.0, length_range=0.2,
                             direction_range_rad=np.radians(10))
    normal, along = grid_axes(c)
    # point 1 = (40, 0): p2 - p0 = (40, 30); the first axis is perpendicular to it
    np.testing.assert_allclose(along[1], [0.8, 0.6])
    assert abs(normal[1] @ along[1]) < 1e-12
    assert len(cands.points[1]) == 15
    np.testing.assert_allclose(cands.points[1][cands.centre[1]], c.points[1])
    offsets = cands.points[1] - c.points[1]
    np.testing.assert_allclose(np.abs(offsets @ normal[1]).max(), 4.0)
    np.testing.assert_allclose(np.abs(offsets @ along[1]).max(), 2.0)
    assert cands.tangents_in.shape == (4, 15, 2)
    np.testing.assert_array_equal(cands.tangents_out[:, cands.tangent_centre], c.tangents_out)
    lengths = np.linalg.norm(cands.tangents_out[0], axis=1)
    np.testing.assert_allclose(lengths.max() / 40, np.exp(0.2))
    angles = np.degrees(np.arctan2(cands.tangents_out[0, :, 1], cands.tangents_out[0, :, 0]))
    np.testing.assert_allclose([angles.min(), angles.max()], [-10, 10], atol=1e-9)
    with pytest.raises(HiatrackError, match="odd"):
        SearchConfig(grid=(2, 3))
    with pytest.raises(HiatrackError, match="closed_mode"):
        SearchConfig(closed_mode="fast")


def test_pruning_keeps_the_strong_and_the_centre(small_scene):
    cfg = EnergyConfig()
    eimg = prepare_energy_image(small_scene.image, cfg)
    truth = small_scene.truth
    search = SearchConfig(grid=(5, 1))
    cands = build_candidates(truth, search, step_px=2.0, length_range=0.3,
                             direction_range_rad=0.3)
    moved = dataclasses.replace(cands, points=tuple(p + 0.0 for p in cands.points))
    pruned = prune_candidates(moved, truth, eimg, cfg, -1, keep=2, min_std=0.02)
    for i, pts in enumerate(pruned.points):
        assert len(pts) == 2
        np.testing.assert_allclose(pts[pruned.centre[i]], truth.points[i])
    # nothing to choose between: everything stays
    flat = prepare_energy_image(np.full_like(small_scene.image, 90), cfg)
    kept = prune_candidates(cands, truth, flat, cfg, -1, keep=2, min_std=0.02)
    assert all(len(p) == 5 for p in kept.points)
    assert prune_candidates(cands, truth, eimg, cfg, -1, keep=0, min_std=0.0) is cands


def test_refinement_never_raises_the_energy(small_scene):
    cfg = EnergyConfig()
    eimg = prepare_energy_image(small_scene.image, cfg)
    start = perturb_contour(small_scene.truth, 3.0, np.random.default_rng(1))
    search = SearchConfig(grid=(3, 3), n_lengths=1, n_directions=3, max_passes=8)
    _, energy, passes, _, history = refine_contour(start, start, eimg, cfg, ShapePrior(),
                                                   search, -1)
    assert passes == len(history) and passes <= 8
    assert np.all(np.diff(history) <= 1e-9)
    assert energy == history[-1]


# ----------------------------------------------------------- acceptance
def test_cornered_shape_from_8px_perturbation(full_scene, full_fit):
    """Issue 8: mean distance < 1 px, Hausdorff < 3 px from an initial
    contour whose points are off by 4-8 px (320 x 240, noise and clutter)."""
    before = boundary_error(full_fit.init, full_scene.truth)
    after = boundary_error(full_fit.fit.contour, full_scene.truth)
    assert before.mean_px > 2.0
    assert after.mean_px < 1.0 and after.hausdorff_px < 3.0
    # the shape runs counter-clockwise on the screen, bright inside
    assert full_fit.fit.converged and full_fit.fit.sign == -1


@pytest.mark.parametrize("closed_mode,levels", [("single-pass", 2), ("exact", 1)])
def test_modes_and_levels_small(small_scene, closed_mode, levels):
    init = perturb_contour(small_scene.truth, 3.0, np.random.default_rng(4),
                           tangent_turn_deg=10)
    search = SearchConfig(closed_mode=closed_mode, levels=levels, n_directions=5)
    fit = optimize_contour(small_scene.image, init, search=search)
    err = boundary_error(fit.contour, small_scene.truth)
    assert err.mean_px < 1.0 and err.hausdorff_px < 3.0


def test_open_contour_follows_an_edge(small_scene):
    """The bottom and right sides of the shape as an open contour."""
    truth = small_scene.truth
    part = HermiteContour(truth.points[:5], truth.tangents_in[:5], truth.tangents_out[:5],
                          closed=False)
    init = perturb_contour(part, 3.0, np.random.default_rng(2))
    fit = optimize_contour(small_scene.image, init, search=SearchConfig(n_directions=5))
    assert boundary_error(fit.contour, part, closed=False).mean_px < 1.0
    assert not fit.contour.closed and fit.contour.n_points == 5
