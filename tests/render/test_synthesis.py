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


def random_poses(model, rng, n):
    """n poses within the joint limits (hip abduction +-60, twists +-45,
    torso lean up to 20 degrees), rejecting those where a limb's outer half
    lies inside another part (physically impossible self-penetration). The
    joints themselves still interpenetrate: limb ends inside the torso at
    shoulders and hips, thighs at the crotch, the neck inside head and
    torso. Candidates are drawn and checked in batches."""
    lo, hi = DEFAULT_LIMITS.lower.copy(), DEFAULT_LIMITS.upper.copy()
    z = model.standing_root_z()
    lo[:6], hi[:6] = [-300, -300, z - 50, 0, -180, -180], [300, 300, z + 50, 20, 180, 180]
    lo[[15, 19]], hi[[15, 19]] = -60, 60
    lo[[16, 20]], hi[[16, 20]] = -45, 45
    shapes = model.part_shapes
    out = []
    while len(out) < n:
        poses = rng.uniform(lo, hi, (256, len(lo)))
        kin = model.forward_kinematics(poses)
        ok = np.ones(len(poses), bool)
        for k in range(3, 11):
            g = shapes[k].grid(7, 8)
            g = g[g[:, 2] < 0]
            w = np.einsum("bij,mj->bmi", kin.rotations[:, k], g) + kin.centers[:, k, None]
            for j in range(11):
                if j == k or (j == k - 1 and k % 2 == 0):
                    continue
                p = np.einsum("bmi,bij->bmj", w - kin.centers[:, j, None], kin.rotations[:, j])
                ok &= ~np.any(shapes[j].inside_outside(p) < 0.9, axis=1)
        out.extend(poses[ok])
    return out[:n]


#: Parts with at least this many visible reference pixels must reach IoU 0.98.
#: Smaller slivers (a limb mostly behind the torso) have an IoU set by single
#: boundary pixels: mismatches come one at a time along the outline (pixel
#: centres within hundredths of a pixel of it), so the loss grows like
#: perimeter / area; at 150 pixels each costs 0.7 % and three fail 0.98.
#: Measured over 76 random and open poses x 4 cameras the worst part with
#: >= 150 pixels had IoU 0.985 (0.979 at >= 100 pixels).
MIN_PART_PX = 150
#: Contour pixels of a unit farther than 1 px from the other path's contour
#: (either way): at most 1 %, or 2 pixels for units of fewer than 200
#: pixels. The strays are single silhouette pixels: a pixel centre within
#: ~0.02 px of the true outline that the inscribed polygon misses (a 1-px
#: hole where upper and lower limb meet makes its 4-neighbours contour
#: pixels). Measured: at most 2 per unit over 1,495 unit views.
MAX_STRAY_FRACTION, MAX_STRAY_PX = 0.01, 2


def _compare(model, synth, rig, pose):
    """Per part: (part, intersection, union, reference pixels); per unit:
    (unit, fast contour pixels within 1 px of the reference's, fast contour
    pixels, reference contour pixels within 1 px of the fast ones, reference
    contour pixels)."""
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
            contours.append((u, (d_fast <= 1).sum(), fast.sum(), (d_ref <= 1).sum(),
                             ref[u].sum()))
    return np.array(parts), np.array(contours)


def _compare_all(model, synth, rig, poses):
    parts, contours = zip(*(_compare(model, synth, rig, p) for p in poses))
    return np.concatenate(parts), np.concatenate(contours)


def _assert_agreement(parts, contours):
    """The acceptance criterion: per-part IoU >= 0.98 for every part (the
    neck included) with >= MIN_PART_PX reference pixels; per unit, contour
    pixels within 1 px of the other path's contour both ways up to
    max(1 %, 2 px); pooled >= 99.9 % both ways."""
    iou = parts[:, 1] / np.maximum(parts[:, 2], 1)
    big = parts[:, 3] >= MIN_PART_PX
    low = [(PART_NAMES[int(k)], round(float(v), 4), int(n))
           for k, v, n in zip(parts[big, 0], iou[big], parts[big, 3]) if v < 0.98]
    assert not low, low
    assert np.any(big & (parts[:, 0] == NECK))           # the neck is tested, not excluded
    for near, total in ((contours[:, 1], contours[:, 2]), (contours[:, 3], contours[:, 4])):
        stray = total - near
        allowed = np.maximum(MAX_STRAY_FRACTION * total, MAX_STRAY_PX)
        assert np.all(stray <= allowed), contours[stray > allowed]
        assert near.sum() / total.sum() >= 0.999


