"""Names of the pose vector, the joints, the body parts and the body units.

The orders are the contract of FORMATS.md: the 22-parameter pose vector of
eq. 3.4 (lengths in mm, angles in degrees), the 15 joints of a pose track,
and the part label values of acquisition label images.
"""

from __future__ import annotations

import numpy as np

from hiatrack.errors import HiatrackError

#: The pose vector of eq. 3.4, in file order (FORMATS.md).
POSE_NAMES: tuple[str, ...] = (
    "root_x", "root_y", "root_z",
    "torso_elevation", "torso_abduction", "torso_twist",
    "l_shoulder_elevation", "l_shoulder_abduction", "l_shoulder_twist", "l_elbow_flexion",
    "r_shoulder_elevation", "r_shoulder_abduction", "r_shoulder_twist", "r_elbow_flexion",
    "l_hip_elevation", "l_hip_abduction", "l_hip_twist", "l_knee_flexion",
    "r_hip_elevation", "r_hip_abduction", "r_hip_twist", "r_knee_flexion",
)
POSE_INDEX = {name: i for i, name in enumerate(POSE_NAMES)}
N_POSE = len(POSE_NAMES)

#: Joints of a pose track, in file order (FORMATS.md).
JOINT_NAMES: tuple[str, ...] = (
    "root", "neck", "head",
    "l_shoulder", "l_elbow", "l_wrist",
    "r_shoulder", "r_elbow", "r_wrist",
    "l_hip", "l_knee", "l_ankle",
    "r_hip", "r_knee", "r_ankle",
)
JOINT_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}

#: Body parts in label order: ``PART_NAMES[k]`` has label value ``k + 1`` in
#: acquisition label images and synthesized label images (0 is background).
PART_NAMES: tuple[str, ...] = (
    "head", "neck", "torso",
    "l_upper_arm", "l_lower_arm", "r_upper_arm", "r_lower_arm",
    "l_upper_leg", "l_lower_leg", "r_upper_leg", "r_lower_leg",
)
PART_LABELS = {name: k + 1 for k, name in enumerate(PART_NAMES)}
N_PARTS = len(PART_NAMES)

#: A display colour per part (RGB, 0-255), PART_NAMES order: the left and
#: right limbs, and the upper and lower part of each, in contrasting colours.
#: Used by mesh export, overlays and shaded renderings.
PART_COLORS_RGB: tuple[tuple[int, int, int], ...] = (
    (255, 215, 0),    # head: gold
    (255, 140, 0),    # neck: orange
    (70, 130, 180),   # torso: steel blue
    (220, 20, 60),    # l_upper_arm: crimson
    (255, 105, 180),  # l_lower_arm: pink
    (34, 139, 34),    # r_upper_arm: forest green
    (144, 238, 144),  # r_lower_arm: light green
    (138, 43, 226),   # l_upper_leg: violet
    (186, 150, 255),  # l_lower_leg: lavender
    (0, 139, 139),    # r_upper_leg: dark cyan
    (64, 224, 208),   # r_lower_leg: turquoise
)

#: The shape of each part in ``model.json`` (left and right limbs share one).
SHAPE_OF_PART = {
    "head": "head", "neck": "neck", "torso": "torso",
    "l_upper_arm": "upper_arm", "r_upper_arm": "upper_arm",
    "l_lower_arm": "lower_arm", "r_lower_arm": "lower_arm",
    "l_upper_leg": "upper_leg", "r_upper_leg": "upper_leg",
    "l_lower_leg": "lower_leg", "r_lower_leg": "lower_leg",
}
SHAPE_NAMES: tuple[str, ...] = ("head", "neck", "torso", "upper_arm", "lower_arm",
                                "upper_leg", "lower_leg")

#: The body units of §3.5, matched separately during the decomposed search.
UNIT_NAMES: tuple[str, ...] = ("torso_head", "l_arm", "r_arm", "l_leg", "r_leg")
UNIT_OF_PART = {
    "head": "torso_head", "neck": "torso_head", "torso": "torso_head",
    "l_upper_arm": "l_arm", "l_lower_arm": "l_arm",
    "r_upper_arm": "r_arm", "r_lower_arm": "r_arm",
    "l_upper_leg": "l_leg", "l_lower_leg": "l_leg",
    "r_upper_leg": "r_leg", "r_lower_leg": "r_leg",
}
#: ``UNIT_INDEX_OF_PART[k]`` is the unit index of part ``PART_NAMES[k]``.
UNIT_INDEX_OF_PART = np.array([UNIT_NAMES.index(UNIT_OF_PART[p]) for p in PART_NAMES])

#: Pose parameters that move each unit's parts (the root and torso move all).
UNIT_PARAMETERS = {
    "torso_head": POSE_NAMES[0:6],
    "l_arm": POSE_NAMES[6:10],
    "r_arm": POSE_NAMES[10:14],
    "l_leg": POSE_NAMES[14:18],
    "r_leg": POSE_NAMES[18:22],
}


def rest_pose(root_mm=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The rest pose (every angle zero: upright, facing +x, arms hanging,
    legs straight) with the torso centre at ``root_mm``.

    Returns
    -------
    pose : (22,) float64
    """
    pose = np.zeros(N_POSE)
    pose[:3] = root_mm
    return pose


def pose_from_dict(values: dict, base=None, *, source: str = "pose") -> np.ndarray:
    """A pose vector from ``{name: value}``; names not given keep ``base``
    (default the rest pose at the origin). Unknown names are an error naming
    them and ``source``."""
    pose = rest_pose() if base is None else np.array(base, dtype=np.float64)
    if pose.shape != (N_POSE,):
        raise ValueError(f"base pose must have shape ({N_POSE},), got {pose.shape}")
    unknown = sorted(set(values) - set(POSE_NAMES))
    if unknown:
        raise HiatrackError(f"{source}: unknown pose parameter(s) {', '.join(unknown)}; "
                            f"known: {', '.join(POSE_NAMES)}")
    for name, value in values.items():
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = None
        if number is None or isinstance(value, bool) or not np.isfinite(number):
            raise HiatrackError(f"{source}: {name} must be a finite number, got {value!r}")
        pose[POSE_INDEX[name]] = number
    return pose


def parse_pose_option(text: str, *, base=None, source: str = "--pose") -> np.ndarray:
    """A pose from a command-line string: either 22 comma-separated numbers
    in FORMATS.md order, or ``name=value`` pairs separated by commas (the
    others from ``base``, default the rest pose at the origin)."""
    text = text.strip()
    items = [s.strip() for s in text.split(",") if s.strip()]
    if items and all("=" in s for s in items):
        values = {}
        for s in items:
            name, value = (x.strip() for x in s.split("=", 1))
            if name in values:
                raise HiatrackError(f"{source}: {name} is given twice")
            values[name] = value
        return pose_from_dict(values, base, source=source)
    try:
        numbers = [float(s) for s in items]
    except ValueError:
        raise HiatrackError(f"{source}: expected 22 numbers or name=value pairs, "
                            f"got {text!r}") from None
    if len(numbers) != N_POSE:
        raise HiatrackError(f"{source}: expected {N_POSE} numbers, got {len(numbers)}")
    if not np.all(np.isfinite(numbers)):
        raise HiatrackError(f"{source}: every number must be finite")
    return np.array(numbers)
