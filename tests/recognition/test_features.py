"""Features from pose tracks (hiatrack.recognition.features): names by glob,
joint coordinates relative to the root, normalization ranges, lost frames and
gap filling."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.body import DEFAULT_LIMITS, POSE_NAMES, default_model
from hiatrack.errors import HiatrackError
from hiatrack.recognition.features import (
    FeatureSpec,
    fill_gaps,
    joint_feature_names,
    lost_frames,
    make_feature_spec,
    parameter_names,
    raw_features,
)


def test_parameter_globs_in_order_without_repeats():
    assert parameter_names("l_shoulder_*,l_elbow_flexion") == (
        "l_shoulder_elevation", "l_shoulder_abduction", "l_shoulder_twist", "l_elbow_flexion")
    assert parameter_names(["r_elbow_flexion", "*_elbow_flexion"]) == (
        "r_elbow_flexion", "l_elbow_flexion")
    assert parameter_names("*") == POSE_NAMES
    assert parameter_names(None) == ()


def test_unknown_parameter_lists_the_valid_names():
    with pytest.raises(HiatrackError) as err:
        parameter_names("l_shoulder_*,l_wrist_flexion")
    msg = str(err.value)
    assert "'l_wrist_flexion'" in msg and "l_elbow_flexion" in msg and "root_x" in msg
    assert "\n" not in msg


def test_joint_features_relative_to_the_root():
    assert joint_feature_names("l_wrist") == ("l_wrist.x", "l_wrist.y", "l_wrist.z")
    assert joint_feature_names("*_wrist.z") == ("l_wrist.z", "r_wrist.z")
    with pytest.raises(HiatrackError, match="origin"):
        joint_feature_names("root")
    with pytest.raises(HiatrackError, match="l_wrist"):
        joint_feature_names("l_hand")
    model = default_model()
    rng = np.random.default_rng(0)
    poses = np.zeros((4, 22))
    poses[:, :3] = rng.uniform(-1000, 1000, (4, 3))
    poses[:, 6] = 80.0
    joints = model.joints(poses)
    raw = raw_features(("l_wrist.x", "l_wrist.z", "l_shoulder_elevation"), poses, joints)
    assert np.allclose(raw[:, 0], joints[:, 5, 0] - joints[:, 0, 0])
    assert np.allclose(raw[:, 1], joints[:, 5, 2] - joints[:, 0, 2])
    assert np.all(raw[:, 2] == 80.0)
    # translation invariance: the same pose elsewhere gives the same joint features
    assert np.allclose(raw[:, :2], raw[0, :2])


def test_ranges_from_limits_and_from_data():
    names = ("l_elbow_flexion", "torso_twist", "root_x", "l_wrist.y")
    training = np.array([[10.0, 5.0, 100.0, -50.0], [40.0, 5.0, 300.0, 70.0]])
    spec = make_feature_spec(names, training=training)
    assert spec.low.tolist() == [DEFAULT_LIMITS["l_elbow_flexion"].low, -180, 100, -1200]
    assert spec.high.tolist() == [DEFAULT_LIMITS["l_elbow_flexion"].high, 180, 300, 1200]
    data = make_feature_spec(names, normalization="data", training=training)
    # torso_twist does not vary in the data: it keeps its limits range
    assert data.low.tolist() == [10, -180, 100, -50] and data.high.tolist() == [40, 180, 300, 70]
    x = data.normalize(training)
    assert np.allclose(x[:, 0], [0, 1]) and np.allclose(x[:, 3], [0, 1])
    with pytest.raises(HiatrackError, match="root"):
        make_feature_spec(("root_x",))
    with pytest.raises(HiatrackError, match="normalization"):
        make_feature_spec(names, normalization="zscore", training=training)


def test_spec_checks():
    with pytest.raises(HiatrackError, match="no features"):
        FeatureSpec((), [], [])
    with pytest.raises(HiatrackError, match="repeat"):
        FeatureSpec(("l_elbow_flexion", "l_elbow_flexion"), [0, 0], [1, 1])
    with pytest.raises(HiatrackError, match="low < high"):
        FeatureSpec(("l_elbow_flexion",), [1], [1])
    with pytest.raises(HiatrackError, match="unknown feature"):
        FeatureSpec(("elbow",), [0], [1])


def test_lost_frames_and_gap_filling():
    x = np.arange(20, dtype=float).reshape(10, 2)
    status = np.zeros(10, np.int8)
    status[[2, 3]] = 2
    x[6] = np.nan
    x[9] = np.nan
    lost = lost_frames(x, status)
    assert np.flatnonzero(lost).tolist() == [2, 3, 6, 9]
    filled, still = fill_gaps(np.where(lost[:, None], np.nan, x), lost, 2)
    assert np.flatnonzero(still).tolist() == [9]           # the end cannot be bridged
    assert np.allclose(filled[:9], np.arange(18, dtype=float).reshape(9, 2))
    _, still1 = fill_gaps(x, lost, 1)
    assert np.flatnonzero(still1).tolist() == [2, 3, 9]    # a gap of 2 > 1 stays
    assert np.all(np.isnan(fill_gaps(x, lost, 0)[0][lost]))
