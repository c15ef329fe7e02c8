"""Calibration targets: the checkerboard and the ChArUco board of
``board.toml`` (FORMATS.md), with the 3-D position of every corner.

Board frame: x along the columns, y along the rows, z = x × y (pointing
away from a camera that sees the printed side), millimetres, z = 0 on the
board.

* Checkerboard: ``columns`` × ``rows`` *inner* corners; corner
  ``(i, j)`` has id ``j * columns + i`` (the order of
  ``cv2.findChessboardCorners``) and lies at ``(i, j, 0) * square_length``.
  The pattern has ``columns + 1`` × ``rows + 1`` squares; the outer square
  touching corner 0 is black, which is what fixes OpenCV's corner order.
  ``columns + rows`` must be odd: a board with an even sum looks the same
  after a half turn, so different cameras would number its corners
  differently.
* ChArUco: ``columns`` × ``rows`` *squares*; chessboard corner ``k`` (an
  OpenCV ChArUco id) lies at ``((k % (columns-1)) + 1, (k // (columns-1)) + 1,
  0) * square_length``, as ``cv2.aruco.CharucoBoard.getChessboardCorners``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.errors import HiatrackError

BOARD_TYPES = ("checkerboard", "charuco")


@dataclass(frozen=True)
class Board:
    """A planar calibration target.

    Attributes
    ----------
    type : {"checkerboard", "charuco"}
    columns, rows : int
        Checkerboard: inner corners per row / per column. ChArUco: squares
        per row / per column.
    square_length : float
        Side of one square, mm.
    marker_length : float or None
        ArUco marker side, mm (ChArUco only).
    dictionary : str or None
        OpenCV ArUco dictionary name such as ``"DICT_4X4_50"`` (ChArUco only).
    """

    type: str
    columns: int
    rows: int
    square_length: float
    marker_length: float | None = None
    dictionary: str | None = None

    def __post_init__(self):
        if self.type not in BOARD_TYPES:
            raise HiatrackError(f"board type must be one of {BOARD_TYPES}, got {self.type!r}")
        if self.square_length <= 0:
            raise HiatrackError("board square_length must be positive")
        if self.type == "checkerboard":
            if self.columns < 2 or self.rows < 2:
                raise HiatrackError("checkerboard columns and rows (inner corners) must be >= 2")
            if (self.columns + self.rows) % 2 == 0:
                raise HiatrackError(
                    f"checkerboard of {self.columns}x{self.rows} inner corners looks the same "
                    "after a half turn, so cameras would number its corners differently; use "
                    "one whose columns + rows is odd (e.g. 9x6)"
                )
        else:
            if self.columns < 3 or self.rows < 3:
                raise HiatrackError("charuco columns and rows (squares) must be >= 3")
            if self.marker_length is None or not 0 < self.marker_length < self.square_length:
                raise HiatrackError(
                    "charuco marker_length must be positive and below square_length")
            if not self.dictionary:
                raise HiatrackError("charuco board needs a dictionary")

    @property
    def corner_grid(self) -> tuple[int, int]:
        """(columns, rows) of the detectable corners."""
        if self.type == "checkerboard":
            return self.columns, self.rows
        return self.columns - 1, self.rows - 1

    @property
    def n_corners(self) -> int:
        c, r = self.corner_grid
        return c * r

    @property
    def object_points(self) -> np.ndarray:
        """(n_corners, 3) float64 corner positions in the board frame, mm,
        indexed by corner id."""
        c, r = self.corner_grid
        ids = np.arange(c * r)
        offset = 0 if self.type == "checkerboard" else 1
        xy = np.stack([ids % c + offset, ids // c + offset], axis=1) * float(self.square_length)
        pts = np.concatenate([xy, np.zeros((len(ids), 1))], axis=1)
        pts.setflags(write=False)
        return pts

    @property
    def pattern_size_mm(self) -> tuple[float, float]:
        """Width and height of the squared area, mm."""
        if self.type == "checkerboard":
            return ((self.columns + 1) * self.square_length, (self.rows + 1) * self.square_length)
        return self.columns * self.square_length, self.rows * self.square_length

    @property
    def pattern_origin_mm(self) -> tuple[float, float]:
        """Board-frame position of the squared area's outer corner, mm."""
        if self.type == "checkerboard":
            return -self.square_length, -self.square_length
        return 0.0, 0.0

    def opencv_charuco_board(self):
        """The equivalent ``cv2.aruco.CharucoBoard`` (ChArUco only)."""
        import cv2

        if self.type != "charuco":
            raise ValueError("not a charuco board")
        dictionary = cv2.aruco.getPredefinedDictionary(aruco_dictionary_id(self.dictionary))
        return cv2.aruco.CharucoBoard(
            (self.columns, self.rows), float(self.square_length), float(self.marker_length),
            dictionary,
        )

    def describe(self) -> str:
        if self.type == "checkerboard":
            return (f"checkerboard {self.columns}x{self.rows} inner corners, "
                    f"{self.square_length:g} mm squares")
        return (f"charuco {self.columns}x{self.rows} squares, {self.square_length:g} mm squares, "
                f"{self.marker_length:g} mm markers, {self.dictionary}")


def aruco_dictionary_id(name: str) -> int:
    """The OpenCV constant of an ArUco dictionary name (``"DICT_4X4_50"``);
    :class:`HiatrackError` listing the valid names otherwise."""
    import cv2

    valid = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
    if name not in valid:
        raise HiatrackError(f"unknown aruco dictionary {name!r}; valid: {', '.join(valid)}")
    return int(getattr(cv2.aruco, name))
