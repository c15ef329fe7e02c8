"""Energies of a Hermite contour on an image (dissertation §4.3, §4.6).

The MAP criterion of §4.3 turns into ``E = E_int + E_ext`` (eq. 4.12):

* **External** (eq. 4.9): ``E_ext = 1 - d · t_H``, the correlation of the
  normalized image ``d`` with the normalized contour template ``t_H``. Here
  it is summed segment by segment, so that dynamic programming applies
  (eq. 4.13): segment ``j`` contributes ``1 - <d>_j``, where ``<d>_j`` is the
  arc-length-weighted mean of ``d`` along the segment (``t_H`` normalized per
  segment; the dissertation normalizes over the whole contour, which would
  couple all segments and break the Markov structure DP needs). Three kinds
  of ``d``:

  - ``"magnitude"``: the gradient magnitude, conditioned (below) to [0, 1];
  - ``"direction"``: the image gradient's component along the contour
    normal, ``g · n`` (the non-scalar case at the end of §4.3), with a
    polarity: ``max(0, ±g · n)`` when the side the image gets brighter
    towards is known, ``|g · n|`` otherwise;
  - ``"region"`` (Figure 4.4): grey-level statistics on either side of the
    segment, ``1 - δ² / (δ² + v_a + v_b + ε)``, with ``δ`` the difference
    of the mean grey levels of bands on the normal side and the other side
    (clamped by the polarity like ``g · n``) and ``v_a``, ``v_b`` their
    variances: a Fisher-like contrast in [0, 1).

* **Internal** (eq. 4.10-4.11): ``Σ (H[i] - H̄[i])² / (2 σ_i²)`` around an
  expected contour ``H̄``, with σ's per kind of dimension (position;
  tangent length; tangent direction). The tangents are compared in the
  length/direction form ``(l, φ)`` in which §4.6 discretizes them, not in
  the Cartesian components of eq. 4.4: that lets a user allow corners to
  sharpen (``σ_φ``) independently of how tangents stretch (``σ_l``, relative
  to the expected length). Tangents outside every segment (``τ_0^-``,
  ``τ_{N-1}^+`` of an open contour) carry no cost: the "non-values" of §4.3.

* **Conditioned Sobel image** (§4.6, Figure 4.1d): the Sobel magnitude ``m``
  remapped linearly from the mean ``μ`` and standard deviation ``σ`` of its
  ``n × n`` neighbourhood, ``clip((m - μ) / (k σ), 0, 1)``, where ``σ`` is
  above a threshold ``σ_min``; below it ``σ_min`` takes σ's place (a fixed
  gain, continuous with the remapped part), so that noise in flat regions
  is not stretched to full contrast. Weak edges in low-contrast
  neighbourhoods come out as strong as strong ones.

Pixel convention (``docs/conventions.md``): points ``(x, y)``, images indexed
``[row, col] = [y, x]``, origin at the centre of the top-left pixel.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.contours.hermite import (
    HermiteContour,
    hermite_weights,
    sample_parameters,
    tangent_length_direction,
    wrap_angle,
)
from hiatrack.errors import HiatrackError

ENERGY_KINDS = ("magnitude", "direction", "region")
POLARITIES = ("auto", "any", "positive", "negative")
#: cv2.remap maps must have sides below SHRT_MAX; samples are laid out in rows of this length.
_REMAP_ROW = 4096
_REMAP_LIMIT = 32000


@dataclasses.dataclass(frozen=True)
class EnergyConfig:
    """How the external energy is computed (§4.3, §4.6).

    Attributes
    ----------
    kind : {"magnitude", "direction", "region"}
        The image term: gradient magnitude, gradient along the normal, or
        grey-level statistics either side of each segment (Figure 4.4).
    polarity : {"auto", "any", "positive", "negative"}
        Which way the grey level rises across the contour, along its normal
        ``n = (-Q'_y, Q'_x) / |Q'|``: "positive" brighter on the normal side,
        "negative" darker, "any" either (absolute values), "auto" measured
        on the initial contour (:func:`measure_polarity`).
    external_weight : float
        Factor on ``E_ext`` (eq. 4.12 weighs both terms equally; the prior's
        σ's and this weight set the balance).
    blur_sigma : float
        Gaussian blur (pixels) before the Sobel operator; 0: none.
    conditioned : bool
        Use the conditioned Sobel image of §4.6; otherwise the magnitude is
        divided by its 99th percentile and clipped to [0, 1].
    window : int
        Side ``n`` of the conditioning neighbourhood, odd, pixels.
    gain : float
        ``k`` of the remapping ``(m - μ) / (k σ)``.
    sigma_threshold : float or None
        ``σ_min``, in grey levels per pixel of gradient; None: twice the
        median gradient magnitude of the image (a noise estimate).
    region_depth_px : float
        Depth of the bands either side of a segment (region kind).
    region_layers : int
        Sample rows per band, spread over the depth.
    region_epsilon : float
        ``ε`` (grey levels²) in the region contrast, against division by zero
        on noise-free images.
    sample_spacing_px : float
        Spacing of the samples along a segment (pixels of the level).
    min_samples : int
        Fewest samples per segment.
    """

    kind: str = "direction"
    polarity: str = "auto"
    external_weight: float = 4.0
    blur_sigma: float = 1.0
    conditioned: bool = True
    window: int = 15
    gain: float = 2.0
    sigma_threshold: float | None = None
    region_depth_px: float = 3.0
    region_layers: int = 3
    region_epsilon: float = 4.0
    sample_spacing_px: float = 2.0
    min_samples: int = 6

    def __post_init__(self):
        if self.kind not in ENERGY_KINDS:
            raise HiatrackError(f"energy kind must be one of {', '.join(ENERGY_KINDS)}, "
                                f"got {self.kind!r}")
        if self.polarity not in POLARITIES:
            raise HiatrackError(f"polarity must be one of {', '.join(POLARITIES)}, "
                                f"got {self.polarity!r}")
        if not self.external_weight > 0:
            raise HiatrackError(f"external_weight must be > 0, got {self.external_weight}")
        if self.window < 3 or self.window % 2 == 0:
            raise HiatrackError(f"conditioning window must be odd and >= 3, got {self.window}")
        for name in ("gain", "region_depth_px", "sample_spacing_px"):
            if not getattr(self, name) > 0:
                raise HiatrackError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.blur_sigma < 0 or self.region_epsilon < 0:
            raise HiatrackError("blur_sigma and region_epsilon must be >= 0")
        if self.sigma_threshold is not None and not self.sigma_threshold > 0:
            raise HiatrackError(f"sigma_threshold must be > 0, got {self.sigma_threshold}")
        if self.region_layers < 1 or self.min_samples < 1:
            raise HiatrackError("region_layers and min_samples must be >= 1")


@dataclasses.dataclass(frozen=True)
class ShapePrior:
    """σ's of the internal energy (eq. 4.10-4.11) around the expected contour.

    Each is a scalar or a sequence of one value per control point; ``inf``
    switches that term off.

    Attributes
    ----------
    sigma_position_px : float or sequence
        σ of each control point coordinate, pixels.
    sigma_length : float or sequence
        σ of a tangent's length relative to the expected length
        (``(l - l̄) / l̄``), unitless.
    sigma_direction_deg : float or sequence
        σ of a tangent's direction, degrees.
    """

    sigma_position_px: float | tuple = 8.0
    sigma_length: float | tuple = 0.5
    sigma_direction_deg: float | tuple = 30.0

    def __post_init__(self):
        for name in ("sigma_position_px", "sigma_length", "sigma_direction_deg"):
            value = np.asarray(getattr(self, name), np.float64)
            if value.ndim > 1 or not np.all(value > 0):
                raise HiatrackError(f"{name} must be > 0 (a number or one per point)")
            if value.ndim == 1:
                object.__setattr__(self, name, tuple(float(v) for v in value))

    def sigmas(self, n_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(σ_position_px, σ_length, σ_direction_rad)``, each (N,) float64."""
        out = []
        for name in ("sigma_position_px", "sigma_length", "sigma_direction_deg"):
            value = np.asarray(getattr(self, name), np.float64)
            if value.ndim == 1 and value.size != n_points:
                raise HiatrackError(f"{name} has {value.size} values for {n_points} points")
            out.append(np.broadcast_to(value, (n_points,)).astype(np.float64))
        out[2] = np.radians(out[2])
        return out[0], out[1], out[2]

    def scaled(self, factor: float) -> ShapePrior:
        """The prior for coordinates multiplied by ``factor`` (image pyramid):
        position σ's scale, relative length and direction σ's do not."""
        value = np.asarray(self.sigma_position_px, np.float64) * factor
        return dataclasses.replace(self, sigma_position_px=value.tolist() if value.ndim
                                   else float(value))


@dataclasses.dataclass(frozen=True, eq=False)
class EnergyImage:
    """The image data the external energy reads, for one image (or pyramid
    level). Make with :func:`prepare_energy_image`.

    Attributes
    ----------
    magnitude : (H, W) float32
        Conditioned gradient magnitude in [0, 1].
    gradient : (H, W, 2) float32
        ``(g_x, g_y)``: the gradient direction scaled to the conditioned
        magnitude (length in [0, 1]).
    grey : (H, W) float32
        The blurred grey image, grey levels (region kind).
    raw_gradient : (H, W, 2) float32
        The Sobel gradient of the blurred image, grey levels per pixel.
    """

    magnitude: np.ndarray
    gradient: np.ndarray
    grey: np.ndarray
    raw_gradient: np.ndarray

    def __post_init__(self):
        # contiguous planes of the gradient, sampled one at a time
        planes = tuple(np.ascontiguousarray(self.gradient[:, :, c], dtype=np.float32)
                       for c in range(2))
        object.__setattr__(self, "_gradient_planes", planes)

    @property
    def shape(self) -> tuple[int, int]:
        return self.magnitude.shape

    @property
    def gradient_planes(self) -> tuple[np.ndarray, np.ndarray]:
        """``g_x`` and ``g_y`` of :attr:`gradient` as contiguous (H, W) float32."""
        return self._gradient_planes


# --------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------
def as_grey_float(image: np.ndarray) -> np.ndarray:
    """A grey float32 image from grey or BGR(A), uint8/uint16/float input.

    Parameters
    ----------
    image : (H, W) or (H, W, 3|4) array

    Returns
    -------
    (H, W) float32, grey levels of the input's range
    """
    import cv2

    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] in (3, 4):
        image = cv2.cvtColor(np.ascontiguousarray(image[:, :, :3]).astype(np.float32),
                             cv2.COLOR_BGR2GRAY)
    elif image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim != 2 or min(image.shape) < 2:
        raise HiatrackError(f"expected a grey or BGR image, got shape {image.shape}")
    return np.ascontiguousarray(image, dtype=np.float32)


