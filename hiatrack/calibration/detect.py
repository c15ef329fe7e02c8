"""Board corner detection in one image.

Checkerboards: ``cv2.findChessboardCorners`` then ``cv2.cornerSubPix`` with
a window sized to the squares in the image; the corner order is made
canonical by the colour of the first square (see :mod:`.board`), and
corners their neighbours do not predict (a refinement that slid along an
edge) are dropped, so a checkerboard view may be partial too.
ChArUco boards: ``cv2.aruco.CharucoDetector``; partial views (some markers
hidden or outside the image) are kept when they hold enough corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.calibration.board import Board

#: Fewest corners a view needs to enter the calibration (a homography needs
#: four; six leave some redundancy against a bad corner).
MIN_CORNERS = 6


@dataclass(frozen=True, eq=False)
class BoardDetection:
    """Corners of one board found in one image.

    Attributes
    ----------
    ids : (n,) int64
        Corner ids (indices into ``Board.object_points``), increasing.
    corners_px : (n, 2) float64
        Sub-pixel corner positions, pixels (x, y).
    """

    ids: np.ndarray
    corners_px: np.ndarray

    def __post_init__(self):
        ids = np.asarray(self.ids, dtype=np.int64).ravel()
        px = np.asarray(self.corners_px, dtype=np.float64).reshape(-1, 2)
        if len(ids) != len(px):
            raise ValueError("ids and corners_px differ in length")
        order = np.argsort(ids, kind="stable")
        ids, px = ids[order], px[order]
        ids.setflags(write=False)
        px.setflags(write=False)
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "corners_px", px)

    def __len__(self) -> int:
        return len(self.ids)

    def subset(self, ids: np.ndarray) -> np.ndarray:
        """(len(ids), 2) corner positions of the given ids (all present)."""
        idx = np.searchsorted(self.ids, ids)
        return self.corners_px[idx]


def to_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 grey image from a grey, BGR or BGRA image of uint8 or
    uint16."""
    import cv2

    img = np.asarray(image)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    elif img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        img = cv2.cvtColor(img, code) if img.shape[2] in (3, 4) else img[..., 0]
    return np.ascontiguousarray(img)


def detect_board(image: np.ndarray, board: Board, *, min_corners: int = MIN_CORNERS):
    """Find the board's corners in one image.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8
        Grey or BGR image.
    board : Board
    min_corners : int
        Partial ChArUco views with fewer corners (or with all corners on one
        line) are dropped.

    Returns
    -------
    BoardDetection or None
        None when the board is not found (not an error: most frames of a
        multi-camera capture miss it in some camera).
    """
    gray = to_gray(image)
    if board.type == "checkerboard":
        return _detect_checkerboard(gray, board)
    return _detect_charuco(gray, board, min_corners)


def _detect_checkerboard(gray: np.ndarray, board: Board):
    import cv2

    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    found, corners = cv2.findChessboardCorners(gray, (board.columns, board.rows), flags=flags)
    if not found or corners is None:
        return None
    corners = corners.reshape(-1, 2).astype(np.float32)
    grid = corners.reshape(board.rows, board.columns, 2)
    spacing = min(
        np.linalg.norm(np.diff(grid, axis=1), axis=2).min(),
        np.linalg.norm(np.diff(grid, axis=0), axis=2).min(),
    )
    # Half-window well inside one square, so that no other corner falls in it.
    half = int(np.clip(np.floor(0.4 * spacing), 2, 11))
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    refined = cv2.cornerSubPix(gray, corners.reshape(-1, 1, 2), (half, half), (-1, -1), criteria)
    refined = refined.reshape(-1, 2).astype(np.float64)
    if _first_square_is_white(gray, refined.reshape(board.rows, board.columns, 2)):
        refined = refined[::-1].copy()
    good = consistent_corners(refined.reshape(board.rows, board.columns, 2)).ravel()
    if good.sum() < MIN_CORNERS:
        return None
    return BoardDetection(np.flatnonzero(good), refined[good])


def consistent_corners(grid_px: np.ndarray, *, radius: int = 2, tolerance_px: float = 0.5,
                       tolerance_rel: float = 0.05) -> np.ndarray:
    """Flag corners that their neighbours do not predict.

    Over a few squares the board's image is a homography (lens distortion
    changes it only smoothly), so each corner is predicted from a
    homography fitted to the good corners within ``radius`` grid steps
    around it (itself left out). The worst corner further than
    ``max(tolerance_px, tolerance_rel * spacing)`` from its prediction (a
    refinement that slid along an edge, as happens on very oblique views)
    is dropped, and the test repeats until every corner passes.

    Parameters
    ----------
    grid_px : (rows, columns, 2) float
        Corner positions, pixels, in board order.

    Returns
    -------
    good : (rows, columns) bool
    """
    rows, cols, _ = grid_px.shape
    good = np.ones((rows, cols), bool)
    while True:
        err = _prediction_errors(grid_px, good, radius)
        worst = np.unravel_index(np.nanargmax(np.where(good, err, -np.inf)), err.shape)
        if not good[worst] or not err[worst] > 0:
            return good
        spacing = _spacing(grid_px, good)
        if err[worst] <= max(tolerance_px, tolerance_rel * spacing):
            return good
        good[worst] = False


