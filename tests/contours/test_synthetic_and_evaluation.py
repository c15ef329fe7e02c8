"""Our generator of test images and the boundary distances."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.contours.evaluation import boundary_error, dense_polyline, distance_to_polyline
from hiatrack.contours.hermite import SimilarityTransform
from hiatrack.contours.synthetic import (
    SceneSpec,
    _arc,
    cornered_shape,
    perturb_contour,
    render_scene,
    synthetic_sequence,
)


def test_cornered_shape_has_four_corners_and_true_arcs():
    c = cornered_shape((0.0, 0.0), 100.0, bulge=0.3, side_bend=0.12)
    assert c.n_points == 8 and c.closed
    a, b = c.tangents_in, c.tangents_out
    turn = np.degrees(np.abs(np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
                                        np.sum(a * b, axis=1))))
    assert np.sum(turn > 20) == 4 and np.all(turn[turn <= 20] < 1e-9)
    # the top arc: a Hermite approximation of a circle, within 0.03 % of its radius
    p, t = _arc([50.0, -50.0], [-50.0, -50.0], 30.0, 2)
    r = (50.0 ** 2 + 30.0 ** 2) / 60.0
    centre = np.array([0.0, -50.0 - 30.0 + r])
    np.testing.assert_allclose(c.points[4:7], p)
    top = c.evaluate(np.linspace(4, 6, 101))
    assert np.abs(np.linalg.norm(top - centre, axis=1) - r).max() < 3e-4 * r
    assert c.signed_area() < 0  # counter-clockwise on the screen


def test_render_scene_is_deterministic_and_bright_inside():
    c = cornered_shape((80.0, 60.0), 50.0)
    spec = SceneSpec(size=(160, 120), clutter=10)
    a = render_scene(c, spec, np.random.default_rng(3))
    b = render_scene(c, spec, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (120, 160) and a.dtype == np.uint8
    assert a[55:65, 75:85].mean() > a[:, :20].mean() + 40  # bright object, darker clutter


def test_perturbation_bounds():
    c = cornered_shape()
    rng = np.random.default_rng(0)
    p = perturb_contour(c, 8.0, rng, tangent_turn_deg=10)
    d = np.linalg.norm(p.points - c.points, axis=1)
    assert np.all((d >= 4.0 - 1e-9) & (d <= 8.0 + 1e-9))
    np.testing.assert_allclose(np.linalg.norm(p.tangents_in, axis=1),
                               np.linalg.norm(c.tangents_in, axis=1))
    smooth = perturb_contour(c, 8.0, rng, smooth=True)
    np.testing.assert_array_equal(smooth.tangents_in, smooth.tangents_out)


def test_sequence_frames_and_truth():
    seq = synthetic_sequence(6, spec=SceneSpec(size=(120, 90), clutter=5), size=30.0,
                             translation_px=(10.0, 5.0), seed=1)
    assert seq.images.shape == (6, 90, 120) and len(seq.contours) == 6
    np.testing.assert_allclose(seq.transforms[0], [0, 0, 0, 1])
    again = synthetic_sequence(6, spec=SceneSpec(size=(120, 90), clutter=5), size=30.0,
                               translation_px=(10.0, 5.0), seed=1)
    np.testing.assert_array_equal(seq.images, again.images)
    # the rigid part: the centre of frame k's shape moves by the true translation
    moved = seq.contours[3].points.mean(axis=0) - seq.contours[0].points.mean(axis=0)
    np.testing.assert_allclose(moved, seq.transforms[3, :2], atol=2.0)


def test_distances_known_cases():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    dense = np.concatenate([np.linspace(square[i], square[(i + 1) % 4], 40, endpoint=False)
                            for i in range(4)])
    pts = np.array([[5.0, -2.0], [5.0, 5.0], [12.0, 12.0], [3.0, 0.0]])
    np.testing.assert_allclose(distance_to_polyline(pts, dense),
                               [2.0, 5.0, np.hypot(2, 2), 0.0], atol=1e-12)
    c = cornered_shape()
    shifted = c.transformed(SimilarityTransform(0.0, 1.5, 0.0, 1.0, np.zeros(2)))
    e = boundary_error(shifted, c)
    assert e.hausdorff_px == pytest.approx(1.5, abs=1e-6)
    assert 0.5 < e.mean_px < 1.5
    assert boundary_error(c, c).mean_px == 0.0
    sym = boundary_error(c, shifted)
    assert sym.mean_px == pytest.approx(e.mean_px, rel=0.02)
    line = dense_polyline(c, 0.25)
    assert np.median(np.linalg.norm(np.diff(line, axis=0), axis=1)) < 0.3