def sobel_gradient(grey: np.ndarray, blur_sigma: float = 1.0) -> np.ndarray:
    """The Sobel gradient of the (optionally blurred) image.

    Parameters
    ----------
    grey : (H, W) float
    blur_sigma : float
        Gaussian σ in pixels before differentiation; 0: none.

    Returns
    -------
    (H, W, 2) float32
        ``(∂I/∂x, ∂I/∂y)`` in grey levels per pixel (the 3 × 3 Sobel kernels
        divided by 8).
    """
    import cv2

    grey = np.ascontiguousarray(grey, dtype=np.float32)
    if blur_sigma > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), blur_sigma, borderType=cv2.BORDER_REFLECT)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3, scale=0.125, borderType=cv2.BORDER_REFLECT)
    return np.stack([gx, gy], axis=-1)


def condition_magnitude(magnitude: np.ndarray, *, window: int = 15, gain: float = 2.0,
                        sigma_threshold: float | None = None) -> np.ndarray:
    """The conditioned Sobel image of §4.6 (Figure 4.1d).

    ``clip((m - μ) / (k max(σ, σ_min)), 0, 1)`` with ``μ``, ``σ`` the mean and
    standard deviation of ``m`` over the ``window × window`` neighbourhood
    of each pixel: the linear remapping where ``σ > σ_min``, a fixed gain
    below.

    Parameters
    ----------
    magnitude : (H, W) float
        Gradient magnitude, grey levels per pixel.
    window : int
        Odd neighbourhood side ``n``.
    gain : float
        ``k``.
    sigma_threshold : float or None
        ``σ_min``; None: twice the image's median magnitude.

    Returns
    -------
    (H, W) float32 in [0, 1]
    """
    import cv2

    m = np.ascontiguousarray(magnitude, dtype=np.float32)
    mean = cv2.blur(m, (window, window), borderType=cv2.BORDER_REFLECT)
    mean_sq = cv2.blur(m * m, (window, window), borderType=cv2.BORDER_REFLECT)
    sigma = np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))
    if sigma_threshold is None:
        sigma_threshold = 2.0 * float(np.median(m))
    floor = max(float(sigma_threshold), 1e-6)
    out = (m - mean) / (gain * np.maximum(sigma, floor))
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def prepare_energy_image(image: np.ndarray, config: EnergyConfig = EnergyConfig()) -> EnergyImage:
    """Everything the external energy samples, computed once per image.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array
        Grey or BGR.
    config : EnergyConfig

    Returns
    -------
    EnergyImage
    """
    import cv2

    grey = as_grey_float(image)
    raw = sobel_gradient(grey, config.blur_sigma)
    magnitude = np.sqrt(raw[..., 0] ** 2 + raw[..., 1] ** 2)
    if config.conditioned:
        strength = condition_magnitude(magnitude, window=config.window, gain=config.gain,
                                       sigma_threshold=config.sigma_threshold)
    else:
        top = float(np.percentile(magnitude, 99.0))
        strength = np.clip(magnitude / max(top, 1e-6), 0.0, 1.0).astype(np.float32)
    scale = np.divide(strength, magnitude, out=np.zeros_like(strength), where=magnitude > 1e-9)
    gradient = (raw * scale[..., None]).astype(np.float32)
    blurred = (cv2.GaussianBlur(grey, (0, 0), config.blur_sigma, borderType=cv2.BORDER_REFLECT)
               if config.blur_sigma > 0 else grey)
    return EnergyImage(strength, gradient, blurred, raw)


