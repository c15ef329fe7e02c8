"""The compiled synthesis (``Synthesizer.render_whole``, numba) against the
numpy path it follows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hiatrack.body import default_model
from hiatrack.body.pose import POSE_INDEX, UNIT_NAMES, UNIT_PARAMETERS
from hiatrack.errors import HiatrackError
from hiatrack.geometry import rodrigues_to_matrix
from hiatrack.render import synthesis
from hiatrack.render.synthesis import Synthesizer, compiled_kernels
from hiatrack.synth.rig import RigSpec, corner_rig
from tests.render.test_synthesis import open_pose

pytestmark = pytest.mark.skipif(compiled_kernels() is None, reason="numba not importable")


@pytest.fixture(scope="module")
def model():
    return default_model()


@pytest.fixture(scope="module")
def synth(model):
    rig = corner_rig(RigSpec(size=(320, 240)), rng=np.random.default_rng(0))
    return Synthesizer(model, rig.cameras)


def moved(pose, unit, rng, n):
    """n hypotheses moving ``unit``'s parameters of ``pose`` at random."""
    hyp = np.repeat(pose[None], n, axis=0)
    for name in UNIT_PARAMETERS[UNIT_NAMES[unit]]:
        i = POSE_INDEX[name]
        hyp[:, i] += rng.normal(0, 40.0 if i < 3 else 8.0, n)
    return hyp


def assert_same(got, want, n):
    """Equal contours, but for a few pixels where two surfaces cross within
    the Newton tolerance of a ray (counted over everything)."""
    assert sorted(got) == sorted(want)
    total = differ = 0
    for u in want:
        for g, w in zip(got[u], want[u]):
            assert g.camera == w.camera and g.size == w.size
            for h in range(n):
                a, b = g.contour(h), w.contour(h)
                total += len(b)
                if not np.array_equal(a, b):
                    differ += len(set(map(tuple, a)) ^ set(map(tuple, b)))
                # Row-major order, as render's.
                order = np.lexsort((a[:, 0], a[:, 1]))
                assert np.array_equal(order, np.arange(len(a)))
    assert total > 1000
    assert differ <= 1e-4 * total


@pytest.mark.parametrize("unit", range(5))
def test_render_whole_equals_render_changed_units(model, synth, unit):
    rng = np.random.default_rng(10 + unit)
    pose = open_pose(model, rng)
    hyp = moved(pose, unit, rng, 6)
    units = range(5) if unit == 0 else None
    got = synth.render_whole(pose[None], 0, hyp, units=units, unit=unit)
    want = synth.render_changed_units(pose[None], 0, unit, hyp,
                                      units=range(5) if unit == 0 else None)
    assert_same(got, want, len(hyp))


def test_render_whole_two_people_and_hanging_limbs(model, synth):
    rng = np.random.default_rng(3)
    a, b = open_pose(model, rng), open_pose(model, rng)
    a[0:2], b[0:2] = [-150, 0], [150, 80]
    b[6:14] = [5, 0, 0, 10, 5, 0, 0, 10]      # arms hanging against the torso
    base = np.stack([a, b])
    for unit in (0, 1, 4):
        hyp = moved(b, unit, rng, 5)
        units = (0, 1, 2) if unit == 0 else None
        got = synth.render_whole(base, 1, hyp, units=units, unit=unit)
        want = synth.render_changed_units(base, 1, unit, hyp, units=units)
        assert_same(got, want, len(hyp))


def test_render_whole_checks_and_falls_back(model, synth, monkeypatch):
    rng = np.random.default_rng(5)
    pose = open_pose(model, rng)
    hyp = moved(pose, 1, rng, 3)
    with pytest.raises(HiatrackError, match="change parameters outside"):
        synth.render_whole(pose[None], 0, moved(pose, 0, rng, 2), unit="l_arm")
    with pytest.raises(HiatrackError, match="only units that move"):
        synth.render_whole(pose[None], 0, hyp, units=["r_arm"], unit="l_arm")
    compiled = synth.render_whole(pose[None], 0, hyp, unit="l_arm")
    monkeypatch.setattr(synthesis, "compiled_kernels", lambda: None)
    plain = synth.render_whole(pose[None], 0, hyp, unit="l_arm")
    assert_same(compiled, plain, len(hyp))
    # Whole-person hypotheses: all five units by default, on either path.
    whole = moved(pose, 0, rng, 2)
    assert sorted(synth.render_whole(pose[None], 0, whole)) == [0, 1, 2, 3, 4]


