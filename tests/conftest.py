"""Shared fixtures: paths of the bundled fixtures, one calibration of the
bundled capture per test session, and small synthetic captures."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

# Property tests draw the same examples on every run and machine (a fresh
# clone has no example database): a failure is reproducible, never luck.
settings.register_profile("hiatrack", derandomize=True)
settings.load_profile("hiatrack")

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "fixtures"
CALIB_FIXTURE = FIXTURES / "calib-4cam"


@pytest.fixture(scope="session")
def calib_fixture() -> Path:
    """The bundled 4-camera calibration capture."""
    assert (CALIB_FIXTURE / "board.toml").is_file(), "run `make fixtures`"
    return CALIB_FIXTURE


@pytest.fixture(scope="session")
def fixture_calibration(tmp_path_factory, calib_fixture):
    """``hiatrack calibrate`` run once on the bundled capture, with the
    epipolar check: returns the output folder."""
    from cli.main import main

    out = tmp_path_factory.mktemp("calib-4cam")
    rc = main(["-q", "calibrate", str(calib_fixture), "-o", str(out / "calibration.toml"),
               "--epipolar-check", str(out / "epipolar")])
    assert rc == 0
    return out


@pytest.fixture(scope="session")
def fixture_detections(calib_fixture):
    """Board detections of the bundled capture (and its board)."""
    from hiatrack.actions.calibrate import detect_capture
    from hiatrack.io.board_toml import read_board
    from hiatrack.io.capture import open_capture

    layout = open_capture(calib_fixture)
    board = read_board(layout.board_file)
    detections, skipped = detect_capture(layout, board, progress=False)
    assert not skipped
    return detections, board


def write_small_capture(out: Path, *, seed=0, frames=8, intrinsic_views=0, single_share=0.0,
                        floor_frame=False, supersample=1, board=None, names=None,
                        image_format="png") -> Path:
    """A quick synthetic capture (4 corner cameras unless ``names`` says
    otherwise; ``supersample=1`` renders fast)."""
    from hiatrack.actions.synth_calibration import write_synthetic_capture
    from hiatrack.calibration.board import Board
    from hiatrack.synth.calibration import CaptureSpec, synthesize_capture
    from hiatrack.synth.rig import RigSpec, corner_rig

    rng = np.random.default_rng(seed)
    spec = RigSpec() if names is None else dataclasses.replace(RigSpec(), names=tuple(names))
    rig = corner_rig(spec, rng=rng)
    board = board or Board("checkerboard", 11, 8, 70.0)
    cap_spec = CaptureSpec(extrinsic_frames=frames, intrinsic_views=intrinsic_views,
                           single_share=single_share, floor_frame=floor_frame,
                           supersample=supersample)
    capture = synthesize_capture(rig, board, cap_spec, rng)
    return write_synthetic_capture(out, capture, seed=seed, image_format=image_format)


@pytest.fixture
def small_capture(tmp_path):
    """Factory: ``small_capture(**kwargs)`` writes a quick capture into a
    fresh folder and returns its path."""
    count = [0]

    def make(**kwargs):
        count[0] += 1
        return write_small_capture(tmp_path / f"capture{count[0]}", **kwargs)

    return make
