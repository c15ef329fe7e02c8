"""Tests of hiatrack.camera: projection against cv2.projectPoints, the
inverse of the lens model against cv2.undistortPoints, rays, look_at,
epipolar geometry against a brute-force construction and cv2, validation.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.camera import (
    Camera,
    epipolar_lines,
    fundamental_matrix,
    point_line_distance,
    ray_image,
)
from hiatrack.errors import HiatrackError
from hiatrack.geometry import rodrigues_to_matrix

SIZE = (640, 480)


# -- helpers ----------------------------------------------------------------
def random_K(rng, size=SIZE, f_low=900.0, f_high=1600.0):
    fx = rng.uniform(f_low, f_high)
    fy = fx * rng.uniform(0.95, 1.05)
    cx = size[0] / 2 + rng.uniform(-20, 20)
    cy = size[1] / 2 + rng.uniform(-20, 20)
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def random_dist(rng, n):
    """Moderate OpenCV distortion coefficients of length n (0, 4, 5, 8, 12)."""
    if n == 0:
        return np.zeros(0)
    d = np.zeros(12)
    d[0:2] = rng.uniform(-0.3, 0.3, 2)         # k1 k2
    d[2:4] = rng.uniform(-1e-3, 1e-3, 2)       # p1 p2
    d[4] = rng.uniform(-0.1, 0.1)              # k3
    d[5:8] = rng.uniform(-0.05, 0.05, 3)       # k4 k5 k6
    d[8:12] = rng.uniform(-1e-3, 1e-3, 4)      # s1..s4
    return d[:n].copy()


def random_camera(rng, n_dist=5, name="cam", size=SIZE):
    rvec = rng.normal(size=3)
    rvec *= rng.uniform(0, np.pi) / np.linalg.norm(rvec)
    t = rng.normal(scale=500.0, size=3)
    return Camera.from_rvec(name, random_K(rng, size), random_dist(rng, n_dist), rvec, t,
                            size=size)


def points_in_front(rng, cam, n, margin=0.0):
    """World points whose ideal projection falls inside the image (shrunk by
    ``margin`` px), 500..5000 mm in front of the camera."""
    w, h = cam.size
    u = rng.uniform(margin, w - 1 - margin, n)
    v = rng.uniform(margin, h - 1 - margin, n)
    z = rng.uniform(500.0, 5000.0, n)
    x_cam = np.stack([(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z], axis=1)
    return (x_cam - cam.t) @ cam.R  # R^T (x - t) as rows


def cv_project(cam, X):
    dist = cam.dist if cam.dist.size else None
    out, _ = cv2.projectPoints(np.asarray(X, np.float64).reshape(-1, 1, 3), cam.rvec, cam.t,
                               cam.K, dist)
    return out.reshape(-1, 2)


def cv_undistort_normalized(cam, px):
    src = np.asarray(px, np.float64).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    dist = cam.dist if cam.dist.size else None
    if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4
        out = cv2.undistortPointsIter(src, cam.K, dist, None, None, criteria)
    else:  # OpenCV 5: undistortPoints takes the criteria itself
        out = cv2.undistortPoints(src, cam.K, dist, criteria=criteria)
    return out.reshape(-1, 2)


def image_grid(cam, n=15):
    w, h = cam.size
    u, v = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, n))
    return np.stack([u.ravel(), v.ravel()], axis=1)


def ideal_pixels(cam, X):
    """Ideal (undistorted) pixels of world points from K [R | t]."""
    Xh = np.concatenate([X, np.ones((len(X), 1))], axis=1)
    x = Xh @ cam.projection_matrix.T
    return x[:, :2] / x[:, 2:]


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def two_cameras(rng, n_dist=5):
    """Two cameras looking at the origin from about 3 m, about 60 degrees apart;
    camera a's centre lies in front of camera b."""
    K1, K2 = random_K(rng), random_K(rng)
    a = Camera.look_at("A", K1, random_dist(rng, n_dist), [2000.0, -1000.0, 1000.0],
                       rng.normal(scale=50.0, size=3), size=SIZE)
    b = Camera.look_at("B", K2, random_dist(rng, n_dist), [0.0, -3000.0, 1200.0],
                       rng.normal(scale=50.0, size=3), size=SIZE)
    return a, b


