"""Acceptance on the bundled 4-camera capture (issue: foundation and
calibration): ``hiatrack calibrate`` against the generator's ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hiatrack.geometry import rotation_angle_deg
from hiatrack.io.calibration_toml import read_calibration

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def estimate_and_truth(fixture_calibration, calib_fixture):
    est = read_calibration(fixture_calibration / "calibration.toml")
    truth = read_calibration(calib_fixture / "ground_truth" / "calibration.toml")
    report = json.loads((fixture_calibration / "calibration_report.json").read_text())
    return est, truth, report


def test_cameras_and_world(estimate_and_truth):
    est, truth, report = estimate_and_truth
    assert est.names == ["BACK", "FRONT", "LEFT", "RIGHT"]  # natural name order
    assert est.world == "BACK" == truth.world == report["reference"]


def test_intrinsics_within_tolerance(estimate_and_truth):
    est, truth, _ = estimate_and_truth
    for cam in est:
        t = truth.camera(cam.name)
        assert abs(cam.fx / t.fx - 1) < 0.005, cam.name  # focal within 0.5 %
        assert abs(cam.fy / t.fy - 1) < 0.005, cam.name
        assert abs(cam.cx - t.cx) < 2.0, cam.name  # principal point within 2 px
        assert abs(cam.cy - t.cy) < 2.0, cam.name
        assert cam.dist[4] == 0.0  # k3 held at zero by default


def test_extrinsics_within_tolerance(estimate_and_truth):
    est, truth, _ = estimate_and_truth
    for cam in est:
        t = truth.camera(cam.name)
        assert np.linalg.norm(cam.center - t.center) < 10.0, cam.name  # mm
        assert rotation_angle_deg(cam.R, t.R) < 0.2, cam.name  # degrees


def test_reprojection_and_chain_consistency(estimate_and_truth):
    _, _, report = estimate_and_truth
    assert report["converged"]
    assert report["rms_px"] < 0.3
    for name, cam in report["cameras"].items():
        assert cam["rms_px"] < 0.3, name
        assert cam["views"] == cam["intrinsics_views"] + cam["extrinsics_views"]
        assert cam["intrinsics_views"] == 14
    assert {p["rms_px"] < 0.3 for p in report["pairs"]} == {True}
    # the ring: 4 neighbouring pairs, never the opposite ones
    assert sorted(tuple(p["cameras"]) for p in report["pairs"]) == [
        ("BACK", "LEFT"), ("BACK", "RIGHT"), ("FRONT", "LEFT"), ("FRONT", "RIGHT")]
    devs = {d["camera"]: d for d in report["chain_deviations"]}
    assert set(devs) == {"FRONT", "LEFT", "RIGHT"}
    assert {devs["FRONT"]["chain_a"][1], devs["FRONT"]["chain_b"][1]} == {"LEFT", "RIGHT"}
    for d in devs.values():
        assert d["delta_t_normalized"] < 0.01
        assert max(d["delta_rx_deg"], d["delta_ry_deg"], d["delta_rz_deg"]) < 0.5


def test_report_layout(estimate_and_truth, fixture_calibration):
    _, _, report = estimate_and_truth
    for key in ("format", "format_version", "hiatrack_version", "created", "command", "board",
                "reference", "world", "rms_px", "cameras", "pairs", "chain_deviations",
                "skipped_images", "timing_s", "epipolar"):
        assert key in report, key
    assert report["format"] == "hiatrack-calibration-report"
    assert report["skipped_images"]["count"] == 0
    assert report["board"] == {"type": "checkerboard", "columns": 11, "rows": 8,
                               "square_length": 70.0}
    assert set(report["timing_s"]) >= {"detection", "optimization"}


def test_epipolar_check(estimate_and_truth, fixture_calibration):
    import cv2

    _, _, report = estimate_and_truth
    epi = report["epipolar"]
    assert epi["reference"] == "BACK"
    assert 0 < epi["mean_distance_px"] < 0.3
    assert epi["points"] > 100
    assert set(epi["cameras"]) == {"LEFT", "RIGHT"}  # FRONT never shares a frame with BACK
    mosaics = sorted((fixture_calibration / "epipolar").glob("epipolar_*.png"))
    assert [p.name for p in mosaics] == sorted(epi["mosaics"])
    assert 0 < len(mosaics) <= 12
    img = cv2.imread(str(mosaics[0]))
    assert img.shape == (960, 1280, 3)  # 2 x 2 tiles of 640 x 480
    # coloured lines are drawn in the non-reference tiles
    tile = img[:480, 640:]
    assert np.count_nonzero(np.ptp(tile.astype(int), axis=2) > 100) > 200


def test_floor_frame_and_pinhole_runs(tmp_path, calib_fixture, estimate_and_truth):
    """``--floor-frame`` puts the world on the floor (compare with the
    generator's floor-frame truth); ``--no-distortion`` fits the
    dissertation's pinhole model."""
    from cli.main import main

    truth = read_calibration(calib_fixture / "ground_truth" / "calibration_floor.toml")
    scene = json.loads((calib_fixture / "ground_truth" / "scene.json").read_text())
    floor = scene["floor_frame"]
    out = tmp_path / "floor.toml"
    assert main(["-q", "calibrate", str(calib_fixture), "-o", str(out), "--floor-frame",
                 f"{floor}.jpg"]) == 0
    est = read_calibration(out)
    assert est.world == truth.world == f"floor:{floor}.jpg"  # FORMATS: the frame's file name
    for cam in est:
        t = truth.camera(cam.name)
        # one steep view of the floor board fixes the world: looser than the rig
        assert np.linalg.norm(cam.center - t.center) < 25.0, cam.name
        assert rotation_angle_deg(cam.R, t.R) < 0.5, cam.name
        assert cam.center[2] > 2000  # cameras hang 2.3 m above the floor

    out2 = tmp_path / "pinhole.toml"
    assert main(["-q", "calibrate", str(calib_fixture), "-o", str(out2), "--no-distortion"]) == 0
    pin = read_calibration(out2)
    for cam in pin:
        assert cam.fx == cam.fy and not np.any(cam.dist)
    report = json.loads((tmp_path / "calibration_report.json").read_text())
    assert report["intrinsics_model"] == "pinhole"
    # the lenses do distort: without modelling it the fit is clearly worse
    assert report["rms_px"] > 1.2 * estimate_and_truth[2]["rms_px"]


def test_parallel_detection_equals_serial(fixture_detections, calib_fixture):
    from hiatrack.actions.calibrate import detect_capture
    from hiatrack.io.capture import open_capture

    serial, board = fixture_detections
    parallel, skipped = detect_capture(open_capture(calib_fixture), board, progress=False, jobs=2)
    assert not skipped
    assert parallel.frame_order == serial.frame_order
    assert parallel.images == serial.images
    for name, views in serial.intrinsics.items():
        assert [f for f, _ in views] == [f for f, _ in parallel.intrinsics[name]]
        for (_, a), (_, b) in zip(views, parallel.intrinsics[name]):
            np.testing.assert_array_equal(a.ids, b.ids)
            np.testing.assert_array_equal(a.corners_px, b.corners_px)
    for key, seen in serial.extrinsics.items():
        assert sorted(seen) == sorted(parallel.extrinsics[key])
        for name, det in seen.items():
            np.testing.assert_array_equal(det.corners_px, parallel.extrinsics[key][name].corners_px)
