"""``hiatrack snake`` on the command line: a tracked sequence, a single image,
the output layout of FORMATS.md, determinism, and user errors (exit 2, one
line naming the culprit)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from cli.main import main
from hiatrack.contours.evaluation import boundary_error
from hiatrack.contours.synthetic import SceneSpec, perturb_contour, synthetic_sequence
from hiatrack.io.contour_json import write_contour_json
from hiatrack.io.contours_h5 import read_contours
from hiatrack.io.frames import write_image

FAST = ["--directions", "5", "--prune", "3"]


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    root = tmp_path_factory.mktemp("snake")
    seq = synthetic_sequence(60, spec=SceneSpec(size=(128, 96), clutter=10), size=36.0,
                             translation_px=(20.0, 12.0), seed=4)
    for k in range(3):
        write_image(root / "frames" / f"{k}.png", seq.images[k])
    init = perturb_contour(seq.contours[0], 3.0, np.random.default_rng(0), tangent_turn_deg=8)
    write_contour_json(root / "contour.json", init)
    return root, seq


def test_sequence_with_overlays(sequence, tmp_path, capsys):
    root, seq = sequence
    out = tmp_path / "contours.h5"
    rc = main(["snake", str(root / "frames"), "--init", str(root / "contour.json"), "-o",
               str(out), "--video", str(tmp_path / "overlay.mp4"), "--png",
               str(tmp_path / "png"), "--show-search", *FAST])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "3 frame(s), 8 control points (closed)" in printed
    with h5py.File(out, "r") as h5:
        assert h5.attrs["format"] == "hiatrack-contours"
        assert h5["control_points"].shape == (3, 8, 2)
        assert h5["tangents_in"].shape == (3, 8, 2) and h5["tangents_out"].shape == (3, 8, 2)
        assert h5["energy"].shape == (3,) and h5["transform"].shape == (3, 4)
        assert h5["polyline"].shape == (3, 8 * 16, 2)
        assert h5.attrs["command"].startswith("hiatrack snake")
    track = read_contours(out)
    assert track.frame_keys == ("0", "1", "2")
    np.testing.assert_allclose(track.transform[0], [0, 0, 0, 1], atol=3.0)
    for t in range(3):
        assert boundary_error(track.contour(t), seq.contours[t]).mean_px < 1.5
    # the polyline is the contour sampled at 16 points per segment
    np.testing.assert_allclose(track.polyline[2], track.contour(2).sample(16))
    assert (tmp_path / "overlay.mp4").stat().st_size > 0
    assert sorted(p.name for p in (tmp_path / "png").iterdir()) == [
        "000000.png", "000001.png", "000002.png"]


def test_single_image_and_options(sequence, tmp_path):
    root, seq = sequence
    out = tmp_path / "one.h5"
    rc = main(["-q", "snake", str(root / "frames" / "0.png"), "--init",
               str(root / "contour.json"), "-o", str(out), "--energy", "magnitude",
               "--levels", "1", "--closed-mode", "single-pass", "--no-transform-search",
               "--grid", "3x1", "--samples-per-segment", "4", *FAST])
    assert rc == 0
    track = read_contours(out)
    assert track.control_points.shape == (1, 8, 2) and track.polyline.shape == (1, 32, 2)
    np.testing.assert_array_equal(track.transform[0], [0, 0, 0, 1])
    assert boundary_error(track.contour(0), seq.contours[0]).mean_px < 1.5
    assert '"kind": "magnitude"' in track.attrs["config"]


def test_same_input_same_file(sequence, tmp_path, monkeypatch):
    root, _ = sequence
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    out = tmp_path / "c.h5"
    args = ["-q", "snake", str(root / "frames" / "1.png"), "--init",
            str(root / "contour.json"), "-o", str(out), "--levels", "1", *FAST]
    assert main(args) == 0
    first = out.read_bytes()
    assert main(args) == 0
    assert out.read_bytes() == first


def test_user_errors(sequence, tmp_path, capsys):
    root, _ = sequence
    frames, init = str(root / "frames"), str(root / "contour.json")
    out = str(tmp_path / "c.h5")

    def fails(args, needle):
        capsys.readouterr()
        assert main(["snake", *args]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1, err

    fails([frames, "--init", str(tmp_path / "none.json"), "-o", out], "none.json")
    (tmp_path / "bad.json").write_text('{"closed": true, "points": [[1, 2]]}')
    fails([frames, "--init", str(tmp_path / "bad.json"), "-o", out], "bad.json")
    (tmp_path / "far.json").write_text(
        '{"closed": true, "points": [[900, 900], [950, 900], [950, 950]]}')
    fails([frames, "--init", str(tmp_path / "far.json"), "-o", out], "outside")
    fails([frames, "--init", init, "-o", out, "--video", str(tmp_path / "v.mkv")], "v.mkv")
    (tmp_path / "empty").mkdir()
    fails([str(tmp_path / "empty"), "--init", init, "-o", out], "no images")
    fails([str(tmp_path / "missing"), "--init", init, "-o", out], "missing")
    fails([frames, "--init", init, "-o", out, "--lengths", "2"], "--lengths")
    assert not (tmp_path / "c.h5").exists()
    assert main(["snake", "--help"]) == 0
    text = capsys.readouterr().out
    for option in ("--init", "--video", "--png", "--show-search", "--energy", "--levels",
                   "--sigma-position", "--translation-range", "--prediction"):
        assert option in text


def test_video_input_and_size_mismatch(sequence, tmp_path, capsys):
    from hiatrack.io.video import FrameWriter

    root, seq = sequence
    with FrameWriter(tmp_path / "clip.avi", fps=10) as writer:
        for k in range(2):
            writer.write(seq.images[k])
    out = tmp_path / "v.h5"
    assert main(["-q", "snake", str(tmp_path / "clip.avi"), "--init",
                 str(root / "contour.json"), "-o", str(out), "--levels", "1", *FAST]) == 0
    track = read_contours(out)
    assert track.frame_keys == ("000000", "000001")
    assert boundary_error(track.contour(1), seq.contours[1]).mean_px < 1.5
    mixed = tmp_path / "mixed"
    write_image(mixed / "0.png", seq.images[0])
    write_image(mixed / "1.png", seq.images[1][:80])
    capsys.readouterr()
    assert main(["snake", str(mixed), "--init", str(root / "contour.json"), "-o",
                 str(tmp_path / "m.h5"), "--levels", "1", *FAST]) == 2
    err = capsys.readouterr().err
    assert "1.png" in err and "128x80" in err
    assert not (tmp_path / "m.h5").exists()


def test_every_option_has_help_and_help_imports_nothing_heavy():
    import subprocess
    import sys
    from pathlib import Path

    from cli.snake import snake

    for param in snake.params:
        if param.param_type_name == "option":
            assert param.help, param.name
    root = Path(__file__).resolve().parent.parent.parent
    probe = ("import sys, cli.main; cli.main.main(['snake', '--help']); "
             "print([m for m in ('cv2', 'scipy', 'h5py', 'skimage') if m in sys.modules])")
    proc = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True,
                          text=True)
    assert proc.stdout.strip().endswith("[]"), proc.stdout
