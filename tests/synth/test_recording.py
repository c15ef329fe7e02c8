"""``hiatrack synth recording`` / ``acquisition``: layout, ground truth,
agreement of the images with the exact silhouettes, determinism, camera
errors, and reproduction of the bundled fixtures."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from hiatrack.actions.synth_recording import (
    AcquisitionSettings,
    RecordingSettings,
    parse_frames_range,
    write_acquisition,
    write_recording,
)
from hiatrack.body import default_model
from hiatrack.errors import HiatrackError
from hiatrack.geometry import rotation_angle_deg
from hiatrack.io.calibration_toml import read_calibration
from hiatrack.io.frames import read_image
from hiatrack.io.track_h5 import read_track
from hiatrack.render.reference import raycast
from hiatrack.synth.motion import builtin_motion
from hiatrack.synth.recording import RenderSpec, subframe_times

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "fixtures"
MODEL = default_model()
SMALL = RecordingSettings(motion="two-elbow-rotation", frames=3, size=(112, 84),
                          image_format="png", seed=11)
CAMERAS = ["FRONT", "RIGHT", "BACK", "LEFT"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return write_recording(tmp_path_factory.mktemp("rec") / "rec", SMALL)


def _files(folder: Path) -> list:
    return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file())


def _iou(a, b) -> float:
    return float(np.sum(a & b) / max(1, np.sum(a | b)))


def _foreground(image, background, threshold=60):
    return np.abs(image.astype(int) - background.astype(int)).sum(axis=2) > threshold


def test_layout(recording):
    rig = read_calibration(recording / "calibration.toml")
    assert rig.names == CAMERAS and rig.world == "room"
    for cam in rig:
        assert cam.size == (112, 84)
        frames = sorted((recording / cam.name).iterdir())
        assert [p.name for p in frames] == ["000000.png", "000001.png", "000002.png"]
        assert read_image(recording / "background" / f"{cam.name}.png").shape == (84, 112, 3)
        assert read_image(frames[0]).shape == (84, 112, 3)
    for name in ("track.h5", "motion.toml", "model.json", "render_calibration.toml",
                 "scene.json"):
        assert (recording / "ground_truth" / name).is_file()
    scene = json.loads((recording / "ground_truth" / "scene.json").read_text())
    assert scene["seed"] == 11 and scene["command"] == SMALL.command("rec")
    assert set(scene["made_with"]) == {"numpy", "opencv"}


def test_ground_truth_track(recording):
    from hiatrack.io.model_json import loads_model
    from hiatrack.io.motion_toml import read_motion

    track = read_track(recording / "ground_truth" / "track.h5")
    motion = builtin_motion("two-elbow-rotation", MODEL, n_frames=3)
    np.testing.assert_array_equal(track.frames, [0, 1, 2])
    assert track.poses.shape == (1, 3, 22) and track.joints.shape == (1, 3, 15, 3)
    np.testing.assert_array_equal(track.poses, motion.poses(MODEL))
    np.testing.assert_array_equal(track.joints[0], MODEL.joints(track.poses[0]))
    assert not track.score.any() and not track.status.any() and not track.evaluations.any()
    assert track.attrs["calibration"] == (recording / "calibration.toml").read_text()
    assert loads_model(track.attrs["model"]) == MODEL
    assert track.attrs["fps"] == 25.0
    assert read_motion(recording / "ground_truth" / "motion.toml") == motion


def test_images_show_the_exact_silhouettes(recording):
    """The pixels that differ from the background are the ray-cast
    silhouette of the true pose; elsewhere the frame is the background plus
    the sensor noise of the settings (2 grey levels)."""
    import cv2

    rig = read_calibration(recording / "ground_truth" / "render_calibration.toml")
    poses = read_track(recording / "ground_truth" / "track.h5").poses[0]
    diffs = []
    for cam in rig:
        background = read_image(recording / "background" / f"{cam.name}.png")
        for f in (0, 2):
            image = read_image(recording / cam.name / f"{f:06d}.png")
            silhouette = raycast([(MODEL, poses[f])], cam).person >= 0
            assert silhouette.sum() > 150
            assert _iou(_foreground(image, background), silhouette) > 0.82, (cam.name, f)
            far = cv2.dilate(silhouette.astype(np.uint8), np.ones((7, 7), np.uint8)) == 0
            diffs.append((image.astype(float) - background)[far])
    diffs = np.concatenate(diffs)
    assert abs(diffs.mean()) < 0.1
    # round(x + n) - round(x): the noise plus two roundings (variance 1/12
    # each); over ~200,000 pixels the sample std is within ~0.003 of it.
    sigma = SMALL.noise
    assert abs(diffs.std() - np.sqrt(sigma**2 + 2 / 12)) < 0.02, diffs.std()


def test_same_seed_same_bytes(recording, tmp_path, monkeypatch):
    again = write_recording(tmp_path / "rec", SMALL)
    assert _files(again) == _files(recording)
    for rel in _files(again):
        if rel.name != "track.h5":
            assert (again / rel).read_bytes() == (recording / rel).read_bytes(), rel
    _same_track(again / "ground_truth" / "track.h5", recording / "ground_truth" / "track.h5")
    other = write_recording(tmp_path / "other", dataclasses.replace(SMALL, seed=12),
                            frames_range="0:1")
    assert (other / "FRONT" / "000000.png").read_bytes() != (
        recording / "FRONT" / "000000.png").read_bytes()


def _same_track(a: Path, b: Path) -> None:
    """Same content; same bytes too where ``created`` (pinned by
    ``SOURCE_DATE_EPOCH``) and ``hiatrack_version`` agree."""
    ta, tb = read_track(a), read_track(b)
    for field in ("frames", "poses", "joints", "score", "status", "evaluations"):
        np.testing.assert_array_equal(getattr(ta, field), getattr(tb, field))
    skip = {"created", "hiatrack_version"}
    assert {k: v for k, v in ta.attrs.items() if k not in skip} == {
        k: v for k, v in tb.attrs.items() if k not in skip}
    if all(ta.attrs[k] == tb.attrs[k] for k in skip):
        assert a.read_bytes() == b.read_bytes()


def test_frames_range(recording, tmp_path):
    part = write_recording(tmp_path / "part", SMALL, frames_range="1:2")
    for cam in CAMERAS:
        assert [p.name for p in (part / cam).iterdir()] == ["000001.png"]
        assert (part / cam / "000001.png").read_bytes() == (
            recording / cam / "000001.png").read_bytes()
    assert read_track(part / "ground_truth" / "track.h5").frames.tolist() == [0, 1, 2]
    assert parse_frames_range("1:", 5) == range(1, 5)
    assert parse_frames_range(":2", 5) == range(0, 2)
    for bad in ("2:1", "0:9", "a:b", "3", "-1:2"):
        with pytest.raises(HiatrackError, match="frames-range"):
            parse_frames_range(bad, 5)


def test_camera_errors(recording, tmp_path):
    """Rendered with moved cameras, shipped with the true calibration."""
    settings = dataclasses.replace(SMALL, camera_error_deg=1.5, camera_error_mm=25.0)
    out = write_recording(tmp_path / "err", settings, frames_range="0:1")
    assert (out / "calibration.toml").read_bytes() == (recording / "calibration.toml"
                                                       ).read_bytes()
    true = read_calibration(out / "calibration.toml")
    used = read_calibration(out / "ground_truth" / "render_calibration.toml")
    pose = read_track(out / "ground_truth" / "track.h5").poses[0, 0]
    for cam_true, cam_used in zip(true, used):
        assert rotation_angle_deg(cam_true.R, cam_used.R) == pytest.approx(1.5, abs=1e-9)
        assert np.linalg.norm(cam_true.center - cam_used.center) == pytest.approx(25.0)
        np.testing.assert_array_equal(cam_true.K, cam_used.K)
        image = read_image(out / cam_true.name / "000000.png")
        clean = read_image(recording / cam_true.name / "000000.png")
        assert np.abs(image.astype(int) - clean).mean() > 3  # the whole view moved
        fg = _foreground(image, read_image(out / "background" / f"{cam_true.name}.png"))
        iou_used = _iou(fg, raycast([(MODEL, pose)], cam_used).person >= 0)
        iou_true = _iou(fg, raycast([(MODEL, pose)], cam_true).person >= 0)
        assert iou_used > 0.8 and iou_true < iou_used - 0.1


def test_two_people(tmp_path):
    settings = RecordingSettings(motion="handshake", frames=2, size=(96, 72), seed=2)
    out = write_recording(tmp_path / "two", settings)
    track = read_track(out / "ground_truth" / "track.h5")
    assert track.poses.shape == (2, 2, 22)
    np.testing.assert_array_equal(track.joints[1], MODEL.joints(track.poses[1]))
    rig = read_calibration(out / "calibration.toml")
    seen = raycast([(MODEL, track.poses[0, 1]), (MODEL, track.poses[1, 1])], rig.cameras[0])
    assert set(np.unique(seen.person)) == {-1, 0, 1}
    assert sorted(p.name for p in (out / "FRONT").iterdir()) == ["000000.jpg", "000001.jpg"]


def test_motion_blur_instants():
    spec = RenderSpec(motion_blur=4, shutter=0.5)
    times = subframe_times(3, spec)
    np.testing.assert_allclose(times[1], [0.8125, 0.9375, 1.0625, 1.1875])
    np.testing.assert_array_equal(subframe_times(3, RenderSpec())[:, 0], [0, 1, 2])


def test_motion_blur_smears_only_the_person(recording, tmp_path):
    out = write_recording(tmp_path / "blur", dataclasses.replace(SMALL, motion_blur=3,
                                                                 shutter=1.0),
                          frames_range="1:2")
    for cam in CAMERAS:
        a = read_image(out / cam / "000001.png").astype(int)
        b = read_image(recording / cam / "000001.png").astype(int)
        assert (out / "background" / f"{cam}.png").read_bytes() == (
            recording / "background" / f"{cam}.png").read_bytes()
        changed = np.abs(a - b).sum(axis=2) > 40
        assert changed.any()
        fg = _foreground(b, read_image(recording / "background" / f"{cam}.png"), 20)
        import cv2

        near = cv2.dilate(fg.astype(np.uint8), np.ones((9, 9), np.uint8)) > 0
        assert not np.any(changed & ~near)


def test_acquisition_views(tmp_path):
    from hiatrack.io.model_json import read_model

    out = write_acquisition(tmp_path / "acq", AcquisitionSettings(size=(96, 72), seed=1))
    rig = read_calibration(out / "calibration.toml")
    assert rig.names == ["FRONT", "SIDE"]
    scene = json.loads((out / "ground_truth" / "scene.json").read_text())
    pose = np.array(list(scene["pose"].values()))
    assert scene["pose"]["l_shoulder_elevation"] == 25.0
    assert scene["pose"]["torso_elevation"] == 0.0
    assert read_model(out / "ground_truth" / "model.json") == MODEL
    for cam in rig:
        image = read_image(out / cam.name / "image.png")
        labels = read_image(out / cam.name / "labels.png")
        assert labels.dtype == np.uint8 and labels.shape == image.shape[:2] == (72, 96)
        np.testing.assert_array_equal(labels, raycast([(MODEL, pose)], cam).labels)
    front = read_image(out / "FRONT" / "labels.png")
    assert set(np.unique(front)) == set(range(12))  # every part, arms clear of the torso
    # the camera faces the subject's front: its left arm is on the image's right
    cols = {k: np.nonzero(front == k)[1].mean() for k in (4, 6)}
    assert cols[4] > cols[6]
    side = rig.camera("SIDE")
    assert side.center[1] > 2000 and abs(side.center[0]) < 1e-6  # from the subject's left


def _maker():
    spec = importlib.util.spec_from_file_location("make_fixtures", FIXTURES / "make_fixtures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _skip_unless_same_versions(folder: Path):
    import cv2

    made_with = json.loads((folder / "ground_truth" / "scene.json").read_text())["made_with"]
    here = {"numpy": np.__version__, "opencv": cv2.__version__}
    if made_with != here:  # make installs the pinned versions (constraints.txt)
        pytest.skip(f"fixture made with {made_with}, this environment has {here}")


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(_maker().RECORDING_FIXTURES))
def test_recording_fixture_reproduces(tmp_path, monkeypatch, name):
    """``synth recording`` remakes the bundled fixture: its first two frames,
    backgrounds, calibration and ground truth, bit for bit."""
    committed = FIXTURES / name
    if not (committed / "ground_truth" / "scene.json").is_file():
        pytest.skip(f"{committed} not made (run `make fixtures`)")
    _skip_unless_same_versions(committed)
    maker = _maker()
    monkeypatch.setenv("SOURCE_DATE_EPOCH", maker.SOURCE_DATE_EPOCH)
    settings = RecordingSettings(**maker.RECORDING_FIXTURES[name])
    made = write_recording(tmp_path / name, settings, frames_range="0:2")
    files = _files(made)
    rig = read_calibration(committed / "calibration.toml")
    assert files == sorted(p for p in _files(committed)
                           if p.parts[0] not in rig.names or p.stem in ("000000", "000001"))
    for rel in files:
        if rel.name == "track.h5":
            _same_track(made / rel, committed / rel)
        else:
            assert (made / rel).read_bytes() == (committed / rel).read_bytes(), rel


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(_maker().ACQUISITION_FIXTURES))
def test_acquisition_fixture_reproduces(tmp_path, name):
    committed = FIXTURES / name
    if not (committed / "ground_truth" / "scene.json").is_file():
        pytest.skip(f"{committed} not made (run `make fixtures`)")
    _skip_unless_same_versions(committed)
    made = write_acquisition(tmp_path / name,
                             AcquisitionSettings(**_maker().ACQUISITION_FIXTURES[name]))
    assert _files(made) == _files(committed)
    for rel in _files(made):
        assert (made / rel).read_bytes() == (committed / rel).read_bytes(), rel


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_room_never_hides_the_stage(seed):
    """Nothing of the room stands between a camera and a person on the stage,
    and the room is cluttered: boxes, bars and poles are in view."""
    from hiatrack.synth.recording import recording_rig
    from hiatrack.synth.scene import render_scene, room_scene

    rig = recording_rig((80, 60), rng=np.random.default_rng([seed, 0]))
    scene = room_scene(np.random.default_rng([seed, 2]), [c.center for c in rig])
    assert len(scene.cylinders) >= 6 and len(scene.boxes) >= 6
    poses = []
    for x, y in ((0, 0), (700, 0), (-500, 500), (0, -750)):
        pose = np.zeros(22)
        pose[:3] = x, y, MODEL.standing_root_z()
        pose[[6, 10]] = 90.0  # arms out
        poses.append(pose)
    for cam in rig:
        room = render_scene(scene, cam)
        assert np.all(np.isfinite(room.depth))  # closed room
        for pose in poses:
            hits = raycast([(MODEL, pose)], cam)
            person = hits.person >= 0
            assert person.sum() > 20
            assert np.all(hits.depth[person] < room.depth[person])
