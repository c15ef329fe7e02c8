"""Tests of hiatrack.body.limits (Table 3.1 of the dissertation) and of the
names and pose parsing of hiatrack.body.pose (FORMATS.md, "Pose vector").

References: Table 3.1 and FORMATS.md, typed out here; brute-force
comparison with the bounds for ``contains`` and ``clip``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hiatrack.body import (
    DEFAULT_LIMITS,
    JOINT_NAMES,
    PART_LABELS,
    PART_NAMES,
    POSE_NAMES,
    UNIT_NAMES,
    UNIT_OF_PART,
    JointLimits,
    pose_from_dict,
    rest_pose,
)
from hiatrack.body.limits import JointLimit
from hiatrack.body.pose import UNIT_INDEX_OF_PART, UNIT_PARAMETERS, parse_pose_option
from hiatrack.errors import HiatrackError

# FORMATS.md, "Pose vector", in file order
FORMATS_POSE_NAMES = """
root_x root_y root_z
torso_elevation torso_abduction torso_twist
l_shoulder_elevation l_shoulder_abduction l_shoulder_twist l_elbow_flexion
r_shoulder_elevation r_shoulder_abduction r_shoulder_twist r_elbow_flexion
l_hip_elevation l_hip_abduction l_hip_twist l_knee_flexion
r_hip_elevation r_hip_abduction r_hip_twist r_knee_flexion
""".split()
FORMATS_JOINT_NAMES = ("root neck head l_shoulder l_elbow l_wrist r_shoulder r_elbow r_wrist "
                       "l_hip l_knee l_ankle r_hip r_knee r_ankle").split()

# Table 3.1 (degrees); the twist printed "90 .. -90" read as -90 .. 90
TABLE_3_1 = {
    "shoulder_elevation": (0.0, 180.0),
    "shoulder_abduction": (-45.0, 180.0),
    "shoulder_twist": (-90.0, 90.0),
    "elbow_flexion": (0.0, 145.0),
    "hip_elevation": (0.0, 145.0),
    "knee_flexion": (0.0, 145.0),
}
UNBOUNDED = ["root_x", "root_y", "root_z", "torso_elevation", "torso_abduction", "torso_twist",
             "l_hip_abduction", "l_hip_twist", "r_hip_abduction", "r_hip_twist"]


# -- names ----------------------------------------------------------------
def test_names_are_those_of_formats_md():
    assert list(POSE_NAMES) == FORMATS_POSE_NAMES
    assert list(JOINT_NAMES) == FORMATS_JOINT_NAMES


def test_part_labels_and_units():
    assert PART_NAMES == ("head", "neck", "torso", "l_upper_arm", "l_lower_arm", "r_upper_arm",
                          "r_lower_arm", "l_upper_leg", "l_lower_leg", "r_upper_leg",
                          "r_lower_leg")
    assert PART_LABELS == {name: k + 1 for k, name in enumerate(PART_NAMES)}
    assert UNIT_NAMES == ("torso_head", "l_arm", "r_arm", "l_leg", "r_leg")
    assert [UNIT_NAMES[i] for i in UNIT_INDEX_OF_PART] == [UNIT_OF_PART[p] for p in PART_NAMES]
    assert UNIT_OF_PART["r_lower_leg"] == "r_leg" and UNIT_OF_PART["neck"] == "torso_head"
    # every pose parameter moves exactly one unit
    together = [n for unit in UNIT_NAMES for n in UNIT_PARAMETERS[unit]]
    assert sorted(together) == sorted(POSE_NAMES) and len(together) == 22
    assert all(n.startswith("l_shoulder") or n == "l_elbow_flexion"
               for n in UNIT_PARAMETERS["l_arm"])


def test_rest_pose():
    pose = rest_pose()
    assert pose.shape == (22,) and pose.dtype == np.float64
    assert not pose.any()
    pose = rest_pose((1.0, 2.0, 3.0))
    np.testing.assert_array_equal(pose[:3], [1.0, 2.0, 3.0])
    assert not pose[3:].any()


# -- Table 3.1 ----------------------------------------------------------------
def test_default_limits_are_table_3_1():
    for side in "lr":
        for name, (low, high) in TABLE_3_1.items():
            lim = DEFAULT_LIMITS[f"{side}_{name}"]
            assert (lim.low, lim.high) == (low, high), f"{side}_{name}"
    for name in UNBOUNDED:
        assert (DEFAULT_LIMITS[name].low, DEFAULT_LIMITS[name].high) == (-math.inf, math.inf)
    lower, upper = DEFAULT_LIMITS.lower, DEFAULT_LIMITS.upper
    assert lower.shape == upper.shape == (22,)
    assert lower.dtype == upper.dtype == np.float64
    expected_lower = np.full(22, -np.inf)
    expected_upper = np.full(22, np.inf)
    for i, name in enumerate(POSE_NAMES):
        key = name[2:]
        if key in TABLE_3_1:
            expected_lower[i], expected_upper[i] = TABLE_3_1[key]
    np.testing.assert_array_equal(lower, expected_lower)
    np.testing.assert_array_equal(upper, expected_upper)
    assert [lim.name for lim in DEFAULT_LIMITS.limits] == list(POSE_NAMES)


def test_contains_includes_the_bounds():
    lower, upper = DEFAULT_LIMITS.lower, DEFAULT_LIMITS.upper
    assert DEFAULT_LIMITS.contains(rest_pose((1e6, -1e6, 1e4)))
    for i, name in enumerate(POSE_NAMES):
        if not np.isfinite(lower[i]):
            pose = rest_pose()
            pose[i] = -1e300
            assert DEFAULT_LIMITS.contains(pose), name
            pose[i] = 1e300
            assert DEFAULT_LIMITS.contains(pose), name
            continue
        for bound, outside in ((lower[i], -np.inf), (upper[i], np.inf)):
            pose = np.clip(rest_pose(), lower, upper)
            pose[i] = bound
            assert DEFAULT_LIMITS.contains(pose), f"{name} = {bound}"
            pose[i] = np.nextafter(bound, outside)
            assert not DEFAULT_LIMITS.contains(pose), f"{name} just beyond {bound}"
    pose = rest_pose()
    pose[9] = np.nan
    assert not DEFAULT_LIMITS.contains(pose)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (5, 22), elements=st.floats(-400.0, 400.0)))
def test_contains_and_clip_against_brute_force(poses):
    inside = DEFAULT_LIMITS.contains(poses)
    assert inside.shape == (5,) and inside.dtype == bool
    for pose, ok in zip(poses, inside):
        expected = all(lim.low <= x <= lim.high for lim, x in zip(DEFAULT_LIMITS.limits, pose))
        assert ok == expected
    clipped = DEFAULT_LIMITS.clip(poses)
    assert clipped.shape == poses.shape
    assert DEFAULT_LIMITS.contains(clipped).all()
    np.testing.assert_array_equal(DEFAULT_LIMITS.clip(clipped), clipped)
    for pose, c in zip(poses, clipped):
        for lim, x, y in zip(DEFAULT_LIMITS.limits, pose, c):
            assert y == min(max(x, lim.low), lim.high)
    # poses already inside are not changed
    np.testing.assert_array_equal(clipped[inside], poses[inside])


def test_contains_shapes():
    assert DEFAULT_LIMITS.contains(np.zeros((2, 3, 22))).shape == (2, 3)
    assert DEFAULT_LIMITS.contains(np.zeros(22)).shape == ()
    with pytest.raises(ValueError, match="22"):
        DEFAULT_LIMITS.contains(np.zeros(21))


def test_from_ranges():
    limits = JointLimits.from_ranges({"l_knee_flexion": (0, 120), "root_z": (None, 3000)})
    assert (limits["l_knee_flexion"].low, limits["l_knee_flexion"].high) == (0.0, 120.0)
    assert (limits["root_z"].low, limits["root_z"].high) == (-math.inf, 3000.0)
    assert limits["r_knee_flexion"].low == -math.inf
    assert JointLimits.from_ranges({}).contains(np.full(22, 1e9))
    # a point range is allowed
    assert JointLimits.from_ranges({"torso_twist": (10, 10)})["torso_twist"].high == 10.0


def test_bad_limits_are_rejected():
    with pytest.raises(HiatrackError, match="l_knee_flexion.*low 90.0 > high 10.0"):
        JointLimits.from_ranges({"l_knee_flexion": (90, 10)})
    with pytest.raises(HiatrackError, match="elbow"):
        JointLimits.from_ranges({"elbow": (0, 10)})
    with pytest.raises(HiatrackError, match="unknown pose parameter 'elbow'"):
        JointLimit("elbow", 0.0, 1.0)
    with pytest.raises(HiatrackError, match="low"):
        JointLimit("root_x", math.nan, 1.0)
    # every parameter, in pose order
    limits = DEFAULT_LIMITS.limits
    with pytest.raises(HiatrackError, match="pose order"):
        JointLimits(tuple(reversed(limits)))
    with pytest.raises(HiatrackError, match="pose order"):
        JointLimits(limits[:-1])
    with pytest.raises(HiatrackError, match="pose order"):
        JointLimits(limits + limits[:1])


# -- pose_from_dict and parse_pose_option -----------------------------------------------
def test_pose_from_dict():
    pose = pose_from_dict({"root_z": 1000, "l_elbow_flexion": "45.5"})
    expected = rest_pose((0.0, 0.0, 1000.0))
    expected[POSE_NAMES.index("l_elbow_flexion")] = 45.5
    np.testing.assert_array_equal(pose, expected)
    base = np.arange(22.0)
    pose = pose_from_dict({"torso_twist": -5.0}, base=base)
    assert pose[5] == -5.0 and pose[4] == 4.0
    assert base[5] == 5.0  # the base is not changed
    np.testing.assert_array_equal(pose_from_dict({}), rest_pose())


def test_pose_from_dict_errors_name_the_problem():
    with pytest.raises(HiatrackError, match=r"poses\.toml: unknown pose parameter\(s\) "
                                            r"l_elbow, rootz"):
        pose_from_dict({"rootz": 1.0, "l_elbow": 2.0}, source="poses.toml")
    with pytest.raises(HiatrackError, match=r"p: root_x must be a finite number, got 'abc'"):
        pose_from_dict({"root_x": "abc"}, source="p")
    with pytest.raises(HiatrackError, match="root_y must be a finite number"):
        pose_from_dict({"root_y": None})


def test_parse_pose_option_numbers():
    numbers = np.arange(22) * 1.5 - 3
    text = ",".join(repr(float(x)) for x in numbers)
    np.testing.assert_array_equal(parse_pose_option(text), numbers)
    np.testing.assert_array_equal(parse_pose_option(" " + text.replace(",", " , ") + " "),
                                  numbers)
    pose = parse_pose_option(",".join(["0"] * 21 + ["1e2"]))
    assert pose.shape == (22,) and pose.dtype == np.float64 and pose[-1] == 100.0


def test_parse_pose_option_names():
    pose = parse_pose_option("root_z=1170, l_shoulder_elevation = 90,l_elbow_flexion=45")
    expected = rest_pose((0.0, 0.0, 1170.0))
    expected[POSE_NAMES.index("l_shoulder_elevation")] = 90.0
    expected[POSE_NAMES.index("l_elbow_flexion")] = 45.0
    np.testing.assert_array_equal(pose, expected)


@pytest.mark.parametrize("text, message", [
    ("1,2,3", r"--pose: expected 22 numbers, got 3"),
    (",".join(["0"] * 23), r"expected 22 numbers, got 23"),
    ("", r"expected 22 numbers, got 0"),
    ("0,0,abc" + ",0" * 19, r"--pose: expected 22 numbers or name=value pairs"),
    ("root_z=1000,5", r"expected 22 numbers or name=value pairs"),
    ("root_q=1000", r"--pose: unknown pose parameter\(s\) root_q"),
    ("root_z=tall", r"--pose: root_z must be a finite number, got 'tall'"),
])
def test_parse_pose_option_errors(text, message):
    with pytest.raises(HiatrackError, match=message):
        parse_pose_option(text)


def test_parse_pose_option_names_its_source():
    with pytest.raises(HiatrackError, match=r"^--start-pose: "):
        parse_pose_option("1,2", source="--start-pose")
