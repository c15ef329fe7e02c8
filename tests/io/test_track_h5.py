"""Tests of pose-track HDF5 files (hiatrack.io.track_h5): the layout of
FORMATS.md ("Pose track") read back with plain h5py, the round trip, atomic
writing, appending frame by frame with TrackWriter and resuming, and errors.
"""

from __future__ import annotations

import datetime as dt
import subprocess
import sys

import h5py
import numpy as np
import pytest

from hiatrack import __version__
from hiatrack.body import JOINT_NAMES, POSE_NAMES, default_model
from hiatrack.errors import HiatrackError
from hiatrack.io import track_h5
from hiatrack.io.model_json import dumps_model, loads_model
from hiatrack.io.track_h5 import TrackWriter, read_track, write_track

CALIBRATION_TEXT = '[cam_0]\nname = "FRONT"\nsize = [320, 240]\n'
DATASETS = {  # FORMATS.md: per-human dataset -> (shape after (T,), dtype)
    "pose": ((22,), np.float64),
    "joints": ((15, 3), np.float64),
    "score": ((), np.float64),
    "status": ((), np.int8),
    "evaluations": ((), np.int64),
}


def make_track(K=2, T=6, seed=0):
    rng = np.random.default_rng(seed)
    frames = np.arange(T) * 2 + 10
    poses = rng.uniform(-180, 180, (K, T, 22))
    poses[..., :3] = rng.uniform(-2000, 2000, (K, T, 3))
    joints = default_model().joints(poses)
    score = rng.uniform(0, 5, (K, T))
    status = rng.integers(0, 3, (K, T))
    evaluations = rng.integers(0, 10**12, (K, T))
    return frames, poses, joints, score, status, evaluations


def write_example(path, K=2, T=6, **kwargs):
    frames, poses, joints, score, status, evaluations = make_track(K, T)
    write_track(path, frames, poses, joints, score=score, status=status,
                evaluations=evaluations, calibration_text=CALIBRATION_TEXT,
                model_text=dumps_model(default_model()), fps=25.0,
                command="hiatrack track rec -o track.h5", **kwargs)
    return frames, poses, joints, score, status, evaluations


def files_in(folder):
    return sorted(p.name for p in folder.iterdir())


# -- layout and round trip ------------------------------------------------------------
def test_layout_is_that_of_formats_md(tmp_path):
    path = tmp_path / "track.h5"
    frames, poses, joints, score, status, evaluations = write_example(path)
    with h5py.File(path, "r") as h5:
        assert h5["frames"].shape == (6,) and h5["frames"].dtype == np.int64
        for name, expected in (("pose_names", POSE_NAMES), ("joint_names", JOINT_NAMES)):
            ds = h5[name]
            assert ds.shape == (len(expected),)
            assert h5py.check_string_dtype(ds.dtype).encoding == "utf-8"
            assert tuple(ds.asstr()[()]) == expected
        assert sorted(h5["humans"]) == ["0", "1"]
        for k in range(2):
            g = h5[f"humans/{k}"]
            assert sorted(g) == sorted(DATASETS)
            for name, (shape, dtype) in DATASETS.items():
                assert g[name].shape == (6,) + shape, name
                assert g[name].dtype == dtype, name
            np.testing.assert_array_equal(g["pose"][()], poses[k])
            np.testing.assert_array_equal(g["status"][()], status[k])
        np.testing.assert_array_equal(h5["frames"][()], frames)


def test_root_attributes(tmp_path):
    path = tmp_path / "track.h5"
    write_example(path)
    with h5py.File(path, "r") as h5:
        attrs = dict(h5.attrs)
    assert attrs["format"] == "hiatrack-track"
    assert attrs["format_version"] == 1
    assert np.issubdtype(type(attrs["format_version"]), np.integer)
    assert attrs["hiatrack_version"] == __version__
    created = dt.datetime.fromisoformat(attrs["created"])
    assert created.tzinfo is not None
    assert abs((dt.datetime.now(dt.timezone.utc) - created).total_seconds()) < 600
    assert attrs["command"] == "hiatrack track rec -o track.h5"
    assert attrs["units_length"] == "mm"
    assert attrs["units_angle"] == "deg"
    assert attrs["calibration"] == CALIBRATION_TEXT
    assert loads_model(attrs["model"]) == default_model()
    assert attrs["fps"] == 25.0
    for key in ("format", "hiatrack_version", "created", "command", "units_length",
                "units_angle", "calibration", "model"):
        assert isinstance(attrs[key], str), key


