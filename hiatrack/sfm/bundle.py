"""Batch bundle adjustment of monocular feature tracks, the accuracy
reference for the head EKF (issue 9): every frame's pose and every
feature's 3-D point at once, by ``scipy.optimize.least_squares`` on the
reprojection errors.

Gauge: the first frame's camera frame is the object frame (its pose is the
identity) and the fixed feature keeps its first-frame depth (its x and y
are free), the same seven degrees of freedom the EKF fixes. Unlike the EKF
(eq. 5.2), the first-frame image positions are not taken as exact: each
point has three free coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.geometry import matrix_to_rodrigues, rodrigues_to_matrix


@dataclass(frozen=True, eq=False)
class BundleResult:
    """A bundle adjustment.

    Attributes
    ----------
    rotation : (T, 3, 3) float64
        First-frame camera -> camera at each frame.
    translation : (T, 3) float64, mm
        ``x_cam = rotation x_first + translation``.
    points : (N, 3) float64, mm
        Points in the first frame's camera frame (NaN for features never
        seen).
    rms_px : float
        RMS reprojection error.
    success : bool
        ``least_squares`` converged.
    message : str
    """

    rotation: np.ndarray
    translation: np.ndarray
    points: np.ndarray
    rms_px: float
    success: bool
    message: str


def _rotate(rvecs: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Rotate (M, 3) points by (M, 3) Rodrigues vectors (vectorized)."""
    theta = np.linalg.norm(rvecs, axis=1, keepdims=True)
    small = theta < 1e-12
    k = np.where(small, 0.0, rvecs / np.where(small, 1.0, theta))
    c, s = np.cos(theta), np.sin(theta)
    cross = np.cross(k, points)
    dot = np.sum(k * points, axis=1, keepdims=True)
    rot = points * c + cross * s + k * dot * (1 - c)
    return np.where(small, points + np.cross(rvecs, points), rot)


def bundle_adjust(uv_px: np.ndarray, focal_px: float, principal_point, fixed_feature: int,
                  rotation0: np.ndarray, translation0: np.ndarray, points0: np.ndarray, *,
                  loss: str = "linear", max_nfev: int = 200) -> BundleResult:
    """Refine poses and points by least squares on the reprojection errors.

    Parameters
    ----------
    uv_px : (T, N, 2) float, pixels
        Observations, NaN where missing (no lens distortion).
    focal_px : float
    principal_point : (2,) float, pixels
    fixed_feature : int
        Index of the feature whose depth (z in the first frame) is held.
    rotation0 : (T, 3, 3) float
        Initial first-frame -> frame rotations (frame 0's is forced to I).
    translation0 : (T, 3) float, mm
    points0 : (N, 3) float, mm
        Initial points in the first frame (NaN rows: features never seen,
        left out).
    loss : str
        ``least_squares`` loss (``"linear"``: plain least squares).
    max_nfev : int

    Returns
    -------
    BundleResult
    """
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix

    uv_px = np.asarray(uv_px, np.float64)
    T, N = uv_px.shape[:2]
    pp = np.asarray(principal_point, np.float64)
    obs = np.all(np.isfinite(uv_px), axis=2)
    pts0 = np.asarray(points0, np.float64)
    used = obs.any(axis=0) & np.all(np.isfinite(pts0), axis=1)
    if not used[fixed_feature]:
        raise HiatrackError("bundle adjustment: the fixed feature has no observation")
    if not np.all(np.isfinite(rotation0)) or not np.all(np.isfinite(translation0)):
        raise HiatrackError("bundle adjustment: the initial poses hold non-finite values")
    fidx, pidx = np.nonzero(obs & used[None])
    z = uv_px[fidx, pidx]
    point_ids = np.flatnonzero(used)
    col_of_point = -np.ones(N, np.intp)
    col_of_point[point_ids] = np.arange(len(point_ids))
    fixed_col = col_of_point[fixed_feature]
    z_fixed = pts0[fixed_feature, 2]
    n_pose = 6 * (T - 1)
    # point parameters: 3 per point, but only x, y for the fixed one
    pt_offsets = np.empty(len(point_ids), np.intp)
    off = n_pose
    for j in range(len(point_ids)):
        pt_offsets[j] = off
        off += 2 if j == fixed_col else 3
    n_params = off

    def unpack(p):
        rv = np.zeros((T, 3))
        tr = np.zeros((T, 3))
        poses = p[:n_pose].reshape(T - 1, 6)
        rv[1:], tr[1:] = poses[:, :3], poses[:, 3:]
        P = np.empty((len(point_ids), 3))
        for j in range(len(point_ids)):
            o = pt_offsets[j]
            P[j] = (p[o], p[o + 1], z_fixed) if j == fixed_col else p[o:o + 3]
        return rv, tr, P

    def residuals(p):
        rv, tr, P = unpack(p)
        Xc = _rotate(rv[fidx], P[col_of_point[pidx]]) + tr[fidx]
        proj = focal_px * Xc[:, :2] / Xc[:, 2:3] + pp
        return (proj - z).ravel()

    sparsity = lil_matrix((2 * len(z), n_params), dtype=np.int8)
    for r, (f, i) in enumerate(zip(fidx, pidx)):
        rows = [2 * r, 2 * r + 1]
        if f > 0:
            for c in range(6 * (f - 1), 6 * f):
                sparsity[rows[0], c] = sparsity[rows[1], c] = 1
        j = col_of_point[i]
        width = 2 if j == fixed_col else 3
        for c in range(pt_offsets[j], pt_offsets[j] + width):
            sparsity[rows[0], c] = sparsity[rows[1], c] = 1

    p0 = np.empty(n_params)
    R0 = np.asarray(rotation0, np.float64)
    p0[:n_pose] = np.column_stack([matrix_to_rodrigues(R0[1:]),
                                   np.asarray(translation0, np.float64)[1:]]).ravel()
    for j, i in enumerate(point_ids):
        o = pt_offsets[j]
        if j == fixed_col:
            p0[o:o + 2] = pts0[i, :2]
        else:
            p0[o:o + 3] = pts0[i]
    sol = least_squares(residuals, p0, jac_sparsity=sparsity.tocsr(), method="trf",
                        x_scale="jac", loss=loss, max_nfev=max_nfev)
    rv, tr, P = unpack(sol.x)
    points = np.full((N, 3), np.nan)
    points[point_ids] = P
    r = residuals(sol.x)
    return BundleResult(rotation=rodrigues_to_matrix(rv), translation=tr, points=points,
                        rms_px=float(np.sqrt(np.mean(r ** 2) * 2)), success=bool(sol.success),
                        message=str(sol.message))
