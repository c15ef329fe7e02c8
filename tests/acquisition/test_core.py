"""The numerical core of acquisition: measurements on label images of known
geometry, triangulation, limb angles, the search, label noise."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st


def test_reliable_contour_brute_force():
    from hiatrack.acquisition.measure import reliable_contour

    lab = np.zeros((30, 40), np.uint8)
    lab[5:20, 5:15] = 3
    lab[5:20, 15:25] = 4  # touching part: its border is an occlusion boundary
    pts = reliable_contour(lab, 3)
    # Brute force: every (pixel, 4-neighbour) pair with the neighbour 0 and no
    # other label among the pixel's 8 neighbours.
    expected = set()
    for r in range(1, 29):
        for c in range(1, 39):
            if lab[r, c] != 3 or np.any((lab[r - 1:r + 2, c - 1:c + 2] != 3)
                                        & (lab[r - 1:r + 2, c - 1:c + 2] != 0)):
                continue
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                if lab[r + dr, c + dc] == 0:
                    expected.add((c + 0.5 * dc, r + 0.5 * dr))
    assert set(map(tuple, pts)) == expected
    assert pts[:, 0].max() <= 13  # nothing within a pixel of part 4


def test_measure_part_rectangle():
    from hiatrack.acquisition.measure import measure_part

    lab = np.zeros((120, 80), np.uint8)
    lab[20:100, 30:46] = 5  # 16 px wide, 80 px tall: l_lower_arm
    m = measure_part(lab, "l_lower_arm")
    assert m.ok
    np.testing.assert_allclose(m.direction, [0, -1], atol=1e-9)
    assert m.half_width == pytest.approx(8.0, rel=0.01)
    # The 1 % quantile ends (12.8 of 1280 pixels) lie in the last rows, whose
    # pixel footprints end at the region's edges.
    assert m.endpoints[0, 1] == pytest.approx(99.5, abs=1e-9)
    assert m.endpoints[1, 1] == pytest.approx(19.5, abs=1e-9)
    lab[20:22, 30:46] = 0  # 2 rows (2.5 %) fewer: the upper end moves 2 px
    assert measure_part(lab, "l_lower_arm").endpoints[1, 1] == pytest.approx(21.5, abs=1e-9)


def _cams():
    from hiatrack.camera import Camera

    K = np.array([[800.0, 0, 319.5], [0, 800.0, 239.5], [0, 0, 1]])
    a = Camera.look_at("A", K, np.zeros(5), [3000.0, 0, 1000], [0, 0, 1000])
    b = Camera.look_at("B", K, np.zeros(5), [0, 3000.0, 1100], [0, 0, 900])
    return a, b


def test_triangulate_and_plane_exact():
    from hiatrack.acquisition.geometry import line_in_plane, triangulate_part

    a, b = _cams()
    ends = np.array([[30.0, 200.0, 800.0], [-20.0, 120.0, 1150.0]])
    line = triangulate_part(a, a.project(ends), b, b.project(ends), ("A", "B"))
    np.testing.assert_allclose(line.endpoints, ends, atol=1e-6)
    # One view plus a plane that holds the segment gives it too.
    normal = np.cross(ends[1] - ends[0], [1.0, 0.0, 0.0])
    line = line_in_plane(a, a.project(ends), ends[0], normal, "A")
    np.testing.assert_allclose(line.endpoints, ends, atol=1e-6)


@given(st.floats(0.5, 80), st.floats(-40, 120), st.floats(0, 60), st.booleans(),
       st.booleans())
def test_limb_angles_invert_kinematics(elevation, abduction, flexion, right, arm):
    from hiatrack.acquisition.geometry import limb_angles
    from hiatrack.body.model import hinge_rotation, limb_rotation

    R_up = limb_rotation(elevation, abduction, 0.0, right=right)
    R_lo = R_up @ hinge_rotation(flexion, forward=arm)
    down = np.array([0.0, 0.0, -1.0])
    e, a, t, f = limb_angles(R_up @ down, R_lo @ down, right=right, arm=arm)
    assert e == pytest.approx(elevation, abs=1e-6)
    assert a == pytest.approx(abduction, abs=1e-6)
    assert f == pytest.approx(flexion, abs=1e-6)


def test_coarse_to_fine_finds_minimum():
    from hiatrack.acquisition.shape import Param, coarse_to_fine

    target = {"x": 1.37, "y": -0.42, "z": 0.5}

    def f(v):
        return sum((v[k] - target[k]) ** 2 for k in v) + abs(v["x"] - target["x"])

    params = [Param("x", 1.0, 0.1, 3.0, 0.3), Param("y", 0.0, -1, 1, 0.3),
              Param("z", 0.5, 0.5, 2.0, 0.3)]
    res = coarse_to_fine(f, params, grid=("x",), levels=12)
    assert res.values["x"] == pytest.approx(1.37, abs=1e-3)
    assert res.values["y"] == pytest.approx(-0.42, abs=1e-3)
    assert res.values["z"] == 0.5  # the bound


def test_contour_score_prefers_true_shape():
    """The true shape scores better than wider, narrower, longer ones on
    ray-cast labels of a single posed model."""
    from hiatrack.acquisition.measure import reliable_contour
    from hiatrack.acquisition.shape import contour_score, plane_data
    from hiatrack.body import default_model
    from hiatrack.body.pose import PART_NAMES
    from hiatrack.synth.acquisition import acquisition_pose, acquisition_rig, label_views

    model = default_model()
    pose = acquisition_pose(model)
    rig = acquisition_rig(model, pose, (320, 240))
    labels = label_views(model, pose, rig.cameras)
    kin = model.forward_kinematics(pose)
    k = PART_NAMES.index("l_upper_leg")
    place = (kin.rotations[k], kin.centers[k])
    datas = [plane_data(c, labels[c.name], k + 1, reliable_contour(labels[c.name], k + 1),
                        place[1]) for c in rig]
    true = model.shapes["upper_leg"]
    s0 = contour_score(true, [place, place], datas)
    assert s0 < 3.5  # mm: pixel-edge quantization, under 0.4 px of 9 mm
    import dataclasses

    for change in ({"a1": 95.0}, {"a2": 65.0}, {"a1": 95.0, "a2": 95.0}, {"e1": 1.0}):
        assert contour_score(dataclasses.replace(true, **change), [place, place], datas) > s0


def test_perturb_labels_moves_boundaries_only():
    from hiatrack.synth.acquisition import perturb_labels

    lab = np.zeros((60, 60), np.uint8)
    lab[10:50, 20:40] = 3
    lab[10:25, 20:40] = 1
    out = perturb_labels(lab, np.random.default_rng(3))
    changed = np.argwhere(out != lab)
    assert len(changed) > 20
    for r, c in changed:  # every change within 2 px of a boundary of the original
        win = lab[max(r - 2, 0):r + 3, max(c - 2, 0):c + 3]
        assert len(np.unique(win)) > 1
        assert out[r, c] in win


def test_view_camera_matches_rig_and_scaled_model():
    from hiatrack.body import default_model
    from hiatrack.synth.acquisition import (
        acquisition_pose,
        acquisition_rig,
        scaled_model,
        view_camera,
    )

    m = default_model()
    pose = acquisition_pose(m)
    rig = acquisition_rig(m, pose, (320, 240))
    for name, az in (("FRONT", 0.0), ("SIDE", 90.0)):
        cam = view_camera(m, pose, (320, 240), name, az)
        ref = rig.camera(name)
        np.testing.assert_allclose(cam.K, ref.K, rtol=1e-12)
        np.testing.assert_allclose(cam.R, ref.R, atol=1e-12)
        np.testing.assert_allclose(cam.t, ref.t, atol=1e-9)
    tall = scaled_model(m, length=1.1, width=0.9)
    assert tall.skeleton.upper_leg_length == pytest.approx(1.1 * 430)
    assert tall.shapes["torso"].a2 == pytest.approx(0.9 * 175)
    assert tall.skeleton.shoulder[1] == pytest.approx(0.9 * 200)