def test_optional_attributes_are_left_out(tmp_path):
    path = tmp_path / "track.h5"
    frames, poses, joints, *_ = make_track(1, 3)
    write_track(path, frames, poses, joints)
    track = read_track(path)
    for key in ("calibration", "model", "fps"):
        assert key not in track.attrs
    assert track.attrs["command"]  # this process's command line
    # score, status and evaluations default to zeros
    assert not track.score.any() and not track.status.any() and not track.evaluations.any()
    assert track.status.dtype == np.int8 and track.evaluations.dtype == np.int64


def test_round_trip(tmp_path):
    path = tmp_path / "track.h5"
    frames, poses, joints, score, status, evaluations = write_example(path)
    track = read_track(path)
    assert track.n_humans == 2
    for got, expected, dtype in ((track.frames, frames, np.int64),
                                 (track.poses, poses, np.float64),
                                 (track.joints, joints, np.float64),
                                 (track.score, score, np.float64),
                                 (track.status, status, np.int8),
                                 (track.evaluations, evaluations, np.int64)):
        assert got.dtype == dtype
        assert got.shape == np.shape(expected)
        np.testing.assert_array_equal(got, expected)
    assert track.attrs["format"] == "hiatrack-track"
    assert track.attrs["fps"] == 25.0 and isinstance(track.attrs["fps"], float)
    assert track.attrs["format_version"] == 1 and isinstance(track.attrs["format_version"], int)
    assert track.attrs["calibration"] == CALIBRATION_TEXT


def test_empty_track_round_trips(tmp_path):
    path = tmp_path / "track.h5"
    write_track(path, np.zeros(0, np.int64), np.zeros((1, 0, 22)), np.zeros((1, 0, 15, 3)))
    track = read_track(path)
    assert track.frames.shape == (0,)
    assert track.poses.shape == (1, 0, 22) and track.joints.shape == (1, 0, 15, 3)


def test_inconsistent_shapes_are_rejected(tmp_path):
    frames, poses, joints, *_ = make_track(2, 4)
    path = tmp_path / "track.h5"
    with pytest.raises(ValueError, match="inconsistent shapes"):
        write_track(path, frames[:3], poses, joints)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        write_track(path, frames, poses[..., :21], joints)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        write_track(path, frames, poses, joints[:1])
    assert files_in(tmp_path) == []


def test_inconsistent_score_shape_is_rejected(tmp_path):
    frames, poses, joints, score, *_ = make_track(2, 4)
    with pytest.raises(ValueError, match="inconsistent shapes"):
        write_track(tmp_path / "track.h5", frames, poses, joints,
                    score=np.zeros((2, 5)))


# -- atomic writing ----------------------------------------------------------------
def test_write_leaves_no_temporary_file(tmp_path):
    write_example(tmp_path / "track.h5")
    assert files_in(tmp_path) == ["track.h5"]
    write_example(tmp_path / "track.h5")  # replaces
    assert files_in(tmp_path) == ["track.h5"]


def test_failure_mid_write_leaves_no_file(tmp_path, monkeypatch):
    path = tmp_path / "track.h5"

    def broken(h5):
        raise RuntimeError("interrupted")

    monkeypatch.setattr(track_h5, "_names", broken)  # runs after the file is opened
    with pytest.raises(RuntimeError, match="interrupted"):
        write_example(path)
    assert files_in(tmp_path) == []


def test_failure_mid_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "track.h5"
    frames, poses, *_ = write_example(path, T=3)
    before = path.read_bytes()

    def broken(h5):
        raise KeyboardInterrupt

    monkeypatch.setattr(track_h5, "_names", broken)
    with pytest.raises(KeyboardInterrupt):
        write_example(path, T=8)
    assert files_in(tmp_path) == ["track.h5"]
    assert path.read_bytes() == before
    np.testing.assert_array_equal(read_track(path).poses, poses)


# -- TrackWriter -------------------------------------------------------------------
def test_writer_appends_and_each_frame_is_readable(tmp_path):
    path = tmp_path / "track.h5"
    frames, poses, joints, score, status, evaluations = make_track(2, 5)
    for t in range(5):
        # a fresh writer for t = 0, resumed afterwards: after every close the
        # file holds exactly the frames appended so far
        with TrackWriter(path, 2, calibration_text=CALIBRATION_TEXT, fps=30, command="cmd",
                         resume=t > 0) as writer:
            np.testing.assert_array_equal(writer.frames_done, frames[:t])
            writer.append(frames[t], poses[:, t], joints[:, t], score=score[:, t],
                          status=status[:, t], evaluations=evaluations[:, t])
        track = read_track(path)
        np.testing.assert_array_equal(track.frames, frames[:t + 1])
        np.testing.assert_array_equal(track.poses, poses[:, :t + 1])
        np.testing.assert_array_equal(track.joints, joints[:, :t + 1])
        np.testing.assert_array_equal(track.score, score[:, :t + 1])
        np.testing.assert_array_equal(track.status, status[:, :t + 1])
        np.testing.assert_array_equal(track.evaluations, evaluations[:, :t + 1])
    assert track.attrs["calibration"] == CALIBRATION_TEXT
    assert track.attrs["fps"] == 30.0 and track.attrs["command"] == "cmd"
    assert track.attrs["units_length"] == "mm" and track.attrs["units_angle"] == "deg"