def points_near_origin(rng, n, scale=300.0):
    return rng.uniform(-scale, scale, size=(n, 3))


# -- projection ---------------------------------------------------------------
@pytest.mark.parametrize("n_dist", [0, 4, 5, 8, 12])
def test_project_matches_opencv(n_dist):
    rng = np.random.default_rng(100 + n_dist)
    for _ in range(20):
        cam = random_camera(rng, n_dist)
        X = points_in_front(rng, cam, 200)
        ours = cam.project(X)
        assert ours.shape == (200, 2)
        assert ours.dtype == np.float64
        np.testing.assert_allclose(ours, cv_project(cam, X), rtol=0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    dist=st.lists(st.floats(-0.3, 0.3), min_size=2, max_size=2).flatmap(
        lambda k: st.tuples(
            st.just(k),
            st.lists(st.floats(-1e-3, 1e-3), min_size=2, max_size=2),
            st.lists(st.floats(-0.1, 0.1), min_size=1, max_size=1),
            st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3),
            st.lists(st.floats(-1e-3, 1e-3), min_size=4, max_size=4),
        )),
    n_dist=st.sampled_from([4, 5, 8, 12]),
    seed=st.integers(0, 2**32 - 1),
)
def test_project_matches_opencv_hypothesis(dist, n_dist, seed):
    k, p, k3, k456, s = dist
    coeffs = np.array([*k, *p, *k3, *k456, *s])[:n_dist]
    rng = np.random.default_rng(seed)
    base = random_camera(rng, 0)
    cam = dataclasses.replace(base, dist=coeffs)
    X = points_in_front(rng, cam, 50)
    np.testing.assert_allclose(cam.project(X), cv_project(cam, X), rtol=0, atol=1e-9)