def test_whole_points_are_the_numpy_contours_unsplit(model, synth):
    """``whole_points`` gives, camera by camera and unit by unit, the
    contours of the numpy path (``render_changed_units``), one block of
    pixels after the other."""
    rng = np.random.default_rng(5)
    pose = open_pose(model, rng)
    hyp = moved(pose, 0, rng, 6)
    units = (0, 2)
    xy, offsets, got_units = synth.whole_points(pose[None], 0, hyp, units)
    assert got_units == units and offsets.shape == (len(synth.cameras), 2, 7)
    assert offsets[0, 0, 0] == 0 and offsets[-1, -1, -1] == len(xy)
    assert np.all(np.diff(offsets.reshape(-1)) >= 0)
    got = {u: [synthesis.ChangedView(cam.name, cam.size, xy[offsets[c, k, 0]:offsets[c, k, -1]],
                                     offsets[c, k] - offsets[c, k, 0])
               for c, cam in enumerate(synth.cameras)] for k, u in enumerate(units)}
    want = synth.render_changed_units(pose[None], 0, 0, hyp, units=units)
    assert_same(got, want, len(hyp))


def test_whole_points_with_cameras_of_two_sizes(model):
    """Cameras of different image sizes are drawn one by one; their pixels
    follow each other in camera order."""
    cams = list(corner_rig(RigSpec(size=(160, 120)), rng=np.random.default_rng(0)).cameras)
    cams[1] = corner_rig(RigSpec(size=(120, 90)), rng=np.random.default_rng(0)).cameras[1]
    mixed = Synthesizer(model, cams)
    rng = np.random.default_rng(6)
    pose = open_pose(model, rng)
    hyp = moved(pose, 1, rng, 2)
    xy, offsets, _ = mixed.whole_points(pose[None], 0, hyp, (1,), unit=1)
    for c, cam in enumerate(cams):
        alone = Synthesizer(model, [cam]).whole_points(pose[None], 0, hyp, (1,), unit=1)
        at = offsets[c, 0]
        np.testing.assert_array_equal(xy[at[0]:at[-1]], alone[0])
        np.testing.assert_array_equal(at - at[0], alone[1][0, 0])
    assert np.all(np.diff(offsets.reshape(-1)) >= 0)


def test_revolution_outlines_equal_numpy(synth, monkeypatch):
    """The compiled outline of a part of revolution is the numpy one, bit
    for bit, NaN rows (part behind the camera, camera inside) included."""
    rng = np.random.default_rng(2)
    outline = synth._outline(0, 5)                    # an upper arm
    assert isinstance(outline, synthesis._RevolutionOutline)
    cam = synth._cams[0]
    R = rodrigues_to_matrix(rng.normal(0, 1.5, (60, 3)))
    c = rng.normal(0, 400, (60, 3)) + [0, 0, 1500]
    c[:3] = -np.asarray(cam.R).T @ np.asarray(cam.t)   # at the camera centre
    c[3:6] = (-np.asarray(cam.R).T @ np.asarray(cam.t)
              + np.asarray(cam.R).T @ [0, 0, 100.0])  # just in front of it
    Rc, tc = synthesis._compose(cam.R, cam.t, R, c)
    got = outline.polygons(Rc, tc, cam)
    monkeypatch.setattr(synthesis, "compiled_kernels", lambda: None)
    want = outline.polygons(Rc, tc, cam)
    assert np.isnan(want[:6]).all(axis=(1, 2)).sum() >= 4
    np.testing.assert_array_equal(got, want)


