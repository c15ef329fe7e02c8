"""``open_recording`` on the bundled recordings and on broken copies."""

from __future__ import annotations

import shutil

import pytest

from hiatrack.errors import HiatrackError
from hiatrack.io.recording import open_recording
from tests.conftest import FIXTURES

REC = FIXTURES / "two-elbow-rotation"


def test_bundled_recording_opens():
    rec = open_recording(REC)
    assert sorted(rec.rig.names) == ["BACK", "FRONT", "LEFT", "RIGHT"]
    assert list(rec.sources) == list(rec.rig.names)
    assert rec.n_frames == 30
    assert set(rec.backgrounds) == set(rec.rig.names)


@pytest.fixture()
def copy(tmp_path):
    dst = tmp_path / "rec"
    shutil.copytree(REC, dst)
    return dst


def test_missing_camera_is_named(copy):
    shutil.rmtree(copy / "LEFT")
    with pytest.raises(HiatrackError, match="'LEFT'"):
        open_recording(copy)


def test_frame_count_mismatch_is_named(copy):
    sorted((copy / "BACK").iterdir())[-1].unlink()
    with pytest.raises(HiatrackError, match="'BACK' has 29 frames"):
        open_recording(copy)


def test_missing_calibration(copy, tmp_path):
    (copy / "calibration.toml").unlink()
    with pytest.raises(HiatrackError, match="calibration"):
        open_recording(copy)
    rec = open_recording(copy, calibration=REC / "calibration.toml")
    assert rec.n_frames == 30
