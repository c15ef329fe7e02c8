"""Distance maps ("chamfer images") of point sets on the pixel grid (§3.4).

A distance map holds, at every pixel, the distance to the nearest feature
pixel (here: edge pixels). Once it is computed, the directed chamfer
distance of a point set (eq. 3.8) is a sum of map values read at the points.

Two metrics:

* ``"euclidean"`` (default): the exact Euclidean distance, the float32
  nearest ``sqrt(k)`` for the integer squared distance ``k``
  (:func:`exact_euclidean`: a compiled integer transform, or
  ``cv2.distanceTransform(..., DIST_L2, DIST_MASK_PRECISE)`` rounded to
  it; OpenCV's own values varied in the last bit between calls on equal
  images, and scores built on them varied with them).
* ``"chamfer23"``: the 2-3 chamfer distance of the dissertation's two-pass
  algorithm (§3.4), local distances 2 (edge neighbour) and 3 (diagonal
  neighbour). It equals the shortest 8-connected path with those weights,
  ``2 max(|dx|, |dy|) + min(|dx|, |dy|)`` to the nearest feature pixel, and
  is returned divided by 2 (pixels, so that a straight step costs 1 and a
  diagonal step 1.5, against the Euclidean 1.414).

Pixel convention: maps are indexed ``[row, col]`` = ``[y, x]``; point sets
are ``(N, 2)`` ``(x, y)`` integer pixel coordinates.
"""

from __future__ import annotations

import collections
import functools

import numpy as np

from hiatrack.errors import HiatrackError

#: Value of a distance map with no feature pixel at all.
NO_FEATURES = np.float32(np.inf)

METRICS = ("euclidean", "chamfer23")


def points_mask(points_px, shape) -> np.ndarray:
    """(H, W) bool image that is True at the given pixels.

    Parameters
    ----------
    points_px : (N, 2) int, pixels (x, y)
        Points outside the image are ignored.
    shape : (int, int)
        ``(H, W)``.
    """
    h, w = int(shape[0]), int(shape[1])
    pts = np.asarray(points_px).reshape(-1, 2).astype(np.int64)
    inside = (pts[:, 0] >= 0) & (pts[:, 0] < w) & (pts[:, 1] >= 0) & (pts[:, 1] < h)
    mask = np.zeros((h, w), bool)
    mask[pts[inside, 1], pts[inside, 0]] = True
    return mask


def distance_map(features, shape=None, *, metric: str = "euclidean") -> np.ndarray:
    """Distance from every pixel to the nearest feature pixel.

    Parameters
    ----------
    features : (H, W) bool or (N, 2) int
        Feature pixels as a mask, or as points ``(x, y)`` (then ``shape``
        is required).
    shape : (int, int), optional
        ``(H, W)`` when ``features`` are points.
    metric : {"euclidean", "chamfer23"}, keyword-only
        Exact Euclidean (OpenCV) or the 2-3 chamfer distance of §3.4 (see
        :func:`chamfer_23`).

    Returns
    -------
    (H, W) float32, pixels
        0 on feature pixels. Without any feature pixel every value is
        ``inf``.
    """
    mask = _as_mask(features, shape)
    if metric not in METRICS:
        raise HiatrackError(f"distance map: unknown metric {metric!r}; known: "
                            f"{', '.join(METRICS)}")
    if not mask.any():
        return np.full(mask.shape, NO_FEATURES, np.float32)
    if metric == "chamfer23":
        return chamfer_23(mask)
    return exact_euclidean(np.where(mask, 0, 255).astype(np.uint8))


class MapCache:
    """Distance maps kept by their feature points: a map asked for again
    (the same points, image shape and metric) is returned, not recomputed.

    A tracker's re-analyses after each search stage redraw every unit's
    predicted contour, and most are unchanged (the stage moved one unit):
    on ``two-elbow-rotation`` 112 of 832 maps asked for in 4 frames were
    distinct (diagnostic run). The maps are returned read-only; the least
    recently used are dropped beyond ``max_bytes``.

    Parameters
    ----------
    max_bytes : int
        Memory kept for maps (default 64 MiB: 200 maps of 320x240).
    """

    def __init__(self, max_bytes: int = 64 << 20):
        self.max_bytes = int(max_bytes)
        self._maps = collections.OrderedDict()
        self._bytes = 0

    def __call__(self, points_px, shape, *, metric: str = "euclidean") -> np.ndarray:
        """:func:`distance_map` of points ``(N, 2)`` in an image ``shape``."""
        pts = np.ascontiguousarray(np.asarray(points_px).reshape(-1, 2), np.int64)
        key = (pts.tobytes(), int(shape[0]), int(shape[1]), metric)
        got = self._maps.get(key)
        if got is not None:
            self._maps.move_to_end(key)
            return got
        got = distance_map(pts, shape, metric=metric)
        got.flags.writeable = False
        self._maps[key] = got
        self._bytes += got.nbytes
        while self._bytes > self.max_bytes and len(self._maps) > 1:
            self._bytes -= self._maps.popitem(last=False)[1].nbytes
        return got


