"""Exact rendering of a calibration board into a distorted camera.

Every pixel is supersampled (``ss × ss`` samples on a regular grid inside
it); each sample's ray is intersected with the board plane and the board's
printed pattern is evaluated *analytically* at the hit point (squares and
ArUco bits, no texture resampling), so corner positions are exact up to
the box filter of the supersampling. Lens distortion is handled by
precomputing every sample's undistorted normalized ray once per camera
(:func:`sample_rays`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.calibration.board import Board
from hiatrack.camera import Camera

_CHUNK = 1 << 16


@dataclass(frozen=True, eq=False)
class BoardPattern:
    """The printed pattern of a board, ready for analytic lookup.

    Attributes
    ----------
    board : Board
    extent_mm : (4,) float
        ``x0, y0, x1, y1`` of the board's physical outline (pattern plus a
        white margin) in the board frame, mm.
    square_color : (rows_sq, cols_sq) int
        0 black square, 1 white square, 2 + m white square holding marker m.
    marker_c0, marker_ex, marker_ey : (M, 2) float
        Marker m's top-left corner and its edge vectors (towards the marker
        image's +x and +y), mm, board frame.
    marker_bits : (M, S, S) uint8
        1 for white cells, with the black border (S = marker size + 2).
    """

    board: Board
    extent_mm: np.ndarray
    square_color: np.ndarray
    marker_c0: np.ndarray
    marker_ex: np.ndarray
    marker_ey: np.ndarray
    marker_bits: np.ndarray


def board_pattern(board: Board, margin_squares: float = 1.0) -> BoardPattern:
    """Build the :class:`BoardPattern` of ``board``, with a white margin of
    ``margin_squares`` squares around the squared area."""
    sq = board.square_length
    ox, oy = board.pattern_origin_mm
    w, h = board.pattern_size_mm
    m = margin_squares * sq
    extent = np.array([ox - m, oy - m, ox + w + m, oy + h + m])
    n_cols_sq = int(round(w / sq))
    n_rows_sq = int(round(h / sq))
    empty2 = np.zeros((0, 2))
    if board.type == "checkerboard":
        a, b = np.meshgrid(np.arange(n_cols_sq), np.arange(n_rows_sq))
        colors = ((a + b) % 2).astype(np.int64)  # square (0, 0) black
        return BoardPattern(board, extent, colors, empty2, empty2, empty2,
                            np.zeros((0, 1, 1), np.uint8))
    cv_board = board.opencv_charuco_board()
    obj = np.array(cv_board.getObjPoints(), dtype=np.float64)[:, :, :2]  # (M, 4, 2)
    ids = np.asarray(cv_board.getIds()).ravel()
    colors = np.zeros((n_rows_sq, n_cols_sq), np.int64)
    centers = obj.mean(axis=1)
    sq_idx = np.floor((centers - [ox, oy]) / sq).astype(int)
    for m_idx, (ai, bi) in enumerate(sq_idx):
        colors[bi, ai] = 2 + m_idx
    dictionary = cv_board.getDictionary()
    S = dictionary.markerSize + 2
    bits = np.stack([(dictionary.generateImageMarker(int(i), S) > 127).astype(np.uint8)
                     for i in ids])
    return BoardPattern(board, extent, colors, obj[:, 0], obj[:, 1] - obj[:, 0],
                        obj[:, 3] - obj[:, 0], bits)


def pattern_value(pattern: BoardPattern, xy_board: np.ndarray) -> np.ndarray:
    """Reflectance of the printed side at board points.

    Parameters
    ----------
    xy_board : (N, 2) float, mm, board frame

    Returns
    -------
    value : (N,) float64
        1 white, 0 black, NaN outside the board's outline.
    """
    sq = pattern.board.square_length
    ox, oy = pattern.board.pattern_origin_mm
    x, y = xy_board[:, 0], xy_board[:, 1]
    x0, y0, x1, y1 = pattern.extent_mm
    inside = (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
    out = np.full(len(x), np.nan)
    a = np.floor((x - ox) / sq).astype(np.int64)
    b = np.floor((y - oy) / sq).astype(np.int64)
    rows, cols = pattern.square_color.shape
    in_pattern = inside & (a >= 0) & (a < cols) & (b >= 0) & (b < rows)
    out[inside] = 1.0  # margin
    code = pattern.square_color[b[in_pattern], a[in_pattern]]
    vals = np.where(code == 0, 0.0, 1.0)
    has_marker = code >= 2
    if np.any(has_marker):
        idx_pattern = np.flatnonzero(in_pattern)[has_marker]
        m = code[has_marker] - 2
        rel = xy_board[idx_pattern] - pattern.marker_c0[m]
        ex, ey = pattern.marker_ex[m], pattern.marker_ey[m]
        u = np.sum(rel * ex, axis=1) / np.sum(ex * ex, axis=1)
        v = np.sum(rel * ey, axis=1) / np.sum(ey * ey, axis=1)
        in_marker = (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
        S = pattern.marker_bits.shape[1]
        cu = np.clip((u * S).astype(np.int64), 0, S - 1)
        cv = np.clip((v * S).astype(np.int64), 0, S - 1)
        bit = pattern.marker_bits[m, cv, cu].astype(np.float64)
        sub = vals[has_marker]
        sub[in_marker] = bit[in_marker]
        vals[has_marker] = sub
    out[in_pattern] = vals
    return out


def sample_rays(camera: Camera, ss: int) -> np.ndarray:
    """Undistorted normalized rays of ``ss × ss`` samples per pixel.

    Returns
    -------
    xy : (H * ss, W * ss, 2) float64
        Sample ``(r, c)`` lies at pixel ``((c + 0.5) / ss - 0.5, (r + 0.5) / ss
        - 0.5)`` (pixel centres at integers).

    Notes
    -----
    Uses OpenCV's iterative undistortion run to 1e-10 px (millions of points
    at C speed); :meth:`Camera.pixels_to_normalized` agrees to ~1e-10 px.
    """
    import cv2

    w, h = camera.size
    u = (np.arange(w * ss) + 0.5) / ss - 0.5
    v = (np.arange(h * ss) + 0.5) / ss - 0.5
    grid = np.stack(np.meshgrid(u, v), axis=-1).reshape(-1, 1, 2)
    if camera.dist.size == 0 or not np.any(camera.dist):
        return camera.pixels_to_normalized(grid.reshape(h * ss, w * ss, 2))
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4
        xy = cv2.undistortPointsIter(grid, camera.K, camera.dist, None, None, criteria)
    else:  # OpenCV 5: undistortPoints takes the criteria
        xy = cv2.undistortPoints(grid, camera.K, camera.dist, criteria=criteria)
    return xy.reshape(h * ss, w * ss, 2)


def board_bbox(camera: Camera, pattern: BoardPattern, R_board_to_cam, t_board_to_cam,
               pad_px: int = 3):
    """Pixel box ``(x0, y0, x1, y1)`` (end-exclusive) holding the board's image,
    or None when the board is wholly outside the image; the whole image when
    the board crosses the camera's plane."""
    x0, y0, x1, y1 = pattern.extent_mm
    s = np.linspace(0.0, 1.0, 64)
    edges = np.concatenate([
        np.stack([x0 + (x1 - x0) * s, np.full_like(s, y0)], 1),
        np.stack([np.full_like(s, x1), y0 + (y1 - y0) * s], 1),
        np.stack([x0 + (x1 - x0) * s, np.full_like(s, y1)], 1),
        np.stack([np.full_like(s, x0), y0 + (y1 - y0) * s], 1),
    ])
    pts = np.concatenate([edges, np.zeros((len(edges), 1))], 1) @ np.asarray(R_board_to_cam).T
    pts += t_board_to_cam
    w, h = camera.size
    if np.any(pts[:, 2] <= 1.0):
        return (0, 0, w, h)
    uv = camera.camera_to_pixels(pts)
    bx0 = int(np.floor(uv[:, 0].min())) - pad_px
    by0 = int(np.floor(uv[:, 1].min())) - pad_px
    bx1 = int(np.ceil(uv[:, 0].max())) + pad_px + 1
    by1 = int(np.ceil(uv[:, 1].max())) + pad_px + 1
    bx0, by0, bx1, by1 = max(bx0, 0), max(by0, 0), min(bx1, w), min(by1, h)
    if bx1 <= bx0 or by1 <= by0:
        return None
    return bx0, by0, bx1, by1


