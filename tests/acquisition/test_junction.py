"""Where parts meet, by synthesis (hiatrack.acquisition.junction): the
crop, the cost against brute force, the model changes keeping what they
must keep, and each polish (head–neck–torso, shoulders, hips) recovering
a truth that was moved off."""

from __future__ import annotations

import numpy as np
import pytest


def _start(model):
    head, neck = model.shapes["head"], model.shapes["neck"]
    return {"a1": head.a1, "a2": head.a2, "a3": head.a3, "e1": head.e1, "dz": 0.0, "dx": 0.0,
            "r": neck.a1, "dt": 0.0}


def test_neck_extent_convention():
    from hiatrack.acquisition.junction import neck_extent

    centre, a3 = neck_extent(100.0)
    assert centre - a3 == pytest.approx(-20.0) and centre + a3 == pytest.approx(125.0)
    assert neck_extent(3.0) == neck_extent(10.0)


def test_crops_move_the_principal_point(scene):
    from hiatrack.acquisition.junction import junction_crops
    from hiatrack.body.pose import PART_NAMES

    model, pose, cams, labels = scene
    crops = junction_crops(labels, cams, margin=5)
    assert len(crops) == 2
    head_centre = model.forward_kinematics(pose).centers[PART_NAMES.index("head")]
    for (crop, lab), name in zip(crops, labels):
        full = labels[name]
        keys = (PART_NAMES.index("head") + 1, PART_NAMES.index("neck") + 1)
        ys, xs = np.nonzero(np.isin(full, keys))
        x0, y0 = xs.min() - 5, ys.min() - 5
        assert crop.size == (xs.max() - xs.min() + 11, ys.max() - ys.min() + 11)
        np.testing.assert_array_equal(lab, full[y0:y0 + crop.size[1], x0:x0 + crop.size[0]])
        np.testing.assert_allclose(crop.project(head_centre[None]),
                                   cams[name].project(head_centre[None]) - [x0, y0], atol=1e-9)


def test_disagreement_brute_force():
    from hiatrack.acquisition.junction import JUNCTION_PARTS, label_disagreement
    from hiatrack.body.pose import PART_NAMES

    rng = np.random.default_rng(3)
    keys = {PART_NAMES.index(p) + 1 for p in JUNCTION_PARTS}
    given = [rng.integers(0, 12, (7, 9)).astype(np.uint8) for _ in range(2)]
    rendered = [rng.integers(0, 12, (7, 9)).astype(np.uint8) for _ in range(2)]
    bad = total = 0
    for r, g in zip(rendered, given):
        for a, b in zip(r.ravel(), g.ravel()):
            bad += (a in keys or b in keys) and a != b
            total += b in keys
    assert label_disagreement(rendered, given) == pytest.approx(bad / total)
    assert label_disagreement(given, given) == 0.0


def test_model_change_keeps_the_rest(scene):
    from hiatrack.acquisition.junction import junction_model
    from hiatrack.body.pose import JOINT_NAMES, PART_NAMES

    model, pose, _, _ = scene
    same, same_pose = junction_model(model, pose, _start(model))
    np.testing.assert_allclose(same.joints(same_pose), model.joints(pose), atol=1e-9)
    for name in ("head", "torso", "upper_arm"):
        assert same.shapes[name] == model.shapes[name]
    # The torso's top up by 12 mm; the head (dz = 0) stays where it is.
    moved, moved_pose = junction_model(model, pose, {**_start(model), "dt": 12.0})
    before, after = model.joints(pose), moved.joints(moved_pose)
    up = model.forward_kinematics(pose).rotations[PART_NAMES.index("torso")][:, 2]
    for name, shift in (("neck", 12.0), ("root", 6.0)):  # the root: the torso's centre
        k = JOINT_NAMES.index(name)
        np.testing.assert_allclose(after[k] - before[k], shift * up, atol=1e-9)
    others = [i for i, n in enumerate(JOINT_NAMES) if n not in ("neck", "root")]
    np.testing.assert_allclose(after[others], before[others], atol=1e-9)
    kin_b, kin_a = model.forward_kinematics(pose), moved.forward_kinematics(moved_pose)
    t = PART_NAMES.index("torso")
    bottom_b = kin_b.centers[t] - model.shapes["torso"].a3 * up
    bottom_a = kin_a.centers[t] - moved.shapes["torso"].a3 * up
    np.testing.assert_allclose(bottom_a, bottom_b, atol=1e-9)