def exact_euclidean(src) -> np.ndarray:
    """Exact Euclidean distance transform of a uint8 image (0 = feature),
    the same float32 value for the same distance wherever the image lies in
    memory: ``sqrt(k)`` rounded once to float32 for the integer squared
    distance ``k`` to the nearest feature pixel.

    With numba, ``k`` comes from Meijster, Roerdink and Hesselink's
    separable algorithm in integer arithmetic
    (:func:`hiatrack.imaging._kernels.euclidean_edt`; equal to the OpenCV
    path below on every image tested, twice as fast at 320x240). Without
    it: ``cv2.distanceTransform`` with ``DIST_MASK_PRECISE``, exact up to
    float32 rounding, but not always the same rounding: in the tracker two
    calls on equal images (different arrays) differed in the last bit
    (diagnostic run; the cause is inside OpenCV, presumably where its
    vectorized code meets the arrays' memory alignment). Its ``k`` is
    recovered by rounding (exact for distances under ~2,000 px).

    Parameters
    ----------
    src : (H, W) uint8
        0 at feature pixels (at least one), non-zero elsewhere.

    Returns
    -------
    (H, W) float32
    """
    from hiatrack.compiled import load_kernels

    kern = load_kernels("hiatrack.imaging._kernels")
    src = np.ascontiguousarray(src, np.uint8)
    if kern is not None:
        return kern.euclidean_edt(src, _roots(*src.shape))
    import cv2

    d = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return np.sqrt(np.rint(np.square(d, dtype=np.float64))).astype(np.float32)


@functools.lru_cache(maxsize=8)
def _roots(h: int, w: int) -> np.ndarray:
    """float32 ``sqrt(k)`` for every squared distance ``k`` in an h x w image."""
    return np.sqrt(np.arange((h - 1) ** 2 + (w - 1) ** 2 + 1, dtype=np.float64)).astype(
        np.float32)


def _as_mask(features, shape) -> np.ndarray:
    a = np.asarray(features)
    if a.ndim == 2 and a.dtype == bool:
        return a
    if a.ndim == 2 and a.shape[1] == 2 and shape is not None:
        return points_mask(a, shape)
    raise HiatrackError("distance map: features must be an (H, W) bool mask, or (N, 2) points "
                        "with a shape")


_INF23 = np.int64(1) << 40


def chamfer_23(features, *, half_pixels: bool = False) -> np.ndarray:
    """The 2-3 chamfer distance map of §3.4, by the dissertation's two passes.

    The forward pass visits rows top to bottom and, within a row, columns
    left to right, minimizing each entry against its upper and left
    neighbours (+2 straight, +3 diagonal); the backward pass does the
    reverse. Each row is vectorized: the terms from the previous row are
    taken at once, and the left-to-right chain ``D[j] = min(D[j], D[j-1] +
    2)`` is the running minimum ``min_k<=j (D[k] - 2k) + 2j``, which gives
    exactly the values of the sequential code.

    Parameters
    ----------
    features : (H, W) bool
    half_pixels : bool, keyword-only
        Return the integer 2-3 values (int64, units of half a pixel)
        instead of pixels.

    Returns
    -------
    (H, W) float32 pixels (the 2-3 value / 2), or int64 half pixels. Without
    any feature pixel: ``inf`` (or a huge integer).
    """
    mask = np.asarray(features, bool)
    if mask.ndim != 2:
        raise HiatrackError("chamfer_23: features must be an (H, W) mask")
    h, w = mask.shape
    D = np.where(mask, 0, _INF23).astype(np.int64)
    ramp = 2 * np.arange(w, dtype=np.int64)
    for i in range(h):  # forward pass
        row = D[i]
        if i > 0:
            up = D[i - 1]
            row = np.minimum(row, up + 2)
            row[1:] = np.minimum(row[1:], up[:-1] + 3)
            row[:-1] = np.minimum(row[:-1], up[1:] + 3)
        D[i] = np.minimum.accumulate(row - ramp) + ramp
    rramp = ramp[::-1]
    for i in range(h - 1, -1, -1):  # backward pass
        row = D[i]
        if i < h - 1:
            down = D[i + 1]
            row = np.minimum(row, down + 2)
            row[1:] = np.minimum(row[1:], down[:-1] + 3)
            row[:-1] = np.minimum(row[:-1], down[1:] + 3)
        D[i] = (np.minimum.accumulate((row - rramp)[::-1]))[::-1] + rramp
    if half_pixels:
        return D
    out = (D / 2.0).astype(np.float32)
    out[D >= _INF23 // 2] = NO_FEATURES
    return out


def box_distance_map(points_px, box) -> np.ndarray:
    """Exact Euclidean distance map of points, computed only inside a box.

    Used for the model term of the undirected chamfer distance (eq. 3.10):
    when every point lies inside ``box``, the map is exact at every pixel of
    the box.

    Parameters
    ----------
    points_px : (N, 2) int, pixels (x, y), inside ``box``
    box : (x0, y0, x1, y1) int
        Inclusive pixel box.

    Returns
    -------
    (y1 - y0 + 1, x1 - x0 + 1) float32, pixels
    """
    x0, y0, x1, y1 = (int(v) for v in box)
    src = np.full((y1 - y0 + 1, x1 - x0 + 1), 255, np.uint8)
    pts = np.asarray(points_px)
    src[pts[:, 1] - y0, pts[:, 0] - x0] = 0
    return exact_euclidean(src)