def test_render_whole_keeps_few_outlines(model, synth, monkeypatch):
    """The outlines of the parts that do not move are kept, a few bases'
    worth: with room for fewer than one base's, the contours are the same."""
    rng = np.random.default_rng(8)
    pose = open_pose(model, rng)
    hyp = moved(pose, 3, rng, 4)
    want = synth.render_changed_units(pose[None], 0, 3, hyp)
    monkeypatch.setattr(synthesis, "_STILL_OUTLINES", 3)
    synth._kernel_cache.pop("still", None)
    for _ in range(2):
        assert_same(synth.render_whole(pose[None], 0, hyp, unit=3), want, len(hyp))
        assert len(synth._kernel_cache["still"]) <= 3


def test_render_same_with_compiled_outlines(model, synth, monkeypatch):
    """``render`` with the compiled outlines (hull by monotone chain) and
    with the numpy ones (``cv2.convexHull``): the same labels and contours."""
    rng = np.random.default_rng(6)
    poses = [open_pose(model, rng) for _ in range(4)]
    compiled = [synth.render(p) for p in poses]
    monkeypatch.setattr(synthesis, "compiled_kernels", lambda: None)
    plain = [synth.render(p) for p in poses]
    pixels = differ = 0
    for a, b in zip(compiled, plain):
        for va, vb in zip(a, b):
            pixels += int((vb.labels > 0).sum())
            differ += int((va.labels != vb.labels).sum())
            for u in range(5):
                pa, pb = va.contours[0][u], vb.contours[0][u]
                differ += len(set(map(tuple, pa)) ^ set(map(tuple, pb)))
    assert pixels > 10_000
    assert differ <= 1e-4 * pixels


def test_front_depth_is_never_nearer_than_the_box_entry(synth):
    """What the z-buffer's skipping of parts and its depth intervals rest
    on: the depth Newton's method returns is at least where the ray enters
    the part's box, and at most where it leaves it (the entry when it
    misses the box) (random placements of every part, rays through and
    beside it)."""
    kern = compiled_kernels()
    surfaces, _ = synth._whole_static(1)
    rng = np.random.default_rng(8)
    checked = hits = 0
    for s in surfaces:
        for _ in range(40):
            C = rng.normal(0, 1, 3)
            C *= rng.uniform(300, 1500) / np.linalg.norm(C)
            z_axis = -C / np.linalg.norm(C)                 # looking at the part
            x_axis = np.cross(z_axis, rng.normal(0, 1, 3))
            x_axis /= np.linalg.norm(x_axis)
            R = np.stack([x_axis, np.cross(z_axis, x_axis), z_axis])   # part -> camera
            place = np.concatenate([R.ravel(), C])
            for xn, yn in rng.uniform(-0.3, 0.3, (20, 2)):
                z = kern._front(s, place, xn, yn)
                z0, z1 = kern._box_entry(s, *kern._ray(place, xn, yn))
                assert z0 <= z <= max(z0, z1)
                checked += 1
                hits += z > z0
    assert checked == len(surfaces) * 800
    assert hits > 0.1 * checked


def test_camera_placements_equal_numpy(synth):
    """The compiled part -> camera transforms and placements equal
    ``_compose_rows`` and ``_camera_in_part`` to the bit."""
    kern = compiled_kernels()
    rng = np.random.default_rng(4)
    R = rodrigues_to_matrix(rng.normal(0, 1.5, (9, 3)))
    c = rng.normal(0, 500, (9, 3))
    R_cam, t_cam = synth._camera_stack()
    Rc, tc, places = kern.camera_placements(R_cam, t_cam, R, c)
    n_cam = len(R_cam)
    want_R, want_t = synthesis._compose_rows(np.repeat(R_cam, 9, axis=0),
                                             np.repeat(t_cam, 9, axis=0),
                                             np.tile(R, (n_cam, 1, 1)), np.tile(c, (n_cam, 1)))
    np.testing.assert_array_equal(Rc, want_R)
    np.testing.assert_array_equal(tc, want_t)
    np.testing.assert_array_equal(places[:, :9], want_R.reshape(-1, 9))
    np.testing.assert_array_equal(places[:, 9:], synthesis._camera_in_part(want_R, want_t))


