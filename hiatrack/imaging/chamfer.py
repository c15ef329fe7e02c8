"""The robust chamfer similarity of §3.4 (eq. 3.8–3.10).

For a test point set ``T`` and a reference set ``R``:

* ``dd(t, R) = min_r ||t - r||``, read from the distance map of ``R``;
* the directed distance ``DD(T, R) = Σ_t dd(t, R)`` (eq. 3.8) and its
  normalized version ``DD̄(T, R) = DD(T, R) / |T|`` (eq. 3.9);
* the undirected normalized distance ``D̄(T, R) = (DD̄(T, R) + DD̄(R, T)) / 2``
  (eq. 3.10);
* outlier rejection on the distribution of ``dd(t, R)``: points with
  ``dd > θ`` (the user threshold) are rejected outright, then, with the mean
  μ and standard deviation σ of what remains, points with ``dd > μ + 2σ``;
  ``DD̄`` is the mean over the points kept ("similar to the modified
  Hausdorff distance").

Conventions for sets that leave nothing to average (documented in
``docs/chamfer.md``): an empty test set contributes 0 (nothing to explain);
a non-empty test set whose points are all rejected (or whose reference set
is empty) contributes θ, the largest distance a kept point can have. Without
outlier rejection (``threshold=None``) an empty reference set gives ``inf``.

Grouped functions take many test sets at once as one point array cut by
``offsets`` (group ``g`` owns ``values[offsets[g]:offsets[g + 1]]``), the
layout of :class:`~hiatrack.render.synthesis.ChangedView`, and are
vectorized over the groups.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.errors import HiatrackError


@dataclasses.dataclass(frozen=True)
class ChamferConfig:
    """Parameters of the robust chamfer distance.

    Attributes
    ----------
    threshold : float or None
        θ (pixels): distances above it are rejected outright. ``None``: no
        outlier rejection at all (plain eq. 3.9).
    k_sigma : float
        Second rejection at ``μ + k_sigma σ`` of the distances kept by θ
        (2 in the dissertation); ``inf`` disables it.
    """

    threshold: float | None = 20.0
    k_sigma: float = 2.0

    def __post_init__(self):
        if self.threshold is not None and not (np.isfinite(self.threshold)
                                               and self.threshold > 0):
            raise HiatrackError(f"chamfer: threshold must be a positive number of pixels, "
                                f"got {self.threshold}")
        if not self.k_sigma > 0:
            raise HiatrackError(f"chamfer: k_sigma must be positive, got {self.k_sigma}")


DEFAULT_CHAMFER = ChamferConfig()


def directed_sum(points_px, distance_map) -> float:
    """``DD(T, R)`` of eq. 3.8: the sum of the map values at the points.

    Parameters
    ----------
    points_px : (N, 2) int, pixels (x, y), inside the map
    distance_map : (H, W) float, the distance map of R
    """
    pts = np.asarray(points_px)
    return float(np.sum(distance_map[pts[:, 1], pts[:, 0]], dtype=np.float64))


def robust_mean(dd, config: ChamferConfig = DEFAULT_CHAMFER) -> tuple[float, np.ndarray]:
    """``DD̄`` of one set of point distances, with the outlier rejection of §3.4.

    Parameters
    ----------
    dd : (N,) float, pixels
        ``dd(t, R)`` of every test point.
    config : ChamferConfig

    Returns
    -------
    mean : float
        The mean of the kept distances (see the module's conventions for
        empty sets).
    kept : (N,) bool
    """
    dd = np.asarray(dd, np.float64).ravel()
    means, kept = robust_means(dd, np.array([0, dd.size]), config)
    return float(means[0]), kept


def robust_means(dd, offsets, config: ChamferConfig = DEFAULT_CHAMFER):
    """:func:`robust_mean` of many groups at once.

    Parameters
    ----------
    dd : (N,) float, pixels
    offsets : (G + 1,) int
        Group ``g`` owns ``dd[offsets[g]:offsets[g + 1]]``.
    config : ChamferConfig

    Returns
    -------
    means : (G,) float64
    kept : (N,) bool
    """
    dd = np.asarray(dd, np.float64).ravel()
    offsets = np.asarray(offsets, np.int64)
    counts = np.diff(offsets)
    n_groups = counts.size
    group = np.repeat(np.arange(n_groups), counts)
    theta = config.threshold
    if theta is None:
        sums = np.bincount(group, weights=dd, minlength=n_groups)
        with np.errstate(invalid="ignore", divide="ignore"):
            means = np.where(counts > 0, sums / np.maximum(counts, 1), 0.0)
        return means, np.ones(dd.size, bool)

    def stats(keep):
        n = np.bincount(group, weights=keep, minlength=n_groups)
        s = np.bincount(group, weights=np.where(keep, dd, 0.0), minlength=n_groups)
        return n, s

    kept = dd <= theta  # rejected outright (inf, nan included)
    n, s = stats(kept)
    if np.isfinite(config.k_sigma):
        mu = s / np.maximum(n, 1)
        dev = np.where(kept, dd - mu[group], 0.0)
        var = np.bincount(group, weights=dev * dev, minlength=n_groups) / np.maximum(n, 1)
        limit = mu + config.k_sigma * np.sqrt(var)
        # Points exactly at the mean (σ = 0) stay: ``<=``.
        kept &= dd <= limit[group]
        n, s = stats(kept)
    means = np.where(n > 0, s / np.maximum(n, 1), theta)
    means[counts == 0] = 0.0
    return means, kept


def directed_chamfer(points_px, distance_map, config: ChamferConfig = DEFAULT_CHAMFER) -> float:
    """``DD̄(T, R)`` (eq. 3.9) with outlier rejection.

    Parameters
    ----------
    points_px : (N, 2) int, pixels (x, y), inside the map
        The test set T.
    distance_map : (H, W) float32
        Distance map of the reference set R
        (:func:`~hiatrack.imaging.distance.distance_map`).
    config : ChamferConfig
    """
    pts = np.asarray(points_px).reshape(-1, 2)
    if pts.size:
        _check_inside(pts, distance_map.shape)
    return robust_mean(distance_map[pts[:, 1], pts[:, 0]], config)[0]


def undirected_chamfer(points_a, points_b, shape, config: ChamferConfig = DEFAULT_CHAMFER, *,
                       metric: str = "euclidean") -> float:
    """``D̄(A, B)`` of eq. 3.10, symmetric in A and B.

    Parameters
    ----------
    points_a, points_b : (N, 2) int, pixels (x, y)
    shape : (int, int)
        ``(H, W)`` of the grid the points live on.
    config : ChamferConfig
    metric : {"euclidean", "chamfer23"}, keyword-only
    """
    from hiatrack.imaging.distance import distance_map

    a = np.asarray(points_a).reshape(-1, 2)
    b = np.asarray(points_b).reshape(-1, 2)
    map_a = distance_map(a, shape, metric=metric)
    map_b = distance_map(b, shape, metric=metric)
    return 0.5 * (directed_chamfer(a, map_b, config) + directed_chamfer(b, map_a, config))


def _check_inside(pts, shape):
    h, w = shape
    if (pts[:, 0].min() < 0 or pts[:, 1].min() < 0 or pts[:, 0].max() >= w
            or pts[:, 1].max() >= h):
        raise HiatrackError(f"chamfer: points outside the {w}x{h} distance map")
