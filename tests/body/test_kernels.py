"""The compiled forward kinematics (hiatrack/body/_kernels.py) against the
numpy path it replaces.

On this project's machine the two agree to the bit (numpy's stacked 3×3
products are fused multiply-adds in the order the kernel uses); a numpy
build that sums in another order differs by rounding, so the tests allow
that much.
"""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.body import default_model
from hiatrack.compiled import load_kernels

MODEL = default_model()

pytestmark = pytest.mark.skipif(load_kernels("hiatrack.body._kernels") is None,
                                reason="numba not available")


def _random_poses(rng, shape):
    poses = rng.uniform(-200.0, 200.0, shape + (22,))
    poses[..., :3] *= 10.0
    return poses


@pytest.mark.parametrize("shape", [(1,), (5,), (64,), (2, 3)])
def test_compiled_kinematics_equal_numpy(shape):
    poses = _random_poses(np.random.default_rng(len(shape) * 100 + shape[0]), shape)
    got = MODEL.forward_kinematics(poses)
    want = MODEL._forward_numpy(poses, None)
    for a, b in ((got.rotations, want.rotations), (got.centers, want.centers),
                 (got.joints, want.joints)):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


@pytest.mark.parametrize("limbs", [(0,), (1,), (2,), (3,), (0, 3)])
def test_compiled_kinematics_of_some_limbs(limbs):
    poses = _random_poses(np.random.default_rng(sum(limbs)), (7,))
    got = MODEL.forward_kinematics(poses, limbs=limbs)
    want = MODEL._forward_numpy(poses, set(limbs))
    for a, b in ((got.rotations, want.rotations), (got.centers, want.centers),
                 (got.joints, want.joints)):
        assert np.array_equal(np.isnan(a), np.isnan(b))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    # The limbs left out are NaN, the torso and head never.
    assert np.isnan(got.joints).any() == (len(limbs) < 4)
    assert np.isfinite(got.joints[:, :3]).all()


def test_compiled_kinematics_of_a_rotation_are_orthonormal():
    poses = _random_poses(np.random.default_rng(3), (50,))
    R = MODEL.forward_kinematics(poses).rotations
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
