"""Body meshes as ``.glb``, ``.ply`` or ``.obj`` files (through trimesh).

Vertices are world coordinates in mm (FORMATS.md), faces keep their part's
colour (``.glb`` and ``.ply`` as face colours; ``.obj`` as vertex colours,
which most viewers read). Files are written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import write_bytes_atomic

MESH_SUFFIXES = (".glb", ".ply", ".obj")


def write_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray,
               face_colors_rgb: np.ndarray | None = None) -> None:
    """Write a triangle mesh; the format follows the suffix.

    Parameters
    ----------
    vertices : (V, 3) float, mm
    faces : (F, 3) int
    face_colors_rgb : (F, 3) uint8, optional
    """
    import trimesh

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise HiatrackError(f"{path}: mesh format must be one of {', '.join(MESH_SUFFIXES)}")
    mesh = trimesh.Trimesh(vertices=np.asarray(vertices, np.float64),
                           faces=np.asarray(faces, np.int64), process=False)
    if face_colors_rgb is not None:
        rgba = np.concatenate([np.asarray(face_colors_rgb, np.uint8),
                               np.full((len(faces), 1), 255, np.uint8)], axis=1)
        if suffix == ".obj":
            # OBJ has no face colours: every vertex takes the colour of a face
            # using it (a body part's vertices belong to that part only).
            vertex_rgba = np.zeros((len(vertices), 4), np.uint8)
            vertex_rgba[np.asarray(faces).ravel()] = np.repeat(rgba, 3, axis=0)
            mesh.visual.vertex_colors = vertex_rgba
        else:
            mesh.visual.face_colors = rgba
    data = mesh.export(file_type=suffix[1:])
    if isinstance(data, str):
        data = data.encode("utf-8")
    write_bytes_atomic(path, data)
