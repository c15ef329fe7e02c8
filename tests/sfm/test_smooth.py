"""The batch smoother of a head EKF track: its motion prior against brute
force, agreement with the bundle adjustment when the prior is loose, the
gauge, ground truth on noise-free and noisy synthetic sequences, and bad
input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.geometry import matrix_to_quaternion, rodrigues_to_matrix, rotation_angle_deg
from hiatrack.sfm.bundle import bundle_adjust
from hiatrack.sfm.ekf import EkfConfig, run_filter
from hiatrack.sfm.smooth import SmoothConfig, motion_prior_residuals, smooth_track
from hiatrack.synth.head import HeadSequenceSpec, synthesize_head_sequence


def test_motion_prior_against_brute_force():
    rng = np.random.default_rng(3)
    rv = rng.normal(0, 0.4, (7, 3))
    c = rng.normal(0, 50, (7, 3))
    got = motion_prior_residuals(rv, c, 0.5, 2.0)
    R = [cv2.Rodrigues(v)[0] for v in rv]
    step = [np.degrees(cv2.Rodrigues(R[k + 1] @ R[k].T)[0].ravel()) for k in range(6)]
    want_rot = [(step[k + 1] - step[k]) / 0.5 for k in range(5)]
    want_c = [(c[k + 2] - 2 * c[k + 1] + c[k]) / 2.0 for k in range(5)]
    np.testing.assert_allclose(got[0], want_rot, atol=1e-9)
    np.testing.assert_allclose(got[1], want_c, atol=1e-12)


def test_motion_prior_is_zero_for_constant_velocity():
    rng = np.random.default_rng(4)
    R0 = rodrigues_to_matrix(rng.normal(0, 1, 3))
    step = rodrigues_to_matrix(np.radians([1.5, -2.0, 0.7]))
    R = [R0]
    for _ in range(9):
        R.append(step @ R[-1])
    rv = np.array([cv2.Rodrigues(r)[0].ravel() for r in R])
    c = np.array([10.0, -5.0, 1300.0]) + np.arange(10)[:, None] * np.array([0.5, 0.2, -1.0])
    np.testing.assert_allclose(motion_prior_residuals(rv, c, 0.3, 0.5), 0.0, atol=1e-9)


def _sequence(noise, frames=12, seed=0, yaw=(0.0, 40.0)):
    spec = HeadSequenceSpec(frames=frames, yaw_start_deg=yaw[0], yaw_end_deg=yaw[1],
                            focal_px=1700.0, noise_px=noise)
    return synthesize_head_sequence(spec, np.random.default_rng(seed), outlines=False)


def _truth_track(seq, start=0):
    """True rotations head -> camera relative to frame ``start``, with the
    head frame's origin at ``centre`` (first-frame camera coordinates)."""
    R = seq.rotation[start:] @ seq.rotation[start].T
    centre = seq.translation[start]
    c = seq.translation[start:]  # the head centre's path: x_cam = R (x - centre) + c
    P = seq.points_head @ seq.rotation[start].T  # head frame (origin at the centre)
    return R, c, P, centre


def test_loose_prior_agrees_with_bundle_adjustment():
    seq = _sequence(1.0, seed=2)
    seen = seq.visible.sum(axis=0) >= 3
    uv = seq.uv[:, seen]
    pp = seq.spec.principal_point
    R, c, P, centre = _truth_track(seq)
    P = P[seen]
    rng = np.random.default_rng(5)
    R0 = rodrigues_to_matrix(rng.normal(0, 0.01, (len(R), 3))) @ R
    R0[0] = np.eye(3)
    c0 = c + rng.normal(0, 2, c.shape)
    c0[0] = c[0]
    P0 = P + rng.normal(0, 2, P.shape)
    P0[0, 2] = P[0, 2]
    loose = SmoothConfig(sigma_px=1.0, sigma_rotation_deg=1e6, sigma_translation_mm=1e6)
    sm = smooth_track(uv - pp, seq.spec.focal_px, 0, matrix_to_quaternion(R0), c0, P0, loose)
    # the same least squares in the bundle adjustment's parametrization
    t0 = c0 - np.einsum("tij,j->ti", R0, centre)
    ba = bundle_adjust(uv, seq.spec.focal_px, pp, 0, R0, t0, P0 + centre)
    assert sm.success and ba.success
    assert sm.rms_px == pytest.approx(ba.rms_px, rel=1e-4)
    # both stop (ftol) a little apart along the weak bas-relief mode
    assert rotation_angle_deg(ba.rotation, sm.rotation_matrices()).max() < 0.05
    np.testing.assert_allclose(sm.points_head + centre, ba.points, atol=0.5)
    # the gauge: frame 0 and the fixed feature's depth are held
    np.testing.assert_array_equal(sm.translation[0], c0[0])
    assert sm.points_head[0, 2] == P0[0, 2]
    assert rotation_angle_deg(np.eye(3)[None], sm.rotation_matrices()[:1])[0] < 1e-9


def _filter(seq, start, **settings):
    names = list(seq.feature_names)
    fixed = names.index("l_eye_outer")
    depth = seq.depth()[start]
    cfg = EkfConfig(focal_px=seq.spec.focal_px, fixed_feature=fixed,
                    fixed_depth_mm=float(depth[fixed]), init_depth_mm=1250.0,
                    centre_depth_mm=1300.0, sigma_px=2.0, iterations=3, **settings)
    uv = seq.uv[start:] - seq.spec.principal_point
    return uv, fixed, run_filter(uv, np.arange(start, seq.n_frames), cfg)


def _errors(seq, start, R_est):
    R_true = seq.rotation[start:] @ seq.rotation[start].T
    return rotation_angle_deg(R_true, R_est)


