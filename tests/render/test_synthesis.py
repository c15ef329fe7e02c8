"""The fast synthesis path against the reference ray caster, and against itself."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.body import DEFAULT_LIMITS, PART_NAMES, default_model, rest_pose
from hiatrack.body.pose import UNIT_INDEX_OF_PART
from hiatrack.camera import Camera
from hiatrack.errors import HiatrackError
from hiatrack.render.reference import raycast
from hiatrack.render.synthesis import (
    Synthesizer,
    polygon_spans,
    unit_contours_from_depth,
)
from hiatrack.synth.rig import RigSpec, corner_rig

NECK = PART_NAMES.index("neck")


@pytest.fixture(scope="module")
def model():
    return default_model()


@pytest.fixture(scope="module")
def rig():
    rig = corner_rig(RigSpec(size=(320, 240)), rng=np.random.default_rng(0))
    assert all(abs(c.dist[0]) > 0.05 for c in rig)  # real lens distortion
    return rig


@pytest.fixture(scope="module")
def synth(model, rig):
    return Synthesizer(model, rig.cameras)


def open_pose(model, rng):
    """A pose within the joint limits with the limbs away from the torso:
    arms raised 60-120 degrees, legs spread, knees and elbows bent up to
    60 degrees, torso leaning up to 10 degrees, any twist, root near the
    room centre."""
    pose = rest_pose((0.0, 0.0, model.standing_root_z()))
    pose[0:2] = rng.uniform(-300, 300, 2)
    pose[3], pose[4], pose[5] = rng.uniform(0, 10), rng.uniform(-180, 180), rng.uniform(-180, 180)
    for i in (6, 10):                                     # shoulders
        pose[i:i + 4] = [rng.uniform(60, 120), rng.uniform(-30, 60), rng.uniform(-45, 45),
                         rng.uniform(0, 60)]
    for i in (14, 18):                                    # hips
        pose[i:i + 4] = [rng.uniform(12, 30), rng.uniform(-20, 20), rng.uniform(-30, 30),
                         rng.uniform(0, 40)]
    assert DEFAULT_LIMITS.contains(pose)
    return pose


def random_pose(model, rng):
    """Any pose within the joint limits (hip abduction +-60, twists +-45,
    torso lean up to 20 degrees), rejecting those where a limb's outer half
    lies inside another part (self-penetration)."""
    lo, hi = DEFAULT_LIMITS.lower.copy(), DEFAULT_LIMITS.upper.copy()
    z = model.standing_root_z()
    lo[:6], hi[:6] = [-300, -300, z - 50, 0, -180, -180], [300, 300, z + 50, 20, 180, 180]
    lo[[15, 19]], hi[[15, 19]] = -60, 60
    lo[[16, 20]], hi[[16, 20]] = -45, 45
    shapes = model.part_shapes
    while True:
        pose = rng.uniform(lo, hi)
        kin = model.forward_kinematics(pose)
        ok = True
        for k in range(3, 11):
            g = shapes[k].grid(7, 8)
            w = g[g[:, 2] < 0] @ kin.rotations[k].T + kin.centers[k]
            for j in range(11):
                if j == k or (j == k - 1 and k % 2 == 0):
                    continue
                p = (w - kin.centers[j]) @ kin.rotations[j]
                if np.any(shapes[j].inside_outside(p) < 0.9):
                    ok = False
        if ok:
            return pose


def _compare(model, synth, rig, pose):
    """Per part: (intersection, union, reference pixels); per unit: fast
    contour pixels within 1 px of the reference and back."""
    from scipy.ndimage import distance_transform_edt

    parts, contours = [], []
    for cam, view in zip(rig.cameras, synth.render(pose)):
        hits = raycast([(model, pose)], cam)
        for k in range(len(PART_NAMES)):
            a, b = view.labels == k + 1, hits.labels == k + 1
            parts.append((k, (a & b).sum(), (a | b).sum(), b.sum()))
        ref = unit_contours_from_depth(hits.labels, hits.depth)
        for u in range(5):
            fast = view.contour_mask(0, u)
            if not ref[u].any() and not fast.any():
                continue
            d_fast = distance_transform_edt(~ref[u])[fast]
            d_ref = distance_transform_edt(~fast)[ref[u]]
            contours.append(((d_fast <= 1).sum(), fast.sum(), (d_ref <= 1).sum(), ref[u].sum()))
    return np.array(parts), np.array(contours)


def test_open_poses_match_reference(model, synth, rig):
    """Limbs away from the torso, 3 poses x 4 distorted cameras. Parts with
    >= 30 reference pixels, except the neck (embedded between head and
    torso, same unit: IoU >= 0.6): IoU >= 0.95 each and >= 0.98 for at
    least 90 % of them; pooled IoU over all parts >= 0.985; >= 99 % of
    contour pixels within 1 px of the reference's, both ways, pooled."""
    rng = np.random.default_rng(5)
    parts, contours = [], []
    for _ in range(3):
        p, c = _compare(model, synth, rig, open_pose(model, rng))
        parts.append(p)
        contours.append(c)
    parts, contours = np.concatenate(parts), np.concatenate(contours)
    big = parts[:, 3] >= 30
    iou = parts[:, 1] / np.maximum(parts[:, 2], 1)
    limbs = big & (parts[:, 0] != NECK)
    low = [(PART_NAMES[int(k)], round(v, 3), int(n))
           for k, v, n in zip(parts[limbs, 0], iou[limbs], parts[limbs, 3]) if v < 0.98]
    assert np.min(iou[limbs]) >= 0.95, low
    assert np.mean(iou[limbs] >= 0.98) >= 0.9, low
    assert np.min(iou[big & (parts[:, 0] == NECK)]) >= 0.6
    assert parts[:, 1].sum() / parts[:, 2].sum() >= 0.985
    sums = contours.sum(axis=0)
    assert sums[0] / sums[1] >= 0.99 and sums[2] / sums[3] >= 0.99


