"""Background subtraction (hiatrack.imaging.foreground): synthetic images with
known silhouettes, and the bundled recordings against their exact
synthesized ground truth."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import cv2
import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.imaging.foreground import (
    Foreground,
    ForegroundConfig,
    estimate_background,
    sample_frame_indices,
    subtract_background,
)

H, W = 120, 160
#: Rec. 601 luma weights in BGR order (what cv2.COLOR_BGR2GRAY uses).
LUMA_BGR = np.array([0.114, 0.587, 0.299])
#: A colour change of zero luma: blue and red up, green down.
HUE_SHIFT_BGR = np.array([60.0, -30.0, 0.0])
HUE_SHIFT_BGR[2] = -(LUMA_BGR[:2] @ HUE_SHIFT_BGR[:2]) / LUMA_BGR[2]


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.count_nonzero(a & b) / max(np.count_nonzero(a | b), 1))


def textured(rng, low=40.0, high=190.0, shape=(H, W)) -> np.ndarray:
    """(H, W, 3) float64 background: smooth colour blotches plus fine texture."""
    h, w = shape
    coarse = rng.uniform(low, high, (h // 8 + 2, w // 8 + 2, 3))
    smooth = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(smooth + rng.uniform(-10, 10, (h, w, 3)), low, high)


def disc(cx, cy, r, shape=(H, W)) -> np.ndarray:
    """(H, W) bool: pixels whose centre lies within r of (cx, cy)."""
    y, x = np.mgrid[: shape[0], : shape[1]]
    return (x - cx) ** 2 + (y - cy) ** 2 <= r * r


def render(scene, *, rng, noise=2.0, blur=0.7, gain=1.0) -> np.ndarray:
    """The fixtures' pipeline on a pixel-centre scene: optical blur, lighting
    gain, Gaussian noise, rounding to uint8."""
    img = cv2.GaussianBlur(scene, (0, 0), blur) if blur else scene
    img = img * np.asarray(gain, float)
    if noise:
        img = img + rng.normal(0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def blurred(scene, blur=0.7) -> np.ndarray:
    return np.clip(np.rint(cv2.GaussianBlur(scene, (0, 0), blur)), 0, 255).astype(np.uint8)


# ---------------------------------------------------------------- synthetic images


@pytest.mark.parametrize("kind", ["flat", "textured"])
def test_colour_blob_of_equal_brightness_is_found(kind):
    rng = np.random.default_rng(1)
    scene = np.full((H, W, 3), 128.0) if kind == "flat" else textured(rng)
    blob = disc(70.3, 55.6, 18)
    scene_with = scene.copy()
    scene_with[blob] += HUE_SHIFT_BGR
    image, background = render(scene_with, rng=rng), blurred(scene)
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).astype(float)
    grey_bg = cv2.cvtColor(background, cv2.COLOR_BGR2GRAY).astype(float)
    assert abs(np.mean(grey[blob] - grey_bg[blob])) < 1.0  # equal brightness indeed

    fg = subtract_background(image, background)

    assert isinstance(fg, Foreground) and fg.status == "ok"
    assert iou(fg.mask, blob) >= 0.95
    if kind == "flat":
        # Brightness alone does not see it: the colour is what counts.
        grey_fg = subtract_background(
            cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), cv2.cvtColor(background, cv2.COLOR_BGR2GRAY)
        )
        assert np.count_nonzero(grey_fg.mask) < 0.05 * np.count_nonzero(blob)


@pytest.mark.parametrize("sigma", [1.0, 2.0, 4.0, 8.0])
def test_noise_alone_gives_no_foreground_and_its_sigma(sigma):
    rng = np.random.default_rng(int(sigma * 10))
    scene = np.rint(textured(rng))
    background = scene.astype(np.uint8)
    image = render(scene, rng=rng, noise=sigma, blur=0)

    fg = subtract_background(image, background)

    assert np.count_nonzero(fg.mask) <= 1e-3 * H * W
    # Rounding to integers adds a uniform error of variance 1/12.
    expected = np.sqrt(sigma**2 + 1 / 12)
    np.testing.assert_allclose(fg.noise_sigma, expected, rtol=0.08)
    np.testing.assert_allclose(fg.gain, 1.0, atol=0.01)
    assert fg.difference.dtype == np.float32 and fg.difference.shape == (H, W)
    # The score is in noise sigma: E[d^2] = 1 for Gaussian noise.
    assert 0.8 < np.mean(np.square(fg.difference)) < 1.25


@pytest.mark.parametrize("gain", [0.85, 1.15, (0.9, 1.0, 1.12)])
def test_global_lighting_change_is_compensated(gain):
    rng = np.random.default_rng(3)
    scene = textured(rng, 40, 235)  # bright parts saturate at 1.15
    background = blurred(scene)
    image = render(scene, rng=rng, gain=gain)

    fg = subtract_background(image, background)
    plain = subtract_background(image, background, ForegroundConfig(compensate_lighting=False))

    assert np.count_nonzero(fg.mask) <= 1e-3 * H * W
    np.testing.assert_allclose(fg.gain, np.broadcast_to(gain, 3), atol=0.01)
    # Without it the change swamps the noise estimate (the test can fail).
    np.testing.assert_array_equal(plain.gain, 1.0)
    assert np.max(plain.noise_sigma) > 5 * np.max(fg.noise_sigma)

    blob = disc(90, 60, 15)
    scene_with = scene.copy()
    scene_with[blob] += (30, 0, -30)  # a moderate change of hue
    image = render(scene_with, rng=rng, gain=gain)
    assert iou(subtract_background(image, background).mask, blob) >= 0.95
    plain = subtract_background(image, background, ForegroundConfig(compensate_lighting=False))
    assert iou(plain.mask, blob) < 0.9, iou(plain.mask, blob)


def test_small_noise_blobs_are_removed():
    rng = np.random.default_rng(4)
    scene = textured(rng)
    background = blurred(scene)
    person = disc(50, 60, 14)
    scene_with = scene.copy()
    scene_with[person] = (30, 200, 220)
    # Single-pixel spikes, 2 x 2 specks (both removed by the opening) and
    # 5 x 5 squares (25 px: survive the opening, dropped by min_area 30).
    for x, y in [(100, 10), (120, 30), (140, 100), (110, 110), (95, 80), (150, 60)]:
        scene_with[y, x] += 90
    for x, y in [(100, 50), (130, 70), (10, 10), (20, 100)]:
        scene_with[y : y + 2, x : x + 2] = 250
    for x, y in [(120, 90), (135, 15), (15, 40)]:
        scene_with[y : y + 5, x : x + 5] = (250, 20, 250)
    image = render(scene_with, rng=rng)

    fg = subtract_background(image, background)
    raw = subtract_background(
        image, background, ForegroundConfig(open_radius=0, close_radius=0, min_area=0)
    )

    n_regions, _ = cv2.connectedComponents(fg.mask.view(np.uint8), connectivity=8)
    assert n_regions - 1 == 1
    assert iou(fg.mask, person) >= 0.95
    n_raw, _ = cv2.connectedComponents(raw.mask.view(np.uint8), connectivity=8)
    assert n_raw - 1 >= 1 + 6 + 4 + 3  # without the clean-up they are all there
    only_area = subtract_background(image, background, ForegroundConfig(min_area=0))
    n_open, _ = cv2.connectedComponents(only_area.mask.view(np.uint8), connectivity=8)
    assert n_open - 1 == 1 + 3  # the opening removes spikes and specks, not the squares


def test_boundary_follows_the_pixel_centre_rule():
    """A blurred edge: the mask is the pixel-centre raster of the disc, not
    the blur's footprint."""
    rng = np.random.default_rng(5)
    scene = np.full((H, W, 3), (90.0, 110.0, 120.0))
    for cx, cy, r in [(40.25, 60.5, 25.3), (115.7, 55.2, 19.6)]:
        truth = disc(cx, cy, r)
        scene_with = scene.copy()
        scene_with[truth] = (40, 170, 60)
        image, background = render(scene_with, rng=rng), blurred(scene)

        fg = subtract_background(image, background)
        fat = subtract_background(image, background, ForegroundConfig(boundary_fraction=0.0))

        assert iou(fg.mask, truth) >= 0.97
        assert abs(np.count_nonzero(fg.mask) - np.count_nonzero(truth)) <= 0.03 * truth.sum()
        assert np.count_nonzero(fat.mask) > 1.05 * truth.sum()