def render_board(
    camera: Camera,
    rays_xy: np.ndarray,
    pattern: BoardPattern,
    R_board_to_cam: np.ndarray,
    t_board_to_cam: np.ndarray,
    background: np.ndarray,
    *,
    ss: int,
    black: float = 25.0,
    white: float = 225.0,
    back: float = 150.0,
) -> np.ndarray:
    """Render one board pose into one camera, noise-free.

    Parameters
    ----------
    camera : Camera
    rays_xy : (H * ss, W * ss, 2) float
        From :func:`sample_rays` for this camera.
    pattern : BoardPattern
    R_board_to_cam : (3, 3), t_board_to_cam : (3,) mm
    background : (H, W) float
        Grey levels where the board is not.
    ss : int
        Supersampling factor of ``rays_xy``.
    black, white, back : float
        Grey levels of the printed black and white and of the board's back,
        before the shading by the angle of view.

    Returns
    -------
    image : (H, W) float64, grey levels
    """
    image = np.array(background, dtype=np.float64)
    R = np.asarray(R_board_to_cam, dtype=np.float64)
    t = np.asarray(t_board_to_cam, dtype=np.float64)
    box = board_bbox(camera, pattern, R, t)
    if box is None:
        return image
    bx0, by0, bx1, by1 = box
    rays = rays_xy[by0 * ss:by1 * ss, bx0 * ss:bx1 * ss].reshape(-1, 2)
    n = R[:, 2]  # board z axis in the camera frame
    tn = t @ n
    front = tn > 0  # camera on the board's -z side sees the printed side
    shade = 0.6 + 0.4 * abs(tn) / np.linalg.norm(t)
    bg = image[by0:by1, bx0:bx1]
    samples = np.repeat(np.repeat(bg, ss, axis=0), ss, axis=1).reshape(-1)
    # Chunks of samples keep the temporaries in cache.
    for c0 in range(0, len(rays), _CHUNK):
        d = rays[c0:c0 + _CHUNK]
        denom = d @ n[:2] + n[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = tn / denom
        hit = np.flatnonzero(np.isfinite(depth) & (depth > 0))
        if not len(hit):
            continue
        dh, sh = d[hit], depth[hit]
        # Board coordinates R^T (p - t) of the hit point p = depth * (x, y, 1).
        px, py, pz = dh[:, 0] * sh - t[0], dh[:, 1] * sh - t[1], sh - t[2]
        xy_board = np.stack([px * R[0, 0] + py * R[1, 0] + pz * R[2, 0],
                             px * R[0, 1] + py * R[1, 1] + pz * R[2, 1]], axis=1)
        value = pattern_value(pattern, xy_board)
        on_board = np.isfinite(value)
        idx = c0 + hit[on_board]
        if front:
            samples[idx] = shade * (black + (white - black) * value[on_board])
        else:
            samples[idx] = shade * back
    hh, ww = by1 - by0, bx1 - bx0
    image[by0:by1, bx0:bx1] = samples.reshape(hh, ss, ww, ss).mean(axis=(1, 3))
    return image
