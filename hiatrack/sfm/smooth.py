"""Batch smoothing of a head EKF track (an extension of §5.2, ``head-ekf
--smooth``).

The EKF (:mod:`~hiatrack.sfm.ekf`) estimates each frame's pose from the
frames up to it, linearized once per frame. On a recorded sequence every
frame's tracks are at hand, so the whole track can be refined afterwards:
the maximum a posteriori poses and structure of all frames at once, by
``scipy.optimize.least_squares`` started from the filter's estimate, on

* the reprojection errors of every measured feature, divided by σ_px
  (eq. 5.1's pinhole, the same ideal pixels as the filter), and
* a constant-velocity motion prior: the change between consecutive
  frames of the interframe rotation (``log(R_{k+1} R_kᵀ) - log(R_k
  R_{k-1}ᵀ)``, degrees) and the second difference of the rotation
  centre's position (mm), divided by ``sigma_rotation_deg`` and
  ``sigma_translation_mm`` (the std of the angular and linear
  acceleration per frame²).

Gauge: the filter's. Frame 0's pose is the identity with the rotation
centre where the filter put it, and the fixed feature keeps its depth
(its x and y are free), so the result is in the filter's head frame and
scale. Each refined feature has three free coordinates (unlike eq. 5.2's
single depth along its first ray). Features measured in fewer than
``min_views`` frames cannot be placed in depth by the tracks and are left
out (NaN).

This is the smoother a batch tool can run, not the recursive filter of
the issue; docs/head_ekf.md compares the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.geometry import matrix_to_quaternion, quaternion_to_matrix


@dataclass(frozen=True)
class SmoothConfig:
    """Settings of :func:`smooth_track`.

    Attributes
    ----------
    sigma_px : float
        Measurement noise std, pixels (the filter's ``sigma_px``).
    sigma_rotation_deg : float
        Std of the change of the interframe rotation per frame (angular
        acceleration, degrees/frame²).
    sigma_translation_mm : float
        Std of the rotation centre's second difference (mm/frame²).
    min_views : int
        Features measured in fewer frames are left out.
    max_nfev : int
        Most residual evaluations of ``least_squares``.
    """

    sigma_px: float = 2.0
    sigma_rotation_deg: float = 0.3
    sigma_translation_mm: float = 0.5
    min_views: int = 3
    max_nfev: int = 200

    def __post_init__(self):
        for name in ("sigma_px", "sigma_rotation_deg", "sigma_translation_mm"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise HiatrackError(f"smoothing: {name} must be positive, got {value}")
        if self.min_views < 2:
            raise HiatrackError(f"smoothing: min_views must be at least 2, got {self.min_views}")
        if self.max_nfev < 1:
            raise HiatrackError(f"smoothing: max_nfev must be positive, got {self.max_nfev}")


@dataclass(frozen=True, eq=False)
class SmoothResult:
    """A smoothed track, in the conventions of
    :class:`~hiatrack.sfm.ekf.EkfResult`.

    Attributes
    ----------
    rotation : (T, 4) float64
        Unit quaternions ``(w, x, y, z)``, head -> camera.
    translation : (T, 3) float64, mm
        ``x_cam = R x_head + translation`` (the rotation centre in the
        camera frame).
    points_head : (N, 3) float64, mm
        Structure in the head frame (NaN for features left out).
    refined : (N,) bool
        The features refined (measured in at least ``min_views`` frames).
    rms_px : float
        RMS reprojection error (Euclidean, over the measured features of
        every frame), pixels.
    success : bool
        ``least_squares`` converged.
    message : str
    """

    rotation: np.ndarray
    translation: np.ndarray
    points_head: np.ndarray
    refined: np.ndarray
    rms_px: float
    success: bool
    message: str

    def rotation_matrices(self) -> np.ndarray:
        """(T, 3, 3) head -> camera."""
        return quaternion_to_matrix(self.rotation)


def motion_prior_residuals(rotvecs: np.ndarray, centres: np.ndarray, sigma_rotation_deg: float,
                           sigma_translation_mm: float) -> np.ndarray:
    """The constant-velocity prior's residuals of a track.

    Parameters
    ----------
    rotvecs : (T, 3) float, radians
        Rotation vectors of the head -> camera rotations ``R_k``.
    centres : (T, 3) float, mm
        The rotation centre in the camera frame at each frame.
    sigma_rotation_deg, sigma_translation_mm : float

    Returns
    -------
    (2, T - 2, 3) float64
        ``[0]``: ``(log(R_{k+2} R_{k+1}ᵀ) - log(R_{k+1} R_kᵀ))`` in degrees
        over ``sigma_rotation_deg``; ``[1]``: ``(c_{k+2} - 2 c_{k+1} +
        c_k)`` over ``sigma_translation_mm`` (zero for constant angular
        and linear velocity).
    """
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(np.asarray(rotvecs, np.float64))
    step = np.degrees((R[1:] * R[:-1].inv()).as_rotvec())
    c = np.asarray(centres, np.float64)
    return np.stack([(step[1:] - step[:-1]) / sigma_rotation_deg,
                     (c[2:] - 2.0 * c[1:-1] + c[:-2]) / sigma_translation_mm])


def motion_prior_sparsity(n_frames: int, first_row: int):
    """Jacobian pattern of :func:`motion_prior_residuals` (raveled) when
    the parameters start with 6 per frame (rotation vector, centre) for
    frames 1..T-1 (frame 0 held).

    Returns
    -------
    rows, cols : (K,) intp
        The nonzero entries, rows offset by ``first_row`` (whole poses are
        marked: a conservative pattern).
    """
    n_step = max(n_frames - 2, 0)
    step = np.arange(n_step)
    rows, cols = [np.zeros(0, np.intp)], [np.zeros(0, np.intp)]
    for block in range(2):
        for offset in range(3):
            frame = step + offset
            keep = frame > 0
            row0 = first_row + 3 * (block * n_step + step[keep])
            col0 = 6 * (frame[keep] - 1)
            rows.append((row0[:, None, None] + np.arange(3)[None, :, None]
                         + np.zeros((1, 1, 6), np.intp)).ravel())
            cols.append((col0[:, None, None] + np.zeros((1, 3, 1), np.intp)
                         + np.arange(6)[None, None, :]).ravel())
    return np.concatenate(rows), np.concatenate(cols)


def smooth_track(uv: np.ndarray, focal_px: float, fixed_feature: int, rotation0: np.ndarray,
                 translation0: np.ndarray, points_head0: np.ndarray,
                 config: SmoothConfig = SmoothConfig()) -> SmoothResult:
    """Refine a track's poses and structure over all frames at once.

    Parameters
    ----------
    uv : (T, N, 2) float, pixels relative to the principal point
        The filter's measurements (ideal, square pixels), NaN where missing.
    focal_px : float
    fixed_feature : int
        Index of the scale feature (its head-frame z is held).
    rotation0 : (T, 4) float
        Initial head -> camera quaternions (an EKF result's ``rotation``).
    translation0 : (T, 3) float, mm
        Initial rotation-centre positions (the result's ``translation``).
    points_head0 : (N, 3) float, mm
        Initial structure in the head frame (NaN: never seen).
    config : SmoothConfig

    Returns
    -------
    SmoothResult
        Frame 0's pose is kept as given (the gauge).

    Raises
    ------
    HiatrackError
        When the start holds non-finite poses (a diverged filter) or puts
        a feature at or behind the camera, the fixed feature is not
        refined or fewer than 3 features are.
    """
    from scipy.optimize import least_squares
    from scipy.sparse import coo_matrix
    from scipy.spatial.transform import Rotation

    uv = np.asarray(uv, np.float64)
    T, N = uv.shape[:2]
    q0 = np.asarray(rotation0, np.float64)
    t0 = np.asarray(translation0, np.float64)
    pts0 = np.asarray(points_head0, np.float64)
    if q0.shape != (T, 4) or t0.shape != (T, 3) or pts0.shape != (N, 3):
        raise HiatrackError(f"smoothing: shapes {q0.shape}, {t0.shape}, {pts0.shape} do not "
                            f"match {T} frames and {N} features")
    if T < 3:
        raise HiatrackError(f"smoothing: needs at least 3 frames, got {T}")
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(t0))):
        raise HiatrackError("smoothing: the track holds non-finite poses (a diverged filter)")
    seen = np.all(np.isfinite(uv), axis=2)
    refined = (seen.sum(axis=0) >= config.min_views) & np.all(np.isfinite(pts0), axis=1)
    if not refined[fixed_feature]:
        raise HiatrackError(f"smoothing: the fixed feature is measured in fewer than "
                            f"{config.min_views} frames")
    if refined.sum() < 3:
        raise HiatrackError(f"smoothing: only {int(refined.sum())} feature(s) measured in "
                            f"{config.min_views} frames or more")
    ids = np.flatnonzero(refined)
    M = len(ids)
    fixed_col = int(np.flatnonzero(ids == fixed_feature)[0])
    z_fixed = pts0[fixed_feature, 2]
    obs = seen[:, ids]
    fidx, pidx = np.nonzero(obs)
    z = uv[:, ids][fidx, pidx]
    R_first = Rotation.from_quat(q0[0, [1, 2, 3, 0]])
    c_first = t0[0]
    # parameters: (rotation vector, centre) of frames 1..T-1, then 3 per
    # point except 2 (x, y) for the fixed one
    n_pose = 6 * (T - 1)
    point_col = n_pose + 3 * np.arange(M) - (np.arange(M) > fixed_col)
    widths = np.where(np.arange(M) == fixed_col, 2, 3)
    n_params = n_pose + int(widths.sum())

    def unpack(p):
        poses = p[:n_pose].reshape(T - 1, 6)
        rv = np.vstack([R_first.as_rotvec(), poses[:, :3]])
        c = np.vstack([c_first, poses[:, 3:]])
        free = p[n_pose:]
        P = np.empty((M, 3))
        before, after = free[:3 * fixed_col], free[3 * fixed_col + 2:]
        P[:fixed_col] = before.reshape(-1, 3)
        P[fixed_col] = (free[3 * fixed_col], free[3 * fixed_col + 1], z_fixed)
        P[fixed_col + 1:] = after.reshape(-1, 3)
        return rv, c, P

    def residuals(p):
        rv, c, P = unpack(p)
        x_cam = Rotation.from_rotvec(rv[fidx]).apply(P[pidx]) + c[fidx]
        reproj = (focal_px * x_cam[:, :2] / x_cam[:, 2:3] - z) / config.sigma_px
        prior = motion_prior_residuals(rv, c, config.sigma_rotation_deg,
                                       config.sigma_translation_mm)
        return np.concatenate([reproj.ravel(), prior.ravel()])

    # Jacobian sparsity: a reprojection pair depends on its frame's pose
    # and its point; a prior triple on the poses of three frames in a row
    rows, cols = [], []
    r_pair = 2 * np.arange(len(z))
    later = fidx > 0
    for d in range(2):
        for j in range(6):
            rows.append(r_pair[later] + d)
            cols.append(6 * (fidx[later] - 1) + j)
        for j in range(3):
            keep = widths[pidx] > j
            rows.append(r_pair[keep] + d)
            cols.append(point_col[pidx[keep]] + j)
    n_reproj = 2 * len(z)
    prior_rows, prior_cols = motion_prior_sparsity(T, n_reproj)
    rows, cols = np.concatenate([*rows, prior_rows]), np.concatenate([*cols, prior_cols])
    n_res = n_reproj + 6 * (T - 2)
    sparsity = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)),
                          shape=(n_res, n_params)).tocsr()
    sparsity.data[:] = 1

    rv0 = Rotation.from_quat(q0[:, [1, 2, 3, 0]]).as_rotvec()
    p0 = np.empty(n_params)
    p0[:n_pose] = np.column_stack([rv0[1:], t0[1:]]).ravel()
    P0 = pts0[ids]
    free0 = np.concatenate([P0[:fixed_col].ravel(), P0[fixed_col, :2],
                            P0[fixed_col + 1:].ravel()])
    p0[n_pose:] = free0
    rv_start, c_start, P_start = unpack(p0)
    depth = (Rotation.from_rotvec(rv_start[fidx]).apply(P_start[pidx]) + c_start[fidx])[:, 2]
    if not np.all(depth > 0):
        k = int(fidx[np.flatnonzero(~(depth > 0))[0]])
        raise HiatrackError(f"smoothing: the start puts a feature at or behind the camera "
                            f"(track row {k})")
    sol = least_squares(residuals, p0, jac_sparsity=sparsity, method="trf", x_scale="jac",
                        max_nfev=config.max_nfev)
    rv, c, P = unpack(sol.x)
    R = Rotation.from_rotvec(rv).as_matrix()
    points = np.full((N, 3), np.nan)
    points[ids] = P
    r = residuals(sol.x)[:n_reproj] * config.sigma_px
    return SmoothResult(rotation=matrix_to_quaternion(R), translation=c, points_head=points,
                        refined=refined, rms_px=float(np.sqrt(2.0 * np.mean(r ** 2))),
                        success=bool(sol.success), message=str(sol.message))
