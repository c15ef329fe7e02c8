"""Contour tracks in HDF5 (FORMATS.md, "Contours (`snake`)";
``format = "hiatrack-contours"``).

| path | shape, type | |
|---|---|---|
| ``/control_points`` | (T, N, 2) float64, px | ``p_i`` per frame |
| ``/tangents_in`` | (T, N, 2) float64, px | ``τ_i^-`` |
| ``/tangents_out`` | (T, N, 2) float64, px | ``τ_i^+`` |
| ``/energy`` | (T,) float64 | DP energy, eq. 4.12 |
| ``/transform`` | (T, 4) float64 | ``(tx, ty, rotation_deg, scale)`` of §4.5 |
| ``/polyline`` | (T, S, 2) float64, px | the densely sampled curve |
| ``/frame_keys`` | (T,) str | extension: the frame's key (file stem / video index) |
| ``/converged`` | (T,) int8 | extension: 1 if the DP's range shrank to its end |
| ``/match_score`` | (T,) float64 | extension: template-matching score (NaN: off) |

``/transform`` maps the reference frame (the initial contour's pixels) to
the frame: ``x' = c + t + s R(φ) (x - c)``, with the centre ``c`` in its
attribute ``centre_px`` and ``R(φ)`` turning +x towards +y (clockwise on
the screen). ``/polyline`` holds ``samples_per_segment`` (root attribute)
points per segment at equal parameter steps, the last point of an open
contour added.

Root attributes: the provenance of every HDF5 file (``format``,
``format_version``, ``hiatrack_version``, ``created``, ``command``,
``units_length = "mm"``, ``units_angle = "deg"``; lengths here are pixels,
as the dataset descriptions say), plus ``closed`` (int 0/1),
``samples_per_segment``, ``config`` (the resolved settings as JSON) and
``polarity`` (+1, -1 or 0) where known. Written atomically (a temporary file
renamed into place).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.io.common import provenance

FORMAT = "hiatrack-contours"
FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True, eq=False)
class ContourTrack:
    """A contours file read back.

    Attributes
    ----------
    control_points, tangents_in, tangents_out : (T, N, 2) float64, px
    energy : (T,) float64
    transform : (T, 4) float64
        ``(tx, ty, rotation_deg, scale)``.
    polyline : (T, S, 2) float64, px
    closed : bool
    frame_keys : tuple of str
        Empty when the file has none.
    converged : (T,) bool or None
    match_score : (T,) float64 or None
    centre_px : (2,) float64 or None
    attrs : dict
        Root attributes.
    """

    control_points: np.ndarray
    tangents_in: np.ndarray
    tangents_out: np.ndarray
    energy: np.ndarray
    transform: np.ndarray
    polyline: np.ndarray
    closed: bool
    frame_keys: tuple = ()
    converged: np.ndarray | None = None
    match_score: np.ndarray | None = None
    centre_px: np.ndarray | None = None
    attrs: dict = dataclasses.field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return len(self.energy)

    def contour(self, t: int):
        """Frame ``t`` as a :class:`~hiatrack.contours.hermite.HermiteContour`."""
        from hiatrack.contours.hermite import HermiteContour

        return HermiteContour(self.control_points[t], self.tangents_in[t], self.tangents_out[t],
                              self.closed)


def write_contours(path: str | Path, control_points, tangents_in, tangents_out, energy,
                   transform, polyline, *, closed: bool, samples_per_segment: int,
                   frame_keys=None, converged=None, match_score=None, centre_px=None,
                   config_json: str | None = None, polarity: int | None = None,
                   command: str | None = None) -> None:
    """Write a contours file atomically.

    Parameters
    ----------
    path : path
    control_points, tangents_in, tangents_out : (T, N, 2) float, px
    energy : (T,) float
    transform : (T, 4) float
        ``(tx, ty, rotation_deg, scale)``.
    polyline : (T, S, 2) float, px
    closed : bool
    samples_per_segment : int
        How ``polyline`` was sampled.
    frame_keys : sequence of T str, optional
    converged : (T,) bool, optional
    match_score : (T,) float, optional
    centre_px : (2,) float, optional
        Centre of ``transform``.
    config_json : str, optional
        The resolved settings.
    polarity : int, optional
    command : str, optional
        Command line for the provenance.
    """
    import h5py

    from hiatrack.io.atomic import atomic_path

    arrays = {name: np.asarray(value, np.float64) for name, value in (
        ("control_points", control_points), ("tangents_in", tangents_in),
        ("tangents_out", tangents_out), ("energy", energy), ("transform", transform),
        ("polyline", polyline))}
    T = arrays["energy"].shape[0] if arrays["energy"].ndim == 1 else -1
    N = arrays["control_points"].shape[1] if arrays["control_points"].ndim == 3 else -1
    expected = {"control_points": (T, N, 2), "tangents_in": (T, N, 2),
                "tangents_out": (T, N, 2), "energy": (T,), "transform": (T, 4)}
    for name, shape in expected.items():
        if arrays[name].shape != shape:
            raise ValueError(f"inconsistent shapes: {name} {arrays[name].shape}, expected "
                             f"{shape}")
    poly = arrays["polyline"]
    if poly.ndim != 3 or poly.shape[0] != T or poly.shape[2] != 2:
        raise ValueError(f"inconsistent shapes: polyline {poly.shape}, expected ({T}, S, 2)")
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            for key, value in provenance(FORMAT, FORMAT_VERSION, command).items():
                h5.attrs[key] = value
            h5.attrs["units_length"] = "mm"
            h5.attrs["units_angle"] = "deg"
            h5.attrs["closed"] = int(bool(closed))
            h5.attrs["samples_per_segment"] = int(samples_per_segment)
            if config_json is not None:
                h5.attrs["config"] = config_json
            if polarity is not None:
                h5.attrs["polarity"] = int(polarity)
            for name, value in arrays.items():
                h5.create_dataset(name, data=value)
            h5["transform"].attrs["columns"] = "tx, ty, rotation_deg, scale"
            if centre_px is not None:
                h5["transform"].attrs["centre_px"] = np.asarray(centre_px, np.float64)
            if frame_keys is not None:
                keys = [str(k) for k in frame_keys]
                if len(keys) != T:
                    raise ValueError(f"{len(keys)} frame keys for {T} frames")
                h5.create_dataset("frame_keys", data=np.array(keys, dtype=object),
                                  dtype=h5py.string_dtype("utf-8"))
            if converged is not None:
                h5.create_dataset("converged", data=np.asarray(converged, np.int8))
            if match_score is not None:
                h5.create_dataset("match_score", data=np.asarray(match_score, np.float64))


def read_contours(path: str | Path) -> ContourTrack:
    """Read a contours file.

    Raises
    ------
    HiatrackError
        When the file is missing, not HDF5, or not a hiatrack contours file.
    """
    from hiatrack.io.common import open_h5

    path = Path(path)
    with open_h5(path, FORMAT, "contours") as h5:
        missing = [k for k in ("control_points", "tangents_in", "tangents_out", "energy",
                               "transform", "polyline") if k not in h5]
        if missing:
            raise HiatrackError(f"{path}: missing dataset(s) {', '.join(missing)}")
        keys = tuple(k.decode() if isinstance(k, bytes) else str(k)
                     for k in h5["frame_keys"][()]) if "frame_keys" in h5 else ()
        centre = h5["transform"].attrs.get("centre_px")
        return ContourTrack(
            h5["control_points"][()], h5["tangents_in"][()], h5["tangents_out"][()],
            h5["energy"][()], h5["transform"][()], h5["polyline"][()],
            bool(h5.attrs.get("closed", 1)), keys,
            h5["converged"][()].astype(bool) if "converged" in h5 else None,
            h5["match_score"][()] if "match_score" in h5 else None,
            None if centre is None else np.asarray(centre, np.float64),
            {k: (v.item() if isinstance(v, np.generic) else v) for k, v in h5.attrs.items()})
