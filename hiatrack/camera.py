"""The calibrated camera: OpenCV's pinhole model with lens distortion.

A world point ``X`` (mm, world frame) maps to the camera frame as
``x_cam = R @ X + t`` and then to pixels exactly as ``cv2.projectPoints``
does: perspective division, the radial / tangential / thin-prism
distortion polynomial, then ``K``. Pixel coordinates are ``(x, y)`` with x
to the right, y down and the origin at the centre of the top-left pixel.
The camera looks down its +z axis. See ``docs/conventions.md``.

Epipolar geometry (dissertation §3.7, Figure 3.9) is computed in *ideal*
pixels, i.e. after removing lens distortion but keeping ``K``; with
distortion the image of a ray is a curve, which :func:`ray_image` samples.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.geometry import matrix_to_rodrigues, rodrigues_to_matrix

#: Distortion vector lengths that ``cv2.projectPoints`` accepts and we model:
#: (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, s3, s4]]]).
SUPPORTED_DISTORTION_LENGTHS = (0, 4, 5, 8, 12)
_CHUNK = 1 << 15


def _frozen(a, shape, what: str) -> np.ndarray:
    arr = np.array(a, dtype=np.float64)
    if arr.shape != shape:
        raise HiatrackError(f"camera {what} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise HiatrackError(f"camera {what} holds a non-finite value: {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Camera:
    """One calibrated camera.

    Attributes
    ----------
    name : str
        Camera name, e.g. ``"FRONT"``.
    K : (3, 3) float64
        Intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``, pixels.
    dist : (D,) float64
        OpenCV distortion coefficients, D in (0, 4, 5, 8, 12):
        ``k1, k2, p1, p2[, k3[, k4, k5, k6[, s1, s2, s3, s4]]]``.
    R : (3, 3) float64
        Rotation world -> camera.
    t : (3,) float64
        Translation world -> camera, mm.
    size : (int, int)
        Image width and height, pixels.

    All arrays are read-only; make changed cameras with
    :func:`dataclasses.replace` (or :meth:`with_pose`).
    """

    name: str
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    size: tuple[int, int] = field(default=(640, 480))

    def __post_init__(self):
        K = _frozen(self.K, (3, 3), f"{self.name!r} matrix")
        if K[0, 1] != 0.0 or K[1, 0] != 0.0 or K[2, 0] != 0.0 or K[2, 1] != 0.0 or K[2, 2] != 1.0:
            raise HiatrackError(
                f"camera {self.name!r}: matrix must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] "
                f"(no skew), got {K.tolist()}"
            )
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise HiatrackError(f"camera {self.name!r}: focal lengths must be positive")
        dist = np.array(self.dist, dtype=np.float64).ravel()
        if dist.size not in SUPPORTED_DISTORTION_LENGTHS:
            raise HiatrackError(
                f"camera {self.name!r}: {dist.size} distortion coefficients; supported are "
                f"{', '.join(map(str, SUPPORTED_DISTORTION_LENGTHS))} (the tilted-sensor model "
                "with 14 is not)"
            )
        dist = _frozen(dist, (dist.size,), f"{self.name!r} distortions")
        R = _frozen(self.R, (3, 3), f"{self.name!r} rotation")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise HiatrackError(f"camera {self.name!r}: rotation is not a proper rotation matrix")
        t = _frozen(np.ravel(self.t), (3,), f"{self.name!r} translation")
        size = tuple(int(s) for s in self.size)
        if len(size) != 2 or min(size) <= 0:
            raise HiatrackError(f"camera {self.name!r}: size must be [width, height] > 0")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "size", size)

    # -- construction ----------------------------------------------------
    @classmethod
    def from_rvec(cls, name, K, dist, rvec, t, size=(640, 480)) -> Camera:
        """Camera from a Rodrigues vector ``rvec`` (3,) radians, world -> camera.

        The vector is remembered, so :attr:`rvec` gives it back bit for bit
        (a calibration file read and written again is unchanged)."""
        rvec = np.array(rvec, dtype=np.float64).ravel()
        cam = cls(name=name, K=K, dist=dist, R=rodrigues_to_matrix(rvec), t=t, size=size)
        rvec.setflags(write=False)
        object.__setattr__(cam, "_rvec", rvec)
        return cam

    @classmethod
    def look_at(cls, name, K, dist, center, target, up=(0.0, 0.0, 1.0), size=(640, 480)):
        """Camera at ``center`` (3,) mm looking at ``target`` (3,) mm, image
        y axis pointing as far down (against ``up``) as possible."""
        center = np.asarray(center, dtype=np.float64)
        z = np.asarray(target, dtype=np.float64) - center
        z /= np.linalg.norm(z)
        x = np.cross(-np.asarray(up, dtype=np.float64), z)  # right = down x forward
        if np.linalg.norm(x) < 1e-9:
            raise HiatrackError(f"camera {name!r}: viewing direction is parallel to 'up'")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.stack([x, y, z])
        return cls(name=name, K=K, dist=dist, R=R, t=-R @ center, size=size)

    def with_pose(self, R: np.ndarray, t: np.ndarray) -> Camera:
        """The same camera with extrinsics ``R`` (3, 3), ``t`` (3,) world -> camera."""
        return dataclasses.replace(self, R=R, t=t)

    # -- parameters ------------------------------------------------------
    @property
    def rvec(self) -> np.ndarray:
        """(3,) Rodrigues vector of ``R``, radians."""
        given = getattr(self, "_rvec", None)
        return given.copy() if given is not None else matrix_to_rodrigues(self.R)

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in the world frame, mm: ``-R^T t``."""
        return -self.R.T @ self.t

    @property
    def fx(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy(self) -> float:
        return float(self.K[1, 2])

    @property
    def projection_matrix(self) -> np.ndarray:
        """(3, 4) ideal projection ``K [R | t]`` (no distortion)."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    # -- projection ------------------------------------------------------
    def world_to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """``x_cam = R X + t``: (*, 3) world mm -> (*, 3) camera frame mm."""
        points_world = np.asarray(points_world, dtype=np.float64)
        return points_world @ self.R.T + self.t

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """Project world points to pixels, identical to ``cv2.projectPoints``.

        Parameters
        ----------
        points_world : (*, 3) float, mm, world frame

        Returns
        -------
        points_px : (*, 2) float64, pixels (x, y)

        Notes
        -----
        Like OpenCV, points behind the camera are projected too (mirrored);
        check ``world_to_camera(X)[..., 2] > 0`` where that matters.
        """
        return self.camera_to_pixels(self.world_to_camera(points_world))

    def camera_to_pixels(self, points_cam: np.ndarray) -> np.ndarray:
        """(*, 3) camera-frame points -> (*, 2) pixels, with distortion."""
        points_cam = np.asarray(points_cam, dtype=np.float64)
        z = points_cam[..., 2]
        inv_z = np.where(z != 0.0, 1.0 / np.where(z != 0.0, z, 1.0), 1.0)  # as OpenCV
        xy = points_cam[..., :2] * inv_z[..., None]
        return self.normalized_to_pixels(xy)

    def normalized_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Apply distortion and ``K`` to normalized image coordinates.

        Parameters
        ----------
        xy : (*, 2) float
            ``(x / z, y / z)`` in the camera frame.

        Returns
        -------
        points_px : (*, 2) float64
        """
        xy = np.asarray(xy, dtype=np.float64)
        d = np.zeros(12)
        d[: self.dist.size] = self.dist
        xd, yd = distort(xy[..., 0], xy[..., 1], d)
        return np.stack([self.K[0, 0] * xd + self.K[0, 2], self.K[1, 1] * yd + self.K[1, 2]], -1)

    def pixels_to_normalized(self, points_px: np.ndarray) -> np.ndarray:
        """Remove ``K`` and lens distortion: (*, 2) pixels -> (*, 2)
        normalized coordinates ``(x / z, y / z)``.

        Inverts :meth:`normalized_to_pixels` by Newton's method with the
        analytic 2 × 2 Jacobian of the distortion polynomial, run until the
        residual is below 1e-14 (normalized units, ~1e-11 px), so the round
        trip is exact to rounding wherever the lens model is invertible.
        (``cv2.undistortPoints`` runs 5 fixed-point steps by default, which
        leaves errors of a few hundredths of a pixel towards the corners.)
        """
        points_px = np.asarray(points_px, dtype=np.float64)
        target = (points_px - self.K[:2, 2]) / np.diag(self.K)[:2]
        if self.dist.size == 0 or not np.any(self.dist):
            return target
        shape = target.shape
        target = target.reshape(-1, 2)
        out = np.empty_like(target)
        # Chunks keep the temporaries in cache (millions of points otherwise
        # spend most of their time page-faulting fresh allocations).
        for start in range(0, len(target), _CHUNK):
            out[start:start + _CHUNK] = self._undistort_chunk(target[start:start + _CHUNK])
        return out.reshape(shape)

    def _undistort_chunk(self, target: np.ndarray) -> np.ndarray:
        xy = target.copy()
        for _ in range(50):
            f, J = self._distort_normalized(xy)
            f -= target
            if np.max(np.abs(f), initial=0.0) < 1e-14:
                break
            det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
            det = np.where(np.abs(det) < 1e-12, 1e-12, det)
            dx = (J[:, 1, 1] * f[:, 0] - J[:, 0, 1] * f[:, 1]) / det
            dy = (-J[:, 1, 0] * f[:, 0] + J[:, 0, 0] * f[:, 1]) / det
            step = np.stack([dx, dy], axis=1)
            # Keep steps modest so that strongly distorted corners cannot jump
            # to the far, non-physical branch of the polynomial.
            norm = np.linalg.norm(step, axis=1, keepdims=True)
            step *= np.minimum(1.0, 0.5 / np.maximum(norm, 1e-300))
            xy -= step
        return xy

    def _distort_normalized(self, xy: np.ndarray):
        """Distortion in normalized units and its Jacobian.

        Returns ``xy_d`` (N, 2) and ``J`` (N, 2, 2) = d xy_d / d xy.
        """
        d = np.zeros(12)
        d[: self.dist.size] = self.dist
        k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = d
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        r4 = r2 * r2
        A = 1 + k1 * r2 + k2 * r4 + k3 * r4 * r2
        B = 1 + k4 * r2 + k5 * r4 + k6 * r4 * r2
        rad = A / B
        dA = k1 + 2 * k2 * r2 + 3 * k3 * r4
        dB = k4 + 2 * k5 * r2 + 3 * k6 * r4
        drad = (dA * B - A * dB) / (B * B)
        px = s1 + 2 * s2 * r2
        py = s3 + 2 * s4 * r2
        xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) + s1 * r2 + s2 * r4
        yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y + s3 * r2 + s4 * r4
        J = np.empty((len(x), 2, 2))
        J[:, 0, 0] = rad + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x + 2 * x * px
        J[:, 0, 1] = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y + 2 * y * px
        J[:, 1, 0] = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y + 2 * x * py
        J[:, 1, 1] = rad + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x + 2 * y * py
        return np.stack([xd, yd], axis=1), J

    def undistort_pixels(self, points_px: np.ndarray) -> np.ndarray:
        """(*, 2) observed pixels -> (*, 2) *ideal* pixels (``K`` applied to
        the undistorted normalized coordinates)."""
        xy = self.pixels_to_normalized(points_px)
        return xy * np.diag(self.K)[:2] + self.K[:2, 2]

    def rays(self, points_px: np.ndarray):
        """Back-project pixels to rays in the world frame.

        Parameters
        ----------
        points_px : (*, 2) float, pixels

        Returns
        -------
        origins_world : (*, 3) float64
            The camera centre, repeated, mm.
        directions_world : (*, 3) float64
            Unit vectors; ``origin + s * direction`` (s > 0 mm) projects back
            onto ``points_px``.
        """
        xy = self.pixels_to_normalized(points_px)
        d_cam = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
        d_world = d_cam @ self.R  # R^T d for row vectors
        d_world /= np.linalg.norm(d_world, axis=-1, keepdims=True)
        origins = np.broadcast_to(self.center, d_world.shape).copy()
        return origins, d_world

    def __repr__(self) -> str:
        return (
            f"Camera(name={self.name!r}, fx={self.fx:.2f}, fy={self.fy:.2f}, cx={self.cx:.2f}, "
            f"cy={self.cy:.2f}, dist={np.round(self.dist, 5).tolist()}, "
            f"center={np.round(self.center, 1).tolist()}, size={self.size})"
        )