def test_project_known_answer_and_shapes():
    K = np.array([[1000.0, 0, 320], [0, 900.0, 240], [0, 0, 1]])
    cam = Camera("c", K, [], np.eye(3), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(cam.project([0.0, 0.0, 1000.0]), [320.0, 240.0])
    np.testing.assert_allclose(cam.project([100.0, -50.0, 1000.0]), [420.0, 195.0])
    # translation moves the world before projecting
    moved = cam.with_pose(np.eye(3), [0.0, 0.0, 1000.0])
    np.testing.assert_allclose(moved.project([100.0, -50.0, 0.0]), [420.0, 195.0])
    X = np.random.default_rng(0).normal(size=(2, 3, 4, 3)) + [0, 0, 10]
    assert cam.project(X).shape == (2, 3, 4, 2)
    assert cam.project(X[0, 0, 0]).shape == (2,)
    np.testing.assert_allclose(cam.project(X).reshape(-1, 2), cam.project(X.reshape(-1, 3)))


def test_project_distortion_known_answer():
    # pure k1: x_d = x (1 + k1 r^2)
    K = np.array([[1000.0, 0, 320], [0, 1000.0, 240], [0, 0, 1]])
    cam = Camera("c", K, [0.1, 0, 0, 0], np.eye(3), np.zeros(3))
    x, y = 0.2, 0.1
    r2 = x * x + y * y
    np.testing.assert_allclose(cam.project([x, y, 1.0]),
                               [320 + 1000 * x * (1 + 0.1 * r2), 240 + 1000 * y * (1 + 0.1 * r2)],
                               atol=1e-12)


# -- the inverse of the lens model --------------------------------------------
@pytest.mark.parametrize("n_dist", [0, 4, 5, 8, 12])
def test_pixels_to_normalized_inverts_normalized_to_pixels(n_dist):
    rng = np.random.default_rng(200 + n_dist)
    for _ in range(20):
        cam = random_camera(rng, n_dist)
        px = np.concatenate([image_grid(cam), rng.uniform([0, 0], cam.size, size=(200, 2))])
        xy = cam.pixels_to_normalized(px)
        assert xy.shape == px.shape
        np.testing.assert_allclose(cam.normalized_to_pixels(xy), px, rtol=0, atol=1e-9)
        # and the other way round
        np.testing.assert_allclose(cam.pixels_to_normalized(cam.normalized_to_pixels(xy)), xy,
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("n_dist", [4, 5, 8, 12])
def test_pixels_to_normalized_matches_opencv_undistort(n_dist):
    rng = np.random.default_rng(300 + n_dist)
    for _ in range(20):
        cam = random_camera(rng, n_dist)
        px = np.concatenate([image_grid(cam), rng.uniform([0, 0], cam.size, size=(100, 2))])
        ours = cam.pixels_to_normalized(px)
        ref = cv_undistort_normalized(cam, px)
        # 1e-10 normalized is about 1e-7 px at these focal lengths
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-10)


def test_pixels_to_normalized_vectorized_and_undistort_pixels():
    rng = np.random.default_rng(5)
    cam = random_camera(rng, 8)
    px = rng.uniform([0, 0], cam.size, size=(3, 5, 2))
    xy = cam.pixels_to_normalized(px)
    assert xy.shape == (3, 5, 2)
    np.testing.assert_allclose(xy.reshape(-1, 2), cam.pixels_to_normalized(px.reshape(-1, 2)))
    ideal = cam.undistort_pixels(px)
    np.testing.assert_allclose(ideal, xy * [cam.fx, cam.fy] + [cam.cx, cam.cy], atol=1e-12)
    # ideal pixels are the projection of the same point without distortion
    X = points_in_front(rng, cam, 100)
    no_dist = dataclasses.replace(cam, dist=np.zeros(0))
    np.testing.assert_allclose(cam.undistort_pixels(cam.project(X)), no_dist.project(X),
                               atol=1e-8)


def test_pixels_to_normalized_many_points_in_chunks():
    # more points than one internal chunk, each handled like alone
    rng = np.random.default_rng(6)
    cam = random_camera(rng, 5)
    px = rng.uniform([0, 0], cam.size, size=(70_000, 2))
    xy = cam.pixels_to_normalized(px)
    np.testing.assert_allclose(cam.normalized_to_pixels(xy), px, atol=1e-9)
    np.testing.assert_allclose(xy[-5:], cam.pixels_to_normalized(px[-5:]), atol=1e-15)


# -- rays -----------------------------------------------------------------------
@pytest.mark.parametrize("n_dist", [0, 5, 12])
def test_rays_project_back_onto_their_pixels(n_dist):
    rng = np.random.default_rng(400 + n_dist)
    for _ in range(10):
        cam = random_camera(rng, n_dist)
        px = rng.uniform([0, 0], cam.size, size=(100, 2))
        origins, dirs = cam.rays(px)
        assert origins.shape == (100, 3) and dirs.shape == (100, 3)
        np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-14)
        np.testing.assert_allclose(origins, np.broadcast_to(cam.center, (100, 3)), atol=0)
        for s in (100.0, 1000.0, 10000.0):
            P = origins + s * dirs
            # in front of the camera, at depth along the ray
            assert np.all(cam.world_to_camera(P)[:, 2] > 0)
            np.testing.assert_allclose(cam.project(P), px, rtol=0, atol=1e-8)


def test_rays_vectorized_shape():
    cam = random_camera(np.random.default_rng(7), 4)
    origins, dirs = cam.rays(np.full((2, 3, 2), 100.0))
    assert origins.shape == (2, 3, 3) and dirs.shape == (2, 3, 3)


def test_center_is_minus_R_transpose_t():
    rng = np.random.default_rng(8)
    for _ in range(10):
        cam = random_camera(rng, 5)
        np.testing.assert_allclose(cam.center, -cam.R.T @ cam.t, atol=1e-12)
        np.testing.assert_allclose(cam.world_to_camera(cam.center), 0.0, atol=1e-10)
    cam = Camera("c", random_K(rng), [], np.eye(3), [10.0, -20.0, 30.0])
    np.testing.assert_array_equal(cam.center, [-10.0, 20.0, -30.0])


def test_projection_matrix_projects_like_the_ideal_camera():
    rng = np.random.default_rng(9)
    cam = random_camera(rng, 0)
    X = points_in_front(rng, cam, 50)
    np.testing.assert_allclose(ideal_pixels(cam, X), cam.project(X), atol=1e-9)
    assert cam.projection_matrix.shape == (3, 4)