@pytest.fixture(scope="module")
def interpenetrating(model):
    """The standing rest pose (hanging arms inside the torso's sides, thighs
    overlapping at the crotch, neck inside head and torso) and 5 random
    poses within the joint limits."""
    return [rest_pose((0.0, 0.0, model.standing_root_z()))] + random_poses(
        model, np.random.default_rng(11), 5)


def test_open_poses_match_reference(model, synth, rig):
    """Limbs away from the torso, 3 poses x 4 distorted cameras."""
    rng = np.random.default_rng(5)
    parts, contours = _compare_all(model, synth, rig, [open_pose(model, rng) for _ in range(3)])
    _assert_agreement(parts, contours)
    assert parts[:, 1].sum() / parts[:, 2].sum() >= 0.995


def test_random_poses_match_reference(model, synth, rig, interpenetrating):
    """Poses within the joint limits where parts interpenetrate at the
    shoulders, hips, crotch and neck and overlap across units (per-pixel
    depth decides), 6 poses x 4 distorted cameras."""
    parts, contours = _compare_all(model, synth, rig, interpenetrating)
    _assert_agreement(parts, contours)
    assert parts[:, 1].sum() / parts[:, 2].sum() >= 0.995


def test_render_changed_equals_render(model, synth, interpenetrating):
    rng = np.random.default_rng(3)
    bases = [open_pose(model, rng), interpenetrating[0], interpenetrating[1]]
    for base in bases:
        for unit, first in (("l_arm", 6), ("r_leg", 18)):
            hyp = np.repeat(base[None], 6, axis=0)
            hyp[:, first:first + 4] += rng.uniform(-20, 20, (6, 4))
            hyp[:, first] = np.clip(np.abs(hyp[:, first]), 0, 180)
            views = synth.render_changed(base, 0, unit, hyp)
            u = ["torso_head", "l_arm", "r_arm", "l_leg", "r_leg"].index(unit)
            for h in range(len(hyp)):
                full = synth.render(hyp[h])
                for c, v in enumerate(views):
                    np.testing.assert_array_equal(v.contour(h), full[c].contours[0][u])
            assert views[0].offsets[-1] == len(views[0].points)


def _first_hit(shape, o, d, n=4001):
    """Brute force: for rays ``o + z d`` (o (3,), d (M, 3), part frame), the
    first z inside the part (dense samples across the bounding box, then
    bisection); inf for a miss."""
    half = shape.bounding_half_extent
    with np.errstate(divide="ignore"):
        ta, tb = (-half - o) / d, (half - o) / d
    z0 = np.max(np.minimum(ta, tb), axis=1)
    z1 = np.min(np.maximum(ta, tb), axis=1)
    zs = z0[:, None] + (z1 - z0)[:, None] * np.linspace(0.0, 1.0, n)
    inside = shape.inside_outside(o + zs[..., None] * d[:, None]) < 1.0
    first = np.argmax(inside, axis=1)
    rows = np.arange(len(d))
    lo, hi = zs[rows, np.maximum(first - 1, 0)], zs[rows, first]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        m = shape.inside_outside(o + mid[:, None] * d) < 1.0
        lo, hi = np.where(m, lo, mid), np.where(m, mid, hi)
    return np.where(inside.any(axis=1), 0.5 * (lo + hi), np.inf)