# -- epipolar geometry -------------------------------------------------------
def distort(x, y, coefficients):
    """OpenCV's lens distortion of normalized coordinates (the model of
    ``cv2.projectPoints``: rational radial, tangential, thin prism).

    Parameters
    ----------
    x, y : (*,) float
        Ideal normalized coordinates (camera x/z, y/z).
    coefficients : sequence of 12
        ``k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4``; each a scalar, or an array
        that broadcasts against ``x`` (one camera per row).

    Returns
    -------
    xd, yd : (*,) float64
        Distorted normalized coordinates.
    """
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = coefficients
    r2 = x * x + y * y
    r4 = r2 * r2
    r6 = r4 * r2
    radial = (1 + k1 * r2 + k2 * r4 + k3 * r6) / (1 + k4 * r2 + k5 * r4 + k6 * r6)
    a1 = 2 * x * y
    xd = x * radial + p1 * a1 + p2 * (r2 + 2 * x * x) + s1 * r2 + s2 * r4
    yd = y * radial + p1 * (r2 + 2 * y * y) + p2 * a1 + s3 * r2 + s4 * r4
    return xd, yd


def fundamental_matrix(camera_from: Camera, camera_to: Camera) -> np.ndarray:
    """Fundamental matrix between two cameras, in ideal (undistorted) pixels.

    Returns
    -------
    F : (3, 3) float64
        ``x_to^T F x_from = 0`` for homogeneous ideal pixels of the same world
        point; ``F x_from`` is the epipolar line in ``camera_to``.
        ``F = K_to^-T [t]x R K_from^-1`` with ``(R, t)`` from ``camera_from``'s
        frame to ``camera_to``'s.
    """
    R = camera_to.R @ camera_from.R.T
    t = camera_to.t - R @ camera_from.t
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    E = tx @ R
    F = np.linalg.inv(camera_to.K).T @ E @ np.linalg.inv(camera_from.K)
    return F / np.linalg.norm(F)


