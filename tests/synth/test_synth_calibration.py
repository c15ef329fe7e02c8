"""``hiatrack synth calibration``: layout, ground truth, determinism, and
the generator's geometry."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cli.main import main
from hiatrack.calibration.board import Board
from hiatrack.geometry import rotation_angle_deg
from hiatrack.io.board_toml import read_board
from hiatrack.io.calibration_toml import read_calibration
from hiatrack.synth.board_render import board_pattern
from hiatrack.synth.calibration import CaptureSpec, fully_visible, plan_capture
from hiatrack.synth.rig import corner_rig

ARGS = ["--frames", "4", "--intrinsic-views", "2", "--supersample", "2", "--no-floor-frame"]


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "cap"
    assert main(["-q", "synth", "calibration", str(out), "--seed", "7", *ARGS]) == 0
    return out


def test_layout_and_truth(capture):
    assert read_board(capture / "board.toml") == Board("checkerboard", 11, 8, 70.0)
    for part, n in (("intrinsics", 2), ("extrinsics", 4)):
        for cam in ("BACK", "FRONT", "LEFT", "RIGHT"):
            files = sorted((capture / part / cam).glob("*.png"))
            assert len(files) == n
    truth = read_calibration(capture / "ground_truth" / "calibration.toml")
    assert truth.names == ["BACK", "FRONT", "LEFT", "RIGHT"]
    assert truth.world == "BACK"
    np.testing.assert_allclose(truth.camera("BACK").R, np.eye(3), atol=1e-12)
    scene = json.loads((capture / "ground_truth" / "scene.json").read_text())
    assert scene["seed"] == 7 and scene["floor_frame"] is None
    assert len(scene["board_poses"]) == 4 * 2 + 4
    assert not (capture / "ground_truth" / "calibration_floor.toml").exists()


def test_truth_matches_the_room_rig(capture):
    """The reference-frame truth is the room rig seen from BACK: relative
    poses agree with the room cameras in scene.json."""
    from hiatrack.camera import Camera

    scene = json.loads((capture / "ground_truth" / "scene.json").read_text())
    truth = read_calibration(capture / "ground_truth" / "calibration.toml")
    room = {n: Camera.from_rvec(n, truth.camera(n).K, truth.camera(n).dist, v["rotation"],
                                v["translation"]) for n, v in scene["room_cameras"].items()}
    for a in truth.names:
        for b in truth.names:
            rel_truth = truth.camera(b).R @ truth.camera(a).R.T
            rel_room = room[b].R @ room[a].R.T
            assert rotation_angle_deg(rel_truth, rel_room) < 1e-9
            d_truth = np.linalg.norm(truth.camera(a).center - truth.camera(b).center)
            d_room = np.linalg.norm(room[a].center - room[b].center)
            assert abs(d_truth - d_room) < 1e-6
    # the dissertation's rig: corners of a 6 m room, about 30 degree lenses, 640 x 480
    for cam in room.values():
        assert cam.size == (640, 480)
        assert 2500 < abs(cam.center[0]) < 3000 and 2500 < abs(cam.center[1]) < 3000
        hfov = 2 * np.degrees(np.arctan(320 / cam.fx))
        assert 28 < hfov < 35


def test_same_seed_same_bytes(capture, tmp_path):
    again = tmp_path / "again"
    assert main(["-q", "synth", "calibration", str(again), "--seed", "7", *ARGS]) == 0
    files = sorted(p.relative_to(capture) for p in capture.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for rel in files:
        assert (capture / rel).read_bytes() == (again / rel).read_bytes(), rel
    other = tmp_path / "other"
    assert main(["-q", "synth", "calibration", str(other), "--seed", "8", *ARGS]) == 0
    assert (other / "ground_truth" / "scene.json").read_bytes() != (
        capture / "ground_truth" / "scene.json").read_bytes()


def test_refuses_to_overwrite(capture, capsys):
    assert main(["-q", "synth", "calibration", str(capture), *ARGS]) == 2
    assert "already exists" in capsys.readouterr().err


def test_planned_views_show_the_board_where_they_should():
    """Intrinsics views fill their own camera; each extrinsics frame faces
    one camera or two neighbours, and never two opposite cameras."""
    rng = np.random.default_rng(3)
    rig = corner_rig(rng=rng)
    board = Board("checkerboard", 11, 8, 70.0)
    pattern = board_pattern(board)
    plan = plan_capture(rig, board, CaptureSpec(extrinsic_frames=12, intrinsic_views=4,
                                                floor_frame=True), rng)
    for cam in rig:
        for stem in plan.intrinsics[cam.name]:
            R, t = plan.board_poses[f"intrinsics/{cam.name}/{stem}"]
            assert fully_visible(cam, pattern, R, t)
    opposite = [{"FRONT", "BACK"}, {"LEFT", "RIGHT"}]
    for stem in plan.extrinsics:
        R, t = plan.board_poses[f"extrinsics/{stem}"]
        seen = {c.name for c in rig if fully_visible(c, pattern, R, t)}
        assert len(seen) in (1, 2)
        assert seen not in opposite
    R, t = plan.board_poses[f"extrinsics/{plan.floor_frame}"]
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)  # printed side up
    corners_z = (board.object_points @ R.T + t)[:, 2]
    np.testing.assert_allclose(corners_z, 0.0, atol=1e-9)  # lying on the floor


def test_rendered_corners_match_the_truth(capture):
    """Detected corners in the written images lie on the true projections,
    without bias (a half-pixel slip in the pixel-centre convention would show
    as a 0.5 px mean offset). This capture has 2 x 2 samples per pixel, so the
    corners are a little noisier than in the fixtures."""
    from hiatrack.calibration.detect import detect_board
    from hiatrack.camera import Camera
    from hiatrack.io.frames import read_image

    scene = json.loads((capture / "ground_truth" / "scene.json").read_text())
    truth = read_calibration(capture / "ground_truth" / "calibration.toml")
    board = read_board(capture / "board.toml")
    n = 0
    offsets = []
    for key, pose in scene["board_poses"].items():
        R = np.array(pose["R_board_to_world"])
        t = np.array(pose["t_board_to_world_mm"])
        parts = key.split("/")
        cams = [parts[1]] if parts[0] == "intrinsics" else truth.names
        for name in cams:
            v = scene["room_cameras"][name]
            cam = Camera.from_rvec(name, truth.camera(name).K, truth.camera(name).dist,
                                   v["rotation"], v["translation"])
            path = capture / parts[0] / name / f"{parts[-1]}.png"
            det = detect_board(read_image(path, grayscale=True), board)
            if det is None:
                continue
            uv = cam.project(board.object_points @ R.T + t)[det.ids]
            err = np.linalg.norm(det.corners_px - uv, axis=1)
            assert np.median(err) < 0.2 and err.max() < 0.8, path
            offsets.append(det.corners_px - uv)
            n += 1
    assert n >= 12
    assert np.linalg.norm(np.concatenate(offsets).mean(axis=0)) < 0.05
