"""Fixed-lag smoothing of the head EKF (``EkfConfig.lag_frames``,
``head-ekf --lag``): the augmented state against the batch solution of a
linear-Gaussian system, the filter left unchanged, the lagged poses on the
synthetic head sequence, after a divergence, and a predicted-only frame
with constant velocity."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.geometry import quaternion_to_matrix, rotation_angle_deg
from hiatrack.sfm.ekf import (
    N_LAG,
    STATUS_DIVERGED,
    STATUS_PREDICTED,
    EkfConfig,
    EkfState,
    lagged_pose,
    pop_lag,
    predict,
    push_lag,
    run_filter,
    transition,
)
from hiatrack.sfm.model import N_MOTION, euler_to_matrix
from hiatrack.synth.head import HeadSequenceSpec, synthesize_head_sequence


def _linear_update(state, z, H, r2):
    """Kalman update of a linear measurement ``z = H x[:n] + v`` on a state
    that may carry lag slots (zero columns for them), Joseph form."""
    n = len(state.x)
    Hf = np.zeros((len(z), n))
    Hf[:, :H.shape[1]] = H
    S = Hf @ state.P @ Hf.T + r2 * np.eye(len(z))
    K = np.linalg.solve(S, Hf @ state.P).T
    x = state.x + K @ (z - Hf @ state.x)
    A = np.eye(n) - K @ Hf
    P = A @ state.P @ A.T + r2 * K @ K.T
    return EkfState(x, 0.5 * (P + P.T), state.q)


@pytest.mark.parametrize("lag", [1, 3, 6])
def test_fixed_lag_matches_the_batch_solution(lag):
    """Linear-Gaussian system with the head EKF's constant-velocity
    transition: each slot, when it leaves the state, holds the mean and
    covariance of its frame's pose states given the measurements up to
    ``lag`` frames later, as the batch least-squares solution of all
    frames so far gives them."""
    rng = np.random.default_rng(lag)
    n_feat, T = 2, 12
    F = transition(N_MOTION + n_feat + 6, n_feat, 6)
    n = len(F)
    Q = np.diag(rng.uniform(0.01, 0.2, n))
    A0 = rng.normal(size=(n, n))
    P0 = A0 @ A0.T / n + 0.1 * np.eye(n)
    m0 = rng.normal(size=n)
    H = [rng.normal(size=(4, n)) for _ in range(T)]
    r2 = 0.3
    x_true = [rng.multivariate_normal(m0, P0)]
    for _ in range(1, T):
        x_true.append(F @ x_true[-1] + rng.normal(0, np.sqrt(np.diag(Q))))
    z = [Hk @ xk + rng.normal(0, np.sqrt(r2), 4) for Hk, xk in zip(H, x_true)]

    def batch(last):
        """Mean and covariance of x_0..x_last given z_1..z_last."""
        m = last + 1
        Ai, bi = [], []
        L0 = np.linalg.cholesky(np.linalg.inv(P0))
        row = np.zeros((n, n * m))
        row[:, :n] = L0.T
        Ai.append(row)
        bi.append(L0.T @ m0)
        Lq = np.diag(1 / np.sqrt(np.diag(Q)))
        Lr = 1 / np.sqrt(r2)
        for k in range(1, m):
            row = np.zeros((n, n * m))
            row[:, n * k:n * (k + 1)] = Lq
            row[:, n * (k - 1):n * k] = -Lq @ F
            Ai.append(row)
            bi.append(np.zeros(n))
            row = np.zeros((4, n * m))
            row[:, n * k:n * (k + 1)] = Lr * H[k]
            Ai.append(row)
            bi.append(Lr * z[k])
        A, b = np.vstack(Ai), np.concatenate(bi)
        info = A.T @ A
        return np.linalg.solve(info, A.T @ b), np.linalg.inv(info)

    state = push_lag(EkfState(m0.copy(), P0.copy(), np.array([1.0, 0, 0, 0])))
    rows = [0]
    Fa = lambda s: np.block([[F, np.zeros((n, len(s.x) - n))],  # noqa: E731
                             [np.zeros((len(s.x) - n, n)), np.eye(len(s.x) - n)]])
    Qa = lambda s: np.pad(Q, (0, len(s.x) - n))  # noqa: E731
    checked = 0
    for k in range(1, T):
        state = predict(state, Qa(state), Fa(state))
        state = _linear_update(state, z[k], H[k], r2)
        # the filter's own state is the batch's last frame
        mean, cov = batch(k)
        np.testing.assert_allclose(state.x[:n], mean[n * k:n * (k + 1)], atol=1e-8)
        state = push_lag(state)
        rows.append(k)
        assert len(state.x) == n + N_LAG * len(rows)
        if len(rows) > lag:
            j = rows.pop(0)
            slot_cov = state.P[n:n + N_LAG, n:n + N_LAG].copy()
            state, values = pop_lag(state, n)
            np.testing.assert_allclose(values, mean[n * j:n * j + N_LAG], atol=1e-8)
            np.testing.assert_allclose(slot_cov, cov[n * j:n * j + N_LAG, n * j:n * j + N_LAG],
                                       atol=1e-8)
            checked += 1
    assert checked == T - lag


def test_pop_lag_needs_a_slot_and_lagged_pose_composes():
    state = EkfState(np.zeros(9), np.eye(9), np.array([1.0, 0, 0, 0]))
    with pytest.raises(HiatrackError, match="no lag slot"):
        pop_lag(state, 9)
    q = np.array([np.cos(0.2), 0.0, np.sin(0.2), 0.0])
    values = np.array([1.0, 2.0, 0.003, 0.01, -0.02, 0.03])
    q_out, t = lagged_pose(values, q, 1 / 1500)
    R = euler_to_matrix(values[3:]) @ quaternion_to_matrix(q)
    assert rotation_angle_deg(R, quaternion_to_matrix(q_out)) < 1e-9
    assert q_out @ q > 0
    np.testing.assert_allclose(t, [1.0, 2.0, 4.5])


def _head_case(seed, motion="velocity", frames=61):
    spec = HeadSequenceSpec(focal_px=1700.0, frames=frames, noise_px=3.0)
    seq = synthesize_head_sequence(spec, np.random.default_rng(seed), outlines=False)
    start = seq.frontal_frame
    uv = seq.uv[start:] - spec.principal_point
    depth = seq.depth()[start]
    cfg = EkfConfig(focal_px=spec.focal_px, fixed_feature=0, fixed_depth_mm=float(depth[0]),
                    init_depth_mm=1250.0, centre_depth_mm=1300.0, sigma_px=2.0,
                    motion_model=motion, sigma_rotation_deg=0.5, sigma_translation_mm=0.5,
                    sigma_angular_velocity_deg=0.1, sigma_velocity_mm=0.2,
                    angular_velocity_std_deg=0.3, velocity_std_mm=1.0, iterations=3,
                    ray_offsets=True,
                    feature_depths_mm=tuple((i, float(depth[i])) for i in range(1, 8)),
                    feature_depth_stds_mm=tuple((i, 10.0) for i in range(1, 8)))
    R_true = seq.rotation[start:] @ seq.rotation[start].T
    return seq, start, uv, cfg, R_true


def test_lag_leaves_the_filter_and_lowers_the_rotation_error():
    """The lag slots change none of the filter's own estimates; the last
    frame's lagged pose is the filter's, frame 0's the identity; and on the
    noisy head sequence (Δn = 3, three seeds; the eye, nose and mouth
    features started near their depths, as from a head model) the lagged
    rotation errs less than the filter's, RMS and worst frame."""
    for seed in range(3):
        seq, start, uv, cfg, R_true = _head_case(seed)
        frames = np.arange(start, seq.n_frames)
        plain = run_filter(uv, frames, cfg)
        res = run_filter(uv, frames, dataclasses.replace(cfg, lag_frames=8))
        assert plain.lagged_rotation is None and plain.lag_frames == 0
        assert res.lag_frames == 8 and not res.diverged
        for name in ("rotation", "translation", "alpha", "beta", "state_std", "nis",
                     "velocity", "ray_offset"):
            np.testing.assert_allclose(getattr(res, name), getattr(plain, name), atol=1e-9,
                                       equal_nan=True, err_msg=name)
        np.testing.assert_allclose(res.points_head, plain.points_head, atol=1e-9)
        np.testing.assert_allclose(res.lagged_rotation[-1], res.rotation[-1], atol=1e-12)
        np.testing.assert_allclose(res.lagged_translation[-1], res.translation[-1], atol=1e-9)
        np.testing.assert_allclose(res.lagged_rotation[0], [1, 0, 0, 0], atol=1e-12)
        np.testing.assert_allclose(res.lagged_translation[0], res.translation[0], atol=1e-9)
        e_filter = rotation_angle_deg(R_true, res.rotation_matrices())
        e_lag = rotation_angle_deg(R_true, quaternion_to_matrix(res.lagged_rotation))
        assert np.sqrt(np.mean(e_lag ** 2)) < 0.85 * np.sqrt(np.mean(e_filter ** 2))
        assert e_lag.max() < e_filter.max()
        # the head centre moves with the lagged poses too (x_cam of the true centre)
        c0 = seq.translation[start]
        c_true = seq.translation[start:]
        for rot, tr in ((res.rotation, res.translation),
                        (res.lagged_rotation, res.lagged_translation)):
            c = np.einsum("tij,j->ti", quaternion_to_matrix(rot), c0 - res.centre_camera) + tr
            assert np.max(np.linalg.norm(c - c_true, axis=1) / c_true[:, 2]) < 0.03


