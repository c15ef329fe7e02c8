"""``hiatrack recognize template`` and ``hiatrack recognize match`` on the
command line: runs over the bundled two-elbow-rotation track (and the
experiment of Figure 3.20: a template cut from that performer finds another
performer's elbow rotation), outputs, and user errors (exit 2, one line)."""

from __future__ import annotations

import numpy as np
import pytest

from cli.main import main
from hiatrack.io.matches_h5 import read_matches
from hiatrack.io.template_h5 import read_template
from hiatrack.io.track_h5 import write_track
from hiatrack.recognition.synthetic import elbow_rotation_performance
from tests.conftest import FIXTURES

TRACK = FIXTURES / "two-elbow-rotation" / "ground_truth" / "track.h5"
LEFT_ARM = "l_shoulder_*,l_elbow_flexion"


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    out = tmp_path_factory.mktemp("recognize") / "T.h5"
    assert main(["-q", "recognize", "template", str(TRACK), "--params", LEFT_ARM,
                 "--frames", "2:17", "--label", "elbow-rotation", "-o", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def other_performer(tmp_path_factory):
    poses, joints, forward = elbow_rotation_performance(np.random.default_rng(0),
                                                        noise_deg=1.0)
    path = tmp_path_factory.mktemp("recognize") / "d.h5"
    write_track(path, np.arange(len(poses)), poses[None], joints[None], fps=25.0)
    return path, forward


def _error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    return err[0]


def test_template_from_the_bundled_track(template, capsys):
    t = read_template(template)
    assert t.label == "elbow-rotation" and t.n_frames == 15
    assert t.spec.names == ("l_shoulder_elevation", "l_shoulder_abduction", "l_shoulder_twist",
                            "l_elbow_flexion")
    assert t.source == "track.h5 human 0 frames 2:17" and t.threshold > 0


def test_match_finds_the_template_where_it_was_cut(template, tmp_path, capsys):
    out = tmp_path / "m.h5"
    assert main(["recognize", "match", str(TRACK), str(template), "-o", str(out), "--csv",
                 "--plot", str(tmp_path / "dtw.png")]) == 0
    summary = capsys.readouterr().out
    assert "1 detection(s)" in summary and "elbow-rotation" in summary
    m = read_matches(out)
    assert len(m.detections) == 1
    d = m.detections[0]
    assert (d.start, d.end) == (2, 16) and d.dissimilarity == 0.0
    assert np.array_equal(m.frames, np.arange(30))
    curve = m.curves[0]
    assert np.isnan(curve.dissimilarity[:7]).all()      # no 15-frame match ends before 7
    assert (tmp_path / "m.csv").is_file() and (tmp_path / "m_detections.csv").is_file()
    import cv2

    img = cv2.imread(str(tmp_path / "dtw.png"))
    assert img is not None and img.shape[1] == 1100


def test_figure_3_20_the_other_performer_is_found(template, other_performer, tmp_path):
    """Acceptance: a template cut from the bundled performer's elbow
    rotation finds the other performer's (slower, 55 instead of 60 degrees,
    inside a longer sequence): one detection, start within +-2 frames."""
    track, (first, last) = other_performer
    out = tmp_path / "m.h5"
    assert main(["-q", "recognize", "match", str(track), str(template), "-o", str(out)]) == 0
    m = read_matches(out)
    assert len(m.detections) == 1
    assert abs(m.detections[0].start - first) <= 2
    assert abs(m.detections[0].end - last) <= 5
    # the same with the plain matcher and the unit start weight: no crash, a detection
    assert main(["-q", "recognize", "match", str(track), str(template), "-o", str(out),
                 "--engine", "plain", "--every", "2"]) == 0
    assert main(["-q", "recognize", "match", str(track), str(template), "-o", str(out),
                 "--start-weight", "unit", "--prune"]) == 0
    assert len(read_matches(out).detections) == 1


def test_training_several_patterns_into_clusters(tmp_path, capsys):
    out = tmp_path / "W.h5"
    assert main(["recognize", "template", str(TRACK), "--params", LEFT_ARM, "--joints",
                 "l_wrist", "--frames", "2:17", "--frames", "3:16", "--frames", "16:30",
                 "--label", "arm", "--clusters", "2", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "W-1.h5" in printed and "W-2.h5" in printed
    ts = [read_template(tmp_path / f"W-{g}.h5") for g in (1, 2)]
    assert sorted(t.members for t in ts) == [1, 2]
    assert all(len(t.spec.names) == 7 for t in ts)


def test_lost_frames_are_not_matched(template, tmp_path):
    from hiatrack.io.track_h5 import read_track

    tr = read_track(TRACK)
    status = np.zeros((1, 30), np.int8)
    status[0, 10:12] = 2
    poses = tr.poses.copy()
    poses[0, 20] = np.nan
    lost = tmp_path / "lost.h5"
    write_track(lost, tr.frames, poses, tr.joints, status=status)
    out = tmp_path / "m.h5"
    assert main(["-q", "recognize", "match", str(lost), str(template), "-o", str(out)]) == 0
    m = read_matches(out)
    D, s = m.curves[0].dissimilarity, m.curves[0].start
    assert np.isnan(D[[10, 11, 20]]).all()
    ok = np.isfinite(D)
    assert ok.any()
    ends = np.flatnonzero(ok)
    for t in ends:  # no match covers a lost frame
        assert not set(range(s[t], t + 1)) & {10, 11, 20}
    assert main(["-q", "recognize", "match", str(lost), str(template), "-o", str(out),
                 "--fill-gaps", "2"]) == 0
    assert np.isfinite(read_matches(out).curves[0].dissimilarity[20])


@pytest.mark.parametrize("args, message", [
    (["--params", "l_shoulder_*,l_wrist_flexion"], "l_wrist_flexion' matches nothing; valid"),
    (["--params", LEFT_ARM, "--frames", "25:40"], "frames 25:40"),
    (["--params", LEFT_ARM, "--human", "3"], "human 3"),
    (["--params", LEFT_ARM, "--label", "a/b"], "label"),
    (["--joints", "root"], "origin"),
    (["--params", LEFT_ARM, "--clusters", "2"], "clusters 2"),
])
def test_template_errors(tmp_path, capsys, args, message):
    argv = ["recognize", "template", str(TRACK), "-o", str(tmp_path / "T.h5")]
    if "--frames" not in args:
        argv += ["--frames", "2:17"]
    if "--label" not in args:
        argv += ["--label", "x"]
    assert main(argv + args) == 2
    assert message in _error(capsys)


def test_match_errors(template, tmp_path, capsys):
    assert main(["recognize", "template", str(TRACK), "--frames", "2:10", "--label", "x",
                 "-o", str(tmp_path / "T.h5")]) == 2
    assert "no features" in _error(capsys)
    short = tmp_path / "short.h5"
    from hiatrack.io.track_h5 import read_track

    tr = read_track(TRACK)
    write_track(short, tr.frames[:10], tr.poses[:, :10], tr.joints[:, :10])
    assert main(["recognize", "match", str(short), str(template), "-o",
                 str(tmp_path / "m.h5")]) == 2
    assert "longer than the stream" in _error(capsys)
    assert main(["recognize", "match", str(TRACK), str(template), str(template), "-o",
                 str(tmp_path / "m.h5")]) == 2
    assert "labels must differ" in _error(capsys)
    assert main(["recognize", "match", str(TRACK), str(tmp_path / "none.h5"), "-o",
                 str(tmp_path / "m.h5")]) == 2
    assert "template file not found" in _error(capsys)
    assert main(["recognize", "match", str(TRACK), str(template), "-o", str(tmp_path / "m.h5"),
                 "--engine", "incremental"]) == 2
    assert "incremental" in _error(capsys)
    assert not (tmp_path / "m.h5").exists()
    assert main(["recognize", "template", str(TRACK), "--params", LEFT_ARM, "--frames", "9",
                 "--label", "x", "-o", str(tmp_path / "T.h5")]) == 2


def test_help_explains_every_option(capsys):
    assert main(["recognize", "--help"]) == 0
    out = capsys.readouterr().out
    assert "template" in out and "match" in out
    assert main(["recognize", "match", "--help"]) == 0
    out = capsys.readouterr().out
    for opt in ("--output", "--csv", "--plot", "--threshold", "--human", "--window", "--every",
                "--prune", "--start-weight", "--engine", "--no-weights", "--fill-gaps"):
        assert opt in out, opt
    assert main(["recognize", "template", "--help"]) == 0
    out = capsys.readouterr().out
    for opt in ("--params", "--joints", "--frames", "--label", "--output", "--human",
                "--normalization", "--clusters", "--variance-weights", "--fill-gaps"):
        assert opt in out, opt
