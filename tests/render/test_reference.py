"""The reference ray caster against analytic and independent answers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hiatrack.body import PART_NAMES, SuperQuadric, default_model, rest_pose
from hiatrack.camera import Camera
from hiatrack.errors import HiatrackError
from hiatrack.render.reference import raycast, sample_positions
from hiatrack.synth.rig import RigSpec, corner_rig

HEAD_RADIUS = 100.0


@pytest.fixture(scope="module")
def model():
    return default_model()


@pytest.fixture(scope="module")
def sphere_model(model):
    """The default model with a spherical head (e1 = e2 = 1, a1 = a2 = a3)."""
    shapes = dict(model.shapes)
    shapes["head"] = SuperQuadric(1.0, HEAD_RADIUS, HEAD_RADIUS, HEAD_RADIUS, 1.0, 1.0)
    return dataclasses.replace(model, shapes=shapes)


def _arms_out(model):
    pose = rest_pose((0.0, 0.0, model.standing_root_z()))
    pose[6] = 90.0   # l_shoulder_elevation: raised sideways
    pose[10] = 90.0
    pose[13] = 30.0  # r_elbow_flexion
    return pose


def _close_camera(target, *, k1=-0.3):
    K = np.array([[300.0, 0, 79.5], [0, 300.0, 59.5], [0, 0, 1]])
    return Camera.look_at("CLOSE", K, [k1, 0.05, 1e-3, -1e-3, 0.0],
                          np.asarray(target) + [700.0, 150.0, 100.0], target, size=(160, 120))


def test_sphere_matches_analytic_intersection(sphere_model):
    pose = rest_pose((0.0, 0.0, sphere_model.standing_root_z()))
    kin = sphere_model.forward_kinematics(pose)
    centre = kin.centers[0]
    cam = _close_camera(centre)
    hits = raycast([(sphere_model, pose)], cam, supersample=2, tolerance_mm=0.01)
    origins, dirs = cam.rays(sample_positions(cam.size, 2))
    # |o + t d - c|^2 = r^2, |d| = 1.
    oc = origins - centre
    b = np.sum(oc * dirs, axis=-1)
    disc = b * b - (np.sum(oc * oc, axis=-1) - HEAD_RADIUS ** 2)
    t_sphere = np.where(disc >= 0, -b - np.sqrt(np.maximum(disc, 0)), np.inf)
    depth_sphere = t_sphere * (dirs @ cam.R.T)[..., 2]
    on_head = hits.part == 0
    assert on_head.sum() > 2000
    # Every head sample is a sphere hit at the analytic depth.
    assert np.all(disc[on_head] > -1e-6 * HEAD_RADIUS ** 2)
    np.testing.assert_allclose(hits.depth[on_head], depth_sphere[on_head], atol=0.02)
    # Every sphere hit is the head, or something nearer hides it.
    sphere_hit = disc > 1e-6 * HEAD_RADIUS ** 2
    not_head = sphere_hit & ~on_head
    assert np.all(hits.depth[not_head] < depth_sphere[not_head])
    assert not_head.sum() < 0.05 * sphere_hit.sum()


@pytest.fixture(scope="module")
def distorted_hits(model):
    pose = _arms_out(model)
    rig = corner_rig(RigSpec(size=(160, 120)), rng=np.random.default_rng(0))
    cam = rig.cameras[0]
    assert abs(cam.dist[0]) > 0.05
    return model, pose, cam, raycast([(model, pose)], cam)


def test_hits_lie_on_surface_at_their_depth(distorted_hits):
    model, pose, cam, hits = distorted_hits
    kin = model.forward_kinematics(pose)
    fg = hits.part >= 0
    assert fg.sum() > 1000
    assert np.all((hits.person >= 0) == fg)
    assert np.all(np.isinf(hits.depth[~fg]))
    assert np.all(hits.normal_world[~fg] == 0) and np.all(hits.point_part[~fg] == 0)
    rows, cols = np.nonzero(fg)
    parts = hits.part[rows, cols]
    p_part = hits.point_part[rows, cols]
    p_world = np.einsum("nij,nj->ni", kin.rotations[parts], p_part) + kin.centers[parts]
    # Depth is the camera-frame z of the hit, and the hit lies on the pixel's ray.
    np.testing.assert_allclose(cam.world_to_camera(p_world)[:, 2], hits.depth[rows, cols],
                               rtol=0, atol=1e-6)
    px = sample_positions(cam.size)[rows, cols]
    np.testing.assert_allclose(cam.project(p_world), px, atol=1e-6)
    # On the surface: F = 1 within the tolerance (0.05 mm along the ray).
    _, dirs = cam.rays(px)
    for k, shape in enumerate(model.part_shapes):
        m = parts == k
        if not np.any(m):
            continue
        F = shape.inside_outside(p_part[m])
        assert np.max(np.abs(F - 1)) < 0.01, PART_NAMES[k]
        d_part = np.einsum("nji,nj->ni", kin.rotations[parts[m]], dirs[m])
        before = shape.inside_outside(p_part[m] - 0.03 * d_part)
        after = shape.inside_outside(p_part[m] + 0.03 * d_part)
        assert np.all(before >= 1.0) and np.all(after <= 1.0), PART_NAMES[k]


def test_normals_are_the_gradient(distorted_hits):
    model, pose, cam, hits = distorted_hits
    kin = model.forward_kinematics(pose)
    rows, cols = np.nonzero(hits.part >= 0)
    parts = hits.part[rows, cols]
    p_part = hits.point_part[rows, cols]
    normals = hits.normal_world[rows, cols]
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    h = 1e-4
    angles = []
    for k, shape in enumerate(model.part_shapes):
        m = parts == k
        if not np.any(m):
            continue
        grad = np.stack([(shape.inside_outside(p_part[m] + h * e)
                          - shape.inside_outside(p_part[m] - h * e)) / (2 * h)
                         for e in np.eye(3)], axis=1)
        g_world = grad @ kin.rotations[k].T
        g_world /= np.linalg.norm(g_world, axis=1, keepdims=True)
        cos = np.sum(g_world * normals[m], axis=1)
        angles.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    angles = np.concatenate(angles)
    assert np.quantile(angles, 0.99) < 0.5
    # Visible surfaces face the camera.
    _, dirs = cam.rays(sample_positions(cam.size)[rows, cols])
    assert np.mean(np.sum(normals * dirs, axis=1) < 1e-3) > 0.999


def test_known_pixels_get_the_right_part(model):
    pose = _arms_out(model)
    kin = model.forward_kinematics(pose)
    rig = corner_rig(RigSpec(size=(320, 240)), rng=np.random.default_rng(1))
    for cam in rig:
        hits = raycast([(model, pose)], cam)
        for part in ("head", "l_lower_arm", "r_lower_arm"):
            k = PART_NAMES.index(part)
            x, y = np.round(cam.project(kin.centers[k])).astype(int)
            assert hits.labels[y, x] == k + 1, (cam.name, part)
        assert hits.labels.dtype == np.uint8
        assert set(np.unique(hits.labels)) <= set(range(len(PART_NAMES) + 1))


def _mesh_silhouette(model, pose, cam, scale=8, *, distort=True):
    """Silhouette area (pixels) of the fine mesh projected with Camera.project,
    rasterized at ``scale`` times the resolution."""
    import cv2

    vertices, faces, _ = model.mesh_arrays(pose, 41, 64)
    if not distort:
        cam = dataclasses.replace(cam, dist=np.zeros(5))
    px = cam.project(vertices)
    w, h = cam.size
    canvas = np.zeros((h * scale, w * scale), np.uint8)
    pts = np.round((px + 0.5) * scale * 16 - 8).astype(np.int32)  # pixel-corner origin
    for tri in pts[faces]:
        cv2.fillConvexPoly(canvas, tri, 1, lineType=cv2.LINE_8, shift=4)
    return canvas.sum() / scale ** 2


def test_distorted_silhouette_area_matches_projection(model):
    pose = _arms_out(model)
    kin = model.forward_kinematics(pose)
    # Put the body off-centre in a strongly distorted close camera.
    target = kin.centers[2] + [0.0, 600.0, 300.0]
    K = np.array([[250.0, 0, 79.5], [0, 250.0, 59.5], [0, 0, 1]])
    cam = Camera.look_at("WIDE", K, [-0.35, 0.1, 0.0, 0.0, 0.0],
                         kin.centers[2] + [2600.0, 300.0, 200.0], target, size=(160, 120))
    hits = raycast([(model, pose)], cam)
    area = float((hits.part >= 0).sum())
    area_mesh = _mesh_silhouette(model, pose, cam)
    area_pinhole = _mesh_silhouette(model, pose, cam, distort=False)
    assert abs(area / area_mesh - 1) < 0.015
    assert abs(area_pinhole / area_mesh - 1) > 0.04  # the test can tell distortion apart


def test_two_people_nearest_wins(model):
    a = _arms_out(model)
    b = a.copy()
    b[0] += 600.0
    cam = corner_rig(RigSpec(size=(160, 120))).cameras[0]
    both = raycast([(model, a), (model, b)], cam)
    one = raycast([(model, a)], cam)
    two = raycast([(model, b)], cam)
    assert set(np.unique(both.person)) == {-1, 0, 1}
    np.testing.assert_array_equal(both.depth, np.minimum(one.depth, two.depth))
    first = one.depth <= two.depth
    np.testing.assert_array_equal(both.part[first], one.part[first])
    np.testing.assert_array_equal(both.part[~first], two.part[~first])


def test_supersample_positions_and_errors(model):
    pts = sample_positions((3, 2), 2)
    assert pts.shape == (4, 6, 2)
    np.testing.assert_allclose(pts[0, 0], [-0.25, -0.25])
    np.testing.assert_allclose(pts[3, 5], [2.25, 1.25])
    cam = corner_rig(RigSpec(size=(40, 30))).cameras[0]
    with pytest.raises(HiatrackError):
        raycast([(model, np.zeros(5))], cam)
    with pytest.raises(HiatrackError):
        raycast([(model, rest_pose())], cam, supersample=0)
