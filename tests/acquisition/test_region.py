"""Placing parts by their labelled regions (hiatrack.acquisition.region):
the cost against brute force, the torso placement and the limb angles
recovered from exact labels, the depth of a limb seen in one view kept."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.acquisition.conftest import SIZE


def _regions(cams, labels, parts):
    from hiatrack.acquisition.region import region_data
    from hiatrack.body.pose import PART_NAMES

    return {p: [region_data(cams[v], labels[v], PART_NAMES.index(p) + 1) for v in labels]
            for p in parts}


def test_region_cost_brute_force(scene):
    """Missed part pixels plus covered background, counted pixel by pixel
    with a point-in-polygon test on every pixel centre."""
    from matplotlib.path import Path as MplPath

    from hiatrack.acquisition.region import region_cost, silhouette_px
    from hiatrack.body.pose import PART_NAMES

    model, pose, cams, labels = scene
    kin = model.forward_kinematics(pose)
    k = PART_NAMES.index("l_upper_arm")
    shape = model.part_shape("l_upper_arm")
    data = _regions(cams, labels, ["l_upper_arm"])["l_upper_arm"][0]
    for shift in ([0.0, 0.0, 0.0], [0.0, 25.0, -10.0]):
        c = kin.centers[k] + shift
        poly = silhouette_px(shape, kin.rotations[k], c, data.camera)
        ys, xs = np.mgrid[0:SIZE[1], 0:SIZE[0]]
        centres = np.stack([xs.ravel(), ys.ravel()], axis=1)
        inside = MplPath(poly).contains_points(centres).reshape(data.mask.shape)
        expected = ((data.mask & ~inside).sum() + (inside & data.background).sum()) / data.area
        got = region_cost(shape, kin.rotations[k], c, data)
        # Only pixel centres on the polygon's edge may differ.
        assert abs(got - expected) <= 2.0 / data.area, (shift, got, expected)
    assert region_cost(shape, kin.rotations[k], kin.centers[k], data) < 0.1
    assert region_cost(shape, kin.rotations[k], kin.centers[k] + [0, 25, -10], data) > 0.3


def test_region_cost_hidden_pixels_brute_force(scene):
    """With ``hidden``, another part's pixels inside the silhouette above a
    row count as background too, pixel by pixel; above row 0 nothing."""
    from matplotlib.path import Path as MplPath

    from hiatrack.acquisition.region import region_cost, row_sums, silhouette_px
    from hiatrack.body.pose import PART_NAMES

    model, pose, cams, labels = scene
    kin = model.forward_kinematics(pose)
    k = PART_NAMES.index("head")
    shape = model.part_shape("head")
    data = _regions(cams, labels, ["head"])["head"][0]
    neck = labels[next(iter(labels))] == PART_NAMES.index("neck") + 1
    c = kin.centers[k] - 40.0 * kin.rotations[k][:, 2]  # the head moved down into the neck
    poly = silhouette_px(shape, kin.rotations[k], c, data.camera)
    ys, xs = np.mgrid[0:SIZE[1], 0:SIZE[0]]
    inside = MplPath(poly).contains_points(
        np.stack([xs.ravel(), ys.ravel()], axis=1)).reshape(data.mask.shape)
    plain = region_cost(shape, kin.rotations[k], c, data)
    assert region_cost(shape, kin.rotations[k], c, data, hidden=(row_sums(neck), 0)) == plain
    for y in (int(poly[:, 1].max()) - 1, SIZE[1]):
        hidden = inside & neck & (ys < y)
        assert hidden.sum() > 0
        got = region_cost(shape, kin.rotations[k], c, data, hidden=(row_sums(neck), y))
        assert abs(got - plain - hidden.sum() / data.area) <= 2.0 / data.area


@given(st.floats(0.0, 80.0), st.floats(-180.0, 180.0))
def test_swing_round_trip(elevation, abduction):
    from hiatrack.acquisition.region import limb_swing, swing_angles

    e, a = swing_angles(*limb_swing(elevation, abduction))
    assert e == pytest.approx(elevation, abs=1e-9)
    if elevation > 1e-6:
        d = (a - abduction + 180.0) % 360.0 - 180.0
        assert abs(d) < 1e-6


def test_refine_placement_recovers_torso_tilt(scene):
    from hiatrack.acquisition.region import _rotation, refine_placement

    model, pose, cams, labels = scene
    kin = model.forward_kinematics(pose)
    R_true, c_true = kin.rotations[2], kin.centers[2]
    datas = _regions(cams, labels, ["torso"])["torso"]
    R0 = R_true @ _rotation(3.0, -2.0)
    fit = refine_placement(model.shapes["torso"], R0, c_true + [8.0, -6.0, 5.0], datas)
    tilt = np.degrees(np.arccos(np.clip(fit.R[:, 2] @ R_true[:, 2], -1, 1)))
    assert tilt < 0.6, tilt
    # 320 x 240: a pixel is about 9 mm at the subject.
    assert np.linalg.norm(fit.c - c_true) < 6.0, fit.c - c_true


def test_refine_limbs_recovers_angles_and_keeps_hidden_depth(scene):
    from hiatrack.acquisition.region import refine_limbs
    from hiatrack.body.pose import JOINT_NAMES, PART_NAMES, POSE_INDEX

    model, pose, cams, labels = scene
    limbs = [p for p in PART_NAMES if p not in ("head", "neck", "torso")]
    regions = _regions(cams, labels, limbs)
    start = np.array(pose, dtype=np.float64)
    start[POSE_INDEX["l_shoulder_elevation"]] += 4.0
    start[POSE_INDEX["l_elbow_flexion"]] += 5.0
    start[POSE_INDEX["l_hip_abduction"]] += 30.0  # elevation 4: 2 degrees of swing
    refined, evaluations = refine_limbs(model, start, regions)
    assert evaluations > 0
    joints_true = model.joints(pose)
    joints_fit = model.joints(refined)
    for name in ("l_elbow", "l_wrist", "l_knee", "l_ankle"):
        j = JOINT_NAMES.index(name)
        # Started 10-20 mm off; back within about a pixel (9 mm here).
        assert np.linalg.norm(joints_fit[j] - joints_true[j]) < 12.0, name
    # The right arm is hidden in the SIDE view: its start is moved forward
    # (the FRONT camera's depth), which the FRONT view cannot see; the
    # refinement keeps that depth instead of wandering.
    moved = np.array(pose, dtype=np.float64)
    moved[POSE_INDEX["r_shoulder_abduction"]] += 10.0
    front_axis = np.asarray(cams["FRONT"].R)[2]
    wrist = JOINT_NAMES.index("r_wrist")
    refined2, _ = refine_limbs(model, moved, regions)
    d0 = model.joints(moved)[wrist] @ front_axis
    d1 = model.joints(refined2)[wrist] @ front_axis
    assert abs(d1 - d0) < 10.0


def test_reliable_contour_behind_is_background():
    """A part known to lie behind counts as background: the contour equals
    the one of an image where that part is erased."""
    from hiatrack.acquisition.measure import reliable_contour

    lab = np.zeros((30, 40), np.uint8)
    lab[5:20, 5:15] = 3
    lab[5:20, 15:25] = 4
    lab[20:25, 5:25] = 5
    erased = np.where(lab == 4, 0, lab).astype(np.uint8)
    got = reliable_contour(lab, 3, behind=(4,))
    expected = reliable_contour(erased, 3)
    assert set(map(tuple, got)) == set(map(tuple, expected))
    assert got[:, 0].max() == pytest.approx(14.5)  # the border with part 4
    assert len(reliable_contour(lab, 3)) < len(got)


def test_behind_labels_side_view(scene):
    """In the SIDE view the torso lies behind the near (left) arm; in the
    FRONT view it does not; the head is never behind the neck."""
    from hiatrack.acquisition.fit import behind_labels, measure_geometry
    from hiatrack.body.pose import PART_NAMES

    _, _, cams, labels = scene
    geo = measure_geometry(labels, cams)
    torso = PART_NAMES.index("torso") + 1
    assert torso in behind_labels(cams["SIDE"], geo.lines, "l_upper_arm")
    assert torso not in behind_labels(cams["FRONT"], geo.lines, "l_upper_arm")
    assert PART_NAMES.index("head") + 1 not in behind_labels(cams["SIDE"], geo.lines, "neck")
