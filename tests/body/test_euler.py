"""Tests of hiatrack.body.euler: the Z-Y-Z Euler angles of eq. 3.3.

References: the product ``Rz(φ) @ Ry(θ) @ Rz(ψ)`` of elementary rotations
written out here, and scipy's ``Rotation`` (intrinsic ``"ZYZ"`` with the
angles in the order (φ, θ, ψ), or extrinsic ``"zyz"`` with them reversed).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from hiatrack.body.euler import euler_zyz_to_matrix, matrix_to_euler_zyz


# -- helpers ----------------------------------------------------------------
def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def reference(phi, theta, psi):
    """Eq. 3.3 from elementary rotations."""
    return rot_z(phi) @ rot_y(theta) @ rot_z(psi)


def assert_rotation(R, atol=1e-12):
    R = np.asarray(R)
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), eye, atol=atol)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=atol)


def wrap(a):
    """Angles to (-π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=np.float64), 2 * np.pi)


def angle_diff(a, b):
    return np.abs(wrap(np.asarray(a) - np.asarray(b)))


angle = st.floats(-np.pi, np.pi, allow_nan=False)
any_angle = st.floats(-20.0, 20.0, allow_nan=False)
quaternion = st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=4, max_size=4)

#: θ close to the two gimbal locks of Z-Y-Z (radians)
NEAR_ZERO = [0.0, 1e-300, 1e-15, 1e-12, 1e-10, 1e-9, 2e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-3]
NEAR_PI = [np.pi - d for d in (1e-3, 1e-5, 1e-6, 1e-7, 1e-8, 2e-9, 1e-9, 1e-10, 1e-12)] + [np.pi]
NEAR_LOCK = NEAR_ZERO + NEAR_PI


def noisy_near_lock(theta, n, seed):
    """Rotations at ``theta`` with random φ, ψ, as products of elementary
    rotations (so that they carry ordinary rounding, unlike the closed form)."""
    rng = np.random.default_rng(seed)
    phi = rng.uniform(-np.pi, np.pi, n)
    psi = rng.uniform(-np.pi, np.pi, n)
    return np.array([reference(f, theta, p) for f, p in zip(phi, psi)])


# -- euler_zyz_to_matrix -------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(any_angle, any_angle, any_angle)
def test_matrix_is_rotation_and_equals_elementary_product(phi, theta, psi):
    R = euler_zyz_to_matrix(phi, theta, psi)
    assert R.shape == (3, 3)
    assert R.dtype == np.float64
    assert_rotation(R)
    np.testing.assert_allclose(R, reference(phi, theta, psi), rtol=0, atol=1e-14)


@settings(max_examples=100, deadline=None)
@given(any_angle, any_angle, any_angle)
def test_matrix_agrees_with_scipy_intrinsic_zyz(phi, theta, psi):
    R = euler_zyz_to_matrix(phi, theta, psi)
    # intrinsic Z-Y'-Z'' with the angles in eq. 3.3's order ...
    np.testing.assert_allclose(R, Rotation.from_euler("ZYZ", [phi, theta, psi]).as_matrix(),
                               rtol=0, atol=1e-14)
    # ... is the extrinsic (fixed-axes) z-y-z with the angles reversed
    np.testing.assert_allclose(R, Rotation.from_euler("zyz", [psi, theta, phi]).as_matrix(),
                               rtol=0, atol=1e-14)


def test_scipy_extrinsic_in_eq_order_is_the_other_convention():
    # guards the statement above: the two scipy conventions differ, and ours
    # is not the extrinsic one taken in (φ, θ, ψ) order
    phi, theta, psi = 0.3, 0.7, -1.1
    R = euler_zyz_to_matrix(phi, theta, psi)
    other = Rotation.from_euler("zyz", [phi, theta, psi]).as_matrix()
    assert np.abs(R - other).max() > 0.1


