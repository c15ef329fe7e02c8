"""Whole-rig calibration on simulated detections (true projections plus
Gaussian noise, no rendering): exact recovery without noise, errors tied to
the noise, the world frames, and the user errors it reports."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hiatrack.calibration.board import Board
from hiatrack.calibration.rig_calibration import CalibrationConfig, calibrate_rig
from hiatrack.errors import HiatrackError
from hiatrack.geometry import rotation_angle_deg
from hiatrack.synth.calibration import (
    CaptureSpec,
    plan_capture,
    simulated_detections,
    truth_in_floor_frame,
    truth_in_reference_frame,
)
from hiatrack.synth.rig import corner_rig

BOARD = Board("checkerboard", 11, 8, 70.0)


def simulate(seed=0, *, sigma=0.0, spec=None, distortion=True, drop=()):
    """Detections of a planned capture: true corner projections plus noise;
    ``drop`` lists (camera, view-key prefix) whose detections are removed."""
    rng = np.random.default_rng(seed)
    rig = corner_rig(rng=rng, distortion=distortion)
    spec = spec or CaptureSpec(extrinsic_frames=12, intrinsic_views=8, floor_frame=False)
    plan = plan_capture(rig, BOARD, spec, rng)
    dets = simulated_detections(rig, BOARD, plan, sigma_px=sigma, rng=rng, drop=drop)
    return dets, rig, plan


def _errors(result, truth):
    out = {"f": 0.0, "pp": 0.0, "center": 0.0, "rot": 0.0}
    for cam in result.rig:
        t = truth.camera(cam.name)
        out["f"] = max(out["f"], abs(cam.fx / t.fx - 1), abs(cam.fy / t.fy - 1))
        out["pp"] = max(out["pp"], abs(cam.cx - t.cx), abs(cam.cy - t.cy))
        out["center"] = max(out["center"], np.linalg.norm(cam.center - t.center))
        out["rot"] = max(out["rot"], rotation_angle_deg(cam.R, t.R))
    return out


def test_exact_detections_give_the_exact_rig():
    dets, rig, _ = simulate(1)
    res = calibrate_rig(dets, BOARD, CalibrationConfig(intrinsics_model="fix_k3"))
    assert res.converged
    assert res.reference == "BACK" and res.rig.world == "BACK"
    assert res.rms_px < 1e-6
    err = _errors(res, truth_in_reference_frame(rig, "BACK"))
    assert err["f"] < 1e-8 and err["pp"] < 1e-5 and err["center"] < 1e-4 and err["rot"] < 1e-7
    # the chains of the ring: BACK's neighbours directly, FRONT (opposite) in two
    assert res.chains["LEFT"] == ("BACK", "LEFT")
    assert res.chains["RIGHT"] == ("BACK", "RIGHT")
    assert res.chains["FRONT"][1] in ("LEFT", "RIGHT")
    devs = {d.camera: d for d in res.deviations}
    assert set(devs) == {"FRONT", "LEFT", "RIGHT"}
    assert {devs["FRONT"].chain_a[1], devs["FRONT"].chain_b[1]} == {"LEFT", "RIGHT"}
    for d in devs.values():  # pairwise estimates from exact data agree exactly
        assert d.delta_t_normalized < 1e-6
        assert max(d.delta_rx_deg, d.delta_ry_deg, d.delta_rz_deg) < 1e-4


def test_errors_grow_with_the_noise_and_stay_bounded():
    """Detection noise of 0.05 px (what the detector achieves on the
    fixture's images) keeps every camera well inside the acceptance bounds;
    ten times the noise gives about ten times the error."""
    spec = CaptureSpec(extrinsic_frames=16, intrinsic_views=10, floor_frame=False)
    small = _errors(*_run(simulate(2, sigma=0.05, spec=spec)))
    large = _errors(*_run(simulate(2, sigma=0.5, spec=spec)))
    assert small["f"] < 2e-3 and small["pp"] < 3.0 and small["center"] < 25.0
    assert small["rot"] < 0.3
    for k in small:
        assert 3 < large[k] / small[k] < 30, k


def _run(sim):
    dets, rig, _ = sim
    res = calibrate_rig(dets, BOARD, CalibrationConfig(intrinsics_model="fix_k3"))
    return res, truth_in_reference_frame(rig, res.reference)


def test_rms_tied_to_the_noise():
    dets, _, _ = simulate(3, sigma=0.1)
    res = calibrate_rig(dets, BOARD, CalibrationConfig(intrinsics_model="fix_k3",
                                                       loss="linear"))
    # 2-D RMS of N(0, 0.1) per coordinate, less the parameters' share
    assert 0.12 < res.rms_px < 0.1 * np.sqrt(2)
    assert res.initial_rms_px > res.rms_px


def test_pinhole_model_on_ideal_lenses():
    dets, rig, _ = simulate(4, distortion=False)
    res = calibrate_rig(dets, BOARD, CalibrationConfig(intrinsics_model="pinhole"))
    for cam in res.rig:
        assert cam.fx == cam.fy
        assert not np.any(cam.dist)
    assert _errors(res, truth_in_reference_frame(rig, "BACK"))["center"] < 1e-4


def test_reference_option_sets_the_world():
    dets, rig, _ = simulate(5)
    res = calibrate_rig(dets, BOARD, CalibrationConfig(reference="LEFT"))
    assert res.rig.world == "LEFT"
    left = res.rig.camera("LEFT")
    np.testing.assert_allclose(left.R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(left.t, 0, atol=1e-9)
    assert _errors(res, truth_in_reference_frame(rig, "LEFT"))["center"] < 1e-4


def test_floor_frame_world():
    dets, rig, plan = simulate(6, spec=CaptureSpec(extrinsic_frames=12, intrinsic_views=8,
                                                   floor_frame=True))
    key = plan.floor_frame
    assert key in dets.extrinsics  # the floor board is seen

    class Capture:  # what truth_in_floor_frame reads
        board_poses = plan.board_poses
        floor_frame = key

    Capture.rig = rig
    res = calibrate_rig(dets, BOARD, CalibrationConfig(floor_frame=f"{key}.png"))
    assert res.rig.world == f"floor:{key}"
    truth = truth_in_floor_frame(Capture)
    err = _errors(res, truth)
    assert err["center"] < 1e-4 and err["rot"] < 1e-6
    for cam in res.rig:  # cameras hang above the floor, +Z up
        assert cam.center[2] > 1000
    R_bw, t_bw = res.view_poses_world[f"extrinsics/{key}"]
    np.testing.assert_allclose(t_bw, 0, atol=1e-6)  # the board defines the origin


def test_unknown_floor_frame_and_reference():
    dets, _, _ = simulate(7)
    with pytest.raises(HiatrackError, match="floor frame 'nope.png'"):
        calibrate_rig(dets, BOARD, CalibrationConfig(floor_frame="nope.png"))
    with pytest.raises(HiatrackError, match="reference camera 'TOP'.*BACK, FRONT"):
        calibrate_rig(dets, BOARD, CalibrationConfig(reference="TOP"))


def test_camera_without_detections_is_named():
    dets, _, _ = simulate(8, drop=[("LEFT", "")])
    with pytest.raises(HiatrackError, match=r"camera LEFT: the board was not detected in any "
                                            r"of its 20 images"):  # 8 intrinsics + 12 frames
        calibrate_rig(dets, BOARD)


def test_disconnected_cameras_name_the_groups():
    """Frames shared only within {FRONT, RIGHT} and within {BACK, LEFT}."""
    dets, _, _ = simulate(9)
    extr = {}
    for key, seen in dets.extrinsics.items():
        if {"FRONT", "RIGHT"} <= set(seen) or {"BACK", "LEFT"} <= set(seen):
            extr[key] = seen
        else:  # keep single views, which link nothing
            first = sorted(seen)[0:1]
            extr[key] = {n: seen[n] for n in first}
    dets = dataclasses.replace(dets, extrinsics=extr)
    with pytest.raises(HiatrackError) as exc:
        calibrate_rig(dets, BOARD)
    msg = str(exc.value)
    assert "{BACK, LEFT}" in msg and "{FRONT, RIGHT}" in msg and "not all connected" in msg


def test_cameras_calibrated_from_extrinsics_views_alone():
    """Without intrinsics images each camera starts from its extrinsics
    views; the result still fits (looser, the views are small)."""
    dets, rig, _ = simulate(10, sigma=0.03, spec=CaptureSpec(extrinsic_frames=24,
                                                              intrinsic_views=0))
    res = calibrate_rig(dets, BOARD, CalibrationConfig(intrinsics_model="fix_k3"))
    assert all(s.intrinsics_source == "extrinsics" for s in res.cameras.values())
    assert all(s.intrinsics_views == 0 for s in res.cameras.values())
    assert res.rms_px < 0.06
    assert _errors(res, truth_in_reference_frame(rig, "BACK"))["f"] < 0.02


def test_config_rejects_bad_values():
    with pytest.raises(HiatrackError):
        CalibrationConfig(intrinsics_model="fisheye")
    with pytest.raises(HiatrackError):
        CalibrationConfig(loss_scale_px=0.0)


@pytest.mark.parametrize("kwargs, key", [
    (dict(loss="l4"), "loss"), (dict(max_evaluations=0), "max_evaluations"),
    (dict(min_shared_corners=2), "min_shared_corners"),
    (dict(intrinsics_model="fisheye"), "intrinsics_model"),
])
def test_config_errors_name_the_key(kwargs, key):
    with pytest.raises(HiatrackError, match=key):
        CalibrationConfig(**kwargs)