def test_ray_queries_match_brute_force(model):
    """Per-pixel depth of the fast path: the front depth along a pixel's
    ray (Newton's method, :class:`_Surface`) to 1e-4 mm, and the order test
    against a given depth exactly, against dense sampling of F along the
    ray; for the model's shapes and random tapered, squarish and diamond
    shaped ones, rays through the inside and grazing the surface."""
    from scipy.spatial.transform import Rotation

    from hiatrack.body.superquadric import SuperQuadric
    from hiatrack.render.synthesis import _Placed, _Surface

    rng = np.random.default_rng(7)
    shapes = list(dict.fromkeys(model.part_shapes))
    shapes += [SuperQuadric(1.0, *rng.uniform(40, 200, 3), *rng.uniform(0.2, 1.6, 2),
                            *rng.uniform(-0.3, 0.3, 2)) for _ in range(4)]
    shapes += [SuperQuadric(1.0, 60, 60, 120, 1.3, 1.0, 0.2, 0.2),      # revolution, e1 > 1
               SuperQuadric(1.0, 70, 50, 90, 0.22, 1.34, 0.25, 0.06)]   # boxy, tapered
    for shape in shapes:
        surface = _Surface(shape)
        for _ in range(4):
            Rc = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()[None]
            tc = np.array([[*rng.uniform(-300, 300, 2), rng.uniform(2000, 4000)]])
            place = _Placed.of(surface, Rc, tc)
            # Targets inside the part, deep and within 2 % of the surface.
            P = rng.uniform(-1, 1, (6000, 3)) * shape.bounding_half_extent
            F = shape.inside_outside(P)
            P = np.concatenate([P[F < 0.9][:8], P[(F > 0.98) & (F < 1.0)][:8]])
            X = P @ Rc[0].T + tc[0]
            xn, yn = X[:, 0] / X[:, 2], X[:, 1] / X[:, 2]
            d = np.stack([xn, yn, np.ones_like(xn)], axis=1) @ Rc[0]
            want = _first_hit(shape, -Rc[0].T @ tc[0], d)
            assert np.all(np.isfinite(want))
            got = surface.front(place, None, xn, yn)
            np.testing.assert_allclose(got, want, atol=1e-4, err_msg=str(shape))
            # before(D): nearer than D, for D from 300 mm before to 300 mm after.
            delta = rng.uniform(0.01, 300, (len(P), 6)) * np.array([-1, -1, -1, 1, 1, 1])
            D = want[:, None] + delta
            res = surface.before(place, None, D.ravel(), np.arange(D.size),
                                 (np.repeat(xn, 6), np.repeat(yn, 6)))
            np.testing.assert_array_equal(res.reshape(D.shape), delta > 0, err_msg=str(shape))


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
    # Every unit's contours from one rasterization of the moved person.
    units = synth.render_changed_units(base, 1, "torso_head", hyp, units=range(5))
    assert sorted(units) == [0, 1, 2, 3, 4]
    for h in range(len(hyp)):
        full = synth.render(np.stack([a, hyp[h]]))
        for u, per_camera in units.items():
            for c, v in enumerate(per_camera):
                np.testing.assert_array_equal(v.contour(h), full[c].contours[1][u])
    with pytest.raises(HiatrackError, match="only units that move"):
        synth.render_changed_units(base, 1, "l_arm", hyp[:1], units=["r_arm"])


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


def test_render_returns_the_kept_views_of_the_same_poses(model, rig):
    """The views of the last poses are returned again (read-only) for the
    same poses, and equal a fresh synthesizer's; other poses are drawn."""
    synth = Synthesizer(model, rig.cameras)
    poses = random_poses(model, np.random.default_rng(5), 2)
    first = synth.render(poses[0])
    again = synth.render(poses[0].copy())
    assert all(a is b for a, b in zip(first, again))
    anew = synth.render(poses[0], reuse=False)
    assert all(a is not b for a, b in zip(first, anew))
    for v, w in zip(first, anew):
        np.testing.assert_array_equal(v.labels, w.labels)
    assert not first[0].labels.flags.writeable
    assert not first[0].contours[0][0].flags.writeable
    other = synth.render(poses[1])
    fresh = Synthesizer(model, rig.cameras).render(poses[1])
    for v, w in zip(other, fresh):
        np.testing.assert_array_equal(v.labels, w.labels)
        for a, b in zip(v.contours[0], w.contours[0]):
            np.testing.assert_array_equal(a, b)
    assert any(not np.array_equal(v.labels, w.labels) for v, w in zip(first, other))
