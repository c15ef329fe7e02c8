"""Model-guided edge filtering and edge assignment to body units (§3.5).

* Filtering: "edge segments are accepted if their directed chamfer distance
  to the model edges (all combined) is less than a user-specified
  threshold" — the normalized directed distance ``DD̄(segment, M)`` (eq.
  3.9, without outlier rejection: a segment is judged as a whole) against
  the distance map of the predicted contours of all units of all people.
* Assignment: "edge pixels are labeled based on what body unit of the
  predicted model is closest; this is determined by accessing the
  corresponding model chamfer images. In case multiple viable assignments
  (the distance ratio between the closest and second closest unit is higher
  than a user supplied threshold (≤ 1)), the edge pixels are assigned to
  both body units."
"""

from __future__ import annotations

import numpy as np

from hiatrack.errors import HiatrackError


def unit_distance_maps(view, *, metric: str = "euclidean", maps=None) -> np.ndarray:
    """Distance maps of the predicted occluding contours of every unit.

    Parameters
    ----------
    view : SynthView
        The synthesized view of the predicted poses (one camera).
    metric : {"euclidean", "chamfer23"}, keyword-only
    maps : MapCache, optional, keyword-only
        Where the maps are kept and looked up
        (:class:`~hiatrack.imaging.distance.MapCache`).

    Returns
    -------
    (K, U, H, W) float32, pixels
        ``[person, unit]``; ``inf`` everywhere for a unit without contour
        pixels in this view.
    """
    per_unit = unit_map_list(view, metric=metric, maps=maps)
    n_units = len(view.contours[0]) if view.contours else 0
    out = np.empty((len(view.contours), n_units) + view.labels.shape, np.float32)
    for i, m in enumerate(per_unit):
        out[divmod(i, n_units)] = m
    return out


def unit_map_list(view, *, metric: str = "euclidean", maps=None) -> list:
    """:func:`unit_distance_maps` as a list of K U (H, W) float32 maps,
    ``[person * U + unit]``, not stacked (those of ``maps`` are its kept,
    read-only maps)."""
    from hiatrack.imaging.distance import distance_map

    shape = view.labels.shape
    one = distance_map if maps is None else maps
    return [one(np.asarray(c).reshape(-1, 2), shape, metric=metric)
            for person in view.contours for c in person]


def segment_distances(segments, model_map) -> np.ndarray:
    """``DD̄(segment, M)`` of every edge segment (eq. 3.9, no rejection).

    Parameters
    ----------
    segments : EdgeSegments
    model_map : (H, W) float32
        Distance map of the model contours (all units together).

    Returns
    -------
    (S,) float64, pixels (``inf`` for every segment without model contours)
    """
    if segments.n_segments == 0:
        return np.zeros(0)
    pts = segments.points
    dd = model_map[pts[:, 1], pts[:, 0]].astype(np.float64)
    sums = np.add.reduceat(dd, segments.offsets[:-1]) if len(dd) else np.zeros(0)
    return sums / np.maximum(segments.lengths, 1)


def filter_segments(segments, model_map, threshold: float):
    """Keep the segments whose ``DD̄(segment, M)`` is below ``threshold``.

    Parameters
    ----------
    segments : EdgeSegments
    model_map : (H, W) float32
        Distance map of the predicted contours of all units (and people).
    threshold : float, pixels

    Returns
    -------
    EdgeSegments
    """
    if not threshold > 0:
        raise HiatrackError(f"edge filtering: the threshold must be positive, got {threshold}")
    return segments.select(segment_distances(segments, model_map) < threshold)


def assign_edges(points_px, unit_maps, *, ratio: float = 0.8,
                 max_distance: float | None = None) -> np.ndarray:
    """Assign scene edge pixels to the nearest body unit(s) (§3.5).

    Parameters
    ----------
    points_px : (N, 2) int, pixels (x, y)
    unit_maps : (U, H, W) float, or a sequence of U (H, W) maps
        Distance maps of the predicted contours of U units (flatten
        ``[person, unit]`` of :func:`unit_distance_maps` for several people,
        or :func:`unit_map_list`).
    ratio : float in (0, 1], keyword-only
        A pixel also goes to the second-nearest unit when ``d1 / d2 >
        ratio`` (nearest and second-nearest distances): ``1`` assigns every
        pixel to one unit only (unless at equal distance).
    max_distance : float, optional, keyword-only
        Pixels farther than this from every unit are assigned to none.

    Returns
    -------
    (N, U) bool
        ``member[i, u]``: pixel ``i`` is an edge of unit ``u``.
    """
    if not 0 < ratio <= 1:
        raise HiatrackError(f"edge assignment: the ratio threshold must be in (0, 1], got {ratio}")
    pts = np.asarray(points_px).reshape(-1, 2)
    if not isinstance(unit_maps, (list, tuple)):
        unit_maps = np.asarray(unit_maps)
    n_units = len(unit_maps)
    member = np.zeros((len(pts), n_units), bool)
    if len(pts) == 0 or n_units == 0:
        return member
    flat = pts[:, 1].astype(np.int64) * unit_maps[0].shape[1] + pts[:, 0]
    d = np.stack([np.take(m, flat) for m in unit_maps], axis=1).astype(np.float64)  # (N, U)
    order = np.argsort(d, axis=1, kind="stable")
    rows = np.arange(len(pts))
    first = order[:, 0]
    d1 = d[rows, first]
    valid = np.isfinite(d1)
    if max_distance is not None:
        valid &= d1 <= max_distance
    member[rows[valid], first[valid]] = True
    if n_units > 1:
        second = order[:, 1]
        d2 = d[rows, second]
        with np.errstate(invalid="ignore", divide="ignore"):
            close = np.where(d2 > 0, d1 / d2, 1.0) > ratio
        both = valid & np.isfinite(d2) & (close | (d1 == d2))
        member[rows[both], second[both]] = True
    return member