def epipolar_lines(points_px_from: np.ndarray, camera_from: Camera, camera_to: Camera):
    """Epipolar lines in ``camera_to`` of observed pixels in ``camera_from``.

    Parameters
    ----------
    points_px_from : (N, 2) float, observed (distorted) pixels in camera_from

    Returns
    -------
    lines : (N, 3) float64
        ``(a, b, c)`` with ``a^2 + b^2 = 1``: the line ``a x + b y + c = 0`` in
        camera_to's *ideal* pixels, so ``lines @ (x, y, 1)`` is a signed
        distance in pixels.
    """
    ideal = camera_from.undistort_pixels(np.asarray(points_px_from, dtype=np.float64))
    h = np.concatenate([ideal, np.ones((len(ideal), 1))], axis=1)
    lines = h @ fundamental_matrix(camera_from, camera_to).T
    return lines / np.linalg.norm(lines[:, :2], axis=1, keepdims=True)


def point_line_distance(points_px_to: np.ndarray, lines: np.ndarray, camera_to: Camera):
    """Distances (N,) in pixels from observed pixels of ``camera_to`` to
    ``lines`` (N, 3) from :func:`epipolar_lines`, measured in ideal pixels."""
    ideal = camera_to.undistort_pixels(np.asarray(points_px_to, dtype=np.float64))
    return np.abs(np.sum(lines[:, :2] * ideal, axis=1) + lines[:, 2])


