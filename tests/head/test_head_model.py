"""The generic head mesh, the frontal warp (§5.3) and the attachment points
(§5.3, Figures 5.7-5.8) against known answers."""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.head.attach import attachment_mesh, attachment_points, occluding_vertices
from hiatrack.head.shape import LANDMARKS, HeadShape, generic_head_mesh, head_mesh
from hiatrack.head.warp import barycentric, warp_to_frontal
from hiatrack.synth.head import HeadSequenceSpec, synthesize_head_sequence


def test_generic_mesh_is_closed_outward_and_named():
    import trimesh

    mesh = generic_head_mesh()
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    assert tm.is_watertight and tm.volume > 0  # outward faces
    assert set(mesh.landmarks) == set(LANDMARKS)
    shape = HeadShape()
    for name, (la, lo) in LANDMARKS.items():
        np.testing.assert_allclose(mesh.vertices[mesh.landmarks[name]], shape.surface(la, lo))
    lm = mesh.landmark_points()
    assert lm["r_eye_outer"][0] < lm["r_eye_inner"][0] < 0 < lm["l_eye_inner"][0]
    assert lm["top"][1] < lm["r_eye_outer"][1] < lm["r_nostril"][1] < lm["r_mouth"][1] \
        < lm["chin"][1]
    # deterministic
    np.testing.assert_array_equal(generic_head_mesh().vertices, mesh.vertices)


def test_normals_point_outward_and_match_mesh():
    shape = HeadShape()
    lat, lon = np.meshgrid(np.linspace(-80, 80, 9), np.linspace(-170, 170, 12))
    n = shape.normals(lat, lon)
    p = shape.surface(lat, lon)
    assert np.all(np.sum(n * p, axis=-1) > 0)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0)


def test_barycentric_brute_force():
    rng = np.random.default_rng(0)
    tri = rng.uniform(-5, 5, (4, 3, 2))
    pts = rng.uniform(-5, 5, (7, 2))
    lam = barycentric(pts, tri)
    np.testing.assert_allclose(lam.sum(-1), 1.0)
    np.testing.assert_allclose(np.einsum("mkc,kcd->mkd", lam, tri),
                               np.broadcast_to(pts[:, None], (7, 4, 2)), atol=1e-12)


def _frontal_landmarks(mesh, f, pp, t):
    pts = {k: mesh.vertices[i] + t for k, i in mesh.landmarks.items()}
    return {k: f * p[:2] / p[2] + pp for k, p in pts.items()}


def test_warp_of_own_projection_is_exact_at_the_landmarks():
    """Warping the generic model to the landmarks of its own frontal image at
    depth Z0 puts every landmark's XY onto its back-projection at Z0, maps
    non-landmark vertices affinely inside each triangle, and scales Z by the
    eye-distance ratio."""
    mesh = generic_head_mesh()
    f, pp, z0 = 1700.0, np.array([379.5, 241.5]), 1300.0
    lm = _frontal_landmarks(mesh, f, pp, np.array([0.0, 0.0, z0]))
    out = warp_to_frontal(mesh, lm, f, pp, z0)
    for name, i in mesh.landmarks.items():
        np.testing.assert_allclose(out.mesh.vertices[i, :2], (lm[name] - pp) * z0 / f,
                                   atol=1e-9)
    assert out.z_scale > 0.9
    # a pure scaling of the image landmarks about the principal point scales XY
    lm2 = {k: pp + 1.1 * (v - pp) for k, v in lm.items()}
    out2 = warp_to_frontal(mesh, lm2, f, pp, z0)
    np.testing.assert_allclose(out2.mesh.vertices[:, :2], 1.1 * out.mesh.vertices[:, :2],
                               atol=1e-9)
    np.testing.assert_allclose(out2.z_scale, 1.1 * out.z_scale)
    with pytest.raises(HiatrackError, match="eye corners"):
        warp_to_frontal(mesh, {k: v for k, v in lm.items() if k != "l_eye_inner"}, f, pp, z0)


def test_attachment_points_lie_on_the_true_head():
    """With the true head as the model and the true motion, the attachment
    points lie on the head's surface (within the mesh and outline
    discretization)."""
    from scipy.spatial import cKDTree

    spec = HeadSequenceSpec(frames=6, yaw_start_deg=-40, yaw_end_deg=40, focal_px=1700.0)
    seq = synthesize_head_sequence(spec, np.random.default_rng(0))
    rim = occluding_vertices(seq.mesh, seq.rotation[0], seq.translation[0])
    assert 50 < len(rim) < len(seq.mesh.vertices) // 4
    att = attachment_points(seq.mesh, seq.rotation, seq.translation, list(seq.outlines),
                            spec.focal_px, spec.principal_point)
    dense = head_mesh(spec.shape, 120, 180).vertices
    d, _ = cKDTree(dense).query(att.points_head)
    assert len(att.points_head) > 6 * 100
    assert np.median(d) < 2.0 and np.percentile(d, 95) < 5.0
    v, f = attachment_mesh(att, samples=24)
    assert v.shape == (6 * 24, 3) and f.shape == (5 * 24 * 2, 3)
