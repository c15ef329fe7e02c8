"""Compiled (numba) forward kinematics (eq. 3.1–3.4) of a batch of poses.

This module imports numba at its top: import it only through
:func:`hiatrack.compiled.load_kernels` (as
:meth:`hiatrack.body.model.BodyModel.forward_kinematics` does), which
returns None when numba cannot be imported; the numpy path then runs.

:func:`forward_kinematics` does the numpy path's operations pose by pose.
Numpy multiplies stacks of 3×3 matrices with fused multiply-adds from
zero, ``fma(a₂, b₂, fma(a₁, b₁, fma(a₀, b₀, 0)))`` per entry (so a zero
entry is never −0), and a stack of matrices by one vector as ``fma(a₂, v₂,
fma(a₀, v₀, fma(a₁, v₁, 0)))`` (measured: numpy 2.4 with its bundled
OpenBLAS on this machine); :func:`_fma` is LLVM's exact fused
multiply-add, so where numpy does that the results are the same to the bit
(``tests/body/test_kernels.py``). Where a numpy build sums in another order
the two differ by rounding only.

No ``fastmath``: LLVM neither reassociates nor fuses the other
operations.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core.extending import intrinsic


@intrinsic
def _fma(typingctx, x, y, z):
    """``x y + z`` rounded once (``llvm.fma.f64``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@numba.njit(cache=True, inline="always")
def _zyz(phi, theta, psi, R):
    """:func:`~hiatrack.body.euler.euler_zyz_to_matrix` of one triple into R."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    R[0, 0] = cf * ct * cp - sf * sp
    R[0, 1] = -cf * ct * sp - sf * cp
    R[0, 2] = cf * st
    R[1, 0] = sf * ct * cp + cf * sp
    R[1, 1] = -sf * ct * sp + cf * cp
    R[1, 2] = sf * st
    R[2, 0] = -st * cp
    R[2, 1] = st * sp
    R[2, 2] = ct


@numba.njit(cache=True, inline="always")
def _matmul(A, B, out):
    """``A @ B`` of 3×3 matrices as numpy's stacked matmul sums."""
    for i in range(3):
        for j in range(3):
            out[i, j] = _fma(A[i, 2], B[2, j], _fma(A[i, 1], B[1, j], _fma(A[i, 0], B[0, j], 0.0)))


@numba.njit(cache=True, inline="always")
def _matvec(A, v, out):
    """``A @ v`` of a 3×3 matrix and a 3-vector as numpy's stacked matmul
    by one vector sums."""
    for i in range(3):
        out[i] = _fma(A[i, 2], v[2], _fma(A[i, 0], v[0], _fma(A[i, 1], v[1], 0.0)))


@numba.njit(cache=True)
def forward_kinematics(poses, offsets, lengths, limbs):
    """Part rotations and centres and joint positions of poses.

    Parameters
    ----------
    poses : (N, 22) float64
        FORMATS.md pose vectors: mm and degrees.
    offsets : (5, 3) float64
        Torso-frame offsets of the skeleton: the neck, neck + head (the head
        centre), neck + neck_center, the left shoulder and the left hip.
    lengths : (4,) float64
        Upper and lower arm, upper and lower leg lengths.
    limbs : (4,) bool
        Limbs computed (0 left arm, 1 right arm, 2 left leg, 3 right leg);
        the others' parts and joints are NaN.

    Returns
    -------
    rotations : (N, 11, 3, 3), centers : (N, 11, 3), joints : (N, 15, 3)
    """
    N = poses.shape[0]
    rotations = np.empty((N, 11, 3, 3))
    centers = np.empty((N, 11, 3))
    joints = np.empty((N, 15, 3))
    deg = math.pi / 180.0
    R_t = np.empty((3, 3))
    E = np.empty((3, 3))
    L = np.empty((3, 3))
    H = np.zeros((3, 3))
    Ru = np.empty((3, 3))
    Rl = np.empty((3, 3))
    v = np.empty(3)
    base = np.empty(3)
    down = np.array([0.0, 0.0, -1.0])
    au = np.empty(3)
    al = np.empty(3)
    for n in range(N):
        p = poses[n]
        _zyz(p[4] * deg, p[3] * deg, p[5] * deg, R_t)
        for k in range(3):
            rotations[n, k] = R_t
        _matvec(R_t, offsets[0], v)                      # neck
        for i in range(3):
            joints[n, 1, i] = p[i] + v[i]
        _matvec(R_t, offsets[1], v)                      # head centre
        for i in range(3):
            centers[n, 0, i] = p[i] + v[i]
            joints[n, 2, i] = centers[n, 0, i]
        _matvec(R_t, offsets[2], v)                      # neck centre
        for i in range(3):
            centers[n, 1, i] = p[i] + v[i]
            centers[n, 2, i] = p[i]
            joints[n, 0, i] = p[i]
        for m in range(4):
            part, joint = 3 + 2 * m, 3 + 3 * m
            if not limbs[m]:
                rotations[n, part:part + 2] = np.nan
                centers[n, part:part + 2] = np.nan
                joints[n, joint:joint + 3] = np.nan
                continue
            i0 = 6 + 4 * m
            right = m % 2 == 1
            arm = m < 2
            l_upper, l_lower = lengths[2 * (m // 2)], lengths[2 * (m // 2) + 1]
            off = offsets[3] if arm else offsets[4]
            base[0], base[1], base[2] = off[0], (-off[1] if right else off[1]), off[2]
            _matvec(R_t, base, v)
            # limb_rotation: B E Bᵀ (B swaps x and y and turns z over), then
            # mirrored for the right side: a signed permutation of E.
            _zyz(p[i0 + 1] * deg, p[i0] * deg, p[i0 + 2] * deg, E)
            L[0, 0], L[0, 1], L[0, 2] = E[1, 1], E[1, 0], -E[1, 2]
            L[1, 0], L[1, 1], L[1, 2] = E[0, 1], E[0, 0], -E[0, 2]
            L[2, 0], L[2, 1], L[2, 2] = -E[2, 1], -E[2, 0], E[2, 2]
            if right:
                L[0, 1], L[1, 0], L[1, 2], L[2, 1] = -L[0, 1], -L[1, 0], -L[1, 2], -L[2, 1]
            _matmul(R_t, L, Ru)
            f = p[i0 + 3] * deg
            f = -f if arm else f                         # elbows forward, knees back
            c, s = math.cos(f), math.sin(f)
            H[0, 0], H[0, 2], H[1, 1], H[2, 0], H[2, 2] = c, s, 1.0, -s, c
            _matmul(Ru, H, Rl)
            _matvec(Ru, down, au)
            _matvec(Rl, down, al)
            rotations[n, part] = Ru
            rotations[n, part + 1] = Rl
            hu, hl = 0.5 * l_upper, 0.5 * l_lower
            for i in range(3):
                top = p[i] + v[i]
                middle = top + l_upper * au[i]
                joints[n, joint, i] = top
                joints[n, joint + 1, i] = middle
                joints[n, joint + 2, i] = middle + l_lower * al[i]
                centers[n, part, i] = top + hu * au[i]
                centers[n, part + 1, i] = middle + hl * al[i]
    return rotations, centers, joints
