"""Tests of board.toml (hiatrack.io.board_toml) and the Board checks and
corner positions (hiatrack.calibration.board), the ChArUco ones against
cv2.aruco.CharucoBoard.
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
import pytest

from hiatrack.calibration.board import Board, aruco_dictionary_id
from hiatrack.errors import HiatrackError
from hiatrack.io.board_toml import board_from_dict, dumps_board, read_board, write_board

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CHECKER_TEXT = """\
type = "checkerboard"
columns = 9
rows = 6
square_length = 30.0
"""

CHARUCO_TEXT = """\
type = "charuco"
columns = 5
rows = 7
square_length = 40.0
marker_length = 30.0
dictionary = "DICT_4X4_50"
"""


def write(tmp_path, text):
    path = tmp_path / "board.toml"
    path.write_text(text, encoding="utf-8")
    return path


def doc(text):
    return tomllib.loads(text)


def error_of(d, source="board.toml"):
    with pytest.raises(HiatrackError) as info:
        board_from_dict(d, source)
    assert str(info.value).startswith(f"{source}:")
    return str(info.value)


# -- valid files -----------------------------------------------------------------
def test_checkerboard_loads(tmp_path):
    board = read_board(write(tmp_path, CHECKER_TEXT))
    assert board == Board("checkerboard", 9, 6, 30.0)
    assert board.marker_length is None and board.dictionary is None
    assert isinstance(board.square_length, float)
    assert board.corner_grid == (9, 6)
    assert board.n_corners == 54


def test_charuco_loads(tmp_path):
    board = read_board(write(tmp_path, CHARUCO_TEXT))
    assert board == Board("charuco", 5, 7, 40.0, 30.0, "DICT_4X4_50")
    assert board.corner_grid == (4, 6)
    assert board.n_corners == 24


def test_integer_lengths_are_accepted_as_mm():
    board = board_from_dict(doc(CHECKER_TEXT.replace("30.0", "25")), "b")
    assert board.square_length == 25.0 and isinstance(board.square_length, float)


# -- bad keys ------------------------------------------------------------------------
@pytest.mark.parametrize("text", [CHECKER_TEXT, CHARUCO_TEXT])
def test_every_missing_key_is_named(text):
    full = doc(text)
    for key in full:
        d = {k: v for k, v in full.items() if k != key}
        assert f"'{key}'" in error_of(d)
        assert "missing" in error_of(d)


@pytest.mark.parametrize(
    "text, key",
    [(CHECKER_TEXT, "marker_length"), (CHECKER_TEXT, "dictionary"), (CHECKER_TEXT, "colums"),
     (CHARUCO_TEXT, "legacy"), (CHARUCO_TEXT, "square")],
)
def test_unknown_key_is_named(text, key):
    d = doc(text)
    d[key] = 1.0
    msg = error_of(d)
    assert f"'{key}'" in msg and "unknown" in msg


@pytest.mark.parametrize(
    "text, key, value",
    [
        (CHECKER_TEXT, "type", "circles"),
        (CHECKER_TEXT, "type", 3),
        (CHECKER_TEXT, "columns", 9.0),
        (CHECKER_TEXT, "columns", "9"),
        (CHECKER_TEXT, "columns", True),
        (CHECKER_TEXT, "rows", 1),
        (CHECKER_TEXT, "rows", -6),
        (CHECKER_TEXT, "square_length", "30"),
        (CHECKER_TEXT, "square_length", 0.0),
        (CHECKER_TEXT, "square_length", -30.0),
        (CHECKER_TEXT, "square_length", False),
        (CHECKER_TEXT, "square_length", float("nan")),
        (CHARUCO_TEXT, "columns", 2),
        (CHARUCO_TEXT, "marker_length", "30"),
        (CHARUCO_TEXT, "marker_length", -1.0),
        (CHARUCO_TEXT, "dictionary", 5),
        (CHARUCO_TEXT, "dictionary", ["DICT_4X4_50"]),
    ],
)
def test_wrong_values_name_the_key(text, key, value):
    d = doc(text)
    d[key] = value
    assert f"'{key}'" in error_of(d)


def test_type_that_is_a_list_is_an_error_not_a_crash():
    d = doc(CHECKER_TEXT)
    d["type"] = ["checkerboard"]
    assert "'type'" in error_of(d)


def test_symmetric_checkerboard_is_rejected():
    for cols, rows in [(8, 6), (7, 5), (6, 6)]:
        d = doc(CHECKER_TEXT)
        d["columns"], d["rows"] = cols, rows
        assert "half turn" in error_of(d)
        with pytest.raises(HiatrackError, match="half turn"):
            Board("checkerboard", cols, rows, 30.0)
    # odd sums are fine
    assert Board("checkerboard", 8, 5, 30.0).n_corners == 40


def test_marker_not_smaller_than_square_is_rejected():
    for marker in (40.0, 45.0):
        d = doc(CHARUCO_TEXT)
        d["marker_length"] = marker
        msg = error_of(d)
        assert "'marker_length'" in msg and "square_length" in msg
        with pytest.raises(HiatrackError, match="marker_length"):
            Board("charuco", 5, 7, 40.0, marker, "DICT_4X4_50")


def test_unknown_dictionary_is_rejected():
    d = doc(CHARUCO_TEXT)
    d["dictionary"] = "DICT_9X9_50"
    msg = error_of(d)
    assert "'dictionary'" in msg and "DICT_9X9_50" in msg
    assert "DICT_4X4_50" in msg  # lists the valid names
    with pytest.raises(HiatrackError, match="DICT_9X9_50"):
        aruco_dictionary_id("DICT_9X9_50")
    assert aruco_dictionary_id("DICT_4X4_50") == cv2.aruco.DICT_4X4_50
    assert aruco_dictionary_id("DICT_6X6_250") == cv2.aruco.DICT_6X6_250


def test_board_too_big_for_its_dictionary_is_rejected():
    d = doc(CHARUCO_TEXT)
    d["columns"], d["rows"] = 12, 12
    msg = error_of(d)
    assert "'dictionary'" in msg and "72" in msg and "50" in msg
    # the largest that fits: 10 x 10 squares need exactly 50 markers
    d["columns"], d["rows"] = 10, 10
    assert board_from_dict(d, "b").n_corners == 81
    d["columns"], d["rows"] = 11, 10
    assert "55" in error_of(d)
    d["dictionary"] = "DICT_4X4_100"
    assert board_from_dict(d, "b").dictionary == "DICT_4X4_100"


def test_board_constructor_checks():
    with pytest.raises(HiatrackError, match="type"):
        Board("circles", 9, 6, 30.0)
    with pytest.raises(HiatrackError, match="square_length"):
        Board("checkerboard", 9, 6, 0.0)
    with pytest.raises(HiatrackError, match=">= 2"):
        Board("checkerboard", 1, 6, 30.0)
    with pytest.raises(HiatrackError, match=">= 3"):
        Board("charuco", 2, 7, 40.0, 30.0, "DICT_4X4_50")
    with pytest.raises(HiatrackError, match="marker_length"):
        Board("charuco", 5, 7, 40.0, None, "DICT_4X4_50")
    with pytest.raises(HiatrackError, match="dictionary"):
        Board("charuco", 5, 7, 40.0, 30.0, "")


# -- files ------------------------------------------------------------------------------
def test_missing_and_malformed_file_name_the_path(tmp_path):
    missing = tmp_path / "none" / "board.toml"
    with pytest.raises(HiatrackError, match="not found") as info:
        read_board(missing)
    assert str(missing) in str(info.value)
    bad = write(tmp_path, 'type = "checkerboard"\ncolumns = \n')
    with pytest.raises(HiatrackError, match="malformed TOML") as info:
        read_board(bad)
    assert str(bad) in str(info.value)
    # a key error names the file too
    path = write(tmp_path, CHECKER_TEXT.replace("rows = 6\n", ""))
    with pytest.raises(HiatrackError) as info:
        read_board(path)
    assert str(path) in str(info.value) and "'rows'" in str(info.value)


@pytest.mark.parametrize(
    "board",
    [Board("checkerboard", 9, 6, 30.0), Board("checkerboard", 11, 8, 70.0),
     Board("checkerboard", 4, 3, 0.1 + 0.2), Board("charuco", 5, 7, 40.0, 30.0, "DICT_4X4_50"),
     Board("charuco", 8, 11, 23.7, 17.3, "DICT_5X5_100")],
)
def test_write_read_round_trip(tmp_path, board):
    path = tmp_path / "sub" / "board.toml"
    write_board(path, board)
    back = read_board(path)
    assert back == board
    assert path.read_text(encoding="utf-8") == dumps_board(board)
    parsed = tomllib.loads(dumps_board(board))
    expected = {"type", "columns", "rows", "square_length"}
    if board.type == "charuco":
        expected |= {"marker_length", "dictionary"}
    assert set(parsed) == expected
    assert parsed["square_length"] == board.square_length


def test_dumps_board_of_the_example_is_the_example():
    assert dumps_board(board_from_dict(doc(CHECKER_TEXT), "b")) == CHECKER_TEXT
    assert dumps_board(board_from_dict(doc(CHARUCO_TEXT), "b")) == CHARUCO_TEXT


# -- corner positions ---------------------------------------------------------------
@pytest.mark.parametrize("columns, rows, square", [(9, 6, 30.0), (4, 7, 12.5), (2, 3, 1.0)])
def test_checkerboard_object_points_brute_force(columns, rows, square):
    board = Board("checkerboard", columns, rows, square)
    pts = board.object_points
    assert pts.shape == (columns * rows, 3)
    assert pts.dtype == np.float64
    for j in range(rows):
        for i in range(columns):
            np.testing.assert_array_equal(pts[j * columns + i], [i * square, j * square, 0.0])
    with pytest.raises(ValueError):
        pts[0, 0] = 1.0


@pytest.mark.parametrize(
    "columns, rows, square, marker, dictionary",
    [(5, 7, 40.0, 30.0, "DICT_4X4_50"), (6, 4, 23.7, 17.3, "DICT_5X5_100"),
     (3, 3, 10.0, 7.0, "DICT_4X4_50"), (10, 8, 33.3, 25.0, "DICT_6X6_250")],
)
def test_charuco_object_points_match_opencv(columns, rows, square, marker, dictionary):
    board = Board("charuco", columns, rows, square, marker, dictionary)
    cv_board = cv2.aruco.CharucoBoard(
        (columns, rows), square, marker,
        cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary)))
    expected = np.asarray(cv_board.getChessboardCorners(), dtype=np.float64).reshape(-1, 3)
    pts = board.object_points
    assert pts.shape == expected.shape == ((columns - 1) * (rows - 1), 3)
    # OpenCV stores float32
    np.testing.assert_allclose(pts, expected, rtol=1e-6, atol=1e-5)
    # and the board made by opencv_charuco_board is the same
    ours_cv = board.opencv_charuco_board()
    np.testing.assert_allclose(
        np.asarray(ours_cv.getChessboardCorners(), dtype=np.float64).reshape(-1, 3), expected)
    assert tuple(ours_cv.getChessboardSize()) == (columns, rows)


def test_opencv_charuco_board_needs_a_charuco_board():
    with pytest.raises(ValueError):
        Board("checkerboard", 9, 6, 30.0).opencv_charuco_board()


def test_pattern_geometry():
    cb = Board("checkerboard", 9, 6, 30.0)
    assert cb.pattern_size_mm == (300.0, 210.0)
    assert cb.pattern_origin_mm == (-30.0, -30.0)
    ch = Board("charuco", 5, 7, 40.0, 30.0, "DICT_4X4_50")
    assert ch.pattern_size_mm == (200.0, 280.0)
    assert ch.pattern_origin_mm == (0.0, 0.0)
    assert "9x6" in cb.describe() and "DICT_4X4_50" in ch.describe()