def test_noise_free_track_recovered_from_the_filter():
    seq = _sequence(0.0, frames=61, yaw=(0.0, 60.0))
    uv, fixed, res = _filter(seq, 0)
    sm = smooth_track(uv, seq.spec.focal_px, fixed, res.rotation, res.translation,
                      res.points_head)
    err = _errors(seq, 0, sm.rotation_matrices())
    assert sm.success and sm.rms_px < 0.05
    assert err.max() < 0.3 < _errors(seq, 0, res.rotation_matrices()).max()
    P_true = seq.points_head @ seq.rotation[0].T + seq.translation[0]
    d = (sm.points_head + res.centre_camera - P_true)[sm.refined]
    assert np.sqrt(np.mean(np.sum(d ** 2, axis=1))) < 0.5  # mm
    assert np.all(np.isnan(sm.points_head[~sm.refined]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_smoothing_beats_the_filter_under_noise(seed):
    """The experiment's sequence (frontal to profile, Δn = 3): the smoothed
    track's worst frame is within 3° (docs/head_ekf.md) and better than the
    filter's."""
    spec = HeadSequenceSpec(focal_px=1700.0, frames=91, noise_px=3.0)
    seq = synthesize_head_sequence(spec, np.random.default_rng(seed), outlines=False)
    start = seq.frontal_frame
    uv, fixed, res = _filter(seq, start, sigma_rotation_deg=1.0, sigma_translation_mm=1.0)
    sm = smooth_track(uv, spec.focal_px, fixed, res.rotation, res.translation,
                      res.points_head, SmoothConfig(sigma_px=2.0))
    err = _errors(seq, start, sm.rotation_matrices())
    assert sm.success
    assert err.max() < 3.0
    assert err.max() < 0.8 * _errors(seq, start, res.rotation_matrices()).max()
    # reprojection RMS about the noise's (uniform ±3 px: 2.45 px Euclidean)
    assert 2.0 < sm.rms_px < 2.5


def test_bad_input():
    seq = _sequence(0.0)
    uv, fixed, res = _filter(seq, 0)
    args = (uv, seq.spec.focal_px, fixed)
    q = res.rotation.copy()
    q[4] = np.nan
    with pytest.raises(HiatrackError, match="diverged"):
        smooth_track(*args, q, res.translation, res.points_head)
    behind = res.translation.copy()
    behind[3, 2] = -behind[3, 2]
    with pytest.raises(HiatrackError, match="behind the camera"):
        smooth_track(*args, res.rotation, behind, res.points_head)
    with pytest.raises(HiatrackError, match="do not match"):
        smooth_track(*args, res.rotation[:-1], res.translation, res.points_head)
    only_two = np.where(np.arange(len(uv))[:, None, None] < 2, uv, np.nan)
    with pytest.raises(HiatrackError, match="fixed feature"):
        smooth_track(only_two, seq.spec.focal_px, fixed, res.rotation, res.translation,
                     res.points_head)
    with pytest.raises(HiatrackError, match="sigma_rotation_deg"):
        SmoothConfig(sigma_rotation_deg=0.0)
    with pytest.raises(HiatrackError, match="min_views"):
        SmoothConfig(min_views=1)


def test_action_skips_a_diverged_filter():
    import dataclasses

    from hiatrack.actions.head_ekf import smooth_result
    from hiatrack.sfm.ekf import STATUS_DIVERGED

    seq = _sequence(0.0)
    uv, fixed, res = _filter(seq, 0)
    config = EkfConfig(focal_px=seq.spec.focal_px, fixed_feature=fixed, fixed_depth_mm=1240.0)
    smoothed, message = smooth_result(uv, res, config, SmoothConfig())
    assert smoothed is not None and message.startswith("smoothed (converged)")
    status = res.status.copy()
    status[-1] = STATUS_DIVERGED
    smoothed, message = smooth_result(uv, dataclasses.replace(res, status=status), config,
                                      SmoothConfig())
    assert smoothed is None and message == "not smoothed: the filter diverged"
    two_frames = dataclasses.replace(res, status=res.status[:2], rotation=res.rotation[:2],
                                     translation=res.translation[:2], beta=res.beta[:2])
    smoothed, message = smooth_result(uv[:2], two_frames, config, SmoothConfig())
    assert smoothed is None and message == "not smoothed: needs at least 3 frames, got 2"


def test_motion_prior_sparsity_covers_the_numeric_jacobian():
    """Every nonzero of the prior's finite-difference Jacobian lies in the
    pattern (frame 0 held, 6 parameters a frame after it)."""
    from hiatrack.sfm.smooth import motion_prior_sparsity

    rng = np.random.default_rng(6)
    T = 6
    rv, c = rng.normal(0, 0.3, (T, 3)), rng.normal(0, 20, (T, 3))

    def f(p):
        rvs = np.vstack([rv[:1], p.reshape(T - 1, 6)[:, :3]])
        cs = np.vstack([c[:1], p.reshape(T - 1, 6)[:, 3:]])
        return motion_prior_residuals(rvs, cs, 0.3, 0.5).ravel()

    p0 = np.column_stack([rv[1:], c[1:]]).ravel()
    J = np.array([(f(p0 + 1e-6 * e) - f(p0 - 1e-6 * e)) / 2e-6 for e in np.eye(len(p0))]).T
    rows, cols = motion_prior_sparsity(T, 0)
    mask = np.zeros(J.shape, bool)
    mask[rows, cols] = True
    assert J.shape == (6 * (T - 2), 6 * (T - 1))
    assert np.all(np.abs(J[~mask]) < 1e-6) and np.abs(J[mask]).max() > 1.0
