"""Motions: the key language, interpolation, limb directions and the
built-in sequences."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.body import DEFAULT_LIMITS, POSE_NAMES, default_model
from hiatrack.body.model import limb_rotation
from hiatrack.body.pose import JOINT_INDEX, POSE_INDEX
from hiatrack.errors import HiatrackError
from hiatrack.io.motion_toml import dumps_motion, loads_motion, read_motion
from hiatrack.synth.motion import (
    BUILTIN_MOTIONS,
    Motion,
    MotionKey,
    PersonMotion,
    builtin_motion,
    interpolate_pchip,
    limb_angles,
    limb_euler,
    reach,
)

MODEL = default_model()
DOWN = np.array([0.0, 0.0, -1.0])


def _motion(keys, interpolation="cubic", n_frames=40):
    return Motion(25.0, n_frames, (PersonMotion(tuple(MotionKey(f, v) for f, v in keys)),),
                  interpolation)


KEYS = [(0, {"l_elbow_flexion": 10.0, "root_x": 5.0}), (7, {"l_elbow_flexion": 80.0}),
        (15, {"l_elbow_flexion": 30.0, "torso_twist": 40.0}), (22, {"l_elbow_flexion": 31.0}),
        (39, {"l_elbow_flexion": 120.0})]


@pytest.mark.parametrize("interpolation", ["linear", "cubic"])
def test_interpolation_hits_the_keys_exactly(interpolation):
    poses = _motion(KEYS, interpolation).poses(MODEL)[0]
    i = POSE_INDEX["l_elbow_flexion"]
    for f, values in KEYS:
        assert poses[f, i] == values["l_elbow_flexion"]
    assert poses.shape == (40, 22)


def test_carry_over_and_rest_start():
    """A key sets only what it names; the first key starts from the rest pose
    standing on the floor."""
    poses = _motion(KEYS).poses(MODEL)[0]
    assert np.all(poses[:, POSE_INDEX["root_x"]] == 5.0)  # set once, carried over
    assert np.all(poses[:, POSE_INDEX["root_z"]] == MODEL.standing_root_z())
    twist = poses[:, POSE_INDEX["torso_twist"]]
    assert np.all(twist[:8] == 0.0) and twist[15] == 40.0 and np.all(twist[15:] == 40.0)
    others = [i for i, n in enumerate(POSE_NAMES)
              if n not in ("root_x", "root_z", "torso_twist", "l_elbow_flexion")]
    assert np.all(poses[:, others] == 0.0)
    frames, table = _motion(KEYS).people[0].key_table(MODEL)
    assert list(frames) == [0, 7, 15, 22, 39]
    assert table[1, POSE_INDEX["torso_twist"]] == 0.0 and table[3, POSE_INDEX["torso_twist"]] == 40


def test_linear_between_keys():
    poses = _motion(KEYS, "linear").poses(MODEL, times=[3.5])[0]
    assert poses[0, POSE_INDEX["l_elbow_flexion"]] == pytest.approx(10.0 + 70.0 * 3.5 / 7)


def test_cubic_is_scipys_pchip_and_c1():
    """Values and slopes agree with scipy's PchipInterpolator (the documented
    spline); the derivative is continuous at the keys; no overshoot."""
    from scipy.interpolate import PchipInterpolator

    rng = np.random.default_rng(0)
    x = np.cumsum(rng.uniform(1, 6, size=9))
    y = rng.uniform(-50, 50, size=(9, 3))
    y[4] = y[3]  # a flat segment
    t = np.linspace(x[0] - 2, x[-1] + 2, 501)
    ours = interpolate_pchip(x, y, t)
    inside = (t >= x[0]) & (t <= x[-1])
    np.testing.assert_allclose(ours[inside], PchipInterpolator(x, y)(t[inside]), atol=1e-9)
    np.testing.assert_array_equal(ours[t < x[0]], np.repeat(y[:1], np.sum(t < x[0]), 0))
    h = 1e-6
    for xk in x[1:-1]:
        left = (interpolate_pchip(x, y, [xk])[0] - interpolate_pchip(x, y, [xk - h])[0]) / h
        right = (interpolate_pchip(x, y, [xk + h])[0] - interpolate_pchip(x, y, [xk])[0]) / h
        np.testing.assert_allclose(left, right, atol=1e-3)
    i = np.clip(np.searchsorted(x, t[inside], side="right") - 1, 0, len(x) - 2)
    lo = np.minimum(y[i], y[i + 1]) - 1e-9
    hi = np.maximum(y[i], y[i + 1]) + 1e-9
    assert np.all((ours[inside] >= lo) & (ours[inside] <= hi))


def test_motion_file_round_trip(tmp_path):
    for name in BUILTIN_MOTIONS:
        motion = builtin_motion(name)
        path = tmp_path / f"{name}.toml"
        path.write_text(dumps_motion(motion))
        again = read_motion(path)
        assert again == motion
        np.testing.assert_array_equal(again.poses(MODEL), motion.poses(MODEL))


def test_motion_file_syntax(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text("""
fps = 30
frames = 10
interpolation = "linear"

