"""Tests of the forward kinematics of hiatrack.body.model (eq. 3.1–3.4) and
of the frames documented in its module docstring.

References: scipy's intrinsic Z-Y-Z rotations for the torso, closed forms of
the limb directions in the torso frame (spherical angles read off the
documented joint frames), the mirror symmetry of the two sides, the
skeleton's lengths and offsets, and cv2.projectPoints for the projected
joints.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from hiatrack.body import (
    JOINT_NAMES,
    PART_NAMES,
    POSE_NAMES,
    Kinematics,
    default_model,
    rest_pose,
)
from hiatrack.body.model import hinge_rotation, limb_rotation
from hiatrack.body.pose import JOINT_INDEX, POSE_INDEX

MODEL = default_model()
SK = MODEL.skeleton
MIRROR = np.diag([1.0, -1.0, 1.0])
P = {name: k for k, name in enumerate(PART_NAMES)}
J = JOINT_INDEX

#: (side, limb) -> (first pose parameter, upper part, joints top/middle/end,
#: upper and lower lengths, torso offset of the top joint)
LIMBS = {
    ("l", "arm"): ("l_shoulder_elevation", "l_upper_arm", ("l_shoulder", "l_elbow", "l_wrist"),
                   SK.upper_arm_length, SK.lower_arm_length, SK.shoulder),
    ("r", "arm"): ("r_shoulder_elevation", "r_upper_arm", ("r_shoulder", "r_elbow", "r_wrist"),
                   SK.upper_arm_length, SK.lower_arm_length, MIRROR @ SK.shoulder),
    ("l", "leg"): ("l_hip_elevation", "l_upper_leg", ("l_hip", "l_knee", "l_ankle"),
                   SK.upper_leg_length, SK.lower_leg_length, SK.hip),
    ("r", "leg"): ("r_hip_elevation", "r_upper_leg", ("r_hip", "r_knee", "r_ankle"),
                   SK.upper_leg_length, SK.lower_leg_length, MIRROR @ SK.hip),
}


# -- helpers ----------------------------------------------------------------
def assert_rotation(R, atol=1e-12):
    R = np.asarray(R)
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), eye, atol=atol)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=atol)


def pose_with(base=None, **values):
    pose = rest_pose() if base is None else np.array(base, dtype=np.float64)
    for name, value in values.items():
        pose[POSE_INDEX[name]] = value
    return pose


def torso_rotation(pose):
    """R_torso = Rz(abduction) Ry(elevation) Rz(twist), by scipy."""
    return Rotation.from_euler("ZYZ", np.radians([pose[4], pose[3], pose[5]])).as_matrix()


def random_poses(rng, n, angle=360.0):
    poses = rng.uniform(-angle, angle, (n, 22))
    poses[:, :3] = rng.uniform(-2000.0, 2000.0, (n, 3))
    return poses


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


angles = st.floats(-360.0, 360.0, allow_nan=False)
poses_strategy = arrays(np.float64, 22, elements=st.floats(-400.0, 400.0, allow_nan=False))


# -- rotations ----------------------------------------------------------------
@settings(max_examples=50, deadline=None)
@given(angles, angles, angles, st.booleans())
def test_limb_rotation_is_a_rotation(elevation, abduction, twist, right):
    R = limb_rotation(elevation, abduction, twist, right=right)
    assert R.shape == (3, 3)
    assert_rotation(R)


@settings(max_examples=50, deadline=None)
@given(angles, st.booleans())
def test_hinge_rotation_is_a_rotation_about_y(flexion, forward):
    R = hinge_rotation(flexion, forward=forward)
    assert_rotation(R)
    np.testing.assert_allclose(R @ [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    sign = -1.0 if forward else 1.0
    expected = Rotation.from_euler("y", sign * flexion, degrees=True).as_matrix()
    np.testing.assert_allclose(R, expected, atol=1e-14)


def test_limb_and_hinge_rotations_vectorize():
    rng = np.random.default_rng(0)
    e, a, t = rng.uniform(-180, 180, (3, 4, 5))
    R = limb_rotation(e, a, t, right=True)
    assert R.shape == (4, 5, 3, 3)
    np.testing.assert_allclose(R[2, 3], limb_rotation(e[2, 3], a[2, 3], t[2, 3], right=True))
    H = hinge_rotation(e, forward=True)
    assert H.shape == (4, 5, 3, 3)
    np.testing.assert_allclose(H[1, 4], hinge_rotation(e[1, 4], forward=True))


@settings(max_examples=50, deadline=None)
@given(poses_strategy)
def test_every_part_rotation_is_a_rotation(pose):
    kin = MODEL.forward_kinematics(pose)
    assert kin.rotations.shape == (11, 3, 3)
    assert kin.centers.shape == (11, 3)
    assert kin.joints.shape == (15, 3)
    assert_rotation(kin.rotations, atol=1e-11)


# -- lengths and offsets ---------------------------------------------------------
@settings(max_examples=80, deadline=None)
@given(poses_strategy)
def test_joint_distances_equal_segment_lengths(pose):
    j = MODEL.joints(pose)

    def dist(a, b):
        return np.linalg.norm(j[J[a]] - j[J[b]])

    for side in "lr":
        assert dist(f"{side}_elbow", f"{side}_shoulder") == pytest.approx(SK.upper_arm_length)
        assert dist(f"{side}_wrist", f"{side}_elbow") == pytest.approx(SK.lower_arm_length)
        assert dist(f"{side}_knee", f"{side}_hip") == pytest.approx(SK.upper_leg_length)
        assert dist(f"{side}_ankle", f"{side}_knee") == pytest.approx(SK.lower_leg_length)


@settings(max_examples=80, deadline=None)
@given(poses_strategy)
def test_torso_fixed_joints_are_the_rotated_skeleton_offsets(pose):
    j = MODEL.joints(pose)
    root = pose[:3]
    R = torso_rotation(pose)
    np.testing.assert_allclose(j[J["root"]], root, atol=1e-9)
    offsets = {
        "neck": SK.neck,
        "head": SK.neck + SK.head,
        "l_shoulder": SK.shoulder,
        "r_shoulder": MIRROR @ SK.shoulder,
        "l_hip": SK.hip,
        "r_hip": MIRROR @ SK.hip,
    }
    for name, offset in offsets.items():
        np.testing.assert_allclose(j[J[name]] - root, R @ offset, atol=1e-9, err_msg=name)
    kin = MODEL.forward_kinematics(pose)
    for part in ("head", "neck", "torso"):
        np.testing.assert_allclose(kin.rotations[P[part]], R, atol=1e-12, err_msg=part)
    np.testing.assert_allclose(kin.centers[P["torso"]], root, atol=1e-9)
    np.testing.assert_allclose(kin.centers[P["head"]], j[J["head"]], atol=1e-9)
    np.testing.assert_allclose(kin.centers[P["neck"]], root + R @ (SK.neck + SK.neck_center),
                               atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(poses_strategy)
def test_limb_parts_lie_between_their_joints(pose):
    # each limb part is centred between its two joints, its +z pointing to
    # the joint it hangs from, and its half length (a a3) is half the segment
    kin = MODEL.forward_kinematics(pose)
    j = kin.joints
    for _, upper, (top, middle, end), l_upper, l_lower, _ in LIMBS.values():
        for part, a, b, length in ((upper, top, middle, l_upper),
                                   (upper.replace("upper", "lower"), middle, end, l_lower)):
            k = P[part]
            np.testing.assert_allclose(kin.centers[k], 0.5 * (j[J[a]] + j[J[b]]), atol=1e-9)
            np.testing.assert_allclose(kin.rotations[k][:, 2], unit(j[J[a]] - j[J[b]]),
                                       atol=1e-9)
            assert MODEL.part_shape(part).half_length == pytest.approx(length / 2)


@settings(max_examples=50, deadline=None)
@given(poses_strategy, st.integers(0, 2**32 - 1))
def test_joints_are_invariant_to_the_angles_that_should_not_move_them(pose, seed):
    rng = np.random.default_rng(seed)
    j0 = MODEL.joints(pose)

    def changed(names):
        other = pose.copy()
        for n in names:
            other[POSE_INDEX[n]] = rng.uniform(-360, 360)
        return MODEL.joints(other)

    def same(j1, joints, what):
        idx = [J[n] for n in joints]
        np.testing.assert_allclose(j1[idx], j0[idx], atol=1e-9, err_msg=what)

    torso_joints = ["root", "neck", "head", "l_shoulder", "r_shoulder", "l_hip", "r_hip"]
    for side, limb in LIMBS:
        first, _, (top, middle, end), *_ = LIMBS[(side, limb)]
        i = POSE_INDEX[first]
        limb_names = POSE_NAMES[i:i + 4]
        others = [n for n in JOINT_NAMES if n not in (middle, end)]
        # the limb's own angles move only its middle and end joint
        same(changed(limb_names), others, f"{first} angles")
        # the hinge moves only the end joint
        same(changed(limb_names[3:]), [n for n in JOINT_NAMES if n != end], limb_names[3])
    # the torso angles move nothing relative to the torso: the root stays
    same(changed(POSE_NAMES[3:6]), ["root"], "torso angles")
    # limb angles never move the torso, neck, head, shoulders or hips
    same(changed(POSE_NAMES[6:]), torso_joints, "limb angles")


@settings(max_examples=50, deadline=None)
@given(poses_strategy, arrays(np.float64, 3, elements=st.floats(-3000, 3000)))
def test_root_translation_moves_everything_rigidly(pose, shift):
    kin0 = MODEL.forward_kinematics(pose)
    moved = pose.copy()
    moved[:3] += shift
    kin1 = MODEL.forward_kinematics(moved)
    np.testing.assert_allclose(kin1.joints, kin0.joints + shift, atol=1e-8)
    np.testing.assert_allclose(kin1.centers, kin0.centers + shift, atol=1e-8)
    np.testing.assert_allclose(kin1.rotations, kin0.rotations, atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(poses_strategy, angles, angles, angles)
def test_torso_rotation_turns_the_whole_body_about_the_root(pose, el, ab, tw):
    # with the root at the origin, changing the torso angles from rest to
    # (el, ab, tw) rotates every joint about the root by R_torso
    upright = pose.copy()
    upright[:6] = 0.0
    turned = upright.copy()
    turned[3:6] = el, ab, tw
    R = torso_rotation(turned)
    j0, j1 = MODEL.joints(upright), MODEL.joints(turned)
    np.testing.assert_allclose(j1, j0 @ R.T, atol=1e-9)
    kin0, kin1 = MODEL.forward_kinematics(upright), MODEL.forward_kinematics(turned)
    np.testing.assert_allclose(kin1.rotations, R @ kin0.rotations, atol=1e-12)


# -- the limb angles, in closed form -----------------------------------------------
@settings(max_examples=80, deadline=None)
@given(angles, angles, angles, angles, st.sampled_from(sorted(LIMBS)))
def test_limb_directions_in_closed_form(el, ab, tw, flex, limb):
    # joint frame: x lateral (out of the body), y forward, z down; the upper
    # limb points along Rz(ab) Ry(el) z = (sin el cos ab, sin el sin ab, cos el)
    # there; the lower limb is swung about the upper limb's y axis, forward
    # for elbows, backward for knees
    side, kind = limb
    first, upper, (top, middle, end), l_upper, l_lower, offset = LIMBS[limb]
    i = POSE_INDEX[first]
    pose = rest_pose()
    pose[i:i + 4] = el, ab, tw, flex
    j = MODEL.joints(pose)
    e, a = np.radians([el, ab])
    lateral = 1.0 if side == "l" else -1.0
    up = np.array([np.sin(e) * np.sin(a), lateral * np.sin(e) * np.cos(a), -np.cos(e)])
    np.testing.assert_allclose(j[J[top]], offset, atol=1e-9)
    np.testing.assert_allclose((j[J[middle]] - j[J[top]]) / l_upper, up, atol=1e-12)
    # the whole rotation, from the documented joint frame (columns: lateral,
    # forward, down in the torso frame) and scipy's Z-Y-Z; right = mirrored left
    B = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    E = Rotation.from_euler("ZYZ", [ab, el, tw], degrees=True).as_matrix()
    R_upper = B @ E @ B.T
    if side == "r":
        R_upper = MIRROR @ R_upper @ MIRROR
    swing = flex if kind == "arm" else -flex  # elbows forward (+x), knees backward
    R_lower = R_upper @ Rotation.from_euler("y", -swing, degrees=True).as_matrix()
    kin = MODEL.forward_kinematics(pose)
    np.testing.assert_allclose(kin.rotations[P[upper]], R_upper, atol=1e-12)
    np.testing.assert_allclose(kin.rotations[P[upper.replace("upper", "lower")]], R_lower,
                               atol=1e-12)
    s_ = np.radians(swing)
    local = np.array([np.sin(s_), 0.0, -np.cos(s_)])  # the lower limb in the upper's frame
    np.testing.assert_allclose((j[J[end]] - j[J[middle]]) / l_lower, R_upper @ local,
                               atol=1e-12)


def test_twist_with_a_bent_elbow():
    # left elbow bent 90 (forearm forward), then twist 90: the forearm turns
    # about the hanging upper arm towards the body's midline (-y)
    pose = pose_with(l_elbow_flexion=90.0, l_shoulder_twist=90.0,
                     r_elbow_flexion=90.0, r_shoulder_twist=90.0)
    j = MODEL.joints(pose)
    np.testing.assert_allclose(unit(j[J["l_wrist"]] - j[J["l_elbow"]]), [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(unit(j[J["r_wrist"]] - j[J["r_elbow"]]), [0, 1, 0], atol=1e-12)
    # the upper arm itself does not move
    np.testing.assert_allclose(j[J["l_elbow"]], MODEL.joints(rest_pose())[J["l_elbow"]],
                               atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, 16, elements=st.floats(-360.0, 360.0)))
def test_right_side_is_the_mirror_image_of_the_left(limb_angles):
    # the same angles on both sides give the mirrored pose (y negated), with
    # the torso at rest and the root on the sagittal plane y = 0
    pose = rest_pose((100.0, 0.0, 900.0))
    pose[6:] = limb_angles
    mirrored = pose.copy()
    mirrored[6:10], mirrored[10:14] = pose[10:14], pose[6:10]
    mirrored[14:18], mirrored[18:22] = pose[18:22], pose[14:18]
    j, jm = MODEL.joints(pose), MODEL.joints(mirrored)
    def swap(name):
        return {"l_": "r_", "r_": "l_"}.get(name[:2], name[:2]) + name[2:]

    for name in JOINT_NAMES:
        np.testing.assert_allclose(jm[J[swap(name)]], MIRROR @ j[J[name]], atol=1e-9,
                                   err_msg=name)
    kin, kinm = MODEL.forward_kinematics(pose), MODEL.forward_kinematics(mirrored)
    for part in PART_NAMES:
        np.testing.assert_allclose(kinm.rotations[P[swap(part)]],
                                   MIRROR @ kin.rotations[P[part]] @ MIRROR, atol=1e-12)


# -- documented semantics, case by case ----------------------------------------------
def test_rest_pose_stands_upright_on_the_floor():
    z0 = MODEL.standing_root_z()
    pose = rest_pose((0.0, 0.0, z0))
    kin = MODEL.forward_kinematics(pose)
    np.testing.assert_array_equal(kin.rotations, np.broadcast_to(np.eye(3), (11, 3, 3)))
    j = kin.joints
    for side in "lr":
        # arms hang straight down
        for name in ("elbow", "wrist"):
            np.testing.assert_allclose(j[J[f"{side}_{name}"]][:2], j[J[f"{side}_shoulder"]][:2],
                                       atol=1e-12)
        assert j[J[f"{side}_wrist"]][2] == pytest.approx(
            j[J[f"{side}_shoulder"]][2] - SK.upper_arm_length - SK.lower_arm_length)
        # legs straight, ankles on the floor
        np.testing.assert_allclose(j[J[f"{side}_ankle"]][:2], j[J[f"{side}_hip"]][:2],
                                   atol=1e-12)
        assert j[J[f"{side}_ankle"]][2] == pytest.approx(0.0, abs=1e-9)
    # head above the neck above the root; left is +y
    assert j[J["head"]][2] > j[J["neck"]][2] > j[J["root"]][2] == z0
    assert j[J["l_shoulder"]][1] > 0 > j[J["r_shoulder"]][1]
    assert j[J["l_hip"]][1] > 0 > j[J["r_hip"]][1]
    # the lowest point of the body mesh is the bottom of the lower legs, at z = 0
    vertices, _, _ = MODEL.mesh_arrays(pose)
    assert vertices[:, 2].min() == pytest.approx(0.0, abs=1e-6)


def test_standing_root_z_of_the_default_adult():
    assert MODEL.standing_root_z() == pytest.approx(
        -SK.hip[2] + SK.upper_leg_length + SK.lower_leg_length)
    head_top = MODEL.standing_root_z() + SK.neck[2] + SK.head[2] + MODEL.shapes["head"].a * \
        MODEL.shapes["head"].a3
    assert 1700 < head_top < 1850  # "about 1.78 m tall"


@pytest.mark.parametrize("side, lateral", [("l", 1.0), ("r", -1.0)])
def test_arm_raised_sideways_forward_and_overhead(side, lateral):
    j0 = MODEL.joints(rest_pose())
    shoulder = j0[J[f"{side}_shoulder"]]
    reach = SK.upper_arm_length + SK.lower_arm_length
    cases = {
        # elevation 90, abduction 0: straight out sideways, at shoulder height
        (90.0, 0.0): [0.0, lateral, 0.0],
        # abduction 90: forward
        (90.0, 90.0): [1.0, 0.0, 0.0],
        # abduction 180: across the body, towards the midline
        (90.0, 180.0): [0.0, -lateral, 0.0],
        # negative abduction: behind
        (90.0, -90.0): [-1.0, 0.0, 0.0],
        # elevation 180: straight up, whatever the abduction
        (180.0, 0.0): [0.0, 0.0, 1.0],
        (180.0, 37.0): [0.0, 0.0, 1.0],
        # elevation 45 sideways
        (45.0, 0.0): [0.0, lateral * np.sqrt(0.5), -np.sqrt(0.5)],
    }
    for (el, ab), direction in cases.items():
        pose = pose_with(**{f"{side}_shoulder_elevation": el, f"{side}_shoulder_abduction": ab})
        j = MODEL.joints(pose)
        np.testing.assert_allclose(j[J[f"{side}_shoulder"]], shoulder, atol=1e-12)
        np.testing.assert_allclose(j[J[f"{side}_wrist"]], shoulder + reach * np.array(direction),
                                   atol=1e-9, err_msg=f"elevation {el}, abduction {ab}")


@pytest.mark.parametrize("side", "lr")
def test_elbow_flexion_swings_the_forearm_forward(side):
    pose = pose_with(**{f"{side}_elbow_flexion": 90.0})
    j = MODEL.joints(pose)
    np.testing.assert_allclose(j[J[f"{side}_wrist"]] - j[J[f"{side}_elbow"]],
                               [SK.lower_arm_length, 0.0, 0.0], atol=1e-9)
    # fully bent (beyond Table 3.1's 145) the hand reaches the shoulder
    j = MODEL.joints(pose_with(**{f"{side}_elbow_flexion": 180.0}))
    np.testing.assert_allclose(unit(j[J[f"{side}_wrist"]] - j[J[f"{side}_elbow"]]), [0, 0, 1],
                               atol=1e-12)


@pytest.mark.parametrize("side", "lr")
def test_knee_flexion_swings_the_lower_leg_backward(side):
    pose = pose_with(**{f"{side}_knee_flexion": 90.0})
    j = MODEL.joints(pose)
    np.testing.assert_allclose(j[J[f"{side}_ankle"]] - j[J[f"{side}_knee"]],
                               [-SK.lower_leg_length, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("side, lateral", [("l", 1.0), ("r", -1.0)])
def test_hip_elevation_raises_the_leg(side, lateral):
    hip = MODEL.joints(rest_pose())[J[f"{side}_hip"]]
    reach = SK.upper_leg_length + SK.lower_leg_length
    for ab, direction in ((90.0, [1.0, 0.0, 0.0]), (0.0, [0.0, lateral, 0.0])):
        pose = pose_with(**{f"{side}_hip_elevation": 90.0, f"{side}_hip_abduction": ab})
        j = MODEL.joints(pose)
        np.testing.assert_allclose(j[J[f"{side}_ankle"]], hip + reach * np.array(direction),
                                   atol=1e-9)
    # leg raised sideways, knee bent 90: the shin swings backward, horizontally
    pose = pose_with(**{f"{side}_hip_elevation": 90.0, f"{side}_knee_flexion": 90.0})
    j = MODEL.joints(pose)
    np.testing.assert_allclose(j[J[f"{side}_ankle"]] - j[J[f"{side}_knee"]],
                               [-SK.lower_leg_length, 0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("side, lateral", [("l", 1.0), ("r", -1.0)])
def test_abduction_turns_the_hinge_plane_with_the_limb(side, lateral):
    # arm raised sideways, elbow bent 90: the forearm points forward; swung
    # to the front by abduction 90 (a rotation about the vertical joint axis),
    # the same elbow flexion bends it towards the midline
    pose = pose_with(**{f"{side}_shoulder_elevation": 90.0, f"{side}_elbow_flexion": 90.0})
    j = MODEL.joints(pose)
    np.testing.assert_allclose(unit(j[J[f"{side}_wrist"]] - j[J[f"{side}_elbow"]]),
                               [1.0, 0.0, 0.0], atol=1e-12)
    pose = pose_with(pose, **{f"{side}_shoulder_abduction": 90.0})
    j = MODEL.joints(pose)
    np.testing.assert_allclose(unit(j[J[f"{side}_wrist"]] - j[J[f"{side}_elbow"]]),
                               [0.0, -lateral, 0.0], atol=1e-12)


def test_torso_twist_turns_the_subject():
    # twist 90: the subject faces +y, the left shoulder moves to the -x side
    pose = pose_with(rest_pose((10.0, 20.0, 1000.0)), torso_twist=90.0, l_elbow_flexion=90.0)
    j = MODEL.joints(pose)
    root = pose[:3]
    np.testing.assert_allclose(j[J["l_shoulder"]] - root,
                               [-SK.shoulder[1], 0.0, SK.shoulder[2]], atol=1e-9)
    np.testing.assert_allclose(j[J["r_shoulder"]] - root,
                               [SK.shoulder[1], 0.0, SK.shoulder[2]], atol=1e-9)
    # the bent forearm points the way the subject faces
    np.testing.assert_allclose(unit(j[J["l_wrist"]] - j[J["l_elbow"]]), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(j[J["neck"]], root + SK.neck, atol=1e-9)


@pytest.mark.parametrize("ab", [0.0, 90.0, -135.0])
def test_torso_elevation_leans_the_body_about_the_root(ab):
    el = 30.0
    pose = pose_with(rest_pose((0.0, 0.0, 1000.0)), torso_elevation=el, torso_abduction=ab)
    j = MODEL.joints(pose)
    np.testing.assert_allclose(j[J["root"]], pose[:3], atol=1e-12)
    e, a = np.radians([el, ab])
    lean = np.array([np.sin(e) * np.cos(a), np.sin(e) * np.sin(a), np.cos(e)])
    np.testing.assert_allclose(unit(j[J["neck"]] - j[J["root"]]), lean, atol=1e-12)
    # the legs hang from the leaning hips, along the leaning body
    np.testing.assert_allclose(unit(j[J["l_ankle"]] - j[J["l_hip"]]), -lean, atol=1e-12)
    # every joint keeps its distance from the root
    j0 = MODEL.joints(rest_pose((0.0, 0.0, 1000.0)))
    np.testing.assert_allclose(np.linalg.norm(j - pose[:3], axis=1),
                               np.linalg.norm(j0 - pose[:3], axis=1), atol=1e-9)


# -- batches and the Kinematics object -------------------------------------------------
def test_batch_equals_one_at_a_time():
    rng = np.random.default_rng(2)
    poses = random_poses(rng, 40)
    kin = MODEL.forward_kinematics(poses)
    assert kin.rotations.shape == (40, 11, 3, 3)
    assert kin.centers.shape == (40, 11, 3)
    assert kin.joints.shape == (40, 15, 3)
    for n in range(40):
        one = MODEL.forward_kinematics(poses[n])
        np.testing.assert_allclose(kin.rotations[n], one.rotations, rtol=0, atol=1e-15)
        np.testing.assert_allclose(kin.centers[n], one.centers, rtol=0, atol=1e-12)
        np.testing.assert_allclose(kin.joints[n], one.joints, rtol=0, atol=1e-12)
    # any leading shape
    kin2 = MODEL.forward_kinematics(poses.reshape(4, 10, 22))
    np.testing.assert_allclose(kin2.joints.reshape(40, 15, 3), kin.joints, atol=1e-12)
    np.testing.assert_allclose(MODEL.joints(poses), kin.joints, atol=0)


def test_bad_pose_shape_is_rejected():
    with pytest.raises(ValueError, match="22"):
        MODEL.forward_kinematics(np.zeros(21))
    with pytest.raises(ValueError, match="22"):
        MODEL.forward_kinematics(np.zeros((3, 23)))


def test_transforms_are_consistent_with_rotations_and_centers():
    rng = np.random.default_rng(3)
    kin = MODEL.forward_kinematics(random_poses(rng, 5))
    H = kin.transforms
    assert H.shape == (5, 11, 4, 4)
    np.testing.assert_array_equal(H[..., :3, :3], kin.rotations)
    np.testing.assert_array_equal(H[..., :3, 3], kin.centers)
    np.testing.assert_array_equal(H[..., 3, :], np.broadcast_to([0, 0, 0, 1.0], (5, 11, 4)))
    points = rng.normal(size=(7, 3)) * 100
    for k in range(11):
        world = kin.to_world(points, k)
        assert world.shape == (5, 7, 3)
        homogeneous = np.concatenate([points, np.ones((7, 1))], axis=1)
        expected = np.einsum("nij,mj->nmi", H[:, k], homogeneous)[..., :3]
        np.testing.assert_allclose(world, expected, atol=1e-9)
        np.testing.assert_allclose(
            world, np.einsum("nij,mj->nmi", kin.rotations[:, k], points)
            + kin.centers[:, k, None, :], atol=1e-9)


def test_kinematics_is_a_plain_record():
    kin = MODEL.forward_kinematics(rest_pose())
    assert isinstance(kin, Kinematics)
    assert dataclasses.is_dataclass(kin)
    with pytest.raises(dataclasses.FrozenInstanceError):
        kin.joints = None


# -- the posed mesh ------------------------------------------------------------------
def test_mesh_arrays_covers_every_part():
    rng = np.random.default_rng(4)
    pose = random_poses(rng, 1, angle=120.0)[0]
    n_u, n_v = 9, 12
    vertices, faces, part_of_face = MODEL.mesh_arrays(pose, n_u, n_v)
    per_part = 2 * (n_u - 2) * n_v
    per_vertex = 2 + (n_u - 2) * n_v
    assert vertices.shape == (11 * per_vertex, 3)
    assert faces.shape == (11 * per_part, 3)
    assert part_of_face.shape == (11 * per_part,)
    np.testing.assert_array_equal(np.bincount(part_of_face), np.full(11, per_part))
    assert faces.min() == 0 and faces.max() == len(vertices) - 1
    kin = MODEL.forward_kinematics(pose)
    for k, shape in enumerate(MODEL.part_shapes):
        f = faces[part_of_face == k]
        v = vertices[np.unique(f)]
        assert np.unique(f).size == per_vertex  # each part's own vertices
        # back in the part frame, the vertices are on the part's surface
        local = (v - kin.centers[k]) @ kin.rotations[k]
        np.testing.assert_allclose(shape.inside_outside(local), 1.0, atol=1e-9)
    # closed: every edge used twice, in opposite directions
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    assert len(np.unique(edges, axis=0)) == len(edges)
    assert set(map(tuple, edges.tolist())) == set(map(tuple, edges[:, ::-1].tolist()))


def test_part_shapes_follow_part_names():
    shapes = MODEL.part_shapes
    assert len(shapes) == len(PART_NAMES) == 11
    assert shapes[P["l_upper_arm"]] is shapes[P["r_upper_arm"]] is MODEL.shapes["upper_arm"]
    assert shapes[P["l_lower_leg"]] is MODEL.shapes["lower_leg"]
    assert shapes[P["head"]] is MODEL.shapes["head"]


# -- projections --------------------------------------------------------------------
def test_projected_joints_agree_with_opencv():
    import cv2

    from hiatrack.synth.rig import RigSpec, corner_rig

    rig = corner_rig(RigSpec(size=(320, 240)), rng=np.random.default_rng(7), distortion=True)
    rng = np.random.default_rng(8)
    poses = random_poses(rng, 30, angle=180.0)
    poses[:, :3] = rng.uniform([-500, -500, 800], [500, 500, 1300], (30, 3))
    joints = MODEL.joints(poses).reshape(-1, 3)
    for cam in rig:
        assert np.any(cam.dist != 0)
        # also with the full rational + thin-prism model
        full = dataclasses.replace(cam, dist=np.concatenate(
            [cam.dist, [0.01, -0.002, 0.003, 1e-3, -2e-4, 5e-4, -1e-4]]))
        for camera in (cam, full):
            got = camera.project(joints)
            expected, _ = cv2.projectPoints(joints.reshape(-1, 1, 3), camera.rvec,
                                            camera.t.astype(np.float64), camera.K, camera.dist)
            np.testing.assert_allclose(got, expected.reshape(-1, 2), rtol=0, atol=1e-6)
            # the joints of these poses are in view
            assert np.all(camera.world_to_camera(joints)[:, 2] > 0)
    # the batch shape is kept
    assert rig.cameras[0].project(MODEL.joints(poses)).shape == (30, 15, 2)


@pytest.mark.parametrize("limb", [0, 1, 2, 3])
def test_kinematics_of_one_limb_equal_the_full(limb):
    """``limbs=`` computes the torso, head and the limbs asked for exactly
    as the full kinematics does (to the bit), the other limbs NaN."""
    poses = random_poses(np.random.default_rng(limb), 7)
    full = MODEL.forward_kinematics(poses)
    part = MODEL.forward_kinematics(poses, limbs=(limb,))
    keep = [0, 1, 2, 3 + 2 * limb, 4 + 2 * limb]
    np.testing.assert_array_equal(part.rotations[:, keep], full.rotations[:, keep])
    np.testing.assert_array_equal(part.centers[:, keep], full.centers[:, keep])
    others = [k for k in range(11) if k not in keep]
    assert np.isnan(part.rotations[:, others]).all() and np.isnan(part.centers[:, others]).all()
    joints = [0, 1, 2, 3 + 3 * limb, 4 + 3 * limb, 5 + 3 * limb]
    np.testing.assert_array_equal(part.joints[:, joints], full.joints[:, joints])
