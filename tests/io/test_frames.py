"""Tests of image folders and videos (hiatrack.io.frames) and atomic writes
(hiatrack.io.atomic)."""

from __future__ import annotations

import os
import stat

import cv2
import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import (
    atomic_path,
    write_bytes_atomic,
    write_text_atomic,
    write_texts_atomic,
)
from hiatrack.io.frames import (
    FrameSource,
    camera_sources,
    natural_key,
    read_image,
    write_image,
)

VIDEO_LEVELS = (0, 50, 100, 150, 200)


# -- helpers ------------------------------------------------------------------
def gradient_image(seed, shape=(12, 16, 3), dtype=np.uint8):
    rng = np.random.default_rng(seed)
    high = np.iinfo(dtype).max
    return rng.integers(0, high, size=shape, endpoint=True, dtype=dtype)


def make_image_folder(folder, stems, ext=".png", seed=0):
    folder.mkdir(parents=True, exist_ok=True)
    images = {}
    for i, stem in enumerate(stems):
        img = gradient_image(seed + i)
        assert cv2.imwrite(str(folder / f"{stem}{ext}"), img)
        images[stem] = img
    return images


def make_video(path, levels=VIDEO_LEVELS, size=(64, 48)):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, size)
    assert writer.isOpened()
    for level in levels:
        writer.write(np.full((size[1], size[0], 3), level, np.uint8))
    writer.release()
    assert path.stat().st_size > 0
    return path


def files_in(folder):
    return sorted(p.name for p in folder.iterdir())


# -- natural_key ---------------------------------------------------------------------
def test_natural_key_orders_numbers_by_value():
    names = ["10.png", "2.png", "1.png", "0.png", "100.png", "20.png"]
    assert sorted(names, key=natural_key) == ["0.png", "1.png", "2.png", "10.png", "20.png",
                                              "100.png"]
    assert sorted(["frame_10_b.png", "frame_9_b.png", "frame_9_a.png"], key=natural_key) == [
        "frame_9_a.png", "frame_9_b.png", "frame_10_b.png"]
    # plain string sorting would get these wrong
    assert sorted(["10.png", "2.png"]) == ["10.png", "2.png"]


def test_natural_key_is_case_insensitive_and_total():
    assert sorted(["b.png", "A.png", "C.png", "a.png"], key=natural_key)[2:] == [
        "b.png", "C.png"]
    assert natural_key("Frame10.PNG") == natural_key("frame10.png")
    assert sorted(["IMG10.png", "img2.png"], key=natural_key) == ["img2.png", "IMG10.png"]
    # names mixing leading digits and letters compare without a TypeError
    mixed = ["b10", "a", "10", "2", "b2", "", "x1y2", "x1y10"]
    assert sorted(mixed, key=natural_key) == ["", "2", "10", "a", "b2", "b10", "x1y2", "x1y10"]


# -- camera_sources ------------------------------------------------------------------
def test_camera_sources_finds_folders_and_videos_in_natural_order(tmp_path):
    make_image_folder(tmp_path / "cam10", ["0", "1"])
    make_image_folder(tmp_path / "cam2", ["10", "2", "1"])
    make_video(tmp_path / "cam3.mp4")
    make_video(tmp_path / "cam1.AVI")  # suffixes are case-insensitive
    # things that are not cameras
    make_image_folder(tmp_path / ".hidden", ["0"])
    make_video(tmp_path / ".cam0.mp4")
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "calibration.toml").write_text("")
    (tmp_path / "empty").mkdir()
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "readme.txt").write_text("x")
    # noise inside a camera folder
    (tmp_path / "cam2" / "readme.txt").write_text("x")
    (tmp_path / "cam2" / ".5.png").write_bytes(b"")
    (tmp_path / "cam2" / "sub").mkdir()
    assert cv2.imwrite(str(tmp_path / "cam2" / "sub" / "7.png"), gradient_image(0))

    sources = camera_sources(tmp_path)
    assert list(sources) == ["cam1", "cam2", "cam3", "cam10"]
    cam2 = sources["cam2"]
    assert cam2.name == "cam2" and cam2.video is None
    assert [p.name for p in cam2.paths] == ["1.png", "2.png", "10.png"]
    assert cam2.keys() == ["1", "2", "10"]
    assert cam2.location == tmp_path / "cam2"
    assert sources["cam3"].video == tmp_path / "cam3.mp4"
    assert sources["cam3"].paths == ()
    assert sources["cam3"].location == tmp_path / "cam3.mp4"
    assert sources["cam1"].video == tmp_path / "cam1.AVI"


