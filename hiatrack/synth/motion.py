"""Motions for synthetic recordings: key poses interpolated per parameter,
and the built-in sequences of the dissertation's experiments (§3.7).

A :class:`Motion` is a frame rate, a number of frames and one
:class:`PersonMotion` per person. A person's motion is a list of
:class:`MotionKey`\\ s: a frame index and the pose parameters (names of
:data:`~hiatrack.body.POSE_NAMES`, mm and degrees) that the key sets. A key
sets only the parameters it names; the others carry over from the previous
key, and the first key starts from the rest pose standing on the floor
(root ``(0, 0, model.standing_root_z())``, every angle 0). Between keys each
parameter is interpolated on its own, either linearly or with the monotone
piecewise-cubic Hermite interpolant of Fritsch and Carlson (1980, the
``PchipInterpolator`` of SciPy): C1, exact at the keys, and never
overshooting its keys, so a motion whose keys lie within the joint limits
stays within them. Before the first key and after the last, the pose is
held. The file form is ``docs/motions.md``
(:mod:`hiatrack.io.motion_toml`).

The Z-Y-Z Euler angles of the limbs (eq. 3.3) are singular when a limb
hangs straight down (elevation 0): a leg swinging forward and backward
through the vertical would flip its abduction between +90 and -90 degrees.
The built-in motions avoid it by giving legs and arms a small constant
sideways component and computing the angles from the desired limb direction
(:func:`limb_angles`, :func:`limb_euler`), so the abduction sweeps
continuously through 0.

Built-ins (:func:`builtin_motion`), after §3.7:

``two-elbow-rotation``
    Arms raised sideways to 90 degrees elevation with 90 degrees of elbow
    flexion, forearms pointing up (shoulder twist -90), then both elbows
    rotated forward (shoulder abduction 0 to 60 degrees) and partly back,
    with a slight opposite torso motion (leaning back by up to 4 degrees as
    the arms go forward). Sequences D-/E-TwoElbowRot, Figures 3.17–3.18.
``turn-walk``
    Walking while turning: the root moves on a circle of radius 650 mm about
    the room centre, ``torso_twist`` follows the heading, the legs swing
    with knee flexion and the arms swing opposite. Sequence D-TurnWalk,
    Figure 3.21.
``wave``
    The right arm raised sideways, the forearm waving ("single-person hand
    waving").
``handshake``
    Two people facing each other, 0.85 m apart (torso centres); their right hands meet
    and shake.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from hiatrack.body.euler import matrix_to_euler_zyz
from hiatrack.body.pose import JOINT_INDEX, N_POSE, POSE_INDEX, POSE_NAMES
from hiatrack.errors import HiatrackError

INTERPOLATIONS = ("linear", "cubic")


# -- the motion language --------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class MotionKey:
    """One key pose of a person.

    Attributes
    ----------
    frame : int
        Frame index (0-based) at which the pose holds exactly.
    values : mapping of str to float
        Pose parameters that this key sets (:data:`POSE_NAMES`; mm and
        degrees); the others carry over from the previous key.
    """

    frame: int
    values: Mapping

    def __post_init__(self):
        if isinstance(self.frame, bool) or not isinstance(self.frame, (int, np.integer)):
            raise HiatrackError(f"key frame must be a whole number, got {self.frame!r}")
        object.__setattr__(self, "frame", int(self.frame))
        unknown = [n for n in self.values if n not in POSE_INDEX]
        if unknown:
            raise HiatrackError(f"key at frame {self.frame}: unknown pose parameter(s) "
                                f"{', '.join(map(str, unknown))}; known: {', '.join(POSE_NAMES)}")
        clean = {}
        for name in POSE_NAMES:  # pose order, whatever order they were given in
            if name not in self.values:
                continue
            value = self.values[name]
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
                    or not math.isfinite(value):
                raise HiatrackError(f"key at frame {self.frame}: {name} must be a finite number, "
                                    f"got {value!r}")
            clean[name] = float(value)
        object.__setattr__(self, "values", clean)


@dataclasses.dataclass(frozen=True)
class PersonMotion:
    """The keys of one person.

    Attributes
    ----------
    keys : tuple of MotionKey
        At strictly increasing frames.
    name : str
        Free text (e.g. ``"A"``).
    on_floor : bool
        After interpolation, shift ``root_z`` in every frame so that the lower
        ankle touches the floor (z = 0): feet stay on the ground while
        walking.
    """

    keys: tuple
    name: str = ""
    on_floor: bool = False

    def __post_init__(self):
        keys = tuple(self.keys)
        if not keys:
            raise HiatrackError(f"person {self.name or '?'}: needs at least one key")
        frames = [k.frame for k in keys]
        for a, b in zip(frames, frames[1:]):
            if b <= a:
                raise HiatrackError(f"person {self.name or '?'}: key frames must increase "
                                    f"strictly, got {a} then {b}")
        object.__setattr__(self, "keys", keys)

    def key_table(self, model) -> tuple[np.ndarray, np.ndarray]:
        """Every parameter's value at every key, after carrying over.

        Parameters
        ----------
        model : BodyModel
            Gives the default root height (standing on the floor).

        Returns
        -------
        key_frames : (n,) float64
        key_poses : (n, 22) float64, mm and degrees
        """
        pose = np.zeros(N_POSE)
        pose[2] = model.standing_root_z()
        rows = []
        for key in self.keys:
            for name, value in key.values.items():
                pose[POSE_INDEX[name]] = value
            rows.append(pose.copy())
        return np.array([k.frame for k in self.keys], dtype=np.float64), np.array(rows)


@dataclasses.dataclass(frozen=True)
class Motion:
    """A multi-person motion.

    Attributes
    ----------
    fps : float
        Frame rate, frames per second.
    n_frames : int
        Frames of the recording (keys must lie in ``[0, n_frames)``).
    people : tuple of PersonMotion
    interpolation : str
        ``"cubic"`` (monotone piecewise-cubic Hermite, C1) or ``"linear"``.
    name : str
        Built-in name or free text.
    """

    fps: float
    n_frames: int
    people: tuple
    interpolation: str = "cubic"
    name: str = ""

    def __post_init__(self):
        if isinstance(self.fps, bool) or not isinstance(self.fps, (int, float)) \
                or not 0 < self.fps < math.inf:
            raise HiatrackError(f"fps must be a positive number, got {self.fps!r}")
        object.__setattr__(self, "fps", float(self.fps))
        if isinstance(self.n_frames, bool) or not isinstance(self.n_frames, (int, np.integer)) \
                or self.n_frames < 1:
            raise HiatrackError(f"frames must be a whole number >= 1, got {self.n_frames!r}")
        object.__setattr__(self, "n_frames", int(self.n_frames))
        if self.interpolation not in INTERPOLATIONS:
            raise HiatrackError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, "
                                f"got {self.interpolation!r}")
        people = tuple(self.people)
        if not people:
            raise HiatrackError("a motion needs at least one person")
        for i, person in enumerate(people):
            for key in person.keys:
                if not 0 <= key.frame < self.n_frames:
                    raise HiatrackError(f"person {person.name or i}: key frame {key.frame} "
                                        f"outside 0..{self.n_frames - 1}")
        object.__setattr__(self, "people", people)

    @property
    def n_people(self) -> int:
        return len(self.people)

    def poses(self, model, times=None) -> np.ndarray:
        """Every person's pose at every frame.

        Parameters
        ----------
        model : BodyModel
            For the default root height and for ``on_floor``.
        times : (T,) float, optional
            Frame positions (fractions allowed, e.g. for motion blur); default
            ``0, 1, ..., n_frames - 1``.

        Returns
        -------
        poses : (K, T, 22) float64, mm and degrees
        """
        t = (np.arange(self.n_frames, dtype=np.float64) if times is None
             else np.asarray(times, dtype=np.float64).reshape(-1))
        out = np.empty((self.n_people, t.size, N_POSE))
        for k, person in enumerate(self.people):
            key_frames, key_poses = person.key_table(model)
            if self.interpolation == "linear":
                out[k] = interpolate_linear(key_frames, key_poses, t)
            else:
                out[k] = interpolate_pchip(key_frames, key_poses, t)
            if person.on_floor:
                out[k] = put_on_floor(model, out[k])
        return out


def put_on_floor(model, poses: np.ndarray) -> np.ndarray:
    """Poses with ``root_z`` shifted so that the lower ankle is at z = 0.

    Parameters
    ----------
    poses : (T, 22) float

    Returns
    -------
    (T, 22) float64
    """
    poses = np.array(poses, dtype=np.float64)
    joints = model.joints(poses)
    lowest = np.minimum(joints[:, JOINT_INDEX["l_ankle"], 2], joints[:, JOINT_INDEX["r_ankle"], 2])
    poses[:, 2] -= lowest
    return poses


def interpolate_linear(x: np.ndarray, y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of each column, held beyond the ends.

    Parameters
    ----------
    x : (n,) float, strictly increasing
    y : (n, P) float
    t : (T,) float

    Returns
    -------
    (T, P) float64
    """
    y = np.asarray(y, dtype=np.float64)
    return np.stack([np.interp(t, x, y[:, p]) for p in range(y.shape[1])], axis=1)


def pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Knot slopes of the monotone cubic Hermite interpolant (Fritsch and
    Carlson 1980, with the end conditions of SciPy's ``PchipInterpolator``).

    Parameters
    ----------
    x : (n,) float, strictly increasing, n >= 2
    y : (n, P) float

    Returns
    -------
    slopes : (n, P) float64
        dy/dx at the knots: 0 at a local extremum or a flat neighbour, else
        the weighted harmonic mean of the neighbouring secants.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    h = np.diff(x)[:, None]
    delta = np.diff(y, axis=0) / h
    n = len(x)
    d = np.zeros_like(y)
    if n == 2:
        d[:] = delta[0]
        return d
    w1 = 2 * h[1:] + h[:-1]
    w2 = h[1:] + 2 * h[:-1]
    same = (np.sign(delta[:-1]) * np.sign(delta[1:])) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        harmonic = (w1 + w2) / (w1 / delta[:-1] + w2 / delta[1:])
    d[1:-1] = np.where(same, harmonic, 0.0)
    d[0] = _pchip_end(h[0], h[1], delta[0], delta[1])
    d[-1] = _pchip_end(h[-1], h[-2], delta[-1], delta[-2])
    return d


def _pchip_end(h0, h1, m0, m1):
    """One-sided three-point end slope, kept shape-preserving."""
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    d = np.where(np.sign(d) != np.sign(m0), 0.0, d)
    too_big = (np.sign(m0) != np.sign(m1)) & (np.abs(d) > np.abs(3 * m0))
    return np.where(too_big, 3 * m0, d)


def interpolate_pchip(x: np.ndarray, y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Monotone piecewise-cubic Hermite interpolation of each column (C1,
    exact at the knots, no overshoot), held beyond the ends.

    Parameters
    ----------
    x : (n,) float, strictly increasing
    y : (n, P) float
    t : (T,) float

    Returns
    -------
    (T, P) float64
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if len(x) == 1:
        return np.repeat(y[:1], len(t), axis=0)
    d = pchip_slopes(x, y)
    tc = np.clip(t, x[0], x[-1])
    i = np.clip(np.searchsorted(x, tc, side="right") - 1, 0, len(x) - 2)
    h = (x[i + 1] - x[i])[:, None]
    s = ((tc - x[i]) / h[:, 0])[:, None]
    h10 = s * (1 - s) ** 2
    h01 = s * s * (3 - 2 * s)
    h11 = s * s * (s - 1)
    # y_i + (y_i+1 - y_i) h01 + ...: exact at the keys and on flat segments
    # (h00 + h01 = 1 is not exact in floating point)
    out = y[i] + (y[i + 1] - y[i]) * h01 + h * (h10 * d[i] + h11 * d[i + 1])
    end = s[:, 0] == 1.0
    out[end] = y[i[end] + 1]
    return out


# -- limb directions ------------------------------------------------------------------------
_B_LEFT = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_MIRROR = np.diag([1.0, -1.0, 1.0])


def limb_angles(direction_torso, twist=0.0, *, right: bool):
    """Elevation and abduction that point a limb along a direction: the
    inverse of :func:`hiatrack.body.model.limb_rotation` for the limb axis.

    ``limb_rotation(elevation, abduction, twist, right=right) @ (0, 0, -1)``
    is the unit ``direction_torso`` for any ``twist`` (the twist turns the
    limb about its own axis, so it does not move the axis; it is taken for
    symmetry with ``limb_rotation``). In the torso frame (x forward, y the
    subject's left, z up) the axis of a left limb is ``(sin a sin e, cos a
    sin e, -cos e)`` for elevation e and abduction a; a right limb is its
    mirror image (y negated).

    Parameters
    ----------
    direction_torso : (*, 3) float
        From the shoulder (hip) towards the elbow (knee), torso frame; any
        length > 0.
    twist : (*,) float, degrees
        Unused by the axis (see above).
    right : bool
        Right limb (mirrored).

    Returns
    -------
    elevation : (*,) float64, degrees, in [0, 180]
    abduction : (*,) float64, degrees, in (-180, 180]
        0 where the limb is vertical (elevation 0 or 180: the gimbal
        singularity, where abduction is arbitrary).
    """
    d = np.asarray(direction_torso, dtype=np.float64)
    np.broadcast_to(np.asarray(twist, dtype=np.float64), d.shape[:-1])  # shape check only
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    lateral = -d[..., 1] if right else d[..., 1]
    elevation = np.degrees(np.arccos(np.clip(-d[..., 2], -1.0, 1.0)))
    abduction = np.degrees(np.arctan2(d[..., 0], lateral))
    return elevation, abduction


def limb_euler(direction_torso, front_torso=(1.0, 0.0, 0.0), *, right: bool):
    """Elevation, abduction and twist of a limb along ``direction_torso``
    whose own x axis faces ``front_torso`` as far as it can.

    The x axis of a limb is the way its hinge swings the lower limb (elbow
    flexion moves the lower arm towards +x, knee flexion the lower leg
    towards -x), so ``front_torso`` = forward keeps the elbow bending forward
    and the knee backward however the limb swings. With
    ``front_torso`` = the desired lower-limb direction, the elbow flexion
    that reaches it is the angle between the two directions.

    Parameters
    ----------
    direction_torso : (3,) float
        Limb axis from the joint outward, torso frame.
    front_torso : (3,) float
        Not parallel to ``direction_torso``.
    right : bool

    Returns
    -------
    elevation, abduction, twist : float, degrees
        ``limb_rotation(elevation, abduction, twist, right=right)`` maps
        (0, 0, -1) to the unit direction and (1, 0, 0) to the unit component
        of ``front_torso`` orthogonal to it.
    """
    d = np.asarray(direction_torso, dtype=np.float64)
    d = d / np.linalg.norm(d)
    f = np.asarray(front_torso, dtype=np.float64)
    x = f - np.dot(f, d) * d
    norm = np.linalg.norm(x)
    if norm < 1e-9:
        raise ValueError("front_torso is parallel to direction_torso")
    x /= norm
    z = -d  # a limb's +z points towards the joint it hangs from
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)
    if right:
        R = _MIRROR @ R @ _MIRROR
    E = _B_LEFT.T @ R @ _B_LEFT
    phi, theta, psi = matrix_to_euler_zyz(E)
    return float(np.degrees(theta)), float(np.degrees(phi)), float(np.degrees(psi))


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _torso_rotation(pose):
    from hiatrack.body.euler import euler_zyz_to_matrix

    return euler_zyz_to_matrix(*np.radians([pose[4], pose[3], pose[5]]))


def reach(model, pose: np.ndarray, side: str, wrist_world, *, elbow_hint_world=(0, 0, -1.0)):
    """Set one arm of ``pose`` so that its wrist is at ``wrist_world``
    (two-link inverse kinematics, elbow swung towards ``elbow_hint_world``).

    Parameters
    ----------
    model : BodyModel
    pose : (22,) float
        Root and torso already set.
    side : ``"l"`` or ``"r"``
    wrist_world : (3,) float, mm
        Moved onto the arm's reach sphere when out of reach.
    elbow_hint_world : (3,) float
        Direction (world) towards which the elbow bends away from the
        shoulder-wrist line.

    Returns
    -------
    pose : (22,) float64
        A copy with ``<side>_shoulder_*`` and ``<side>_elbow_flexion`` set.
    """
    sk = model.skeleton
    right = side == "r"
    pose = np.array(pose, dtype=np.float64)
    R_t = _torso_rotation(pose)
    offset = _MIRROR @ sk.shoulder if right else sk.shoulder
    shoulder = pose[:3] + R_t @ offset
    a, b = sk.upper_arm_length, sk.lower_arm_length
    w = np.asarray(wrist_world, dtype=np.float64) - shoulder
    L = float(np.clip(np.linalg.norm(w), abs(a - b) + 1e-6, a + b - 1e-6))
    u = w / np.linalg.norm(w)
    hint = np.asarray(elbow_hint_world, dtype=np.float64)
    n = hint - np.dot(hint, u) * u
    n /= np.linalg.norm(n)
    cos_alpha = (a * a + L * L - b * b) / (2 * a * L)
    alpha = math.acos(min(1.0, max(-1.0, cos_alpha)))
    elbow = shoulder + a * (math.cos(alpha) * u + math.sin(alpha) * n)
    wrist = shoulder + L * u
    d_upper = R_t.T @ _unit(elbow - shoulder)
    d_lower = R_t.T @ _unit(wrist - elbow)
    el, ab, tw = limb_euler(d_upper, d_lower, right=right)
    flexion = math.degrees(math.acos(np.clip(np.dot(d_upper, d_lower), -1.0, 1.0)))
    i = POSE_INDEX[f"{side}_shoulder_elevation"]
    pose[i:i + 4] = el, ab, tw, flexion
    return pose


# -- built-in motions -----------------------------------------------------------------------
def _keys_from_poses(poses: np.ndarray, names=POSE_NAMES) -> tuple:
    """One key per frame from a (T, 22) array (the parameters ``names``)."""
    idx = [POSE_INDEX[n] for n in names]
    return tuple(MotionKey(f, {POSE_NAMES[i]: float(poses[f, i]) for i in idx})
                 for f in range(len(poses)))


def _stance(pose, *, arms_deg=6.0, legs_deg=3.0):
    """Arms and legs a few degrees apart (off the gimbal singularity)."""
    pose = np.array(pose, dtype=np.float64)
    for side in "lr":
        pose[POSE_INDEX[f"{side}_shoulder_elevation"]] = arms_deg
        pose[POSE_INDEX[f"{side}_hip_elevation"]] = legs_deg
    return pose


def _two_elbow_rotation(model, n_frames, fps):
    """§3.7, D-/E-TwoElbowRot."""
    last = n_frames - 1
    # (fraction of the sequence, shoulder abduction): hold, forward, partly back
    profile = {}
    for fraction, abduction in ((0.0, 0.0), (0.07, 0.0), (0.55, 60.0), (1.0, 10.0)):
        profile[round(fraction * last)] = abduction
    raised = {}
    for side in "lr":
        raised.update({f"{side}_shoulder_elevation": 90.0, f"{side}_shoulder_abduction": 0.0,
                       f"{side}_shoulder_twist": -90.0, f"{side}_elbow_flexion": 90.0,
                       f"{side}_hip_elevation": 3.0})
    keys = []
    for f in sorted(profile):
        ab = profile[f]
        values = dict(raised) if not keys else {}
        values.update({"l_shoulder_abduction": ab, "r_shoulder_abduction": ab,
                       # lean back (negative elevation in the facing direction)
                       # as the arms go forward, for balance
                       "torso_elevation": 0.0 - ab / 15.0})
        keys.append(MotionKey(f, values))
    return Motion(fps, n_frames, (PersonMotion(tuple(keys), name="A", on_floor=True),),
                  "cubic", "two-elbow-rotation")


def _turn_walk(model, n_frames, fps, *, radius_mm=650.0, turn_deg_per_s=100.0,
               gait_hz=0.95, hip_swing_deg=22.0, arm_swing_deg=13.0):
    """§3.7, D-TurnWalk: walking counter-clockwise on a circle about the room
    centre, starting at azimuth -150 degrees."""
    t = np.arange(n_frames) / fps
    azimuth = np.radians(-150.0 + turn_deg_per_s * t)
    heading = azimuth + np.pi / 2  # counter-clockwise tangent
    poses = np.zeros((n_frames, N_POSE))
    poses[:, 0] = radius_mm * np.cos(azimuth)
    poses[:, 1] = radius_mm * np.sin(azimuth)
    poses[:, 2] = model.standing_root_z()
    poses[:, 5] = np.degrees(heading)  # torso twist follows the heading (unwrapped)
    phase = 2 * np.pi * gait_hz * t
    leg_side = math.radians(3.0)   # the legs a few degrees apart: never at elevation 0
    arm_side = math.radians(10.0)
    for f in range(n_frames):
        s = math.sin(phase[f])
        c = math.cos(phase[f])
        for side, sign in (("l", 1.0), ("r", -1.0)):
            right = side == "r"
            lat = -1.0 if right else 1.0
            swing = math.radians(sign * hip_swing_deg * s)  # forward + for the left leg at s > 0
            d = _unit([math.sin(swing), lat * math.sin(leg_side), -math.cos(swing)])
            el, ab, tw = limb_euler(d, (1.0, 0.0, 0.0), right=right)
            # knee flexes in the swing phase (leg moving forward), most at mid-swing
            knee = 5.0 + 55.0 * max(0.0, sign * c) ** 2
            i = POSE_INDEX[f"{side}_hip_elevation"]
            poses[f, i:i + 4] = el, ab, tw, knee
            arm = math.radians(4.0 - sign * arm_swing_deg * s)  # opposite to the leg
            d = _unit([math.sin(arm), lat * math.sin(arm_side), -math.cos(arm)])
            el, ab, tw = limb_euler(d, (1.0, 0.0, 0.0), right=right)
            elbow = 18.0 + 12.0 * max(0.0, math.sin(arm)) / math.sin(math.radians(17.0))
            i = POSE_INDEX[f"{side}_shoulder_elevation"]
            poses[f, i:i + 4] = el, ab, tw, elbow
    poses = put_on_floor(model, poses)
    person = PersonMotion(_keys_from_poses(poses), name="A", on_floor=True)
    return Motion(fps, n_frames, (person,), "cubic", "turn-walk")


def _wave(model, n_frames, fps):
    """§3.7, "single-person hand waving": the right upper arm raised
    sideways above the horizontal, the forearm waving in and out."""
    keys = [MotionKey(0, {"l_shoulder_elevation": 6.0, "r_shoulder_elevation": 6.0,
                          "l_hip_elevation": 3.0, "r_hip_elevation": 3.0})]
    up = min(8, max(1, n_frames - 1))
    if up < n_frames:
        keys.append(MotionKey(up, {"r_shoulder_elevation": 105.0, "r_shoulder_abduction": 15.0,
                                   "r_shoulder_twist": -90.0, "r_elbow_flexion": 85.0}))
    f, k = up + 3, 0
    while f < n_frames:  # 6 frames per wave: about 4 Hz at 25 fps
        keys.append(MotionKey(f, {"r_elbow_flexion": 50.0 if k % 2 == 0 else 115.0}))
        f, k = f + 3, k + 1
    return Motion(fps, n_frames, (PersonMotion(tuple(keys), name="A", on_floor=True),),
                  "cubic", "wave")


def _handshake(model, n_frames, fps, *, apart_mm=850.0, side_offset_mm=120.0,
               hand_height_mm=1050.0):
    """Two people facing each other; their right hands meet at the middle,
    then shake up and down."""
    people = []
    z = model.standing_root_z()
    reach_frames = max(1, min(8, n_frames - 1))
    for name, x, y, heading in (("A", -apart_mm / 2, side_offset_mm, 0.0),
                                ("B", apart_mm / 2, -side_offset_mm, 180.0)):
        base = _stance(np.zeros(N_POSE))
        base[:3] = x, y, z
        base[5] = heading
        R_t = _torso_rotation(base)
        shoulder = base[:3] + R_t @ (_MIRROR @ model.skeleton.shoulder)
        # start: the right arm a little forward and out; end: the wrists 80 mm
        # apart in the middle (the model has no hands)
        start = shoulder + R_t @ np.array([120.0, -60.0, -540.0])
        meet = np.array([-40.0 if name == "A" else 40.0, 0.0, hand_height_mm])
        poses = np.empty((n_frames, N_POSE))
        for f in range(n_frames):
            if f <= reach_frames:
                s = f / reach_frames
                s = s * s * (3 - 2 * s)  # smoothstep
                target = (1 - s) * start + s * meet
            else:  # shake: 2 cycles per 12 frames
                target = meet + np.array([0.0, 0.0, 35.0 * math.sin(
                    2 * math.pi * (f - reach_frames) / 6.0)])
            hint = R_t @ np.array([-0.3, -1.0, -1.5])  # elbow down, out and back
            poses[f] = reach(model, base, "r", target, elbow_hint_world=hint)
        people.append(PersonMotion(_keys_from_poses(poses), name=name, on_floor=True))
    return Motion(fps, n_frames, tuple(people), "cubic", "handshake")


#: name -> (builder, default frames, default fps, one-line description)
BUILTIN_MOTIONS = {
    "two-elbow-rotation": (_two_elbow_rotation, 30, 25.0,
                           "arms raised sideways, elbows bent up, rotated forward (§3.7)"),
    "turn-walk": (_turn_walk, 30, 25.0, "walking while turning on a 650 mm circle (§3.7)"),
    "wave": (_wave, 40, 25.0, "right arm raised, forearm waving"),
    "handshake": (_handshake, 20, 25.0, "two people 0.85 m apart shake right hands"),
}


def builtin_motion(name: str, model=None, *, n_frames: int | None = None,
                   fps: float | None = None) -> Motion:
    """A built-in motion (see the module docstring).

    Parameters
    ----------
    name : str
        One of :data:`BUILTIN_MOTIONS`.
    model : BodyModel, optional
        The motions that place feet and hands (``turn-walk``, ``handshake``)
        are computed for this model's skeleton; default the default adult.
    n_frames : int, optional
        Length (default per motion: 30, 30, 40, 20 frames).
    fps : float, optional
        Frame rate (default 25).

    Returns
    -------
    Motion
    """
    if name not in BUILTIN_MOTIONS:
        raise HiatrackError(f"unknown motion {name!r}: not a file, nor a built-in motion "
                            f"({', '.join(BUILTIN_MOTIONS)})")
    builder, frames0, fps0, _ = BUILTIN_MOTIONS[name]
    if model is None:
        from hiatrack.body.model import default_model

        model = default_model()
    n = frames0 if n_frames is None else int(n_frames)
    if n < 1:
        raise HiatrackError(f"motion {name}: frames must be >= 1, got {n}")
    return builder(model, n, float(fps0 if fps is None else fps))
