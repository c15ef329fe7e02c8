"""Pose tracks in HDF5 (FORMATS.md, "Pose track"; ``format = "hiatrack-track"``).

| path | shape, type |
|---|---|
| ``/frames`` | (T,) int64 |
| ``/pose_names`` | (22,) str |
| ``/joint_names`` | (15,) str |
| ``/humans/<k>/pose`` | (T, 22) float64 |
| ``/humans/<k>/joints`` | (T, 15, 3) float64, mm |
| ``/humans/<k>/score`` | (T,) float64, px |
| ``/humans/<k>/status`` | (T,) int8: 0 tracked, 1 (re)initialized, 2 lost |
| ``/humans/<k>/evaluations`` | (T,) int64 |

Root attributes: the provenance of every HDF5 file (``format``,
``format_version``, ``hiatrack_version``, ``created``, ``command``,
``units_length = "mm"``, ``units_angle = "deg"``), plus ``calibration`` (TOML
text), ``model`` (JSON text) and ``fps`` where known.

:func:`write_track` writes a whole track atomically (a temporary file renamed
into place). :class:`TrackWriter` appends rows and flushes after each frame,
so an interrupted run keeps every finished frame and can resume. Strings are
variable-length UTF-8, as h5py, pandas and MATLAB read them.
"""

from __future__ import annotations

import dataclasses
import os
import uuid
from pathlib import Path

import numpy as np

from hiatrack.body.pose import JOINT_NAMES, N_POSE, POSE_NAMES
from hiatrack.errors import HiatrackError
from hiatrack.io.common import provenance

FORMAT = "hiatrack-track"
FORMAT_VERSION = 1
N_JOINTS = len(JOINT_NAMES)
STATUS_TRACKED, STATUS_INITIALIZED, STATUS_LOST = 0, 1, 2


@dataclasses.dataclass(frozen=True)
class Track:
    """A pose track read from HDF5.

    Attributes
    ----------
    frames : (T,) int64
    poses : (K, T, 22) float64, mm and degrees
    joints : (K, T, 15, 3) float64, mm, world
    score : (K, T) float64, px
    status : (K, T) int8
    evaluations : (K, T) int64
    attrs : dict
        Root attributes (``calibration``, ``model``, ``fps``, provenance).
    """

    frames: np.ndarray
    poses: np.ndarray
    joints: np.ndarray
    score: np.ndarray
    status: np.ndarray
    evaluations: np.ndarray
    attrs: dict

    @property
    def n_humans(self) -> int:
        return self.poses.shape[0]


def _defaults(n_humans, n_frames, score, status, evaluations):
    score = np.zeros((n_humans, n_frames)) if score is None else np.asarray(score, np.float64)
    status = (np.zeros((n_humans, n_frames), np.int8) if status is None
              else np.asarray(status, np.int8))
    evaluations = (np.zeros((n_humans, n_frames), np.int64) if evaluations is None
                   else np.asarray(evaluations, np.int64))
    return score, status, evaluations


def _root_attrs(h5, *, calibration_text, model_text, fps, command):
    for key, value in provenance(FORMAT, FORMAT_VERSION, command).items():
        h5.attrs[key] = value
    h5.attrs["units_length"] = "mm"
    h5.attrs["units_angle"] = "deg"
    if calibration_text is not None:
        h5.attrs["calibration"] = calibration_text
    if model_text is not None:
        h5.attrs["model"] = model_text
    if fps is not None:
        h5.attrs["fps"] = float(fps)


def _names(h5):
    import h5py

    dt = h5py.string_dtype("utf-8")
    h5.create_dataset("pose_names", data=np.array(POSE_NAMES, dtype=object), dtype=dt)
    h5.create_dataset("joint_names", data=np.array(JOINT_NAMES, dtype=object), dtype=dt)