def test_random_poses_match_reference(model, synth, rig):
    """Any non-penetrating pose within the limits, 2 poses x 4 cameras:
    painter's order by part-centre depth misorders overlapping parts of
    different units, so only pooled figures are asserted: IoU over all
    parts >= 0.96, contour pixels within 1 px >= 97.5 % both ways."""
    rng = np.random.default_rng(11)
    parts, contours = [], []
    for _ in range(2):
        p, c = _compare(model, synth, rig, random_pose(model, rng))
        parts.append(p)
        contours.append(c)
    parts, contours = np.concatenate(parts), np.concatenate(contours)
    assert parts[:, 1].sum() / parts[:, 2].sum() >= 0.96
    sums = contours.sum(axis=0)
    assert sums[0] / sums[1] >= 0.975 and sums[2] / sums[3] >= 0.975


def test_render_changed_equals_render(model, synth):
    rng = np.random.default_rng(3)
    base = open_pose(model, rng)
    for unit, first in (("l_arm", 6), ("r_leg", 18)):
        hyp = np.repeat(base[None], 12, axis=0)
        hyp[:, first:first + 4] += rng.uniform(-20, 20, (12, 4))
        hyp[:, first] = np.abs(hyp[:, first])
        views = synth.render_changed(base, 0, unit, hyp)
        u = ["torso_head", "l_arm", "r_arm", "l_leg", "r_leg"].index(unit)
        for h in range(len(hyp)):
            full = synth.render(hyp[h])
            for c, v in enumerate(views):
                np.testing.assert_array_equal(v.contour(h), full[c].contours[0][u])
        assert views[0].offsets[-1] == len(views[0].points)


def test_render_changed_torso_and_two_people(model, synth):
    rng = np.random.default_rng(4)
    a, b = open_pose(model, rng), open_pose(model, rng)
    a[0:2], b[0:2] = [-250, 0], [250, 100]
    base = np.stack([a, b])
    hyp = np.repeat(b[None], 4, axis=0)
    hyp[:, 5] += [0, 10, -10, 30]     # torso twist: every part moves
    hyp[:, 0] += [0, 20, 0, -20]
    views = synth.render_changed(base, 1, "torso_head", hyp)
    for h in range(len(hyp)):
        full = synth.render(np.stack([a, hyp[h]]))
        for c, v in enumerate(views):
            np.testing.assert_array_equal(v.contour(h), full[c].contours[1][0])
    # The other person shows in the labels with the person offset.
    labels = synth.render(base)[0].labels
    assert labels.max() > 11


