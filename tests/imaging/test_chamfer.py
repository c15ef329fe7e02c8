"""Distance maps and the robust chamfer terms (§3.4, eq. 3.8–3.10) against
brute force, and their properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.errors import HiatrackError
from hiatrack.imaging.chamfer import (
    ChamferConfig,
    directed_chamfer,
    directed_sum,
    robust_mean,
    robust_means,
    undirected_chamfer,
)
from hiatrack.imaging.distance import box_distance_map, chamfer_23, distance_map, points_mask


def brute_nearest(grid_shape, feature_pts, metric):
    """(H, W) distance of every pixel to the nearest feature point."""
    h, w = grid_shape
    ys, xs = np.mgrid[0:h, 0:w]
    dx = np.abs(xs[..., None] - feature_pts[:, 0])
    dy = np.abs(ys[..., None] - feature_pts[:, 1])
    if metric == "chamfer23":
        d = (2 * np.maximum(dx, dy) + np.minimum(dx, dy)) / 2.0
    else:
        d = np.hypot(dx, dy)
    return d.min(axis=-1)


def brute_robust_mean(dd, theta, k=2.0):
    """The outlier rejection of §3.4, written out plainly."""
    dd = np.asarray(dd, float)
    if dd.size == 0:
        return 0.0
    kept = dd[dd <= theta]
    if kept.size == 0:
        return theta
    mu, sigma = kept.mean(), kept.std()
    kept = kept[kept <= mu + k * sigma]
    return kept.mean()


def random_points(rng, n, shape):
    h, w = shape
    return np.stack([rng.integers(0, w, n), rng.integers(0, h, n)], axis=1)


# -- distance maps -----------------------------------------------------------
@pytest.mark.parametrize("seed", range(6))
def test_chamfer_23_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(1, 17)), int(rng.integers(1, 23)))
    pts = random_points(rng, int(rng.integers(1, 6)), shape)
    got = chamfer_23(points_mask(pts, shape))
    np.testing.assert_array_equal(got, brute_nearest(shape, pts, "chamfer23"))


def test_chamfer_23_half_pixels_are_the_integers_of_the_dissertation():
    mask = np.zeros((5, 5), bool)
    mask[2, 2] = True
    raw = chamfer_23(mask, half_pixels=True)
    # 2 per straight step, 3 per diagonal step
    assert raw[2, 3] == 2 and raw[3, 3] == 3 and raw[0, 0] == 6 and raw[0, 1] == 5
    assert raw.dtype == np.int64


@pytest.mark.parametrize("seed", range(4))
def test_euclidean_map_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(5, 30)), int(rng.integers(5, 30)))
    pts = random_points(rng, int(rng.integers(1, 8)), shape)
    got = distance_map(pts, shape)
    np.testing.assert_allclose(got, brute_nearest(shape, pts, "euclidean"), atol=1e-4)


def test_euclidean_map_is_the_rounded_square_root_wherever_it_lies():
    """sqrt of the integer squared distance, rounded once to float32 (what
    float32 brute force gives, which OpenCV's own values are not always),
    and the same for an image at any memory offset."""
    from hiatrack.imaging.distance import exact_euclidean

    rng = np.random.default_rng(7)
    shape = (61, 47)
    pts = random_points(rng, 30, shape)
    src = np.full(shape, 255, np.uint8)
    src[pts[:, 1], pts[:, 0]] = 0
    ys, xs = np.mgrid[0:shape[0], 0:shape[1]]
    d2 = ((ys[..., None] - pts[:, 1]) ** 2 + (xs[..., None] - pts[:, 0]) ** 2).min(axis=2)
    want = np.sqrt(d2.astype(np.float32))
    np.testing.assert_array_equal(exact_euclidean(src), want)
    for offset in (1, 3, 17, 33):
        buf = np.empty(src.size + offset, np.uint8)
        moved = buf[offset:].reshape(shape)
        moved[...] = src
        np.testing.assert_array_equal(exact_euclidean(moved), want)


def test_compiled_distance_transform_equals_brute_force_and_opencv():
    """The integer (Meijster) transform: the float32 root of the brute-force
    squared distance, equal to the OpenCV path's, on thin, wide, sparse and
    dense images (features in a corner, a single row or column)."""
    import cv2

    from hiatrack.compiled import load_kernels
    from hiatrack.imaging.distance import _roots

    kern = load_kernels("hiatrack.imaging._kernels")
    if kern is None:
        pytest.skip("numba not available")
    rng = np.random.default_rng(11)
    for trial in range(120):
        h, w = (int(v) for v in rng.integers(1, 40, 2))
        density = (0.0, 0.02, 0.3, 0.95)[trial % 4]
        src = np.where(rng.random((h, w)) < density, 0, 255).astype(np.uint8)
        if trial % 7 == 0:
            src[:] = 255
        if not (src == 0).any():
            src[rng.integers(h), rng.integers(w)] = 0
        fy, fx = np.nonzero(src == 0)
        ys, xs = np.mgrid[0:h, 0:w]
        d2 = ((ys[..., None] - fy) ** 2 + (xs[..., None] - fx) ** 2).min(axis=2)
        want = np.sqrt(d2.astype(np.float64)).astype(np.float32)
        np.testing.assert_array_equal(kern.euclidean_edt(src, _roots(h, w)), want)
        ocv = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        ocv = np.sqrt(np.rint(np.square(ocv, dtype=np.float64))).astype(np.float32)
        np.testing.assert_array_equal(ocv, want)


def test_distance_map_without_features_is_infinite():
    for metric in ("euclidean", "chamfer23"):
        d = distance_map(np.zeros((4, 6), bool), metric=metric)
        assert d.shape == (4, 6) and np.all(np.isinf(d))


def test_distance_map_rejects_bad_input():
    with pytest.raises(HiatrackError, match="metric"):
        distance_map(np.ones((3, 3), bool), metric="manhattan")
    with pytest.raises(HiatrackError, match="mask"):
        distance_map(np.ones((3, 3)))


def test_box_distance_map_is_exact_inside_the_box():
    rng = np.random.default_rng(3)
    pts = random_points(rng, 7, (20, 30)) + [10, 5]
    box = (8, 3, 45, 30)
    full = distance_map(pts, (40, 50))
    got = box_distance_map(pts, box)
    np.testing.assert_allclose(got, full[3:31, 8:46], atol=1e-5)


# -- chamfer terms -----------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0, 50, allow_nan=False), max_size=40),
       st.floats(0.5, 40), st.floats(0.5, 3))
def test_robust_mean_equals_the_written_out_rule(dd, theta, k):
    got, kept = robust_mean(dd, ChamferConfig(theta, k))
    assert got == pytest.approx(brute_robust_mean(dd, theta, k), rel=1e-9, abs=1e-9)
    assert kept.shape == (len(dd),)


def test_robust_means_groups_equal_single_calls():
    rng = np.random.default_rng(0)
    groups = [rng.exponential(5, n) for n in (0, 1, 7, 30, 3)]
    groups[3][:4] = 100.0  # outliers beyond θ
    dd = np.concatenate(groups)
    offsets = np.cumsum([0] + [len(g) for g in groups])
    cfg = ChamferConfig(20.0)
    means, _ = robust_means(dd, offsets, cfg)
    np.testing.assert_allclose(means, [brute_robust_mean(g, 20.0) for g in groups])


@pytest.mark.parametrize("k_sigma", [2.0, 0.5, np.inf])
def test_compiled_robust_means_equal_numpy_to_the_bit(k_sigma):
    """The numba kernel of the scoring (``imaging._kernels.robust_means``)
    against the numpy ``bincount`` version: empty groups, points beyond θ,
    inf and NaN, ties at the mean (σ = 0)."""
    from hiatrack.imaging.score import _means, compiled_scoring

    kernels = compiled_scoring()
    if kernels is None:
        pytest.skip("numba is not available")
    rng = np.random.default_rng(3)
    sizes = rng.integers(0, 60, 300)
    sizes[:3] = (0, 1, 5)
    dd = rng.exponential(6.0, sizes.sum()).astype(np.float32).astype(np.float64)
    dd[rng.random(dd.size) < 0.05] = np.inf
    dd[rng.random(dd.size) < 0.01] = np.nan
    dd[1:6] = 3.0  # one group of equal distances
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    cfg = ChamferConfig(20.0, k_sigma)
    want, _ = robust_means(dd, offsets, cfg)
    got = _means(kernels, dd, offsets, cfg)
    np.testing.assert_array_equal(got, want)


def test_outlier_rejection_drops_far_points_then_the_two_sigma_tail():
    dd = np.array([1.0] * 20 + [6.0] + [99.0])
    mean, kept = robust_mean(dd, ChamferConfig(threshold=50.0))
    assert not kept[-1]  # beyond θ
    assert not kept[-2]  # beyond μ + 2σ of the rest
    assert mean == pytest.approx(1.0)
    # without rejection: the plain mean of eq. 3.9
    assert robust_mean(dd, ChamferConfig(threshold=None))[0] == pytest.approx(dd.mean())


def test_directed_chamfer_equals_brute_force_on_random_sets():
    rng = np.random.default_rng(7)
    shape = (40, 50)
    for _ in range(10):
        T = random_points(rng, int(rng.integers(1, 40)), shape)
        R = random_points(rng, int(rng.integers(1, 40)), shape)
        dmap = distance_map(R, shape)
        dd = np.hypot(*(T[:, None, :] - R[None, :, :]).transpose(2, 0, 1)).min(axis=1)
        assert directed_sum(T, dmap) == pytest.approx(dd.sum(), rel=1e-5)  # eq. 3.8
        for theta in (None, 5.0, 15.0):
            cfg = ChamferConfig(theta)
            want = dd.mean() if theta is None else brute_robust_mean(dd, theta)
            assert directed_chamfer(T, dmap, cfg) == pytest.approx(want, rel=1e-5, abs=1e-6)


def test_undirected_chamfer_is_symmetric_and_zero_on_identical_sets():
    rng = np.random.default_rng(11)
    shape = (60, 60)
    for _ in range(5):
        A = random_points(rng, 30, shape)
        B = random_points(rng, 20, shape)
        for metric in ("euclidean", "chamfer23"):
            ab = undirected_chamfer(A, B, shape, metric=metric)
            assert ab == pytest.approx(undirected_chamfer(B, A, shape, metric=metric))
            assert ab > 0
            assert undirected_chamfer(A, A, shape, metric=metric) == 0.0


def test_undirected_distance_punishes_a_point_close_to_a_line():
    """§3.4: one point next to a long line is close by DD̄(point, line) but
    not by D̄."""
    line = np.stack([np.arange(10, 90), np.full(80, 50)], axis=1)
    point = np.array([[50, 51]])
    shape = (100, 100)
    cfg = ChamferConfig(threshold=None)
    assert directed_chamfer(point, distance_map(line, shape), cfg) == 1.0
    assert undirected_chamfer(point, line, shape, cfg) > 10


def contour(shape, center, radius, n=200):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.stack([center[0] + radius * np.cos(t), center[1] + radius * 0.6 * np.sin(t)], 1)
    return np.unique(np.rint(pts).astype(int), axis=0)


def test_graduality_distance_grows_with_the_shift_up_to_theta():
    """§3.4: "as two identical contours are moved apart in image space the
    average closest distance between points increases gradually" — up to θ."""
    shape = (200, 300)
    a = contour(shape, (120, 100), 40)
    theta = 12.0
    cfg = ChamferConfig(theta, k_sigma=np.inf)
    values = [undirected_chamfer(a, a + [s, 0], shape, cfg) for s in range(0, 16)]
    assert values[0] == 0.0
    rising = values[: int(theta)]
    assert all(b > a_ for a_, b in zip(rising, rising[1:]))
    assert max(values) <= theta


def test_empty_sets_follow_the_documented_conventions():
    shape = (10, 10)
    cfg = ChamferConfig(threshold=8.0)
    some = np.array([[2, 2], [3, 3]])
    empty = np.zeros((0, 2), int)
    assert directed_chamfer(empty, distance_map(some, shape), cfg) == 0.0
    assert directed_chamfer(some, distance_map(empty, shape), cfg) == 8.0
    assert undirected_chamfer(empty, empty, shape, cfg) == 0.0


def test_points_outside_the_map_are_an_error():
    with pytest.raises(HiatrackError, match="outside"):
        directed_chamfer(np.array([[10, 0]]), np.zeros((5, 5), np.float32))


def test_config_rejects_bad_values():
    with pytest.raises(HiatrackError, match="threshold"):
        ChamferConfig(threshold=-1)
    with pytest.raises(HiatrackError, match="k_sigma"):
        ChamferConfig(k_sigma=0)


def test_map_cache_returns_the_map_of_the_same_points_and_bounds_its_memory():
    from hiatrack.imaging.distance import MapCache

    rng = np.random.default_rng(3)
    shape = (30, 40)
    sets = [random_points(rng, 5, shape) for _ in range(4)]
    cache = MapCache(max_bytes=3 * 30 * 40 * 4)
    first = [cache(p, shape) for p in sets[:3]]
    for p, m in zip(sets[:3], first):
        np.testing.assert_array_equal(m, distance_map(p, shape))
        assert not m.flags.writeable
    assert cache(sets[0].copy(), shape) is first[0]          # the same points: kept
    assert cache(sets[0], shape, metric="chamfer23") is not first[0]
    cache(sets[3], shape)                                    # over the budget: oldest dropped
    assert cache(sets[1], shape) is not first[1]
    np.testing.assert_array_equal(cache(np.zeros((0, 2), int), shape),
                                  np.full(shape, np.inf, np.float32))
