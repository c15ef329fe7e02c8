"""Hermite deformable contours (dissertation chapter 4).

Contours of Hermite cubics (:mod:`~hiatrack.contours.hermite`, §4.2), a MAP
energy of image and shape terms (:mod:`~hiatrack.contours.energies`, §4.3),
its minimization by dynamic programming (:mod:`~hiatrack.contours.dp`,
§4.4), tracking by template matching plus DP
(:mod:`~hiatrack.contours.tracking`, §4.5), pictures
(:mod:`~hiatrack.contours.overlay`), distances to a true boundary
(:mod:`~hiatrack.contours.evaluation`) and our synthetic test images
(:mod:`~hiatrack.contours.synthetic`). Independent of the body tracker.
See ``docs/contours.md``.
"""

from hiatrack.contours.dp import ContourFit, SearchConfig, optimize_contour
from hiatrack.contours.energies import EnergyConfig, ShapePrior, contour_energy
from hiatrack.contours.hermite import HermiteContour, SimilarityTransform
from hiatrack.contours.tracking import (
    ContourTracker,
    FrameResult,
    TrackingConfig,
    TransformSearchConfig,
    track_contour,
)

__all__ = [
    "ContourFit",
    "ContourTracker",
    "EnergyConfig",
    "FrameResult",
    "HermiteContour",
    "SearchConfig",
    "ShapePrior",
    "SimilarityTransform",
    "TrackingConfig",
    "TransformSearchConfig",
    "contour_energy",
    "optimize_contour",
    "track_contour",
]
