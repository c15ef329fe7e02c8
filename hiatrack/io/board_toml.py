"""``board.toml``: the calibration target (FORMATS.md)."""

from __future__ import annotations

from pathlib import Path

from hiatrack.calibration.board import BOARD_TYPES, Board
from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import write_text_atomic
from hiatrack.io.toml import format_value, load_toml

_KEYS = {
    "checkerboard": {"type", "columns", "rows", "square_length"},
    "charuco": {"type", "columns", "rows", "square_length", "marker_length", "dictionary"},
}


def read_board(path: str | Path) -> Board:
    """Load and check a ``board.toml``.

    Raises
    ------
    HiatrackError
        Naming the file and the key that is missing, unknown or wrong.
    """
    path = Path(path)
    doc = load_toml(path, "board file")
    return board_from_dict(doc, str(path))


def board_from_dict(doc: dict, source: str) -> Board:
    """Board from the parsed TOML table; errors name ``source`` and the key."""
    if "type" not in doc:
        raise HiatrackError(f"{source}: missing key 'type' (one of {', '.join(BOARD_TYPES)})")
    kind = doc["type"]
    if kind not in BOARD_TYPES:
        raise HiatrackError(f"{source}: key 'type' must be one of {', '.join(BOARD_TYPES)}, "
                            f"got {kind!r}")
    unknown = sorted(set(doc) - _KEYS[kind])
    if unknown:
        raise HiatrackError(f"{source}: unknown key '{unknown[0]}' for a {kind} board")
    for key in sorted(_KEYS[kind] - {"type"}):
        if key not in doc:
            raise HiatrackError(f"{source}: missing key '{key}'")

    def integer(key, low):
        v = doc[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise HiatrackError(f"{source}: key '{key}' must be a whole number >= {low}, got {v!r}")
        return v

    def positive(key):
        v = doc[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < float("inf"):
            raise HiatrackError(f"{source}: key '{key}' must be a positive number (mm), got {v!r}")
        return float(v)

    low = 2 if kind == "checkerboard" else 3
    columns, rows = integer("columns", low), integer("rows", low)
    square = positive("square_length")
    marker = dictionary = None
    if kind == "charuco":
        marker = positive("marker_length")
        if marker >= square:
            raise HiatrackError(f"{source}: key 'marker_length' ({marker:g}) must be smaller than "
                                f"'square_length' ({square:g})")
        dictionary = doc["dictionary"]
        if not isinstance(dictionary, str):
            raise HiatrackError(f"{source}: key 'dictionary' must be a string such as "
                                "'DICT_4X4_50'")
        from hiatrack.calibration.board import aruco_dictionary_id

        try:
            aruco_dictionary_id(dictionary)
        except HiatrackError as exc:
            raise HiatrackError(f"{source}: key 'dictionary': {exc}") from None
        _check_dictionary_size(columns, rows, dictionary, source)
    try:
        return Board(kind, columns, rows, square, marker, dictionary)
    except HiatrackError as exc:
        raise HiatrackError(f"{source}: {exc}") from None


def _check_dictionary_size(columns: int, rows: int, dictionary: str, source: str) -> None:
    import cv2

    from hiatrack.calibration.board import aruco_dictionary_id

    d = cv2.aruco.getPredefinedDictionary(aruco_dictionary_id(dictionary))
    needed = (columns * rows) // 2
    have = d.bytesList.shape[0]
    if needed > have:
        raise HiatrackError(f"{source}: key 'dictionary': a {columns}x{rows} charuco board needs "
                            f"{needed} markers but {dictionary} has {have}")


def dumps_board(board: Board) -> str:
    lines = [f"type = {format_value(board.type)}",
             f"columns = {board.columns}",
             f"rows = {board.rows}",
             f"square_length = {format_value(float(board.square_length))}"]
    if board.type == "charuco":
        lines += [f"marker_length = {format_value(float(board.marker_length))}",
                  f"dictionary = {format_value(board.dictionary)}"]
    return "\n".join(lines) + "\n"


def write_board(path: str | Path, board: Board) -> None:
    write_text_atomic(path, dumps_board(board))
