"""Pictures of contours over images (Figure 4.1).

* :func:`search_region` — what Figure 4.1b shows: for each segment the two
  Hermite cubics with both end tangents turned to the ends of the direction
  range (``(φ_i,max, φ_i+1,max)`` and ``(φ_i,min, φ_i+1,min)``) at the
  largest length, control points fixed; and the candidate position grids.
* :func:`draw_contour` — the contour (anti-aliased, sub-pixel), its control
  points and, optionally, the search region.

Drawing uses OpenCV with 4 fractional bits; points are ``(x, y)`` pixels,
origin at the centre of the top-left pixel.
"""

from __future__ import annotations

import numpy as np

from hiatrack.contours.dp import SearchConfig, build_candidates
from hiatrack.contours.hermite import HermiteContour, hermite_weights, tangent_length_direction

#: BGR colours.
CONTOUR_COLOUR = (60, 220, 60)
POINT_COLOUR = (40, 40, 240)
SEARCH_COLOUR = (0, 200, 255)
GRID_COLOUR = (255, 160, 0)
_SHIFT = 4


def search_region(contour: HermiteContour, search: SearchConfig, *, scale: float = 1.0,
                  samples: int = 24) -> tuple[list, np.ndarray]:
    """The DP search region around a contour (Figure 4.1b).

    Parameters
    ----------
    contour : HermiteContour
        The contour the DP starts from.
    search : SearchConfig
        Grid, ranges.
    scale : float
        Factor on the configured ranges (1: the start of a level).
    samples : int
        Points per drawn cubic.

    Returns
    -------
    curves : list of (samples, 2) float64
        Two per segment: both tangents turned to ``+range`` and to
        ``-range``, lengths ``l exp(length_range)``.
    grid : (N, P, 2) float64
        Candidate positions of every control point.
    """
    cands = build_candidates(contour, search, step_px=search.step_px * scale,
                             length_range=search.length_range * scale,
                             direction_range_rad=np.radians(search.direction_range_deg) * scale)
    w = hermite_weights(np.linspace(0.0, 1.0, samples))
    turn = np.radians(search.direction_range_deg) * scale
    stretch = np.exp(search.length_range * scale)
    curves = []
    a_idx, b_idx = contour.segment_ends()
    for a, b in zip(a_idx, b_idx):
        for sign in (1.0, -1.0):
            tangents = []
            for tangent in (contour.tangents_out[a], contour.tangents_in[b]):
                length, direction = tangent_length_direction(tangent)
                d = direction + sign * turn
                tangents.append(stretch * length * np.array([np.cos(d), np.sin(d)]))
            H = np.stack([contour.points[a], contour.points[b], tangents[0], tangents[1]])
            curves.append(w @ H)
    return curves, np.stack(cands.points)


def _fixed(points):
    return np.round(np.asarray(points, np.float64) * (1 << _SHIFT)).astype(np.int32)


def draw_contour(image: np.ndarray, contour: HermiteContour, *, samples_per_segment: int = 24,
                 search: tuple | None = None, thickness: int = 1,
                 point_radius: float = 2.5) -> np.ndarray:
    """The contour over an image (Figure 4.1c; with ``search``, 4.1b).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8
        Grey or BGR; 16-bit images are scaled to 8 bits.
    contour : HermiteContour
    samples_per_segment : int
        Points per drawn segment.
    search : (curves, grid), optional
        :func:`search_region` output to draw underneath.
    thickness : int
        Line width, pixels.
    point_radius : float
        Control point marks, pixels.

    Returns
    -------
    (H, W, 3) uint8
        A new BGR image.
    """
    import cv2

    img = np.asarray(image)
    if img.dtype == np.uint16:
        img = (img / 257.0).round().astype(np.uint8)
    elif img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else \
        np.ascontiguousarray(img[:, :, :3]).copy()
    if search is not None:
        curves, grid = search
        cv2.polylines(out, [_fixed(c) for c in curves], False, SEARCH_COLOUR, 1, cv2.LINE_AA,
                      _SHIFT)
        for p in _fixed(np.reshape(grid, (-1, 2))):
            cv2.circle(out, (int(p[0]), int(p[1])), 1 << _SHIFT, GRID_COLOUR, -1, cv2.LINE_AA,
                       _SHIFT)
    line = contour.sample(samples_per_segment)
    cv2.polylines(out, [_fixed(line)], contour.closed, CONTOUR_COLOUR, thickness, cv2.LINE_AA,
                  _SHIFT)
    radius = int(round(point_radius * (1 << _SHIFT)))
    for p in _fixed(contour.points):
        cv2.circle(out, (int(p[0]), int(p[1])), radius, POINT_COLOUR, -1, cv2.LINE_AA, _SHIFT)
    return out