def ray_image(
    point_px_from: np.ndarray,
    camera_from: Camera,
    camera_to: Camera,
    *,
    near_mm: float = 50.0,
    samples: int = 400,
) -> np.ndarray:
    """The image in ``camera_to`` of the half-line of one pixel of
    ``camera_from`` (its epipolar curve, lens distortion included).

    Parameters
    ----------
    point_px_from : (2,) float, observed pixel in camera_from
    near_mm : float
        Start of the half-line, mm from camera_from's centre.
    samples : int
        Points along it, uniform in inverse depth (so about uniform in the
        image) from ``near_mm`` to infinity.

    Returns
    -------
    curve_px : (M, 2) float64
        The part in front of camera_to and inside its lens model's range, in
        order from near to far; its far end is the vanishing point of the
        ray when that is in range (M <= samples).

    Notes
    -----
    Points whose undistorted radius exceeds 1.5 times that of the image
    corners are left out: there the distortion polynomial, fitted inside
    the image only, can fold back and draw spurious curves into the image.
    """
    origin, direction = camera_from.rays(np.asarray(point_px_from, dtype=np.float64)[None])
    origin, direction = origin[0], direction[0]
    # Homogeneous points (origin * w + direction, w), w = 1 / depth.
    w = np.linspace(1.0 / near_mm, 0.0, samples)
    pts_world_h = origin[None] * w[:, None] + direction[None]
    pts_cam = pts_world_h @ camera_to.R.T + camera_to.t * w[:, None]
    front = pts_cam[:, 2] > 1e-9
    pts_cam = pts_cam[front]
    xy = pts_cam[:, :2] / pts_cam[:, 2:3]
    w, h = camera_to.size
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    r_max = 1.5 * np.max(np.linalg.norm(camera_to.pixels_to_normalized(corners), axis=1))
    inside = np.linalg.norm(xy, axis=1) <= r_max
    return camera_to.normalized_to_pixels(xy[inside])