def test_matrix_elementary_cases():
    a = 0.4
    np.testing.assert_allclose(euler_zyz_to_matrix(a, 0.0, 0.0), rot_z(a), atol=1e-15)
    np.testing.assert_allclose(euler_zyz_to_matrix(0.0, 0.0, a), rot_z(a), atol=1e-15)
    np.testing.assert_allclose(euler_zyz_to_matrix(0.0, a, 0.0), rot_y(a), atol=1e-15)
    np.testing.assert_array_equal(euler_zyz_to_matrix(0.0, 0.0, 0.0), np.eye(3))
    # θ = 90°: z goes to x, rotated by φ about z
    R = euler_zyz_to_matrix(np.pi / 2, np.pi / 2, 0.0)
    np.testing.assert_allclose(R @ [0, 0, 1], [0, 1, 0], atol=1e-15)


def test_matrix_broadcasts():
    rng = np.random.default_rng(3)
    phi = rng.uniform(-4, 4, (4, 1))
    theta = rng.uniform(-4, 4, (5,))
    psi = 0.25
    R = euler_zyz_to_matrix(phi, theta, psi)
    assert R.shape == (4, 5, 3, 3)
    for i in range(4):
        for j in range(5):
            np.testing.assert_allclose(R[i, j], reference(phi[i, 0], theta[j], psi), atol=1e-14)
    assert_rotation(R)


# -- matrix_to_euler_zyz -------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(angle, st.floats(1e-6, np.pi - 1e-6), angle)
def test_angles_matrix_angles_round_trip(phi, theta, psi):
    got = matrix_to_euler_zyz(euler_zyz_to_matrix(phi, theta, psi))
    # away from the ends the angles are unique (θ in (0, π), φ, ψ mod 2π);
    # the tolerance allows for the conditioning ~ eps / sin θ of φ and ψ
    tol = 1e-12 / np.sin(theta)
    assert angle_diff(got[0], phi) < tol
    assert abs(got[1] - theta) < tol
    assert angle_diff(got[2], psi) < tol


@settings(max_examples=100, deadline=None)
@given(quaternion)
def test_matrix_angles_matrix_round_trip_random_rotations(q):
    q = np.asarray(q)
    assume(np.linalg.norm(q) > 1e-3)
    R = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
    phi, theta, psi = matrix_to_euler_zyz(R)
    assert 0.0 <= theta <= np.pi
    # documented as (-π, π]
    assert -np.pi <= phi <= np.pi
    assert -np.pi <= psi <= np.pi
    np.testing.assert_allclose(euler_zyz_to_matrix(phi, theta, psi), R, rtol=0, atol=1e-7)
    if np.sin(theta) > 1e-3:
        np.testing.assert_allclose(euler_zyz_to_matrix(phi, theta, psi), R, rtol=0, atol=1e-12)


