"""Head models and synthetic head ground truth in HDF5.

Head model (``format = "hiatrack-head-model"``, written by
``hiatrack head-ekf warp``):

| path | shape, type | |
|---|---|---|
| ``/vertices`` | (V, 3) float64, mm | frontal view's camera frame (warped) |
| ``/faces`` | (F, 3) int64 | outward counter-clockwise |
| ``/landmark_names`` | (L,) str | |
| ``/landmark_vertices`` | (L,) int64 | vertex index of each landmark |
| ``/vertex_colors`` | (V, 3) uint8 RGB | optional: texture sampled from the frontal image |

Root attributes: provenance, ``frame`` (the frontal view's frame number, -1
if unknown), ``depth_mm`` (Z0), ``z_scale`` (eye-distance ratio).

Head truth (``format = "hiatrack-head-truth"``, ``hiatrack synth head``'s
``ground_truth/truth.h5``):

| path | shape, type | |
|---|---|---|
| ``/frames`` | (T,) int64 | |
| ``/rotation`` | (T, 4) float64 | head -> camera, quaternion ``(w, x, y, z)`` |
| ``/translation`` | (T, 3) float64, mm | head centre in the camera frame |
| ``/feature_ids`` | (N,) str | |
| ``/feature_names`` | (N,) str | |
| ``/points_head`` | (N, 3) float64, mm | features in the head frame |
| ``/uv_true`` | (T, N, 2) float64, px | exact projections |
| ``/visible`` | (T, N) int8 | |
| ``/mesh_vertices``, ``/mesh_faces`` | | the subject's head, head frame |

Root attributes: provenance, ``focal_px``, ``principal_point``,
``image_size``, ``noise_px``, ``frontal_frame``, ``seed``, ``spec`` (JSON).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.io.common import provenance

MODEL_FORMAT = "hiatrack-head-model"
TRUTH_FORMAT = "hiatrack-head-truth"
FORMAT_VERSION = 1


def _strings(h5, name, values):
    import h5py

    h5.create_dataset(name, data=np.array([str(v) for v in values], dtype=object),
                      dtype=h5py.string_dtype("utf-8"))


def _read_strings(ds) -> tuple:
    return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in ds[()])


def _attrs(h5) -> dict:
    return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in h5.attrs.items()}


@dataclass(frozen=True, eq=False)
class HeadModelFile:
    """A head model read back.

    Attributes
    ----------
    mesh : HeadMesh
    vertex_colors : (V, 3) uint8 or None
    attrs : dict
    """

    mesh: object
    vertex_colors: np.ndarray | None
    attrs: dict


def write_head_model(path, mesh, *, vertex_colors=None, frame: int = -1,
                     depth_mm: float = float("nan"), z_scale: float = float("nan"),
                     command: str | None = None) -> None:
    """Write a :class:`~hiatrack.head.shape.HeadMesh` atomically."""
    import h5py

    from hiatrack.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            for key, value in provenance(MODEL_FORMAT, FORMAT_VERSION, command).items():
                h5.attrs[key] = value
            h5.attrs["units_length"] = "mm"
            h5.attrs["frame"] = int(frame)
            h5.attrs["depth_mm"] = float(depth_mm)
            h5.attrs["z_scale"] = float(z_scale)
            h5.create_dataset("vertices", data=np.asarray(mesh.vertices, np.float64))
            h5.create_dataset("faces", data=np.asarray(mesh.faces, np.int64))
            _strings(h5, "landmark_names", list(mesh.landmarks))
            h5.create_dataset("landmark_vertices",
                              data=np.array(list(mesh.landmarks.values()), np.int64))
            if vertex_colors is not None:
                h5.create_dataset("vertex_colors", data=np.asarray(vertex_colors, np.uint8))


def read_head_model(path) -> HeadModelFile:
    """Read a head model file (:class:`HiatrackError` naming the file when
    it is missing or not one)."""
    from hiatrack.head.shape import HeadMesh
    from hiatrack.io.common import open_h5

    path = Path(path)
    with open_h5(path, MODEL_FORMAT, "head model") as h5:
        missing = [k for k in ("vertices", "faces", "landmark_names", "landmark_vertices")
                   if k not in h5]
        if missing:
            raise HiatrackError(f"{path}: missing dataset(s) {', '.join(missing)}")
        mesh = HeadMesh(h5["vertices"][()], h5["faces"][()],
                        dict(zip(_read_strings(h5["landmark_names"]),
                                 (int(i) for i in h5["landmark_vertices"][()]))))
        colors = h5["vertex_colors"][()] if "vertex_colors" in h5 else None
        return HeadModelFile(mesh, colors, _attrs(h5))


@dataclass(frozen=True, eq=False)
class HeadTruth:
    """A synthetic head sequence's ground truth read back (see the table)."""

    frames: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    feature_ids: tuple
    feature_names: tuple
    points_head: np.ndarray
    uv_true: np.ndarray
    visible: np.ndarray
    mesh_vertices: np.ndarray
    mesh_faces: np.ndarray
    attrs: dict


def write_head_truth(path, seq, *, seed: int, spec_json: str,
                     command: str | None = None) -> None:
    """Write a :class:`~hiatrack.synth.head.HeadSequence`'s truth atomically."""
    import h5py

    from hiatrack.geometry import matrix_to_quaternion
    from hiatrack.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            for key, value in provenance(TRUTH_FORMAT, FORMAT_VERSION, command).items():
                h5.attrs[key] = value
            h5.attrs["units_length"] = "mm"
            h5.attrs["units_angle"] = "deg"
            h5.attrs["focal_px"] = float(seq.spec.focal_px)
            h5.attrs["principal_point"] = seq.spec.principal_point
            h5.attrs["image_size"] = np.asarray(seq.spec.size, np.int64)
            h5.attrs["noise_px"] = float(seq.spec.noise_px)
            h5.attrs["frontal_frame"] = int(seq.frontal_frame)
            h5.attrs["seed"] = int(seed)
            h5.attrs["spec"] = spec_json
            h5.create_dataset("frames", data=np.arange(seq.n_frames, dtype=np.int64))
            h5.create_dataset("rotation", data=matrix_to_quaternion(seq.rotation))
            h5.create_dataset("translation", data=seq.translation)
            _strings(h5, "feature_ids", range(len(seq.feature_names)))
            _strings(h5, "feature_names", seq.feature_names)
            h5.create_dataset("points_head", data=seq.points_head)
            h5.create_dataset("uv_true", data=seq.uv_true)
            h5.create_dataset("visible", data=seq.visible.astype(np.int8))
            h5.create_dataset("mesh_vertices", data=seq.mesh.vertices)
            h5.create_dataset("mesh_faces", data=seq.mesh.faces)


def read_head_truth(path) -> HeadTruth:
    """Read ``ground_truth/truth.h5`` of ``hiatrack synth head``."""
    from hiatrack.io.common import open_h5

    path = Path(path)
    with open_h5(path, TRUTH_FORMAT, "head truth") as h5:
        return HeadTruth(
            frames=h5["frames"][()], rotation=h5["rotation"][()],
            translation=h5["translation"][()], feature_ids=_read_strings(h5["feature_ids"]),
            feature_names=_read_strings(h5["feature_names"]),
            points_head=h5["points_head"][()], uv_true=h5["uv_true"][()],
            visible=h5["visible"][()].astype(bool), mesh_vertices=h5["mesh_vertices"][()],
            mesh_faces=h5["mesh_faces"][()], attrs=_attrs(h5))
