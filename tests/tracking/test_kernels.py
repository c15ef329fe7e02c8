"""The compiled chart rotations of the lattice poses
(hiatrack/tracking/_kernels.py) against the numpy path they replace.

On this project's machine the two agree to the bit; a numpy build that sums
its 3×3 products in another order differs by rounding, so the tests allow
that much (and allow a half turn where a zero's sign sends ``arctan2`` to
±180°, the same angle).
"""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.compiled import load_kernels
from hiatrack.tracking.config import DEFAULT_STAGES
from hiatrack.tracking.evaluate import (
    EULER_TRIPLES,
    _step_locally_numpy,
    joint_frames,
    local_chart_joints,
    step_locally,
)

pytestmark = pytest.mark.skipif(load_kernels("hiatrack.tracking._kernels") is None,
                                reason="numba not available")


def _same_angles(a, b):
    d = np.abs(a - b)
    return np.all((d < 1e-9) | (np.abs(d - 360.0) < 1e-9))


@pytest.mark.parametrize("stage", DEFAULT_STAGES, ids=lambda s: s.name)
def test_compiled_lattice_poses_equal_numpy(stage):
    rng = np.random.default_rng(len(stage.indices))
    joints = local_chart_joints(stage.parameters)
    assert joints                              # every default stage turns a joint
    elevations = [e for e, _, _ in EULER_TRIPLES]
    for rep in range(60):
        origin = rng.uniform(-180.0, 180.0, 22)
        origin[elevations] = 0.0 if rep % 4 == 0 else rng.uniform(0.0, 180.0, 5)
        n = int(rng.integers(1, 12))
        offsets = rng.integers(-3, 4, (n, len(stage.indices))) * 5.0
        if rep % 3 == 0:                       # one step each, as best-first's children
            offsets[:] = 0.0
            offsets[np.arange(n), rng.integers(0, len(stage.indices), n)] = \
                rng.choice([-5.0, 5.0, -2.5, 2.5], n)
        frames = joint_frames(origin, joints)
        got = step_locally(origin, offsets, joints, frames=frames)
        want = _step_locally_numpy(origin, offsets, joints, frames)
        assert got.shape == want.shape == (n, 22)
        assert _same_angles(got, want)


def test_compiled_lattice_poses_without_frames_and_zero_offsets():
    stage = DEFAULT_STAGES[1]
    joints = local_chart_joints(stage.parameters)
    origin = np.random.default_rng(1).uniform(0.0, 90.0, 22)
    got = step_locally(origin, np.zeros((3, len(stage.indices))), joints)
    # No step: each chart joint's own angles back (elevation > 0, no lock).
    np.testing.assert_allclose(got, np.repeat(origin[None], 3, axis=0), atol=1e-9)
