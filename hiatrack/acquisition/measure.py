"""Image measurements of the labelled acquisition views (§3.3, first step).

Per part and view: the 2-D longitudinal axis of the labelled region (the
robust iterated PCA of eq. 3.15, :func:`hiatrack.imaging.axis.robust_axis`),
its end points (the extent of the region along the axis), the region's
half-width across the axis, and the *reliable* occluding-contour points: the
part's outline where it borders the background. Outline pixels that border
another part (within one pixel, 8-neighbourhood) or the image edge are
occlusion boundaries or cut-offs, not shape, and are left out.

Pixel convention: ``(x, y)``, origin at the centre of the top-left pixel;
label images are indexed ``[row, col]``. A contour point is put half-way
between a part pixel's centre and its background 4-neighbour's, on the pixel
edge that the true outline crosses: an unbiased estimate where the label
is the part seen through each pixel centre.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.body.pose import PART_NAMES

#: Fraction of a region's pixels beyond each measured end of its axis.
END_QUANTILE = 0.01


@dataclasses.dataclass(frozen=True, eq=False)
class PartMeasure:
    """One part's 2-D measurements in one view.

    Attributes
    ----------
    part : str
        A name of :data:`~hiatrack.body.pose.PART_NAMES`.
    area : int
        Labelled pixels.
    center : (2,) float64, pixels
        Mean of the axis fit's inliers (a point of the 2-D axis).
    direction : (2,) float64, unit
        2-D axis direction, pointing up in the image; NaN if no axis.
    endpoints : (2, 2) float64, pixels
        Lower and upper end of the region along the axis: the
        :data:`END_QUANTILE` quantiles of its pixels (pixel footprints
        included); NaN if no axis.
    half_width : float, pixels
        ``sqrt(3 λ_min)``: the half-width of a band of uniform width with the
        region's spread across the axis.
    contour : (N, 2) float64, pixels
        Reliable occluding-contour points (borders with the background).
    ok : bool
        Whether a 2-D axis was found (``robust_axis`` status ``"ok"``).
    """

    part: str
    area: int
    center: np.ndarray
    direction: np.ndarray
    endpoints: np.ndarray
    half_width: float
    contour: np.ndarray
    ok: bool


def reliable_contour(labels: np.ndarray, label: int, behind=()) -> np.ndarray:
    """Occluding-contour points of one label that border the background.

    Parameters
    ----------
    labels : (H, W) uint8
    label : int
    behind : sequence of int
        Labels of parts known to lie behind this one in this view (from the
        3-D axes): their pixels count as background, so the part's borders
        with them (where it occludes them) are contour too.

    Returns
    -------
    points_px : (N, 2) float64, pixels (x, y)
        Midpoints of the pixel edges between a pixel of ``label`` and a
        4-neighbour of value 0, for pixels that have no other part's label
        among their 8 neighbours and are not on the image edge.
    """
    lab = np.asarray(labels)
    h, w = lab.shape
    own = lab == label
    free = (lab == 0) | np.isin(lab, np.asarray(behind, dtype=lab.dtype))
    other = (lab != label) & ~free
    pad_other = np.pad(other, 1)
    near_other = np.zeros_like(own)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near_other |= pad_other[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
    ok = own & ~near_other
    ok[0, :] = ok[-1, :] = ok[:, 0] = ok[:, -1] = False
    background = np.pad(free, 1)
    points = []
    for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        nb = background[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
        rows, cols = np.nonzero(ok & nb)
        points.append(np.stack([cols + 0.5 * dx, rows + 0.5 * dy], axis=1))
    return np.concatenate(points).astype(np.float64)


def measure_part(labels: np.ndarray, part: str, *, rng_seed: int = 0,
                 fallback_direction=None, force_direction: bool = False) -> PartMeasure:
    """The 2-D axis, end points, half-width and reliable contour of a part.

    Parameters
    ----------
    labels : (H, W) uint8
        FORMATS.md label image (part index + 1).
    part : str
    rng_seed : int
        Seed of the axis fit's point sample (:func:`robust_axis`).
    fallback_direction : (2,) float, optional
        Axis direction to use where the region is too round for a major
        axis (a short, broad head): the axis then goes through the region's
        centroid along this direction.
    force_direction : bool
        Use ``fallback_direction`` even where a major axis exists (the neck:
        often wider than its visible length, so its major axis lies across).

    Returns
    -------
    PartMeasure
    """
    from hiatrack.imaging.axis import robust_axis

    label = PART_NAMES.index(part) + 1
    mask = np.asarray(labels) == label
    area = int(mask.sum())
    contour = reliable_contour(labels, label)
    nan2 = np.full(2, np.nan)
    if area < 3:
        return PartMeasure(part, area, nan2, nan2, np.full((2, 2), np.nan), float("nan"),
                           contour, False)
    # Every pixel, not a sample: the parts are already separated by their labels,
    # and a sample makes wide regions (the torso) tilt at random.
    fit = robust_axis(mask, n_samples=None, rng=rng_seed)
    rows, cols = np.nonzero(mask)
    pts = np.stack([cols, rows], axis=1).astype(np.float64)
    if fit.ok and not (force_direction and fallback_direction is not None):
        d, center = np.array(fit.direction), np.array(fit.center)
        lam_min = float(fit.eigenvalues[1])
        # Pixels inside the inliers' band (neighbours that stick out drop out).
        band = np.max(fit.distances(fit.points[fit.inliers])) + 1.0
    elif fallback_direction is not None:
        d = np.asarray(fallback_direction, dtype=np.float64)
        d = d / np.linalg.norm(d)
        center = pts.mean(axis=0)
        r = pts - center
        lam_min = float(np.mean((r[:, 0] * d[1] - r[:, 1] * d[0]) ** 2))
        band = np.inf
    else:
        return PartMeasure(part, area, pts.mean(axis=0), nan2,
                           np.full((2, 2), np.nan), float("nan"), contour, False)
    rel = pts - center
    across = rel[:, 0] * d[1] - rel[:, 1] * d[0]
    along = rel @ d
    sel = np.abs(across) <= band
    # Ends: the END_QUANTILE and 1 - END_QUANTILE quantiles of the pixels'
    # positions along the axis, which boundary noise moves far less than the
    # extremes (always outwards); their shape-dependent offset from the true
    # ends is the same for the data and for the fitted model rendered and
    # measured alike, and is taken off by the joint refinement of ``acquire``.
    foot = 0.5 * (abs(d[0]) + abs(d[1]))  # half the pixel square's extent along d
    s0, s1 = np.quantile(along[sel], [END_QUANTILE, 1.0 - END_QUANTILE])
    s0, s1 = s0 - foot, s1 + foot
    endpoints = center + np.outer([s0, s1], d)
    half_width = float(np.sqrt(3.0 * lam_min))
    return PartMeasure(part, area, center, d, endpoints, half_width, contour, True)


def measure_view(labels: np.ndarray) -> dict:
    """:func:`measure_part` of every part of :data:`PART_NAMES` in one view:
    ``{part: PartMeasure}``; the neck and the head take the torso's
    direction (the neck is often wider than its visible length, and a short
    broad head deeper than it is tall: their major axes lie across; the
    head is placed along the torso's axis anyway)."""
    out = {"torso": measure_part(labels, "torso")}
    up = out["torso"].direction if out["torso"].ok else None
    for p in PART_NAMES:
        if p != "torso":
            out[p] = measure_part(labels, p, fallback_direction=up if p in ("head", "neck")
                                  else None, force_direction=p in ("head", "neck"))
    return {p: out[p] for p in PART_NAMES}
