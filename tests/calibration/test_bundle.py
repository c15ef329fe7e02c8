"""Bundle adjustment: the analytic Jacobian, recovery of the truth from
perturbed starting values, the robust loss and the intrinsics models."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.calibration import bundle
from hiatrack.calibration.board import Board
from hiatrack.calibration.bundle import BundleProblem, Observation, bundle_adjust
from hiatrack.camera import Camera
from hiatrack.geometry import compose, invert, rodrigues_to_matrix, rotation_angle_deg

BOARD = Board("checkerboard", 8, 5, 50.0)


def _scene(rng, *, n_views=6, distortion=True, noise=0.0):
    """Two cameras 0.5 m apart looking at a board ~1.5 m away (filling a
    third of the view) in ``n_views`` tilted poses; world = camera 0."""
    K = np.array([[900.0, 0, 322.0], [0, 905.0, 241.0], [0, 0, 1]])
    d0 = np.array([-0.12, 0.08, 4e-4, -3e-4, 0.0]) if distortion else np.zeros(5)
    d1 = np.array([-0.05, 0.02, -2e-4, 1e-4, 0.0]) if distortion else np.zeros(5)
    cam0 = Camera("A", K, d0, np.eye(3), np.zeros(3))
    K1 = K.copy()
    K1[:2, :2] *= 1.02
    cam1 = Camera.look_at("B", K1, d1, center=[500.0, 20.0, -50.0], target=[0, 0, 1500.0],
                          up=[0.0, -1.0, 0.0])  # world +y is image down
    cams = [cam0, cam1]
    view_R, view_t, obs = [], [], []
    center = np.array([175.0, 100.0, 0.0])
    for v in range(n_views):
        tilt = rodrigues_to_matrix(rng.uniform(-0.5, 0.5, 3))
        R = tilt  # board axes along the camera's: printed side towards A
        p = np.array([rng.uniform(-120, 120), rng.uniform(-80, 80), rng.uniform(1300, 1700)])
        t = p - R @ center
        view_R.append(R)
        view_t.append(t)
        for ci, cam in enumerate(cams):
            uv = cam.project(BOARD.object_points @ R.T + t)
            uv = uv + rng.normal(0, noise, uv.shape)
            obs.append(Observation(ci, v, np.arange(BOARD.n_corners), uv))
    return cams, np.array(view_R), np.array(view_t), obs


def _perturb(cams, view_R, view_t, rng, *, pose=True):
    out = []
    for i, c in enumerate(cams):
        K = c.K.copy()
        K[0, 0] *= 1.01
        K[1, 1] *= 0.99
        K[0, 2] += 3
        K[1, 2] -= 2
        dist = c.dist * 0.5
        R, t = c.R, c.t
        if pose and i > 0:
            R = rodrigues_to_matrix(rng.normal(0, 0.01, 3)) @ R
            t = t + rng.normal(0, 20, 3)
        out.append(Camera(c.name, K, dist, R, t, c.size))
    vR = np.array([rodrigues_to_matrix(rng.normal(0, 0.01, 3)) @ R for R in view_R])
    vt = view_t + rng.normal(0, 10, view_t.shape)
    return out, vR, vt


@pytest.mark.parametrize("mode", ["full", "fix_k3", "pinhole"])
def test_jacobian_matches_finite_differences(mode):
    rng = np.random.default_rng(1)
    cams, vR, vt, obs = _scene(rng, n_views=3)
    problem = BundleProblem(cams, vR, vt, obs, BOARD.object_points, intrinsics=mode,
                            fixed_poses={0})
    x = problem.x0 + rng.normal(0, 1e-3, problem.n_params)
    J = problem.jacobian(x).toarray()
    num = np.empty_like(J)
    for j in range(problem.n_params):
        h = 1e-4 * max(1.0, abs(x[j]))
        e = np.zeros_like(x)
        e[j] = h
        num[:, j] = (problem.residuals(x + e) - problem.residuals(x - e)) / (2 * h)
    scale = np.abs(num).max(axis=0) + 1e-9
    assert np.max(np.abs(J - num) / scale) < 1e-5
    # The sparsity pattern is the true one: no dependence is left out.
    assert np.all(J[np.abs(num) > 1e-7 * scale] != 0)


def test_recovers_truth_from_perturbed_start():
    rng = np.random.default_rng(2)
    cams, vR, vt, obs = _scene(rng)
    start, sR, st = _perturb(cams, vR, vt, rng)
    res = bundle_adjust(start, sR, st, obs, BOARD.object_points, intrinsics="full",
                        fixed_poses={0}, loss="linear")
    assert res.success
    assert res.rms() < 1e-6
    for est, true in zip(res.cameras, cams):
        np.testing.assert_allclose(est.K, true.K, rtol=1e-7)
        np.testing.assert_allclose(est.dist, true.dist, atol=1e-7)
        np.testing.assert_allclose(est.center, true.center, atol=1e-4)
        assert rotation_angle_deg(est.R, true.R) < 1e-6
    np.testing.assert_allclose(res.view_t, vt, atol=1e-4)


def test_block_preconditioner_path_agrees(monkeypatch):
    rng = np.random.default_rng(3)
    cams, vR, vt, obs = _scene(rng, noise=0.1)
    start, sR, st = _perturb(cams, vR, vt, rng)
    dense = bundle_adjust(start, sR, st, obs, BOARD.object_points, fixed_poses={0})
    monkeypatch.setattr(bundle, "DENSE_PRECONDITIONER_MAX", 0)
    block = bundle_adjust(start, sR, st, obs, BOARD.object_points, fixed_poses={0},
                          max_evaluations=1000)
    assert dense.success and block.success
    assert abs(dense.rms() - block.rms()) < 1e-6
    np.testing.assert_allclose(block.cameras[1].K, dense.cameras[1].K, rtol=1e-6)


def test_error_tied_to_noise():
    """With 0.1 px noise the fit's RMS is close to 0.1 px (a bit less: the
    parameters absorb some of it) and the cameras are close to the truth."""
    rng = np.random.default_rng(4)
    cams, vR, vt, obs = _scene(rng, n_views=10, noise=0.1)
    start, sR, st = _perturb(cams, vR, vt, rng)
    res = bundle_adjust(start, sR, st, obs, BOARD.object_points, fixed_poses={0},
                        intrinsics="fix_k3", loss="linear")
    n_obs = sum(2 * len(o.ids) for o in obs)
    dof = n_obs - (8 * 2 + 6 + 6 * 10)
    expected = 0.1 * np.sqrt(2 * dof / n_obs)  # RMS of 2-D residuals
    assert 0.85 * expected < res.rms() < 1.15 * expected
    assert abs(res.cameras[1].fx / cams[1].fx - 1) < 5e-3
    assert np.linalg.norm(res.cameras[1].center - cams[1].center) < 15.0


def test_robust_loss_resists_an_outlier():
    """One mis-detected corner barely moves the robust (Huber) solution away
    from the outlier-free one, and moves the plain least-squares one more."""
    rng = np.random.default_rng(5)
    cams, vR, vt, obs = _scene(rng, n_views=12, noise=0.05)
    start, sR, st = _perturb(cams, vR, vt, rng)
    kw = dict(fixed_poses={0}, intrinsics="fix_k3")
    clean = bundle_adjust(start, sR, st, obs, BOARD.object_points, loss="linear", **kw)
    bad = obs[3]
    uv = bad.uv.copy()
    uv[7] += [25.0, -30.0]
    obs[3] = Observation(bad.camera, bad.view, bad.ids, uv)
    shift = {}
    for loss in ("linear", "huber"):
        res = bundle_adjust(start, sR, st, obs, BOARD.object_points, loss=loss, **kw)
        shift[loss] = np.linalg.norm(res.cameras[1].center - clean.cameras[1].center)
        if loss == "huber":  # the outlier keeps its large residual
            assert np.linalg.norm(res.residuals[3][7]) > 30
    assert shift["huber"] < 0.2 * shift["linear"]


def test_pinhole_mode_has_one_focal_and_no_distortion():
    rng = np.random.default_rng(6)
    cams, vR, vt, obs = _scene(rng, distortion=False)
    cams = [Camera(c.name, np.diag([c.fx, c.fx, 1.0]) + np.array([[0, 0, c.cx], [0, 0, c.cy],
                                                                   [0, 0, 0]]),
                   np.zeros(5), c.R, c.t, c.size) for c in cams]
    # re-observe with square pixels
    obs = [Observation(o.camera, o.view, o.ids,
                       cams[o.camera].project(BOARD.object_points @ vR[o.view].T + vt[o.view]))
           for o in obs]
    start, sR, st = _perturb(cams, vR, vt, rng)
    res = bundle_adjust(start, sR, st, obs, BOARD.object_points, intrinsics="pinhole",
                        fixed_poses={0}, loss="linear")
    for est, true in zip(res.cameras, cams):
        assert est.fx == est.fy
        assert not np.any(est.dist)
        assert abs(est.fx - true.fx) < 1e-4
    assert res.rms() < 1e-6


def test_fixed_poses_do_not_move_and_gauge_is_fixed():
    rng = np.random.default_rng(7)
    cams, vR, vt, obs = _scene(rng, noise=0.05)
    start, sR, st = _perturb(cams, vR, vt, rng)
    res = bundle_adjust(start, sR, st, obs, BOARD.object_points, fixed_poses={0})
    np.testing.assert_array_equal(res.cameras[0].R, start[0].R)
    np.testing.assert_array_equal(res.cameras[0].t, start[0].t)
    # relative pose of the two cameras is what was observed
    R01, t01 = compose(res.cameras[1].R, res.cameras[1].t, *invert(res.cameras[0].R,
                                                                    res.cameras[0].t))
    assert rotation_angle_deg(R01, cams[1].R) < 1.0


def test_rejects_bad_arguments():
    rng = np.random.default_rng(8)
    cams, vR, vt, obs = _scene(rng, n_views=2)
    with pytest.raises(ValueError):
        bundle_adjust(cams, vR, vt, obs, BOARD.object_points, loss="l3")
    with pytest.raises(ValueError):
        bundle_adjust(cams, vR, vt, obs, BOARD.object_points, intrinsics="magic")
    with pytest.raises(ValueError):
        bundle_adjust(cams, vR, vt, [], BOARD.object_points)