def test_lagged_poses_after_a_divergence():
    """A filter that diverges keeps the lagged poses of the frames before
    (read from the state before the failed update), NaN from there on."""
    seq, start, uv, cfg, _ = _head_case(0, frames=61)
    bad = uv.copy()
    bad[20:] = -bad[20:]  # the head jumps to the mirror image: behind / absurd
    res = run_filter(bad, np.arange(start, seq.n_frames),
                     dataclasses.replace(cfg, lag_frames=5, nis_limit=5.0, diverge_frames=1))
    assert res.diverged
    k = int(np.argmax(res.status == STATUS_DIVERGED))
    assert np.all(np.isfinite(res.lagged_rotation[:k]))
    assert np.all(np.isfinite(res.lagged_translation[:k]))
    assert np.all(np.isnan(res.lagged_rotation[k:]))
    # the frames still in the slots at the divergence were not moved by it
    plain = run_filter(uv[:k], np.arange(start, start + k),
                       dataclasses.replace(cfg, lag_frames=5))
    np.testing.assert_allclose(res.lagged_rotation[:k], plain.lagged_rotation, atol=1e-9)


def test_predicted_only_frame_keeps_the_constant_velocity_turn():
    """A frame with too few features is predicted only; with constant
    velocity its pose includes the predicted turn (the increment folded
    into the quaternion), and its lagged pose is corrected by the frames
    after it."""
    spec = HeadSequenceSpec(focal_px=1700.0, frames=31, yaw_start_deg=0.0, yaw_end_deg=60.0,
                            pitch_amplitude_deg=0.0, roll_amplitude_deg=0.0,
                            drift_mm=(0.0, 0.0, 0.0))
    seq = synthesize_head_sequence(spec, outlines=False)
    uv = seq.uv - spec.principal_point
    cfg = EkfConfig(focal_px=spec.focal_px, fixed_feature=0,
                    fixed_depth_mm=float(seq.depth()[0, 0]), iterations=3, sigma_px=2.0,
                    motion_model="velocity", sigma_rotation_deg=0.2, sigma_translation_mm=0.5,
                    sigma_angular_velocity_deg=0.1, sigma_velocity_mm=0.3,
                    angular_velocity_std_deg=3.0, velocity_std_mm=5.0, lag_frames=3)
    gap = uv.copy()
    gap[20, 2:] = np.nan  # two features measured: predicted only
    res = run_filter(gap, np.arange(seq.n_frames), cfg)
    assert res.status[20] == STATUS_PREDICTED and not res.diverged
    R_true = seq.rotation @ seq.rotation[0].T
    err = rotation_angle_deg(R_true, res.rotation_matrices())
    # the turn is 2 deg a frame: without the predicted increment frame 20
    # would err by about that
    assert err[20] < 0.6
    assert err[21] < 0.6
    lagged = rotation_angle_deg(R_true, quaternion_to_matrix(res.lagged_rotation))
    assert lagged[20] <= err[20] + 0.05


