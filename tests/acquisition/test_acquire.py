"""``hiatrack acquire-model`` on the bundled acquisition views (320 x 240,
the default adult), its outputs and its input checks."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from tests.conftest import FIXTURES

ACQ = FIXTURES / "acquisition"


@pytest.fixture(scope="module")
def acquired(tmp_path_factory):
    """The command run once with every output."""
    from cli.main import main

    out = tmp_path_factory.mktemp("acquire")
    rc = main(["-q", "acquire-model", str(ACQ), "-o", str(out / "model.json"),
               "--overlay", str(out / "overlay"), "--mesh", str(out / "body.ply")])
    assert rc == 0
    return out


def test_model_close_to_truth(acquired):
    from hiatrack.acquisition.evaluation import model_volume, segment_lengths
    from hiatrack.io.model_json import read_model

    fit = read_model(acquired / "model.json")
    truth = read_model(ACQ / "ground_truth" / "model.json")
    seg_f, seg_t = segment_lengths(fit), segment_lengths(truth)
    # 320 x 240: one pixel is about 9 mm; the limbs and the torso within 4 %.
    for k in ("upper_arm", "lower_arm", "upper_leg", "lower_leg", "torso"):
        assert abs(seg_f[k] / seg_t[k] - 1) < 0.04, (k, seg_f[k], seg_t[k])
    assert abs(model_volume(fit) / model_volume(truth) - 1) < 0.1
    for name in ("head", "torso", "upper_leg", "lower_leg"):
        a, b = fit.shapes[name], truth.shapes[name]
        assert abs(a.a1 / b.a1 - 1) < 0.12 and abs(a.a2 / b.a2 - 1) < 0.12, name


def test_outputs(acquired):
    import trimesh

    from hiatrack.body.pose import rest_pose
    from hiatrack.io.model_json import read_model

    mesh = trimesh.load(acquired / "body.ply", process=False)
    model = read_model(acquired / "model.json")
    v, f, _ = model.mesh_arrays(rest_pose((0.0, 0.0, model.standing_root_z())))
    assert mesh.vertices.shape == v.shape
    np.testing.assert_allclose(mesh.vertices, v, atol=1e-3)
    assert mesh.vertices[:, 2].min() == pytest.approx(
        min(v[:, 2]), abs=1e-3)
    names = sorted(p.name for p in (acquired / "overlay").iterdir())
    assert names == ["front_FRONT_contours.png", "model.png", "side_SIDE_contours.png"]
    import cv2

    front = cv2.imread(str(acquired / "overlay" / "front_FRONT_contours.png"))
    labels = cv2.imread(str(ACQ / "FRONT" / "labels.png"), cv2.IMREAD_UNCHANGED)
    white = np.all(front == 255, axis=2)
    # The white contours run along the labelled silhouette's outline.
    from hiatrack.imaging.distance import distance_map
    from hiatrack.render.overlay import label_contours

    d = distance_map(label_contours(labels, between_parts=False))
    assert white.sum() > 200
    assert np.median(d[white]) <= 1.5


def _copy(tmp_path):
    dst = tmp_path / "acq"
    shutil.copytree(ACQ, dst, ignore=shutil.ignore_patterns("ground_truth"))
    return dst


def _run(folder, tmp_path, capsys, *extra):
    from cli.main import main

    rc = main(["-q", "acquire-model", str(folder), "-o", str(tmp_path / "m.json"), *extra])
    return rc, capsys.readouterr().err


def test_missing_file(tmp_path, capsys):
    folder = _copy(tmp_path)
    (folder / "SIDE" / "labels.png").unlink()
    rc, err = _run(folder, tmp_path, capsys)
    assert rc == 2 and "SIDE/labels.png: missing" in err
    assert not (tmp_path / "m.json").exists()


def test_missing_calibration(tmp_path, capsys):
    folder = _copy(tmp_path)
    (folder / "calibration.toml").unlink()
    rc, err = _run(folder, tmp_path, capsys)
    assert rc == 2 and "calibration.toml: calibration file not found" in err
    rc, err = _run(folder, tmp_path, capsys, "--calibration", str(ACQ / "calibration.toml"))
    assert rc != 2 or "calibration" not in err


def test_label_size_mismatch(tmp_path, capsys):
    import cv2

    folder = _copy(tmp_path)
    lab = cv2.imread(str(folder / "FRONT" / "labels.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(folder / "FRONT" / "labels.png"), lab[:200])
    rc, err = _run(folder, tmp_path, capsys)
    assert rc == 2 and "FRONT/labels.png: size 320x200 differs from image.png's 320x240" in err


def test_missing_part(tmp_path, capsys):
    import cv2

    folder = _copy(tmp_path)
    path = folder / "SIDE" / "labels.png"
    lab = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    lab[lab == 2] = 3  # the neck relabelled torso
    cv2.imwrite(str(path), lab)
    rc, err = _run(folder, tmp_path, capsys)
    assert rc == 2 and "part neck (label 2) is missing in view SIDE" in err
    lab[(lab == 4) | (lab == 6)] = 0  # no upper arm on either side
    cv2.imwrite(str(path), lab)
    lab2 = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    lab2[lab2 == 3] = 3
    rc, err = _run(folder, tmp_path, capsys)
    assert rc == 2 and "SIDE" in err


def test_views_not_orthogonal(tmp_path, capsys):
    from hiatrack.io.calibration_toml import read_calibration, write_calibration
    from hiatrack.rig import CameraRig

    folder = _copy(tmp_path)
    rig = read_calibration(folder / "calibration.toml")
    front, side = rig.camera("FRONT"), rig.camera("SIDE")
    # SIDE moved to look from 30 degrees beside FRONT.
    c = np.cos(np.radians(30)), np.sin(np.radians(30))
    Rz = np.array([[c[0], -c[1], 0], [c[1], c[0], 0], [0, 0, 1]])
    R = front.R @ Rz.T
    moved = side.with_pose(R, -R @ (Rz @ front.center))
    write_calibration(folder / "calibration.toml", CameraRig((front, moved), rig.world))
    rc, err = _run(folder, tmp_path, capsys)
    assert rc == 2 and "views FRONT and SIDE are 30 degrees apart" in err


def test_help_lists_command():
    from click.testing import CliRunner

    from cli.main import cli

    res = CliRunner().invoke(cli, ["acquire-model", "--help"])
    assert res.exit_code == 0
    for opt in ("--output", "--overlay", "--mesh", "--calibration"):
        assert opt in res.output
