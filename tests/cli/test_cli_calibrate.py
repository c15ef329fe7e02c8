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
    """A ChArUco capture, with partial views (boards partly out of the
    image or with hidden markers), calibrates like a checkerboard one."""
    from hiatrack.calibration.board import Board
    from hiatrack.geometry import rotation_angle_deg
    from hiatrack.io.calibration_toml import read_calibration

    board = Board("charuco", 7, 5, 120.0, 90.0, "DICT_4X4_50")
    cap = small_capture(seed=5, frames=8, intrinsic_views=8, board=board, supersample=2)
    out = tmp_path / "c.toml"
    assert _calibrate(cap, out) == 0
    report = json.loads((tmp_path / "calibration_report.json").read_text())
    assert report["board"]["type"] == "charuco"
    assert report["rms_px"] < 0.3
    # partial views were kept: fewer corners than views x corners per board
    assert any(c["corners"] < c["views"] * board.n_corners for c in report["cameras"].values())
    est = read_calibration(out)
    truth = read_calibration(cap / "ground_truth" / "calibration.toml")
    for cam in est:
        t = truth.camera(cam.name)
        assert abs(cam.fx / t.fx - 1) < 0.01, cam.name
        # a small capture (24 corners a view): within 1.5 % of the distance
        dist = max(np.linalg.norm(t.center), 1.0)
        assert np.linalg.norm(cam.center - t.center) < 0.015 * dist, cam.name
        assert rotation_angle_deg(cam.R, t.R) < 1.0, cam.name


def test_environment_independent_of_cwd(good_capture, tmp_path):
    """The console entry point works from any folder (paths are the user's)."""
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, "-m", "cli", "-q", "calibrate", str(good_capture),
                           "-o", "out/c.toml"], cwd=tmp_path, capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "c.toml").is_file()
    assert (tmp_path / "out" / "calibration_report.json").is_file()


def test_epipolar_check_survives_missing_and_bad_images(good_capture, tmp_path, capsys):
    """A frame missing in one camera and an unreadable (skipped) image do not
    stop the epipolar check: those tiles stay blank."""
    import cv2

    cap = _copy(good_capture, tmp_path / "cap")
    report_frames = json.loads(_run_report(good_capture, tmp_path / "ref"))["epipolar"]["frames"]
    assert report_frames, "the capture must have frames for the check"
    frame = report_frames[0]
    # the reference (BACK) and its partner keep the frame; FRONT loses it, LEFT's is garbage
    (cap / "extrinsics" / "FRONT" / f"{frame}.png").unlink()
    (cap / "extrinsics" / "LEFT" / f"{frame}.png").write_bytes(b"garbage")
    out = tmp_path / "out" / "c.toml"
    assert _calibrate(cap, out, "--skip-bad-images", "--epipolar-check", tmp_path / "epi") == 0
    report = json.loads((out.parent / "calibration_report.json").read_text())
    assert report["skipped_images"]["count"] == 1
    mosaic = cv2.imread(str(tmp_path / "epi" / f"epipolar_{frame}.png"))
    assert mosaic is not None
    assert len(report["epipolar"]["mosaics"]) == len(report["epipolar"]["frames"])


def _run_report(capture, folder):
    out = folder / "c.toml"
    assert _calibrate(capture, out, "--epipolar-check", folder / "epi") == 0
    return (folder / "calibration_report.json").read_text()


def test_stale_mosaics_are_replaced(good_capture, tmp_path):
    epi = tmp_path / "epi"
    epi.mkdir()
    (epi / "epipolar_999999.png").write_bytes(b"old")
    (epi / "notes.txt").write_text("mine")
    assert _calibrate(good_capture, tmp_path / "c.toml", "--epipolar-check", epi) == 0
    names = sorted(p.name for p in epi.iterdir())
    assert "epipolar_999999.png" not in names and "notes.txt" in names
    report = json.loads((tmp_path / "calibration_report.json").read_text())
    assert sorted(report["epipolar"]["mosaics"]) == [n for n in names if n != "notes.txt"]


def test_unwritable_outputs_fail_early(good_capture, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    t0 = time.perf_counter()
    assert _calibrate(good_capture, blocker / "c.toml") == 2
    assert time.perf_counter() - t0 < 5  # before detection, not after
    err = capsys.readouterr().err
    assert str(blocker) in err and "cannot write" in err
    assert _calibrate(good_capture, tmp_path / "c.toml", "--epipolar-check", blocker) == 2
    err = capsys.readouterr().err
    assert str(blocker) in err
    assert _calibrate(good_capture, tmp_path) == 2  # -o names a folder
    assert "is a directory" in capsys.readouterr().err  # click's own check, exit 2


def test_empty_camera_folder_is_named(good_capture, tmp_path, capsys):
    cap = _copy(good_capture, tmp_path / "cap")
    (cap / "extrinsics" / "TOP").mkdir()
    (cap / "extrinsics" / "TOP" / "readme.txt").write_text("images come later")
    assert _calibrate(cap, tmp_path / "c.toml") == 2
    err = capsys.readouterr().err
    assert "TOP" in err and "holds no image" in err


def test_video_cameras(good_capture, tmp_path):
    """Cameras given as video files (frame keys 000000, ...) calibrate too."""
    import cv2

    from hiatrack.io.calibration_toml import read_calibration

    cap = _copy(good_capture, tmp_path / "cap")
    for cam_dir in sorted((cap / "extrinsics").iterdir()):
        frames = sorted(cam_dir.glob("*.png"))
        writer = cv2.VideoWriter(str(cap / "extrinsics" / f"{cam_dir.name}.avi"),
                                 cv2.VideoWriter_fourcc(*"MJPG"), 10, (640, 480), False)
        writer.set(cv2.VIDEOWRITER_PROP_QUALITY, 100)
        for f in frames:
            writer.write(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE))
        writer.release()
        shutil.rmtree(cam_dir)
    out = tmp_path / "c.toml"
    assert _calibrate(cap, out) == 0
    est = read_calibration(out)
    truth = read_calibration(good_capture / "ground_truth" / "calibration.toml")
    assert est.names == truth.names
    for cam in est:
        assert abs(cam.fx / truth.camera(cam.name).fx - 1) < 0.01
    report = json.loads((tmp_path / "calibration_report.json").read_text())
    assert set(report["frames"]) <= {f"{i:06d}" for i in range(8)}


def test_command_is_recorded(good_capture, tmp_path):
    out = tmp_path / "c.toml"
    assert _calibrate(good_capture, out, "--loss", "cauchy") == 0
    report = json.loads((tmp_path / "calibration_report.json").read_text())
    assert report["command"].startswith("hiatrack -q calibrate ")
    assert "--loss cauchy" in report["command"]
    assert report["loss"] == "cauchy"


def test_synth_overwrite_refuses_other_folders(tmp_path, capsys):
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("do not delete")
    assert main(["-q", "synth", "calibration", str(precious), "--overwrite"]) == 2
    assert "not a synthetic capture" in capsys.readouterr().err
    assert (precious / "thesis.tex").exists()
