"""Feature vectors for movement recognition, taken from pose tracks (§3.6).

A feature is a pose parameter (a name of
:data:`~hiatrack.body.pose.POSE_NAMES`, degrees or mm) or one coordinate of a
joint relative to the root (``"<joint>.<axis>"``, e.g. ``"l_wrist.z"``, mm,
world axes: the subject's position drops out, the heading does not). The
dissertation assumes "the feature values have been normalized in the [0, 1]
range"; :class:`FeatureSpec` holds the range ``[low, high]`` of every
feature, mapped to [0, 1]:

``"limits"`` (default)
    The joint limits of Table 3.1 (:data:`~hiatrack.body.limits.DEFAULT_LIMITS`)
    where they are finite; other angles (torso, hip abduction and twist)
    ``[-180, 180]`` degrees; joint coordinates ``[-1200, 1200]`` mm (an
    adult's reach from the torso centre); the root position, which has no
    natural range, the data range.
``"data"``
    The range of the training data (a feature that does not vary there keeps
    its ``"limits"`` range, so that noise is not blown up).

A template stores its ranges, and a stream is normalized with the
template's, so that both are on one scale; values outside the range are not
clipped.

Lost frames (track status 2, or a NaN feature) stay NaN: the matcher lets no
warping path use them (:mod:`hiatrack.recognition.dtw`). :func:`fill_gaps`
optionally bridges short gaps by linear interpolation first.
"""

from __future__ import annotations

import dataclasses
import fnmatch

import numpy as np

from hiatrack.body.limits import DEFAULT_LIMITS, JointLimits
from hiatrack.body.pose import JOINT_INDEX, JOINT_NAMES, POSE_INDEX, POSE_NAMES
from hiatrack.errors import HiatrackError

NORMALIZATIONS = ("limits", "data")
AXES = ("x", "y", "z")
#: Range of a joint coordinate relative to the root in ``"limits"`` mode, mm.
JOINT_RANGE_MM = 1200.0
#: Range of an angle without joint limits in ``"limits"`` mode, degrees.
ANGLE_RANGE_DEG = 180.0
_ROOT = ("root_x", "root_y", "root_z")
_TRACK_LOST = 2


def _split(patterns) -> list[str]:
    if patterns is None:
        return []
    if isinstance(patterns, str):
        patterns = [patterns]
    out = []
    for p in patterns:
        out += [q.strip() for q in str(p).split(",") if q.strip()]
    return out


def parameter_names(patterns) -> tuple[str, ...]:
    """Pose parameters named by globs.

    Parameters
    ----------
    patterns : str or sequence of str
        Comma-separated names or shell globs, e.g.
        ``"l_shoulder_*,l_elbow_flexion"``.

    Returns
    -------
    names : tuple of str
        In the order of the patterns, each glob's matches in pose-vector
        order, without repeats.

    Raises
    ------
    HiatrackError
        A pattern that matches no parameter (the message lists the valid
        names).
    """
    names: list[str] = []
    for pat in _split(patterns):
        hits = [n for n in POSE_NAMES if fnmatch.fnmatchcase(n, pat)]
        if not hits:
            raise HiatrackError(f"pose parameter {pat!r} matches nothing; valid names: "
                                f"{', '.join(POSE_NAMES)}")
        names += [n for n in hits if n not in names]
    return tuple(names)


