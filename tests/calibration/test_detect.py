"""Board detection on exactly rendered boards: corner accuracy against the
true projections, canonical corner order, partial ChArUco views."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.calibration.board import Board
from hiatrack.calibration.detect import MIN_CORNERS, detect_board, is_well_spread, to_gray
from hiatrack.camera import Camera
from hiatrack.geometry import rodrigues_to_matrix
from hiatrack.synth.board_render import board_pattern, render_board, sample_rays

CHECKER = Board("checkerboard", 9, 6, 40.0)
CHARUCO = Board("charuco", 7, 5, 50.0, 37.0, "DICT_4X4_50")
K = np.array([[800.0, 0, 318.0], [0, 800.0, 242.0], [0, 0, 1]])
DIST = np.array([-0.1, 0.05, 2e-4, -1e-4, 0.0])


@pytest.fixture(scope="module")
def camera_and_rays():
    cam = Camera("C", K, DIST, np.eye(3), np.zeros(3))
    return cam, sample_rays(cam, 3)


def _render(cam, rays, board, rvec, center_cam, *, noise=1.0, seed=0):
    """Image of ``board`` with its pattern centre at ``center_cam`` (mm,
    camera frame), turned by ``rvec`` from facing the camera."""
    import cv2

    pat = board_pattern(board)
    R = rodrigues_to_matrix(np.asarray(rvec, dtype=float))  # identity: printed side to us
    ox, oy = board.pattern_origin_mm
    w, h = board.pattern_size_mm
    t = np.asarray(center_cam, dtype=float) - R @ np.array([ox + w / 2, oy + h / 2, 0.0])
    img = render_board(cam, rays, pat, R, t, np.full((480, 640), 110.0), ss=3)
    img = cv2.GaussianBlur(img, (0, 0), 0.6) + np.random.default_rng(seed).normal(0, noise,
                                                                                   img.shape)
    truth = cam.project(board.object_points @ R.T + t)
    return np.clip(np.round(img), 0, 255).astype(np.uint8), truth


@pytest.mark.parametrize("roll", [0.0, 0.5, np.pi / 2, 2.5, np.pi, -np.pi / 2])
def test_checkerboard_corners_and_order(camera_and_rays, roll):
    """Whatever the board's turn in the image, corner id k is the same
    physical corner (the order is canonical) and lies within a fraction of a
    pixel of its true projection."""
    cam, rays = camera_and_rays
    img, truth = _render(cam, rays, CHECKER, [0.3, -0.2, roll], [10.0, -5.0, 900.0])
    det = detect_board(img, CHECKER)
    assert det is not None
    np.testing.assert_array_equal(det.ids, np.arange(CHECKER.n_corners))
    err = np.linalg.norm(det.corners_px - truth, axis=1)
    assert np.sqrt(np.mean(err ** 2)) < 0.12
    assert err.max() < 0.4


def test_charuco_full_view(camera_and_rays):
    cam, rays = camera_and_rays
    img, truth = _render(cam, rays, CHARUCO, [0.2, 0.3, 0.4], [0.0, 0.0, 800.0])
    det = detect_board(img, CHARUCO)
    assert det is not None
    assert len(det) == CHARUCO.n_corners
    err = np.linalg.norm(det.corners_px - truth[det.ids], axis=1)
    assert err.max() < 0.4


def test_charuco_partial_view_is_kept(camera_and_rays):
    """Board half out of the image: the visible corners are found with the
    right ids."""
    cam, rays = camera_and_rays
    img, truth = _render(cam, rays, CHARUCO, [0.1, -0.2, 0.1], [230.0, 20.0, 700.0])
    inside = np.all((truth > 5) & (truth < [635, 475]), axis=1)
    assert 0 < inside.sum() < CHARUCO.n_corners  # the scene really is partial
    det = detect_board(img, CHARUCO)
    assert det is not None
    assert MIN_CORNERS <= len(det) < CHARUCO.n_corners
    assert set(det.ids) <= set(np.flatnonzero(inside))
    err = np.linalg.norm(det.corners_px - truth[det.ids], axis=1)
    assert err.max() < 0.5


def test_no_board_gives_none(camera_and_rays):
    img = np.random.default_rng(0).integers(90, 130, (480, 640)).astype(np.uint8)
    assert detect_board(img, CHECKER) is None
    assert detect_board(img, CHARUCO) is None


def test_to_gray_accepts_common_layouts():
    g = np.arange(12, dtype=np.uint8).reshape(3, 4)
    np.testing.assert_array_equal(to_gray(g), g)
    bgr = np.repeat(g[..., None], 3, axis=2)
    np.testing.assert_array_equal(to_gray(bgr), g)
    bgra = np.concatenate([bgr, np.full_like(g, 255)[..., None]], axis=2)
    np.testing.assert_array_equal(to_gray(bgra), g)
    np.testing.assert_array_equal(to_gray(g.astype(np.uint16) << 8), g)


def test_is_well_spread():
    line = np.stack([np.arange(10.0), 2 * np.arange(10.0), np.zeros(10)], axis=1)
    assert not is_well_spread(line)
    assert is_well_spread(CHECKER.object_points)
    assert not is_well_spread(CHECKER.object_points[:3])


def test_consistent_corners_flags_only_the_slipped_corner():
    """A perspective grid with lens distortion passes; a corner moved 3 px
    along an edge (a refinement that slid) is the only one dropped."""
    from hiatrack.calibration.detect import consistent_corners

    cam = Camera("C", K, DIST, rodrigues_to_matrix([0.5, -0.4, 0.3]), [-150.0, -100.0, 700.0])
    grid = cam.project(CHECKER.object_points).reshape(CHECKER.rows, CHECKER.columns, 2)
    grid = grid + np.random.default_rng(0).normal(0, 0.05, grid.shape)
    assert consistent_corners(grid).all()
    bad = grid.copy()
    bad[2, 4] += [3.0, 0.0]
    bad[5, 0] += [0.0, -2.5]  # an edge corner too
    good = consistent_corners(bad)
    expected = np.ones_like(good)
    expected[2, 4] = expected[5, 0] = False
    np.testing.assert_array_equal(good, expected)
