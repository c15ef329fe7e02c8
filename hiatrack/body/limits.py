"""The joint-angle limits of Table 3.1, as a typed table for the search.

A state whose pose falls outside the limits is "physically impossible" and
is dismissed by the search before synthesis (§3.4, Search).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hiatrack.body.pose import N_POSE, POSE_INDEX, POSE_NAMES
from hiatrack.errors import HiatrackError


@dataclasses.dataclass(frozen=True)
class JointLimit:
    """The closed range ``[low, high]`` (degrees, or mm for the root) of one
    pose parameter; ``-inf``/``inf`` where unbounded."""

    name: str
    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self):
        if self.name not in POSE_INDEX:
            raise HiatrackError(f"joint limits: unknown pose parameter {self.name!r}")
        if not self.low <= self.high:
            raise HiatrackError(f"joint limits: {self.name}: low {self.low} > high {self.high}")


@dataclasses.dataclass(frozen=True)
class JointLimits:
    """Limits of every pose parameter, in pose-vector order.

    Attributes
    ----------
    limits : tuple of JointLimit, length 22
        One per entry of :data:`~hiatrack.body.pose.POSE_NAMES`.
    """

    limits: tuple[JointLimit, ...]

    def __post_init__(self):
        names = tuple(lim.name for lim in self.limits)
        if names != POSE_NAMES:
            raise HiatrackError("joint limits must list every pose parameter in pose order")

    @classmethod
    def from_ranges(cls, ranges: dict) -> JointLimits:
        """Limits from ``{name: (low, high)}`` (``None`` for unbounded);
        parameters not named are unbounded."""
        unknown = sorted(set(ranges) - set(POSE_NAMES))
        if unknown:
            raise HiatrackError(f"joint limits: unknown pose parameter(s) {', '.join(unknown)}")
        out = []
        for name in POSE_NAMES:
            low, high = ranges.get(name, (None, None))
            out.append(JointLimit(name, -math.inf if low is None else float(low),
                                  math.inf if high is None else float(high)))
        return cls(tuple(out))

    @property
    def lower(self) -> np.ndarray:
        """(22,) float64 lower bounds."""
        return np.array([lim.low for lim in self.limits])

    @property
    def upper(self) -> np.ndarray:
        """(22,) float64 upper bounds."""
        return np.array([lim.high for lim in self.limits])

    def __getitem__(self, name: str) -> JointLimit:
        if name not in POSE_INDEX:
            raise HiatrackError(f"joint limits: unknown pose parameter {name!r}")
        return self.limits[POSE_INDEX[name]]

    def contains(self, poses: np.ndarray) -> np.ndarray:
        """Whether poses lie within the limits (bounds included).

        Parameters
        ----------
        poses : (*, 22) float

        Returns
        -------
        inside : (*,) bool
        """
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape[-1] != N_POSE:
            raise ValueError(f"poses must have shape (*, {N_POSE}), got {poses.shape}")
        return np.all((poses >= self.lower) & (poses <= self.upper), axis=-1)

    def clip(self, poses: np.ndarray) -> np.ndarray:
        """Poses with every parameter clipped into its range, (*, 22)."""
        return np.clip(np.asarray(poses, dtype=np.float64), self.lower, self.upper)


def _table_3_1() -> JointLimits:
    # Table 3.1 prints the twist range as "90 .. -90"; read as -90 .. 90.
    ranges = {}
    for side in ("l", "r"):
        ranges[f"{side}_shoulder_elevation"] = (0.0, 180.0)
        ranges[f"{side}_shoulder_abduction"] = (-45.0, 180.0)
        ranges[f"{side}_shoulder_twist"] = (-90.0, 90.0)
        ranges[f"{side}_elbow_flexion"] = (0.0, 145.0)
        ranges[f"{side}_hip_elevation"] = (0.0, 145.0)
        ranges[f"{side}_knee_flexion"] = (0.0, 145.0)
    return JointLimits.from_ranges(ranges)


#: Table 3.1 of the dissertation; root, torso, hip abduction and twist free.
DEFAULT_LIMITS = _table_3_1()