def sample_image(image: np.ndarray, x, y, *, border: str = "constant") -> np.ndarray:
    """Bilinear samples of an image at pixel positions (``cv2.remap``).

    Parameters
    ----------
    image : (H, W) or (H, W, C) float32
    x, y : arrays of one shape (*,)
        Pixel positions, origin at the centre of the top-left pixel.
    border : {"constant", "replicate"}
        Outside the image: 0, or the nearest pixel.

    Returns
    -------
    (*,) or (*, C) float32
    """
    import cv2

    x = np.asarray(x, np.float32)
    shape = x.shape
    y = np.broadcast_to(np.asarray(y, np.float32), shape)
    n = x.size
    # lay the samples out as a (rows, cols) map with both sides below SHRT_MAX:
    # split the shape where possible (no copy), else pad a flat layout
    cols = 1
    for dim in reversed(shape):
        if cols * dim > _REMAP_LIMIT:
            break
        cols *= dim
    rows = n // max(cols, 1)
    if n and rows <= _REMAP_LIMIT:
        mx, my = x.reshape(rows, cols), np.ascontiguousarray(y).reshape(rows, cols)
    else:
        rows = max(1, -(-n // _REMAP_ROW))
        cols = _REMAP_ROW if n > _REMAP_ROW else max(n, 1)
        pad = rows * cols - n
        mx = np.pad(x.ravel(), (0, pad)).reshape(rows, cols)
        my = np.pad(y.ravel(), (0, pad)).reshape(rows, cols)
    mode = cv2.BORDER_CONSTANT if border == "constant" else cv2.BORDER_REPLICATE
    image = np.asarray(image, dtype=np.float32)
    # one channel at a time: OpenCV interpolates single-channel float images
    # exactly, multi-channel ones with weights quantized to 1/32 pixel
    planes = [image] if image.ndim == 2 else [image[:, :, c] for c in range(image.shape[2])]
    out = [cv2.remap(np.ascontiguousarray(p), mx, my, cv2.INTER_LINEAR, borderMode=mode,
                     borderValue=0).reshape(-1)[:n].reshape(shape) for p in planes]
    return out[0] if image.ndim == 2 else np.stack(out, axis=-1)


# --------------------------------------------------------------------------
# External energy
# --------------------------------------------------------------------------
def polarity_sign(polarity: str | int) -> int:
    """+1, -1 or 0 (any) from a polarity name (``"auto"`` must have been
    resolved by :func:`measure_polarity` first) or a sign."""
    if isinstance(polarity, (int, np.integer)):
        if polarity not in (-1, 0, 1):
            raise ValueError(f"polarity sign must be -1, 0 or 1, got {polarity}")
        return int(polarity)
    table = {"positive": 1, "negative": -1, "any": 0}
    if polarity not in table:
        raise ValueError(f"polarity {polarity!r} must be resolved to a sign first")
    return table[polarity]


def measure_polarity(contour: HermiteContour, energy_image: EnergyImage,
                     samples_per_segment: int = 16, band_px: float = 6.0) -> int:
    """Which way the grey level rises across a contour: the sign of the sum
    of ``g · n`` over a band of ``±band_px`` along the normals of the contour
    (+1: brighter on the normal side), 0 where it is exactly balanced. The
    band makes the answer robust to an initial contour a few pixels off.

    Parameters
    ----------
    contour : HermiteContour
    energy_image : EnergyImage
    samples_per_segment : int
    band_px : float

    Returns
    -------
    int in {-1, 0, 1}
    """
    u = contour.sample_u(samples_per_segment)
    p = contour.evaluate(u)
    n = contour.normals(u)
    offsets = np.arange(-np.floor(band_px), np.floor(band_px) + 1.0)
    x = p[:, None, 0] + offsets * n[:, None, 0]
    y = p[:, None, 1] + offsets * n[:, None, 1]
    g = sample_image(energy_image.raw_gradient, x, y)
    return int(np.sign(np.sum(g[..., 0] * n[:, None, 0] + g[..., 1] * n[:, None, 1])))


def _sum_last(values):
    """Sum over the last axis (einsum: faster than ``sum`` for short axes)."""
    return np.einsum("...k->...", values)


def _clamp(values, sign: int):
    return np.abs(values) if sign == 0 else np.maximum(sign * values, 0.0)


def external_energy_from_samples(energy_image: EnergyImage, config: EnergyConfig, sign: int,
                                 x, y, dx, dy) -> np.ndarray:
    """External energy of curves given by samples (eq. 4.9, per segment).

    Parameters
    ----------
    energy_image : EnergyImage
    config : EnergyConfig
    sign : int
        Resolved polarity (+1, -1, 0).
    x, y : (*, K) float32
        Sample positions along each curve, pixels.
    dx, dy : (*, K) float32
        ``dQ/dt`` there (the arc-length weights and the normals).

    Returns
    -------
    (*,) float32 in [0, 1]
        ``1 - <d>``, the arc-length-weighted mean taken over the K samples.
    """
    speed = np.sqrt(dx * dx + dy * dy)
    total = _sum_last(speed)
    safe = np.where(total > 0, total, 1.0)
    if config.kind == "magnitude":
        d = sample_image(energy_image.magnitude, x, y)
        score = _sum_last(d * speed) / safe
    elif config.kind == "direction":
        gx_plane, gy_plane = energy_image.gradient_planes
        along_normal = sample_image(gy_plane, x, y) * dx - sample_image(gx_plane, x, y) * dy
        score = _sum_last(_clamp(along_normal, sign)) / safe  # Σ (g · n) |Q'| / Σ |Q'|
    else:
        score = _region_score(energy_image, config, sign, x, y, dx, dy, speed, safe)
    return np.where(total > 0, 1.0 - score, 1.0).astype(np.float32)


def _region_score(energy_image, config, sign, x, y, dx, dy, speed, total):
    """``δ² / (δ² + v_a + v_b + ε)`` with bands on the normal side (a) and
    the other side (b) of each curve."""
    safe_speed = np.where(speed > 0, speed, 1.0)
    nx, ny = -dy / safe_speed, dx / safe_speed
    depths = config.region_depth_px * (np.arange(config.region_layers) + 1.0) \
        / config.region_layers
    stats = []
    for side in (1.0, -1.0):
        px = x[..., None] + side * nx[..., None] * depths
        py = y[..., None] + side * ny[..., None] * depths
        v = sample_image(energy_image.grey, px, py, border="replicate")
        w = speed[..., None] / (total[..., None, None] * config.region_layers)
        mean = (v * w).sum(axis=(-2, -1))
        var = (v * v * w).sum(axis=(-2, -1)) - mean * mean
        stats.append((mean, np.maximum(var, 0.0)))
    (mean_a, var_a), (mean_b, var_b) = stats
    delta = _clamp(mean_a - mean_b, sign)
    d2 = delta * delta
    return d2 / (d2 + var_a + var_b + config.region_epsilon + 1e-12)


def segment_sample_counts(contour: HermiteContour, config: EnergyConfig) -> np.ndarray:
    """Samples per segment for the external energy: the segment's length
    over ``sample_spacing_px``, at least ``min_samples``.

    Returns
    -------
    (S,) int64
    """
    t = np.linspace(0.0, 1.0, 9)
    w = hermite_weights(t)
    H = contour.hermite_parameters()  # (S, 4, 2)
    pts = np.einsum("tk,skd->std", w, H)
    length = np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1)
    counts = np.ceil(length / config.sample_spacing_px).astype(np.int64)
    return np.maximum(counts, config.min_samples)


def external_energy(contour: HermiteContour, energy_image: EnergyImage, config: EnergyConfig,
                    sign: int, sample_counts=None) -> np.ndarray:
    """External energy of each segment of a contour (eq. 4.9).

    Parameters
    ----------
    contour : HermiteContour
    energy_image : EnergyImage
    config : EnergyConfig
    sign : int
        Resolved polarity.
    sample_counts : (S,) int, optional
        Samples per segment; default :func:`segment_sample_counts`.

    Returns
    -------
    (S,) float64 in [0, 1]
    """
    counts = segment_sample_counts(contour, config) if sample_counts is None \
        else np.asarray(sample_counts)
    H = contour.hermite_parameters()
    out = np.empty(contour.n_segments)
    for j, k in enumerate(counts):
        t = sample_parameters(int(k))
        pos = (hermite_weights(t) @ H[j]).astype(np.float32)
        der = (hermite_weights(t, 1) @ H[j]).astype(np.float32)
        out[j] = external_energy_from_samples(energy_image, config, sign, pos[None, :, 0],
                                              pos[None, :, 1], der[None, :, 0],
                                              der[None, :, 1])[0]
    return out


# --------------------------------------------------------------------------
# Internal energy
# --------------------------------------------------------------------------
def position_cost(points_px, expected_px, sigma_px) -> np.ndarray:
    """``|p - p̄|² / (2 σ²)`` (eq. 4.11 for the two coordinates of a point).

    Parameters
    ----------
    points_px : (*, 2)
    expected_px : (2,) or broadcastable
    sigma_px : float

    Returns
    -------
    (*,) float64
    """
    d = np.asarray(points_px, np.float64) - expected_px
    return np.sum(d * d, axis=-1) / (2.0 * sigma_px ** 2)


def tangent_cost(tangents, expected, sigma_length, sigma_direction_rad) -> np.ndarray:
    """Prior cost of tangents against an expected tangent (eq. 4.11 in the
    ``(l, φ)`` form): ``((l - l̄) / (σ_l l̄))² / 2 + (wrap(φ - φ̄) / σ_φ)² / 2``;
    ``l̄`` below 1 px counts as 1 px.

    Parameters
    ----------
    tangents : (*, 2)
    expected : (2,)
    sigma_length, sigma_direction_rad : float

    Returns
    -------
    (*,) float64
    """
    length, direction = tangent_length_direction(tangents)
    exp_length, exp_direction = tangent_length_direction(expected)
    ref = np.maximum(exp_length, 1.0)
    dl = (length - exp_length) / (sigma_length * ref)
    dphi = wrap_angle(direction - exp_direction) / sigma_direction_rad
    return 0.5 * (dl * dl + dphi * dphi)


@dataclasses.dataclass(frozen=True, eq=False)
class EnergyBreakdown:
    """The terms of ``E = E_int + E_ext`` (eq. 4.12) for one contour.

    Attributes
    ----------
    total : float
        ``external_weight Σ external + Σ position + Σ tangent_in + Σ tangent_out``.
    external : (S,) float64
        Per-segment ``E_ext`` (unweighted, in [0, 1]).
    position : (N,) float64
    tangent_in, tangent_out : (N,) float64
        Zero for the unused end tangents of an open contour.
    """

    total: float
    external: np.ndarray
    position: np.ndarray
    tangent_in: np.ndarray
    tangent_out: np.ndarray


def contour_energy(contour: HermiteContour, expected: HermiteContour,
                   energy_image: EnergyImage, config: EnergyConfig, prior: ShapePrior,
                   sign: int, sample_counts=None) -> EnergyBreakdown:
    """The whole energy of eq. 4.12 for one contour, evaluated directly.

    This is the reference the dynamic programme of :mod:`hiatrack.contours.dp`
    minimizes (tests enumerate small problems with it).

    Parameters
    ----------
    contour : HermiteContour
    expected : HermiteContour
        ``H̄``, with the same number of points and closedness.
    energy_image : EnergyImage
    config : EnergyConfig
    prior : ShapePrior
    sign : int
        Resolved polarity.
    sample_counts : (S,) int, optional
        Samples per segment (default from ``contour``).

    Returns
    -------
    EnergyBreakdown
    """
    if expected.n_points != contour.n_points or expected.closed != contour.closed:
        raise HiatrackError("the expected contour must have the same points and closedness")
    s_pos, s_len, s_dir = prior.sigmas(contour.n_points)
    ext = external_energy(contour, energy_image, config, sign, sample_counts)
    pos = position_cost(contour.points, expected.points, s_pos)
    t_in = tangent_cost(contour.tangents_in, expected.tangents_in, s_len, s_dir)
    t_out = tangent_cost(contour.tangents_out, expected.tangents_out, s_len, s_dir)
    if not contour.closed:
        t_in[0] = 0.0
        t_out[-1] = 0.0
    total = config.external_weight * ext.sum() + pos.sum() + t_in.sum() + t_out.sum()
    return EnergyBreakdown(float(total), ext, pos, t_in, t_out)
