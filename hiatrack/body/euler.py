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
    phi, theta, psi = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64)
                                            for a in (phi, theta, psi)))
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


def matrix_to_euler_zyz(R: np.ndarray, *, eps: float = 1e-9):
    """Z-Y-Z Euler angles of rotation matrices (inverse of
    :func:`euler_zyz_to_matrix`).

    Parameters
    ----------
    R : (*, 3, 3) float
        Rotation matrices.
    eps : float
        Below this ``sin θ`` the rotation is treated as gimbal-locked.

    Returns
    -------
    phi, theta, psi : (*,) float64, radians
        ``theta`` in [0, π], ``phi`` and ``psi`` in (-π, π]. At the gimbal
        lock (``θ`` = 0 or π) only ``φ ± ψ`` is defined: ``phi`` is returned
        as 0 and the whole rotation about z goes into ``psi``.
    """
    R = np.asarray(R, dtype=np.float64)
    theta = np.arccos(np.clip(R[..., 2, 2], -1.0, 1.0))
    st = np.hypot(R[..., 0, 2], R[..., 1, 2])
    locked = st < eps
    phi = np.where(locked, 0.0, np.arctan2(R[..., 1, 2], R[..., 0, 2]))
    psi_free = np.arctan2(R[..., 2, 1], -R[..., 2, 0])
    # Locked at θ = 0: R = Rz(φ + ψ); at θ = π: R = Rz(φ) diag(-1, 1, -1) Rz(ψ),
    # whose top-left block is [[-cos(ψ-φ)... ]]; with φ = 0: R00 = -cos ψ, R01 = sin ψ.
    psi_lock0 = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    psi_lockpi = np.arctan2(R[..., 0, 1], -R[..., 0, 0])
    psi_lock = np.where(R[..., 2, 2] > 0, psi_lock0, psi_lockpi)
    psi = np.where(locked, psi_lock, psi_free)
    return phi, theta, psi
