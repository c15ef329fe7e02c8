"""Energies (§4.3) and the conditioned Sobel image (§4.6)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hiatrack.contours.energies import (
    EnergyConfig,
    ShapePrior,
    condition_magnitude,
    contour_energy,
    external_energy,
    measure_polarity,
    polarity_sign,
    position_cost,
    prepare_energy_image,
    sample_image,
    sobel_gradient,
    tangent_cost,
)
from hiatrack.contours.hermite import HermiteContour, SimilarityTransform
from hiatrack.errors import HiatrackError


def test_sample_image_is_bilinear():
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 1, (40, 50)).astype(np.float32)
    x = rng.uniform(2, 47, (3, 7, 5))
    y = rng.uniform(2, 37, (3, 7, 5))
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    exact = ((1 - fx) * (1 - fy) * img[y0, x0] + fx * (1 - fy) * img[y0, x0 + 1]
             + (1 - fx) * fy * img[y0 + 1, x0] + fx * fy * img[y0 + 1, x0 + 1])
    got = sample_image(img, x, y)
    assert got.shape == x.shape
    np.testing.assert_allclose(got, exact, atol=1e-5)
    # integer positions are the pixels themselves; outside is 0 or the border
    np.testing.assert_allclose(sample_image(img, [3.0], [4.0]), [img[4, 3]], atol=1e-6)
    assert sample_image(img, [-5.0], [3.0])[0] == 0
    assert sample_image(img, [-5.0], [3.0], border="replicate")[0] == pytest.approx(img[3, 0])
    # channels, shapes split into OpenCV maps and one too long for a map row
    two = np.dstack([img, 2 * img])
    for shape in [(70000,), (6, 27, 27, 9, 25)]:
        bx, by = rng.uniform(2, 47, shape), rng.uniform(2, 37, shape)
        one = sample_image(img, bx, by)
        both = sample_image(two, bx, by)
        assert both.shape == (*shape, 2)
        np.testing.assert_allclose(both[..., 0], one, atol=1e-6)
        np.testing.assert_allclose(both[..., 1], 2 * one, atol=1e-5)
        i = (0,) * (len(shape) - 1) + (7,)
        np.testing.assert_allclose(one[i], sample_image(img, [bx[i]], [by[i]])[0], atol=1e-6)


def step_image(contrast_left, contrast_right, noise=0.0, seed=0):
    """Two vertical edges of different contrast on a flat background."""
    img = np.full((80, 120), 100.0)
    img[:, 30:60] += contrast_left
    img[:, 90:] += contrast_right
    if noise:
        img += np.random.default_rng(seed).normal(0, noise, img.shape)
    return img.astype(np.float32)


def test_conditioning_lifts_weak_edges_but_not_noise():
    img = step_image(12.0, 120.0, noise=1.5)
    mag = np.linalg.norm(sobel_gradient(img, 1.0), axis=2)
    plain = mag / np.percentile(mag, 99)
    cond = condition_magnitude(mag, window=15, gain=2.0)
    weak, strong, flat = (slice(None), 30), (slice(None), 90), (slice(10, 70), slice(70, 80))
    # plain: the weak edge is ~10x weaker; conditioned: both edges are near 1
    assert plain[weak].mean() < 0.2 * plain[strong].mean()
    assert cond[weak].mean() > 0.85 and cond[strong].mean() > 0.85
    assert cond[flat].mean() < 0.1
    assert cond.dtype == np.float32 and cond.min() >= 0 and cond.max() <= 1


def box_contour(x0, x1, y0, y1):
    return HermiteContour.from_polygon([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


@pytest.fixture(scope="module")
def box_image():
    """A bright rectangle [30, 90] x [20, 60] on a dark background, noise."""
    img = np.full((80, 120), 60.0)
    img[20:61, 30:91] = 180.0
    img += np.random.default_rng(2).normal(0, 4, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("kind", ["magnitude", "direction", "region"])
def test_external_energy_low_on_the_boundary_high_off_it(box_image, kind):
    cfg = EnergyConfig(kind=kind)
    eimg = prepare_energy_image(box_image, cfg)
    on = box_contour(29.5, 90.5, 19.5, 60.5)
    off = box_contour(24.5, 95.5, 14.5, 65.5)
    sign = measure_polarity(on, eimg)
    assert sign == 1  # drawn +x towards +y: the normal points inside, where it is brighter
    e_on = external_energy(on, eimg, cfg, sign)
    e_off = external_energy(off, eimg, cfg, sign)
    assert e_on.shape == (4,)
    assert np.all(e_on < 0.2) and np.all(e_off > 0.7)


def test_polarity_rejects_the_wrong_contrast(box_image):
    cfg = EnergyConfig(kind="direction")
    eimg = prepare_energy_image(255 - box_image, cfg)  # dark box on bright ground
    on = box_contour(29.5, 90.5, 19.5, 60.5)
    assert measure_polarity(on, eimg) == -1
    assert np.all(external_energy(on, eimg, cfg, +1) > 0.9)
    assert np.all(external_energy(on, eimg, cfg, -1) < 0.2)
    assert np.all(external_energy(on, eimg, cfg, 0) < 0.2)
    region = dataclasses.replace(cfg, kind="region")
    eimg_r = prepare_energy_image(255 - box_image, region)
    assert np.all(external_energy(on, eimg_r, region, +1) > 0.9)
    assert polarity_sign("negative") == -1 and polarity_sign("any") == 0
    with pytest.raises(ValueError):
        polarity_sign("auto")


def test_internal_energy_terms():
    np.testing.assert_allclose(position_cost([[3.0, 4.0]], [0.0, 0.0], 5.0), [0.5])
    # twice as long as expected with σ_l = 0.5: ((2 - 1) / 0.5)^2 / 2 = 2
    assert tangent_cost([[20.0, 0.0]], [10.0, 0.0], 0.5, 1.0)[0] == pytest.approx(2.0)
    # a turn by σ_φ costs 1/2, and directions wrap
    assert tangent_cost([[0.0, 10.0]], [10.0, 0.0], 1.0, np.pi / 2)[0] == pytest.approx(0.5)
    assert tangent_cost([[-10.0, -1e-9]], [-10.0, 1e-9], 1.0, 0.1)[0] == pytest.approx(0, abs=1e-12)


def test_contour_energy_adds_its_terms(box_image):
    cfg = EnergyConfig(kind="direction", external_weight=3.0)
    prior = ShapePrior(sigma_position_px=2.0, sigma_length=0.5, sigma_direction_deg=10.0)
    eimg = prepare_energy_image(box_image, cfg)
    expected = box_contour(29.5, 90.5, 19.5, 60.5)
    same = contour_energy(expected, expected, eimg, cfg, prior, 1)
    assert same.position.sum() == 0 and same.tangent_in.sum() == 0
    assert same.total == pytest.approx(3.0 * same.external.sum())
    moved = expected.transformed(SimilarityTransform(2.0, 0.0, 0.0, 1.0, np.zeros(2)))
    b = contour_energy(moved, expected, eimg, cfg, prior, 1)
    np.testing.assert_allclose(b.position, 0.5)  # (2 px / 2 px)^2 / 2 per point
    assert b.total == pytest.approx(3.0 * b.external.sum() + 4 * 0.5)
    # an open contour's unused end tangents are free ("non-values" of §4.3)
    open_exp = HermiteContour(expected.points, expected.tangents_in, expected.tangents_out,
                              closed=False)
    wild = HermiteContour(expected.points, expected.tangents_in * [[-5, 1], [1, 1], [1, 1],
                                                                    [1, 1]],
                          expected.tangents_out * [[1, 1], [1, 1], [1, 1], [-5, 1]], False)
    o = contour_energy(wild, open_exp, eimg, cfg, prior, 1)
    assert o.tangent_in[0] == 0 and o.tangent_out[-1] == 0 and o.external.shape == (3,)
    with pytest.raises(HiatrackError):
        contour_energy(wild, expected, eimg, cfg, prior, 1)


def test_prior_per_point_and_config_errors():
    p = ShapePrior(sigma_position_px=[1.0, 2.0, 3.0], sigma_direction_deg=90.0)
    pos, length, direction = p.sigmas(3)
    np.testing.assert_allclose(pos, [1, 2, 3])
    np.testing.assert_allclose(direction, np.pi / 2)
    np.testing.assert_allclose(p.scaled(0.5).sigmas(3)[0], [0.5, 1, 1.5])
    with pytest.raises(HiatrackError, match="4 points"):
        p.sigmas(4)
    with pytest.raises(HiatrackError, match="sigma_length"):
        ShapePrior(sigma_length=0.0)
    with pytest.raises(HiatrackError, match="energy kind"):
        EnergyConfig(kind="edges")
    with pytest.raises(HiatrackError, match="polarity"):
        EnergyConfig(polarity="up")
    with pytest.raises(HiatrackError, match="odd"):
        EnergyConfig(window=14)
    with pytest.raises(HiatrackError):
        prepare_energy_image(np.zeros((1, 5)))


def test_prepare_energy_image_colour_and_unconditioned(box_image):
    colour = np.dstack([box_image] * 3)
    a = prepare_energy_image(colour)
    b = prepare_energy_image(box_image)
    np.testing.assert_allclose(a.magnitude, b.magnitude, atol=1e-5)
    plain = prepare_energy_image(box_image, EnergyConfig(conditioned=False))
    assert plain.magnitude.max() == pytest.approx(1.0)
    g = np.linalg.norm(a.gradient, axis=2)
    np.testing.assert_allclose(g, a.magnitude, atol=1e-5)
