"""The articulated body model of §3.3: tapered super-quadric parts
(:mod:`~hiatrack.body.superquadric`), Z-Y-Z Euler angles
(:mod:`~hiatrack.body.euler`), pose and joint names
(:mod:`~hiatrack.body.pose`), the joint-limit table of Table 3.1
(:mod:`~hiatrack.body.limits`) and :class:`~hiatrack.body.model.BodyModel` with
its forward kinematics (eq. 3.1–3.4)."""

from hiatrack.body.limits import DEFAULT_LIMITS, JointLimits
from hiatrack.body.model import BodyModel, Kinematics, Skeleton, default_model
from hiatrack.body.pose import (
    JOINT_NAMES,
    PART_LABELS,
    PART_NAMES,
    POSE_NAMES,
    UNIT_NAMES,
    UNIT_OF_PART,
    pose_from_dict,
    rest_pose,
)
from hiatrack.body.superquadric import SuperQuadric

__all__ = [
    "DEFAULT_LIMITS", "JOINT_NAMES", "PART_LABELS", "PART_NAMES", "POSE_NAMES", "UNIT_NAMES",
    "UNIT_OF_PART", "BodyModel", "JointLimits", "Kinematics", "Skeleton", "SuperQuadric",
    "default_model", "pose_from_dict", "rest_pose",
]