def test_matrix_angles_matrix_round_trip_vectorized():
    rng = np.random.default_rng(5)
    R = Rotation.random(1000, random_state=rng).as_matrix().reshape(10, 100, 3, 3)
    phi, theta, psi = matrix_to_euler_zyz(R)
    assert phi.shape == theta.shape == psi.shape == (10, 100)
    np.testing.assert_allclose(euler_zyz_to_matrix(phi, theta, psi), R, rtol=0, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(quaternion)
def test_angles_agree_with_scipy_as_euler(q):
    q = np.asarray(q)
    assume(np.linalg.norm(q) > 1e-3)
    rot = Rotation.from_quat(q / np.linalg.norm(q))
    R = rot.as_matrix()
    assume(np.hypot(R[0, 2], R[1, 2]) > 1e-3)  # scipy warns at the gimbal lock
    expected = rot.as_euler("ZYZ")
    got = matrix_to_euler_zyz(R)
    assert angle_diff(got[0], expected[0]) < 1e-9
    assert abs(got[1] - expected[1]) < 1e-9
    assert angle_diff(got[2], expected[2]) < 1e-9


@pytest.mark.parametrize("theta", NEAR_LOCK)
def test_matrix_round_trip_near_gimbal_lock(theta):
    R = noisy_near_lock(theta, 200, seed=11)
    phi, th, psi = matrix_to_euler_zyz(R)
    assert np.all((th >= 0) & (th <= np.pi))
    np.testing.assert_allclose(euler_zyz_to_matrix(phi, th, psi), R, rtol=0, atol=1e-7)


def test_matrix_round_trip_near_gimbal_lock_is_precise():
    worst = 0.0
    for theta in NEAR_LOCK:
        R = noisy_near_lock(theta, 200, seed=12)
        back = euler_zyz_to_matrix(*matrix_to_euler_zyz(R))
        worst = max(worst, float(np.abs(back - R).max()))
        # also from the closed form, which has no rounding in its small elements
        R = euler_zyz_to_matrix(np.linspace(-3, 3, 50), theta, np.linspace(2, -3, 50))
        back = euler_zyz_to_matrix(*matrix_to_euler_zyz(R))
        worst = max(worst, float(np.abs(back - R).max()))
    assert worst < 1e-12


@pytest.mark.parametrize("alpha", [0.0, 0.5, -2.0, np.pi, 3.0])
def test_exact_gimbal_lock_puts_the_rotation_in_psi(alpha):
    # θ = 0: R = Rz(φ + ψ); returned as φ = 0, ψ = φ + ψ
    R = euler_zyz_to_matrix(1.0, 0.0, alpha - 1.0)
    phi, theta, psi = matrix_to_euler_zyz(R)
    assert phi == 0.0
    assert theta == 0.0
    assert angle_diff(psi, alpha) < 1e-12
    np.testing.assert_allclose(euler_zyz_to_matrix(phi, theta, psi), R, atol=1e-14)
    np.testing.assert_allclose(matrix_to_euler_zyz(rot_z(alpha))[2], wrap(alpha), atol=1e-14)
    # θ = π: R = Rz(φ) Ry(π) Rz(ψ) = Ry(π) Rz(ψ - φ); returned as φ = 0, ψ = ψ - φ
    R = np.diag([-1.0, 1.0, -1.0]) @ rot_z(alpha)  # exactly locked: R02 = R12 = 0
    phi, theta, psi = matrix_to_euler_zyz(R)
    assert phi == 0.0
    assert theta == np.pi
    assert angle_diff(psi, alpha) < 1e-12
    np.testing.assert_allclose(euler_zyz_to_matrix(phi, theta, psi), R, atol=1e-14)
    # np.pi is not quite π (sin(np.pi) = 1.2e-16): whatever the split of φ and ψ,
    # the rotation comes back
    R = euler_zyz_to_matrix(1.0, np.pi, alpha + 1.0)
    phi, theta, psi = matrix_to_euler_zyz(R)
    assert theta == pytest.approx(np.pi, abs=1e-15)
    np.testing.assert_allclose(euler_zyz_to_matrix(phi, theta, psi), R, atol=1e-14)


def test_angles_are_in_the_documented_half_open_range():
    cases = [Rotation.from_quat([1.0, 0.0, 0.0, 0.0]).as_matrix()]  # half turn about x
    R = rot_y(-0.5)
    R[1, 2] = -0.0  # the same rotation; φ = ±π
    cases.append(R)
    for R in cases:
        phi, theta, psi = matrix_to_euler_zyz(R)
        np.testing.assert_allclose(euler_zyz_to_matrix(phi, theta, psi), R, atol=1e-15)
        assert -np.pi < phi <= np.pi
        assert -np.pi < psi <= np.pi


def test_identity_and_half_turns():
    assert [float(a) for a in matrix_to_euler_zyz(np.eye(3))] == [0.0, 0.0, 0.0]
    phi, theta, psi = matrix_to_euler_zyz(np.diag([-1.0, 1.0, -1.0]))  # Ry(π)
    assert (phi, theta) == (0.0, np.pi)
    assert angle_diff(psi, 0.0) < 1e-15
    phi, theta, psi = matrix_to_euler_zyz(np.diag([-1.0, -1.0, 1.0]))  # Rz(π)
    assert (phi, theta) == (0.0, 0.0)
    assert angle_diff(psi, np.pi) < 1e-15
