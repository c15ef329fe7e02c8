"""The head EKF core: the analytic Jacobian against finite differences, the
pure functions against the stateful filter, the Joseph update, the fold,
missing measurements, divergence as a status, and convergence on the
synthetic head sequence."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.geometry import quaternion_to_matrix, rotation_angle_deg
from hiatrack.sfm.ekf import (
    STATUS_DIVERGED,
    STATUS_OK,
    EkfConfig,
    EkfState,
    HeadEkf,
    anchor,
    fold,
    initial_state,
    predict,
    process_noise,
    run_filter,
    transition,
    update,
)
from hiatrack.sfm.model import (
    BETA,
    N_MOTION,
    MeasurementModel,
    euler_derivatives,
    euler_to_matrix,
    measure,
    measure_and_jacobian,
    numeric_jacobian,
)
from hiatrack.synth.head import HeadSequenceSpec, synthesize_head_sequence


def _random_case(rng, n=6, anchored=False, offsets=False):
    uv0 = rng.uniform(-150, 150, (n, 2))
    x = np.zeros(N_MOTION + n + (2 * n if offsets else 0))
    x[:3] = rng.normal(0, [20, 20, 0.02])
    x[3:6] = rng.normal(0, 0.05, 3)
    x[BETA] = 1 / rng.uniform(800, 2000)
    x[N_MOTION:N_MOTION + n] = rng.uniform(-600, 400, n)
    centre = np.array([5.0, -3.0, rng.uniform(-500, 300)])
    model = MeasurementModel.first_frame(uv0, centre)
    if anchored:
        from hiatrack.geometry import rodrigues_to_matrix

        aR = np.array(model.anchor_R)
        aT = np.array(model.anchor_t)
        aR[n // 2:] = rodrigues_to_matrix(rng.normal(0, 0.3, 3))
        aT[n // 2:] = rng.normal(0, 15, 3)
        model = MeasurementModel(uv0, centre, aR, aT)
    if offsets:
        x[N_MOTION + n:] = rng.normal(0, 3, 2 * n)
        model = dataclasses.replace(model, offset_start=N_MOTION + n)
    q = rng.normal(size=4)
    return x, quaternion_to_matrix(q / np.linalg.norm(q)), model


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("anchored", [False, True])
@pytest.mark.parametrize("offsets", [False, True])
def test_jacobian_matches_finite_differences(seed, anchored, offsets):
    x, R_q, model = _random_case(np.random.default_rng(seed), anchored=anchored,
                                 offsets=offsets)
    features = np.array([0, 2, 3, 5])
    _, H, _ = measure_and_jacobian(x, R_q, model, features)
    Hn = numeric_jacobian(x, R_q, model, features)
    scale = np.abs(Hn).max(axis=0, keepdims=True) + 1e-12
    np.testing.assert_allclose(H / scale, Hn / scale, atol=2e-6)
    # columns of features not measured are zero
    assert np.all(H[:, N_MOTION + 1] == 0) and np.all(H[:, N_MOTION + 4] == 0)
    if offsets:
        o = model.offset_start
        assert np.all(H[:, [o + 2, o + 3, o + 8, o + 9]] == 0)
        assert np.all(np.abs(H[:, [o, o + 1]]).max(axis=0) > 0.1)


def test_euler_derivatives_and_small_angles():
    w = np.array([0.3, -0.2, 0.5])
    dE = euler_derivatives(w)
    for k in range(3):
        h = np.zeros(3)
        h[k] = 1e-6
        num = (euler_to_matrix(w + h) - euler_to_matrix(w - h)) / 2e-6
        np.testing.assert_allclose(dE[k], num, atol=1e-8)
    small = np.array([1e-4, -2e-4, 3e-4])
    skew = np.array([[0, -small[2], small[1]], [small[2], 0, -small[0]],
                     [-small[1], small[0], 0]])
    np.testing.assert_allclose(euler_to_matrix(small), np.eye(3) + skew, atol=1e-7)


def test_first_frame_reprojects_to_its_rays():
    """Eq. 5.2 on the rays of the first frame: at the identity pose every α
    gives back the measured position."""
    rng = np.random.default_rng(3)
    uv0 = rng.uniform(-200, 200, (5, 2))
    model = MeasurementModel.first_frame(uv0, [0, 0, -300])
    x = np.zeros(N_MOTION + 5)
    x[BETA] = 1 / 1500
    x[N_MOTION:] = rng.uniform(-700, 200, 5)
    np.testing.assert_allclose(measure(x, np.eye(3), model), uv0, atol=1e-9)


def test_pinhole_equivalence():
    """u = X_C / (1 + Z_C β) in the A&P frame is the ordinary pinhole
    f X / Z with Z = Z_C + 1/β."""
    f = 1234.0
    P_cop = np.array([[30.0, -20.0, 1100.0], [-50.0, 40.0, 1400.0]])
    uv_expected = f * P_cop[:, :2] / P_cop[:, 2:]
    x = np.zeros(N_MOTION + 2)
    x[BETA] = 1 / f
    x[N_MOTION:] = P_cop[:, 2] - f
    uv0 = uv_expected  # the first frame sees them there
    model = MeasurementModel.first_frame(uv0, [0, 0, 0])
    # points reconstructed by eq. 5.2 are the true ones (shifted to the A&P origin)
    from hiatrack.sfm.model import object_points

    np.testing.assert_allclose(object_points(x, model) + [0, 0, f], P_cop, atol=1e-9)


def _config(**kw):
    base = dict(focal_px=1700.0, fixed_feature=0, fixed_depth_mm=1240.0, init_depth_mm=1250.0,
                centre_depth_mm=1300.0, sigma_px=1.0, iterations=1)
    base.update(kw)
    return EkfConfig(**base)


@pytest.fixture(scope="module")
def short_sequence():
    spec = HeadSequenceSpec(focal_px=1700.0, frames=31, yaw_start_deg=0.0, yaw_end_deg=60.0)
    return synthesize_head_sequence(spec, np.random.default_rng(0), outlines=False)


@pytest.mark.parametrize("motion", ["identity", "velocity"])
@pytest.mark.parametrize("offsets", [False, True])
def test_pure_functions_agree_with_stateful_filter(short_sequence, motion, offsets):
    seq = short_sequence
    uv = seq.uv - seq.spec.principal_point
    seen = np.all(np.isfinite(uv), axis=2)
    cfg = _config(fixed_depth_mm=float(seq.depth()[0, 0]), iterations=2, motion_model=motion,
                  ray_offsets=offsets)
    filt = HeadEkf.start(uv[0], seen[0], cfg)
    state, model, fixed = initial_state(uv[0], seen[0], cfg)
    n = len(fixed)
    nv = 6 if motion == "velocity" else 0
    assert len(state.x) == N_MOTION + n + nv + (2 * n if offsets else 0)
    assert model.offset_start == (N_MOTION + n + nv if offsets else -1)
    for k in range(1, 12):
        feats = np.flatnonzero(seen[k] & seen[0])
        filt.step(uv[k, feats], feats)
        F = transition(len(state.x), n, nv) if motion == "velocity" else None
        state = predict(state, process_noise(state.x, cfg, fixed), F)
        state, _ = update(state, uv[k, feats], feats, model, cfg.sigma_px, cfg.iterations)
        np.testing.assert_allclose(filt.state.x, state.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(filt.state.P, state.P, rtol=0, atol=1e-12)
        np.testing.assert_allclose(filt.state.q, state.q, rtol=0, atol=1e-12)


def test_update_properties(short_sequence):
    """Joseph form: the covariance stays symmetric positive semi-definite,
    the fixed α keeps zero variance and value, and the fold resets ω while
    keeping the rotation."""
    seq = short_sequence
    uv = seq.uv - seq.spec.principal_point
    seen = np.all(np.isfinite(uv), axis=2)
    cfg = _config(fixed_depth_mm=float(seq.depth()[0, 0]))
    state, model, fixed = initial_state(uv[0], seen[0], cfg)
    alpha_fixed = state.x[N_MOTION]
    for k in range(1, 8):
        feats = np.flatnonzero(seen[k] & seen[0])
        state = predict(state, process_noise(state.x, cfg, fixed))
        state, info = update(state, uv[k, feats], feats, model, cfg.sigma_px)
        P = state.P
        np.testing.assert_allclose(P, P.T, atol=1e-12 * np.abs(P).max())
        assert np.linalg.eigvalsh(P).min() > -1e-9 * np.abs(P).max()
        assert P[N_MOTION, N_MOTION] == 0.0 and state.x[N_MOTION] == alpha_fixed
        assert np.all(state.x[3:6] == 0.0)
        assert info.nis >= 0 and np.linalg.norm(info.residual) < np.linalg.norm(info.innovation)
    # the fold keeps E(ω) R(q)
    x = state.x.copy()
    x[3:6] = [0.02, -0.01, 0.03]
    s = EkfState(x, state.P, state.q)
    folded = fold(s)
    assert rotation_angle_deg(s.rotation, folded.rotation) < 1e-9
    np.testing.assert_allclose(np.linalg.norm(folded.q), 1.0)


def test_constant_velocity_transition():
    """``t += V`` and ``ω += Ω``; everything else (β, α, the velocities)
    stays; the covariance is propagated as F P Fᵀ + Q."""
    n = 3
    F = transition(N_MOTION + n + 6, n, 6)
    x = np.arange(N_MOTION + n + 6, dtype=float) + 1.0
    y = F @ x
    v0 = N_MOTION + n
    np.testing.assert_array_equal(y[:3], x[:3] + x[v0:v0 + 3])
    np.testing.assert_array_equal(y[3:6], x[3:6] + x[v0 + 3:v0 + 6])
    np.testing.assert_array_equal(y[6:], x[6:])
    np.testing.assert_array_equal(transition(N_MOTION + n, n, 0), np.eye(N_MOTION + n))
    # a state with ray offsets but no velocities keeps the identity
    np.testing.assert_array_equal(transition(N_MOTION + 3 * n, n, 0), np.eye(N_MOTION + 3 * n))
    rng = np.random.default_rng(2)
    A = rng.normal(size=(len(x), len(x)))
    P = A @ A.T
    Q = np.diag(rng.uniform(0, 1, len(x)))
    s = predict(EkfState(x, P, np.array([1.0, 0, 0, 0])), Q, F)
    np.testing.assert_allclose(s.P, F @ P @ F.T + Q)
    # brute force: the covariance of F x + w over samples
    xs = rng.multivariate_normal(np.zeros(len(x)), P, 200000) @ F.T
    xs += rng.normal(0, np.sqrt(np.diag(Q)), xs.shape)
    np.testing.assert_allclose(np.cov(xs.T), s.P, atol=0.05 * np.abs(s.P).max())


def test_velocity_model_tracks_a_steady_turn_without_lag():
    """Noise-free steady turn (2 deg/frame, no nodding or drift): the
    constant-velocity model learns the angular velocity and follows the
    turn closer than the identity model with its own settings."""
    spec = HeadSequenceSpec(focal_px=1700.0, frames=31, yaw_start_deg=0.0, yaw_end_deg=60.0,
                            pitch_amplitude_deg=0.0, roll_amplitude_deg=0.0,
                            drift_mm=(0.0, 0.0, 0.0))
    seq = synthesize_head_sequence(spec, outlines=False)
    uv = seq.uv - seq.spec.principal_point
    depth = seq.depth()[0]
    R_true = seq.rotation @ seq.rotation[0].T
    errs = {}
    for motion, sig in (("identity", 2.0), ("velocity", 0.2)):
        cfg = _config(fixed_depth_mm=float(depth[0]), iterations=3, sigma_px=2.0,
                      motion_model=motion, sigma_rotation_deg=sig,
                      sigma_translation_mm=2.0 if motion == "identity" else 0.5,
                      sigma_angular_velocity_deg=0.1, sigma_velocity_mm=0.3,
                      angular_velocity_std_deg=3.0, velocity_std_mm=5.0)
        res = run_filter(uv, np.arange(seq.n_frames), cfg)
        assert not res.diverged
        errs[motion] = rotation_angle_deg(R_true, res.rotation_matrices())[10:].max()
        if motion == "velocity":
            rate = np.degrees(np.linalg.norm(res.velocity[-5:, 3:], axis=1))
            np.testing.assert_allclose(rate, 2.0, atol=0.3)
        else:
            assert np.all(np.isnan(res.velocity))
    assert errs["velocity"] < 1.5 and errs["velocity"] < 0.5 * errs["identity"]


def test_locked_on_a_wrong_solution_is_a_status(short_sequence):
    """Innovations persistently a few times their expected size (each
    below the single-frame limit) trip the windowed NIS test."""
    seq = short_sequence
    uv = seq.uv - seq.spec.principal_point
    rng = np.random.default_rng(3)
    bad = uv + np.where(np.isfinite(uv), rng.uniform(-5, 5, uv.shape), np.nan) * \
        (np.arange(len(uv)) >= 8)[:, None, None]
    cfg = _config(fixed_depth_mm=float(seq.depth()[0, 0]), sigma_px=1.0, nis_window=5,
                  nis_window_limit=3.0)
    res = run_filter(bad, np.arange(seq.n_frames), cfg)
    assert res.diverged and "mean normalized innovation" in res.message
    assert np.nanmax(res.nis) < cfg.nis_limit
    k = int(np.argmax(res.status == STATUS_DIVERGED))
    assert 8 < k <= 8 + 10
    # the same tracks without the test run to the end
    res = run_filter(bad, np.arange(seq.n_frames), dataclasses.replace(cfg, nis_window=0))
    assert not res.diverged


def test_ray_offsets_recover_the_first_frame_noise():
    """With ray offsets the filter re-estimates each feature's first image
    position. On the experiment's noisy sequence (frontal view to profile,
    Δn = 3, six seeds) the estimated offsets undo much of the first frame's
    noise, and the structure is closer to the truth than with eq. 5.2's
    exact rays."""
    spec = HeadSequenceSpec(focal_px=1700.0, frames=91, noise_px=3.0)
    offset_ratio, structure_ratio = [], []
    for seed in range(6):
        seq = synthesize_head_sequence(spec, np.random.default_rng(seed), outlines=False)
        start = seq.frontal_frame
        uv = seq.uv[start:] - spec.principal_point
        fixed = 3  # l_eye_outer, visible to the profile
        cfg = _config(fixed_feature=fixed, fixed_depth_mm=float(seq.depth()[start, fixed]),
                      feature_depths_mm=((18, 1300.0), (19, 1300.0)), sigma_px=2.0,
                      sigma_rotation_deg=1.0, sigma_translation_mm=1.0, iterations=3)
        frames = np.arange(len(uv))
        plain = run_filter(uv, frames, cfg)
        res = run_filter(uv, frames, dataclasses.replace(cfg, ray_offsets=True))
        assert plain.ray_offset is None and res.ray_offset.shape == (len(uv), 24, 2)
        assert not res.diverged
        first = res.anchor_frame == 0
        np.testing.assert_array_equal(res.ray_offset[0][first], 0.0)
        assert np.all(np.isnan(res.ray_offset[0][~first]))
        # the offsets that would make the noisy first positions exact
        n_seen = np.sum(np.all(np.isfinite(uv), axis=2), axis=0)
        judged = first & (n_seen >= 10)
        wanted = (seq.uv_true[start] - seq.uv[start])[judged]
        err = res.ray_offset[-1][judged] - wanted
        offset_ratio.append(np.sqrt(np.mean(err ** 2) / np.mean(wanted ** 2)))
        P_true = seq.points_head @ seq.rotation[start].T + seq.translation[start]
        rms = [np.sqrt(np.mean(np.sum((r.points_head + r.centre_camera - P_true)[judged] ** 2,
                                      axis=1))) for r in (res, plain)]
        structure_ratio.append(rms[0] / rms[1])
    # measured: 0.50-0.83 (mean 0.61) and 0.55-1.01 (mean 0.74)
    assert np.mean(offset_ratio) < 0.75 and max(offset_ratio) < 0.95
    assert np.mean(structure_ratio) < 0.85


def test_anchor_starts_ray_offsets_afresh():
    rng = np.random.default_rng(4)
    x, _, model = _random_case(rng, n=4, offsets=True)
    x[3:6] = 0
    P = np.eye(len(x))
    state = EkfState(x, P, np.array([1.0, 0, 0, 0]))
    new, new_model = anchor(state, model, np.array([2]), np.array([[10.0, -5.0]]),
                            np.array([1300.0]), 30.0, offset_var=4.0)
    o = model.offset_start + 4
    assert new.x[o] == 0 and new.x[o + 1] == 0
    np.testing.assert_array_equal(new.P[o, :o], 0.0)
    assert new.P[o, o] == 4.0 and new.P[o + 1, o + 1] == 4.0
    np.testing.assert_array_equal(new.x[model.offset_start:o], x[model.offset_start:o])
    np.testing.assert_array_equal(new_model.uv0[2], [10.0, -5.0])
    assert new_model.offset_start == model.offset_start
    with pytest.raises(HiatrackError, match="offset_var"):
        anchor(state, model, np.array([2]), np.array([[10.0, -5.0]]), np.array([1300.0]), 30.0)


def test_missing_measurements_leave_unmeasured_features_alone():
    """A feature without a measurement gets no innovation of its own: with
    no correlation yet (right after the start) its α and variance stay."""
    rng = np.random.default_rng(1)
    x, _, model = _random_case(rng, n=5)
    x[3:6] = 0
    P = np.diag(np.r_[[1, 1, 1e-6, 1e-3, 1e-3, 1e-3, 0.0], np.full(5, 100.0 ** 2)])
    P[N_MOTION, N_MOTION] = 0.0
    state = EkfState(x, P, np.array([1.0, 0, 0, 0]))
    feats = np.array([0, 1, 2, 3])
    z = measure(x, np.eye(3), model, feats) + rng.normal(0, 1, (4, 2))
    new, _ = update(state, z, feats, model, 1.0)
    assert new.x[N_MOTION + 4] == x[N_MOTION + 4]
    assert new.P[N_MOTION + 4, N_MOTION + 4] == pytest.approx(100.0 ** 2)


def test_converges_on_noise_free_sequence(short_sequence):
    seq = short_sequence
    uv = seq.uv - seq.spec.principal_point
    depth = seq.depth()[0]
    cfg = _config(fixed_depth_mm=float(depth[0]), iterations=3, sigma_rotation_deg=2.0,
                  sigma_translation_mm=2.0, sigma_px=0.5)
    res = run_filter(uv, np.arange(seq.n_frames), cfg)
    assert not res.diverged and np.all(res.status[1:] == STATUS_OK)
    n_seen = np.sum(np.all(np.isfinite(uv), axis=2), axis=0)
    judged = (res.anchor_frame == 0) & (n_seen >= 5)
    rel = np.abs(res.depth[15:, judged] - depth[judged]) / depth[judged]
    assert rel.max() < 0.02
    assert np.nanmax(res.residual_px[1:]) / max(seq.spec.size) < 0.004
    R_true = seq.rotation @ seq.rotation[0].T
    assert rotation_angle_deg(R_true, res.rotation_matrices()).max() < 3.0
    # the head frame: x_cam = R x_head + t maps the structure onto the tracks
    P = res.points_head[judged] @ res.rotation_matrices()[-1].T + res.translation[-1]
    uv_last = seq.spec.focal_px * P[:, :2] / P[:, 2:] + seq.spec.principal_point
    ok = np.all(np.isfinite(seq.uv[-1, judged]), axis=1)
    np.testing.assert_allclose(uv_last[ok], seq.uv[-1, judged][ok], atol=2.0)


def test_divergence_is_a_status_not_an_exception(short_sequence):
    seq = short_sequence
    uv = seq.uv - seq.spec.principal_point
    bad = uv.copy()
    rng = np.random.default_rng(5)
    bad[10:] = np.where(np.isfinite(bad[10:]), rng.uniform(-300, 300, bad[10:].shape), np.nan)
    cfg = _config(fixed_depth_mm=float(seq.depth()[0, 0]), sigma_px=0.5)
    res = run_filter(bad, np.arange(seq.n_frames), cfg)
    assert res.diverged and "diverged at frame" in res.message
    k = int(np.argmax(res.status == STATUS_DIVERGED))
    assert k >= 10 and np.all(res.status[k:] == STATUS_DIVERGED)
    assert np.all(np.isnan(res.translation[k:])) and np.all(np.isfinite(res.translation[:k]))


def test_bad_config_and_start():
    with pytest.raises(HiatrackError, match="focal_px"):
        _config(focal_px=-1.0)
    uv = np.full((3, 2), np.nan)
    uv[1:] = [[1.0, 2.0], [3.0, 4.0]]
    with pytest.raises(HiatrackError, match="fixed feature is not seen"):
        initial_state(uv, np.all(np.isfinite(uv), axis=1), _config())