def joint_feature_names(patterns) -> tuple[str, ...]:
    """Joint coordinates relative to the root, named by joint globs.

    Parameters
    ----------
    patterns : str or sequence of str
        Comma-separated joint names or globs (``"l_wrist,l_elbow"``,
        ``"*_wrist"``); a name may carry one axis (``"l_wrist.z"``).

    Returns
    -------
    names : tuple of str
        ``"<joint>.<axis>"`` in pattern order, joints in file order, axes
        x, y, z; the root (the origin) is never included by a glob.
    """
    names: list[str] = []
    for pat in _split(patterns):
        joint_pat, _, axis = pat.partition(".")
        if axis and axis not in AXES:
            raise HiatrackError(f"joint feature {pat!r}: axis must be x, y or z")
        if joint_pat == "root":
            raise HiatrackError("joint 'root' is the origin of the joint features; name "
                                "root_x, root_y, root_z as pose parameters instead")
        hits = [j for j in JOINT_NAMES if j != "root" and fnmatch.fnmatchcase(j, joint_pat)]
        if not hits:
            raise HiatrackError(f"joint {joint_pat!r} matches nothing; valid names: "
                                f"{', '.join(j for j in JOINT_NAMES if j != 'root')}")
        for j in hits:
            for a in ([axis] if axis else AXES):
                if f"{j}.{a}" not in names:
                    names.append(f"{j}.{a}")
    return tuple(names)


def _parse_feature(name: str):
    """("pose", index) or ("joint", joint index, axis index)."""
    if name in POSE_INDEX:
        return ("pose", POSE_INDEX[name])
    joint, _, axis = name.partition(".")
    if joint in JOINT_INDEX and joint != "root" and axis in AXES:
        return ("joint", JOINT_INDEX[joint], AXES.index(axis))
    raise HiatrackError(f"unknown feature {name!r}: neither a pose parameter "
                        f"({', '.join(POSE_NAMES)}) nor <joint>.<x|y|z>")


def raw_features(names, poses: np.ndarray, joints: np.ndarray | None = None) -> np.ndarray:
    """Feature values before normalization.

    Parameters
    ----------
    names : sequence of str
        Pose parameters and ``"<joint>.<axis>"`` names.
    poses : (T, 22) float64, mm and degrees
    joints : (T, 15, 3) float64, mm, world; needed for joint features

    Returns
    -------
    values : (T, k) float64, degrees or mm; NaN where the input is NaN
    """
    poses = np.asarray(poses, dtype=np.float64)
    T = poses.shape[0]
    out = np.empty((T, len(names)))
    for c, name in enumerate(names):
        kind = _parse_feature(name)
        if kind[0] == "pose":
            out[:, c] = poses[:, kind[1]]
        else:
            if joints is None:
                raise HiatrackError(f"feature {name}: the track holds no joint positions")
            joints = np.asarray(joints, dtype=np.float64)
            out[:, c] = joints[:, kind[1], kind[2]] - joints[:, JOINT_INDEX["root"], kind[2]]
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class FeatureSpec:
    """Which features, and the range of each that maps to [0, 1].

    Attributes
    ----------
    names : tuple of str
        k feature names (pose parameters, ``"<joint>.<axis>"``).
    low, high : (k,) float64
        Range of each feature (degrees or mm), ``low < high``.
    normalization : str
        How the ranges were chosen (``"limits"``, ``"data"``), for the record.
    """

    names: tuple
    low: np.ndarray
    high: np.ndarray
    normalization: str = "limits"

    def __post_init__(self):
        names = tuple(str(n) for n in self.names)
        if not names:
            raise HiatrackError("no features selected (give --params and/or --joints)")
        if len(set(names)) != len(names):
            raise HiatrackError(f"feature names repeat: {', '.join(names)}")
        for n in names:
            _parse_feature(n)
        low = np.array(self.low, dtype=np.float64).reshape(-1)
        high = np.array(self.high, dtype=np.float64).reshape(-1)
        if low.shape != (len(names),) or high.shape != (len(names),):
            raise HiatrackError(f"feature ranges must hold {len(names)} values each")
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise HiatrackError("feature ranges must be finite with low < high")
        low.setflags(write=False)
        high.setflags(write=False)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @property
    def k(self) -> int:
        return len(self.names)

    def normalize(self, values: np.ndarray) -> np.ndarray:
        """(T, k) raw values to ``(v - low) / (high - low)``."""
        return (np.asarray(values, dtype=np.float64) - self.low) / (self.high - self.low)

    def extract(self, poses: np.ndarray, joints: np.ndarray | None = None) -> np.ndarray:
        """Normalized features of every frame, (T, k) float64 (NaN kept)."""
        return self.normalize(raw_features(self.names, poses, joints))