def test_fill_holes():
    rng = np.random.default_rng(6)
    scene = textured(rng)
    ring = disc(80, 60, 25) & ~disc(80, 60, 10)
    hole = disc(80, 60, 10)
    scene_with = scene.copy()
    scene_with[ring] = (20, 220, 230)
    image, background = render(scene_with, rng=rng), blurred(scene)

    kept = subtract_background(image, background).mask
    filled = subtract_background(image, background, ForegroundConfig(fill_holes=True)).mask
    too_big = ForegroundConfig(fill_holes=True, max_hole_area=int(hole.sum()) // 2)
    limited = subtract_background(image, background, too_big).mask

    assert np.count_nonzero(kept & hole) < 0.05 * hole.sum()
    assert iou(filled, ring | hole) >= 0.97
    np.testing.assert_array_equal(limited, kept)
    # Only the enclosed hole changed, never the outside background.
    np.testing.assert_array_equal(filled & ~(ring | hole), kept & ~(ring | hole))


def test_grey_images():
    rng = np.random.default_rng(7)
    scene = textured(rng)[:, :, 1]
    blob = disc(60, 70, 16)
    scene_with = scene.copy()
    scene_with[blob] = 230
    fg = subtract_background(render(scene_with, rng=rng), blurred(scene))
    assert fg.mask.shape == (H, W) and fg.noise_sigma.shape == (1,) and fg.gain.shape == (1,)
    assert iou(fg.mask, blob) >= 0.95


def test_degenerate_inputs_give_results():
    rng = np.random.default_rng(8)
    background = blurred(textured(rng))
    same = subtract_background(background, background)
    assert not same.mask.any() and same.status == "ok"
    np.testing.assert_array_equal(same.difference, 0.0)
    assert np.all(same.noise_sigma > 0)
    # The threshold then rests on min_threshold (grey levels).
    assert same.threshold == pytest.approx(8.0 / same.noise_sigma[0])

    black = np.zeros((H, W, 3), np.uint8)
    scene = np.zeros((H, W, 3))
    scene[disc(80, 60, 20)] = (100, 180, 60)
    dark = subtract_background(render(scene, rng=rng), black)
    assert dark.status == "uncompensated"
    np.testing.assert_array_equal(dark.gain, 1.0)
    assert iou(dark.mask, disc(80, 60, 20)) >= 0.95

    tiny = subtract_background(np.full((3, 4, 3), 7, np.uint8), np.zeros((3, 4, 3), np.uint8))
    assert tiny.mask.shape == (3, 4)


def test_result_is_read_only():
    rng = np.random.default_rng(9)
    background = blurred(textured(rng))
    fg = subtract_background(render(textured(rng), rng=rng), background)
    for name in ("mask", "difference", "noise_sigma", "gain"):
        with pytest.raises(ValueError):
            getattr(fg, name)[0] = 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        fg.threshold = 1.0


@pytest.mark.parametrize(
    "image_shape, background_shape",
    [((H, W, 3), (H + 1, W, 3)), ((H, W, 3), (H, W - 1, 3)), ((H, W), (H, W, 3)),
     ((H, W, 3), (H, W))],
)
def test_shape_mismatch_raises(image_shape, background_shape):
    with pytest.raises(HiatrackError, match="same shape"):
        subtract_background(np.zeros(image_shape, np.uint8), np.zeros(background_shape, np.uint8))


@pytest.mark.parametrize(
    "image",
    [np.zeros((H, W, 3), np.float32), np.zeros((H, W, 4), np.uint8), np.zeros((H,), np.uint8),
     np.zeros((0, W, 3), np.uint8)],
)
def test_bad_image_raises(image):
    with pytest.raises(HiatrackError, match="image"):
        subtract_background(image, np.zeros((H, W, 3), np.uint8))


@pytest.mark.parametrize(
    "field, value",
    [("threshold_sigma", 0.0), ("threshold_sigma", -1.0), ("threshold_sigma", float("nan")),
     ("threshold_sigma", "5"), ("threshold_sigma", True), ("min_threshold", -0.5),
     ("min_threshold", float("inf")), ("boundary_fraction", 1.0), ("boundary_fraction", -0.1),
     ("open_radius", -1), ("open_radius", 1.5), ("open_radius", True), ("close_radius", -2),
     ("min_area", -3), ("min_area", None), ("max_hole_area", -1), ("fill_holes", 1),
     ("compensate_lighting", "yes")],
)
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(HiatrackError, match=field):
        ForegroundConfig(**{field: value})


def test_config_is_frozen_and_replaceable():
    config = ForegroundConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.min_area = 3
    assert dataclasses.replace(config, min_area=3).min_area == 3
    with pytest.raises(HiatrackError, match="min_area"):
        dataclasses.replace(config, min_area=-3)
    with pytest.raises(HiatrackError, match="ForegroundConfig"):
        subtract_background(np.zeros((4, 4), np.uint8), np.zeros((4, 4), np.uint8), {"k": 5})


# ---------------------------------------------------------------- frame sampling


def test_sample_frame_indices_brute_force():
    for n_frames in range(1, 41):
        for n_samples in range(1, 46):
            idx = sample_frame_indices(n_frames, n_samples)
            n = min(n_frames, n_samples)
            assert idx.dtype == np.int64 and idx.shape == (n,)
            assert np.all(np.diff(idx) > 0) and idx[0] >= 0 and idx[-1] < n_frames
            # Frame k spans [k, k + 1): each index holds the middle of its
            # stretch [i n_frames / n, (i + 1) n_frames / n).
            middle = (np.arange(n) + 0.5) * n_frames / n
            assert np.all(idx <= middle) and np.all(middle < idx + 1)
            if n_samples >= n_frames:
                np.testing.assert_array_equal(idx, np.arange(n_frames))
    np.testing.assert_array_equal(sample_frame_indices(30, 3), [5, 15, 25])
    np.testing.assert_array_equal(sample_frame_indices(7, 1), [3])


@pytest.mark.parametrize("args", [(0, 3), (5, 0), (-1, 2), (5, 2.0), (True, 2), (5, None)])
def test_sample_frame_indices_rejects_bad_counts(args):
    with pytest.raises(HiatrackError):
        sample_frame_indices(*args)


# ---------------------------------------------------------------- background estimation


def moving_blob_frames(rng, n_frames=9, noise=0.0):
    scene = np.rint(textured(rng))
    frames, masks = [], []
    for t in range(n_frames):
        blob = disc(12 + 17 * t, 60 + 3 * np.sin(t), 9)
        s = scene.copy()
        s[blob] = (240, 30, 200)
        frames.append(render(s, rng=rng, noise=noise, blur=0))
        masks.append(blob)
    return scene.astype(np.uint8), np.stack(frames), np.stack(masks)


class LazyFrames(Sequence):
    """A sequence that records which frames were read."""

    def __init__(self, frames):
        self.frames, self.read = frames, []

    def __len__(self):
        return len(self.frames)

    def __getitem__(self, i):
        self.read.append(i)
        return self.frames[i]


def test_estimate_background_recovers_it_when_the_blob_moves():
    rng = np.random.default_rng(10)
    scene, frames, masks = moving_blob_frames(rng)
    assert masks.sum(0).max() < len(frames) / 2  # every pixel free in most frames
    np.testing.assert_array_equal(estimate_background(frames), scene)
    np.testing.assert_array_equal(estimate_background(list(frames)), scene)

    scene, frames, masks = moving_blob_frames(rng, noise=2.0)
    estimate = estimate_background(frames)
    assert estimate.shape == scene.shape and estimate.dtype == np.uint8
    # Median of 9 samples of noise 2: sigma about 1.2533 * 2 / 3 = 0.84.
    assert np.mean(np.abs(estimate.astype(float) - scene)) < 1.0
    for t in (0, 4, 8):
        assert iou(subtract_background(frames[t], estimate).mask, masks[t]) >= 0.95


def test_estimate_background_is_the_median_of_the_sample():
    rng = np.random.default_rng(11)
    frames = rng.integers(0, 256, (12, 5, 6, 3), dtype=np.uint8)
    for n_samples in (1, 2, 3, 4, 7, 12, 50, None):
        idx = sample_frame_indices(12, 12 if n_samples is None else n_samples)
        expected = np.floor(np.median(frames[idx].astype(float), axis=0) + 0.5)
        np.testing.assert_array_equal(estimate_background(frames, n_samples=n_samples), expected)
    grey = frames[:, :, :, 0]
    expected = np.floor(np.median(grey[sample_frame_indices(12, 5)], axis=0) + 0.5)
    np.testing.assert_array_equal(estimate_background(grey, n_samples=5), expected)
    lazy = LazyFrames(list(frames))
    estimate_background(lazy, n_samples=4)
    assert sorted(lazy.read) == sample_frame_indices(12, 4).tolist()


@pytest.mark.parametrize(
    "frames, match",
    [([], "empty"), (np.zeros((4, 5), np.uint8), "shape"),
     ([np.zeros((4, 5, 3), np.uint8), np.zeros((4, 6, 3), np.uint8)], "shape"),
     ([np.zeros((4, 5, 3), np.float64)], "uint8"), ("frames", "array or a sequence")],
)
def test_estimate_background_rejects_bad_frames(frames, match):
    with pytest.raises(HiatrackError, match=match):
        estimate_background(frames, n_samples=None)


# ---------------------------------------------------------------- bundled recordings

#: Frames evaluated per recording (x 4 cameras).
N_EVAL_FRAMES = 4
_cache: dict = {}


def evaluation_views(rec):
    """[(t, camera, image, truth mask)] on a sample of frames, cached."""
    if rec.name not in _cache:
        views = []
        for t in sample_frame_indices(rec.n_frames, N_EVAL_FRAMES):
            for view in rec.truth(int(t)):
                views.append((int(t), view.camera, rec.frame(view.camera, int(t)), view.labels > 0))
        _cache[rec.name] = views
    return _cache[rec.name]


class CameraFrames(Sequence):
    """One camera's frames of a recording, read when indexed."""

    def __init__(self, rec, camera):
        self.rec, self.camera = rec, camera

    def __len__(self):
        return self.rec.n_frames

    def __getitem__(self, t):
        return self.rec.frame(self.camera, t)


def estimated_backgrounds(rec):
    """{camera: temporal median of the default sample of the recording's frames}."""
    key = (rec.name, "backgrounds")
    if key not in _cache:
        _cache[key] = {c: estimate_background(CameraFrames(rec, c)) for c in rec.backgrounds}
    return _cache[key]


def test_foreground_iou_with_bundled_background(recording):
    ious = [
        iou(subtract_background(image, recording.backgrounds[camera]).mask, truth)
        for _, camera, image, truth in evaluation_views(recording)
    ]
    assert np.mean(ious) >= 0.9, ious
    assert np.min(ious) >= 0.8, ious


@pytest.mark.parametrize("gain", [0.85, 1.15])
def test_foreground_iou_under_a_lighting_change(recording, gain):
    ious = []
    for _, camera, image, truth in evaluation_views(recording):
        changed = np.clip(np.rint(image * gain), 0, 255).astype(np.uint8)
        fg = subtract_background(changed, recording.backgrounds[camera])
        np.testing.assert_allclose(fg.gain, gain, atol=0.01)
        ious.append(iou(fg.mask, truth))
    assert np.mean(ious) >= 0.9, ious


def _estimated_figures(rec):
    """Mean IoU with the estimated backgrounds, the best a perfect subtraction
    could reach with them (truth outside the pixels where the estimate is not
    the empty room), and the IoU restricted to those clean pixels."""
    backgrounds = estimated_backgrounds(rec)
    ious, ceilings, clean_ious = [], [], []
    for _, camera, image, truth in evaluation_views(rec):
        estimate = backgrounds[camera]
        wrong = np.abs(estimate.astype(int) - rec.backgrounds[camera]).max(axis=2) > 12
        wrong = cv2.dilate(wrong.view(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
        mask = subtract_background(image, estimate).mask
        ious.append(iou(mask, truth))
        ceilings.append(iou(truth & ~wrong, truth))
        clean_ious.append(iou(mask & ~wrong, truth & ~wrong))
    return np.mean(ious), np.mean(ceilings), np.mean(clean_ious)


def test_foreground_iou_with_estimated_background(recording):
    """The temporal median holds the people wherever they stay more than half
    the time: in two-elbow-rotation and handshake they stand still (only the
    arms move), in turn-walk the walker covers about 20-60 % of the silhouette
    pixels for more than half of the 1.2 s. So the bound is what the data
    allow: a perfect subtraction against the estimate (``ceiling``), and, where
    the estimate is the empty room, the quality of the bundled background."""
    mean_iou, ceiling, clean_iou = _estimated_figures(recording)
    assert mean_iou >= ceiling - 0.03, (mean_iou, ceiling)
    if recording.name == "turn-walk":  # the one where people move
        assert mean_iou >= 0.7, mean_iou
        assert clean_iou >= 0.9, clean_iou
    else:
        assert ceiling < 0.2, ceiling  # the people are in the estimate


@pytest.mark.xfail(reason="the issue's 0.8 with an estimated background: the temporal median "
                          "of these recordings contains the people (see above)")
def test_issue_target_with_estimated_background(recording):
    mean_iou, _, _ = _estimated_figures(recording)
    assert mean_iou >= 0.8
