"""The image-analysis component of §3.5, per camera and frame.

Steps, each a function of its own module:

1. edges: Canny with thresholds from the image, linked into ordered chains,
   tiny segments dropped, optionally split into constant-curvature pieces
   (:mod:`hiatrack.imaging.edges`);
2. foreground: background subtraction (:mod:`hiatrack.imaging.foreground`);
3. foreground edges: the segments masked by the dilated foreground;
4. model-guided filtering: segments whose directed chamfer distance to the
   predicted model contours (all units and people together) is below a
   threshold (:func:`~hiatrack.imaging.assign.filter_segments`);
5. edge assignment: each kept edge pixel to the nearest predicted unit, or
   the two nearest where ambiguous (:func:`~hiatrack.imaging.assign.assign_edges`).

The result feeds the chamfer scoring of hypotheses
(:class:`~hiatrack.imaging.score.SceneEdges`). Without a prediction (steps 4
and 5 need one) every foreground edge is kept and assigned to no unit.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.imaging.foreground import ForegroundConfig


@dataclasses.dataclass(frozen=True)
class AnalysisConfig:
    """Parameters of the image analysis (§3.5).

    Attributes
    ----------
    canny_low, canny_high : float or None
        Canny thresholds on the gradient magnitude; ``None``: derived from
        the image (:func:`~hiatrack.imaging.edges.canny_thresholds`).
    canny_percentile : float
        The derived high threshold is this percentile of the image's
        gradient magnitude (the low one 0.4 of it). 85 rather than the
        edge detector's own 90: the occluding contours between body parts
        of similar colour (an arm over the torso, the shirt over the
        trousers) are weak edges, and the clutter it lets in is removed by
        the foreground mask and the model-guided filter.
    blur_sigma : float
        Gaussian blur before edge detection, pixels.
    min_segment_length : int
        Linked segments shorter than this (pixels) are dropped, also after
        masking by the foreground.
    curvature_grouping : bool
        Split segments into constant-curvature pieces (§3.5) before
        filtering, so that a chain running from the body into clutter is
        judged piece by piece.
    curvature_tolerance_deg : float
        Largest deviation of the tangent angle from a constant-curvature fit
        within a piece, degrees.
    foreground : ForegroundConfig
    foreground_dilation_px : int
        The foreground is dilated by this radius before it masks the edges
        (the occluding contour lies on the region's border).
    filter_threshold_px : float
        Model-guided filtering: a segment is kept when its mean distance to
        the predicted contours is below this, pixels.
    assignment_ratio : float in (0, 1]
        A pixel goes to the two nearest units when the distance ratio
        ``d1 / d2`` exceeds it.
    assignment_max_px : float or None
        Pixels farther than this from every predicted contour are left
        unassigned; ``None``: no limit.
    metric : {"euclidean", "chamfer23"}
        Metric of the model distance maps.
    """

    canny_low: float | None = None
    canny_high: float | None = None
    canny_percentile: float = 85.0
    blur_sigma: float = 1.0
    min_segment_length: int = 5
    curvature_grouping: bool = True
    curvature_tolerance_deg: float = 15.0
    foreground: ForegroundConfig = ForegroundConfig()
    foreground_dilation_px: int = 3
    filter_threshold_px: float = 15.0
    assignment_ratio: float = 0.8
    assignment_max_px: float | None = None
    metric: str = "euclidean"

    def __post_init__(self):
        if not 0 < self.canny_percentile < 100:
            raise HiatrackError("image analysis: canny_percentile must be in (0, 100), got "
                                f"{self.canny_percentile}")
        if not self.blur_sigma >= 0:
            raise HiatrackError(f"image analysis: blur_sigma must be >= 0, got {self.blur_sigma}")
        if not (isinstance(self.min_segment_length, int) and self.min_segment_length >= 1):
            raise HiatrackError("image analysis: min_segment_length must be an integer >= 1, "
                                f"got {self.min_segment_length!r}")
        if not (isinstance(self.foreground_dilation_px, int) and self.foreground_dilation_px >= 0):
            raise HiatrackError("image analysis: foreground_dilation_px must be an integer >= 0, "
                                f"got {self.foreground_dilation_px!r}")
        if not self.filter_threshold_px > 0:
            raise HiatrackError("image analysis: filter_threshold_px must be positive, got "
                                f"{self.filter_threshold_px}")
        if not 0 < self.assignment_ratio <= 1:
            raise HiatrackError("image analysis: assignment_ratio must be in (0, 1], got "
                                f"{self.assignment_ratio}")
        if not self.curvature_tolerance_deg > 0:
            raise HiatrackError("image analysis: curvature_tolerance_deg must be positive, got "
                                f"{self.curvature_tolerance_deg}")
        if self.metric not in ("euclidean", "chamfer23"):
            raise HiatrackError(f"image analysis: unknown metric {self.metric!r}")


@dataclasses.dataclass(frozen=True)
class ViewAnalysis:
    """The image analysis of one camera's frame.

    Attributes
    ----------
    camera : str
    edges : EdgeSegments
        All linked edge segments; with curvature grouping, those that reach
        the dilated foreground split into constant-curvature pieces (the
        others, masked away from ``foreground_edges`` anyway, whole).
    foreground : Foreground
        The background subtraction.
    foreground_edges : EdgeSegments
        ``edges`` masked by the dilated foreground.
    kept : EdgeSegments
        The foreground edges that pass the model-guided filter (all of them
        without a prediction).
    membership : (N, U) bool
        ``membership[i, person * 5 + unit]``: pixel ``kept.points[i]`` is
        an edge of that unit. ``(N, 0)`` without a prediction.
    n_people : int
        People of the prediction (0 without one).
    """

    camera: str
    edges: object
    foreground: object
    foreground_edges: object
    kept: object
    membership: np.ndarray
    n_people: int

    def unit_points(self, person: int, unit: int) -> np.ndarray:
        """(N, 2) int32 scene edge pixels ``(x, y)`` assigned to a unit."""
        from hiatrack.body.pose import UNIT_NAMES

        return self.kept.points[self.membership[:, person * len(UNIT_NAMES) + unit]]

    def all_unit_points(self) -> list:
        """``[person][unit]`` of :meth:`unit_points`."""
        from hiatrack.body.pose import UNIT_NAMES

        return [[self.unit_points(k, u) for u in range(len(UNIT_NAMES))]
                for k in range(self.n_people)]


def dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """(H, W) bool mask dilated by a disc of ``radius`` pixels."""
    if radius <= 0:
        return mask
    import cv2

    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return cv2.dilate(mask.astype(np.uint8), kernel).astype(bool)


def analyze_view(image, background, config: AnalysisConfig = AnalysisConfig(), *,
                 predicted=None, camera: str = "", unit_maps=None,
                 maps=None) -> ViewAnalysis:
    """Run the image analysis of §3.5 on one camera's frame.

    Parameters
    ----------
    image : (H, W, 3) uint8 BGR (or (H, W) grey)
    background : (H, W, 3) uint8 BGR (or grey)
        The empty scene (``background/<camera>.png``, or one estimated with
        :func:`~hiatrack.imaging.foreground.estimate_background`).
    config : AnalysisConfig
    predicted : SynthView, optional, keyword-only
        The synthesized view of the predicted poses in this camera: its unit
        contours guide filtering and assignment.
    camera : str, keyword-only
        Camera name, for messages and the result.
    unit_maps : (K, 5, H, W) float32, optional, keyword-only
        :func:`~hiatrack.imaging.assign.unit_distance_maps` of ``predicted``
        if already computed.
    maps : MapCache, optional, keyword-only
        Where distance maps are kept and looked up (:func:`reassign`).
    """
    from hiatrack.imaging.edges import detect_edges, link_edges, split_constant_curvature
    from hiatrack.imaging.foreground import subtract_background

    image = np.asarray(image)
    if image.shape[:2] != np.asarray(background).shape[:2]:
        raise HiatrackError(f"camera {camera!r}: image {image.shape[1]}x{image.shape[0]} and "
                            f"background {background.shape[1]}x{background.shape[0]} differ in "
                            "size")
    edge_mask = detect_edges(image, low=config.canny_low, high=config.canny_high,
                             blur_sigma=config.blur_sigma, percentile=config.canny_percentile)
    edges = link_edges(edge_mask, min_length=config.min_segment_length)
    fg = subtract_background(image, background, config.foreground)
    near = dilate(fg.mask, config.foreground_dilation_px)
    if config.curvature_grouping:   # the chains that reach the foreground
        edges = split_constant_curvature(edges, tolerance_deg=config.curvature_tolerance_deg,
                                         min_length=config.min_segment_length, within=near)
    fg_edges = edges.masked(near, min_length=config.min_segment_length)
    if predicted is None:
        return ViewAnalysis(camera, edges, fg, fg_edges, fg_edges,
                            np.zeros((len(fg_edges.points), 0), bool), 0)
    if predicted.labels.shape != image.shape[:2]:
        raise HiatrackError(f"camera {camera!r}: the predicted view is "
                            f"{predicted.labels.shape[1]}x{predicted.labels.shape[0]}, the image "
                            f"{image.shape[1]}x{image.shape[0]}")
    plain = ViewAnalysis(camera, edges, fg, fg_edges, fg_edges,
                         np.zeros((len(fg_edges.points), 0), bool), 0)
    return reassign(plain, predicted, config, unit_maps=unit_maps, maps=maps)


def reassign(analysis: ViewAnalysis, predicted, config: AnalysisConfig = AnalysisConfig(), *,
             unit_maps=None, maps=None) -> ViewAnalysis:
    """Steps 4–5 of the analysis (model-guided filtering and edge
    assignment) redone for another prediction, on the edges and foreground
    already found.

    Parameters
    ----------
    analysis : ViewAnalysis
        Of the same frame and camera (with or without a prediction).
    predicted : SynthView
    config : AnalysisConfig
    unit_maps : (K, 5, H, W) float32, optional, keyword-only
    maps : MapCache, optional, keyword-only
        Where the units' distance maps are kept and looked up
        (:class:`~hiatrack.imaging.distance.MapCache`).

    Returns
    -------
    ViewAnalysis
    """
    from hiatrack.imaging.assign import assign_edges, filter_segments, unit_map_list

    if predicted.labels.shape != analysis.foreground.mask.shape:
        raise HiatrackError(f"camera {analysis.camera!r}: the predicted view is "
                            f"{predicted.labels.shape[1]}x{predicted.labels.shape[0]}, the image "
                            f"{analysis.foreground.mask.shape[1]}x"
                            f"{analysis.foreground.mask.shape[0]}")
    if unit_maps is None:   # the maps, not stacked (most are kept ones)
        flat_maps = unit_map_list(predicted, metric=config.metric, maps=maps)
        n_people = len(predicted.contours)
    else:
        flat_maps = list(unit_maps.reshape((-1,) + unit_maps.shape[2:]))
        n_people = unit_maps.shape[0]
    model_map = flat_maps[0].copy()          # the minimum over the units
    for m in flat_maps[1:]:
        np.minimum(model_map, m, out=model_map)
    kept = filter_segments(analysis.foreground_edges, model_map, config.filter_threshold_px)
    membership = assign_edges(kept.points, flat_maps, ratio=config.assignment_ratio,
                              max_distance=config.assignment_max_px)
    return dataclasses.replace(analysis, kept=kept, membership=membership, n_people=n_people)


def scene_edges(analyses, *, metric: str = "euclidean", maps=None):
    """:class:`~hiatrack.imaging.score.SceneEdges` of one frame's views
    (all analysed with a prediction); ``maps``: where its distance maps
    are kept (:class:`~hiatrack.imaging.distance.MapCache`)."""
    from hiatrack.imaging.score import SceneEdges

    if any(a.n_people == 0 for a in analyses):
        raise HiatrackError("scene edges need views analysed with a prediction")
    return SceneEdges([a.all_unit_points() for a in analyses],
                      [a.kept.shape for a in analyses], metric=metric, maps=maps)
