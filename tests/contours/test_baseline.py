"""Side by side with ``skimage.segmentation.active_contour`` (issue 8): on
the cornered shape our Hermite DP is more accurate. Skipped where
scikit-image is not installed; ``bench/bench_snake.py`` prints the table."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.contours.evaluation import boundary_error


def test_more_accurate_than_skimage_on_the_cornered_shape(full_scene, full_fit):
    segmentation = pytest.importorskip("skimage.segmentation")
    filters = pytest.importorskip("skimage.filters")
    # the best of a small parameter sweep (bench/bench_snake.py) on these scenes
    smooth = filters.gaussian(full_scene.image.astype(float) / 255.0, 2.0)
    start = full_fit.init.sample(25)[:, ::-1]  # (row, col) = (y, x)
    snake = segmentation.active_contour(smooth, start, alpha=0.01, beta=0.1, gamma=0.01,
                                        w_line=0.0, w_edge=1.0, max_num_iter=2500,
                                        boundary_condition="periodic")
    theirs = boundary_error(snake[:, ::-1], full_scene.truth)
    ours = boundary_error(full_fit.fit.contour, full_scene.truth)
    assert ours.mean_px < theirs.mean_px
    assert ours.hausdorff_px < theirs.hausdorff_px
    assert np.isfinite(theirs.mean_px)
