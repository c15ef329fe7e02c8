"""The Hermite representation (§4.2, eq. 4.1-4.4)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hiatrack.contours.hermite import (
    HERMITE_BASIS,
    HermiteContour,
    SimilarityTransform,
    hermite_weights,
    sample_parameters,
    wrap_angle,
)
from hiatrack.errors import HiatrackError

coords = arrays(np.float64, (4, 2), elements=st.floats(-200, 200))


@given(coords)
@settings(max_examples=40, deadline=None)
def test_segment_interpolates_points_and_tangents(H):
    """Q(0) = p0, Q(1) = p1, Q'(0) = τ0+, Q'(1) = τ1- (eq. 4.1-4.3)."""
    at = np.array([0.0, 1.0])
    q = hermite_weights(at) @ H
    dq = hermite_weights(at, 1) @ H
    np.testing.assert_allclose(q, H[:2], atol=1e-9)
    np.testing.assert_allclose(dq, H[2:], atol=1e-9)


def test_weights_are_T_times_M_and_derivatives_match_differences():
    t = np.linspace(0, 1, 11)
    T = np.stack([t ** 3, t ** 2, t, np.ones_like(t)], axis=1)
    np.testing.assert_allclose(hermite_weights(t), T @ HERMITE_BASIS)
    h = 1e-6
    for d in (1, 2):
        numeric = (hermite_weights(t + h, d - 1) - hermite_weights(t - h, d - 1)) / (2 * h)
        np.testing.assert_allclose(hermite_weights(t, d), numeric, atol=1e-5)
    assert not HERMITE_BASIS.flags.writeable
    np.testing.assert_allclose(sample_parameters(4), [0.125, 0.375, 0.625, 0.875])
    with pytest.raises(ValueError):
        hermite_weights(t, 3)


def square(closed=True):
    return HermiteContour.from_polygon([[0, 0], [10, 0], [10, 10], [0, 10]], closed=closed)


def test_polygon_is_exact_and_has_corners():
    c = square()
    assert c.n_segments == 4
    pts = c.sample(8)
    # every sample lies on the square's outline
    on_edge = np.isclose(pts, 0) | np.isclose(pts, 10)
    assert np.all(on_edge.any(axis=1))
    # uniform speed along straight segments: samples equally spaced
    np.testing.assert_allclose(np.linalg.norm(np.diff(pts[:9], axis=0), axis=1), 10 / 8)
    assert c.length() == pytest.approx(40.0)
    assert c.signed_area() == pytest.approx(100.0)  # +x towards +y: positive
    # the normal of the top edge (travelling +x) points to +y, i.e. inwards here
    np.testing.assert_allclose(c.normals([0.5]), [[0.0, 1.0]])
    open_c = square(closed=False)
    assert open_c.n_segments == 3 and len(open_c.sample(8)) == 25
    np.testing.assert_allclose(open_c.sample(8)[-1], [0, 10])


def test_coefficients_and_state_vector():
    rng = np.random.default_rng(1)
    c = HermiteContour(rng.normal(size=(5, 2)) * 20, rng.normal(size=(5, 2)),
                       rng.normal(size=(5, 2)), closed=True)
    C = c.coefficients()  # (S, 4, 2), rows t^3 t^2 t 1
    t = 0.3
    np.testing.assert_allclose(np.array([t ** 3, t ** 2, t, 1]) @ C[2], c.evaluate([2.3])[0])
    H = c.state_vector()
    assert H.shape == (30,)
    np.testing.assert_array_equal(H[:6], np.r_[c.tangents_in[0], c.points[0],
                                               c.tangents_out[0]])
    back = HermiteContour.from_state_vector(H, closed=True)
    np.testing.assert_array_equal(back.points, c.points)
    np.testing.assert_array_equal(back.tangents_out, c.tangents_out)
    with pytest.raises(HiatrackError):
        HermiteContour.from_state_vector(np.zeros(7), closed=True)


def test_from_points_catmull_rom_is_smooth():
    pts = np.array([[0, 0], [10, 0], [12, 8], [3, 12.0]])
    c = HermiteContour.from_points(pts)
    np.testing.assert_allclose(c.tangents_in, c.tangents_out)
    np.testing.assert_allclose(c.tangents_in[1], (pts[2] - pts[0]) / 2)
    # C1: the derivative is continuous across every control point
    for i in range(1, 4):
        np.testing.assert_allclose(c.evaluate([i - 1e-9], 1), c.evaluate([i + 1e-9], 1),
                                   atol=1e-6)
    o = HermiteContour.from_points(pts, closed=False)
    np.testing.assert_allclose(o.tangents_out[0], pts[1] - pts[0])
    np.testing.assert_allclose(o.tangents_in[-1], pts[-1] - pts[-2])


def test_similarity_transform_round_trip():
    T = SimilarityTransform(3.0, -2.0, np.radians(30), 1.5, centre=[10.0, 20.0])
    np.testing.assert_allclose(T.apply([10.0, 20.0]), [13.0, 18.0])
    # +30°: +x turns towards +y
    d = T.apply_vectors([1.0, 0.0])
    assert d[1] > 0 and np.linalg.norm(d) == pytest.approx(1.5)
    pts = np.random.default_rng(0).normal(size=(6, 2)) * 30
    np.testing.assert_allclose(T.inverse().apply(T.apply(pts)), pts, atol=1e-12)
    c = square().transformed(T)
    assert c.length() == pytest.approx(60.0)
    np.testing.assert_allclose(c.sample(4), T.apply(square().sample(4)), atol=1e-12)
    np.testing.assert_allclose(SimilarityTransform.from_params(T.params, T.centre).matrix,
                               T.matrix)
    assert not T.centre.flags.writeable


def test_scaled_and_replace_and_readonly():
    c = square()
    np.testing.assert_allclose(c.scaled(0.5).sample(4), c.sample(4) * 0.5)
    assert not c.points.flags.writeable
    moved = dataclasses.replace(c, points=c.points + 1)
    np.testing.assert_allclose(moved.points[0], [1, 1])


def test_bad_contours_are_rejected():
    with pytest.raises(HiatrackError, match="at least 3"):
        HermiteContour.from_polygon([[0, 0], [1, 0]], closed=True)
    with pytest.raises(HiatrackError, match=r"\(N, 2\)"):
        HermiteContour(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(HiatrackError, match="tangents_in"):
        HermiteContour(np.zeros((3, 2)), np.zeros((2, 2)), np.zeros((3, 2)))
    with pytest.raises(HiatrackError, match="finite"):
        HermiteContour(np.full((3, 2), np.nan), np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError):
        square().evaluate([5.0])
    np.testing.assert_allclose(wrap_angle([np.pi, -np.pi, 3 * np.pi / 2]),
                               [-np.pi, -np.pi, -np.pi / 2])