def test_lag_frames_is_checked():
    with pytest.raises(HiatrackError, match="lag_frames"):
        EkfConfig(focal_px=1700.0, fixed_feature=0, fixed_depth_mm=1300.0, lag_frames=-1)


@pytest.mark.parametrize("lag", [1, 4])
def test_lagged_pose_is_the_estimate_after_frame_k_plus_lag(lag):
    """The order of update, fold, anchor and slot in :func:`run_filter`:
    frame k's lagged pose is the one that a run cut after frame k + L
    gives it (with a lag long enough to keep every frame), on a sequence
    with features anchored later and a predicted-only frame."""
    seq, start, uv, cfg, _ = _head_case(1, frames=61)
    uv = uv.copy()
    uv[12, 3:] = np.nan  # three features: predicted only with min_features 4
    cfg = dataclasses.replace(cfg, min_features=4)
    T = len(uv)
    res = run_filter(uv, np.arange(T), dataclasses.replace(cfg, lag_frames=lag))
    assert res.status[12] == STATUS_PREDICTED
    assert np.any(res.anchor_frame > 0)
    for k in range(0, T - lag, 3):
        cut = run_filter(uv[:k + lag + 1], np.arange(k + lag + 1),
                         dataclasses.replace(cfg, lag_frames=T))
        np.testing.assert_allclose(res.lagged_rotation[k], cut.lagged_rotation[k], atol=1e-10)
        np.testing.assert_allclose(res.lagged_translation[k], cut.lagged_translation[k],
                                   atol=1e-8)