def _spacing(grid_px, good) -> float:
    d = np.linalg.norm(np.diff(grid_px, axis=1), axis=2)
    ok = good[:, 1:] & good[:, :-1]
    return float(np.median(d[ok])) if ok.any() else 0.0


def _prediction_errors(grid_px, good, radius) -> np.ndarray:
    """Distance (px) of each corner from the homography (direct linear
    transform, all corners at once) of its good neighbours; 0 where fewer
    than six neighbours."""
    rows, cols, _ = grid_px.shape
    offs = np.array([(dj, di) for dj in range(-radius, radius + 1)
                     for di in range(-radius, radius + 1) if (dj, di) != (0, 0)])
    jj, ii = np.mgrid[0:rows, 0:cols]
    nj = jj.reshape(-1, 1) + offs[:, 0]  # (N, M) neighbour rows
    ni = ii.reshape(-1, 1) + offs[:, 1]
    inside = (nj >= 0) & (nj < rows) & (ni >= 0) & (ni < cols)
    njc, nic = np.clip(nj, 0, rows - 1), np.clip(ni, 0, cols - 1)
    valid = inside & good[njc, nic]
    spacing = max(_spacing(grid_px, good), 1e-6)
    center = grid_px.reshape(-1, 1, 2)
    uv = (grid_px[njc, nic] - center) / spacing  # (N, M, 2), normalized
    x = offs[None, :, 1].astype(np.float64).repeat(len(uv), 0)
    y = offs[None, :, 0].astype(np.float64).repeat(len(uv), 0)
    u, v = uv[..., 0], uv[..., 1]
    one, zero = np.ones_like(x), np.zeros_like(x)
    r1 = np.stack([-x, -y, -one, zero, zero, zero, u * x, u * y, u], axis=-1)
    r2 = np.stack([zero, zero, zero, -x, -y, -one, v * x, v * y, v], axis=-1)
    A = np.concatenate([r1, r2], axis=1) * np.concatenate([valid, valid], axis=1)[..., None]
    # Null vector of each system: eigenvector of A^T A with the least
    # eigenvalue (coordinates are normalized, so the squaring is harmless).
    h = np.linalg.eigh(np.einsum("nki,nkj->nij", A, A))[1][:, :, 0]  # (N, 9)
    with np.errstate(divide="ignore", invalid="ignore"):
        pred = h[:, [2, 5]] / h[:, 8:9]  # the homography at offset (0, 0)
    err = np.linalg.norm(pred, axis=1) * spacing
    err[(valid.sum(axis=1) < 6) | ~np.isfinite(err)] = 0.0
    return err.reshape(rows, cols)


def _first_square_is_white(gray: np.ndarray, grid: np.ndarray) -> bool:
    """True when the square between corners (0,0) and (1,1) is brighter than
    the one between (1,0) and (2,1): the board was read from its far end."""

    def mean_in_cell(i, j):
        quad = np.array([grid[j, i], grid[j, i + 1], grid[j + 1, i + 1], grid[j + 1, i]])
        center = quad.mean(axis=0)
        pts = center + 0.5 * (quad - center)  # the inner half of the cell
        return _mean_in_polygon(gray, pts)

    if grid.shape[1] >= 3:
        return mean_in_cell(0, 0) > mean_in_cell(1, 0)
    return mean_in_cell(0, 0) > mean_in_cell(0, 1)


def _mean_in_polygon(gray: np.ndarray, pts: np.ndarray) -> float:
    import cv2

    x0, y0 = np.floor(pts.min(axis=0)).astype(int)
    x1, y1 = np.ceil(pts.max(axis=0)).astype(int) + 1
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, gray.shape[1]), min(y1, gray.shape[0])
    if x1 <= x0 or y1 <= y0:
        return 0.0
    mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillConvexPoly(mask, np.round(pts - [x0, y0]).astype(np.int32), 1)
    roi = gray[y0:y1, x0:x1]
    return float(roi[mask > 0].mean()) if mask.any() else float(roi.mean())


def _detect_charuco(gray: np.ndarray, board: Board, min_corners: int):
    detector = _charuco_detector(board)
    corners, ids, _, _ = detector.detectBoard(gray)
    if ids is None or corners is None or len(ids) < min_corners:
        return None
    ids = ids.ravel().astype(np.int64)
    det = BoardDetection(ids, corners.reshape(-1, 2).astype(np.float64))
    if not is_well_spread(board.object_points[det.ids]):
        return None
    return det


_DETECTORS: dict = {}


def _charuco_detector(board: Board):
    import cv2

    key = (board.columns, board.rows, board.square_length, board.marker_length, board.dictionary)
    if key not in _DETECTORS:
        cv_board = board.opencv_charuco_board()
        params = cv2.aruco.CharucoParameters()  # minMarkers 2: a corner between two markers
        _DETECTORS[key] = (cv2.aruco.CharucoDetector(cv_board, params), cv_board)
    return _DETECTORS[key][0]


def is_well_spread(points_board: np.ndarray) -> bool:
    """True when board points (n, 3) are not all on (or near) one line, so
    that they fix a homography."""
    if len(points_board) < 4:
        return False
    xy = points_board[:, :2] - points_board[:, :2].mean(axis=0)
    s = np.linalg.svd(xy, compute_uv=False)
    return bool(s[-1] > 1e-3 * s[0])