def test_put_parts_pads_with_the_last_vertex():
    """``put_parts`` equals numpy assignment, each polygon padded by its
    last vertex, and broadcasts a part that is the same in every
    hypothesis."""
    kern = compiled_kernels()
    rng = np.random.default_rng(5)
    polys = np.full((2, 3, 6, 7, 2), -1.0)
    places = np.full((2, 3, 6, 12), -1.0)
    moving = rng.normal(size=(2, 3, 2, 4, 2))
    moving[1, 2, 0] = np.nan                       # a part behind the camera
    still = rng.normal(size=(2, 1, 1, 7, 2))
    p_moving, p_still = rng.normal(size=(2, 3, 2, 12)), rng.normal(size=(2, 1, 1, 12))
    kern.put_parts(polys, places, np.array([4, 1]), moving, p_moving)
    kern.put_parts(polys, places, np.array([3]), still, p_still)
    want = np.full_like(polys, -1.0)
    want[:, :, [4, 1], :4] = moving
    want[:, :, [4, 1], 4:] = moving[:, :, :, -1:]
    want[:, :, 3] = still[:, :, 0]
    np.testing.assert_array_equal(polys, want)
    want_places = np.full_like(places, -1.0)
    want_places[:, :, [4, 1]] = p_moving
    want_places[:, :, 3] = p_still[:, :, 0]
    np.testing.assert_array_equal(places, want_places)


def test_split_groups_keeps_the_order_of_each_group():
    """``split_groups`` gives each camera's pixels of each group, hypothesis
    by hypothesis, in their order: the boolean selection of the points."""
    kern = compiled_kernels()
    rng = np.random.default_rng(6)
    counts = rng.integers(0, 9, (3, 4))
    points = np.stack([rng.integers(0, 99, counts.sum()), rng.integers(0, 99, counts.sum()),
                       rng.integers(0, 4, counts.sum())], axis=1).astype(np.int32)
    groups = np.array([2, 0])
    xy, offsets = kern.split_groups(points, counts, groups)
    ends = np.cumsum(counts.ravel()).reshape(counts.shape)
    for c in range(3):
        for k, g in enumerate(groups):
            for h in range(4):
                mine = points[ends[c, h] - counts[c, h]:ends[c, h]]
                want = mine[mine[:, 2] == g, :2]
                np.testing.assert_array_equal(xy[offsets[c, k, h]:offsets[c, k, h + 1]], want)
    assert offsets[-1, -1, -1] == len(xy) == np.isin(points[:, 2], groups).sum()


def test_hull_sort_is_the_two_stable_sorts():
    """The hull's merge sort orders points as a stable sort on y, then a
    stable sort on x (ties included), on sizes around its runs of 8."""
    from hiatrack.render import _kernels as kern

    rng = np.random.default_rng(11)
    for n in (1, 2, 7, 8, 9, 16, 17, 63, 190, 517):
        pts = np.round(rng.normal(0, 3, (n, 2))) / 2   # many ties in x and in y
        pts[rng.random(n) < 0.1] = pts[0]                # repeated points
        order, tmp = np.empty(n, np.int64), np.empty(n, np.int64)
        kern._sort_xy(pts, n, order, tmp)
        want = np.argsort(pts[:, 1], kind="stable")
        want = want[np.argsort(pts[want, 0], kind="stable")]
        np.testing.assert_array_equal(order, want)


