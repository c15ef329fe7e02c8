"""Distances between a contour found and the true boundary.

Both curves are sampled densely (``spacing_px`` between samples) and each
sample's distance to the other curve is the exact distance to its dense
polyline (the two polyline segments beside the nearest vertex, found with a
k-d tree). A polyline with 0.25 px spacing departs from the Hermite cubics
by about ``spacing² κ / 8`` (below 1e-3 px at the curvatures of the test
shapes).

* ``mean_px``: the symmetric mean, ``(mean found→true + mean true→found) / 2``:
  a contour that hugs part of the boundary and cuts a corner elsewhere is
  caught by the second term.
* ``hausdorff_px``: the symmetric Hausdorff distance, the larger of the two
  largest directed distances.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.contours.hermite import HermiteContour


@dataclasses.dataclass(frozen=True)
class BoundaryError:
    """Distances between two curves, pixels.

    Attributes
    ----------
    mean_px : float
        Symmetric mean distance.
    hausdorff_px : float
        Symmetric Hausdorff distance.
    found_to_true_px, true_to_found_px : float
        The two directed mean distances.
    """

    mean_px: float
    hausdorff_px: float
    found_to_true_px: float
    true_to_found_px: float


def dense_polyline(contour: HermiteContour, spacing_px: float = 0.25) -> np.ndarray:
    """Samples of a contour with about ``spacing_px`` between them, (M, 2)."""
    per = max(8, int(np.ceil(contour.length() / contour.n_segments / spacing_px)))
    return contour.sample(per)


def distance_to_polyline(points_px, polyline_px, *, closed: bool = True) -> np.ndarray:
    """Distance of each point to a dense polyline.

    Parameters
    ----------
    points_px : (M, 2) float
    polyline_px : (V, 2) float
        Vertices in order, dense enough that the nearest segment touches the
        nearest vertex.
    closed : bool
        Whether the last vertex joins the first.

    Returns
    -------
    (M,) float64, pixels
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points_px, np.float64)
    line = np.asarray(polyline_px, np.float64)
    V = len(line)
    _, nearest = cKDTree(line).query(points)
    best = np.full(len(points), np.inf)
    for offset in (-1, 0):
        a = nearest + offset
        b = a + 1
        if closed:
            a, b = a % V, b % V
        else:
            valid = (a >= 0) & (b < V)
            a, b = np.clip(a, 0, V - 1), np.clip(b, 0, V - 1)
        seg = line[b] - line[a]
        length2 = np.maximum((seg * seg).sum(axis=1), 1e-24)
        t = np.clip(((points - line[a]) * seg).sum(axis=1) / length2, 0.0, 1.0)
        d = np.linalg.norm(points - (line[a] + t[:, None] * seg), axis=1)
        if not closed:
            d = np.where(valid, d, np.linalg.norm(points - line[nearest], axis=1))
        best = np.minimum(best, d)
    return best


def boundary_error(found: HermiteContour | np.ndarray, truth: HermiteContour | np.ndarray, *,
                   spacing_px: float = 0.25, closed: bool = True) -> BoundaryError:
    """How far a contour found lies from the true boundary.

    Parameters
    ----------
    found, truth : HermiteContour or (M, 2) dense polyline
        A polyline (e.g. from another method) must be sampled densely
        already.
    spacing_px : float
        Sampling of Hermite contours.
    closed : bool
        For polylines: whether they are closed.

    Returns
    -------
    BoundaryError
    """
    def as_line(curve):
        if isinstance(curve, HermiteContour):
            return dense_polyline(curve, spacing_px), curve.closed
        return np.asarray(curve, np.float64), closed

    a, closed_a = as_line(found)
    b, closed_b = as_line(truth)
    ab = distance_to_polyline(a, b, closed=closed_b)
    ba = distance_to_polyline(b, a, closed=closed_a)
    return BoundaryError(float(0.5 * (ab.mean() + ba.mean())), float(max(ab.max(), ba.max())),
                         float(ab.mean()), float(ba.mean()))
