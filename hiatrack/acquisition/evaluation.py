"""Measures of an acquired model against the true one (tests, experiments).

* :func:`segment_lengths`: the body's segments (mm): the four limb lengths,
  the torso (neck joint to the hips' height), the neck joint to the head
  centre, the shoulder and the hip breadth (between the left and right
  joints).
* :func:`model_volume`: total volume (mm³) of the parts' closed meshes
  (overlaps counted in each part, the same way for both models).
* :func:`part_ious`: per part, the intersection over union of the part's
  visible region in two label images (a held-back view of the true model
  in its pose and of the acquired model in its estimated pose).
"""

from __future__ import annotations

import numpy as np

from hiatrack.body.pose import PART_NAMES


def segment_lengths(model) -> dict:
    """``{segment: length mm}`` (module docstring)."""
    sk = model.skeleton
    return {
        "upper_arm": sk.upper_arm_length, "lower_arm": sk.lower_arm_length,
        "upper_leg": sk.upper_leg_length, "lower_leg": sk.lower_leg_length,
        "torso": float(sk.neck[2] - sk.hip[2]), "neck_head": float(sk.head[2]),
        "shoulders": float(2 * sk.shoulder[1]), "hips": float(2 * sk.hip[1]),
    }


def model_volume(model, n_u: int = 33, n_v: int = 64) -> float:
    """Sum of the part meshes' enclosed volumes (mm³), every part counted
    (left and right limbs twice)."""
    total = 0.0
    for shape in model.part_shapes:
        v, f = shape.mesh_arrays(n_u, n_v)
        tri = v[f]
        total += float(np.einsum("ij,ij->i", tri[:, 0],
                                 np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)
    return total


def part_ious(labels_true: np.ndarray, labels_fit: np.ndarray) -> dict:
    """``{part: IoU}`` of each part's region in two label images; parts
    absent from both are left out."""
    out = {}
    for k, name in enumerate(PART_NAMES):
        a, b = labels_true == k + 1, labels_fit == k + 1
        union = int((a | b).sum())
        if union:
            out[name] = int((a & b).sum()) / union
    return out
