"""Head EKF results in HDF5 (FORMATS.md "Feature tracks and head EKF";
``format = "hiatrack-head-ekf"``).

| path | shape, type | |
|---|---|---|
| ``/frames`` | (T,) int64 | frame numbers of tracks.csv |
| ``/translation`` | (T, 3) float64, mm | head -> camera: ``x_cam = R x_head + t`` |
| ``/rotation`` | (T, 4) float64 | unit quaternion ``(w, x, y, z)`` of ``R`` |
| ``/beta`` | (T,) float64, 1/mm | ``β = 1/f`` (eq. 5.1) |
| ``/alpha`` | (T, N) float64, mm | structure, eq. 5.2 (NaN before a feature is first seen) |
| ``/feature_ids`` | (N,) str | labels of tracks.csv |
| ``/residual_px`` | (T, N) float64, px | measured - estimated position after the update |
| ``/state_std`` | (T, 7 + N) float64 | square roots of the covariance diagonal, order of eq. 5.4 |
| ``/status`` | (T,) int8 | extension: 0 updated, 1 predicted only, 2 diverged, 3 start |
| ``/nis`` | (T,) float64 | extension: normalized innovation squared per coordinate |
| ``/depth`` | (T, N) float64, mm | extension: ``α + 1/β`` (depth in the anchor frame) |
| ``/translation_state`` | (T, 3) float64, mm | extension: the filter's ``(t_X, t_Y, t_Z)`` |
| ``/points_head`` | (N, 3) float64, mm | extension: final structure in the head frame |
| ``/anchor_frame`` | (N,) int64 | extension: frame where each feature was first seen (-1: never) |
| ``/velocity`` | (T, 6) float64 | extension, ``--motion velocity`` only: see below |
| ``/velocity_std`` | (T, 6) float64 | extension, the same: their standard deviations |
| ``/ray_offset`` | (T, N, 2) float64, px | extension, ``--ray-offsets`` only: see below |
| ``/smoothed_translation`` | (T, 3) float64, mm | extension, ``--smooth`` only: smoothed ``t`` |
| ``/smoothed_rotation`` | (T, 4) float64 | extension, the same: its quaternions ``(w, x, y, z)`` |
| ``/smoothed_points_head`` | (N, 3) float64, mm | extension, the same: structure (NaN: left out) |
| ``/lagged_translation`` | (T, 3) float64, mm | extension, ``--lag L`` only: fixed-lag ``t`` |
| ``/lagged_rotation`` | (T, 4) float64 | extension, the same: its quaternions ``(w, x, y, z)`` |

``/velocity`` holds the velocity of the rotation centre (mm/frame) and the
angular velocity ``Ω`` (rad/frame) of the constant-velocity model.
``/ray_offset`` holds the estimated correction ``(δu, δv)`` of each
feature's first image position (ideal pixels; NaN before it is seen).
``/smoothed_*`` hold the batch smoothing of the whole track
(:mod:`hiatrack.sfm.smooth`) in the same head frame and conventions as
``/translation``, ``/rotation`` and ``/points_head``, which stay the
filter's; root attribute ``smoothed_message`` says how it ended.
``/lagged_*`` hold the fixed-lag smoothed poses of the recursive filter
(``EkfConfig.lag_frames``, root attribute ``lag_frames`` = L): each frame's
pose as the filter estimates it after frame k + L (the last L frames: after
the last frame), in the same conventions; in a run that diverged at frame
d, the frames from d - L on as estimated after frame d - 1, and NaN from d
on.

The head frame has the camera's axes at the first frame and its origin at
the rotation centre (root attribute ``centre_camera``, mm, in the first
frame's camera frame). Root attributes: the provenance of every HDF5 file,
``units_length = "mm"``, ``units_angle = "deg"``, plus ``focal_px``,
``principal_point`` (px), ``image_size`` (W, H), ``fixed_feature``,
``config`` (the resolved settings as JSON) and ``message``. Written
atomically.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.io.common import provenance

FORMAT = "hiatrack-head-ekf"
FORMAT_VERSION = 1
_ARRAYS = ("frames", "translation", "rotation", "beta", "alpha", "residual_px", "state_std",
           "status", "nis", "depth", "translation_state", "points_head", "anchor_frame")


@dataclasses.dataclass(frozen=True, eq=False)
class EkfFile:
    """An ekf.h5 read back (fields as in the table of this module)."""

    frames: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    beta: np.ndarray
    alpha: np.ndarray
    feature_ids: tuple
    residual_px: np.ndarray
    state_std: np.ndarray
    status: np.ndarray
    nis: np.ndarray
    depth: np.ndarray
    translation_state: np.ndarray
    points_head: np.ndarray
    anchor_frame: np.ndarray
    attrs: dict
    velocity: np.ndarray | None = None
    velocity_std: np.ndarray | None = None
    ray_offset: np.ndarray | None = None
    smoothed_translation: np.ndarray | None = None
    smoothed_rotation: np.ndarray | None = None
    smoothed_points_head: np.ndarray | None = None
    lagged_translation: np.ndarray | None = None
    lagged_rotation: np.ndarray | None = None

    def pose(self, frame: int, smoothed: bool = False, lagged: bool = False):
        """``(R, t)`` head -> camera at a frame number (of the smoothed
        track with ``smoothed``, of the fixed-lag one with ``lagged``)."""
        from hiatrack.geometry import quaternion_to_matrix

        rows = np.flatnonzero(self.frames == frame)
        if not len(rows):
            raise HiatrackError(f"frame {frame} is not in the EKF result "
                                f"({self.frames[0]}..{self.frames[-1]})")
        k = rows[0]
        if smoothed and lagged:
            raise HiatrackError("pose: ask for the smoothed or the lagged track, not both")
        if lagged:
            rotation, translation = self.lagged_tracks()
            return quaternion_to_matrix(rotation[k]), translation[k].copy()
        if smoothed:
            rotation, translation = self.smoothed_tracks()
            return quaternion_to_matrix(rotation[k]), translation[k].copy()
        return quaternion_to_matrix(self.rotation[k]), self.translation[k].copy()

    def smoothed_tracks(self):
        """``(rotation (T, 4), translation (T, 3))`` of the smoothed track.

        Raises
        ------
        HiatrackError
            When the file holds none (written without ``--smooth``, or the
            filter diverged).
        """
        if self.smoothed_rotation is None or self.smoothed_translation is None:
            why = self.attrs.get("smoothed_message", "written without --smooth")
            raise HiatrackError(f"the EKF result holds no smoothed track ({why})")
        return self.smoothed_rotation, self.smoothed_translation

    def lagged_tracks(self):
        """``(rotation (T, 4), translation (T, 3))`` of the fixed-lag
        smoothed track.

        Raises
        ------
        HiatrackError
            When the file holds none (written without ``--lag``).
        """
        if self.lagged_rotation is None or self.lagged_translation is None:
            raise HiatrackError("the EKF result holds no fixed-lag track (written without --lag)")
        return self.lagged_rotation, self.lagged_translation


def write_ekf(path: str | Path, result, feature_ids, *, focal_px: float, principal_point,
              image_size, fixed_feature: str, config_json: str | None = None,
              command: str | None = None, smoothed=None,
              smoothed_message: str | None = None) -> None:
    """Write an :class:`~hiatrack.sfm.ekf.EkfResult` atomically.

    Parameters
    ----------
    path : path
    result : EkfResult
        ``residual_px`` is taken from ``result.residual_px`` unless the
        result carries pixel residuals already scaled (see the action).
    feature_ids : sequence of N str
    focal_px : float
    principal_point : (2,) float, px
    image_size : (int, int)
    fixed_feature : str
    config_json : str, optional
    command : str, optional
    smoothed : SmoothResult, optional
        The batch smoothing of the track (``/smoothed_*``).
    smoothed_message : str, optional
        Root attribute ``smoothed_message`` (e.g. why there is none).
    """
    import h5py

    from hiatrack.io.atomic import atomic_path

    data = {
        "frames": np.asarray(result.frames, np.int64),
        "translation": result.translation, "rotation": result.rotation, "beta": result.beta,
        "alpha": result.alpha, "residual_px": result.residual_px,
        "state_std": result.state_std, "status": np.asarray(result.status, np.int8),
        "nis": result.nis, "depth": result.depth,
        "translation_state": result.translation_state, "points_head": result.points_head,
        "anchor_frame": np.asarray(result.anchor_frame, np.int64),
    }
    for name in ("velocity", "velocity_std", "ray_offset", "lagged_translation",
                 "lagged_rotation"):
        value = getattr(result, name, None)
        if value is not None and np.any(np.isfinite(value)):
            data[name] = np.asarray(value, np.float64)
    if smoothed is not None:
        data["smoothed_translation"] = np.asarray(smoothed.translation, np.float64)
        data["smoothed_rotation"] = np.asarray(smoothed.rotation, np.float64)
        data["smoothed_points_head"] = np.asarray(smoothed.points_head, np.float64)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            for key, value in provenance(FORMAT, FORMAT_VERSION, command).items():
                h5.attrs[key] = value
            h5.attrs["units_length"] = "mm"
            h5.attrs["units_angle"] = "deg"
            h5.attrs["focal_px"] = float(focal_px)
            h5.attrs["principal_point"] = np.asarray(principal_point, np.float64)
            h5.attrs["image_size"] = np.asarray(image_size, np.int64)
            h5.attrs["fixed_feature"] = str(fixed_feature)
            h5.attrs["centre_camera"] = np.asarray(result.centre_camera, np.float64)
            h5.attrs["message"] = str(result.message)
            if config_json is not None:
                h5.attrs["config"] = config_json
            if smoothed_message is not None:
                h5.attrs["smoothed_message"] = str(smoothed_message)
            if "lagged_rotation" in data:
                h5.attrs["lag_frames"] = int(result.lag_frames)
            for name, value in data.items():
                h5.create_dataset(name, data=value)
            h5.create_dataset("feature_ids", data=np.array([str(f) for f in feature_ids],
                                                           dtype=object),
                              dtype=h5py.string_dtype("utf-8"))
            h5["state_std"].attrs["columns"] = (
                "t_X mm, t_Y mm, t_Z*beta, omega_X rad, omega_Y rad, omega_Z rad, beta 1/mm, "
                "alpha_1..alpha_N mm")
            h5["status"].attrs["codes"] = "0 updated, 1 predicted only, 2 diverged, 3 start"
            if "velocity" in data:
                h5["velocity"].attrs["columns"] = (
                    "V_X mm, V_Y mm, V_Z mm, Omega_X rad, Omega_Y rad, Omega_Z rad (per frame)")


def read_ekf(path: str | Path) -> EkfFile:
    """Read an ekf.h5.

    Raises
    ------
    HiatrackError
        When the file is missing, not HDF5, not a head-EKF file or lacks a
        dataset.
    """
    from hiatrack.io.common import open_h5

    path = Path(path)
    with open_h5(path, FORMAT, "head EKF") as h5:
        missing = [k for k in (*_ARRAYS, "feature_ids") if k not in h5]
        if missing:
            raise HiatrackError(f"{path}: missing dataset(s) {', '.join(missing)}")
        arrays = {k: h5[k][()] for k in _ARRAYS}
        for k in ("velocity", "velocity_std", "ray_offset", "smoothed_translation",
                  "smoothed_rotation", "smoothed_points_head", "lagged_translation",
                  "lagged_rotation"):
            if k in h5:
                arrays[k] = h5[k][()]
        ids = tuple(k.decode() if isinstance(k, bytes) else str(k)
                    for k in h5["feature_ids"][()])
        attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in h5.attrs.items()}
    return EkfFile(feature_ids=ids, attrs=attrs, **arrays)
