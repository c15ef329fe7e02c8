"""Major axes of foreground regions and their triangulation (§3.3, §3.4).

*Initialization* (§3.4, eq. 3.15, Figure 3.7): the major axis of the
thresholded foreground region, in practice the axis of the prevalent
torso-head configuration, is found by iterated principal component
analysis. Points sampled from the region are fitted with the line through
their mean ``μ`` along the eigenvector of the largest eigenvalue of their
covariance ``C`` (the line that minimizes the sum of squared perpendicular
distances); points farther from the line than the mean plus ``k_sigma``
(2 in the dissertation) standard deviations of the distances are removed
and the rest fitted again, until the axis changes by less than a given
fraction. Laterally raised hands and arms, and other noise, drop out.
:func:`robust_axis` does this; :func:`plain_axis` is the single PCA fit.

*Triangulation* (§3.3, model acquisition; §3.4, "together with the major
axis of another view, this allows the determination of the major 3-D axis
of the torso"): a 2-D axis seen by a calibrated camera back-projects to the
plane through the camera centre and the axis. Two such planes meet in the
3-D axis. :func:`triangulate_axis` computes that line and the 3-D end
points of the segment.

Pixel convention: ``(x, y)``, origin at the centre of the top-left pixel, x
right, y down; masks are indexed ``[row, col]`` = ``[y, x]``. World frame:
mm, +z up (``docs/conventions.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.camera import Camera
from hiatrack.errors import HiatrackError

#: Statuses of :class:`AxisFit`.
AXIS_STATUSES = ("ok", "too_few_points", "degenerate")
#: Statuses of :class:`Axis3D`.
AXIS3D_STATUSES = ("ok", "degenerate")

_MIN_POINTS = 3


def _readonly(a) -> np.ndarray:
    arr = np.array(a, dtype=np.float64)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class AxisFit:
    """A 2-D major axis of a point set (§3.4, eq. 3.15).

    Attributes
    ----------
    center : (2,) float64, pixels (x, y)
        The mean ``μ`` of the final inliers; a point of the axis. For
        ``"too_few_points"`` the mean of the points (NaN with none).
    direction : (2,) float64, unit
        The axis direction, the principal eigenvector of the final inliers'
        covariance, signed to point **up in the image** (``direction[1] <
        0``; a horizontal axis points to +x). NaN unless status is ``"ok"``.
    iterates : tuple of ((2,) float64, (2,) float64)
        ``(center, direction)`` of every fit in order, the first the plain
        PCA of all sampled points, the last equal to ``center, direction``
        (the successive approximations drawn in Figure 3.7). Empty unless
        status is ``"ok"``.
    inliers : (N,) bool
        Which of ``points`` the final fit used (not removed as outliers).
    points : (N, 2) float64, pixels (x, y)
        The sampled points.
    eigenvalues : (2,) float64, pixels²
        Eigenvalues of the final inliers' covariance ``C / n`` (eq. 3.15
        divided by the number of points), largest first: the squared spread
        along and across the axis. NaN with fewer than 3 points.
    converged : bool
        True when the iteration stopped because the axis moved by less than
        the tolerance (or no point was removed); False when it ran out of
        iterations, including ``max_iterations=0`` (plain PCA).
    status : str
        ``"ok"``; ``"too_few_points"`` (fewer than 3 points); or
        ``"degenerate"``: the points are (nearly) isotropic, elongation
        ``sqrt(λmax / λmin)`` below ``min_elongation``, so no major axis is
        defined.
    """

    center: np.ndarray
    direction: np.ndarray
    iterates: tuple
    inliers: np.ndarray
    points: np.ndarray
    eigenvalues: np.ndarray
    converged: bool
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def n_iterations(self) -> int:
        """Refits after the plain PCA (``len(iterates) - 1``; 0 if none)."""
        return max(len(self.iterates) - 1, 0)

    @property
    def angle_deg(self) -> float:
        """Axis angle in degrees in [0, 180), counter-clockwise from the
        image +x axis as the image is viewed (y up on screen): 90 is
        vertical. NaN unless status is ``"ok"``."""
        angle = np.degrees(np.arctan2(-self.direction[1], self.direction[0]))
        return float(angle % 180.0)

    @property
    def normal(self) -> np.ndarray:
        """(2,) unit normal of the axis, ``direction`` turned by +90° in
        ``(x, y)`` (to +x for an upward axis)."""
        return np.array([-self.direction[1], self.direction[0]])

    @property
    def elongation(self) -> float:
        """``sqrt(λmax / λmin)`` of the final fit (inf for collinear points)."""
        lo = self.eigenvalues[1]
        return float(np.sqrt(self.eigenvalues[0] / lo)) if lo > 0 else float("inf")

    def distances(self, points_px) -> np.ndarray:
        """Perpendicular distances (N,) in pixels of ``points_px`` (N, 2)
        ``(x, y)`` from the axis line."""
        p = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
        return np.abs(_cross2(p - self.center, self.direction))

    def endpoints(self) -> np.ndarray:
        """The 2-D axis segment: the extent of the inliers along the axis.

        Returns
        -------
        endpoints_px : (2, 2) float64, pixels (x, y)
            Row 0 the lower end (farthest along ``-direction``: the bottom of
            the image for an upright region), row 1 the upper end, both on
            the axis line. NaN unless status is ``"ok"``.
        """
        if not self.ok:
            return np.full((2, 2), np.nan)
        s = (self.points[self.inliers] - self.center) @ self.direction
        return self.center + np.outer([s.min(), s.max()], self.direction)


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _pca(points):
    """Mean (2,), unit principal direction (2,) pointing up in the image,
    eigenvalues (2,) largest first (eq. 3.15)."""
    mean = points.mean(axis=0)
    d = points - mean
    cov = d.T @ d / len(points)
    values, vectors = np.linalg.eigh(cov)
    direction = vectors[:, 1]
    if direction[1] > 0 or (direction[1] == 0 and direction[0] < 0):
        direction = -direction
    return mean, direction, np.maximum(values[::-1], 0.0)


def _points_from(mask_or_points) -> np.ndarray:
    a = np.asarray(mask_or_points)
    if a.dtype == bool:
        if a.ndim != 2:
            raise HiatrackError(f"axis: a mask must be a (H, W) bool image, got shape {a.shape}")
        rows, cols = np.nonzero(a)
        return np.stack([cols, rows], axis=1).astype(np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or not np.issubdtype(a.dtype, np.number):
        raise HiatrackError("axis: expected a (H, W) bool mask or (N, 2) points (x, y), "
                            f"got {a.dtype} of shape {a.shape} (use mask > 0 for a label image)")
    points = a.astype(np.float64)
    if not np.all(np.isfinite(points)):
        raise HiatrackError("axis: points hold a non-finite value")
    return points


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, bool) and bool(np.isfinite(value)))


def _generator(rng) -> np.random.Generator:
    if rng is None:
        return np.random.default_rng(0)
    if isinstance(rng, np.random.Generator):
        return rng
    if _is_int(rng):
        return np.random.default_rng(int(rng))
    raise HiatrackError(f"axis: rng must be a numpy Generator or an int seed, got {rng!r}")


def robust_axis(
    mask_or_points,
    *,
    n_samples: int | None = 2000,
    rng: np.random.Generator | int | None = None,
    k_sigma: float = 2.0,
    tolerance: float = 1e-3,
    max_iterations: int = 50,
    min_elongation: float = 1.1,
) -> AxisFit:
    """The major axis of a foreground region by iterated PCA (§3.4, eq. 3.15).

    Parameters
    ----------
    mask_or_points : (H, W) bool, or (N, 2) float pixels (x, y)
        The foreground region (every True pixel is a point at its pixel
        centre ``(col, row)``), or the points themselves.
    n_samples : int or None
        Points sampled from the region, uniformly without replacement; all
        of them when there are no more than ``n_samples`` (or with None).
    rng : numpy.random.Generator, int seed or None
        Source of the sample; None means ``default_rng(0)``, so that the same
        input always gives the same axis.
    k_sigma : float
        A point is removed when its distance to the current axis exceeds
        ``mean + k_sigma * std`` of the current points' distances (2 in the
        dissertation).
    tolerance : float
        Stop when, from one fit to the next, both the angle change (radians)
        and the centre shift divided by the region's scale (the RMS distance
        of the sampled points from their mean) are below ``tolerance``, or
        when no point is removed.
    max_iterations : int
        Refits after the plain PCA at most; 0 gives plain PCA.
    min_elongation : float
        Status ``"degenerate"`` when ``sqrt(λmax / λmin)`` of a fit is below
        this (a disc has 1). Sampling noise gives n points uniform in a disc
        an apparent elongation of ``1 + 1 / sqrt(n)`` on average and below
        ``1 + 2.5 / sqrt(n)`` in 99 % of cases (so the default needs n above
        about 600 to call a disc degenerate reliably).

    Returns
    -------
    AxisFit

    Notes
    -----
    Removed points stay removed ("removed from the data set", §3.4): each
    iteration computes the distance distribution over the points still in
    the set. Distances across a band of uniform width are uniform, and
    ``mean + 2 std`` of a uniform distribution lies beyond its end, so a
    region of constant width loses no points and the iteration stops at
    once; points lateral to the prevalent axis (arms held sideways) are
    removed over a few iterations. Sampling instead of using every pixel
    follows the dissertation ("data points sampled from the foreground
    region"); it bounds the cost, not the result.

    References
    ----------
    D. M. Gavrila, *Vision-based 3-D tracking of humans in action*, 1996,
    §3.4 "Initialization", eq. 3.15 and Figure 3.7.
    """
    points = _points_from(mask_or_points)
    if n_samples is not None and not (_is_int(n_samples) and n_samples >= 1):
        raise HiatrackError(f"axis: n_samples must be a positive integer, got {n_samples!r}")
    if not (_is_int(max_iterations) and max_iterations >= 0):
        raise HiatrackError(f"axis: max_iterations must be an integer >= 0, "
                            f"got {max_iterations!r}")
    for name, value, low, strict in (("k_sigma", k_sigma, 0.0, True),
                                     ("tolerance", tolerance, 0.0, False),
                                     ("min_elongation", min_elongation, 1.0, False)):
        if not (_is_real(value) and (value > low if strict else value >= low)):
            raise HiatrackError(f"axis: {name} must be a number {'>' if strict else '>='} "
                                f"{low:g}, got {value!r}")
    generator = _generator(rng)
    if n_samples is not None and len(points) > n_samples:
        chosen = np.sort(generator.choice(len(points), size=int(n_samples), replace=False))
        points = points[chosen]
    points.setflags(write=False)
    n = len(points)
    nan2 = np.full(2, np.nan)

    def failed(status, center, eigenvalues):
        inliers = np.ones(n, bool)
        inliers.setflags(write=False)
        return AxisFit(_readonly(center), _readonly(nan2), (), inliers, points,
                       _readonly(eigenvalues), False, status)

    if n < _MIN_POINTS:
        return failed("too_few_points", points.mean(axis=0) if n else nan2, nan2)

    def degenerate(eigenvalues):
        return eigenvalues[0] <= 0 or eigenvalues[0] < min_elongation ** 2 * eigenvalues[1]

    center, direction, eigenvalues = _pca(points)
    if degenerate(eigenvalues):
        return failed("degenerate", center, eigenvalues)
    scale = np.sqrt(eigenvalues.sum())
    inliers = np.ones(n, bool)
    iterates = [(center, direction)]
    converged = False
    for _ in range(int(max_iterations)):
        d = np.abs(_cross2(points[inliers] - center, direction))
        keep = d <= d.mean() + k_sigma * d.std()
        if keep.all():
            converged = True
            break
        if keep.sum() < _MIN_POINTS:
            break
        inliers[np.flatnonzero(inliers)[~keep]] = False
        new_center, new_direction, eigenvalues = _pca(points[inliers])
        turn = np.arccos(min(abs(float(new_direction @ direction)), 1.0))
        shift = np.linalg.norm(new_center - center) / scale
        center, direction = new_center, new_direction
        iterates.append((center, direction))
        if turn < tolerance and shift < tolerance:
            converged = True
            break
    if degenerate(eigenvalues):
        return failed("degenerate", center, eigenvalues)
    inliers.setflags(write=False)
    iterates = tuple((_readonly(c), _readonly(v)) for c, v in iterates)
    return AxisFit(iterates[-1][0], iterates[-1][1], iterates, inliers, points,
                   _readonly(eigenvalues), converged, "ok")


def plain_axis(mask_or_points, *, n_samples: int | None = 2000,
               rng: np.random.Generator | int | None = None,
               min_elongation: float = 1.1) -> AxisFit:
    """The plain PCA axis of eq. 3.15 without outlier removal:
    :func:`robust_axis` with ``max_iterations=0`` (same parameters, same
    sample for the same ``rng``)."""
    return robust_axis(mask_or_points, n_samples=n_samples, rng=rng, max_iterations=0,
                       min_elongation=min_elongation)


# -- triangulation -----------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Axis3D:
    """A 3-D major axis triangulated from two views (§3.3, §3.4).

    Attributes
    ----------
    point : (3,) float64, mm, world
        The middle of the 3-D segment (the mean of ``endpoints``), a point
        of the line.
    direction : (3,) float64, unit, world
        Line direction, signed so that ``direction[2] > 0`` (up); a
        horizontal line (``|direction[2]| < 1e-12``) has its first non-zero
        x, y component positive.
    endpoints : (2, 3) float64, mm, world
        The 3-D end points on the line, row 0 the lower one (least along
        ``direction``), row 1 the upper one. Each view's 2-D end points are
        back-projected and their rays met with the line (each ray lies in
        its view's plane, so it meets the line unless parallel to it); the
        lower of the two views' estimates are averaged, and the upper ones.
        A view with a ray within 0.06° of parallel to the line (its camera
        centre nearly on the line) gives no estimate.
    angle_deg : float
        Angle between the two back-projected planes, degrees in [0, 90]:
        the conditioning of the triangulation (90 best).
    status : str
        ``"ok"``, or ``"degenerate"`` when the planes are within
        ``min_angle_deg`` of parallel (the axis lies, or nearly, in the
        plane of the two camera centres and itself; or a segment has zero
        length). ``point``, ``direction`` and ``endpoints`` are NaN then.
    """

    point: np.ndarray
    direction: np.ndarray
    endpoints: np.ndarray
    angle_deg: float
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def length(self) -> float:
        """Distance between the end points, mm."""
        return float(np.linalg.norm(self.endpoints[1] - self.endpoints[0]))

    def distances(self, points_world) -> np.ndarray:
        """Distances (N,) in mm of ``points_world`` (N, 3) from the line."""
        p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3) - self.point
        return np.linalg.norm(np.cross(p, self.direction), axis=1)


def _segment(segment_px, which: str) -> np.ndarray:
    s = np.asarray(segment_px, dtype=np.float64)
    if s.shape != (2, 2):
        raise HiatrackError(f"triangulate_axis: {which} must be (2, 2) end points (x, y), "
                            f"got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise HiatrackError(f"triangulate_axis: {which} holds a non-finite value "
                            "(check the 2-D axis fit's status)")
    return s


def _ray_line_parameter(origin, ray, point, direction):
    """Parameter s of the point ``point + s direction`` closest to the ray
    ``origin + t ray`` (both unit); None when they are (nearly) parallel."""
    b = float(ray @ direction)
    denominator = 1.0 - b * b
    if denominator < 1e-6:  # within 0.06° of parallel
        return None
    w = point - origin
    return (b * float(ray @ w) - float(direction @ w)) / denominator


def triangulate_axis(camera_a: Camera, segment_a, camera_b: Camera, segment_b, *,
                     min_angle_deg: float = 10.0) -> Axis3D:
    """The 3-D axis whose images are two 2-D axis segments (§3.3, §3.4).

    Parameters
    ----------
    camera_a, camera_b : Camera
    segment_a, segment_b : (2, 2) float, pixels (x, y)
        Two points of the 2-D axis in each view, observed (distorted)
        pixels, e.g. :meth:`AxisFit.endpoints`; the order of the two rows
        does not matter.
    min_angle_deg : float
        Below this angle between the two planes the result is
        ``"degenerate"``. An error ``δ`` (radians) in a plane turns the line
        by up to about ``δ / sin(angle)``: at the default 10°, six times the
        2-D axis error.

    Returns
    -------
    Axis3D

    Notes
    -----
    The plane of view ``a`` goes through the camera centre ``C_a`` and is
    spanned by the back-projected rays ``d_a0, d_a1`` of the segment's end
    points (lens distortion removed by :meth:`Camera.rays`); its normal is
    ``n_a = d_a0 × d_a1``. The axis is the intersection of the two planes,
    direction ``n_a × n_b``. Only the end points are back-projected: with
    lens distortion the image of a 3-D line is a curve, and its chord's end
    points are exact where the straight 2-D segment is not.

    References
    ----------
    D. M. Gavrila, 1996, §3.3 (recovering a part's 3-D major axis from two
    2-D axes by triangulation) and §3.4 "Initialization".
    """
    for name, cam in (("camera_a", camera_a), ("camera_b", camera_b)):
        if not isinstance(cam, Camera):
            raise HiatrackError(f"triangulate_axis: {name} must be a Camera, "
                                f"got {type(cam).__name__}")
    if not (_is_real(min_angle_deg) and 0 <= min_angle_deg < 90):
        raise HiatrackError(f"triangulate_axis: min_angle_deg must be in [0, 90), "
                            f"got {min_angle_deg!r}")
    views = []
    for cam, seg, which in ((camera_a, segment_a, "segment_a"),
                            (camera_b, segment_b, "segment_b")):
        origins, rays = cam.rays(_segment(seg, which))
        normal = np.cross(rays[0], rays[1])
        views.append((origins[0], rays, normal))
    normals = [v[2] for v in views]
    sizes = [np.linalg.norm(n) for n in normals]
    nan3 = np.full(3, np.nan)

    def degenerate(angle_deg):
        return Axis3D(_readonly(nan3), _readonly(nan3), _readonly(np.full((2, 3), np.nan)),
                      float(angle_deg), "degenerate")

    if min(sizes) < 1e-12:  # a segment of (numerically) zero length: no plane
        return degenerate(0.0)
    n_a, n_b = normals[0] / sizes[0], normals[1] / sizes[1]
    u = np.cross(n_a, n_b)
    sin_angle = float(np.linalg.norm(u))
    angle_deg = float(np.degrees(np.arcsin(min(sin_angle, 1.0))))
    if angle_deg < min_angle_deg or sin_angle < 1e-12:
        return degenerate(angle_deg)
    u /= sin_angle
    if abs(u[2]) >= 1e-12:
        u *= np.sign(u[2])
    else:
        u *= np.sign(u[0]) if abs(u[0]) >= 1e-12 else np.sign(u[1])
    # A point of the line: both plane equations plus the foot of the
    # perpendicular from the cameras' midpoint (a well-posed 3 x 3 system).
    c_a, c_b = views[0][0], views[1][0]
    A = np.stack([n_a, n_b, u])
    base = np.linalg.solve(A, [n_a @ c_a, n_b @ c_b, u @ (0.5 * (c_a + c_b))])
    lows, highs = [], []
    for origin, rays, _ in views:
        s = [_ray_line_parameter(origin, r, base, u) for r in rays]
        if None not in s:
            lows.append(min(s))
            highs.append(max(s))
    if not lows:  # every ray along the line: the axis is seen end-on
        return degenerate(angle_deg)
    s_low, s_high = float(np.mean(lows)), float(np.mean(highs))
    endpoints = base + np.outer([s_low, s_high], u)
    point = endpoints.mean(axis=0)
    return Axis3D(_readonly(point), _readonly(u), _readonly(endpoints), angle_deg, "ok")
