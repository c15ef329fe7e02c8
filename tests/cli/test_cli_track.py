"""``hiatrack track`` over the bundled recordings: outputs, resume, bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from cli.main import main

ROOT = Path(__file__).resolve().parent.parent.parent
REC = ROOT / "fixtures" / "two-elbow-rotation"
SMALL = """
[[search.stage]]
name = "torso"
parameters = ["root_x", "root_y", "root_z", "torso_elevation", "torso_abduction"]
budget = 12
[[search.stage]]
name = "arms"
parameters = ["torso_twist", "l_shoulder_elevation", "l_shoulder_abduction",
              "l_shoulder_twist", "l_elbow_flexion", "r_shoulder_elevation",
              "r_shoulder_abduction", "r_shoulder_twist", "r_elbow_flexion"]
budget = 20
"""


@pytest.fixture()
def small_config(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    return p


def run(*args):
    return main(["-q", "track", *map(str, args)])


def test_track_writes_every_output_and_resumes(tmp_path, small_config):
    from hiatrack.io.track_h5 import read_track

    out = tmp_path / "track.h5"
    model = REC / "ground_truth" / "model.json"
    init = REC / "ground_truth" / "track.h5"
    rc = run(REC, "--model", model, "-o", out, "--config", small_config, "--init-pose", init,
             "--frames", "0:2", "--video", tmp_path / "ov", "--plot", tmp_path / "p.png",
             "--debug-dir", tmp_path / "dbg")
    assert rc == 0
    tr = read_track(out)
    np.testing.assert_array_equal(tr.frames, [0, 1])
    assert tr.status[0, 0] == 1 and tr.status[0, 1] == 0  # initialized, then tracked
    assert np.all(tr.evaluations[0] == 32)
    truth = read_track(init)
    err = np.linalg.norm(tr.joints[0] - truth.joints[0, :2], axis=2).mean()
    assert err < 30
    assert (tmp_path / "track.h5.config.toml").is_file()
    assert sorted(p.name for p in (tmp_path / "ov").iterdir()) == ["000000.png", "000001.png"]
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert (tmp_path / "dbg" / "000001" / "FRONT_assignment.png").is_file()
    # resume: two more frames after the finished ones
    rc = run(REC, "--model", model, "-o", out, "--config", small_config, "--frames", "0:4",
             "--resume")
    assert rc == 0
    tr = read_track(out)
    np.testing.assert_array_equal(tr.frames, [0, 1, 2, 3])
    assert tr.status[0, 2] == 0


def test_a_resumed_run_has_the_lost_test_history_of_an_uninterrupted_one(tmp_path, small_config,
                                                                       monkeypatch):
    """The track file keeps the scores but not the silhouette overlaps; a
    resumed run recomputes them from the recording, to the same values."""
    from hiatrack.tracking.tracker import Tracker

    seen = []
    step = Tracker.step

    def spy(self, images, backgrounds, predicted, recent_scores=None, **kw):
        seen.append(([list(s) for s in recent_scores], [list(o) for o in kw["recent_overlaps"]]))
        return step(self, images, backgrounds, predicted, recent_scores, **kw)

    monkeypatch.setattr(Tracker, "step", spy)
    model = REC / "ground_truth" / "model.json"
    init = REC / "ground_truth" / "track.h5"
    common = ("--model", model, "--config", small_config, "--init-pose", init)
    assert run(REC, *common, "-o", tmp_path / "a.h5", "--frames", "0:3") == 0
    straight = seen[-1]
    assert run(REC, *common, "-o", tmp_path / "b.h5", "--frames", "0:2") == 0
    assert run(REC, *common, "-o", tmp_path / "b.h5", "--frames", "0:3", "--resume") == 0
    resumed = seen[-1]
    assert len(straight[1][0]) == 2 and 0.8 < min(straight[1][0]) <= 1
    np.testing.assert_allclose(resumed[0], straight[0], rtol=1e-12)
    np.testing.assert_allclose(resumed[1], straight[1], rtol=1e-12)


def test_the_prediction_starts_anew_after_a_reinitialization(tmp_path, small_config, monkeypatch):
    """A re-bootstrapped pose jumps; the velocity and acceleration models
    must not extrapolate across the jump, in a run or a resumed one."""
    from hiatrack.actions.track import _motion_since_reinit
    from hiatrack.io.track_h5 import read_track
    from hiatrack.tracking.tracker import FrameEstimate, Tracker

    lengths = []
    predict = Tracker.predict

    def spy_predict(self, histories):
        lengths.append(len(histories[0]))
        return predict(self, histories)

    def fake_step(self, images, backgrounds, predicted, recent_scores=None, **kw):
        frame = len(lengths)  # frame t is predicted from t frames (the first is not)
        status = np.array([1 if frame == 2 else 0], np.int8)
        return FrameEstimate(np.array(predicted, float), np.ones(1), status, np.ones(1, np.int64),
                             predicted, (), (), np.ones(1))

    monkeypatch.setattr(Tracker, "predict", spy_predict)
    monkeypatch.setattr(Tracker, "step", fake_step)
    model = REC / "ground_truth" / "model.json"
    init = REC / "ground_truth" / "track.h5"
    out = tmp_path / "t.h5"
    common = ("--model", model, "--config", small_config, "--init-pose", init,
              "--prediction", "velocity")
    assert run(REC, *common, "-o", out, "--frames", "0:5") == 0
    assert lengths == [1, 2, 1, 2]  # frames 1-4: re-initialized at frame 2
    tr = read_track(out)
    assert tr.status[0].tolist() == [1, 0, 1, 0, 0]
    assert len(_motion_since_reinit(tr.poses[0], tr.status[0])) == 3
    lengths.clear()
    assert run(REC, *common, "-o", out, "--frames", "0:6", "--resume") == 0
    assert lengths == [3]
    nan = np.full((3, 22), np.nan)
    nan[0] = 1.0
    assert len(_motion_since_reinit(nan, np.zeros(3))) == 1  # skipped frames left out


def test_bad_inputs_are_one_line_errors(tmp_path, small_config, capsys):
    model = REC / "ground_truth" / "model.json"
    bad_model = tmp_path / "model.json"
    bad_model.write_text('{"format": "hiatrack-model"}')
    assert run(REC, "--model", bad_model, "-o", tmp_path / "t.h5") == 2
    assert "model.json" in capsys.readouterr().err
    # a recording whose camera folder is missing
    rec = tmp_path / "rec"
    shutil.copytree(REC, rec, ignore=shutil.ignore_patterns("ground_truth"))
    shutil.rmtree(rec / "LEFT")
    assert run(rec, "--model", model, "-o", tmp_path / "t.h5") == 2
    assert "LEFT" in capsys.readouterr().err
    # an unreadable frame: an error naming it, or recorded as lost
    rec2 = tmp_path / "rec2"
    shutil.copytree(REC, rec2, ignore=shutil.ignore_patterns("ground_truth"))
    (rec2 / "BACK" / "000001.jpg").write_bytes(b"not a jpeg")
    init = REC / "ground_truth" / "track.h5"
    out = tmp_path / "t2.h5"
    args = [rec2, "--model", model, "-o", out, "--config", small_config, "--init-pose", init,
            "--frames", "0:3"]
    assert run(*args) == 2
    err = capsys.readouterr().err
    assert "BACK" in err and "frame 1" in err and err.count("\n") == 1
    from hiatrack.io.track_h5 import read_track

    assert list(read_track(out).frames) == [0]  # the finished frame is kept
    assert run(*args, "--skip-bad-frames") == 0
    tr = read_track(out)
    np.testing.assert_array_equal(tr.status[0], [1, 2, 0])


def test_help_explains_the_options():
    from click.testing import CliRunner

    from cli.track import track

    res = CliRunner().invoke(track, ["--help"])
    for opt in ("--model", "--resume", "--video", "--plot", "--debug-dir", "--people",
                "--init-pose", "--skip-bad-frames", "--config", "--prediction"):
        assert opt in res.output