def write_track(path: str | Path, frames, poses, joints, *, score=None, status=None,
                evaluations=None, calibration_text: str | None = None,
                model_text: str | None = None, fps: float | None = None,
                command: str | None = None) -> None:
    """Write a whole pose track atomically.

    Parameters
    ----------
    frames : (T,) int
    poses : (K, T, 22) float, mm and degrees
    joints : (K, T, 15, 3) float, mm
    score, status, evaluations : (K, T), optional
        Zeros when not given (e.g. ground truth).
    """
    import h5py

    frames = np.asarray(frames, np.int64)
    poses = np.asarray(poses, np.float64)
    joints = np.asarray(joints, np.float64)
    K, T = poses.shape[:2]
    if frames.shape != (T,) or poses.shape != (K, T, N_POSE) or joints.shape != (K, T,
                                                                                  N_JOINTS, 3):
        raise ValueError(f"inconsistent shapes: frames {frames.shape}, poses {poses.shape}, "
                         f"joints {joints.shape}")
    score, status, evaluations = _defaults(K, T, score, status, evaluations)
    for name, value in (("score", score), ("status", status), ("evaluations", evaluations)):
        if value.shape != (K, T):
            raise ValueError(f"inconsistent shapes: {name} {value.shape}, expected {(K, T)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with h5py.File(tmp, "w") as h5:
            _root_attrs(h5, calibration_text=calibration_text, model_text=model_text, fps=fps,
                        command=command)
            h5.create_dataset("frames", data=frames)
            _names(h5)
            for k in range(K):
                g = h5.create_group(f"humans/{k}")
                g.create_dataset("pose", data=poses[k])
                g.create_dataset("joints", data=joints[k])
                g.create_dataset("score", data=score[k])
                g.create_dataset("status", data=status[k])
                g.create_dataset("evaluations", data=evaluations[k])
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class TrackWriter:
    """Append a pose track frame by frame, flushing after every frame.

    Parameters
    ----------
    path : path
    n_humans : int
    calibration_text, model_text : str, optional
    fps : float, optional
    command : str, optional
    resume : bool
        Open an existing track and continue after its last frame (its number
        of humans must match); otherwise the file is created anew.
    """

    def __init__(self, path, n_humans: int, *, calibration_text=None, model_text=None,
                 fps=None, command=None, resume: bool = False):
        import h5py

        self.path = Path(path)
        self.n_humans = int(n_humans)
        if resume and self.path.exists():
            try:
                self._h5 = h5py.File(self.path, "a")
            except OSError as exc:
                raise HiatrackError(f"{self.path}: not an HDF5 file ({exc}); cannot resume") \
                    from None
            if self._h5.attrs.get("format") != FORMAT or "humans" not in self._h5:
                self._h5.close()
                raise HiatrackError(f"{self.path}: not a hiatrack track file; cannot resume")
            found = len(self._h5["humans"])
            if found != self.n_humans:
                self._h5.close()
                raise HiatrackError(f"{self.path}: holds {found} humans, not {self.n_humans}; "
                                    "cannot resume")
            self._truncate_to_complete_rows()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._h5 = h5py.File(self.path, "w")
            _root_attrs(self._h5, calibration_text=calibration_text, model_text=model_text,
                        fps=fps, command=command)
            self._h5.create_dataset("frames", shape=(0,), maxshape=(None,), dtype=np.int64,
                                    chunks=(256,))
            _names(self._h5)
            for k in range(self.n_humans):
                g = self._h5.create_group(f"humans/{k}")
                g.create_dataset("pose", shape=(0, N_POSE), maxshape=(None, N_POSE),
                                 dtype=np.float64, chunks=(64, N_POSE))
                g.create_dataset("joints", shape=(0, N_JOINTS, 3),
                                 maxshape=(None, N_JOINTS, 3), dtype=np.float64,
                                 chunks=(64, N_JOINTS, 3))
                for name, dtype in (("score", np.float64), ("status", np.int8),
                                    ("evaluations", np.int64)):
                    g.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype,
                                     chunks=(256,))
            self._h5.flush()

    def _truncate_to_complete_rows(self) -> None:
        # An append interrupted midway can leave some datasets one row longer
        # than /frames (which grows last): cut every dataset back to the
        # rows that were completed.
        h5 = self._h5
        datasets = [h5["frames"]] + [h5[f"humans/{k}/{name}"] for k in range(self.n_humans)
                                     for name in ("pose", "joints", "score", "status",
                                                  "evaluations")]
        n = min(ds.shape[0] for ds in datasets)
        for ds in datasets:
            if ds.shape[0] != n:
                ds.resize((n,) + ds.shape[1:])
        h5.flush()

    @property
    def frames_done(self) -> np.ndarray:
        """(T,) int64 frames already written."""
        return self._h5["frames"][()]

    def append(self, frame: int, poses, joints, *, score=None, status=None,
               evaluations=None) -> None:
        """Append one frame for every human and flush.

        Parameters
        ----------
        frame : int
        poses : (K, 22) float
        joints : (K, 15, 3) float
        score, status, evaluations : (K,), optional (zeros)
        """
        poses = np.asarray(poses, np.float64).reshape(self.n_humans, N_POSE)
        joints = np.asarray(joints, np.float64).reshape(self.n_humans, N_JOINTS, 3)
        score, status, evaluations = (a[:, 0] for a in _defaults(
            self.n_humans, 1,
            None if score is None else np.reshape(score, (-1, 1)),
            None if status is None else np.reshape(status, (-1, 1)),
            None if evaluations is None else np.reshape(evaluations, (-1, 1))))
        h5 = self._h5
        n = h5["frames"].shape[0]
        # Per-human rows first, /frames last: a row counts once /frames holds it.
        for k in range(self.n_humans):
            g = h5[f"humans/{k}"]
            for name, value in (("pose", poses[k]), ("joints", joints[k]), ("score", score[k]),
                                ("status", status[k]), ("evaluations", evaluations[k])):
                ds = g[name]
                ds.resize((n + 1,) + ds.shape[1:])
                ds[n] = value
        h5["frames"].resize((n + 1,))
        h5["frames"][n] = int(frame)
        h5.flush()

    def close(self) -> None:
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_track(path: str | Path) -> Track:
    """Load a pose track; errors name the file and the missing dataset."""
    from hiatrack.io.common import open_h5

    path = Path(path)
    with open_h5(path, FORMAT, "track") as h5:
        try:
            frames = h5["frames"][()].astype(np.int64)
            humans = h5["humans"]
            keys = sorted(humans, key=int)
            if [int(k) for k in keys] != list(range(len(keys))):
                raise HiatrackError(f"{path}: /humans must hold groups 0, 1, …")

            T = frames.shape[0]
            tails = {"pose": (N_POSE,), "joints": (N_JOINTS, 3)}

            def stack(name, dtype):
                rows = [humans[k][name][()] for k in keys]
                for k, row in zip(keys, rows):
                    if row.shape != (T,) + tails.get(name, ()):
                        raise HiatrackError(f"{path}: /humans/{k}/{name} has shape {row.shape}, "
                                            f"expected {(T,) + tails.get(name, ())}")
                if not rows:
                    return np.zeros((0, T) + tails.get(name, ()), dtype)
                return np.stack(rows).astype(dtype)

            poses = stack("pose", np.float64)
            joints = stack("joints", np.float64)
            score = stack("score", np.float64)
            status = stack("status", np.int8)
            evaluations = stack("evaluations", np.int64)
            names = [s.decode() if isinstance(s, bytes) else str(s)
                     for s in h5["pose_names"][()]]
        except KeyError as exc:
            raise HiatrackError(f"{path}: missing dataset ({exc})") from None
        if tuple(names) != POSE_NAMES:
            raise HiatrackError(f"{path}: /pose_names differ from FORMATS.md's pose vector")
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in h5.attrs.items()}
        attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in attrs.items()}
    return Track(frames, poses, joints, score, status, evaluations, attrs)
