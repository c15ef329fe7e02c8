"""``hiatrack synth recording`` and ``hiatrack synth acquisition`` on the
command line: a run, and user errors (exit 2, one line naming the culprit)."""

from __future__ import annotations

import numpy as np
import pytest

from cli.main import main
from hiatrack.io.calibration_toml import read_calibration
from hiatrack.io.track_h5 import read_track

TINY = ["--size", "64x48", "--frames", "2"]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "rec"
    assert main(["-q", "synth", "recording", str(out), "--motion", "wave", *TINY]) == 0
    return out


def test_recording_runs(made, capsys):
    rig = read_calibration(made / "calibration.toml")
    assert rig.names == ["FRONT", "RIGHT", "BACK", "LEFT"]
    for cam in rig.names:
        assert len(list((made / cam).glob("*.jpg"))) == 2
        assert (made / "background" / f"{cam}.png").is_file()
    track = read_track(made / "ground_truth" / "track.h5")
    assert track.poses.shape == (1, 2, 22)
    assert track.attrs["command"].startswith("hiatrack synth recording rec --motion wave")


def test_summary_and_help(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["synth", "recording", str(out), "--motion", "turn-walk", *TINY,
                 "--no-distortion", "--format", "png"]) == 0
    assert "4 cameras x 2 frames" in capsys.readouterr().out
    assert all(not np.any(c.dist) for c in read_calibration(out / "calibration.toml"))
    assert main(["synth", "--help"]) == 0
    listing = capsys.readouterr().out
    assert "recording" in listing and "acquisition" in listing and "calibration" in listing


def test_motion_file_and_calibration_file(made, tmp_path):
    motion = tmp_path / "m.toml"
    motion.write_text("fps = 10\nframes = 2\n[[person]]\n"
                      "keys = [{frame = 0, r_elbow_flexion = 30}, {frame = 1, root_x = 100}]\n")
    out = tmp_path / "from-files"
    assert main(["-q", "synth", "recording", str(out), "--motion", str(motion),
                 "--calibration", str(made / "calibration.toml"), "--format", "png"]) == 0
    assert (out / "calibration.toml").read_text() == (made / "calibration.toml").read_text()
    track = read_track(out / "ground_truth" / "track.h5")
    assert track.attrs["fps"] == 10.0 and track.poses[0, 1, 0] == 100.0


def _error(args, capsys) -> str:
    assert main(["-q", "synth", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err
    return err


def test_errors(made, tmp_path, capsys):
    out = str(tmp_path / "x")
    assert "moonwalk" in _error(["recording", out, "--motion", "moonwalk"], capsys)
    bad = tmp_path / "bad.toml"
    bad.write_text("fps = 25\nframes = 3\n[[person]]\nkeys = [{frame = 0, elbow = 3}]\n")
    err = _error(["recording", out, "--motion", str(bad)], capsys)
    assert str(bad) in err and "elbow" in err
    assert "--frames" in _error(["recording", out, "--motion", str(bad), "--frames", "4"],
                                capsys)
    assert "already exists" in _error(["recording", str(made), *TINY], capsys)
    assert "--size" in _error(["recording", out, "--calibration",
                               str(made / "calibration.toml"), "--size", "64x48"], capsys)
    assert "frames-range" in _error(["recording", out, *TINY, "--frames-range", "1:9"], capsys)
    missing = tmp_path / "none.json"
    assert str(missing) in _error(["recording", out, *TINY, "--model", str(missing)], capsys)
    camera_world = tmp_path / "cam.toml"
    camera_world.write_text((made / "calibration.toml").read_text().replace(
        'world = "room"', 'world = "FRONT"'))
    assert "floor" in _error(["recording", out, "--calibration", str(camera_world)], capsys)
    other = tmp_path / "precious"
    other.mkdir()
    assert "not a synthetic" in _error(["recording", str(other), *TINY, "--overwrite"], capsys)
    assert not (tmp_path / "x").exists()
    # click's own errors (bad option values) exit 2 as well
    assert main(["-q", "synth", "recording", out, "--size", "big"]) == 2


def test_overwrite_replaces_a_synthetic_recording(made, tmp_path):
    out = tmp_path / "again"
    assert main(["-q", "synth", "recording", str(out), *TINY, "--format", "png"]) == 0
    assert main(["-q", "synth", "recording", str(out), *TINY, "--overwrite"]) == 0
    assert len(list((out / "FRONT").glob("*.jpg"))) == 2
    assert not list((out / "FRONT").glob("*.png"))


def test_acquisition(tmp_path, capsys):
    out = tmp_path / "acq"
    assert main(["synth", "acquisition", str(out), "--size", "64x48"]) == 0
    assert "FRONT and SIDE" in capsys.readouterr().out
    for cam in ("FRONT", "SIDE"):
        assert (out / cam / "image.png").is_file() and (out / cam / "labels.png").is_file()
    assert "already exists" in _error(["acquisition", str(out)], capsys)
    assert main(["-q", "synth", "acquisition", str(out), "--size", "64x48", "--overwrite"]) == 0
