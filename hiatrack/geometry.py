"""Rotations and rigid transforms, vectorized over leading dimensions.

Conventions (see ``docs/conventions.md``): a rigid transform ``(R, t)`` maps
points of frame A into frame B as ``x_B = R @ x_A + t``; its name says
which way, e.g. ``R_world_to_cam``. Rotation vectors are Rodrigues vectors
(axis times angle, radians), as in ``cv2.Rodrigues``.
"""

from __future__ import annotations

import numpy as np


def rodrigues_to_matrix(rvec: np.ndarray) -> np.ndarray:
    """Rotation matrices from Rodrigues vectors.

    Parameters
    ----------
    rvec : (*, 3) float
        Axis times angle, radians.

    Returns
    -------
    R : (*, 3, 3) float64
        ``R = I + sin(θ) [k]x + (1 - cos(θ)) [k]x^2`` with ``θ = |rvec|``,
        ``k = rvec / θ``; the identity where ``θ = 0``. Same as
        ``cv2.Rodrigues`` to rounding.
    """
    rvec = np.asarray(rvec, dtype=np.float64)
    theta = np.linalg.norm(rvec, axis=-1)
    small = theta < 1e-12
    safe = np.where(small, 1.0, theta)
    k = rvec / safe[..., None]
    kx = _skew(k)
    s = np.sin(theta)[..., None, None]
    c = (1.0 - np.cos(theta))[..., None, None]
    R = np.eye(3) + s * kx + c * (kx @ kx)
    # Below 1e-12 rad the second-order term is far under rounding: I + [r]x.
    if R.ndim == 2:
        return np.eye(3) + _skew(rvec) if small else R
    if small.any():
        R[small] = np.eye(3) + _skew(rvec[small])
    return R


def matrix_to_rodrigues(R: np.ndarray) -> np.ndarray:
    """Rodrigues vectors from rotation matrices (inverse of
    :func:`rodrigues_to_matrix`), robust near 0 and 180 degrees.

    Parameters
    ----------
    R : (*, 3, 3) float
        Rotation matrices (orthonormal, det +1).

    Returns
    -------
    rvec : (*, 3) float64
        Angle in [0, π] times the unit axis.
    """
    R = np.asarray(R, dtype=np.float64)
    q = matrix_to_quaternion(R)
    w = np.clip(q[..., 0], -1.0, 1.0)
    xyz = q[..., 1:]
    norm_xyz = np.linalg.norm(xyz, axis=-1)
    angle = 2.0 * np.arctan2(norm_xyz, w)
    # angle / sin(angle / 2); tends to 2 when the angle tends to zero.
    scale = np.where(norm_xyz > 1e-12, angle / np.where(norm_xyz > 1e-12, norm_xyz, 1.0), 2.0)
    return xyz * scale[..., None]


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(w, x, y, z)`` with ``w >= 0`` from rotation matrices
    (Shepperd's method, stable for every angle).

    Parameters
    ----------
    R : (*, 3, 3) float

    Returns
    -------
    q : (*, 4) float64
    """
    R = np.asarray(R, dtype=np.float64)
    m = R
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cand = np.stack(
        [
            np.stack([1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                      m[..., 1, 0] - m[..., 0, 1]], axis=-1),
            np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + 2 * m[..., 0, 0] - tr,
                      m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], axis=-1),
            np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                      1 + 2 * m[..., 1, 1] - tr, m[..., 1, 2] + m[..., 2, 1]], axis=-1),
            np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                      m[..., 1, 2] + m[..., 2, 1], 1 + 2 * m[..., 2, 2] - tr], axis=-1),
        ],
        axis=-2,
    )
    diag = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], axis=-1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from quaternions ``(w, x, y, z)`` (normalized first).

    Parameters
    ----------
    q : (*, 4) float

    Returns
    -------
    R : (*, 3, 3) float64
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle of the rotation ``R_a^T R_b`` in degrees, i.e. how far apart two
    orientations are.

    Parameters
    ----------
    R_a, R_b : (*, 3, 3) float

    Returns
    -------
    angle : (*) float64, degrees in [0, 180]
    """
    rel = np.swapaxes(np.asarray(R_a), -1, -2) @ np.asarray(R_b)
    return np.degrees(np.linalg.norm(matrix_to_rodrigues(rel), axis=-1))


def compose(R_bc: np.ndarray, t_bc: np.ndarray, R_ab: np.ndarray, t_ab: np.ndarray):
    """Compose rigid transforms: ``(R_ac, t_ac)`` with
    ``x_c = R_bc (R_ab x_a + t_ab) + t_bc``.

    Parameters
    ----------
    R_bc : (*, 3, 3), t_bc : (*, 3)
        The second transform (frame b to c).
    R_ab : (*, 3, 3), t_ab : (*, 3)
        The first transform (frame a to b).

    Returns
    -------
    R_ac : (*, 3, 3) float64
    t_ac : (*, 3) float64
    """
    R_bc = np.asarray(R_bc, dtype=np.float64)
    R_ac = R_bc @ np.asarray(R_ab, dtype=np.float64)
    t_ac = np.einsum("...ij,...j->...i", R_bc, np.asarray(t_ab, dtype=np.float64)) + t_bc
    return R_ac, t_ac


def invert(R_ab: np.ndarray, t_ab: np.ndarray):
    """Inverse rigid transform: ``(R_ba, t_ba) = (R^T, -R^T t)``.

    Parameters
    ----------
    R_ab : (*, 3, 3), t_ab : (*, 3)

    Returns
    -------
    R_ba : (*, 3, 3) float64
    t_ba : (*, 3) float64
    """
    R_ba = np.swapaxes(np.asarray(R_ab, dtype=np.float64), -1, -2)
    t_ba = -np.einsum("...ij,...j->...i", R_ba, np.asarray(t_ab, dtype=np.float64))
    return R_ba, t_ba


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``[v]x`` of (*, 3) vectors, shape (*, 3, 3)."""
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], axis=-2
    )