def test_camera_sources_image_types(tmp_path):
    folder = tmp_path / "cam"
    folder.mkdir()
    img = gradient_image(1)
    for name in ("0.png", "1.JPG", "2.bmp", "3.tif", "4.jpeg", "5.TIFF"):
        assert cv2.imwrite(str(folder / name.lower()), img)
        if name != name.lower():
            os.rename(folder / name.lower(), folder / name)
    (folder / "6.json").write_text("{}")
    (folder / "7.mp4").write_bytes(b"")
    src = camera_sources(tmp_path)["cam"]
    assert src.keys() == ["0", "1", "2", "3", "4", "5"]


def test_duplicate_stems_in_one_folder_are_an_error(tmp_path):
    make_image_folder(tmp_path / "cam", ["000", "002"], ext=".png")
    make_image_folder(tmp_path / "cam", ["001"], ext=".png")
    make_image_folder(tmp_path / "cam", ["001"], ext=".jpg")
    with pytest.raises(HiatrackError) as info:
        camera_sources(tmp_path)
    assert "'001'" in str(info.value) and str(tmp_path / "cam") in str(info.value)


def test_camera_both_folder_and_video_is_an_error(tmp_path):
    make_image_folder(tmp_path / "cam1", ["0"])
    make_video(tmp_path / "cam1.mp4")
    with pytest.raises(HiatrackError, match="both a folder and a video") as info:
        camera_sources(tmp_path)
    assert "'cam1'" in str(info.value)


def test_two_videos_of_one_camera_are_an_error(tmp_path):
    make_video(tmp_path / "cam1.mp4")
    make_video(tmp_path / "cam1.avi")
    with pytest.raises(HiatrackError) as info:
        camera_sources(tmp_path)
    assert "'cam1'" in str(info.value)


def test_camera_sources_of_an_empty_folder(tmp_path):
    assert camera_sources(tmp_path) == {}


# -- FrameSource over images ----------------------------------------------------------
def test_image_folder_frames(tmp_path):
    images = make_image_folder(tmp_path / "cam", ["10", "9", "0001"])
    src = camera_sources(tmp_path)["cam"]
    assert src.keys() == ["0001", "9", "10"]
    assert src.frame_count() == 3
    got = list(src.iter_frames())
    assert [k for k, _, _ in got] == ["0001", "9", "10"]
    for key, label, img in got:
        assert label == str(tmp_path / "cam" / f"{key}.png")
        np.testing.assert_array_equal(img, images[key])
    np.testing.assert_array_equal(src.read("9"), images["9"])
    grey = src.read("9", grayscale=True)
    assert grey.shape == images["9"].shape[:2]
    np.testing.assert_array_equal(
        grey, cv2.imread(str(tmp_path / "cam" / "9.png"), cv2.IMREAD_GRAYSCALE))
    assert all(img.ndim == 2 for _, _, img in src.iter_frames(grayscale=True))
    with pytest.raises(HiatrackError, match="'11'"):
        src.read("11")


def test_iter_frames_skips_bad_images_and_reports_them(tmp_path):
    images = make_image_folder(tmp_path / "cam", ["0", "2"])
    bad = tmp_path / "cam" / "1.png"
    bad.write_bytes(b"this is not a png at all")
    src = camera_sources(tmp_path)["cam"]
    assert src.keys() == ["0", "1", "2"]
    reports = []
    got = list(src.iter_frames(skip_bad=True, on_bad=lambda label, msg: reports.append(
        (label, msg))))
    assert [k for k, _, _ in got] == ["0", "2"]
    np.testing.assert_array_equal(got[1][2], images["2"])
    assert len(reports) == 1
    assert reports[0][0] == str(bad)
    assert str(bad) in reports[0][1] and "cannot read image" in reports[0][1]
    # without a callback it still skips
    assert [k for k, _, _ in src.iter_frames(skip_bad=True)] == ["0", "2"]
    # and without skip_bad the error names the file
    with pytest.raises(HiatrackError) as info:
        list(src.iter_frames())
    assert str(bad) in str(info.value)