def test_contours_skip_internal_boundaries(model, synth):
    pose = rest_pose((0.0, 0.0, model.standing_root_z()))
    pose[6], pose[9] = 90.0, 90.0        # left arm raised sideways, elbow bent
    for view in synth.render(pose):
        unit_of = np.where(view.labels > 0, UNIT_INDEX_OF_PART[np.maximum(
            view.labels.astype(int) - 1, 0)], -1)
        padded = np.pad(unit_of, 1, constant_values=-2)
        lab = np.pad(view.labels.astype(int), 1)
        for u in range(5):
            pts = view.contours[0][u]
            assert np.all(unit_of[pts[:, 1], pts[:, 0]] == u)
            # Every contour pixel has a 4-neighbour of another unit or
            # background: never only same-unit neighbours.
            x, y = pts[:, 0] + 1, pts[:, 1] + 1
            neigh = np.stack([padded[y - 1, x], padded[y + 1, x], padded[y, x - 1],
                              padded[y, x + 1]])
            assert np.all(np.any((neigh != u) & (neigh != -2), axis=0))
            # Pixels whose neighbours are all of the same unit are never contours,
            # though they may border another part of that unit.
            inner = (unit_of == u)
            same = np.ones_like(inner)
            for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                same &= padded[1 + dy:padded.shape[0] - 1 + dy,
                               1 + dx:padded.shape[1] - 1 + dx] == u
            mask = view.contour_mask(0, u)
            assert not np.any(mask & same)
            if u == 1:   # the elbow: upper and lower arm meet, no contour there
                border = same & (lab[1:-1, 1:-1] == PART_NAMES.index("l_upper_arm") + 1)
                assert np.any(border & ~mask)


def test_project_matches_camera(rig):
    from hiatrack.render.synthesis import _Cam

    rng = np.random.default_rng(0)
    pts = rng.uniform([-500, -500, 0], [500, 500, 1800], (200, 3))
    for cam in rig:
        xc = cam.world_to_camera(pts)
        u, v = _Cam.of(cam).project(xc[:, 0], xc[:, 1], xc[:, 2])
        np.testing.assert_allclose(np.stack([u, v], 1), cam.project(pts), atol=1e-9)


def _centre_inside(poly, xs, ys):
    """Brute force: pixel centres inside a convex polygon (V, 2)."""
    X, Y = np.meshgrid(xs, ys)
    a, b = poly, np.roll(poly, -1, axis=0)
    cross = ((b[:, 0] - a[:, 0])[:, None, None] * (Y - a[:, 1, None, None])
             - (b[:, 1] - a[:, 1])[:, None, None] * (X - a[:, 0, None, None]))
    return np.all(cross >= -1e-9, axis=0) | np.all(cross <= 1e-9, axis=0)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(3, 12), st.booleans())
def test_polygon_spans_are_pixel_centre_exact(seed, n, reverse):
    import cv2

    rng = np.random.default_rng(seed)
    pts = rng.uniform(-3, 23, (n, 2)) * rng.uniform(0.2, 1.0, 2)
    hull = cv2.convexHull(pts.astype(np.float32))[:, 0].astype(np.float64)
    if len(hull) < 3:
        return
    if reverse:
        hull = hull[::-1]
    cl, cr = polygon_spans(hull[None], np.array([-2]), 30, (20, 20))
    got = np.zeros((30, 20), bool)
    for r in range(30):
        if cl[0, r] <= cr[0, r]:
            got[r, cl[0, r]:cr[0, r] + 1] = True
    want = _centre_inside(hull, np.arange(20), np.arange(-2, 28))
    want[:2] = False
    want[22:] = False
    assert np.array_equal(got, want)


def test_errors(model, synth):
    with pytest.raises(HiatrackError):
        synth.render(np.zeros(5))
    base = rest_pose((0.0, 0.0, model.standing_root_z()))
    bad = np.repeat(base[None], 2, axis=0)
    bad[1, 0] += 10.0     # root moves: not an arm-only hypothesis
    with pytest.raises(HiatrackError):
        synth.render_changed(base, 0, "l_arm", bad)
    with pytest.raises(HiatrackError):
        synth.render_changed(base, 0, "tail", bad)
    with pytest.raises(HiatrackError):
        Synthesizer(model, [])


def test_part_behind_camera_is_not_drawn(model):
    K = np.array([[200.0, 0, 79.5], [0, 200.0, 59.5], [0, 0, 1]])
    pose = rest_pose((0.0, 0.0, model.standing_root_z()))
    head = model.forward_kinematics(pose).centers[0]
    cam = Camera.look_at("IN", K, np.zeros(5), head + [0, 0, 300.0], head + [0, 0, 301.0],
                         up=(1.0, 0, 0), size=(160, 120))
    view = Synthesizer(model, [cam]).render(pose)[0]
    assert view.labels.max() == 0
