"""The hypothesis-scoring fast path equals the plain eq. 3.10 per camera,
and ranks the true pose first."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.body.pose import POSE_INDEX, UNIT_NAMES
from hiatrack.errors import HiatrackError
from hiatrack.imaging import score as score_module
from hiatrack.imaging.chamfer import ChamferConfig, undirected_chamfer
from hiatrack.imaging.score import SceneEdges, camera_terms, score_changed, score_points
from tests.imaging.conftest import load_recording


def arm_hypotheses(pose, rng, n):
    hyp = np.repeat(pose[None], n, axis=0)
    for name in ("l_shoulder_elevation", "l_shoulder_abduction", "l_shoulder_twist",
                 "l_elbow_flexion"):
        hyp[1:, POSE_INDEX[name]] += rng.uniform(-25, 25, n - 1)
    return hyp


@pytest.fixture(scope="module")
def scene_and_views():
    rec = load_recording("two-elbow-rotation")
    t = 5
    truth = rec.truth(t)
    rng = np.random.default_rng(0)
    unit = UNIT_NAMES.index("l_arm")
    # scene: the true arm contour with some pixels jittered and some clutter
    points, shapes = [], []
    for view in truth:
        h, w = view.labels.shape
        per_unit = []
        for u, c in enumerate(view.contours[0]):
            c = c.copy()
            if u == unit:
                c = c + rng.integers(-1, 2, c.shape)
                clutter = np.stack([rng.integers(0, w, 15), rng.integers(0, h, 15)], 1)
                c = np.clip(np.concatenate([c, clutter]), 0, [w - 1, h - 1])
            per_unit.append(c)
        points.append([per_unit])
        shapes.append((h, w))
    scene = SceneEdges(points, shapes)
    hyp = arm_hypotheses(rec.poses[t, 0], rng, 24)
    views = rec.synthesizer.render_changed(rec.poses[t], 0, unit, hyp)
    return scene, views, unit


@pytest.mark.parametrize("method", ["auto", "pairs", "box"])
@pytest.mark.parametrize("theta", [None, 8.0, 20.0])
def test_fast_path_equals_full_image_undirected_chamfer(scene_and_views, theta, method):
    scene, views, unit = scene_and_views
    cfg = ChamferConfig(theta)
    scores = score_changed(views, scene, 0, unit, cfg, method=method)
    for c, view in enumerate(views):
        for h in range(len(view.offsets) - 1):
            want = undirected_chamfer(view.contour(h), scene.points[c][0][unit],
                                      scene.shapes[c], cfg)
            assert scores.per_camera[c, h] == pytest.approx(want, rel=1e-5, abs=1e-5)
    np.testing.assert_allclose(scores.total, scores.per_camera.sum(axis=0))
    mean = score_changed(views, scene, 0, unit, cfg, aggregate="mean")
    np.testing.assert_allclose(mean.total, scores.total / len(views))


@pytest.mark.parametrize("rows", [False, True])
@pytest.mark.parametrize("theta", [None, 3.0, 8.0, 7.5])
def test_compiled_scene_term_bit_identical(theta, rows):
    """The compiled terms (``method="auto"`` with numba: both terms in one
    call with θ, DD̄(S, M)'s distances compiled without) give the numpy
    paths' terms to the bit: hypotheses near and far from the scene, one
    without contour pixels; contour pixels in row-major order (the kernel's
    row search, as the synthesis gives them) and not."""
    from hiatrack.imaging.distance import distance_map
    from hiatrack.imaging.score import compiled_scoring

    if compiled_scoring() is None:
        pytest.skip("numba not available")
    rng = np.random.default_rng(4)
    t = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    ring = np.stack([40 + 12 * np.cos(t), 30 + 20 * np.sin(t)], 1)
    pts, offsets = [], [0]
    for k in range(9):
        p = np.unique(np.rint(ring + rng.normal(0, 2, 2) + (30 * (k == 4), 0)).astype(np.int32),
                      axis=0) if k != 6 else np.zeros((0, 2), np.int32)
        if rows:
            p = p[np.lexsort((p[:, 0], p[:, 1]))]
        pts.append(p)
        offsets.append(offsets[-1] + len(p))
    model, offsets = np.concatenate(pts), np.array(offsets)
    scene = np.concatenate([np.rint(ring + rng.normal(0, 1, ring.shape)),
                            rng.integers(0, [80, 60], (25, 2))]).astype(np.int32)
    scene_map = distance_map(scene, (60, 80))
    cfg = ChamferConfig(theta)
    got = camera_terms(model, offsets, scene, scene_map, cfg, method="auto")
    for method in ("pairs", "box"):
        want = camera_terms(model, offsets, scene, scene_map, cfg, method=method)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])


def test_true_pose_scores_best(scene_and_views):
    scene, views, unit = scene_and_views
    total = score_changed(views, scene, 0, unit).total
    assert np.argmin(total) == 0  # hypothesis 0 is the true pose
    assert total[0] < 0.5 * np.median(total[1:])


def test_empty_contours_and_empty_scene():
    scene_map = np.full((20, 20), np.inf, np.float32)
    model = np.array([[3, 3], [4, 4]], np.int32)
    offsets = np.array([0, 0, 2])
    cfg = ChamferConfig(10.0)
    m, s = camera_terms(model, offsets, np.zeros((0, 2), np.int32), scene_map, cfg)
    # no scene edges: model points rejected (θ), nothing to explain on the scene side
    np.testing.assert_array_equal(m, [0.0, 10.0])
    np.testing.assert_array_equal(s, [0.0, 0.0])
    scene_pts = np.array([[3, 4]], np.int32)
    from hiatrack.imaging.distance import distance_map

    m, s = camera_terms(model, offsets, scene_pts, distance_map(scene_pts, (20, 20)), cfg)
    np.testing.assert_allclose(s, [10.0, 1.0])  # no contour: the scene point costs θ


def test_bad_arguments():
    scene = SceneEdges([[[np.zeros((0, 2))] * 5]], [(10, 10)])
    with pytest.raises(HiatrackError, match="aggregate"):
        score_changed([None], scene, 0, 1, aggregate="max")
    with pytest.raises(HiatrackError, match="method"):
        score_changed([None], scene, 0, 1, method="kdtree")
    with pytest.raises(HiatrackError, match="views"):
        score_changed([], scene, 0, 1)


def test_compiled_scene_distances_row_search_equals_brute_force():
    """The kernel's row-by-row search over row-major contour pixels finds
    the brute-force nearest distance (random clouds, thresholds, ties; and
    points out of row order, searched by brute force)."""
    from hiatrack.imaging.score import _scene_distances_pairs, compiled_scoring

    kern = compiled_scoring()
    if kern is None:
        pytest.skip("numba not available")
    rng = np.random.default_rng(21)
    for trial in range(140):
        n_hyp = int(rng.integers(1, 5))
        pts, offsets = [], [0]
        for _ in range(n_hyp):
            p = np.unique(rng.integers(0, int(rng.integers(2, 40)), (int(rng.integers(0, 30)), 2)),
                          axis=0)
            p = p[np.lexsort((p[:, 0], p[:, 1]))]
            if trial % 5 == 4:
                p = p[rng.permutation(len(p))]
            pts.append(p)
            offsets.append(offsets[-1] + len(p))
        model = np.concatenate(pts).astype(np.int64).reshape(-1, 2)
        offsets = np.array(offsets, np.int64)
        scene = rng.integers(-5, 45, (int(rng.integers(1, 40)), 2)).astype(np.int64)
        theta = (None, 2.0, 5.5, 20.0, 0.0, 7.5, 1.0)[trial % 7]
        got = np.full((n_hyp, len(scene)), np.inf)
        kern.scene_distances(model[:, 0].copy(), model[:, 1].copy(), offsets, scene[:, 0].copy(),
                             scene[:, 1].copy(), np.inf if theta is None else theta, got)
        want = _scene_distances_pairs(model, offsets, scene, theta)
        np.testing.assert_array_equal(got, want)


def test_compiled_terms_reject_contour_pixels_outside_the_map():
    from hiatrack.imaging.score import compiled_scoring

    if compiled_scoring() is None:
        pytest.skip("numba not available")
    scene = np.array([[1, 1], [3, 2]], np.int32)
    scene_map = np.zeros((4, 5), np.float32)
    for bad in ([5, 0], [0, 4], [-1, 2]):
        with pytest.raises(IndexError):
            camera_terms(np.array([[0, 0], bad], np.int32), np.array([0, 2]), scene, scene_map,
                         ChamferConfig(8.0))


def _stacked(views_per_unit):
    """(xy, offsets (C, U, N + 1)) of per-unit lists of views, as
    ``Synthesizer.whole_points`` gives them: camera by camera, unit by
    unit."""
    n_cam = len(views_per_unit[0])
    chunks, offsets, at = [], [], 0
    for c in range(n_cam):
        row = []
        for views in views_per_unit:
            v = views[c]
            chunks.append(np.asarray(v.points, np.int32).reshape(-1, 2))
            row.append(np.asarray(v.offsets, np.int64) + at)
            at += len(chunks[-1])
        offsets.append(row)
    return np.concatenate(chunks), np.array(offsets)


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("theta", [None, 8.0])
def test_score_points_equals_score_changed(scene_and_views, theta, compiled, monkeypatch):
    """Every camera's terms in one call (or the numpy path) give
    ``score_changed``'s totals to the bit, unit by unit."""
    scene, views, unit = scene_and_views
    if not compiled:
        monkeypatch.setattr(score_module, "compiled_scoring", lambda: None)
    cfg = ChamferConfig(theta)
    other = UNIT_NAMES.index("torso_head")
    # the same contours scored against two units' scene edges
    xy, offsets = _stacked([views, views])
    got = score_points(xy, offsets, scene, 0, (unit, other), cfg)
    assert got.shape == (len(views[0].offsets) - 1, 2)
    np.testing.assert_array_equal(got[:, 0], score_changed(views, scene, 0, unit, cfg).total)
    np.testing.assert_array_equal(got[:, 1], score_changed(views, scene, 0, other, cfg).total)
    with pytest.raises(HiatrackError, match="views"):
        score_points(xy, offsets[:1], scene, 0, (unit, other), cfg)
