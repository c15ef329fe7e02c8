"""Video and PNG-folder output: read back with OpenCV, nothing partial left
behind on failure."""

from __future__ import annotations

import os

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.io.video import FrameWriter, PngFolderWriter, VideoFileWriter


def _frames(n=10, size=(96, 64)):
    """Smooth gradients with a moving square: easy to compress, easy to compare."""
    w, h = size
    ys, xs = np.mgrid[0:h, 0:w]
    out = []
    for i in range(n):
        f = np.zeros((h, w, 3), np.uint8)
        f[..., 0] = (xs * 255 // max(1, w - 1)).astype(np.uint8)
        f[..., 1] = (ys * 255 // max(1, h - 1)).astype(np.uint8)
        f[..., 2] = 40 + 15 * i
        x0 = 4 + 5 * i
        f[20:40, x0:x0 + 20] = (255, 255, 255)
        out.append(f)
    return out


def _read_video(path):
    import cv2

    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened()
    count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    cap.release()
    return count, frames


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.mark.parametrize("name", ["out.mp4", "out.AVI"])
def test_video_round_trip(tmp_path, name):
    frames = _frames()
    path = tmp_path / "sub" / name
    with FrameWriter(path, fps=10) as writer:
        assert writer.kind == "video"
        for f in frames:
            writer.write(f)
        assert not path.exists()  # only the temporary file, until closed
        assert writer.count == 10
    assert path.is_file() and _leftovers(path.parent) == []
    count, back = _read_video(path)
    assert count == 10 and len(back) == 10
    for f, g in zip(frames, back):
        assert g.shape == f.shape
        assert np.mean(np.abs(g.astype(int) - f)) < 6.0
    # the moving square is where it was written, in every frame
    for i, g in enumerate(back):
        x0 = 4 + 5 * i
        assert g[25:35, x0 + 5:x0 + 15].min() > 200
    assert oct(path.stat().st_mode & 0o777) != oct(0o600)  # the mode open() would give


def test_video_odd_size_is_padded_and_grey_accepted(tmp_path):
    grey = [f[:47, :65, 1].copy() for f in _frames(4)]
    path = tmp_path / "odd.mp4"
    with FrameWriter(path) as writer:
        for f in grey:
            writer.write(f)
    count, back = _read_video(path)
    assert count == 4 and back[0].shape == (48, 66, 3)
    for f, g in zip(grey, back):
        assert np.mean(np.abs(g[:47, :65, 1].astype(int) - f)) < 6.0


def test_failure_leaves_nothing_under_the_final_name(tmp_path):
    path = tmp_path / "out.mp4"
    path.write_bytes(b"old video")
    with pytest.raises(RuntimeError, match="boom"):
        with FrameWriter(path) as writer:
            for f in _frames(3):
                writer.write(f)
            raise RuntimeError("boom")
    assert path.read_bytes() == b"old video"  # the old file is untouched
    assert _leftovers(tmp_path) == []


def test_frame_size_change_is_an_error(tmp_path):
    path = tmp_path / "out.mp4"
    with pytest.raises(HiatrackError, match=r"frame 1 is 32x32, the video 96x64"):
        with FrameWriter(path) as writer:
            writer.write(_frames(1)[0])
            writer.write(np.zeros((32, 32, 3), np.uint8))
    assert not path.exists() and _leftovers(tmp_path) == []


def test_writer_that_cannot_open_is_an_error(tmp_path):
    with pytest.raises(HiatrackError, match="cannot open a video writer"):
        VideoFileWriter(tmp_path / "x.mp4", fourcc="ZZZZ", size=(64, 48))
    assert os.listdir(tmp_path) == []
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(HiatrackError, match="cannot write a video here"):
        FrameWriter(blocker / "x.mp4")
    with pytest.raises(HiatrackError, match="no video codec"):
        VideoFileWriter(tmp_path / "x.webm")
    with pytest.raises(HiatrackError, match="uint8"):
        with FrameWriter(tmp_path / "y.mp4") as writer:
            writer.write(np.zeros((8, 8), np.float32))
    assert sorted(os.listdir(tmp_path)) == ["file"]


def test_no_frames_no_file(tmp_path):
    with FrameWriter(tmp_path / "empty.mp4") as writer:
        pass
    assert writer.close() is None
    assert os.listdir(tmp_path) == []


def test_png_frames_are_bit_exact(tmp_path):
    from hiatrack.io.frames import read_image

    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (37, 51, 3), dtype=np.uint8) for _ in range(5)]
    frames += [rng.integers(0, 256, (37, 51), dtype=np.uint8) for _ in range(3)]
    frames += [rng.integers(0, 65536, (37, 51), dtype=np.uint16) for _ in range(2)]
    folder = tmp_path / "frames"
    with FrameWriter(folder) as writer:
        assert writer.kind == "frames"
        for f in frames:
            writer.write(f)
    names = sorted(os.listdir(folder))
    assert names == [f"{i:06d}.png" for i in range(10)]
    for name, f in zip(names, frames):
        g = read_image(folder / name)
        assert g.dtype == f.dtype and np.array_equal(g, f)


def test_png_folder_start_and_errors(tmp_path):
    writer = PngFolderWriter(tmp_path / "f", start=7)
    assert writer.write(np.zeros((4, 4), np.uint8)).name == "000007.png"
    with pytest.raises(HiatrackError, match="uint8 or uint16"):
        writer.write(np.zeros((4, 4), np.float64))
    (tmp_path / "plain").write_text("x")
    with pytest.raises(HiatrackError, match="not a folder"):
        FrameWriter(tmp_path / "plain")
