"""Tests of hiatrack.geometry: rotations and rigid transforms.

References: cv2.Rodrigues for the Rodrigues map both ways, closed forms
(rotations about a coordinate axis, the half-angle quaternion) for the rest.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiatrack.geometry import (
    compose,
    invert,
    matrix_to_quaternion,
    matrix_to_rodrigues,
    quaternion_to_matrix,
    rodrigues_to_matrix,
    rotation_angle_deg,
)


# -- helpers ----------------------------------------------------------------
def random_axes(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def random_rvecs(rng, n, low=0.0, high=np.pi):
    return random_axes(rng, n) * rng.uniform(low, high, size=(n, 1))


def cv_matrix(rvec):
    return cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))[0]


def rot_x(deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def assert_rotation(R, atol=1e-12):
    R = np.asarray(R)
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), eye, atol=atol)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=atol)


#: angles (radians) close to the two singular ends of the Rodrigues map
NEAR_ZERO = [0.0, 1e-300, 1e-15, 1e-13, 1e-12, 2e-12, 1e-9, 1e-6, 1e-3]
NEAR_PI = [np.pi - 1e-3, np.pi - 1e-6, np.pi - 1e-9, np.pi - 1e-12, np.pi]


# -- rodrigues_to_matrix ------------------------------------------------------
def test_rodrigues_to_matrix_matches_opencv_random():
    rng = np.random.default_rng(1)
    rvecs = random_rvecs(rng, 300)
    R = rodrigues_to_matrix(rvecs)
    assert R.shape == (300, 3, 3)
    assert R.dtype == np.float64
    for r, Ri in zip(rvecs, R):
        np.testing.assert_allclose(Ri, cv_matrix(r), rtol=0, atol=1e-14)


@pytest.mark.parametrize("angle", NEAR_ZERO + NEAR_PI)
def test_rodrigues_to_matrix_matches_opencv_at_singular_ends(angle):
    rng = np.random.default_rng(2)
    for axis in random_axes(rng, 20):
        r = axis * angle
        R = rodrigues_to_matrix(r)
        np.testing.assert_allclose(R, cv_matrix(r), rtol=0, atol=1e-15)
        assert_rotation(R)


def test_rodrigues_to_matrix_known_answers():
    np.testing.assert_array_equal(rodrigues_to_matrix(np.zeros(3)), np.eye(3))
    np.testing.assert_allclose(rodrigues_to_matrix([0, 0, np.pi / 2]),
                               [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(rodrigues_to_matrix([np.radians(30), 0, 0]), rot_x(30),
                               atol=1e-15)
    # a half turn about x flips y and z
    np.testing.assert_allclose(rodrigues_to_matrix([np.pi, 0, 0]), np.diag([1.0, -1, -1]),
                               atol=1e-15)
    # rotating the axis itself leaves it unchanged
    r = np.array([0.3, -0.4, 1.2])
    np.testing.assert_allclose(rodrigues_to_matrix(r) @ r, r, atol=1e-15)


def test_rodrigues_to_matrix_vectorized_shapes():
    rng = np.random.default_rng(3)
    rvecs = random_rvecs(rng, 24).reshape(2, 3, 4, 3)
    R = rodrigues_to_matrix(rvecs)
    assert R.shape == (2, 3, 4, 3, 3)
    for idx in np.ndindex(2, 3, 4):
        np.testing.assert_allclose(R[idx], cv_matrix(rvecs[idx]), atol=1e-14)
    # a mix of zero and non-zero vectors in one call
    mixed = np.array([[0.0, 0, 0], [0.1, 0.2, 0.3], [1e-14, 0, 0]])
    Rm = rodrigues_to_matrix(mixed)
    for r, Ri in zip(mixed, Rm):
        np.testing.assert_allclose(Ri, cv_matrix(r), atol=1e-15)
        np.testing.assert_array_equal(Ri, rodrigues_to_matrix(r))   # one vector alone: the same


# -- matrix_to_rodrigues ------------------------------------------------------
def test_matrix_to_rodrigues_matches_opencv_random():
    rng = np.random.default_rng(4)
    # stay away from pi, where r and -r are the same rotation
    rvecs = random_rvecs(rng, 300, 0.0, np.pi - 1e-2)
    R = np.stack([cv_matrix(r) for r in rvecs])
    ours = matrix_to_rodrigues(R)
    assert ours.shape == (300, 3)
    for Ri, oi in zip(R, ours):
        np.testing.assert_allclose(oi, cv2.Rodrigues(Ri)[0].ravel(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours, rvecs, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
        lambda v: np.linalg.norm(v) > 1e-3),
    st.floats(0.0, np.pi - 1e-6),
)
def test_rodrigues_round_trip_hypothesis(axis, angle):
    r = np.asarray(axis) / np.linalg.norm(axis) * angle
    back = matrix_to_rodrigues(rodrigues_to_matrix(r))
    # the inverse is well conditioned here except within 1e-6 of pi (axis / sin)
    np.testing.assert_allclose(back, r, rtol=0, atol=1e-9)
    np.testing.assert_allclose(rodrigues_to_matrix(back), rodrigues_to_matrix(r), atol=1e-14)


@pytest.mark.parametrize("angle", NEAR_ZERO)
def test_matrix_to_rodrigues_near_zero_keeps_relative_precision(angle):
    rng = np.random.default_rng(5)
    for axis in random_axes(rng, 20):
        r = axis * angle
        back = matrix_to_rodrigues(rodrigues_to_matrix(r))
        # the tiny vector comes back with its own relative precision, not
        # rounded to zero (what a 1 - cos formula would give)
        np.testing.assert_allclose(back, r, rtol=1e-6, atol=1e-300)
        np.testing.assert_allclose(np.linalg.norm(back), angle, rtol=1e-6, atol=1e-300)


@pytest.mark.parametrize("angle", NEAR_PI)
def test_matrix_to_rodrigues_near_pi(angle):
    rng = np.random.default_rng(6)
    for axis in random_axes(rng, 20):
        R = cv_matrix(axis * angle)
        back = matrix_to_rodrigues(R)
        assert np.linalg.norm(back) <= np.pi + 1e-12
        np.testing.assert_allclose(np.linalg.norm(back), angle, atol=1e-7)
        # the same rotation (at pi, +axis and -axis both are)
        np.testing.assert_allclose(rodrigues_to_matrix(back), R, atol=1e-12)
        # and the same axis up to sign
        unit = back / np.linalg.norm(back)
        assert abs(abs(unit @ axis) - 1.0) < 1e-6


def test_matrix_to_rodrigues_exact_half_turns():
    for axis in np.eye(3):
        R = cv_matrix(axis * np.pi)
        back = matrix_to_rodrigues(R)
        np.testing.assert_allclose(np.abs(back), axis * np.pi, atol=1e-12)


def test_matrix_to_rodrigues_of_identity_is_zero():
    np.testing.assert_allclose(matrix_to_rodrigues(np.eye(3)), np.zeros(3), atol=0)
    R = np.broadcast_to(np.eye(3), (4, 2, 3, 3))
    assert matrix_to_rodrigues(R).shape == (4, 2, 3)


# -- quaternions --------------------------------------------------------------
def test_quaternion_matches_half_angle_formula():
    rng = np.random.default_rng(7)
    axes = random_axes(rng, 100)
    angles = rng.uniform(0, np.pi, 100)
    q = np.concatenate([np.cos(angles / 2)[:, None], np.sin(angles / 2)[:, None] * axes], 1)
    R = rodrigues_to_matrix(axes * angles[:, None])
    np.testing.assert_allclose(quaternion_to_matrix(q), R, atol=1e-14)
    np.testing.assert_allclose(matrix_to_quaternion(R), q, atol=1e-14)


def test_quaternion_round_trip_and_sign():
    rng = np.random.default_rng(8)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = quaternion_to_matrix(q)
    assert_rotation(R)
    back = matrix_to_quaternion(R)
    assert back.shape == (500, 4)
    assert np.all(back[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(back, axis=1), 1.0, atol=1e-15)
    # q and -q are one rotation; the result picks w >= 0
    np.testing.assert_allclose(back, q * np.sign(q[:, :1]), atol=1e-13)
    np.testing.assert_allclose(quaternion_to_matrix(back), R, atol=1e-14)


def test_quaternion_to_matrix_normalizes_input():
    q = np.array([0.9, 0.1, -0.3, 0.2])
    np.testing.assert_allclose(quaternion_to_matrix(5.0 * q), quaternion_to_matrix(q),
                               atol=1e-15)


@pytest.mark.parametrize("angle", NEAR_PI + [np.pi / 2, 1e-9])
def test_matrix_to_quaternion_every_branch(angle):
    # the four Shepperd branches: trace largest, or one of the three diagonals
    for axis in [*np.eye(3), np.array([1.0, 1.0, 1.0]) / np.sqrt(3)]:
        R = cv_matrix(axis * angle)
        q = matrix_to_quaternion(R)
        np.testing.assert_allclose(quaternion_to_matrix(q), R, atol=1e-14)


# -- rotation_angle_deg -------------------------------------------------------
def test_rotation_angle_deg_known_answers():
    assert rotation_angle_deg(np.eye(3), rot_z(37.0)) == pytest.approx(37.0, abs=1e-12)
    assert rotation_angle_deg(rot_x(10.0), rot_x(50.0)) == pytest.approx(40.0, abs=1e-12)
    assert rotation_angle_deg(rot_x(50.0), rot_x(10.0)) == pytest.approx(40.0, abs=1e-12)
    assert rotation_angle_deg(np.eye(3), rot_x(180.0)) == pytest.approx(180.0, abs=1e-9)
    assert rotation_angle_deg(rot_z(-170.0), rot_z(170.0)) == pytest.approx(20.0, abs=1e-12)
    assert rotation_angle_deg(rot_x(33.0), rot_x(33.0)) == pytest.approx(0.0, abs=1e-12)


def test_rotation_angle_deg_relative_perturbation_vectorized():
    rng = np.random.default_rng(9)
    n = 50
    R_a = rodrigues_to_matrix(random_rvecs(rng, n))
    angles = rng.uniform(0, 179.0, n)
    delta = rodrigues_to_matrix(random_axes(rng, n) * np.radians(angles)[:, None])
    # the angle is the same whichever side the perturbation acts on
    out_right = rotation_angle_deg(R_a, R_a @ delta)
    out_left = rotation_angle_deg(R_a, delta @ R_a)
    assert out_right.shape == (n,)
    np.testing.assert_allclose(out_right, angles, atol=1e-9)
    np.testing.assert_allclose(out_left, angles, atol=1e-9)


# -- compose / invert ---------------------------------------------------------
def random_transforms(rng, shape):
    n = int(np.prod(shape))
    R = rodrigues_to_matrix(random_rvecs(rng, n)).reshape(*shape, 3, 3)
    t = rng.normal(scale=1000.0, size=(*shape, 3))
    return R, t


def apply(R, t, x):
    return np.einsum("...ij,...j->...i", R, x) + t


def test_compose_with_inverse_is_identity():
    rng = np.random.default_rng(12)
    R, t = random_transforms(rng, (20,))
    Ri, ti = invert(R, t)
    R_id, t_id = compose(Ri, ti, R, t)
    np.testing.assert_allclose(R_id, np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-14)
    np.testing.assert_allclose(t_id, 0.0, atol=1e-11)
    R_id, t_id = compose(R, t, Ri, ti)
    np.testing.assert_allclose(R_id, np.broadcast_to(np.eye(3), (20, 3, 3)), atol=1e-14)
    np.testing.assert_allclose(t_id, 0.0, atol=1e-11)


def test_invert_known_answer_and_involution():
    R = rot_z(90.0)
    t = np.array([1.0, 2.0, 3.0])
    Ri, ti = invert(R, t)
    np.testing.assert_allclose(Ri, R.T)
    # x_a = R^T (x_b - t): the origin of b is at -R^T t in a
    np.testing.assert_allclose(ti, [-2.0, 1.0, -3.0], atol=1e-15)
    R2, t2 = invert(Ri, ti)
    np.testing.assert_allclose(R2, R, atol=0)
    np.testing.assert_allclose(t2, t, atol=1e-15)


def test_compose_equals_applying_in_turn():
    rng = np.random.default_rng(13)
    R_ab, t_ab = random_transforms(rng, (7,))
    R_bc, t_bc = random_transforms(rng, (7,))
    x_a = rng.normal(scale=500.0, size=(7, 3))
    R_ac, t_ac = compose(R_bc, t_bc, R_ab, t_ab)
    np.testing.assert_allclose(apply(R_ac, t_ac, x_a), apply(R_bc, t_bc, apply(R_ab, t_ab, x_a)),
                               atol=1e-9)
    # order matters: the other composition is a different transform
    R_wrong, t_wrong = compose(R_ab, t_ab, R_bc, t_bc)
    assert not np.allclose(apply(R_wrong, t_wrong, x_a), apply(R_ac, t_ac, x_a))


def test_invert_maps_points_back():
    rng = np.random.default_rng(14)
    R, t = random_transforms(rng, (9,))
    x = rng.normal(scale=500.0, size=(9, 3))
    Ri, ti = invert(R, t)
    np.testing.assert_allclose(apply(Ri, ti, apply(R, t, x)), x, atol=1e-9)


def test_compose_and_invert_vectorized_shapes():
    rng = np.random.default_rng(15)
    R1, t1 = random_transforms(rng, (2, 3))
    R2, t2 = random_transforms(rng, (2, 3))
    R, t = compose(R2, t2, R1, t1)
    assert R.shape == (2, 3, 3, 3) and t.shape == (2, 3, 3)
    Ri, ti = invert(R1, t1)
    assert Ri.shape == (2, 3, 3, 3) and ti.shape == (2, 3, 3)
    for idx in np.ndindex(2, 3):
        np.testing.assert_allclose(R[idx], R2[idx] @ R1[idx], atol=1e-14)
        np.testing.assert_allclose(t[idx], R2[idx] @ t1[idx] + t2[idx], atol=1e-10)
        np.testing.assert_allclose(Ri[idx], R1[idx].T, atol=0)
        np.testing.assert_allclose(ti[idx], -R1[idx].T @ t1[idx], atol=1e-10)
    # one transform broadcast against many
    Rb, tb = compose(R2[0, 0], t2[0, 0], R1, t1)
    assert Rb.shape == (2, 3, 3, 3) and tb.shape == (2, 3, 3)
    np.testing.assert_allclose(tb[1, 2], R2[0, 0] @ t1[1, 2] + t2[0, 0], atol=1e-10)


def test_compose_with_lists_gives_float_arrays():
    R, t = compose(np.eye(3).tolist(), [1, 2, 3], np.eye(3).tolist(), [4, 5, 6])
    assert R.dtype == np.float64 and t.dtype == np.float64
    np.testing.assert_array_equal(t, [5.0, 7.0, 9.0])