# -- FrameSource over a video ------------------------------------------------------------
def test_video_frames(tmp_path):
    video = make_video(tmp_path / "cam.mp4")
    src = camera_sources(tmp_path)["cam"]
    assert src.video == video
    assert src.frame_count() == 5
    assert src.keys() == ["000000", "000001", "000002", "000003", "000004"]
    got = list(src.iter_frames())
    assert [k for k, _, _ in got] == src.keys()
    for i, (_, label, img) in enumerate(got):
        assert label == f"{video}#{i}"
        assert img.shape == (48, 64, 3) and img.dtype == np.uint8
        # lossy codec: the flat level comes back to within a few grey levels
        assert abs(float(img.mean()) - VIDEO_LEVELS[i]) < 8
    frame = src.read("000003")
    assert abs(float(frame.mean()) - VIDEO_LEVELS[3]) < 8
    np.testing.assert_array_equal(frame, got[3][2])
    grey = list(src.iter_frames(grayscale=True))
    assert all(img.shape == (48, 64) for _, _, img in grey)
    assert abs(float(src.read("000004", grayscale=True).mean()) - VIDEO_LEVELS[4]) < 8
    with pytest.raises(HiatrackError, match="'000005'"):
        src.read("000005")
    with pytest.raises(HiatrackError, match="'3'"):
        src.read("3")


def test_unreadable_video_is_an_error_naming_it(tmp_path):
    bad = tmp_path / "cam.mp4"
    bad.write_bytes(b"\x00garbage" * 100)
    src = FrameSource("cam", video=bad)
    for call in (src.frame_count, src.keys, lambda: list(src.iter_frames())):
        with pytest.raises(HiatrackError) as info:
            call()
        assert str(bad) in str(info.value)


def test_frame_source_defaults():
    src = FrameSource("cam")
    assert src.keys() == [] and src.frame_count() == 0
    assert list(src.iter_frames()) == []


# -- read_image / write_image ------------------------------------------------------------
def test_read_image_errors_name_the_path(tmp_path):
    missing = tmp_path / "missing.png"
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    garbage = tmp_path / "garbage.png"
    garbage.write_bytes(np.random.default_rng(0).integers(0, 256, 1000, dtype=np.uint8)
                        .tobytes())
    truncated = tmp_path / "truncated.png"
    ok, buf = cv2.imencode(".png", gradient_image(3))
    truncated.write_bytes(buf.tobytes()[:40])
    for path in (missing, empty, garbage, truncated, tmp_path):
        with pytest.raises(HiatrackError) as info:
            read_image(path)
        assert str(path) in str(info.value)
        assert "cannot read image" in str(info.value)


@pytest.mark.parametrize(
    "shape, dtype",
    [((12, 16, 3), np.uint8), ((12, 16), np.uint8), ((9, 7, 3), np.uint16), ((9, 7), np.uint16),
     ((5, 6, 4), np.uint8)],
)
def test_png_round_trip_is_exact(tmp_path, shape, dtype):
    img = gradient_image(4, shape, dtype)
    path = tmp_path / "out" / "frame.png"
    write_image(path, img)
    back = read_image(path)
    assert back.dtype == dtype and back.shape == shape
    np.testing.assert_array_equal(back, img)
    assert files_in(path.parent) == ["frame.png"]


def test_read_image_grayscale_of_a_colour_image(tmp_path):
    img = gradient_image(5)
    path = tmp_path / "c.png"
    write_image(path, img)
    grey = read_image(path, grayscale=True)
    assert grey.ndim == 2
    np.testing.assert_array_equal(grey, cv2.imread(str(path), cv2.IMREAD_GRAYSCALE))


def test_jpeg_round_trip_is_close_and_quality_matters(tmp_path):
    u, v = np.meshgrid(np.arange(64), np.arange(48))
    img = np.stack([u * 4, v * 5, (u + v) * 2], axis=-1).astype(np.uint8)
    write_image(tmp_path / "hi.jpg", img, jpeg_quality=98)
    write_image(tmp_path / "lo.JPEG", img, jpeg_quality=10)
    hi, lo = read_image(tmp_path / "hi.jpg"), read_image(tmp_path / "lo.JPEG")
    err_hi = np.abs(hi.astype(int) - img).mean()
    err_lo = np.abs(lo.astype(int) - img).mean()
    assert err_hi < 2.0
    assert err_lo > err_hi
    assert (tmp_path / "lo.JPEG").stat().st_size < (tmp_path / "hi.jpg").stat().st_size


