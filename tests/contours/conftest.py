"""Shared data for the contour tests: small scenes of the square-and-mug
shape made by our own generator, with their true boundaries."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hiatrack.contours.synthetic import SceneSpec, cornered_shape, render_scene


@dataclasses.dataclass(frozen=True)
class Scene:
    image: np.ndarray
    truth: object
    spec: SceneSpec


def make_scene(seed=0, *, size=(160, 120), shape_size=50.0, rotation_deg=10.0, **spec_kwargs):
    """A cluttered, noisy image of the cornered shape and its true contour."""
    spec = SceneSpec(size=size, **spec_kwargs)
    rng = np.random.default_rng(seed)
    truth = cornered_shape((size[0] / 2, size[1] / 2), shape_size, rotation_deg=rotation_deg)
    return Scene(render_scene(truth, spec, rng), truth, spec)


@pytest.fixture(scope="session")
def small_scene():
    """160 x 120, shape of side 50 px, clutter and noise."""
    return make_scene(0, clutter=15)


@pytest.fixture(scope="session")
def full_scene():
    """320 x 240, shape of side 100 px (the scale of the experiments)."""
    return make_scene(3, size=(320, 240), shape_size=100.0, rotation_deg=-20.0)


@dataclasses.dataclass(frozen=True)
class Fit:
    init: object
    fit: object


@pytest.fixture(scope="session")
def full_fit(full_scene):
    """Our DP from an initial contour whose points are 4-8 px off (default
    settings), computed once for the acceptance and baseline tests."""
    from hiatrack.contours.dp import optimize_contour
    from hiatrack.contours.synthetic import perturb_contour

    rng = np.random.default_rng(11)
    init = perturb_contour(full_scene.truth, 8.0, rng, tangent_turn_deg=10, tangent_stretch=0.2)
    return Fit(init, optimize_contour(full_scene.image, init))