def test_polish_recovers_head_neck_and_torso_top(scene):
    from hiatrack.acquisition.junction import junction_model, polish_junction

    model, pose, cams, labels = scene
    start = _start(model)
    off = {**start, "a3": 0.9 * start["a3"], "e1": start["e1"] - 0.15, "r": 1.1 * start["r"],
           "dt": 10.0, "dz": 10.0}
    wrong, wrong_pose = junction_model(model, pose, off)
    fit = polish_junction(wrong, wrong_pose, labels, cams)
    assert fit.cost < 0.5 * fit.cost_before
    # Back towards the truth: the neck's radius and the torso's top (the
    # neck joint), which the labels show; the head's hidden cap may differ.
    from hiatrack.body.pose import JOINT_NAMES

    assert abs(fit.model.shapes["neck"].a1 / model.shapes["neck"].a1 - 1) < 0.05
    k = JOINT_NAMES.index("neck")
    assert np.linalg.norm(fit.model.joints(fit.pose)[k] - model.joints(pose)[k]) < 5.0
    assert fit.model.shapes["upper_arm"] == model.shapes["upper_arm"]


def test_limb_root_model_moves_the_pair(scene):
    from hiatrack.acquisition.junction import limb_root_model
    from hiatrack.acquisition.region import limb_swing
    from hiatrack.body.pose import JOINT_NAMES, POSE_INDEX

    model, pose, _, _ = scene
    start = {"sx": 0.0, "sy": 0.0, "sz": 0.0}
    for s in "lr":
        start[f"{s}p"], start[f"{s}q"] = limb_swing(pose[POSE_INDEX[f"{s}_shoulder_elevation"]],
                                                    pose[POSE_INDEX[f"{s}_shoulder_abduction"]])
    same, same_pose = limb_root_model(model, pose, start, "arm")
    np.testing.assert_allclose(same.joints(same_pose), model.joints(pose), atol=1e-6)
    moved, moved_pose = limb_root_model(model, pose, {**start, "sx": 3.0, "sy": 5.0}, "arm")
    shift = moved.joints(moved_pose) - model.joints(pose)
    R = model.forward_kinematics(pose).rotations[0]
    for name, sign in (("l", 1.0), ("r", -1.0)):
        for j in ("shoulder", "elbow", "wrist"):
            np.testing.assert_allclose(shift[JOINT_NAMES.index(f"{name}_{j}")],
                                       R @ [3.0, sign * 5.0, 0.0], atol=1e-6)
    legs = [i for i, n in enumerate(JOINT_NAMES) if "hip" in n or "knee" in n or "ankle" in n]
    np.testing.assert_allclose(shift[legs], 0.0, atol=1e-9)


@pytest.mark.parametrize("limb", ["arm", "leg"])
def test_polish_recovers_limb_roots(scene, limb):
    from hiatrack.acquisition.junction import LIMB_PAIRS, limb_root_model, polish_limb_roots
    from hiatrack.acquisition.region import limb_swing
    from hiatrack.body.pose import JOINT_NAMES, POSE_INDEX

    model, pose, cams, labels = scene
    joint = LIMB_PAIRS[limb][0]
    start = {"sx": 12.0, "sy": 12.0, "sz": -8.0}
    for s in "lr":
        start[f"{s}p"], start[f"{s}q"] = limb_swing(pose[POSE_INDEX[f"{s}_{joint}_elevation"]],
                                                    pose[POSE_INDEX[f"{s}_{joint}_abduction"]])
    wrong, wrong_pose = limb_root_model(model, pose, start, limb)
    fit = polish_limb_roots(wrong, wrong_pose, labels, cams, limb)
    assert fit.cost < 0.7 * fit.cost_before
    k = JOINT_NAMES.index(f"l_{joint}")
    before = np.linalg.norm(wrong.joints(wrong_pose)[k] - model.joints(pose)[k])
    after = np.linalg.norm(fit.model.joints(fit.pose)[k] - model.joints(pose)[k])
    assert after < 0.5 * before, (before, after)
    assert fit.model.shapes == model.shapes
