"""Point lists as CSV: feature tracks (``tracks.csv``, FORMATS.md "Feature
tracks and head EKF"), head outlines (``outlines.csv``) and named image
landmarks (``landmarks.csv``).

* ``tracks.csv``: header ``frame,feature,u,v``; one row per feature seen in a
  frame (pixels, OpenCV convention: origin at the centre of the top-left
  pixel); a feature missing in a frame has no row. ``frame`` is an integer,
  ``feature`` any label without a comma (integers sort numerically).
* ``outlines.csv`` (our extension): header ``frame,point,u,v``; the head's
  outline in each frame as a closed polyline, points in order.
* ``landmarks.csv`` (our extension): header ``name,u,v``; a model landmark's
  position in one image (the frontal view of §5.3).

Extra columns after these are ignored; blank lines and lines starting with
``#`` are skipped. Files are written atomically.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import write_text_atomic


@dataclass(frozen=True, eq=False)
class FeatureTracks:
    """Feature tracks on a dense frame range.

    Attributes
    ----------
    frames : (T,) int64
        Every frame from the first to the last that the file names (frames
        without a row are all missing).
    feature_ids : tuple of str
        In natural order (numeric labels by value).
    uv : (T, N, 2) float64, pixels
        NaN where a feature is missing.
    """

    frames: np.ndarray
    feature_ids: tuple
    uv: np.ndarray

    def index_of(self, feature) -> int:
        """Column of a feature label; :class:`HiatrackError` listing the
        known ones if there is none."""
        key = str(feature)
        if key not in self.feature_ids:
            raise HiatrackError(f"no feature {key!r} in the tracks; features are: "
                                f"{', '.join(self.feature_ids)}")
        return self.feature_ids.index(key)

    def select_frames(self, start: int | None, stop: int | None) -> FeatureTracks:
        """The frames ``start <= frame < stop`` (either may be None)."""
        keep = np.ones(len(self.frames), bool)
        if start is not None:
            keep &= self.frames >= start
        if stop is not None:
            keep &= self.frames < stop
        if not keep.any():
            raise HiatrackError(f"no frames in {start}:{stop} (tracks cover "
                                f"{self.frames[0]}..{self.frames[-1]})")
        return FeatureTracks(self.frames[keep], self.feature_ids, self.uv[keep])


def _natural(label: str):
    try:
        return (0, int(label), "")
    except ValueError:
        return (1, 0, label)


def _rows(path: Path, header: tuple, what: str):
    """(line number, fields) of a CSV file after checking its header."""
    if not path.is_file():
        raise HiatrackError(f"{path}: {what} file not found")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise HiatrackError(f"{path}: not a text file") from None
    reader = csv.reader(io.StringIO(text))
    head = None
    for line_no, row in enumerate(reader, start=1):
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        fields = [f.strip() for f in row]
        if head is None:
            head = tuple(f.lower() for f in fields[:len(header)])
            if head != header:
                raise HiatrackError(f"{path}: line {line_no}: header must start with "
                                    f"{','.join(header)}, got {','.join(fields)}")
            continue
        if len(fields) < len(header):
            raise HiatrackError(f"{path}: line {line_no}: expected {len(header)} columns "
                                f"({','.join(header)}), got {len(fields)}")
        yield line_no, fields
    if head is None:
        raise HiatrackError(f"{path}: empty {what} file (no header {','.join(header)})")


def _number(path, line_no, text, name, integer=False):
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        raise HiatrackError(f"{path}: line {line_no}: {name} {text!r} is not "
                            f"{'an integer' if integer else 'a number'}") from None
    if not integer and not np.isfinite(value):
        raise HiatrackError(f"{path}: line {line_no}: {name} is not finite")
    return value


def read_tracks_csv(path: str | Path) -> FeatureTracks:
    """Read ``tracks.csv``.

    Raises
    ------
    HiatrackError
        Naming the file and line: a wrong header, a bad number, a feature
        listed twice in one frame, or no rows at all.
    """
    path = Path(path)
    entries = {}
    for line_no, f in _rows(path, ("frame", "feature", "u", "v"), "tracks"):
        frame = _number(path, line_no, f[0], "frame", integer=True)
        feature = f[1]
        if not feature:
            raise HiatrackError(f"{path}: line {line_no}: empty feature label")
        key = (frame, feature)
        if key in entries:
            raise HiatrackError(f"{path}: line {line_no}: feature {feature!r} appears twice "
                                f"in frame {frame}")
        entries[key] = (_number(path, line_no, f[2], "u"), _number(path, line_no, f[3], "v"))
    if not entries:
        raise HiatrackError(f"{path}: no tracks (only a header)")
    frames_seen = sorted({k[0] for k in entries})
    ids = tuple(sorted({k[1] for k in entries}, key=_natural))
    frames = np.arange(frames_seen[0], frames_seen[-1] + 1, dtype=np.int64)
    uv = np.full((len(frames), len(ids), 2), np.nan)
    col = {name: i for i, name in enumerate(ids)}
    for (frame, feature), p in entries.items():
        uv[frame - frames[0], col[feature]] = p
    return FeatureTracks(frames, ids, uv)


def _fmt(x: float) -> str:
    return f"{x:.4f}"


def dumps_tracks_csv(frames, feature_ids, uv) -> str:
    """The text of a ``tracks.csv`` (rows for the finite entries of ``uv``
    (T, N, 2), frame by frame, features in the given order; 4 decimals)."""
    uv = np.asarray(uv, np.float64)
    lines = ["frame,feature,u,v"]
    for t, frame in enumerate(frames):
        for i, fid in enumerate(feature_ids):
            if np.all(np.isfinite(uv[t, i])):
                lines.append(f"{int(frame)},{fid},{_fmt(uv[t, i, 0])},{_fmt(uv[t, i, 1])}")
    return "\n".join(lines) + "\n"


def write_tracks_csv(path: str | Path, frames, feature_ids, uv) -> None:
    """Write ``tracks.csv`` atomically (see :func:`dumps_tracks_csv`)."""
    write_text_atomic(path, dumps_tracks_csv(frames, feature_ids, uv))


def read_outlines_csv(path: str | Path) -> dict:
    """Read ``outlines.csv``: frame -> (K, 2) float64 pixels, points in
    file order (sorted by ``point``)."""
    path = Path(path)
    per_frame: dict = {}
    for line_no, f in _rows(path, ("frame", "point", "u", "v"), "outlines"):
        frame = _number(path, line_no, f[0], "frame", integer=True)
        point = _number(path, line_no, f[1], "point", integer=True)
        per_frame.setdefault(frame, []).append(
            (point, _number(path, line_no, f[2], "u"), _number(path, line_no, f[3], "v")))
    if not per_frame:
        raise HiatrackError(f"{path}: no outline points (only a header)")
    out = {}
    for frame, rows in sorted(per_frame.items()):
        rows.sort()
        idx = [r[0] for r in rows]
        if len(set(idx)) != len(idx):
            raise HiatrackError(f"{path}: frame {frame} lists a point number twice")
        out[frame] = np.array([r[1:] for r in rows], np.float64)
    return out


def write_outlines_csv(path: str | Path, outlines: dict) -> None:
    """Write ``outlines.csv`` atomically from frame -> (K, 2) pixels."""
    lines = ["frame,point,u,v"]
    for frame in sorted(outlines):
        for k, (u, v) in enumerate(np.asarray(outlines[frame], np.float64)):
            lines.append(f"{int(frame)},{k},{_fmt(u)},{_fmt(v)}")
    write_text_atomic(path, "\n".join(lines) + "\n")


def read_landmarks_csv(path: str | Path) -> dict:
    """Read ``landmarks.csv``: name -> (2,) float64 pixels."""
    path = Path(path)
    out = {}
    for line_no, f in _rows(path, ("name", "u", "v"), "landmarks"):
        if f[0] in out:
            raise HiatrackError(f"{path}: line {line_no}: landmark {f[0]!r} listed twice")
        out[f[0]] = np.array([_number(path, line_no, f[1], "u"),
                              _number(path, line_no, f[2], "v")])
    if not out:
        raise HiatrackError(f"{path}: no landmarks (only a header)")
    return out


def write_landmarks_csv(path: str | Path, landmarks: dict) -> None:
    """Write ``landmarks.csv`` atomically from name -> (2,) pixels."""
    lines = ["name,u,v"] + [f"{k},{_fmt(p[0])},{_fmt(p[1])}" for k, p in landmarks.items()]
    write_text_atomic(path, "\n".join(lines) + "\n")
