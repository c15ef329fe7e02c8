"""Board corner detection in one image.

Checkerboards: ``cv2.findChessboardCorners`` then ``cv2.cornerSubPix`` with
a window sized to the squares in the image; the corner order is made
canonical by the colour of the first square (see :mod:`.board`).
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
    return BoardDetection(np.arange(board.n_corners), refined)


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
        params = cv2.aruco.CharucoParameters()
        params.minMarkers = 1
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