# -- look_at --------------------------------------------------------------------
def test_look_at_puts_target_on_principal_point_and_y_down():
    rng = np.random.default_rng(10)
    for _ in range(30):
        K = random_K(rng)
        center = rng.uniform(-4000, 4000, 3)
        target = rng.uniform(-500, 500, 3)
        cam = Camera.look_at("c", K, random_dist(rng, 5), center, target)
        np.testing.assert_allclose(cam.center, center, atol=1e-9)
        np.testing.assert_allclose(cam.project(target), [cam.cx, cam.cy], atol=1e-9)
        assert cam.world_to_camera(target)[2] > 0
        # a point above the target (world +Z) is higher up in the image: smaller y
        above = cam.project(target + [0.0, 0.0, 100.0])
        assert above[1] < cam.cy - 1.0
        # camera x axis is horizontal (no roll) for a non-vertical view
        assert abs(cam.R[0, 2]) < 1e-12


def test_look_at_axes_known_answer():
    # looking along world +y with z up: image x is world +x, image y world -z
    K = random_K(np.random.default_rng(11))
    cam = Camera.look_at("c", K, [], [0.0, -3000.0, 0.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(cam.R, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-15)
    right = cam.project([100.0, 0.0, 0.0])
    assert right[0] > cam.cx + 1.0  # world +x appears to the right
    assert np.linalg.det(cam.R) == pytest.approx(1.0)


def test_look_at_along_up_is_an_error():
    K = random_K(np.random.default_rng(12))
    with pytest.raises(HiatrackError, match="parallel"):
        Camera.look_at("top", K, [], [0.0, 0.0, 3000.0], [0.0, 0.0, 0.0])


# -- epipolar geometry ---------------------------------------------------------
def brute_force_F(cam_from, cam_to):
    """F = [e']x P' P^+ (Hartley & Zisserman, eq. 9.1)."""
    P, P2 = cam_from.projection_matrix, cam_to.projection_matrix
    C = np.append(cam_from.center, 1.0)
    e2 = P2 @ C
    return skew(e2) @ P2 @ np.linalg.pinv(P)


def same_up_to_scale(A, B, atol):
    A = A / np.linalg.norm(A)
    B = B / np.linalg.norm(B)
    return min(np.max(np.abs(A - B)), np.max(np.abs(A + B))) < atol


def test_fundamental_matrix_epipolar_constraint():
    rng = np.random.default_rng(20)
    for _ in range(10):
        a, b = two_cameras(rng)
        F = fundamental_matrix(a, b)
        assert F.shape == (3, 3)
        np.testing.assert_allclose(np.linalg.norm(F), 1.0)
        X = points_near_origin(rng, 100)
        x1 = np.concatenate([ideal_pixels(a, X), np.ones((100, 1))], axis=1)
        x2 = np.concatenate([ideal_pixels(b, X), np.ones((100, 1))], axis=1)
        lines = x1 @ F.T
        dist_px = np.abs(np.sum(lines * x2, axis=1)) / np.linalg.norm(lines[:, :2], axis=1)
        assert np.max(dist_px) < 1e-9
        # rank 2, and the epipole (image of the other centre) is its null vector
        assert np.linalg.svd(F, compute_uv=False)[2] < 1e-12
        e1 = a.projection_matrix @ np.append(b.center, 1.0)
        assert np.linalg.norm(F @ e1) / np.linalg.norm(e1) < 1e-12


def test_fundamental_matrix_matches_brute_force_and_opencv():
    rng = np.random.default_rng(21)
    for _ in range(5):
        a, b = two_cameras(rng)
        F = fundamental_matrix(a, b)
        assert same_up_to_scale(F, brute_force_F(a, b), 1e-10)
        # the reverse direction is the transpose
        assert same_up_to_scale(fundamental_matrix(b, a), F.T, 1e-10)
        X = points_near_origin(rng, 50)
        F_cv, _ = cv2.findFundamentalMat(ideal_pixels(a, X), ideal_pixels(b, X), cv2.FM_8POINT)
        assert same_up_to_scale(F, F_cv, 1e-6)


def test_fundamental_matrix_is_not_symmetric_in_the_cameras():
    # a test that would catch swapped arguments
    a, b = two_cameras(np.random.default_rng(22))
    assert not same_up_to_scale(fundamental_matrix(a, b), fundamental_matrix(b, a), 1e-3)


def test_epipolar_lines_pass_through_the_true_match_with_distortion():
    rng = np.random.default_rng(23)
    for n_dist in (0, 5, 8, 12):
        a, b = two_cameras(rng, n_dist)
        X = points_near_origin(rng, 100)
        pa, pb = a.project(X), b.project(X)
        lines = epipolar_lines(pa, a, b)
        assert lines.shape == (100, 3)
        np.testing.assert_allclose(np.hypot(lines[:, 0], lines[:, 1]), 1.0, atol=1e-14)
        d = point_line_distance(pb, lines, b)
        assert d.shape == (100,)
        assert np.max(d) < 1e-7
        if n_dist:
            # without undistorting, the observed pixels would be off the line
            ignore = np.abs(np.sum(lines[:, :2] * pb, axis=1) + lines[:, 2])
            assert np.max(ignore) > 1e-3


def test_point_line_distance_of_a_displaced_point():
    rng = np.random.default_rng(24)
    a, b = two_cameras(rng, 5)
    X = points_near_origin(rng, 60)
    lines = epipolar_lines(a.project(X), a, b)
    ideal_b = ideal_pixels(b, X)
    offset = rng.uniform(-20.0, 20.0, 60)
    along = rng.uniform(-30.0, 30.0, 60)
    normal, tangent = lines[:, :2], np.stack([-lines[:, 1], lines[:, 0]], axis=1)
    moved_ideal = ideal_b + offset[:, None] * normal + along[:, None] * tangent
    # the observed pixel of that ideal pixel: distort it
    moved_observed = b.normalized_to_pixels((moved_ideal - [b.cx, b.cy]) / [b.fx, b.fy])
    d = point_line_distance(moved_observed, lines, b)
    np.testing.assert_allclose(d, np.abs(offset), rtol=0, atol=1e-7)
    # signed: lines @ (x, y, 1) of the ideal pixel is the offset itself
    signed = np.sum(lines[:, :2] * moved_ideal, axis=1) + lines[:, 2]
    np.testing.assert_allclose(signed, offset, atol=1e-7)


def _lens_range(b):
    """Undistorted radius up to which ray_image keeps points (1.5 x the image
    corners')."""
    w, h = b.size
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    return 1.5 * np.max(np.linalg.norm(b.pixels_to_normalized(corners), axis=1))


def test_ray_image_lies_on_the_epipolar_line_and_ends_at_the_vanishing_point():
    rng = np.random.default_rng(25)
    for n_dist in (0, 5, 12):
        a, b = two_cameras(rng, n_dist)
        X = points_near_origin(rng, 5)
        for Xi in X:
            p = a.project(Xi)
            curve = ray_image(p, a, b, near_mm=1000.0, samples=400)
            assert curve.ndim == 2 and curve.shape[1] == 2
            # the samples: homogeneous points along the half-line, in b's frame
            direction = (Xi - a.center) / np.linalg.norm(Xi - a.center)
            wgt = np.linspace(1.0 / 1000.0, 0.0, 400)
            x_cam = (a.center[None] * wgt[:, None] + direction) @ b.R.T + b.t * wgt[:, None]
            assert np.all(x_cam[:, 2] > 0)  # a's centre is in front of b: nothing behind
            xy = x_cam[:, :2] / x_cam[:, 2:]
            in_range = np.linalg.norm(xy, axis=1) <= _lens_range(b)
            # exactly the samples within the lens model's range are kept, in order
            assert len(curve) == np.count_nonzero(in_range)
            np.testing.assert_allclose(curve, b.normalized_to_pixels(xy[in_range]), atol=1e-9)
            # every point whose ideal pixel is inside b's image undistorts onto
            # the epipolar line
            ideal = xy * [b.fx, b.fy] + [b.cx, b.cy]
            w, h = b.size
            keep = ((ideal[:, 0] >= 0) & (ideal[:, 0] <= w - 1)
                    & (ideal[:, 1] >= 0) & (ideal[:, 1] <= h - 1))
            assert np.count_nonzero(keep) > 10 and np.all(in_range[keep])
            inside = b.normalized_to_pixels(xy[keep])
            np.testing.assert_allclose(b.undistort_pixels(inside), ideal[keep], atol=1e-7)
            line = epipolar_lines(p[None], a, b)
            d = point_line_distance(inside, np.repeat(line, len(inside), axis=0), b)
            assert np.max(d) < 1e-6
            # the far end is the vanishing point, when it is in range
            if in_range[-1]:
                vanishing = b.camera_to_pixels(b.R @ direction)
                np.testing.assert_allclose(curve[-1], vanishing, atol=1e-6)
                gaps = [np.linalg.norm(curve[-1] - b.project(a.center + s * direction))
                        for s in (1e6, 1e8, 1e10)]
                assert np.all(np.array(gaps[1:]) < np.array(gaps[:-1]) / 50)  # as 1 / s
                assert gaps[-1] < 1.0
            # the image of Xi itself is on the curve (dense sampling)
            seg = np.diff(curve, axis=0)
            rel = b.project(Xi) - curve[:-1]
            s = np.clip(np.sum(rel * seg, 1) / np.maximum(np.sum(seg * seg, 1), 1e-300), 0, 1)
            gap = np.min(np.linalg.norm(rel - s[:, None] * seg, axis=1))
            assert gap < 0.05



def test_ray_image_ends_at_the_vanishing_point_when_in_view():
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    dist = [-0.1, 0.02, 0.0, 0.0, 0.0]
    a = Camera.look_at("A", K, dist, [0.0, -3000.0, 1000.0], [0.0, 0.0, 1000.0])
    b = Camera.look_at("B", K, dist, [400.0, -3000.0, 1000.0], [400.0, 0.0, 1000.0])
    p = np.array([300.0, 250.0])
    curve = ray_image(p, a, b, near_mm=500.0, samples=400)
    _, direction = a.rays(p[None])
    np.testing.assert_allclose(curve[-1], b.camera_to_pixels(b.R @ direction[0]), atol=1e-9)
    # parallel cameras: the vanishing point is the same pixel in both views
    np.testing.assert_allclose(curve[-1], p, atol=1e-6)


def test_ray_image_leaves_out_the_folded_part_of_the_lens_model():
    """Far outside the image a strong k1 < 0 folds back; ray_image must not
    draw that part into the image."""
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    a = Camera.look_at("A", K, [], [0.0, -3000.0, 0.0], [0.0, 0.0, 0.0])
    b = Camera.look_at("B", K, [-0.4, 0.0, 0.0, 0.0, 0.0], [2500.0, -2500.0, 0.0],
                       [0.0, 0.0, 0.0])
    # a ray of A that crosses far outside B's view
    curve = ray_image(np.array([20.0, 240.0]), a, b, near_mm=100.0, samples=2000)
    xy = b.pixels_to_normalized(curve)
    assert np.all(np.linalg.norm(xy, axis=1) <= _lens_range(b) + 1e-9)
    # radially monotonic: the drawn points keep the order of the lens model
    r_img = np.linalg.norm(curve - [b.cx, b.cy], axis=1)
    r_ideal = np.linalg.norm(xy, axis=1)
    order = np.argsort(r_ideal)
    assert np.all(np.diff(r_img[order]) >= -1e-6)


def test_ray_image_drops_the_part_behind_the_other_camera():
    K = np.array([[1000.0, 0, 320], [0, 1000.0, 240], [0, 0, 1]])
    a = Camera.look_at("A", K, [], [0.0, -3000.0, 0.0], [0.0, 0.0, 0.0])
    b = Camera.look_at("B", K, [], [0.0, 3000.0, 0.0], [0.0, 0.0, 0.0])
    # a's optical axis runs towards b and past it: depth in b = 6000 w - 1 for
    # the homogeneous samples w = linspace(1/50, 0, 400); w > 1/6000 for 396
    curve = ray_image(np.array([320.0, 240.0]), a, b, near_mm=50.0, samples=400)
    assert len(curve) == 396
    np.testing.assert_allclose(curve, np.broadcast_to([320.0, 240.0], curve.shape), atol=1e-6)


# -- validation ----------------------------------------------------------------
def good_args(**change):
    args = dict(name="cam", K=np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]]),
                dist=np.zeros(5), R=np.eye(3), t=np.zeros(3), size=(640, 480))
    args.update(change)
    return args


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(K=np.eye(3)[:2]), "matrix"),
        (dict(K=np.zeros(9)), "matrix"),
        (dict(K=[[800.0, 1.0, 320], [0, 800.0, 240], [0, 0, 1]]), "skew"),
        (dict(K=[[800.0, 0, 320], [0, 800.0, 240], [0, 0, 2]]), "matrix"),
        (dict(K=[[800.0, 0, 320], [0, 800.0, 240], [0.1, 0, 1]]), "matrix"),
        (dict(K=[[-800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]]), "focal"),
        (dict(K=[[800.0, 0, 320], [0, 0.0, 240], [0, 0, 1]]), "focal"),
        (dict(K=[[np.nan, 0, 320], [0, 800.0, 240], [0, 0, 1]]), "matrix"),
        (dict(R=2 * np.eye(3)), "rotation"),
        (dict(R=np.diag([1.0, 1.0, -1.0])), "rotation"),
        (dict(R=np.eye(3)[:2]), "rotation"),
        (dict(R=[[1.0, 0.01, 0], [0, 1, 0], [0, 0, 1]]), "rotation"),
        (dict(dist=np.zeros(14)), "14"),
        (dict(dist=np.zeros(3)), "3"),
        (dict(dist=[0.1, np.inf, 0, 0]), "distortions"),
        (dict(t=np.zeros(2)), "translation"),
        (dict(t=[0.0, np.nan, 0.0]), "translation"),
        (dict(size=(0, 480)), "size"),
        (dict(size=(640, -1)), "size"),
        (dict(size=(640,)), "size"),
        (dict(size=(640, 480, 3)), "size"),
    ],
)
def test_invalid_cameras_are_rejected(change, message):
    with pytest.raises(HiatrackError, match=message) as info:
        Camera(**good_args(**change))
    assert "'cam'" in str(info.value)


