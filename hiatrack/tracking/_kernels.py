"""Compiled (numba) chart rotations of the lattice poses
(:func:`hiatrack.tracking.evaluate.step_locally`).

This module imports numba at its top: import it only through
:func:`hiatrack.compiled.load_kernels`, which returns None when numba cannot
be imported; the numpy path then runs.

:func:`chart_rotations` does the numpy path's operations state by state
(:func:`~hiatrack.geometry.rodrigues_to_matrix` and the product with the
joint's origin rotation), with numpy's fused multiply-adds in the 3×3
products (:mod:`hiatrack.body._kernels`) and its order of the sum of
squares in the norm, so it gives the same matrices where numpy does those
(tested against the numpy path). Their Euler angles stay with numpy
(:func:`~hiatrack.body.euler.matrix_to_euler_zyz`): numpy's ``arctan2``
(a SIMD one on this machine) and libm's differ in the last bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hiatrack.body._kernels import _fma


@numba.njit(cache=True)
def chart_rotations(offsets, cols, frames):
    """Rotations ``E_0 · exp([δ]×)`` of the chart joints of lattice offsets.

    Parameters
    ----------
    offsets : (M, P) float64, degrees
    cols : (J, 3) int64
        Stage columns of each chart joint's (elevation, abduction, twist);
        -1 for a twist the stage does not search.
    frames : (J, 3, 3) float64
        ``E_0`` of each joint (:func:`~hiatrack.tracking.evaluate.joint_frames`).

    Returns
    -------
    (J, M, 3, 3) float64
    """
    M = offsets.shape[0]
    out = np.empty((cols.shape[0], M, 3, 3))
    deg = math.pi / 180.0
    kx = np.zeros((3, 3))
    K2 = np.empty((3, 3))
    R = np.empty((3, 3))
    for n in range(M):
        for j in range(cols.shape[0]):
            c0, c1, c2 = cols[j, 0], cols[j, 1], cols[j, 2]
            # δ = (abduction, elevation, twist) about the joint's x, y, z
            r0 = offsets[n, c1] * deg
            r1 = offsets[n, c0] * deg
            r2 = offsets[n, c2] * deg if c2 >= 0 else 0.0 * deg
            theta = math.sqrt((r0 * r0 + r1 * r1) + r2 * r2)
            if theta < 1e-12:                     # I + [r]x
                R[0, 0], R[0, 1], R[0, 2] = 1.0 + 0.0, 0.0 - r2, 0.0 + r1
                R[1, 0], R[1, 1], R[1, 2] = 0.0 + r2, 1.0 + 0.0, 0.0 - r0
                R[2, 0], R[2, 1], R[2, 2] = 0.0 - r1, 0.0 + r0, 1.0 + 0.0
            else:
                k0, k1, k2 = r0 / theta, r1 / theta, r2 / theta
                kx[0, 1], kx[0, 2] = -k2, k1
                kx[1, 0], kx[1, 2] = k2, -k0
                kx[2, 0], kx[2, 1] = -k1, k0
                s = math.sin(theta)
                c = 1.0 - math.cos(theta)
                for a in range(3):
                    for b in range(3):
                        K2[a, b] = _fma(kx[a, 2], kx[2, b], _fma(kx[a, 1], kx[1, b],
                                                                 _fma(kx[a, 0], kx[0, b], 0.0)))
                for a in range(3):
                    for b in range(3):
                        R[a, b] = ((1.0 if a == b else 0.0) + s * kx[a, b]) + c * K2[a, b]
            E0 = frames[j]
            for a in range(3):
                for b in range(3):
                    out[j, n, a, b] = _fma(E0[a, 2], R[2, b], _fma(E0[a, 1], R[1, b],
                                                                  _fma(E0[a, 0], R[0, b], 0.0)))
    return out
