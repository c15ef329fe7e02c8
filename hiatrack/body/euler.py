"""Z-Y-Z Euler angles, eq. 3.3 of the dissertation.

``R(φ, θ, ψ) = Rz(φ) @ Ry(θ) @ Rz(ψ)``: a rotation by ψ about z, then by θ
about y, then by φ about z, all about the axes of the fixed (parent) frame.
Angles in radians; everything is vectorized over leading dimensions.
"""

from __future__ import annotations

import numpy as np


def euler_zyz_to_matrix(phi, theta, psi) -> np.ndarray:
    """Rotation matrices of eq. 3.3.

    Parameters
    ----------
    phi, theta, psi : (*,) float, radians
        Broadcast against each other.

    Returns
    -------
    R : (*, 3, 3) float64
        ``Rz(phi) @ Ry(theta) @ Rz(psi)``, written out as in eq. 3.3.
    """
    phi, theta, psi = (np.asarray(a, dtype=np.float64) for a in (phi, theta, psi))
    if not phi.shape == theta.shape == psi.shape:
        phi, theta, psi = np.broadcast_arrays(phi, theta, psi)
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    R = np.empty(phi.shape + (3, 3))
    R[..., 0, 0] = cf * ct * cp - sf * sp
    R[..., 0, 1] = -cf * ct * sp - sf * cp
    R[..., 0, 2] = cf * st
    R[..., 1, 0] = sf * ct * cp + cf * sp
    R[..., 1, 1] = -sf * ct * sp + cf * cp
    R[..., 1, 2] = sf * st
    R[..., 2, 0] = -st * cp
    R[..., 2, 1] = st * sp
    R[..., 2, 2] = ct
    return R


def matrix_to_euler_zyz(R: np.ndarray):
    """Z-Y-Z Euler angles of rotation matrices (inverse of
    :func:`euler_zyz_to_matrix`).

    Parameters
    ----------
    R : (*, 3, 3) float
        Rotation matrices.

    Returns
    -------
    phi, theta, psi : (*,) float64, radians
        ``theta`` in [0, π], ``phi`` and ``psi`` in (-π, π]. At the gimbal
        lock (``θ`` exactly 0 or π) only ``φ + ψ`` (or ``φ - ψ``) is defined:
        ``phi`` is returned as 0 and the rotation about z goes into ``psi``.

    Notes
    -----
    ``θ = atan2(hypot(R02, R12), R22)`` keeps full precision near 0 and π,
    where ``arccos(R22)`` loses half the digits. Near θ = 0 the sum
    ``φ + ψ = atan2(R10 - R01, R00 + R11)`` is well conditioned, near π the
    difference ``φ - ψ = atan2(-(R10 + R01), R11 - R00)``; one of φ, ψ is
    taken from the third column or row and the other from the sum or
    difference, so a round trip is exact to rounding everywhere.
    """
    R = np.asarray(R, dtype=np.float64)
    st = np.hypot(R[..., 0, 2], R[..., 1, 2])
    theta = np.arctan2(st, R[..., 2, 2])
    total = np.arctan2(R[..., 1, 0] - R[..., 0, 1], R[..., 0, 0] + R[..., 1, 1])  # φ + ψ
    diff = np.arctan2(-(R[..., 1, 0] + R[..., 0, 1]), R[..., 1, 1] - R[..., 0, 0])  # φ - ψ
    upper = R[..., 2, 2] >= 0
    phi_col = np.arctan2(R[..., 1, 2], R[..., 0, 2])
    psi_row = np.arctan2(R[..., 2, 1], -R[..., 2, 0])
    phi = np.where(upper, phi_col, diff + psi_row)
    psi = np.where(upper, total - phi_col, psi_row)
    locked = st == 0.0
    phi = np.where(locked, 0.0, phi)
    psi = np.where(locked, np.where(upper, total, -diff), psi)
    return _wrap(phi), theta, _wrap(psi)


def _wrap(angle):
    """Angles into (-π, π]."""
    out = np.mod(angle + np.pi, 2 * np.pi) - np.pi
    return np.where(out <= -np.pi, out + 2 * np.pi, out)
