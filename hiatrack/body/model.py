"""The 22-DOF articulated body model of §3.3 and its forward kinematics
(eq. 3.1–3.4).

Frames (see ``docs/body_model.md``, with a figure):

* **Torso frame**: origin at the torso centre (the root of the tree), x
  forward (the way the subject faces), y to the subject's left, z up. With
  every angle zero it is parallel to the world frame: the subject stands
  upright facing world +x.
* **Part frames**: every part's super-quadric is centred at its origin with
  its long axis along z. In the rest pose every part frame is parallel to the
  torso frame (z up), so a limb's +z points towards the joint it hangs from
  and a positive taper widens the limb towards that joint.
* **Joint frames** of the shoulders and hips (fixed to the torso): z along
  the hanging limb (down), x lateral (out of the body), y forward for the
  left side. A limb's rotation is ``R = Rz(abduction) Ry(elevation)
  Rz(twist)`` (eq. 3.3, Z-Y-Z) in that frame: *elevation* is the angle by
  which the limb is raised from hanging (the Euler θ), *abduction* the
  direction in which it is raised (the Euler φ; 0 sideways, 90 forward, 180
  towards the body's midline, negative behind), *twist* the rotation about
  the limb's own axis (ψ). The right side is the mirror image of the left
  (the same angles give the mirrored pose).
* **Elbows and knees** are hinges about the limb frame's y axis: elbow
  flexion swings the lower arm forward (towards the upper arm's +x), knee
  flexion swings the lower leg backward.
* **Torso**: ``R_torso = Rz(abduction) Ry(elevation) Rz(twist)`` in the
  world frame, about the root; twist turns the whole body about its long
  axis, elevation leans it over in the world direction ``abduction``.

Gavrila names the Euler angles (φ, θ, ψ) elevation, abduction and twist;
read against Table 3.1 (elevation 0..180, abduction -45..180) and his
motions ("arms raised sideways to 90 degrees elevation"), elevation is the
angle the limb is raised, which in Z-Y-Z is θ. We follow that reading and
say so here; the pose vector keeps his order (elevation, abduction, twist).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import sys

import numpy as np

from hiatrack.body.euler import euler_zyz_to_matrix
from hiatrack.body.pose import (
    JOINT_NAMES,
    N_PARTS,
    N_POSE,
    PART_NAMES,
    SHAPE_NAMES,
    SHAPE_OF_PART,
)
from hiatrack.body.superquadric import SuperQuadric
from hiatrack.compiled import load_kernels
from hiatrack.errors import HiatrackError

#: Left joint frame (columns: x lateral-left, y forward, z down) in the torso frame.
_B_LEFT = np.array([[0.0, 1.0, 0.0],
                    [1.0, 0.0, 0.0],
                    [0.0, 0.0, -1.0]])
#: Mirror through the sagittal plane (torso frame y -> -y).
_MIRROR = np.diag([1.0, -1.0, 1.0])

SKELETON_VECTORS = ("neck", "head", "neck_center", "shoulder", "hip")
SKELETON_LENGTHS = ("upper_arm_length", "lower_arm_length", "upper_leg_length",
                    "lower_leg_length")
SKELETON_KEYS = SKELETON_VECTORS + SKELETON_LENGTHS


@dataclasses.dataclass(frozen=True, eq=False)
class Skeleton:
    """Every length and offset that places the joints (mm, torso frame at
    rest: x forward, y subject's left, z up).

    Attributes
    ----------
    neck : (3,) float64
        Neck joint (top of the torso) from the root (torso centre).
    head : (3,) float64
        Head centre from the neck joint.
    neck_center : (3,) float64
        Centre of the neck part from the neck joint.
    shoulder : (3,) float64
        Left shoulder joint from the root; the right one is its mirror image
        (y negated).
    hip : (3,) float64
        Left hip joint from the root; the right one mirrored.
    upper_arm_length, lower_arm_length : float
        Shoulder to elbow, elbow to wrist (the far end of the lower arm).
    upper_leg_length, lower_leg_length : float
        Hip to knee, knee to ankle (the far end of the lower leg).
    """

    neck: np.ndarray
    head: np.ndarray
    neck_center: np.ndarray
    shoulder: np.ndarray
    hip: np.ndarray
    upper_arm_length: float
    lower_arm_length: float
    upper_leg_length: float
    lower_leg_length: float

    def __post_init__(self):
        for name in SKELETON_VECTORS:
            raw = getattr(self, name)
            try:
                if any(isinstance(x, bool) for x in np.ravel(np.asarray(raw, dtype=object))):
                    raise TypeError
                value = np.array(raw, dtype=np.float64)
            except (TypeError, ValueError):
                value = None
            if value is None or value.shape != (3,) or not np.all(np.isfinite(value)):
                raise HiatrackError(f"skeleton: {name} must be 3 finite numbers (mm), "
                                    f"got {raw!r}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        for name in SKELETON_LENGTHS:
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, numbers.Real)
                    or not math.isfinite(value) or value <= 0):
                raise HiatrackError(f"skeleton: {name} must be a positive length (mm), "
                                    f"got {value!r}")
            object.__setattr__(self, name, float(value))

    def __eq__(self, other) -> bool:
        return isinstance(other, Skeleton) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(str(self.to_dict()))

    def to_dict(self) -> dict:
        out = {name: [float(x) for x in getattr(self, name)] for name in SKELETON_VECTORS}
        out.update({name: getattr(self, name) for name in SKELETON_LENGTHS})
        return out

    @classmethod
    def from_dict(cls, values: dict, *, source: str = "skeleton") -> Skeleton:
        unknown = sorted(set(values) - set(SKELETON_KEYS))
        missing = [k for k in SKELETON_KEYS if k not in values]
        if unknown:
            raise HiatrackError(f"{source}: unknown key(s) {', '.join(unknown)}")
        if missing:
            raise HiatrackError(f"{source}: missing key(s) {', '.join(missing)}")
        try:
            return cls(**values)
        except HiatrackError as exc:
            raise HiatrackError(f"{source}: {exc}") from None


@dataclasses.dataclass(frozen=True)
class Kinematics:
    """Forward kinematics of a batch of poses.

    Attributes
    ----------
    rotations : (*, 11, 3, 3) float64
        Part frame to world rotation of each part, :data:`PART_NAMES` order.
    centers : (*, 11, 3) float64, mm
        Part centres in the world.
    joints : (*, 15, 3) float64, mm
        World joint positions, :data:`JOINT_NAMES` order.
    """

    rotations: np.ndarray
    centers: np.ndarray
    joints: np.ndarray

    @property
    def transforms(self) -> np.ndarray:
        """(*, 11, 4, 4) homogeneous part-to-world transforms H of eq. 3.2."""
        H = np.zeros(self.rotations.shape[:-2] + (4, 4))
        H[..., :3, :3] = self.rotations
        H[..., :3, 3] = self.centers
        H[..., 3, 3] = 1.0
        return H

    def to_world(self, points_part: np.ndarray, part: int) -> np.ndarray:
        """Points of part ``part`` (index into PART_NAMES), (M, 3) in its own
        frame, to world: (*, M, 3)."""
        R = self.rotations[..., part, :, :]
        return points_part @ np.swapaxes(R, -1, -2) + self.centers[..., part, None, :]


def limb_rotation(elevation, abduction, twist, *, right: bool) -> np.ndarray:
    """Rotation of a limb (shoulder or hip) relative to the torso frame.

    Parameters
    ----------
    elevation, abduction, twist : (*,) float, degrees

    Returns
    -------
    R_limb_to_torso : (*, 3, 3) float64
        ``B Rz(abduction) Ry(elevation) Rz(twist) Bᵀ`` with B the left joint
        frame; mirrored (``M R M``) for the right side.
    """
    E = euler_zyz_to_matrix(np.radians(abduction), np.radians(elevation), np.radians(twist))
    R = _B_LEFT @ E @ _B_LEFT.T
    return _MIRROR @ R @ _MIRROR if right else R


def hinge_rotation(flexion, *, forward: bool) -> np.ndarray:
    """Elbow (``forward=True``) or knee hinge about the limb's y axis.

    Parameters
    ----------
    flexion : (*,) float, degrees

    Returns
    -------
    R : (*, 3, 3) float64
        Lower-limb frame to upper-limb frame.
    """
    f = np.radians(np.asarray(flexion, dtype=np.float64))
    f = -f if forward else f
    c, s = np.cos(f), np.sin(f)
    R = np.zeros(f.shape + (3, 3))
    R[..., 0, 0] = c
    R[..., 0, 2] = s
    R[..., 1, 1] = 1.0
    R[..., 2, 0] = -s
    R[..., 2, 2] = c
    return R


@dataclasses.dataclass(frozen=True)
class BodyModel:
    """A subject's body: shapes S of eq. 3.7 and the skeleton.

    Attributes
    ----------
    shapes : dict of str to SuperQuadric
        One per entry of :data:`~hiatrack.body.pose.SHAPE_NAMES` (left and
        right limbs share a shape).
    skeleton : Skeleton
    name : str
        Free text (e.g. the subject), kept in model.json.
    """

    shapes: dict
    skeleton: Skeleton
    name: str = ""

    def __post_init__(self):
        missing = [s for s in SHAPE_NAMES if s not in self.shapes]
        unknown = sorted(set(self.shapes) - set(SHAPE_NAMES))
        if missing or unknown:
            raise HiatrackError("body model parts must be exactly "
                                f"{', '.join(SHAPE_NAMES)}"
                                + (f"; missing {', '.join(missing)}" if missing else "")
                                + (f"; unknown {', '.join(unknown)}" if unknown else ""))
        object.__setattr__(self, "shapes", {s: self.shapes[s] for s in SHAPE_NAMES})

    def part_shape(self, part: str) -> SuperQuadric:
        """The super-quadric of a part name of :data:`PART_NAMES`."""
        return self.shapes[SHAPE_OF_PART[part]]

    @property
    def part_shapes(self) -> tuple[SuperQuadric, ...]:
        """Shapes in :data:`PART_NAMES` order."""
        return tuple(self.part_shape(p) for p in PART_NAMES)

    def forward_kinematics(self, poses: np.ndarray, *, limbs=None) -> Kinematics:
        """Part transforms and joint positions of poses (eq. 3.1–3.4).

        Parameters
        ----------
        poses : (*, 22) float
            FORMATS.md pose vectors: mm and degrees.
        limbs : sequence of int, optional, keyword-only
            Only these limbs (0 left arm, 1 right arm, 2 left leg, 3 right
            leg: unit index - 1) besides the torso and head; the others'
            parts and joints are NaN. Default all.

        Returns
        -------
        Kinematics
            with leading shape ``*``.
        """
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape[-1:] != (N_POSE,):
            raise ValueError(f"poses must have shape (*, {N_POSE}), got {poses.shape}")
        only = None if limbs is None else {int(n) for n in limbs}
        if only is not None and not only <= {0, 1, 2, 3}:
            raise ValueError(f"limbs must be among 0..3, got {sorted(only)}")
        flat = np.ascontiguousarray(poses.reshape(-1, N_POSE))
        # The compiled kernels do the same operations pose by pose
        # (hiatrack/body/_kernels.py): the same numbers. A few poses before
        # any batch do not load numba (``hiatrack model export``).
        few = len(flat) < 4 and "hiatrack.body._kernels" not in sys.modules
        kern = None if few else load_kernels("hiatrack.body._kernels")
        if kern is None:
            return self._forward_numpy(poses, only)
        offsets, lengths = self._skeleton_arrays
        wanted = np.array([only is None or n in only for n in range(4)])
        R, c, j = kern.forward_kinematics(flat, offsets, lengths, wanted)
        batch = poses.shape[:-1]
        return Kinematics(R.reshape(batch + R.shape[1:]), c.reshape(batch + c.shape[1:]),
                          j.reshape(batch + j.shape[1:]))

    @functools.cached_property
    def _skeleton_arrays(self):
        """Offsets (5, 3) and lengths (4,) of the compiled kinematics."""
        sk = self.skeleton
        offsets = np.array([sk.neck, np.add(sk.neck, sk.head), np.add(sk.neck, sk.neck_center),
                            sk.shoulder, sk.hip], np.float64)
        lengths = np.array([sk.upper_arm_length, sk.lower_arm_length, sk.upper_leg_length,
                            sk.lower_leg_length], np.float64)
        return offsets, lengths

    def _forward_numpy(self, poses, only) -> Kinematics:
        """:meth:`forward_kinematics` by numpy (``only``: a set of limbs or
        None)."""
        sk = self.skeleton
        batch = poses.shape[:-1]
        root = poses[..., 0:3]
        R_t = euler_zyz_to_matrix(np.radians(poses[..., 4]), np.radians(poses[..., 3]),
                                  np.radians(poses[..., 5]))

        def at(offset_torso):  # a point fixed to the torso, to world
            return root + R_t @ offset_torso

        rotations = np.empty(batch + (N_PARTS, 3, 3))
        centers = np.empty(batch + (N_PARTS, 3))
        joints = np.empty(batch + (len(JOINT_NAMES), 3))
        neck = at(sk.neck)
        rotations[..., 0:3, :, :] = R_t[..., None, :, :]
        centers[..., 0, :] = at(sk.neck + sk.head)
        centers[..., 1, :] = at(sk.neck + sk.neck_center)
        centers[..., 2, :] = root
        joints[..., 0, :] = root
        joints[..., 1, :] = neck
        joints[..., 2, :] = centers[..., 0, :]

        down = np.array([0.0, 0.0, -1.0])
        limbs = (  # (first pose index, offset, upper, lower lengths, right?, forward hinge?,
                   #  upper part index, first joint index)
            (6, sk.shoulder, sk.upper_arm_length, sk.lower_arm_length, False, True, 3, 3),
            (10, sk.shoulder, sk.upper_arm_length, sk.lower_arm_length, True, True, 5, 6),
            (14, sk.hip, sk.upper_leg_length, sk.lower_leg_length, False, False, 7, 9),
            (18, sk.hip, sk.upper_leg_length, sk.lower_leg_length, True, False, 9, 12),
        )
        if only is not None:
            rotations[..., 3:, :, :] = np.nan
            centers[..., 3:, :] = np.nan
            joints[..., 3:, :] = np.nan
        for n, (i, offset, l_upper, l_lower, right, forward, part, joint) in enumerate(limbs):
            if only is not None and n not in only:
                continue
            base = _MIRROR @ offset if right else offset
            top = at(base)
            R_upper = R_t @ limb_rotation(poses[..., i], poses[..., i + 1], poses[..., i + 2],
                                          right=right)
            R_lower = R_upper @ hinge_rotation(poses[..., i + 3], forward=forward)
            axis_upper = R_upper @ down
            axis_lower = R_lower @ down
            middle = top + l_upper * axis_upper
            end = middle + l_lower * axis_lower
            rotations[..., part, :, :] = R_upper
            rotations[..., part + 1, :, :] = R_lower
            centers[..., part, :] = top + 0.5 * l_upper * axis_upper
            centers[..., part + 1, :] = middle + 0.5 * l_lower * axis_lower
            joints[..., joint, :] = top
            joints[..., joint + 1, :] = middle
            joints[..., joint + 2, :] = end
        return Kinematics(rotations, centers, joints)

    def joints(self, poses: np.ndarray) -> np.ndarray:
        """(*, 15, 3) world joint positions (mm) of poses (*, 22)."""
        return self.forward_kinematics(poses).joints

    def standing_root_z(self) -> float:
        """Root height (mm) at which the rest pose stands with its ankles on
        the floor (z = 0)."""
        sk = self.skeleton
        return float(-sk.hip[2] + sk.upper_leg_length + sk.lower_leg_length)

    def mesh_arrays(self, pose: np.ndarray, n_u: int = 17, n_v: int = 24):
        """The posed body as one triangle mesh in the world frame.

        Returns
        -------
        vertices : (V, 3) float64, mm, world
        faces : (F, 3) int64
        part_of_face : (F,) int64
            Index into :data:`PART_NAMES` of each face.
        """
        kin = self.forward_kinematics(np.asarray(pose, dtype=np.float64))
        vertices, faces, part_of_face = [], [], []
        offset = 0
        for k, shape in enumerate(self.part_shapes):
            v, f = shape.mesh_arrays(n_u, n_v)
            vertices.append(v @ kin.rotations[k].T + kin.centers[k])
            faces.append(f + offset)
            part_of_face.append(np.full(len(f), k))
            offset += len(v)
        return np.concatenate(vertices), np.concatenate(faces), np.concatenate(part_of_face)


def default_model() -> BodyModel:
    """An average adult (about 1.78 m tall, 0.40 m across the shoulders),
    for tracking before ``acquire-model`` has been run. Its dimensions are
    listed in ``docs/body_model.md``."""
    shapes = {
        "head": SuperQuadric(1.0, 95.0, 80.0, 115.0, 0.8, 1.0, 0.0, 0.0),
        "neck": SuperQuadric(1.0, 55.0, 55.0, 55.0, 0.3, 1.0, 0.0, 0.0),
        "torso": SuperQuadric(1.0, 115.0, 175.0, 300.0, 0.4, 0.8, 0.0, 0.12),
        "upper_arm": SuperQuadric(1.0, 50.0, 50.0, 150.0, 0.5, 1.0, 0.15, 0.15),
        "lower_arm": SuperQuadric(1.0, 40.0, 40.0, 135.0, 0.5, 1.0, 0.2, 0.2),
        "upper_leg": SuperQuadric(1.0, 80.0, 80.0, 215.0, 0.5, 1.0, 0.2, 0.2),
        "lower_leg": SuperQuadric(1.0, 58.0, 58.0, 225.0, 0.5, 1.0, 0.25, 0.25),
    }
    skeleton = Skeleton(
        neck=(0.0, 0.0, 300.0), head=(0.0, 0.0, 190.0), neck_center=(0.0, 0.0, 40.0),
        shoulder=(0.0, 200.0, 250.0), hip=(0.0, 95.0, -290.0),
        upper_arm_length=300.0, lower_arm_length=270.0,
        upper_leg_length=430.0, lower_leg_length=450.0)
    return BodyModel(shapes, skeleton, name="default adult")
