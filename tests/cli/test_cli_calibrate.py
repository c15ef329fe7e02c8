"""The command line: the group's options, the error policy (one line, exit
2, traceback only with --verbose) and every bad input of ``calibrate``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cli.main import main
from hiatrack import __version__

ROOT = Path(__file__).resolve().parents[2]


def run_cli(*args, env=None):
    """Run ``python -m cli`` as a user would; returns (code, stdout, stderr)."""
    proc = subprocess.run([sys.executable, "-m", "cli", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, env=env, timeout=600)
    return proc.returncode, proc.stdout, proc.stderr


def test_help_is_fast_and_lists_the_commands():
    t0 = time.perf_counter()
    code, out, _ = run_cli("--help")
    elapsed = time.perf_counter() - t0
    assert code == 0
    assert "calibrate" in out and "synth" in out
    assert elapsed < 5  # a generous bound for a slow CI machine; ~0.1 s here
    # --help imports neither OpenCV nor SciPy nor h5py
    probe = ("import sys, cli.main; cli.main.main(['--help']); "
             "print([m for m in ('cv2', 'scipy', 'h5py', 'pyrender') if m in sys.modules])")
    proc = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                          text=True)
    assert proc.stdout.strip().endswith("[]"), proc.stdout


def test_version():
    code, out, _ = run_cli("--version")
    assert code == 0 and __version__ in out


def test_every_option_of_calibrate_is_explained():
    code, out, _ = run_cli("calibrate", "--help")
    assert code == 0
    for opt in ("--output", "--report", "--reference", "--floor-frame", "--no-distortion",
                "--fit-k3", "--loss", "--loss-scale", "--max-evaluations", "--epipolar-check",
                "--epipolar-max-frames", "--skip-bad-images"):
        assert opt in out, opt


def _error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert lines, "no error message"
    return lines[-1]


def test_user_error_is_one_line_exit_2(tmp_path):
    code, out, err = run_cli("calibrate", tmp_path / "nowhere", "-o", tmp_path / "c.toml")
    assert code == 2
    assert "Traceback" not in err
    assert err.strip().count("\n") == 0
    assert err.startswith("error: ") and "nowhere" in err and "not found" in err


def test_verbose_shows_the_traceback(tmp_path):
    code, _, err = run_cli("-v", "calibrate", tmp_path / "nowhere", "-o", tmp_path / "c.toml")
    assert code == 2
    assert "Traceback" in err and _error_line(err).startswith("error: ")


def test_usage_error_exit_2(tmp_path):
    code, _, err = run_cli("calibrate", tmp_path)  # no -o
    assert code == 2 and "--output" in err


# -- bad inputs ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def good_capture(tmp_path_factory):
    from tests.conftest import write_small_capture

    return write_small_capture(tmp_path_factory.mktemp("good") / "cap", seed=3, frames=8,
                               intrinsic_views=4)


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _calibrate(capture, out, *extra):
    return main(["-q", "calibrate", str(capture), "-o", str(out), *map(str, extra)])


def test_good_capture_calibrates(good_capture, tmp_path, capsys):
    out = tmp_path / "calibration.toml"
    assert main(["calibrate", str(good_capture), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "RMS" in printed and "BACK" in printed and "two chains" in printed
    report = json.loads((tmp_path / "calibration_report.json").read_text())
    assert report["rms_px"] < 0.3
    assert report["skipped_images"]["count"] == 0


def test_missing_board_file(good_capture, tmp_path, capsys):
    cap = _copy(good_capture, tmp_path / "cap")
    (cap / "board.toml").unlink()
    assert _calibrate(cap, tmp_path / "c.toml") == 2
    err = capsys.readouterr().err
    assert "board.toml" in err and "not found" in err


@pytest.mark.parametrize("text,needle", [
    ('type = "checkerboard"\ncolumns = 11\nrows = 8\n', "'square_length'"),
    ('type = "checkerboard"\ncolumns = 11\nrows = 8\nsquare_length = -3\n', "'square_length'"),
    ('type = "checkerboard"\ncolumns = "11"\nrows = 8\nsquare_length = 70\n', "'columns'"),
    ('type = "checkerboard"\ncolumns = 11\nrows = 8\nsquare_length = 70\ncolour = 1\n',
     "'colour'"),
    ('type = "circles"\ncolumns = 11\nrows = 8\nsquare_length = 70\n', "'type'"),
    ('type = "checkerboard"\ncolumns = 11\nrows = 8 square_length = 70\n', "malformed TOML"),
    ('type = "charuco"\ncolumns = 7\nrows = 5\nsquare_length = 120\nmarker_length = 90\n',
     "'dictionary'"),
])
def test_malformed_board_file_names_the_key(good_capture, tmp_path, capsys, text, needle):
    cap = _copy(good_capture, tmp_path / "cap")
    (cap / "board.toml").write_text(text)
    assert _calibrate(cap, tmp_path / "c.toml") == 2
    err = capsys.readouterr().err
    assert "board.toml" in err and needle in err


def test_camera_without_board_is_named(good_capture, tmp_path, capsys):
    import cv2

    cap = _copy(good_capture, tmp_path / "cap")
    for folder in ("intrinsics", "extrinsics"):
        for f in (cap / folder / "LEFT").glob("*.png"):
            cv2.imwrite(str(f), np.full((480, 640), 100, np.uint8))
    assert _calibrate(cap, tmp_path / "c.toml") == 2
    err = capsys.readouterr().err
    assert "camera LEFT: the board was not detected in any of its 12 images" in err


def test_disconnected_cameras_name_the_groups(tmp_path, capsys, small_capture):
    cap = small_capture(seed=4, frames=8, intrinsic_views=3, single_share=1.0)
    assert _calibrate(cap, tmp_path / "c.toml") == 2
    err = capsys.readouterr().err
    assert "not all connected" in err
    for name in ("{BACK}", "{FRONT}", "{LEFT}", "{RIGHT}"):
        assert name in err


def test_unreadable_image_is_named_or_skipped(good_capture, tmp_path, capsys):
    cap = _copy(good_capture, tmp_path / "cap")
    bad = cap / "extrinsics" / "FRONT" / "000003.png"
    bad.write_bytes(b"this is not a png")
    out = tmp_path / "c.toml"
    assert _calibrate(cap, out) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "cannot read image" in err
    assert not out.exists()

    assert _calibrate(cap, out, "--skip-bad-images") == 0
    report = json.loads((tmp_path / "calibration_report.json").read_text())
    assert report["skipped_images"]["count"] == 1
    assert report["skipped_images"]["files"][0]["file"] == str(bad)


def test_unknown_reference_and_floor_frame(good_capture, tmp_path, capsys):
    assert _calibrate(good_capture, tmp_path / "c.toml", "--reference", "TOP") == 2
    assert "reference camera 'TOP'" in capsys.readouterr().err
    assert _calibrate(good_capture, tmp_path / "c.toml", "--floor-frame", "999.png") == 2
    assert "floor frame '999.png'" in capsys.readouterr().err


def test_camera_in_intrinsics_only(good_capture, tmp_path, capsys):
    cap = _copy(good_capture, tmp_path / "cap")
    shutil.copytree(cap / "intrinsics" / "LEFT", cap / "intrinsics" / "TOP")
    assert _calibrate(cap, tmp_path / "c.toml") == 2
    assert "camera 'TOP' has intrinsics images but no folder" in capsys.readouterr().err


def test_image_size_mismatch_is_named(good_capture, tmp_path, capsys):
    import cv2

    cap = _copy(good_capture, tmp_path / "cap")
    f = cap / "extrinsics" / "RIGHT" / "000002.png"
    cv2.imwrite(str(f), np.zeros((240, 320), np.uint8))
    assert _calibrate(cap, tmp_path / "c.toml") == 2
    err = capsys.readouterr().err
    assert str(f) in err and "320x240" in err and "640x480" in err


def test_failed_run_leaves_old_outputs_untouched(good_capture, tmp_path, capsys):
    out = tmp_path / "calibration.toml"
    report = tmp_path / "calibration_report.json"
    out.write_text("old calibration\n")
    report.write_text("old report\n")
    cap = _copy(good_capture, tmp_path / "cap")
    (cap / "extrinsics" / "BACK" / "000001.png").write_bytes(b"\x89PNG broken")
    assert _calibrate(cap, out) == 2
    assert out.read_text() == "old calibration\n"
    assert report.read_text() == "old report\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calibration.toml",
                                                           "calibration_report.json", "cap"]


def test_conflicting_flags(good_capture, tmp_path, capsys):
    assert _calibrate(good_capture, tmp_path / "c.toml", "--no-distortion", "--fit-k3") == 2
    assert "contradict" in capsys.readouterr().err


def test_charuco_capture_calibrates(tmp_path, small_capture):
    """A ChArUco capture, some views partial, calibrates like a checkerboard
    one."""
    from hiatrack.calibration.board import Board
    from hiatrack.geometry import rotation_angle_deg
    from hiatrack.io.calibration_toml import read_calibration

    board = Board("charuco", 7, 5, 120.0, 90.0, "DICT_4X4_50")
    cap = small_capture(seed=5, frames=8, intrinsic_views=4, board=board, supersample=2)
    out = tmp_path / "c.toml"
    assert _calibrate(cap, out) == 0
    est = read_calibration(out)
    truth = read_calibration(cap / "ground_truth" / "calibration.toml")
    for cam in est:
        t = truth.camera(cam.name)
        assert abs(cam.fx / t.fx - 1) < 0.01
        assert np.linalg.norm(cam.center - t.center) < 50
        assert rotation_angle_deg(cam.R, t.R) < 0.5


def test_environment_independent_of_cwd(good_capture, tmp_path):
    """The console entry point works from any folder (paths are the user's)."""
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-m", "cli", "-q", "calibrate", str(good_capture),
                           "-o", "out/c.toml"], cwd=tmp_path, capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "c.toml").is_file()
    assert (tmp_path / "out" / "calibration_report.json").is_file()
