"""Movement-recognition results in HDF5 and CSV (FORMATS.md, "Movement
templates and matches"; ``format = "hiatrack-matches"``).

* ``/templates/<label>/dissimilarity`` (T,) float64: ``D(t)`` of eq. 3.22,
  NaN where not defined;
* ``/templates/<label>/start`` (T,) int64: the frame where the best warping
  path ending at ``t`` begins, -1 where not defined;
* ``/detections`` (n,) compound: ``label`` (str), ``start``, ``end`` (int64
  frames, inclusive), ``dissimilarity`` (float64);
* ``/frames`` (T,) int64: the track's frame numbers, one per row (extension).

Frames are the track's frame numbers (its ``/frames``), so a match file lines
up with the track it came from. Each template group has attributes
``template`` (its file), ``n_frames`` (M), ``feature_names``, ``window`` (N),
``start_weight``, ``threshold`` and ``weighted``; the root, ``track``,
``human`` and the provenance of every HDF5 file.

CSV (``--csv``): ``<stem>.csv`` with columns ``label,frame,dissimilarity,
start`` (one row per template and frame; empty dissimilarity where NaN) and
``<stem>_detections.csv`` with ``label,start,end,dissimilarity``.
"""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import atomic_path, write_texts_atomic
from hiatrack.io.common import provenance

FORMAT = "hiatrack-matches"
FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True, eq=False)
class TemplateCurve:
    """One template's curve in a match file.

    Attributes
    ----------
    label : str
    dissimilarity : (T,) float64
    start : (T,) int64, frame numbers, -1 where undefined
    attrs : dict
        Scalar or string attributes of the group.
    """

    label: str
    dissimilarity: np.ndarray
    start: np.ndarray
    attrs: dict


@dataclasses.dataclass(frozen=True, eq=False)
class Matches:
    """A match file's content.

    Attributes
    ----------
    frames : (T,) int64
    curves : list of TemplateCurve
    detections : list of Detection
        Start and end in frame numbers.
    attrs : dict
        Root attributes.
    """

    frames: np.ndarray
    curves: list
    detections: list
    attrs: dict


def _detection_dtype():
    import h5py

    return np.dtype([("label", h5py.string_dtype("utf-8")), ("start", np.int64),
                     ("end", np.int64), ("dissimilarity", np.float64)])


def write_matches(path: str | Path, matches: Matches, *, command: str | None = None) -> None:
    """Write a match file atomically."""
    import h5py

    labels = [c.label for c in matches.curves]
    if len(set(labels)) != len(labels):
        raise HiatrackError(f"template labels repeat ({', '.join(labels)}); give each template "
                            "its own label")
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            for key, value in provenance(FORMAT, FORMAT_VERSION, command).items():
                h5.attrs[key] = value
            h5.attrs["units_length"] = "mm"
            h5.attrs["units_angle"] = "deg"
            for key, value in matches.attrs.items():
                h5.attrs[key] = value
            h5.create_dataset("frames", data=np.asarray(matches.frames, np.int64))
            for c in matches.curves:
                g = h5.create_group(f"templates/{c.label}")
                g.create_dataset("dissimilarity", data=np.asarray(c.dissimilarity, np.float64))
                g.create_dataset("start", data=np.asarray(c.start, np.int64))
                for key, value in c.attrs.items():
                    if isinstance(value, (list, tuple)):
                        value = np.array(value, dtype=h5py.string_dtype("utf-8"))
                    g.attrs[key] = value
            table = np.empty(len(matches.detections), dtype=_detection_dtype())
            for i, d in enumerate(matches.detections):
                table[i] = (d.label, d.start, d.end, d.dissimilarity)
            h5.create_dataset("detections", data=table)


def read_matches(path: str | Path) -> Matches:
    """Load a match file."""
    from hiatrack.io.common import open_h5
    from hiatrack.recognition.detect import Detection

    path = Path(path)
    with open_h5(path, FORMAT, "match") as h5:
        try:
            frames = h5["frames"][()]
            curves = []
            for label, g in h5["templates"].items():
                attrs = {k: _value(v) for k, v in g.attrs.items()}
                curves.append(TemplateCurve(label, g["dissimilarity"][()], g["start"][()],
                                            attrs))
            detections = [Detection(_text(r["label"]), int(r["start"]), int(r["end"]),
                                    float(r["dissimilarity"])) for r in h5["detections"][()]]
        except KeyError as exc:
            raise HiatrackError(f"{path}: missing dataset ({exc})") from None
        attrs = {k: _value(v) for k, v in h5.attrs.items()}
    return Matches(frames, curves, detections, attrs)


def csv_paths(path: str | Path) -> tuple[Path, Path]:
    """The two CSV files written beside a match file."""
    path = Path(path)
    return path.with_suffix(".csv"), path.with_name(path.stem + "_detections.csv")


def write_matches_csv(path: str | Path, matches: Matches) -> tuple[Path, Path]:
    """Write the curves and the detections as CSV beside ``path``; both or
    neither are replaced."""
    curves_path, det_path = csv_paths(path)
    buf = io.StringIO()
    buf.write("label,frame,dissimilarity,start\n")
    frames = np.asarray(matches.frames)
    for c in matches.curves:
        for f, D, s in zip(frames, c.dissimilarity, c.start):
            buf.write(f"{c.label},{int(f)},{'' if np.isnan(D) else repr(float(D))},{int(s)}\n")
    det = io.StringIO()
    det.write("label,start,end,dissimilarity\n")
    for d in matches.detections:
        det.write(f"{d.label},{d.start},{d.end},{d.dissimilarity!r}\n")
    write_texts_atomic({curves_path: buf.getvalue(), det_path: det.getvalue()})
    return curves_path, det_path


def _text(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def _value(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        return [_value(x) for x in v.tolist()]
    if isinstance(v, np.generic):
        return v.item()
    return v
