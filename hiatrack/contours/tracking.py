"""Contour tracking over image sequences (dissertation §4.5).

Motion and deformation are decoupled. For every frame:

1. **Transformation** ``T = (t, φ, s)`` (translation, rotation, scale) by
   template matching on a Gaussian-blurred gradient image: the undeformed
   shape of the last frame is placed by every ``T`` on a grid around the
   predicted ``T̄`` and scored by the mean blurred gradient along it (the
   gradient's component along the contour normal, clamped by the polarity,
   for the "direction" and "region" energies; its magnitude for
   "magnitude"); the grid is then refined around the best ``T`` with
   halved steps (:func:`match_transform`).
2. **Deformation** by the DP of §4.4 (:func:`hiatrack.contours.dp.optimize_contour`),
   starting from the transformed contour, which is also the expected contour
   ``H̄`` of the prior: the transformation is not penalized, only further
   change (§4.3).

``T`` is absolute: it maps the *reference frame* (the initial contour's
coordinates, about the centroid of its control points) to the frame. The
shape carried from frame to frame is the last contour mapped back by its
``T``, ``D(t) = T(t)^-1 H(t)``; the prediction is ``H̄(t+1) = T̄(t+1) D(t)``.
``T̄(t+1) = T(t)`` by default ("constant", as the dissertation used), or the
value at ``t+1`` of polynomials of order ``n`` fitted to the last ``M``
transformations ("polynomial").
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.contours.dp import (
    ContourFit,
    SearchConfig,
    energy_pyramid,
    optimize_contour,
    resolve_sign,
)
from hiatrack.contours.energies import (
    EnergyConfig,
    ShapePrior,
    as_grey_float,
    sample_image,
    sobel_gradient,
)
from hiatrack.contours.hermite import HermiteContour, SimilarityTransform
from hiatrack.errors import HiatrackError

PREDICTIONS = ("constant", "polynomial")


@dataclasses.dataclass(frozen=True)
class TransformSearchConfig:
    """The template-matching stage of §4.5.

    Attributes
    ----------
    enabled : bool
        Off: ``T = T̄`` (the DP alone follows the contour).
    translation_range_px, translation_step_px : float
        Grid of translations ``±range`` around the prediction, pixels.
    rotation_range_deg, rotation_step_deg : float
        Grid of rotations, degrees.
    scale_range, scale_step : float
        Grid of relative scales ``1 ± range``.
    blur_sigma : float
        σ of the Gaussian blur of the gradient image, pixels.
    refine_rounds : int
        Rounds of a 3⁴ grid with halved steps around the best ``T``.
    sample_spacing_px : float
        Spacing of the template's samples along the contour.
    """

    enabled: bool = True
    translation_range_px: float = 10.0
    translation_step_px: float = 2.0
    rotation_range_deg: float = 6.0
    rotation_step_deg: float = 2.0
    scale_range: float = 0.06
    scale_step: float = 0.02
    blur_sigma: float = 2.0
    refine_rounds: int = 2
    sample_spacing_px: float = 2.0

    def __post_init__(self):
        for name in ("translation_range_px", "rotation_range_deg", "scale_range",
                     "blur_sigma"):
            if getattr(self, name) < 0:
                raise HiatrackError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("translation_step_px", "rotation_step_deg", "scale_step",
                     "sample_spacing_px"):
            if not getattr(self, name) > 0:
                raise HiatrackError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.scale_range >= 1:
            raise HiatrackError(f"scale_range must be < 1, got {self.scale_range}")
        if self.refine_rounds < 0:
            raise HiatrackError(f"refine_rounds must be >= 0, got {self.refine_rounds}")


@dataclasses.dataclass(frozen=True)
class TrackingConfig:
    """Everything the tracker needs.

    Attributes
    ----------
    energy : EnergyConfig
    prior : ShapePrior
    search : SearchConfig
    transform : TransformSearchConfig
    prediction : {"constant", "polynomial"}
    prediction_order : int
        ``n`` of the polynomial predictor.
    prediction_window : int
        ``M``, the transformations it is fitted to (at least ``n + 1`` are
        needed; with fewer the predictor falls back to the lower order the
        history allows).
    later_levels : int or None
        Pyramid levels of the DP in frames after the first, once template
        matching has placed the contour (None: ``search.levels``).
    later_start_scale : float
        Factor on the DP's search ranges in those frames (the first frame
        starts at 1): the matched contour is close already.
    """

    energy: EnergyConfig = EnergyConfig()
    prior: ShapePrior = ShapePrior()
    search: SearchConfig = SearchConfig()
    transform: TransformSearchConfig = TransformSearchConfig()
    prediction: str = "constant"
    prediction_order: int = 1
    prediction_window: int = 4
    later_levels: int | None = 1
    later_start_scale: float = 0.5

    def __post_init__(self):
        if self.prediction not in PREDICTIONS:
            raise HiatrackError(f"prediction must be one of {', '.join(PREDICTIONS)}, got "
                                f"{self.prediction!r}")
        if self.prediction_order < 0 or self.prediction_window < 1:
            raise HiatrackError("prediction_order must be >= 0 and prediction_window >= 1")
        if self.later_levels is not None and self.later_levels < 1:
            raise HiatrackError(f"later_levels must be >= 1, got {self.later_levels}")
        if not 0 < self.later_start_scale <= 1:
            raise HiatrackError(f"later_start_scale must be in (0, 1], got "
                                f"{self.later_start_scale}")

    def search_for_frame(self, index: int) -> tuple[SearchConfig, float]:
        """The DP search of frame ``index`` (0-based) and its start scale."""
        if index == 0:
            return self.search, 1.0
        levels = self.search.levels if self.later_levels is None else self.later_levels
        return dataclasses.replace(self.search, levels=levels), self.later_start_scale


@dataclasses.dataclass(frozen=True, eq=False)
class FrameResult:
    """The contour found in one frame.

    Attributes
    ----------
    contour : HermiteContour
        ``H(t)``, pixels.
    transform : SimilarityTransform
        ``T(t)`` from the reference frame.
    start : HermiteContour
        The contour the DP started from, ``T(t) D(t-1)`` (also ``H̄``).
    energy : float
        The DP energy (eq. 4.12) at the finest level.
    match_score : float
        Template-matching score of ``T(t)`` (mean blurred gradient), or NaN
        when the search is off.
    converged : bool
        The DP's search range shrank to its end before the pass limit.
    passes : int
    sign : int
        Polarity used.
    """

    contour: HermiteContour
    transform: SimilarityTransform
    start: HermiteContour
    energy: float
    match_score: float
    converged: bool
    passes: int
    sign: int


# --------------------------------------------------------------------------
# Template matching
# --------------------------------------------------------------------------
def matching_image(image: np.ndarray, config: TransformSearchConfig,
                   energy: EnergyConfig) -> np.ndarray:
    """The Gaussian-blurred gradient image the template matching reads.

    Returns
    -------
    (H, W, 2) float32
        Blurred ``(g_x, g_y)`` (grey levels per pixel), normalized so that
        its largest magnitude (99.5th percentile) is 1.
    """
    import cv2

    grad = sobel_gradient(as_grey_float(image), energy.blur_sigma)
    if config.blur_sigma > 0:
        grad = cv2.GaussianBlur(grad, (0, 0), config.blur_sigma, borderType=cv2.BORDER_REFLECT)
    mag = np.sqrt((grad ** 2).sum(axis=2))
    top = float(np.percentile(mag, 99.5))
    return (grad / max(top, 1e-6)).astype(np.float32)


def _template(shape: HermiteContour, spacing_px: float):
    """Dense points and unit normals of a shape for matching."""
    per = max(4, int(np.ceil(shape.length() / shape.n_segments / spacing_px)))
    u = shape.sample_u(per)
    return shape.evaluate(u), shape.normals(u)


def _scores(grad, points, normals, centre, params, sign, kind):
    """Mean score of the template placed by each transform (vectorized).

    params : (C, 4) tx, ty, rotation_rad, scale. Returns (C,) float64.
    """
    tx, ty, rot, scale = params.T
    c, s = np.cos(rot), np.sin(rot)
    rel = points - centre
    x = centre[0] + tx[:, None] + scale[:, None] * (c[:, None] * rel[:, 0] - s[:, None] * rel[:, 1])
    y = centre[1] + ty[:, None] + scale[:, None] * (s[:, None] * rel[:, 0] + c[:, None] * rel[:, 1])
    nx = c[:, None] * normals[:, 0] - s[:, None] * normals[:, 1]
    ny = s[:, None] * normals[:, 0] + c[:, None] * normals[:, 1]
    g = sample_image(grad, x, y)
    if kind == "magnitude":
        value = np.sqrt(g[..., 0] ** 2 + g[..., 1] ** 2)
    else:
        along = g[..., 0] * nx + g[..., 1] * ny
        value = np.abs(along) if sign == 0 else np.maximum(sign * along, 0.0)
    return value.mean(axis=1).astype(np.float64)


def _grid(centre_params, half_counts, steps):
    axes = [c + step * np.arange(-h, h + 1) for c, h, step in zip(centre_params, half_counts,
                                                                   steps)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def match_transform(grad: np.ndarray, shape: HermiteContour, predicted: SimilarityTransform,
                    config: TransformSearchConfig, *, sign: int,
                    kind: str = "direction") -> tuple[SimilarityTransform, float]:
    """The best transformation of ``shape`` near ``predicted`` (§4.5).

    Parameters
    ----------
    grad : (H, W, 2) float32
        :func:`matching_image` of the frame.
    shape : HermiteContour
        The undeformed shape, reference coordinates.
    predicted : SimilarityTransform
        ``T̄``; its centre is the reference centre.
    config : TransformSearchConfig
    sign : int
        Polarity (+1, -1, 0).
    kind : str
        Energy kind ("magnitude" scores the gradient magnitude).

    Returns
    -------
    transform : SimilarityTransform
    score : float
        Mean score along the placed template.
    """
    points, normals = _template(shape, config.sample_spacing_px)
    centre = predicted.centre
    steps = np.array([config.translation_step_px, config.translation_step_px,
                      np.radians(config.rotation_step_deg), config.scale_step])
    ranges = np.array([config.translation_range_px, config.translation_range_px,
                       np.radians(config.rotation_range_deg), config.scale_range])
    half = np.floor(ranges / steps + 1e-9).astype(int)
    best = predicted.params
    params = _grid(best, half, steps)
    params[:, 3] = best[3] * (1.0 + (params[:, 3] - best[3]))  # relative scale
    scores = _scores(grad, points, normals, centre, params, sign, kind)
    k = int(np.argmax(scores))
    best, best_score = params[k], float(scores[k])
    for _ in range(config.refine_rounds):
        steps = steps / 2.0
        live = (ranges > 0).astype(int)
        params = _grid(best, live, steps)
        params[:, 3] = best[3] * (1.0 + (params[:, 3] - best[3]))
        scores = _scores(grad, points, normals, centre, params, sign, kind)
        k = int(np.argmax(scores))
        if scores[k] > best_score:
            best, best_score = params[k], float(scores[k])
    return SimilarityTransform.from_params(best, centre), best_score


# --------------------------------------------------------------------------
# Prediction
# --------------------------------------------------------------------------
def predict_transform(history: list, config: TrackingConfig, centre) -> SimilarityTransform:
    """``T̄(t+1)`` from the transformations found so far (§4.5).

    Parameters
    ----------
    history : list of SimilarityTransform
        ``T(0) .. T(t)``; empty: the identity.
    config : TrackingConfig
    centre : (2,) float
        Reference centre.

    Returns
    -------
    SimilarityTransform
    """
    if not history:
        return SimilarityTransform(0.0, 0.0, 0.0, 1.0, centre)
    if config.prediction == "constant" or len(history) == 1:
        return history[-1]
    recent = np.array([h.params for h in history[-config.prediction_window:]])
    order = min(config.prediction_order, len(recent) - 1)
    times = np.arange(len(recent), dtype=np.float64)
    out = np.empty(4)
    for j in range(4):
        coef = np.polyfit(times, recent[:, j], order)
        out[j] = np.polyval(coef, float(len(recent)))
    out[3] = max(out[3], 1e-3)
    return SimilarityTransform.from_params(out, centre)


# --------------------------------------------------------------------------
# The tracker
# --------------------------------------------------------------------------
class ContourTracker:
    """Follow a contour through frames (§4.5).

    Parameters
    ----------
    initial : HermiteContour
        The contour in (or near) the first frame, pixels.
    config : TrackingConfig, optional

    Attributes
    ----------
    centre : (2,) float64
        Reference centre: centroid of the initial control points.
    shape : HermiteContour
        ``D(t)``, the current undeformed shape in reference coordinates.
    history : list of SimilarityTransform
    sign : int or None
        The polarity, fixed on the first frame.

    Examples
    --------
    >>> tracker = ContourTracker(initial, TrackingConfig())  # doctest: +SKIP
    >>> results = [tracker.step(image) for image in images]  # doctest: +SKIP
    """

    def __init__(self, initial: HermiteContour, config: TrackingConfig | None = None):
        self.config = TrackingConfig() if config is None else config
        self.centre = initial.points.mean(axis=0)
        self.shape = initial
        self.history: list = []
        self.sign: int | None = None

    def step(self, image: np.ndarray) -> FrameResult:
        """Find the contour in the next frame.

        Parameters
        ----------
        image : (H, W) or (H, W, 3) array
            Grey or BGR.

        Returns
        -------
        FrameResult
        """
        cfg = self.config
        search, start_scale = cfg.search_for_frame(len(self.history))
        pyramid = energy_pyramid(image, search.levels, cfg.energy)
        predicted = predict_transform(self.history, cfg, self.centre)
        if self.sign is None:
            self.sign = resolve_sign(cfg.energy.polarity, self.shape.transformed(predicted),
                                     pyramid[0])
        score = float("nan")
        transform = predicted
        if cfg.transform.enabled:
            grad = matching_image(image, cfg.transform, cfg.energy)
            transform, score = match_transform(grad, self.shape, predicted, cfg.transform,
                                               sign=self.sign, kind=cfg.energy.kind)
        start = self.shape.transformed(transform)
        fit: ContourFit = optimize_contour(image, start, start, energy=cfg.energy,
                                           prior=cfg.prior, search=search, sign=self.sign,
                                           pyramid=pyramid, start_scale=start_scale)
        self.history.append(transform)
        self.shape = fit.contour.transformed(transform.inverse())
        return FrameResult(fit.contour, transform, start, fit.energy, score, fit.converged,
                           fit.passes, self.sign)


def track_contour(images, initial: HermiteContour, config: TrackingConfig | None = None):
    """Track a contour through an iterable of images (a generator).

    Parameters
    ----------
    images : iterable of (H, W) or (H, W, 3) arrays
    initial : HermiteContour
    config : TrackingConfig, optional

    Yields
    ------
    FrameResult
        One per image, in order.
    """
    tracker = ContourTracker(initial, config)
    for image in images:
        yield tracker.step(image)
