"""Tests of hiatrack.body.superquadric: the tapered super-quadrics of
eq. 3.5–3.6.

References: the closed forms of the special cases (ellipsoid, octahedron,
the box as ε → 0), the super-quadric volume
``V = 2 a1 a2 a3 ε1 ε2 B(ε1/2 + 1, ε1) B(ε2/2, ε2/2)`` (Jaklič, Leonardis and
Solina, "Segmentation and recovery of superquadrics", eq. 2.60) and its
tapered form integrated numerically by scipy, numerical gradients, bisection
of the inside–outside function, and trimesh's mesh checks.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.body.superquadric import PARAMETER_NAMES, SuperQuadric
from hiatrack.errors import HiatrackError


# -- helpers ----------------------------------------------------------------
@st.composite
def superquadrics(draw, taper=True):
    """Valid parameters: e1, e2 in [0.2, 2], t in [-0.9, 0.9]."""
    length = st.floats(10.0, 300.0)
    t = st.floats(-0.9, 0.9) if taper else st.just(0.0)
    return SuperQuadric(draw(st.floats(0.5, 2.0)), draw(length), draw(length), draw(length),
                        draw(st.floats(0.2, 2.0)), draw(st.floats(0.2, 2.0)), draw(t), draw(t))


def random_uv(rng, n, margin=0.0):
    """u in [-π/2, π/2], v in [-π, π], at least ``margin`` away from
    multiples of π/2: the poles, and the edges that ε = 2 puts at the equator
    (u = 0) and at the meridians v = kπ/2."""
    def away(x):
        quarter = np.pi / 2
        k = np.round(x / quarter)
        off = x - k * quarter
        return k * quarter + np.where(off < 0, -1.0, 1.0) * np.clip(np.abs(off), margin,
                                                                    quarter - margin)

    u = rng.uniform(-np.pi / 2, np.pi / 2, n)
    v = rng.uniform(-np.pi, np.pi, n)
    if margin:
        u, v = away(u), away(v)
    return u, v


def analytic_volume(q: SuperQuadric) -> float:
    """Volume of a tapered super-quadric: the cross-section at height Z
    (in units of a a3) is a super-ellipse of area
    ``a² a1 a2 ε2 B(ε2/2, ε2/2) (1 - |Z|^(2/ε1))^ε1``, stretched by the taper
    factors ``(1 + t1 Z)(1 + t2 Z)``."""
    from scipy.integrate import quad
    from scipy.special import beta

    def area(Z):
        return (1 - abs(Z) ** (2 / q.e1)) ** q.e1 * (1 + q.t1 * Z) * (1 + q.t2 * Z)

    integral = quad(area, -1.0, 1.0, epsabs=0, epsrel=1e-12, limit=200)[0]
    return q.a ** 3 * q.a1 * q.a2 * q.a3 * q.e2 * beta(q.e2 / 2, q.e2 / 2) * integral


def numerical_gradient(q: SuperQuadric, p, h):
    grad = np.empty_like(p)
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        grad[..., k] = (q.inside_outside(p + d) - q.inside_outside(p - d)) / (2 * h)
    return grad


def edge_use(faces):
    """Count of each directed edge (i, j) of a triangle list."""
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    uniq, counts = np.unique(edges, axis=0, return_counts=True)
    return {tuple(e): c for e, c in zip(uniq.tolist(), counts.tolist())}


def signed_volume(vertices, faces):
    tri = vertices[faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


ELLIPSOID = SuperQuadric(1.5, 40.0, 60.0, 90.0, 1.0, 1.0)
TAPERED = SuperQuadric(1.0, 50.0, 40.0, 150.0, 0.5, 1.0, 0.3, -0.4)


# -- parameters ----------------------------------------------------------------
@pytest.mark.parametrize("change", [
    {"a": 0.0}, {"a": -1.0}, {"a1": 0.0}, {"a2": -3.0}, {"a3": 0.0},
    {"e1": 0.0}, {"e2": -0.5}, {"e1": 2.0001}, {"e2": 3.0},
    {"t1": 1.0001}, {"t2": -1.5},
    {"a": math.nan}, {"a1": math.inf}, {"e1": math.nan}, {"t1": -math.inf},
    {"a": "1.0"}, {"e2": None}, {"a3": [1.0]},
])
def test_invalid_parameters_raise(change):
    values = dict(a=1.0, a1=50.0, a2=50.0, a3=100.0, e1=1.0, e2=1.0, t1=0.0, t2=0.0)
    values.update(change)
    (name,) = change
    with pytest.raises(HiatrackError, match=name):
        SuperQuadric(**values)


def test_boolean_parameter_is_rejected():
    with pytest.raises(HiatrackError, match="a1"):
        SuperQuadric(1.0, True, 50.0, 100.0, 1.0, 1.0)


def test_bounds_of_the_valid_ranges_are_accepted():
    q = SuperQuadric(1, 1, 1, 1, 2, 2, 1, -1)  # ints become floats
    assert q.e1 == 2.0 and q.t2 == -1.0
    assert all(isinstance(getattr(q, n), float) for n in PARAMETER_NAMES)
    SuperQuadric(1.0, 1.0, 1.0, 1.0, 1e-3, 1e-3)


def test_from_dict_and_to_dict():
    q = SuperQuadric.from_dict({"a": 1, "a1": 2, "a2": 3, "a3": 4, "e1": 0.5, "e2": 1.5})
    assert (q.t1, q.t2) == (0.0, 0.0)  # taper optional
    assert SuperQuadric.from_dict(TAPERED.to_dict()) == TAPERED
    assert tuple(TAPERED.to_dict()) == PARAMETER_NAMES
    with pytest.raises(HiatrackError, match=r"model\.json: parts\.head: missing key\(s\) e2"):
        SuperQuadric.from_dict({"a": 1, "a1": 2, "a2": 3, "a3": 4, "e1": 0.5},
                               source="model.json: parts.head")
    with pytest.raises(HiatrackError, match=r"unknown key\(s\) t3"):
        SuperQuadric.from_dict({**TAPERED.to_dict(), "t3": 0.0})
    with pytest.raises(HiatrackError, match=r"src: super-quadric parameter e1 must be in"):
        SuperQuadric.from_dict({**TAPERED.to_dict(), "e1": 2.5}, source="src")


# -- the surface and the inside-outside function ------------------------------------
@settings(max_examples=80, deadline=None)
@given(superquadrics(), st.integers(0, 2**32 - 1))
def test_surface_points_are_on_the_surface(q, seed):
    rng = np.random.default_rng(seed)
    u, v = random_uv(rng, 200)
    p = q.surface(u, v)
    assert p.shape == (200, 3)
    np.testing.assert_allclose(q.inside_outside(p), 1.0, rtol=0, atol=1e-9)
    # grid points too, poles included
    np.testing.assert_allclose(q.inside_outside(q.grid(7, 9)), 1.0, rtol=0, atol=1e-9)


@settings(max_examples=80, deadline=None)
@given(superquadrics(), st.integers(0, 2**32 - 1))
def test_points_scaled_towards_the_centre_are_inside_and_outward_outside(q, seed):
    rng = np.random.default_rng(seed)
    u, v = random_uv(rng, 200)
    p = q.surface(u, v)
    inward = rng.uniform(0.0, 0.97, (200, 1))
    outward = rng.uniform(1.03, 3.0, (200, 1))
    assert np.all(q.inside_outside(p * inward) < 1.0)
    assert np.all(q.inside_outside(p * outward) > 1.0)
    assert q.inside_outside(np.zeros(3)) == 0.0


@settings(max_examples=100, deadline=None)
@given(superquadrics(), st.integers(0, 2**32 - 1))
def test_inside_outside_increases_along_rays(q, seed):
    # F is monotone along rays from the centre, so the part is star-shaped
    rng = np.random.default_rng(seed)
    u, v = random_uv(rng, 50)
    p = q.surface(u, v)
    scales = np.linspace(0.1, 1.5, 30)
    F = q.inside_outside(p[None, :, :] * scales[:, None, None])
    # beyond an end where a taper factor is not positive F is inf (and stays inf)
    assert np.all((F[1:] > F[:-1]) | (np.isinf(F[1:]) & np.isinf(F[:-1])))


def test_points_beyond_the_ends_are_outside():
    q = TAPERED
    assert q.inside_outside([0.0, 0.0, 1.001 * q.half_length]) > 1
    assert q.inside_outside([0.0, 0.0, -1.001 * q.half_length]) > 1
    # where a taper factor is not positive (beyond the ends) it is "infinitely" outside
    q = SuperQuadric(1.0, 10.0, 10.0, 10.0, 1.0, 1.0, -0.5, 0.0)
    assert q.inside_outside([0.0, 0.0, 25.0]) == np.inf


def test_ellipsoid_special_case():
    q = ELLIPSOID
    A, B, C = q.a * q.a1, q.a * q.a2, q.a * q.a3
    rng = np.random.default_rng(0)
    p = rng.uniform(-1.5, 1.5, (500, 3)) * [A, B, C]
    np.testing.assert_allclose(q.inside_outside(p), (p / [A, B, C]) ** 2 @ np.ones(3),
                               rtol=1e-12)
    s = q.surface(*random_uv(rng, 500))
    np.testing.assert_allclose(((s / [A, B, C]) ** 2).sum(-1), 1.0, rtol=1e-12)
    # the parametrization is the usual one of the ellipsoid
    u, v = 0.3, -2.1
    np.testing.assert_allclose(
        q.surface(u, v),
        [A * np.cos(u) * np.cos(v), B * np.cos(u) * np.sin(v), C * np.sin(u)], rtol=1e-12)
    # normals: the gradient of the quadric
    n = q.normals(s)
    expected = s / np.array([A, B, C]) ** 2
    expected /= np.linalg.norm(expected, axis=-1, keepdims=True)
    np.testing.assert_allclose(n, expected, atol=1e-12)


def test_octahedron_special_case():
    # e1 = e2 = 2: |x|/A + |y|/B + |z|/C = 1
    q = SuperQuadric(1.0, 30.0, 40.0, 50.0, 2.0, 2.0)
    rng = np.random.default_rng(1)
    s = q.surface(*random_uv(rng, 300))
    np.testing.assert_allclose(np.abs(s / [30.0, 40.0, 50.0]).sum(-1), 1.0, rtol=1e-12)


def test_surface_extremes():
    q = SuperQuadric(2.0, 10.0, 20.0, 30.0, 1.2, 1.6)
    np.testing.assert_allclose(q.surface(np.pi / 2, 0.0), [0, 0, 60.0], atol=1e-12)
    np.testing.assert_allclose(q.surface(-np.pi / 2, 1.0), [0, 0, -60.0], atol=1e-12)
    np.testing.assert_allclose(q.surface(0.0, 0.0), [20.0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(q.surface(0.0, np.pi / 2), [0, 40.0, 0], atol=1e-12)
    np.testing.assert_allclose(q.surface(0.0, np.pi), [-20.0, 0, 0], atol=1e-12)
    assert q.half_length == 60.0


def test_grid_poles_are_on_the_axis_for_small_e1():
    for e1 in (0.1, 0.2, 0.5):
        q = SuperQuadric(1.0, 100.0, 100.0, 100.0, e1, 1.0)
        p = q.grid(9, 12)
        np.testing.assert_allclose(p[0], [0.0, 0.0, -100.0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(p[-1], [0.0, 0.0, 100.0], rtol=0, atol=1e-9)


# -- taper ----------------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(superquadrics(), st.integers(0, 2**32 - 1))
def test_taper_scales_the_cross_section_linearly_in_z(q, seed):
    rng = np.random.default_rng(seed)
    u, v = random_uv(rng, 100)
    plain = SuperQuadric(q.a, q.a1, q.a2, q.a3, q.e1, q.e2)
    p0 = plain.surface(u, v)
    p = q.surface(u, v)
    Z = p0[:, 2] / q.half_length
    np.testing.assert_allclose(p[:, 2], p0[:, 2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(p[:, 0], (1 + q.t1 * Z) * p0[:, 0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(p[:, 1], (1 + q.t2 * Z) * p0[:, 1], rtol=1e-12, atol=1e-9)
    # the tapered F at tapered points is the plain F at the plain points
    # (scaled, but kept between the ends, where the taper factors are positive)
    scale = np.minimum(rng.uniform(0.2, 1.8, 100), 0.99 / np.maximum(np.abs(Z), 1e-9))
    pts0 = p0 * scale[:, None]
    Zs = pts0[:, 2] / q.half_length
    pts = pts0 * np.stack([1 + q.t1 * Zs, 1 + q.t2 * Zs, np.ones_like(Zs)], -1)
    np.testing.assert_allclose(q.inside_outside(pts), plain.inside_outside(pts0), rtol=1e-9)


@pytest.mark.parametrize("q", [TAPERED, SuperQuadric(1.0, 80.0, 80.0, 215.0, 0.5, 1.0, 0.2, 0.2),
                               SuperQuadric(0.8, 30.0, 60.0, 100.0, 1.3, 0.3, -0.7, 0.9)])
def test_width_at_height_by_bisection(q):
    # the half width along x at height z, found by bisecting F on the x axis,
    # is (1 + t1 z/(a a3)) a a1 (1 - |Z|^(2/e1))^(e1/2)
    for Z in (-0.9, -0.5, 0.0, 0.3, 0.5, 0.8):
        z = Z * q.half_length
        lo, hi = 0.0, 10 * q.a * q.a1
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if q.inside_outside([mid, 0.0, z]) < 1 else (lo, mid)
        expected = (1 + q.t1 * Z) * q.a * q.a1 * (1 - abs(Z) ** (2 / q.e1)) ** (q.e1 / 2)
        assert lo == pytest.approx(expected, rel=1e-9)
        # and the same along y with t2
        lo, hi = 0.0, 10 * q.a * q.a2
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if q.inside_outside([0.0, -mid, z]) < 1 else (lo, mid)
        expected = (1 + q.t2 * Z) * q.a * q.a2 * (1 - abs(Z) ** (2 / q.e1)) ** (q.e1 / 2)
        assert lo == pytest.approx(expected, rel=1e-9)


def test_positive_taper_widens_towards_plus_z():
    q = SuperQuadric(1.0, 50.0, 50.0, 100.0, 1.0, 1.0, 0.5, 0.5)
    # at z = ±50 the half width is (1 ± 0.25) 50 sqrt(0.75) = 54.1 or 32.5
    assert q.inside_outside([50.0, 0.0, 50.0]) < 1 < q.inside_outside([50.0, 0.0, -50.0])
    assert q.inside_outside([0.0, 50.0, 50.0]) < 1 < q.inside_outside([0.0, 50.0, -50.0])
    assert q.inside_outside([54.0, 0.0, 50.0]) < 1 < q.inside_outside([54.2, 0.0, 50.0])


@settings(max_examples=100, deadline=None)
@given(superquadrics())
def test_bounding_half_extent_holds_the_surface(q):
    p = q.grid(41, 48)
    extent = q.bounding_half_extent
    assert extent.shape == (3,)
    assert np.all(np.abs(p) <= extent * (1 + 1e-12))
    # and is tight along z
    assert np.abs(p[:, 2]).max() == pytest.approx(extent[2])


# -- normals ----------------------------------------------------------------
@settings(max_examples=80, deadline=None)
@given(superquadrics(), st.integers(0, 2**32 - 1))
def test_normals_are_the_normalized_gradient_and_point_outward(q, seed):
    rng = np.random.default_rng(seed)
    u, v = random_uv(rng, 60, margin=0.15)  # regular points, away from poles and edges
    p = q.surface(u, v)
    n = q.normals(p)
    assert n.shape == (60, 3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)
    assert np.all(np.einsum("ij,ij->i", n, p) > 0)
    # a small step: squarish shapes (e2 = 0.25: exponent 8) curve sharply, and
    # the central difference's error grows with the step squared
    h = 1e-7 * min(q.a * q.a1, q.a * q.a2, q.a * q.a3)
    g = numerical_gradient(q, p, h)
    g /= np.linalg.norm(g, axis=-1, keepdims=True)
    np.testing.assert_allclose(n, g, atol=1e-5)
    # off the surface as well (the gradient field of F)
    Z = np.abs(p[:, 2]) / q.half_length
    pts = p * np.minimum(rng.uniform(0.7, 1.3, 60), 0.98 / Z)[:, None]
    g = numerical_gradient(q, pts, h)
    g /= np.linalg.norm(g, axis=-1, keepdims=True)
    np.testing.assert_allclose(q.normals(pts), g, atol=1e-5)


def test_normals_at_the_poles_are_the_axis():
    q = TAPERED
    n = q.normals(np.array([[0.0, 0.0, q.half_length], [0.0, 0.0, -q.half_length]]))
    np.testing.assert_allclose(n, [[0, 0, 1], [0, 0, -1]], atol=1e-12)
    assert np.all(np.isfinite(q.normals(q.grid(9, 12))))


def test_normals_are_orthogonal_to_surface_tangents():
    q = TAPERED
    rng = np.random.default_rng(4)
    u, v = random_uv(rng, 100, margin=0.15)
    h = 1e-6
    du = (q.surface(u + h, v) - q.surface(u - h, v)) / (2 * h)
    dv = (q.surface(u, v + h) - q.surface(u, v - h)) / (2 * h)
    n = q.normals(q.surface(u, v))
    for t in (du, dv):
        t = t / np.linalg.norm(t, axis=-1, keepdims=True)
        np.testing.assert_allclose(np.einsum("ij,ij->i", n, t), 0.0, atol=1e-6)


# -- grid and mesh ----------------------------------------------------------------
def test_grid_layout():
    q = TAPERED
    p = q.grid(5, 8)
    assert p.shape == (2 + 3 * 8, 3)
    np.testing.assert_allclose(p[0], [0, 0, -q.half_length], atol=1e-6)
    np.testing.assert_allclose(p[-1], [0, 0, q.half_length], atol=1e-6)
    assert len(np.unique(np.round(p, 9), axis=0)) == len(p)  # no duplicates
    # rings from south to north, each starting at v = -π
    np.testing.assert_allclose(p[1], q.surface(-np.pi / 4, -np.pi), atol=1e-12)
    np.testing.assert_allclose(p[1 + 8 + 2], q.surface(0.0, -np.pi + 2 * np.pi * 2 / 8),
                               atol=1e-12)
    with pytest.raises(ValueError):
        q.grid(2, 8)
    with pytest.raises(ValueError):
        q.grid(5, 2)


@settings(max_examples=60, deadline=None)
@given(superquadrics(), st.integers(3, 20), st.integers(3, 30))
def test_mesh_is_closed_consistently_wound_and_outward(q, n_u, n_v):
    vertices, faces = q.mesh_arrays(n_u, n_v)
    n_vertices = 2 + (n_u - 2) * n_v
    assert vertices.shape == (n_vertices, 3)
    assert faces.shape == (2 * (n_u - 2) * n_v, 3)
    assert faces.dtype == np.int64
    np.testing.assert_array_equal(vertices, q.grid(n_u, n_v))
    assert faces.min() == 0 and faces.max() == n_vertices - 1
    assert np.all((faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                  & (faces[:, 0] != faces[:, 2]))
    # every directed edge once, and its reverse once: closed 2-manifold, one orientation
    use = edge_use(faces)
    assert set(use.values()) == {1}
    assert all((j, i) in use for i, j in use)
    n_edges = len(use) // 2
    assert n_vertices - n_edges + len(faces) == 2  # a sphere
    assert signed_volume(vertices, faces) > 0


def test_mesh_faces_point_outward_on_a_convex_part():
    vertices, faces = ELLIPSOID.mesh_arrays(17, 24)
    tri = vertices[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.einsum("ij,ij->i", normal, tri.mean(axis=1)) > 0)


def test_trimesh_agrees():
    mesh = TAPERED.mesh(17, 24)
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.is_volume
    assert mesh.volume > 0
    vertices, faces = TAPERED.mesh_arrays(17, 24)
    np.testing.assert_array_equal(mesh.vertices, vertices)  # vertex order kept
    np.testing.assert_array_equal(mesh.faces, faces)
    assert mesh.volume == pytest.approx(signed_volume(vertices, faces), rel=1e-12)


def test_mesh_volume_approaches_the_ellipsoid():
    q = ELLIPSOID
    exact = 4 / 3 * np.pi * q.a ** 3 * q.a1 * q.a2 * q.a3
    assert analytic_volume(q) == pytest.approx(exact, rel=1e-10)
    errors = []
    for n in (9, 17, 33, 65):
        vertices, faces = q.mesh_arrays(n, 3 * (n - 1) // 2)
        volume = signed_volume(vertices, faces)
        assert volume < exact  # an inscribed polyhedron
        errors.append(exact - volume)
    assert all(b < 0.3 * a for a, b in zip(errors, errors[1:]))  # ~ quarter per doubling
    assert errors[-1] / exact < 2e-3


def test_mesh_volume_approaches_the_box_for_small_e():
    ratios = []
    for e in (1.0, 0.5, 0.2, 0.1, 0.05):
        q = SuperQuadric(1.2, 30.0, 50.0, 70.0, e, e)
        box = 8 * q.a ** 3 * q.a1 * q.a2 * q.a3
        vertices, faces = q.mesh_arrays(65, 96)
        ratios.append(signed_volume(vertices, faces) / box)
    assert all(b > a for a, b in zip(ratios, ratios[1:]))
    assert ratios[0] == pytest.approx(np.pi / 6, rel=2e-3)
    assert 0.99 < ratios[-1] < 1.0


@pytest.mark.parametrize("q", [
    SuperQuadric(1.0, 1.0, 1.0, 1.0, 0.5, 1.0),
    SuperQuadric(1.0, 1.0, 1.0, 1.0, 0.3, 1.7),
    SuperQuadric(1.0, 1.0, 1.0, 1.0, 2.0, 2.0),
    SuperQuadric(1.0, 80.0, 80.0, 215.0, 0.5, 1.0, 0.2, 0.2),
    SuperQuadric(2.0, 20.0, 30.0, 40.0, 1.2, 0.6, -0.8, 0.5),
])
def test_mesh_volume_matches_the_analytic_volume(q):
    vertices, faces = q.mesh_arrays(129, 192)
    assert signed_volume(vertices, faces) == pytest.approx(analytic_volume(q), rel=1e-3)


def test_analytic_volume_reference_matches_the_beta_formula():
    # guards the reference used above against the textbook closed form
    from scipy.special import beta

    for e1, e2 in ((1.0, 1.0), (0.3, 1.7), (2.0, 2.0), (0.5, 0.2)):
        q = SuperQuadric(1.0, 1.0, 1.0, 1.0, e1, e2)
        closed = 2 * e1 * e2 * beta(e1 / 2 + 1, e1) * beta(e2 / 2, e2 / 2)
        assert analytic_volume(q) == pytest.approx(closed, rel=1e-9)
    assert analytic_volume(SuperQuadric(1.0, 1.0, 1.0, 1.0, 2.0, 2.0)) == pytest.approx(4 / 3)
