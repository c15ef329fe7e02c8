"""The bundle adjustment reference: exact data from a perturbed start gives
back the truth; the gauge (first pose, fixed depth) is held."""

from __future__ import annotations

import numpy as np

from hiatrack.geometry import rodrigues_to_matrix, rotation_angle_deg
from hiatrack.sfm.bundle import bundle_adjust
from hiatrack.synth.head import HeadSequenceSpec, synthesize_head_sequence


def test_recovers_truth_from_perturbed_start():
    spec = HeadSequenceSpec(frames=12, yaw_start_deg=0.0, yaw_end_deg=40.0, focal_px=1700.0)
    seq = synthesize_head_sequence(spec, np.random.default_rng(0), outlines=False)
    R = seq.rotation @ seq.rotation[0].T
    t = seq.translation - np.einsum("tij,j->ti", R, seq.translation[0])
    P = seq.points_head @ seq.rotation[0].T + seq.translation[0]
    rng = np.random.default_rng(1)
    R0 = rodrigues_to_matrix(rng.normal(0, 0.02, (len(R), 3))) @ R
    t0 = t + rng.normal(0, 5, t.shape)
    P0 = P + rng.normal(0, 5, P.shape)
    P0[0, 2] = P[0, 2]
    ba = bundle_adjust(seq.uv, spec.focal_px, spec.principal_point, 0, R0, t0, P0)
    seen = seq.visible.sum(axis=0) >= 3
    assert ba.success and ba.rms_px < 1e-6
    np.testing.assert_allclose(ba.points[seen], P[seen], atol=1e-3)
    assert rotation_angle_deg(R, ba.rotation).max() < 1e-4
    assert ba.points[0, 2] == P[0, 2]
    np.testing.assert_array_equal(ba.rotation[0], np.eye(3))