def test_image_path_with_unicode_characters(tmp_path):
    img = gradient_image(6)
    path = tmp_path / "kamera é" / "bild ü.png"
    write_image(path, img)
    np.testing.assert_array_equal(read_image(path), img)


def test_write_image_with_unknown_suffix_is_a_hiatrack_error(tmp_path):
    path = tmp_path / "frame.xyz"
    with pytest.raises(HiatrackError) as info:
        write_image(path, gradient_image(7))
    assert str(path) in str(info.value)
    assert files_in(tmp_path) == []


# -- atomic writes -------------------------------------------------------------------------
def test_write_text_atomic_creates_and_replaces(tmp_path):
    path = tmp_path / "a" / "b" / "out.toml"
    write_text_atomic(path, "first\n")
    assert path.read_text(encoding="utf-8") == "first\n"
    write_text_atomic(path, "second ✓\n")
    assert path.read_bytes() == "second ✓\n".encode()
    assert files_in(path.parent) == ["out.toml"]


def test_write_text_atomic_keeps_newlines_as_given(tmp_path):
    path = tmp_path / "x.txt"
    write_text_atomic(path, "a\nb\r\nc")
    assert path.read_bytes() == b"a\nb\r\nc"


def test_write_bytes_atomic(tmp_path):
    path = tmp_path / "x.bin"
    data = bytes(range(256)) * 3
    write_bytes_atomic(path, data)
    assert path.read_bytes() == data
    write_bytes_atomic(path, b"")
    assert path.read_bytes() == b""
    assert files_in(tmp_path) == ["x.bin"]


def test_atomic_path_leaves_the_old_file_on_error(tmp_path):
    path = tmp_path / "calibration.toml"
    path.write_text("old content\n")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_path(path) as tmp:
            assert tmp.parent == tmp_path and tmp != path
            tmp.write_text("half-writ")
            raise RuntimeError("boom")
    assert path.read_text() == "old content\n"
    assert files_in(tmp_path) == ["calibration.toml"]


def test_atomic_path_cleans_up_even_when_nothing_was_written(tmp_path):
    path = tmp_path / "new.toml"
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(path) as tmp:
            tmp.unlink()  # the body may remove its temporary file itself
            raise KeyboardInterrupt
    assert files_in(tmp_path) == []


def test_atomic_path_success_moves_the_file(tmp_path):
    path = tmp_path / "out.h5"
    with atomic_path(path) as tmp:
        tmp.write_bytes(b"data")
        assert not path.exists()
    assert path.read_bytes() == b"data"
    assert files_in(tmp_path) == ["out.h5"]


def test_atomic_files_get_the_usual_permissions(tmp_path):
    # a temporary file is created 0600; the finished output must be readable
    # like any file the user writes (0666 minus the umask), not private
    old = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "a.toml", "x")
        with atomic_path(tmp_path / "b.bin") as tmp:
            tmp.write_bytes(b"x")
        with open(tmp_path / "plain.txt", "w") as f:
            f.write("x")
    finally:
        os.umask(old)
    plain = stat.S_IMODE((tmp_path / "plain.txt").stat().st_mode)
    assert plain == 0o644
    assert stat.S_IMODE((tmp_path / "a.toml").stat().st_mode) == plain
    assert stat.S_IMODE((tmp_path / "b.bin").stat().st_mode) == plain


def test_write_texts_atomic_writes_all(tmp_path):
    targets = [tmp_path / "a.txt", tmp_path / "sub" / "b.txt"]
    targets[0].write_text("old")
    write_texts_atomic({targets[0]: "new 0", targets[1]: "new 1"})
    assert [t.read_text() for t in targets] == ["new 0", "new 1"]
    assert files_in(tmp_path) == ["a.txt", "sub"]


def test_write_texts_atomic_writes_none_on_failure(tmp_path):
    """If one file cannot be written, none is replaced and no temporary
    file is left behind."""
    good = tmp_path / "a.txt"
    good.write_text("old")
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where a folder should be")
    with pytest.raises(OSError):
        write_texts_atomic({good: "new", blocker / "b.txt": "new"})
    assert good.read_text() == "old"
    assert files_in(tmp_path) == ["a.txt", "blocker"]
