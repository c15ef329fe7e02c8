"""Tracking (§4.5): template matching, prediction, and a tracked sequence."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.contours.dp import SearchConfig
from hiatrack.contours.energies import EnergyConfig
from hiatrack.contours.evaluation import boundary_error
from hiatrack.contours.hermite import SimilarityTransform
from hiatrack.contours.synthetic import SceneSpec, render_scene, synthetic_sequence
from hiatrack.contours.tracking import (
    ContourTracker,
    TrackingConfig,
    TransformSearchConfig,
    match_transform,
    matching_image,
    predict_transform,
    track_contour,
)
from hiatrack.errors import HiatrackError


def test_template_matching_recovers_a_known_transform(small_scene):
    shape = small_scene.truth
    centre = shape.points.mean(axis=0)
    true = SimilarityTransform(5.0, -3.0, np.radians(4.0), 1.04, centre)
    image = render_scene(shape.transformed(true), SceneSpec(size=(160, 120), clutter=15),
                         np.random.default_rng(5))
    cfg = TransformSearchConfig()
    grad = matching_image(image, cfg, EnergyConfig())
    found, score = match_transform(grad, shape, SimilarityTransform(centre=centre), cfg,
                                   sign=-1)
    assert abs(found.tx - 5.0) <= 0.5 and abs(found.ty + 3.0) <= 0.5
    assert abs(np.degrees(found.rotation) - 4.0) <= 0.5
    assert abs(found.scale - 1.04) <= 0.005
    wrong, wrong_score = match_transform(grad, shape, SimilarityTransform(centre=centre), cfg,
                                         sign=+1)
    assert score > 2 * wrong_score  # the wrong polarity finds no such outline


def test_prediction_constant_and_polynomial():
    centre = np.array([10.0, 20.0])
    history = [SimilarityTransform(2.0 * k, -1.0 * k, 0.01 * k, 1 + 0.02 * k, centre)
               for k in range(5)]
    const = predict_transform(history, TrackingConfig(), centre)
    np.testing.assert_allclose(const.params, history[-1].params)
    linear = predict_transform(history, TrackingConfig(prediction="polynomial"), centre)
    np.testing.assert_allclose(linear.params, [10.0, -5.0, 0.05, 1.10], atol=1e-9)
    # with one transformation the polynomial falls back to it
    one = predict_transform(history[:1], TrackingConfig(prediction="polynomial"), centre)
    np.testing.assert_allclose(one.params, history[0].params)
    assert predict_transform([], TrackingConfig(), centre).scale == 1.0
    with pytest.raises(HiatrackError, match="prediction"):
        TrackingConfig(prediction="kalman")
    with pytest.raises(HiatrackError, match="later_start_scale"):
        TrackingConfig(later_start_scale=0.0)


def test_search_for_frame():
    cfg = TrackingConfig(search=SearchConfig(levels=3), later_levels=2, later_start_scale=0.25)
    first, scale0 = cfg.search_for_frame(0)
    later, scale1 = cfg.search_for_frame(5)
    assert (first.levels, scale0, later.levels, scale1) == (3, 1.0, 2, 0.25)
    assert TrackingConfig(later_levels=None).search_for_frame(3)[0].levels == 2


@pytest.fixture(scope="module")
def short_sequence():
    """The first 8 frames of a 60-frame sequence at half the experiments' size
    (the motion per frame is that of the full sequence)."""
    seq = synthetic_sequence(60, spec=SceneSpec(size=(160, 120), clutter=15), size=45.0,
                             translation_px=(27.0, 15.0), seed=2)
    return seq


def test_tracking_keeps_every_frame_within_bound(short_sequence):
    """Issue 8: mean error under 1.5 px in every frame (here 8 frames)."""
    seq = short_sequence
    cfg = TrackingConfig(search=SearchConfig(n_directions=5))
    results = list(track_contour(seq.images[:8], seq.contours[0], cfg))
    errors = [boundary_error(r.contour, truth).mean_px
              for r, truth in zip(results, seq.contours)]
    assert max(errors) < 1.5, errors
    # the matched transformation follows the true motion (relative to frame 0)
    for r, true in zip(results, seq.transforms):
        assert abs(np.degrees(r.transform.rotation) - true[2]) < 3.0
    assert all(r.sign == -1 for r in results)
    assert np.isfinite(results[-1].match_score)


def test_tracker_without_transform_search_and_shape_carry(short_sequence):
    seq = short_sequence
    cfg = TrackingConfig(search=SearchConfig(n_directions=5, levels=1),
                         transform=TransformSearchConfig(enabled=False), later_levels=1,
                         later_start_scale=1.0)
    tracker = ContourTracker(seq.contours[0], cfg)
    r0 = tracker.step(seq.images[0])
    r1 = tracker.step(seq.images[1])
    assert np.isnan(r1.match_score) and r1.transform.scale == 1.0
    assert boundary_error(r1.contour, seq.contours[1]).mean_px < 1.5
    # the carried shape is the last contour mapped back by its transformation
    np.testing.assert_allclose(tracker.shape.transformed(r1.transform).points,
                               r1.contour.points, atol=1e-9)
    assert r0.start is not None and len(tracker.history) == 2
