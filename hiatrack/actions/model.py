"""Load–call–save of ``hiatrack model``: export a posed body mesh, write the
default model."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hiatrack.body import default_model
from hiatrack.body.limits import DEFAULT_LIMITS
from hiatrack.body.pose import PART_COLORS_RGB, POSE_NAMES, parse_pose_option, rest_pose
from hiatrack.errors import HiatrackError
from hiatrack.io.mesh import MESH_SUFFIXES, write_mesh
from hiatrack.io.model_json import read_model, write_model


def load_model(source: str | Path):
    """``"default"`` or the path of a model.json."""
    return default_model() if str(source) == "default" else read_model(source)


def export_mesh(model_source, output: Path, *, pose_text: str | None = None,
                resolution: tuple[int, int] = (17, 24), check_limits: bool = True) -> dict:
    """Write the posed model as a mesh; returns a summary."""
    output = Path(output)
    if output.suffix.lower() not in MESH_SUFFIXES:
        raise HiatrackError(f"{output}: mesh format must be one of {', '.join(MESH_SUFFIXES)}")
    model = load_model(model_source)
    base = rest_pose((0.0, 0.0, model.standing_root_z()))
    pose = base if pose_text is None else parse_pose_option(pose_text, base=base)
    if check_limits and not DEFAULT_LIMITS.contains(pose):
        bad = [n for n, v, lo, hi in zip(POSE_NAMES, pose, DEFAULT_LIMITS.lower,
                                         DEFAULT_LIMITS.upper) if not lo <= v <= hi]
        raise HiatrackError(f"--pose: outside the joint limits of Table 3.1: {', '.join(bad)} "
                            "(--no-limits to export anyway)")
    vertices, faces, part_of_face = model.mesh_arrays(pose, *resolution)
    write_mesh(output, vertices, faces, np.array(PART_COLORS_RGB, np.uint8)[part_of_face])
    return {"vertices": len(vertices), "faces": len(faces), "pose": pose}


def write_default_model(output: Path) -> None:
    write_model(output, default_model())
