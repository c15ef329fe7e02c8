"""Initial depths from the warped head model (``--init-model``,
:mod:`hiatrack.head.prior`) against analytic ray casts and the synthetic
head's truth; the EKF's per-feature initial depth stds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.head.prior import model_feature_depths, ray_mesh_depths, with_model_depths
from hiatrack.head.shape import generic_head_mesh
from hiatrack.head.warp import warp_to_frontal
from hiatrack.sfm.ekf import N_MOTION, EkfConfig, HeadEkf, initial_state
from hiatrack.synth.head import HeadSequenceSpec, synthesize_head_sequence


def test_ray_cast_matches_a_sphere():
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=4, radius=100.0)
    centre = np.array([10.0, -5.0, 1300.0])
    rng = np.random.default_rng(0)
    rays = np.column_stack([rng.uniform(-0.1, 0.1, (200, 2)), np.ones(200)])
    got = ray_mesh_depths(sphere.vertices + centre, sphere.faces, rays)
    # the near intersection of each ray with the exact sphere
    a = np.sum(rays ** 2, axis=1)
    b = -2.0 * rays @ centre
    c = centre @ centre - 100.0 ** 2
    disc = b * b - 4 * a * c
    # the ray's distance from the centre: clear of the rim, where facets decide
    unit = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    miss = np.linalg.norm(centre - (unit @ centre)[:, None] * unit, axis=1)
    inside, outside = miss < 95.0, miss > 100.0
    assert inside.sum() > 50 and outside.sum() > 50
    want = (-b - np.sqrt(np.where(inside, disc, 0.0))) / (2 * a)
    # inscribed facets: the hit is behind the sphere by at most the sagitta
    err = got[inside] - want[inside]
    assert np.all(err > -1e-9) and np.all(err < 0.5)
    assert np.all(np.isnan(got[outside]))


def test_ray_cast_nearest_hit_and_misses():
    tri = np.array([[-1.0, -1.0, 0.0], [2.0, -1.0, 0.0], [-1.0, 2.0, 0.0]])
    V = np.concatenate([tri * 100 + [0, 0, 1200.0], tri * 100 + [0, 0, 1000.0],
                        tri * 100 + [0, 0, -500.0]])
    F = np.arange(9).reshape(3, 3)
    rays = np.array([[0.0, 0.0, 1.0], [0.05, 0.02, 1.0], [1.0, 1.0, 1.0]])
    np.testing.assert_allclose(ray_mesh_depths(V, F, rays)[:2], [1000.0, 1000.0])
    assert np.isnan(ray_mesh_depths(V, F, rays)[2])  # off every triangle
    # the triangle behind the camera never counts
    assert np.isnan(ray_mesh_depths(V[6:], F[:1], rays[:1])[0])
    # many rays in blocks agree with one at a time
    many = np.column_stack([np.linspace(-0.2, 0.2, 150), np.zeros(150), np.ones(150)])
    np.testing.assert_array_equal(ray_mesh_depths(V, F, many),
                                  [ray_mesh_depths(V, F, r[None])[0] for r in many])
    with pytest.raises(HiatrackError, match="rays must be"):
        ray_mesh_depths(V, F, rays[:, :2])
    with pytest.raises(HiatrackError, match="vertices"):
        ray_mesh_depths(V[:, :2], F, rays)


@pytest.fixture(scope="module")
def frontal_sequence():
    spec = HeadSequenceSpec(frames=21, yaw_start_deg=-30, yaw_end_deg=30, noise_px=0.0)
    seq = synthesize_head_sequence(spec, np.random.default_rng(0), outlines=False)
    k = seq.frontal_frame
    mesh = warp_to_frontal(generic_head_mesh(), seq.frontal_landmarks(), spec.focal_px,
                           spec.principal_point, spec.distance_mm).mesh
    return seq, k, mesh


def test_model_depths_follow_the_subjects_relief(frontal_sequence):
    seq, k, mesh = frontal_sequence
    uv = seq.uv[k] - seq.spec.principal_point
    seen = np.all(np.isfinite(uv), axis=1)
    depth = model_feature_depths(mesh.vertices, mesh.faces, uv, seq.spec.focal_px)
    true = seq.depth()[k]
    assert np.all(np.isfinite(depth[seen])) and np.all(np.isnan(depth[~seen]))
    fixed = 3
    config = EkfConfig(focal_px=seq.spec.focal_px, fixed_feature=fixed,
                       fixed_depth_mm=float(true[fixed]), init_depth_mm=1250.0,
                       feature_depths_mm=((0, 1234.0),))
    out, n_set = with_model_depths(config, mesh.vertices, mesh.faces, uv, 10.0,
                                   seq.spec.distance_mm)
    given = dict(out.feature_depths_mm)
    stds = dict(out.feature_depth_stds_mm)
    # every seen feature but the fixed one and the one given explicitly
    assert n_set == seen.sum() - 2 and set(stds) == set(given) - {0}
    assert given[0] == 1234.0 and fixed not in given
    assert set(stds.values()) == {10.0}
    # the generic model, warped, gives the subject's relief (relative to the
    # fixed eye corner) to within about a centimetre; the flat guess does not
    rel = np.array([given[i] - true[i] for i in stds])
    assert np.max(np.abs(rel)) < 15.0 and np.sqrt(np.mean(rel ** 2)) < 8.0
    guess = np.array([1250.0 - true[i] for i in stds])
    assert np.sqrt(np.mean(guess ** 2)) > 2 * np.sqrt(np.mean(rel ** 2))
    # the model scaled about the camera centre to put the fixed feature at
    # its depth: every depth and the centre's (the model's Z0) by one factor
    scale = true[fixed] / depth[fixed]
    for i in stds:
        assert given[i] == pytest.approx(depth[i] * scale)
    assert out.centre_depth_mm == pytest.approx(seq.spec.distance_mm * scale)
    assert abs(out.centre_depth_mm - seq.translation[k][2]) < 15.0
    # an explicit centre depth stays
    kept, _ = with_model_depths(dataclasses.replace(config, centre_depth_mm=1290.0),
                                mesh.vertices, mesh.faces, uv, 10.0, seq.spec.distance_mm)
    assert kept.centre_depth_mm == 1290.0


def test_model_depths_errors(frontal_sequence):
    seq, k, mesh = frontal_sequence
    uv = seq.uv[k] - seq.spec.principal_point
    config = EkfConfig(focal_px=seq.spec.focal_px, fixed_feature=3, fixed_depth_mm=1240.0)
    far = uv.copy()
    far[3] = (700.0, 0.0)  # the fixed feature's ray passes beside the head
    with pytest.raises(HiatrackError, match="fixed feature's first-frame ray misses"):
        with_model_depths(config, mesh.vertices, mesh.faces, far, 10.0)
    for bad in (0.0, np.inf, np.nan):
        with pytest.raises(HiatrackError, match="std must be positive and finite"):
            with_model_depths(config, mesh.vertices, mesh.faces, uv, bad)
    with pytest.raises(HiatrackError, match="uv must be"):
        model_feature_depths(mesh.vertices, mesh.faces, uv[:, :1], 1700.0)


def test_per_feature_depth_std_sets_the_initial_covariance():
    uv = np.array([[0.0, 0.0], [10.0, 5.0], [-8.0, 3.0], [4.0, -6.0], [np.nan, np.nan]])
    seen = np.all(np.isfinite(uv), axis=1)
    config = EkfConfig(focal_px=1700.0, fixed_feature=0, fixed_depth_mm=1240.0,
                       alpha_std_mm=100.0, feature_depths_mm=((1, 1230.0), (4, 1260.0)),
                       feature_depth_stds_mm=((1, 7.0), (4, 3.0)))
    state, _, _ = initial_state(uv, seen, config)
    var = np.diag(state.P)[N_MOTION:N_MOTION + 5]
    np.testing.assert_allclose(var, [0.0, 49.0, 1e4, 1e4, 9.0])
    assert state.x[N_MOTION + 1] == pytest.approx(1230.0 - 1700.0)
    depth, std = config.initial_depths(np.array([4, 2]))
    np.testing.assert_array_equal(depth, [1260.0, 1240.0])
    np.testing.assert_array_equal(std, [3.0, 100.0])
    # a feature first seen later starts with its own std too
    filt = HeadEkf.start(uv, seen, config)
    filt.anchor(np.array([4]), np.array([[2.0, 2.0]]), *config.initial_depths(np.array([4])))
    j = N_MOTION + 4
    assert filt.state.P[j, j] == pytest.approx(9.0)
    assert filt.state.x[j] == pytest.approx(1260.0 - 1700.0)
    for bad in (0.0, np.inf):
        with pytest.raises(HiatrackError, match="initial depth std of feature 1"):
            EkfConfig(focal_px=1700.0, fixed_feature=0, fixed_depth_mm=1240.0,
                      feature_depth_stds_mm=((1, bad),))