def test_compiled_powers_equal_the_numpy_path():
    """The z-buffer's powers of multiples of 1/4 (spelt out for the common
    exponents, a loop for the others) equal the numpy path's ``_power`` to
    the bit; other exponents are libm's ``pow``."""
    import numba

    from hiatrack.render import _kernels as kern

    @numba.njit
    def powers(x, p):
        code = kern._pow_code(p)
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = kern._pow(x[i], p, code)
        return out

    x = np.concatenate([[0.0, 1.0, 0.5, 2.0], np.random.default_rng(12).uniform(0, 3, 200)])
    for p in [k / 4 for k in range(33)]:
        np.testing.assert_array_equal(powers(x, p), synthesis._power(p)(x))
    for p in (1.1, 3.3333333333333335, 8.5, 0.3):
        np.testing.assert_array_equal(powers(x, p), [math.pow(v, p) for v in x])


def test_row_spans_equal_polygon_spans():
    """The compiled spans of one polygon are ``polygon_spans``' (random
    convex polygons, both orientations, partly off the image, repeated
    vertices)."""
    from hiatrack.render import _kernels as kern

    rng = np.random.default_rng(13)
    W, H = 64, 48
    for trial in range(200):
        c = rng.uniform(-10, 70, 2)
        ang = np.sort(rng.uniform(0, 2 * np.pi, int(rng.integers(3, 12))))
        r = rng.uniform(1, 30)
        poly = np.stack([c[0] + r * np.cos(ang), c[1] + 0.7 * r * np.sin(ang)], axis=1)
        if trial % 2:
            poly = poly[::-1]
        if trial % 3 == 0:
            poly = np.concatenate([poly, poly[-1:], poly[-1:]])
        y_lo = int(max(np.ceil(poly[:, 1].min()), 0))
        y_hi = int(min(np.floor(poly[:, 1].max()), H - 1))
        if y_hi < y_lo:
            continue
        n = y_hi - y_lo + 1
        got = kern.polygon_row_spans(np.ascontiguousarray(poly), y_lo, n, W, H)
        want = synthesis.polygon_spans(poly[None], np.array([y_lo]), n, (W, H))
        np.testing.assert_array_equal(got[0], want[0][0])
        np.testing.assert_array_equal(got[1], want[1][0])


def test_compiled_front_and_before_equal_numpy(synth, monkeypatch):
    """``_Surface.front`` and ``_Surface.before`` by the compiled kernels
    equal the numpy path: to the bit for every part whose exponents are
    multiples of 1/4, within 1e-9 mm for the neck (libm's ``pow`` against
    numpy's); the same tests of depths around the front (random placements
    of every part, rays through and beside it)."""
    rng = np.random.default_rng(9)
    H = W = 16
    table = tuple(rng.uniform(-0.3, 0.3, (2, H * W)))
    for person_part in range(11):
        surface = synth._surface(0, person_part)
        Rs, ts = [], []
        for _ in range(6):
            C = rng.normal(0, 1, 3)
            C *= rng.uniform(300, 1500) / np.linalg.norm(C)
            z_axis = -C / np.linalg.norm(C)
            x_axis = np.cross(z_axis, rng.normal(0, 1, 3))
            x_axis /= np.linalg.norm(x_axis)
            R = np.stack([x_axis, np.cross(z_axis, x_axis), z_axis])     # part -> camera
            Rs.append(R)
            ts.append(-R @ C)
        place = synthesis._Placed.of(surface, np.array(Rs), np.array(ts))
        flat = rng.integers(0, H * W, 300)
        h = rng.integers(0, 6, 300)
        xn, yn = table[0][flat], table[1][flat]
        got = surface.front(place, h, xn, yn)
        D = got + rng.choice([-5.0, -1e-3, 0.0, 1e-3, 5.0], 300)
        got_before = surface.before(place, h, D, flat, table)
        with monkeypatch.context() as m:
            m.setattr(synthesis, "compiled_kernels", lambda: None)
            want = surface.front(place, h, xn, yn)
            want_before = surface.before(place, h, D, flat, table)
        quarter = all(abs(4 * p - round(4 * p)) < 1e-12 for p in (surface.a, surface.b, surface.c))
        if quarter:
            np.testing.assert_array_equal(got, want)
        else:
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(got_before, want_before)