def limit_range(name: str, limits: JointLimits = DEFAULT_LIMITS):
    """The ``"limits"`` range of one feature, or None (root position)."""
    kind = _parse_feature(name)
    if kind[0] == "joint":
        return -JOINT_RANGE_MM, JOINT_RANGE_MM
    if name in _ROOT:
        return None
    lim = limits[name]
    if np.isfinite(lim.low) and np.isfinite(lim.high) and lim.high > lim.low:
        return float(lim.low), float(lim.high)
    return -ANGLE_RANGE_DEG, ANGLE_RANGE_DEG


def make_feature_spec(names, *, normalization: str = "limits", training=None,
                      limits: JointLimits = DEFAULT_LIMITS) -> FeatureSpec:
    """The ranges of the named features.

    Parameters
    ----------
    names : sequence of str
    normalization : {"limits", "data"}
    training : (T, k) float64, optional
        Raw feature values of the training data (NaN rows ignored); needed
        for ``"data"`` and for the root position.
    limits : JointLimits

    Returns
    -------
    FeatureSpec
    """
    if normalization not in NORMALIZATIONS:
        raise HiatrackError(f"normalization must be one of {', '.join(NORMALIZATIONS)}, got "
                            f"{normalization!r}")
    names = tuple(names)
    low, high = np.empty(len(names)), np.empty(len(names))
    valid = None
    if training is not None:
        training = np.asarray(training, dtype=np.float64)
        valid = training[~np.isnan(training).any(axis=1)]
    for c, name in enumerate(names):
        fixed = limit_range(name, limits)
        data = None
        if valid is not None and len(valid):
            lo, hi = float(valid[:, c].min()), float(valid[:, c].max())
            if hi - lo > 1e-9 * max(1.0, abs(lo), abs(hi)):
                data = (lo, hi)
        if normalization == "data" and data is not None:
            low[c], high[c] = data
        elif fixed is not None:
            low[c], high[c] = fixed
        elif data is not None:
            low[c], high[c] = data
        elif valid is not None and len(valid):      # a constant root coordinate
            low[c], high[c] = valid[0, c] - 500.0, valid[0, c] + 500.0
        else:
            raise HiatrackError(f"feature {name}: no range (the root position needs "
                                "training data)")
    return FeatureSpec(names, low, high, normalization)


def lost_frames(features: np.ndarray, status: np.ndarray | None = None) -> np.ndarray:
    """Frames no warping path may use: a NaN feature, or track status 2.

    Parameters
    ----------
    features : (T, k) float64
    status : (T,) int, optional
        Track status (0 tracked, 1 (re)initialized, 2 lost).

    Returns
    -------
    lost : (T,) bool
    """
    lost = np.isnan(np.asarray(features, dtype=np.float64)).any(axis=1)
    if status is not None:
        lost |= np.asarray(status) == _TRACK_LOST
    return lost


def fill_gaps(features: np.ndarray, lost: np.ndarray, max_gap: int) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Bridge runs of at most ``max_gap`` lost frames by linear interpolation
    between the frames on either side; longer runs, and runs at either end,
    stay lost.

    Parameters
    ----------
    features : (T, k) float64
    lost : (T,) bool
    max_gap : int >= 0

    Returns
    -------
    features : (T, k) float64
        NaN in every frame still lost.
    lost : (T,) bool
    """
    x = np.array(features, dtype=np.float64)
    lost = np.array(lost, dtype=bool)
    T = len(lost)
    t = 0
    while t < T:
        if not lost[t]:
            t += 1
            continue
        u = t
        while u < T and lost[u]:
            u += 1
        if 0 < t and u < T and u - t <= max_gap:
            a, b = x[t - 1], x[u]
            frac = (np.arange(t, u) - (t - 1))[:, None] / (u - (t - 1))
            x[t:u] = a + frac * (b - a)
            lost[t:u] = False
        t = u
    x[lost] = np.nan
    return x, lost
