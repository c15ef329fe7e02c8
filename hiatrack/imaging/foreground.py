"""Foreground regions by background subtraction (dissertation §3.4, §3.5).

The initialization of §3.4 "starts with background subtraction, followed by
a thresholding operation to determine the region of interest", and the image
analysis of §3.5 first applies "background subtraction ... to obtain a
foreground region which is then used as a mask for the edge segments". The
dissertation gives no details; this module makes the step precise:

1. **Lighting compensation.** The background is predicted as
   ``g_c * background_c`` per channel c, clipped to [0, 255]: a global gain
   per channel (camera auto-exposure and white balance, a dimmer room). The
   gain is the median of ``image_c / background_c`` over pixels that are
   likely background (see Estimates below).

   Why not the brightness/chromaticity distortion model of Horprasert et al.
   (1999), which lets *every pixel* scale freely within a brightness band
   and tests chromaticity alone? It accepts any object whose colour is a
   darker or lighter version of the background behind it (dark trousers
   over a grey floor, a white shirt over a cream wall) and chromaticity is
   unreliable in dark pixels; what it buys, local shadows and highlights,
   the synthesized recordings do not have. A global gain is 3 parameters
   fitted to tens of thousands of pixels: it costs no sensitivity.
2. **Score.** The residual ``r_c = image_c - min(g_c background_c, 255)``
   is scaled by each channel's noise level ``σ_c`` and combined as
   ``d = sqrt(mean_c (r_c / σ_c)^2)`` (the RMS over channels of the
   per-channel z-scores). All channels count, so a change of hue at equal
   brightness (the contrasting sleeves of §3.7) is as visible as one of
   brightness. For Gaussian noise alone ``E[d^2] = 1``.
3. **Threshold** ``d > τ`` with ``τ = max(k, m / σ)``: ``k`` noise σ
   (``threshold_sigma``), but never less than ``m`` grey levels
   (``min_threshold``; σ the RMS of the ``σ_c``) so that clean images do
   not turn compression noise into foreground.
4. **Boundary rule.** At a silhouette edge a blurred pixel mixes the person
   and the background, ``image = α person + (1 - α) background``, so its
   score is ``α`` times the score of the interior next to it. A pixel over
   the threshold is kept only when ``d >= boundary_fraction * max(d over its
   3 x 3 neighbourhood)``: with 0.5, a pixel is foreground when its centre
   is inside the silhouette (for a straight edge and a symmetric blur) —
   the pixel-centre rule of the synthesized labels. A plain threshold
   instead keeps every pixel that the blur reaches (and JPEG's colour
   subsampling reaches two pixels), fattening the region by about a pixel
   all round.
5. **Clean-up.** Morphological opening then closing (discs of
   ``open_radius``, ``close_radius``), connected regions (8-connected)
   smaller than ``min_area`` pixels dropped, and optionally holes
   (4-connected background regions not touching the image border, up to
   ``max_hole_area``) filled. The fill is off by default: the gaps between
   an arm and the torso are real background.

Estimates
---------
The gain and the noise are estimated on every second row and column,
twice: first over all of those pixels, then over the ones farther than
about 4 pixels from the foreground that the first estimate gives. Both are
medians, which ignore a foreground covering less than half of the pixels.
The noise level of channel c is ``1.4826 * median |r_c|`` (the MAD of a
zero-centred residual), the median taken *as grouped data* in bins of one
grey level (interpolated within its bin): 8-bit residuals are integers, so
their plain median is a whole number and the MAD of a noise of σ = 2 comes
out as 1.48 or 2.97. Lighting compensation needs at least 64 sampled pixels
of background level >= 16 per channel (else ``status == "uncompensated"``).

:func:`estimate_background` is the per-pixel temporal median of a sample of
frames. It is the background only where the people leave the pixel in more
than half of the sampled frames.

References
----------
.. [1] D. M. Gavrila, "Vision-based 3-D tracking of humans in action",
   PhD thesis, University of Maryland, 1996, §3.4 "Initialization", §3.5.
.. [2] T. Horprasert, D. Harwood, L. S. Davis, "A statistical approach for
   real-time robust background subtraction and shadow detection", ICCV
   Frame-Rate Workshop, 1999 (the alternative weighed in step 1).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Sequence

import numpy as np

from hiatrack.errors import HiatrackError

#: Background levels below this (grey levels) are not used to estimate the
#: gain: their ratios are dominated by noise.
_MIN_GAIN_LEVEL = 16.0
#: Fewest usable pixels for a gain or noise estimate.
_MIN_ESTIMATE_PIXELS = 64
#: Floor of the noise estimate, grey levels (8-bit rounding alone gives 0.29).
_SIGMA_FLOOR = 0.5
#: Pixels this far (px) from the first foreground are "likely background".
_BACKGROUND_MARGIN = 3
#: MAD to σ for a Gaussian: 1 / Φ⁻¹(3/4).
_MAD_TO_SIGMA = 1.482602218505602


@dataclasses.dataclass(frozen=True)
class ForegroundConfig:
    """Settings of :func:`subtract_background` (module docstring, steps 1-5).

    Attributes
    ----------
    threshold_sigma : float
        ``k``: a pixel is foreground when its score exceeds this many noise σ.
    min_threshold : float
        ``m``, grey levels (RMS over the channels): the threshold never falls
        below it, whatever the estimated noise.
    boundary_fraction : float
        In [0, 1). A pixel must score at least this fraction of the highest
        score in its 3 x 3 neighbourhood (0 turns the rule off).
    open_radius, close_radius : int
        Radii (px) of the discs of the morphological opening and the
        closing that follows it; 0 skips the operation.
    min_area : int
        Connected foreground regions of fewer pixels are dropped.
    fill_holes : bool
        Fill holes of the foreground (background regions that do not touch
        the image border).
    max_hole_area : int or None
        With ``fill_holes``, fill only holes of at most this many pixels
        (None: every hole).
    compensate_lighting : bool
        Estimate the per-channel gain (step 1); False keeps it at 1.
    """

    threshold_sigma: float = 5.0
    min_threshold: float = 8.0
    boundary_fraction: float = 0.5
    open_radius: int = 1
    close_radius: int = 1
    min_area: int = 30
    fill_holes: bool = False
    max_hole_area: int | None = None
    compensate_lighting: bool = True

    def __post_init__(self):
        _check_real(self.threshold_sigma, "threshold_sigma", low=0.0, low_open=True)
        _check_real(self.min_threshold, "min_threshold", low=0.0)
        _check_real(self.boundary_fraction, "boundary_fraction", low=0.0, high=1.0)
        for name in ("open_radius", "close_radius", "min_area"):
            _check_int(getattr(self, name), name)
        if self.max_hole_area is not None:
            _check_int(self.max_hole_area, "max_hole_area")
        for name in ("fill_holes", "compensate_lighting"):
            if not isinstance(getattr(self, name), bool):
                raise HiatrackError(
                    f"foreground {name} must be true or false, got {getattr(self, name)!r}"
                )


def _check_real(value, name, *, low, low_open=False, high=None):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise HiatrackError(f"foreground {name} must be a finite number, got {value!r}")
    if value < low or (low_open and value == low) or (high is not None and value >= high):
        bound = f"> {low}" if low_open else f">= {low}"
        if high is not None:
            bound += f" and < {high}"
        raise HiatrackError(f"foreground {name} must be {bound}, got {value!r}")


def _check_int(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise HiatrackError(f"foreground {name} must be a non-negative integer, got {value!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Foreground:
    """Result of :func:`subtract_background`. Arrays are read-only.

    Attributes
    ----------
    mask : (H, W) bool
        Foreground pixels, indexed [row, col].
    difference : (H, W) float32
        The score ``d`` (module docstring, step 2), in noise σ: the RMS over
        channels of ``(image_c - min(gain_c background_c, 255)) / noise_sigma_c``.
    noise_sigma : (C,) float64
        Estimated noise σ per channel, grey levels (C = 3 for BGR, 1 for grey).
    gain : (C,) float64
        Lighting compensation used: the background was scaled by it.
    threshold : float
        The threshold applied to ``difference``: ``max(threshold_sigma,
        min_threshold / RMS(noise_sigma))``.
    status : str
        ``"ok"``, or ``"uncompensated"`` when lighting compensation was asked
        for but too few bright background pixels were found to estimate a
        gain (it was left at 1).
    """

    mask: np.ndarray
    difference: np.ndarray
    noise_sigma: np.ndarray
    gain: np.ndarray
    threshold: float
    status: str = "ok"

    def __post_init__(self):
        for name in ("mask", "difference", "noise_sigma", "gain"):
            getattr(self, name).setflags(write=False)


def subtract_background(
    image: np.ndarray, background: np.ndarray, config: ForegroundConfig = ForegroundConfig()
) -> Foreground:
    """Foreground region of ``image`` against an empty-scene ``background``.

    Implements the background subtraction and thresholding of §3.4
    "Initialization" and §3.5 with lighting compensation, a robust noise
    estimate, a boundary rule and morphological clean-up (module docstring).

    Parameters
    ----------
    image : (H, W, 3) uint8 BGR, or (H, W) uint8 grey
        The frame, indexed [row, col].
    background : same shape and dtype as ``image``
        The scene without people (e.g. :func:`estimate_background`).
    config : ForegroundConfig

    Returns
    -------
    Foreground

    Raises
    ------
    HiatrackError
        When an input is not a uint8 grey or BGR image, or the two shapes
        differ.
    """
    import cv2

    frame = _as_image(image, "image")
    empty = _as_image(background, "background")
    if frame.shape != empty.shape:
        raise HiatrackError(
            f"image and background must have the same shape, got {image.shape} and "
            f"{background.shape}"
        )
    if not isinstance(config, ForegroundConfig):
        raise HiatrackError(f"config must be a ForegroundConfig, got {type(config).__name__}")
    # Channel planes (C, H, W), contiguous; the estimates use every second
    # row and column (a quarter of the pixels is plenty for 3 medians each).
    frame = np.ascontiguousarray(np.moveaxis(frame, 2, 0), dtype=np.float32)
    empty = np.ascontiguousarray(np.moveaxis(empty, 2, 0), dtype=np.float32)
    frame_s = np.ascontiguousarray(frame[:, ::2, ::2])
    empty_s = np.ascontiguousarray(empty[:, ::2, ::2])

    likely_background = np.ones(frame_s.shape[1:], bool)
    for first in (True, False):
        if config.compensate_lighting:
            gain, found = _estimate_gain(frame_s, empty_s, likely_background)
        else:
            gain, found = np.ones(len(frame)), True
        residual = _residual(frame_s, empty_s, gain)
        sigma = _estimate_noise(residual, likely_background)
        threshold = max(config.threshold_sigma, config.min_threshold / _rms(sigma))
        if first:
            above = _score(residual, sigma) > threshold
            # The margin in the half-resolution grid: ceil(margin / 2).
            radius = (_BACKGROUND_MARGIN + 1) // 2
            near = cv2.dilate(above.view(np.uint8), _disc(radius)).view(bool)
            if np.count_nonzero(~near) >= _MIN_ESTIMATE_PIXELS:
                likely_background = ~near
    status = "ok" if found else "uncompensated"
    score = _score(_residual(frame, empty, gain), sigma)
    above = score > threshold

    if config.boundary_fraction > 0:
        neighbourhood_max = cv2.dilate(score, np.ones((3, 3), np.uint8))
        above &= score >= config.boundary_fraction * neighbourhood_max
    mask = _clean(above, config)
    return Foreground(mask, score, sigma, gain, float(threshold), status)


def _as_image(image, what: str) -> np.ndarray:
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise HiatrackError(f"{what} must be a uint8 image, got dtype {arr.dtype}")
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim != 3 or arr.shape[2] not in (1, 3) or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise HiatrackError(f"{what} must be (H, W) grey or (H, W, 3) BGR, got {arr.shape}")
    return arr


def _disc(radius: int) -> np.ndarray:
    import cv2

    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def _estimate_gain(frame, empty, likely_background) -> tuple[np.ndarray, bool]:
    """(C,) median of frame / background per channel (planes (C, H, W)) over
    likely background pixels that are bright enough and not saturated;
    (ones, False) when too few are left in a channel."""
    gain = np.ones(len(frame))
    for c in range(len(frame)):
        usable = likely_background & (empty[c] >= _MIN_GAIN_LEVEL) & (frame[c] < 255)
        if np.count_nonzero(usable) < _MIN_ESTIMATE_PIXELS:
            return np.ones(len(frame)), False
        gain[c] = np.median(frame[c][usable] / empty[c][usable])
    return gain, True


def _residual(frame, empty, gain) -> np.ndarray:
    """(C, H, W) float32 ``frame - min(gain * empty, 255)``."""
    predicted = empty * gain.astype(np.float32)[:, None, None]
    np.minimum(predicted, 255.0, out=predicted)
    return np.subtract(frame, predicted, out=predicted)


def _score(residual, sigma) -> np.ndarray:
    """(H, W) float32 RMS over channels of ``residual / sigma``."""
    total = np.zeros(residual.shape[1:], np.float32)
    for plane, s in zip(residual, sigma):
        total += np.square(plane * np.float32(1.0 / s))
    total *= np.float32(1.0 / len(residual))
    return np.sqrt(total, out=total)


def _estimate_noise(residual, likely_background) -> np.ndarray:
    """(C,) float64 robust noise σ per channel: 1.4826 times the grouped
    median of |residual| over the likely background, floored."""
    sigma = np.empty(len(residual))
    for c in range(len(residual)):
        sigma[c] = _MAD_TO_SIGMA * _grouped_median(np.abs(residual[c][likely_background]))
    return np.maximum(sigma, _SIGMA_FLOOR)


def _grouped_median(values: np.ndarray) -> float:
    """Median of non-negative ``values`` as grouped data: bins
    ``[j - 1/2, j + 1/2)`` (the first ``[0, 1/2)``), linear within the bin
    that holds the middle. Equal to the plain median to within one bin, and
    unbiased for rounded data."""
    bins = np.floor(values + 0.5).astype(np.int64)
    counts = np.bincount(bins)
    cumulative = np.cumsum(counts)
    half = 0.5 * values.size
    j = int(np.searchsorted(cumulative, half))
    below = cumulative[j - 1] if j > 0 else 0
    low = max(j - 0.5, 0.0)
    return low + (half - below) / counts[j] * (j + 0.5 - low)


def _clean(above: np.ndarray, config: ForegroundConfig) -> np.ndarray:
    """Opening, closing, small regions dropped, holes filled (step 5)."""
    import cv2

    mask = above.view(np.uint8)
    if config.open_radius:
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, _disc(config.open_radius))
    if config.close_radius:
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _disc(config.close_radius))
    if config.min_area > 1:
        n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        keep = stats[:, cv2.CC_STAT_AREA] >= config.min_area
        keep[0] = False
        mask = keep[labels].view(np.uint8)
    mask = mask.astype(bool)
    if config.fill_holes:
        n, labels, stats, _ = cv2.connectedComponentsWithStats(
            (~mask).view(np.uint8), connectivity=4
        )
        hole = np.ones(n, bool)
        hole[0] = False
        for edge in (labels[0], labels[-1], labels[:, 0], labels[:, -1]):
            hole[edge] = False
        if config.max_hole_area is not None:
            hole &= stats[:, cv2.CC_STAT_AREA] <= config.max_hole_area
        mask |= hole[labels]
    return mask


def sample_frame_indices(n_frames: int, n_samples: int) -> np.ndarray:
    """Evenly spread frame indices: the frame at the middle of each of
    ``n_samples`` equal stretches of the sequence (frame k spanning [k, k+1)).

    Parameters
    ----------
    n_frames : int
        Length of the sequence (>= 1).
    n_samples : int
        Wanted number of indices (>= 1).

    Returns
    -------
    (n,) int64
        ``floor((i + 1/2) n_frames / n)`` for ``i = 0 .. n-1``, with
        ``n = min(n_samples, n_frames)``: strictly increasing, all frames
        when ``n_samples >= n_frames``.
    """
    for name, value in (("n_frames", n_frames), ("n_samples", n_samples)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise HiatrackError(f"{name} must be a positive integer, got {value!r}")
    n = min(int(n_samples), int(n_frames))
    # Integer arithmetic: (2i + 1) n_frames // (2n), exact and strictly
    # increasing since n_frames / n >= 1.
    return (2 * np.arange(n, dtype=np.int64) + 1) * int(n_frames) // (2 * n)


def estimate_background(frames, *, n_samples: int | None = 25) -> np.ndarray:
    """Background image as the per-pixel temporal median of a frame sample.

    Parameters
    ----------
    frames : (T, H, W, 3) or (T, H, W) uint8 array, or sequence of T images
        BGR or grey frames of one camera, all the same shape. A sequence is
        only indexed at the sampled positions (it may read frames lazily).
    n_samples : int or None
        How many frames to use, spread by :func:`sample_frame_indices`
        (None: all).

    Returns
    -------
    (H, W, 3) or (H, W) uint8
        Per pixel and channel the median of the sampled frames; for an even
        number of samples the mean of the two middle values, rounded half up.
        It shows the empty scene only where the people are absent from a
        pixel in more than half of the samples.

    Raises
    ------
    HiatrackError
        When there are no frames, a frame is not uint8 grey or BGR, or the
        shapes differ.
    """
    if isinstance(frames, (str, bytes)) or not isinstance(frames, (np.ndarray, Sequence)):
        raise HiatrackError(f"frames must be an array or a sequence, got {type(frames).__name__}")
    if isinstance(frames, np.ndarray) and frames.ndim not in (3, 4):
        raise HiatrackError(f"frames must be (T, H, W[, 3]), got shape {frames.shape}")
    if len(frames) == 0:
        raise HiatrackError("frames is empty: no frame to estimate a background from")
    count = len(frames) if n_samples is None else n_samples
    indices = sample_frame_indices(len(frames), count)
    stack = []
    for i in indices:
        frame = np.asarray(frames[int(i)])
        _as_image(frame, f"frame {int(i)}")
        if stack and frame.shape != stack[0].shape:
            raise HiatrackError(
                f"frame {int(i)} has shape {frame.shape}, frame {int(indices[0])} {stack[0].shape}"
            )
        stack.append(frame)
    stack = np.stack(stack)
    n = len(stack)
    middle = sorted({(n - 1) // 2, n // 2})
    ordered = np.partition(stack, middle, axis=0)
    low = ordered[(n - 1) // 2].astype(np.uint16)
    high = ordered[n // 2].astype(np.uint16)
    return ((low + high + 1) // 2).astype(np.uint8)
