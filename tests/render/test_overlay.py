"""Overlay drawing (contours, label colours, skeleton, text) and the view
mosaic, against brute force and hand-computed pixels."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.body import JOINT_NAMES, PART_NAMES, default_model, rest_pose
from hiatrack.errors import HiatrackError
from hiatrack.render.mosaic import grid_shape, mosaic
from hiatrack.render.overlay import (
    LABEL_PALETTE_BGR,
    PART_COLORS_RGB,
    SKELETON_EDGES,
    contour_mask,
    draw_contours,
    draw_labels,
    draw_skeleton,
    label_contours,
    overlay_model,
    put_text,
    to_bgr,
)


def _labels(rng, shape=(30, 40)):
    """Blocky random labels: rectangles of parts over background."""
    lab = np.zeros(shape, np.int32)
    for _ in range(8):
        y, x = rng.integers(0, shape[0] - 5), rng.integers(0, shape[1] - 5)
        h, w = rng.integers(3, 12, 2)
        lab[y:y + h, x:x + w] = rng.integers(1, 12)
    return lab


def test_palette_matches_parts():
    assert PART_COLORS_RGB.shape == (len(PART_NAMES), 3)
    assert LABEL_PALETTE_BGR.shape == (len(PART_NAMES) + 1, 3)
    assert np.array_equal(LABEL_PALETTE_BGR[1:], PART_COLORS_RGB[:, ::-1])
    assert len({tuple(c) for c in PART_COLORS_RGB}) == len(PART_NAMES)  # all distinct
    names = {n for e in SKELETON_EDGES for n in e[:2]}
    assert names == set(JOINT_NAMES) and {e[2] for e in SKELETON_EDGES} <= set(PART_NAMES)


def test_to_bgr_and_inputs_untouched():
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    out = to_bgr(grey)
    assert out.shape == (3, 4, 3) and np.array_equal(out[..., 2], grey)
    bgra = np.zeros((3, 4, 4), np.uint8)
    bgra[..., 3] = 9
    assert to_bgr(bgra).shape == (3, 4, 3) and not to_bgr(bgra).any()
    before = grey.copy()
    draw_contours(grey, np.array([[0, 0]]))
    assert np.array_equal(grey, before)
    with pytest.raises(HiatrackError, match="uint8"):
        to_bgr(grey.astype(np.float32))
    with pytest.raises(HiatrackError, match="shape"):
        to_bgr(np.zeros((2, 2, 2), np.uint8))


def test_contour_points_and_mask_give_the_same_pixels():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 100, (20, 30, 3), dtype=np.uint8)
    pts = np.array([[0, 0], [29, 19], [5, 7], [31, 2], [-1, 4], [3, 25]])  # 3 off-image
    out = draw_contours(img, pts)
    changed = np.any(out != img, axis=2)
    assert np.argwhere(changed).tolist() == [[0, 0], [7, 5], [19, 29]]  # (row, col)
    assert np.all(out[changed] == 255)
    assert np.array_equal(out[~changed], img[~changed])
    mask = np.zeros((20, 30), bool)
    mask[[0, 7, 19], [0, 5, 29]] = True
    assert np.array_equal(draw_contours(img, mask), out)
    # thickness 3 = a 3 x 3 disc (cross) around each pixel
    thick = contour_mask(np.array([[10, 10]]), (20, 30), thickness=3)
    assert np.argwhere(thick).tolist() == [[9, 10], [10, 9], [10, 10], [10, 11], [11, 10]]
    assert contour_mask(np.array([[10, 10]]), (20, 30), thickness=5).sum() > 9
    red = draw_contours(img, mask, color=(0, 0, 255))
    assert red[7, 5].tolist() == [0, 0, 255]
    assert not contour_mask(np.zeros((0, 2), np.int64), (4, 4)).any()
    with pytest.raises(HiatrackError, match=r"\(N, 2\)"):
        draw_contours(img, np.zeros((3, 3), np.int64))
    with pytest.raises(HiatrackError, match="integers"):
        draw_contours(img, np.array([[1.5, 2.0]]))
    with pytest.raises(HiatrackError, match="mask has shape"):
        draw_contours(img, np.zeros((5, 5), bool))


def test_label_contours_against_brute_force():
    rng = np.random.default_rng(2)
    for _ in range(5):
        lab = _labels(rng)
        h, w = lab.shape
        for between in (True, False):
            ref_lab = lab if between else (lab > 0).astype(int)
            expected = np.zeros_like(lab, bool)
            for y in range(h):
                for x in range(w):
                    if lab[y, x] == 0:
                        continue
                    for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                        yy, xx = y + dy, x + dx
                        if 0 <= yy < h and 0 <= xx < w and ref_lab[yy, xx] != ref_lab[y, x]:
                            expected[y, x] = True
            assert np.array_equal(label_contours(lab, between_parts=between), expected)


def test_label_contours_of_touching_parts():
    lab = np.zeros((7, 9), np.uint8)
    lab[1:6, 1:4] = 3
    lab[1:6, 4:8] = 4
    c = label_contours(lab)
    assert c[3, 3] and c[3, 4]  # both sides of the part boundary
    assert not c[3, 2] and not c[3, 5]
    outline = label_contours(lab, between_parts=False)
    assert not outline[3, 3] and not outline[3, 4] and outline[3, 1] and outline[3, 7]
    with pytest.raises(HiatrackError, match="integers"):
        label_contours(lab.astype(float))


def test_draw_labels_blends_palette_colours():
    img = np.full((4, 6), 100, np.uint8)
    lab = np.zeros((4, 6), np.int64)
    lab[1, 2] = 1
    lab[2, 3] = 11
    full = draw_labels(img, lab, alpha=1.0)
    assert full[1, 2].tolist() == LABEL_PALETTE_BGR[1].tolist()
    assert full[2, 3].tolist() == LABEL_PALETTE_BGR[11].tolist()
    assert np.all(full[lab == 0] == 100)
    half = draw_labels(img, lab, alpha=0.5)
    expected = np.rint(0.5 * 100 + 0.5 * LABEL_PALETTE_BGR[1].astype(float))
    assert half[1, 2].tolist() == expected.tolist()
    assert np.array_equal(draw_labels(img, lab, alpha=0.0), to_bgr(img))
    with pytest.raises(HiatrackError, match="no palette colour"):
        draw_labels(img, lab + 20 * (lab > 0))
    with pytest.raises(HiatrackError, match="does not match"):
        draw_labels(img, lab[:3])
    with pytest.raises(HiatrackError, match="alpha"):
        draw_labels(img, lab, alpha=1.5)


def test_draw_skeleton_follows_projected_joints():
    model = default_model()
    from hiatrack.camera import Camera

    K = np.array([[300.0, 0, 159.5], [0, 300.0, 119.5], [0, 0, 1]])
    cam = Camera.look_at("C", K, [], (4000, 0, 1000), (0, 0, 1000), size=(320, 240))
    joints = cam.project(model.joints(rest_pose((0, 0, model.standing_root_z()))))
    img = np.zeros((240, 320), np.uint8)
    out = draw_skeleton(img, joints, joint_radius=0, thickness=3)
    # the midpoint of every segment is drawn, in its part's colour
    for a, b, part in SKELETON_EDGES:
        mid = np.rint((joints[JOINT_NAMES.index(a)] + joints[JOINT_NAMES.index(b)]) / 2)
        x, y = mid.astype(int)
        colour = LABEL_PALETTE_BGR[PART_NAMES.index(part) + 1].astype(int)
        patch = out[y - 1:y + 2, x - 1:x + 2].reshape(-1, 3).astype(int)
        assert np.min(np.abs(patch - colour).sum(axis=1)) < 30, (a, b)
    # nothing far from the figure
    ys, xs = np.nonzero(out.any(axis=2))
    assert xs.min() >= joints[:, 0].min() - 4 and xs.max() <= joints[:, 0].max() + 4
    assert ys.min() >= joints[:, 1].min() - 4 and ys.max() <= joints[:, 1].max() + 4
    # joints dots in white; a missing joint drops its segments
    dots = draw_skeleton(img, joints, color=(0, 0, 255))
    x, y = np.rint(joints[JOINT_NAMES.index("head")]).astype(int)
    assert dots[y, x].tolist() == [255, 255, 255]
    hidden = joints.copy()
    hidden[JOINT_NAMES.index("l_wrist")] = np.nan
    no_wrist = draw_skeleton(img, hidden, joint_radius=0, thickness=1)
    a, b = joints[JOINT_NAMES.index("l_elbow")], joints[JOINT_NAMES.index("l_wrist")]
    x, y = np.rint((a + b) / 2).astype(int)
    assert not no_wrist[y, x].any() and out[y, x].any()
    with pytest.raises(HiatrackError, match=r"\(15, 2\)"):
        draw_skeleton(img, joints[:14])


def test_overlay_model_layers_in_order():
    lab = np.zeros((20, 20), np.uint8)
    lab[5:15, 5:15] = 3
    img = np.full((20, 20), 50, np.uint8)
    out = overlay_model(img, labels=lab, contours=label_contours(lab), alpha=1.0)
    assert out[5, 10].tolist() == [255, 255, 255]  # contour over the colour
    assert out[10, 10].tolist() == LABEL_PALETTE_BGR[3].tolist()
    assert out[0, 0].tolist() == [50, 50, 50]
    assert np.array_equal(overlay_model(img), to_bgr(img))


def test_put_text_draws_inside_the_image():
    img = np.zeros((30, 120), np.uint8)
    out = put_text(img, "FRONT", (2, 20))
    assert out.shape == (30, 120, 3) and out[..., 0].max() == 255
    ys, xs = np.nonzero(out.any(axis=2))
    assert ys.max() < 25 and xs.min() <= 4
    two = put_text(img, "a\nb", (2, 10))
    assert np.nonzero(two.any(axis=2))[0].max() > 15  # second line below


def test_grid_shape():
    assert [grid_shape(n) for n in (1, 2, 3, 4, 5, 6, 9, 10)] == [
        (1, 1), (1, 2), (2, 2), (2, 2), (2, 3), (2, 3), (3, 3), (3, 4)]
    assert grid_shape(4, columns=4) == (1, 4) and grid_shape(3, columns=8) == (1, 3)
    with pytest.raises(HiatrackError):
        grid_shape(0)


def test_mosaic_places_views_and_labels():
    views = [np.full((24, 32, 3), 40 * (i + 1), np.uint8) for i in range(4)]
    out = mosaic(views, gap=2)
    assert out.shape == (2 * 24 + 2, 2 * 32 + 2, 3)
    assert np.all(out[:24, :32] == 40) and np.all(out[:24, 34:] == 80)
    assert np.all(out[26:, :32] == 120) and np.all(out[26:, 34:] == 160)
    assert np.all(out[24:26] == 0) and np.all(out[:, 32:34] == 0)
    labelled = mosaic(views, ["FRONT", "RIGHT", "BACK", "LEFT"], gap=2)
    assert np.any(labelled[:24, :32] == 255) and np.all(labelled[:24, :32].min() >= 0)
    assert np.array_equal(labelled[19:24, :32], out[19:24, :32])  # the label is at the top
    half = mosaic(views, scale=0.5, gap=0)
    assert half.shape == (24, 32, 3) and np.all(half[:12, 16:] == 80)
    three = mosaic([views[0], views[1][:, :, 0], views[2][:20, :30]], gap=0,
                   background=(1, 2, 3))
    assert three.shape == (48, 64, 3)
    assert np.all(three[24:44, :30] == 120) and three[46, 10].tolist() == [1, 2, 3]
    assert three[30, 50].tolist() == [1, 2, 3]  # the empty fourth cell
    row = mosaic(views, columns=4, gap=0)
    assert row.shape == (24, 128, 3)
    with pytest.raises(HiatrackError, match="names"):
        mosaic(views, ["A"])
    with pytest.raises(HiatrackError, match="scale"):
        mosaic(views, scale=0)