[[person]]
name = "A"

[[person.keys]]
frame = 0
r_elbow_flexion = 20

[[person.keys]]
frame = 9
r_elbow_flexion = 110
""")
    motion = read_motion(path)
    assert motion.fps == 30.0 and motion.n_frames == 10 and motion.people[0].name == "A"
    poses = motion.poses(MODEL)
    assert poses[0, 9, POSE_INDEX["r_elbow_flexion"]] == 110.0


BAD = [
    ("fps = 25\nframes = 5\n[[person]]\nkeys = [{frame = 0, l_elbo_flexion = 3}]\n",
     "l_elbo_flexion"),
    ("fps = 25\nframes = 5\ncolour = 1\n[[person]]\nkeys = [{frame = 0}]\n", "colour"),
    ("fps = 25\nframes = 5\n[[person]]\nkeys = [{frame = 3}, {frame = 2}]\n", "increase"),
    ("fps = 25\nframes = 5\n[[person]]\nkeys = [{frame = 7}]\n", "outside"),
    ("fps = 25\nframes = 5\ninterpolation = \"spline\"\n[[person]]\nkeys = [{frame = 0}]\n",
     "interpolation"),
    ("frames = 5\n[[person]]\nkeys = [{frame = 0}]\n", "fps"),
    ("fps = 25\nframes = 5\n", "person"),
    ("fps = 25\nframes = 5\n[[person]]\nkeys = [{frame = 0, root_x = \"a\"}]\n", "root_x"),
    ("fps = 25\nframes = 5\n[[person]]\nkeys = [{frame = 0.5}]\n", "whole number"),
    ("fps = 25\nframes = 5\n[[person]]\nkeys = [{frame = 0}]\nspeed = 3\n", "speed"),
    ("fps = 25\nframes = 5\n[[person]]\nkeys = [{frame = 0}\n", "malformed"),
]


@pytest.mark.parametrize("text, word", BAD)
def test_bad_motion_files_name_the_file(tmp_path, text, word):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(HiatrackError) as exc:
        read_motion(path)
    message = str(exc.value)
    assert str(path) in message and word in message and "\n" not in message


def test_unknown_builtin():
    with pytest.raises(HiatrackError, match="turn-walk"):
        builtin_motion("moonwalk")
    with pytest.raises(HiatrackError, match="<motion>"):
        loads_motion("fps = 1\n")


@pytest.mark.parametrize("name", sorted(BUILTIN_MOTIONS))
@pytest.mark.parametrize("n_frames", [None, 7, 75])
def test_builtins_within_limits_on_the_floor(name, n_frames):
    motion = builtin_motion(name, MODEL, n_frames=n_frames)
    poses = motion.poses(MODEL)
    assert poses.shape == (motion.n_people, n_frames or BUILTIN_MOTIONS[name][1], 22)
    assert np.all(DEFAULT_LIMITS.contains(poses)), name
    ankles = MODEL.joints(poses)[..., [JOINT_INDEX["l_ankle"], JOINT_INDEX["r_ankle"]], 2]
    np.testing.assert_allclose(ankles.min(axis=-1), 0.0, atol=1e-9)  # on the floor
    # limbs off the gimbal singularity of Z-Y-Z (hanging straight down)
    for side in "lr":
        for joint in ("shoulder", "hip"):
            assert np.all(poses[..., POSE_INDEX[f"{side}_{joint}_elevation"]] >= 2.5)


def test_builtins_with_another_model():
    import dataclasses

    tall = dataclasses.replace(MODEL, skeleton=dataclasses.replace(
        MODEL.skeleton, upper_leg_length=480.0, lower_leg_length=500.0))
    for name in BUILTIN_MOTIONS:
        poses = builtin_motion(name, tall).poses(tall)
        assert np.all(DEFAULT_LIMITS.contains(poses)), name


def test_two_elbow_rotation_is_the_dissertations():
    poses = builtin_motion("two-elbow-rotation").poses(MODEL)[0]
    kin = MODEL.forward_kinematics(poses)
    joints = kin.joints
    R_torso = kin.rotations[:, 2]  # torso frame -> world
    for side in "lr":
        assert np.all(poses[:, POSE_INDEX[f"{side}_shoulder_elevation"]] == 90.0)
        assert np.all(poses[:, POSE_INDEX[f"{side}_elbow_flexion"]] == 90.0)
        ab = poses[:, POSE_INDEX[f"{side}_shoulder_abduction"]]
        assert ab[0] == 0.0 and ab.max() == 60.0
        shoulder, elbow, wrist = (joints[:, JOINT_INDEX[f"{side}_{j}"]]
                                  for j in ("shoulder", "elbow", "wrist"))
        # in the torso frame: upper arm horizontal, forearm straight up, at every frame
        upper = np.einsum("tji,tj->ti", R_torso, elbow - shoulder)
        fore = np.einsum("tji,tj->ti", R_torso, wrist - elbow)
        np.testing.assert_allclose(upper[:, 2], 0.0, atol=1e-9)
        np.testing.assert_allclose(fore, np.tile([0, 0, MODEL.skeleton.lower_arm_length],
                                                 (len(fore), 1)), atol=1e-9)
    # arms forward: the elbows move to the front (+x) while the torso leans back
    k = int(np.argmax(poses[:, POSE_INDEX["l_shoulder_abduction"]]))
    elbow_x = joints[:, JOINT_INDEX["l_elbow"], 0]
    assert elbow_x[k] > 200 and abs(elbow_x[0]) < 1e-9
    assert joints[k, JOINT_INDEX["head"], 0] < joints[0, JOINT_INDEX["head"], 0] - 30


def test_turn_walk_sweeps_continuously():
    motion = builtin_motion("turn-walk", n_frames=60)
    poses = motion.poses(MODEL)[0]
    joints = MODEL.joints(poses)
    root = poses[:, :2]
    np.testing.assert_allclose(np.hypot(root[:, 0], root[:, 1]), 650.0, atol=1e-6)
    heading = np.degrees(np.arctan2(np.diff(root[:, 1]), np.diff(root[:, 0])))
    twist = poses[:-1, POSE_INDEX["torso_twist"]] + 0.5 * np.diff(
        poses[:, POSE_INDEX["torso_twist"]])
    np.testing.assert_allclose((heading - twist + 180) % 360 - 180, 0.0, atol=0.5)
    for side in "lr":
        ab = poses[:, POSE_INDEX[f"{side}_hip_abduction"]]
        assert np.all(np.abs(np.diff(ab)) < 90.0)  # no +90 / -90 flips
        assert ab.max() > 60 and ab.min() < -60  # the leg swings through the vertical
        assert poses[:, POSE_INDEX[f"{side}_knee_flexion"]].max() > 50
    # the ankles swing forward and back relative to the hips (in the heading frame)
    h = np.radians(poses[:, POSE_INDEX["torso_twist"]])
    fwd = np.stack([np.cos(h), np.sin(h)], 1)
    rel = np.sum((joints[:, JOINT_INDEX["l_ankle"], :2] - joints[:, JOINT_INDEX["l_hip"], :2])
                 * fwd, axis=1)
    assert rel.max() > 200 and rel.min() < -200
    # arms swing opposite to the legs
    rel_wrist = np.sum((joints[:, JOINT_INDEX["l_wrist"], :2]
                        - joints[:, JOINT_INDEX["l_shoulder"], :2]) * fwd, axis=1)
    assert np.corrcoef(rel, rel_wrist)[0, 1] < -0.8


def test_handshake_hands_meet():
    motion = builtin_motion("handshake")
    assert motion.n_people == 2
    poses = motion.poses(MODEL)
    joints = MODEL.joints(poses)
    a, b = joints[0, :, JOINT_INDEX["r_wrist"]], joints[1, :, JOINT_INDEX["r_wrist"]]
    gap = np.linalg.norm(a - b, axis=1)
    assert gap[0] > 400 and np.all(gap[8:] < 100)
    roots = poses[:, 0, :3]
    assert 800 < np.linalg.norm(roots[0] - roots[1]) < 1000
    assert poses[1, 0, POSE_INDEX["torso_twist"]] == 180.0  # facing each other


def test_limb_angles_inverts_limb_rotation():
    rng = np.random.default_rng(1)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    twist = rng.uniform(-90, 90, size=200)
    for right in (False, True):
        el, ab = limb_angles(d, twist, right=right)
        axis = limb_rotation(el, ab, twist, right=right) @ DOWN
        np.testing.assert_allclose(axis, d, atol=1e-12)
        # and back: angles -> axis -> the same angles
        el0, ab0 = rng.uniform(1, 179, 200), rng.uniform(-179, 179, 200)
        axis = limb_rotation(el0, ab0, twist, right=right) @ DOWN
        el1, ab1 = limb_angles(axis, twist, right=right)
        np.testing.assert_allclose(el1, el0, atol=1e-9)
        np.testing.assert_allclose(ab1, ab0, atol=1e-9)


def test_limb_angles_known_directions():
    # a left arm straight out to the left: elevation 90, abduction 0; forward: abduction 90
    assert limb_angles([0, 1, 0], right=False) == pytest.approx((90.0, 0.0))
    assert limb_angles([1, 0, 0], right=False) == pytest.approx((90.0, 90.0))
    assert limb_angles([0, -1, 0], right=True) == pytest.approx((90.0, 0.0))
    assert limb_angles([-1, 0, -1], right=True) == pytest.approx((45.0, -90.0))


def test_limb_euler_orients_the_hinge():
    rng = np.random.default_rng(2)
    for _ in range(50):
        d, f = rng.normal(size=3), rng.normal(size=3)
        d /= np.linalg.norm(d)
        for right in (False, True):
            el, ab, tw = limb_euler(d, f, right=right)
            R = limb_rotation(el, ab, tw, right=right)
            np.testing.assert_allclose(R @ DOWN, d, atol=1e-9)
            x = f - np.dot(f, d) * d
            np.testing.assert_allclose(R @ [1.0, 0, 0], x / np.linalg.norm(x), atol=1e-9)
    with pytest.raises(ValueError):
        limb_euler([0, 0, 1.0], [0, 0, 2.0], right=False)


def test_reach_puts_the_wrist_on_the_target():
    pose = np.zeros(22)
    pose[:3] = (100.0, -50.0, MODEL.standing_root_z())
    pose[5] = 30.0
    for side in "lr":
        target = np.array([450.0, 20.0 if side == "l" else -120.0, 1100.0])
        out = reach(MODEL, pose, side, target)
        wrist = MODEL.joints(out)[JOINT_INDEX[f"{side}_wrist"]]
        np.testing.assert_allclose(wrist, target, atol=1e-6)
        elbow = MODEL.joints(out)[JOINT_INDEX[f"{side}_elbow"]]
        assert elbow[2] < MODEL.joints(out)[JOINT_INDEX[f"{side}_shoulder"], 2]  # bends down