def test_valid_camera_defaults_and_accepted_distortion_lengths():
    for n in (0, 4, 5, 8, 12):
        cam = Camera(**good_args(dist=np.zeros(n)))
        assert cam.dist.shape == (n,)
    cam = Camera(**good_args(dist=np.zeros((1, 5))))  # OpenCV's (1, 5) is accepted
    assert cam.dist.shape == (5,)
    assert cam.size == (640, 480)
    assert isinstance(cam.size[0], int)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (800.0, 800.0, 320.0, 240.0)


def test_arrays_are_read_only_and_not_shared_with_the_caller():
    K = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    t = np.array([1.0, 2.0, 3.0])
    cam = Camera(**good_args(K=K, t=t))
    for arr in (cam.K, cam.dist, cam.R, cam.t):
        with pytest.raises(ValueError):
            arr[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        cam.K = np.eye(3)
    K[0, 0] = 1.0
    t[0] = 99.0
    assert cam.K[0, 0] == 800.0 and cam.t[0] == 1.0


def test_from_rvec_remembers_rvec_bit_for_bit():
    rng = np.random.default_rng(30)
    for _ in range(50):
        rvec = rng.normal(size=3) * rng.choice([1e-9, 1e-3, 1.0])
        cam = Camera.from_rvec("c", random_K(rng), [], rvec, [0.0, 0, 0])
        assert cam.rvec.tobytes() == rvec.tobytes()
        np.testing.assert_array_equal(cam.R, rodrigues_to_matrix(rvec))
    # the vector handed out is a copy: changing it changes nothing
    r = cam.rvec
    r[0] += 1.0
    assert cam.rvec.tobytes() == rvec.tobytes()
    # an (3, 1) OpenCV-shaped vector is accepted too
    cam = Camera.from_rvec("c", random_K(rng), [], rvec.reshape(3, 1), [0.0, 0, 0])
    assert cam.rvec.shape == (3,)


def test_rvec_of_a_matrix_camera_and_with_pose():
    rng = np.random.default_rng(31)
    rvec = np.array([0.3, -0.2, 1.1])
    cam = Camera("c", random_K(rng), [], rodrigues_to_matrix(rvec), np.zeros(3))
    np.testing.assert_allclose(cam.rvec, rvec, atol=1e-14)
    R2 = rodrigues_to_matrix(np.array([0.0, 0.5, 0.0]))
    moved = cam.with_pose(R2, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(moved.R, R2)
    np.testing.assert_array_equal(moved.t, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(moved.rvec, [0.0, 0.5, 0.0], atol=1e-15)
    np.testing.assert_array_equal(moved.K, cam.K)
    with pytest.raises(HiatrackError):
        cam.with_pose(2 * np.eye(3), np.zeros(3))