def test_writer_file_has_the_formats_md_layout(tmp_path):
    path = tmp_path / "track.h5"
    frames, poses, joints, *_ = make_track(3, 4)
    with TrackWriter(path, 3, model_text=dumps_model(default_model())) as writer:
        for t in range(4):
            writer.append(frames[t], poses[:, t], joints[:, t])
    with h5py.File(path, "r") as h5:
        assert h5.attrs["format"] == "hiatrack-track"
        assert h5["frames"].dtype == np.int64 and h5["frames"].shape == (4,)
        assert tuple(h5["pose_names"].asstr()[()]) == POSE_NAMES
        assert tuple(h5["joint_names"].asstr()[()]) == JOINT_NAMES
        assert sorted(h5["humans"]) == ["0", "1", "2"]
        for k in range(3):
            for name, (shape, dtype) in DATASETS.items():
                ds = h5[f"humans/{k}/{name}"]
                assert ds.shape == (4,) + shape and ds.dtype == dtype, name
    track = read_track(path)
    assert not track.score.any() and not track.status.any()  # defaults
    assert loads_model(track.attrs["model"]) == default_model()


def test_writer_flushes_after_every_append(tmp_path):
    # a run killed without closing the file keeps every appended frame
    path = tmp_path / "track.h5"
    script = f"""
import os
import numpy as np
from hiatrack.io.track_h5 import TrackWriter
writer = TrackWriter({str(path)!r}, 2)
for t in range(3):
    writer.append(10 + t, np.full((2, 22), float(t)), np.full((2, 15, 3), -float(t)),
                  status=[t % 3, 2])
os._exit(3)  # no close, no flush at exit
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 3, result.stderr
    track = read_track(path)
    np.testing.assert_array_equal(track.frames, [10, 11, 12])
    np.testing.assert_array_equal(track.poses[:, :, 0], [[0, 1, 2], [0, 1, 2]])
    np.testing.assert_array_equal(track.joints[1, :, 14, 2], [0, -1, -2])
    np.testing.assert_array_equal(track.status, [[0, 1, 2], [2, 2, 2]])
    # and it can be resumed
    with TrackWriter(path, 2, resume=True) as writer:
        np.testing.assert_array_equal(writer.frames_done, [10, 11, 12])
        writer.append(13, np.zeros((2, 22)), np.zeros((2, 15, 3)))
    np.testing.assert_array_equal(read_track(path).frames, [10, 11, 12, 13])


def test_writer_close_twice(tmp_path):
    writer = TrackWriter(tmp_path / "track.h5", 1)
    writer.close()
    writer.close()
    assert read_track(tmp_path / "track.h5").frames.shape == (0,)


def test_writer_resume_continues_after_the_last_frame(tmp_path):
    path = tmp_path / "track.h5"
    frames, poses, joints, *_ = make_track(2, 6)
    with TrackWriter(path, 2, fps=25.0, command="first run") as writer:
        for t in range(3):
            writer.append(frames[t], poses[:, t], joints[:, t])
    with TrackWriter(path, 2, resume=True, command="second run") as writer:
        done = writer.frames_done
        np.testing.assert_array_equal(done, frames[:3])
        for t in range(3, 6):
            writer.append(frames[t], poses[:, t], joints[:, t], status=[1, 2])
    track = read_track(path)
    np.testing.assert_array_equal(track.frames, frames)
    np.testing.assert_array_equal(track.poses, poses)
    np.testing.assert_array_equal(track.status[:, 3:], [[1] * 3, [2] * 3])
    assert track.attrs["command"] == "first run"  # the file's provenance is kept
    assert track.attrs["fps"] == 25.0


def test_writer_without_resume_starts_anew(tmp_path):
    path = tmp_path / "track.h5"
    write_example(path)
    with TrackWriter(path, 1) as writer:
        assert writer.frames_done.shape == (0,)
    track = read_track(path)
    assert track.n_humans == 1 and track.frames.shape == (0,)
    # resume of a file that does not exist yet starts one
    other = tmp_path / "new.h5"
    with TrackWriter(other, 2, resume=True) as writer:
        assert writer.frames_done.shape == (0,)
    assert read_track(other).n_humans == 2


def test_resume_with_a_different_number_of_humans(tmp_path):
    path = tmp_path / "track.h5"
    write_example(path, K=2)
    with pytest.raises(HiatrackError, match=r"track\.h5: holds 2 humans, not 3; cannot resume"):
        TrackWriter(path, 3, resume=True)
    # the file is closed and untouched: it can be read and resumed properly
    assert read_track(path).n_humans == 2
    TrackWriter(path, 2, resume=True).close()


def test_resume_of_another_hdf5_file(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as h5:
        h5.attrs["format"] = "hiatrack-features"
    with pytest.raises(HiatrackError, match=r"other\.h5: not a hiatrack track file"):
        TrackWriter(path, 1, resume=True)


def test_resume_of_a_file_that_is_not_hdf5(tmp_path):
    path = tmp_path / "track.h5"
    path.write_text("not hdf5")
    with pytest.raises(HiatrackError, match=r"track\.h5"):
        TrackWriter(path, 1, resume=True)


def test_resume_after_an_interrupted_append(tmp_path, monkeypatch):
    path = tmp_path / "track.h5"
    frames, poses, joints, *_ = make_track(1, 4)
    writer = TrackWriter(path, 1)
    writer.append(frames[0], poses[:, 0], joints[:, 0])
    writer.append(frames[1], poses[:, 1], joints[:, 1])
    calls = {"n": 0}
    resize = h5py.Dataset.resize

    def interrupted(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:  # /frames is resized, then the interrupt comes
            raise KeyboardInterrupt
        return resize(self, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(h5py.Dataset, "resize", interrupted)
        with pytest.raises(KeyboardInterrupt):
            writer.append(frames[2], poses[:, 2], joints[:, 2])
    writer.close()
    with TrackWriter(path, 1, resume=True) as writer:
        np.testing.assert_array_equal(writer.frames_done, frames[:2])
        writer.append(frames[2], poses[:, 2], joints[:, 2])
    track = read_track(path)
    np.testing.assert_array_equal(track.frames, frames[:3])
    np.testing.assert_array_equal(track.poses, poses[:, :3])


# -- read errors ----------------------------------------------------------------
def test_read_missing_file(tmp_path):
    with pytest.raises(HiatrackError, match=r"nope\.h5: track file not found"):
        read_track(tmp_path / "nope.h5")


def test_read_non_hdf5(tmp_path):
    path = tmp_path / "track.h5"
    path.write_bytes(b"\x89HDF? not really")
    with pytest.raises(HiatrackError, match=r"track\.h5: not an HDF5 file"):
        read_track(path)


@pytest.mark.parametrize("fmt", ["hiatrack-features", None])
def test_read_wrong_format(tmp_path, fmt):
    path = tmp_path / "track.h5"
    write_example(path)
    with h5py.File(path, "a") as h5:
        if fmt is None:
            del h5.attrs["format"]
        else:
            h5.attrs["format"] = fmt
    with pytest.raises(HiatrackError, match=r"track\.h5: format is .*expected 'hiatrack-track'"):
        read_track(path)


@pytest.mark.parametrize("dataset", ["frames", "humans/1/score", "pose_names", "humans"])
def test_read_missing_dataset(tmp_path, dataset):
    path = tmp_path / "track.h5"
    write_example(path)
    with h5py.File(path, "a") as h5:
        del h5[dataset]
    with pytest.raises(HiatrackError, match=r"track\.h5: missing dataset"):
        read_track(path)


def test_read_inconsistent_files(tmp_path):
    path = tmp_path / "track.h5"
    write_example(path)
    with h5py.File(path, "a") as h5:
        del h5["frames"]
        h5["frames"] = np.arange(5)
    with pytest.raises(HiatrackError, match="has shape"):
        read_track(path)
    write_example(path)
    with h5py.File(path, "a") as h5:
        h5.move("humans/1", "humans/2")
    with pytest.raises(HiatrackError, match=r"/humans must hold groups 0, 1"):
        read_track(path)
    write_example(path)
    with h5py.File(path, "a") as h5:
        names = list(POSE_NAMES)
        names[3], names[4] = names[4], names[3]
        del h5["pose_names"]
        h5.create_dataset("pose_names", data=np.array(names, dtype=object),
                          dtype=h5py.string_dtype("utf-8"))
    with pytest.raises(HiatrackError, match="pose_names differ"):
        read_track(path)


def test_fixed_length_byte_string_names_are_read(tmp_path):
    # other writers (MATLAB, h5py with numpy 'S' arrays) store fixed-length bytes
    path = tmp_path / "track.h5"
    write_example(path)
    with h5py.File(path, "a") as h5:
        del h5["pose_names"]
        h5["pose_names"] = np.array(POSE_NAMES, dtype="S")
    assert read_track(path).poses.shape == (2, 6, 22)
