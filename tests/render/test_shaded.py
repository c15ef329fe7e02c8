"""The shaded pyrender overlay: the OpenCV <-> OpenGL camera conversion
checked against ``Camera.project`` (silhouettes, part colours, depth), the
lens-distortion warp, compositing, and the error when OpenGL is missing.

The rendering tests skip only when pyrender / EGL cannot start here (the
skip says why); the conversion formulas are also checked without OpenGL."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from hiatrack.body import default_model, pose_from_dict, rest_pose
from hiatrack.camera import Camera
from hiatrack.errors import HiatrackError
from hiatrack.render.overlay import PART_COLORS_RGB
from hiatrack.render.shaded import (
    EGL_HINT,
    ShadedRenderer,
    ShadedView,
    composite,
    opencv_to_opengl_pose,
    opengl_projection,
    opengl_to_opencv_pose,
)
from hiatrack.synth.rig import RigSpec, corner_rig

SIZE = (320, 240)
MODEL = default_model()


def _pose():
    """Standing, left arm raised sideways, right elbow bent, a step forward."""
    base = rest_pose((100.0, -50.0, MODEL.standing_root_z()))
    return pose_from_dict({"l_shoulder_elevation": 80, "r_elbow_flexion": 60,
                           "r_shoulder_elevation": 20, "r_shoulder_abduction": 90,
                           "l_hip_elevation": 25, "l_hip_abduction": 90,
                           "l_knee_flexion": 30, "torso_twist": 15}, base)


def _ideal_rig():
    return corner_rig(RigSpec(size=SIZE))


def _distorted_rig():
    return corner_rig(RigSpec(size=SIZE), rng=np.random.default_rng(7), distortion=True)


def _off_centre_camera():
    """A strongly distorted FRONT camera that sees the subject near its
    right edge, where the lens moves the silhouette by pixels."""
    cam = corner_rig(RigSpec(size=SIZE)).cameras[0]
    target = np.array([0.0, 0.0, 1000.0]) - 850.0 * cam.R[0]  # ~11 degrees to the left
    return Camera.look_at("OFF_CENTRE", cam.K, [-0.35, 0.12, 0.0, 0.0, 0.0], cam.center,
                          target, size=SIZE)


@pytest.fixture(scope="module")
def renderer():
    r = ShadedRenderer()
    try:
        r.render(MODEL, _pose(), _ideal_rig().cameras[0])
    except HiatrackError as exc:
        pytest.skip(f"pyrender / EGL cannot start here: {exc}")
    yield r
    r.delete()


# ---------------------------------------------------------------------------
# reference geometry (numpy only)
# ---------------------------------------------------------------------------
def _hull_union_mask(camera: Camera, pose) -> np.ndarray:
    """Pixels whose centre lies inside the convex hull of some part's
    projected mesh vertices: the silhouette of the (convex-part) mesh under
    OpenGL's pixel-centre rule."""
    import cv2

    w, h = camera.size
    vertices, faces, part_of_face = MODEL.mesh_arrays(pose)
    px = camera.project(vertices)
    ys, xs = np.mgrid[0:h, 0:w]
    mask = np.zeros((h, w), bool)
    for k in range(part_of_face.max() + 1):
        idx = np.unique(faces[part_of_face == k])
        pts = px[idx]
        hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(np.float64)
        inside = np.ones((h, w), bool)
        for a, b in zip(hull, np.roll(hull, -1, axis=0)):
            # cv2.convexHull returns a clockwise hull in image coordinates (y
            # down) — keep the side of each edge the hull's centroid is on
            c = pts.mean(axis=0)
            sign = np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
            inside &= sign * ((b[0] - a[0]) * (ys - a[1]) - (b[1] - a[1]) * (xs - a[0])) >= 0
        mask |= inside
    return mask


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


def _ray_depth(camera: Camera, pixels: np.ndarray, pose) -> np.ndarray:
    """Camera-frame z of the nearest mesh surface along each pixel's ray
    (brute-force Moller-Trumbore over every triangle); NaN where none."""
    vertices, faces, _ = MODEL.mesh_arrays(pose)
    origins, dirs = camera.rays(pixels.astype(np.float64))
    v0, v1, v2 = (vertices[faces[:, j]] for j in range(3))
    e1, e2 = v1 - v0, v2 - v0
    best = np.full(len(pixels), np.inf)
    for i in range(len(pixels)):
        o, d = origins[i], dirs[i]
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = o - v0
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        if hit.any():
            best[i] = t[hit].min()
    points = origins + best[:, None] * dirs
    z = camera.world_to_camera(np.where(np.isfinite(points), points, 0.0))[:, 2]
    return np.where(np.isfinite(best), z, np.nan)


# ---------------------------------------------------------------------------
# conversion formulas, no OpenGL needed
# ---------------------------------------------------------------------------
def test_opencv_opengl_pose_round_trip():
    for cam in _distorted_rig():
        pose = opencv_to_opengl_pose(cam.R, cam.t)
        assert np.allclose(pose[:3, 3], cam.center)
        assert np.isclose(np.linalg.det(pose[:3, :3]), 1.0)  # a rotation, not a mirror
        # OpenGL looks down -z: the camera's -z axis points at the room centre
        forward = -pose[:3, 2]
        to_target = np.array([0.0, 0.0, 1000.0]) - cam.center
        assert np.dot(forward, to_target / np.linalg.norm(to_target)) > 0.999
        # and its +y is up (image rows run down)
        assert pose[2, 1] > 0
        R, t = opengl_to_opencv_pose(pose)
        assert np.allclose(R, cam.R, atol=1e-12) and np.allclose(t, cam.t, atol=1e-9)


def test_opengl_projection_matches_camera_project():
    """pyrender's matrices (written out) put points where Camera.project
    does, given OpenGL's pixel centres at half-integers and rows flipped."""
    rng = np.random.default_rng(3)
    cam = corner_rig(RigSpec(size=SIZE), rng=rng, distortion=False).cameras[1]
    points = rng.uniform(-800, 800, (50, 3)) + [0, 0, 1000]
    V = np.linalg.inv(opencv_to_opengl_pose(cam.R, cam.t))
    P = opengl_projection(cam.K, cam.size, 100.0, 20000.0)
    clip = (P @ V @ np.c_[points, np.ones(len(points))].T).T
    ndc = clip[:, :3] / clip[:, 3:]
    w, h = cam.size
    window_x = (ndc[:, 0] + 1) * w / 2
    window_y_from_top = h - (ndc[:, 1] + 1) * h / 2
    px = np.stack([window_x - 0.5, window_y_from_top - 0.5], axis=1)
    assert np.allclose(px, cam.project(points), atol=1e-9)


def test_composite_blends_by_coverage():
    image = np.full((4, 5), 100, np.uint8)
    rgba = np.zeros((4, 5, 4), np.uint8)
    rgba[..., 0], rgba[..., 1], rgba[..., 2] = 200, 50, 0
    rgba[0, :, 3] = 255
    rgba[1, :, 3] = 128
    out = composite(image, ShadedView(rgba, np.zeros((4, 5), np.float32)))
    assert out.shape == (4, 5, 3)
    assert np.array_equal(out[0, 0], [0, 50, 200])  # BGR
    a = 128 / 255
    assert np.allclose(out[1, 0], np.rint([100 * (1 - a), 100 * (1 - a) + 50 * a,
                                           100 * (1 - a) + 200 * a]), atol=0.51)
    assert np.array_equal(out[2:], np.full((2, 5, 3), 100))
    half = composite(image, rgba, alpha=0.5)
    assert np.allclose(half[0, 0], [50, 75, 150], atol=0.51)
    with pytest.raises(HiatrackError, match="does not match"):
        composite(image[:3], rgba)
    with pytest.raises(HiatrackError, match="alpha"):
        composite(image, rgba, alpha=2)


# ---------------------------------------------------------------------------
# rendering
# ---------------------------------------------------------------------------
def test_silhouette_matches_projection_ideal_cameras(renderer):
    pose = _pose()
    for cam in _ideal_rig():
        view = renderer.render(MODEL, pose, cam, labels=True)
        assert view.rgba.shape == (SIZE[1], SIZE[0], 4) and view.labels.shape == view.depth.shape
        expected = _hull_union_mask(cam, pose)
        assert expected.sum() > 3000
        # unblended labels follow the pixel-centre rule: nearly exact (measured
        # >= 0.9999; a principal point half a pixel off gives 0.95-0.97)
        assert _iou(view.labels > 0, expected) > 0.995, cam.name
        # anti-aliased coverage >= 50 % (measured >= 0.985)
        assert _iou(view.mask, expected) > 0.98, cam.name
        assert np.array_equal(view.depth > 0, view.labels > 0)


def test_silhouette_matches_projection_distorted_cameras(renderer):
    pose = _pose()
    rig = _distorted_rig()
    assert all(np.abs(c.dist[0]) > 0.01 for c in rig)
    for cam in [*rig, _off_centre_camera()]:
        view = renderer.render(MODEL, pose, cam, labels=True)
        expected = _hull_union_mask(cam, pose)
        assert expected.sum() > 2000
        # labels come from the nearest ideal pixel (measured >= 0.982), coverage
        # is interpolated (measured >= 0.990)
        assert _iou(view.labels > 0, expected) > 0.97, cam.name
        assert _iou(view.mask, expected) > 0.985, cam.name
    # where the lens matters, ignoring it moves the silhouette visibly
    plain = renderer.render(MODEL, pose, cam, labels=True, distortion=False)
    assert _iou(plain.labels > 0, expected) < _iou(view.labels > 0, expected) - 0.05  # 0.83


def test_head_lands_on_head_pixels(renderer):
    pose = _pose()
    head = MODEL.forward_kinematics(pose).centers[0]
    chroma = _chroma(PART_COLORS_RGB)
    for rig in (_ideal_rig(), _distorted_rig()):
        for cam in rig:
            view = renderer.render(MODEL, pose, cam, labels=True)
            x, y = np.rint(cam.project(head)).astype(int)
            assert view.labels[y, x] == 1, cam.name
            patch = view.rgba[y - 1:y + 2, x - 1:x + 2, :3].reshape(-1, 3)
            assert np.all(np.argmax(_chroma(patch) @ chroma.T, axis=1) == 0), cam.name


def _chroma(rgb):
    rgb = np.asarray(rgb, np.float64)
    return rgb / np.linalg.norm(rgb, axis=-1, keepdims=True)


def test_each_part_is_shaded_in_its_colour(renderer):
    """Inside each part's label region the shaded colour is the part's own
    (closest in chromaticity among the palette)."""
    import cv2

    chroma = _chroma(PART_COLORS_RGB)
    cam = _ideal_rig().cameras[0]
    view = renderer.render(MODEL, _pose(), cam, labels=True)
    seen = 0
    for k in range(len(PART_COLORS_RGB)):
        inner = cv2.erode((view.labels == k + 1).astype(np.uint8), np.ones((3, 3), np.uint8))
        if inner.sum() < 5:
            continue
        seen += 1
        rgb = view.rgba[inner > 0, :3]
        nearest = np.argmax(_chroma(rgb) @ chroma.T, axis=1)
        assert np.mean(nearest == k) > 0.9, k
    assert seen >= 9


def test_depth_is_camera_z(renderer):
    import cv2

    pose = _pose()
    rng = np.random.default_rng(11)
    for rig, tol_median, tol_max in ((_ideal_rig(), 0.5, 2.0), (_distorted_rig(), 3.0, 25.0)):
        for cam in list(rig)[:2]:
            view = renderer.render(MODEL, pose, cam, labels=True)
            inner = cv2.erode((view.labels > 0).astype(np.uint8), np.ones((5, 5), np.uint8))
            ys, xs = np.nonzero(inner)
            pick = rng.choice(len(xs), 40, replace=False)
            pixels = np.stack([xs[pick], ys[pick]], axis=1)
            expected = _ray_depth(cam, pixels, pose)
            got = view.depth[pixels[:, 1], pixels[:, 0]].astype(np.float64)
            assert np.all(np.isfinite(expected))
            err = np.abs(got - expected)
            assert np.median(err) < tol_median and err.max() < tol_max, (cam.name, err.max())
            assert 3000 < np.median(got) < 6000  # mm: the subject is ~4.5 m away
        assert np.all(view.depth[view.labels == 0] == 0)


def test_overlay_and_reuse_after_delete(renderer):
    cam = _ideal_rig().cameras[0]
    grey = np.full((SIZE[1], SIZE[0]), 60, np.uint8)
    out = renderer.overlay(grey, MODEL, _pose(), cam, alpha=1.0)
    view = renderer.render(MODEL, _pose(), cam)
    assert out.shape == (SIZE[1], SIZE[0], 3)
    assert np.all(out[~view.mask & (view.rgba[..., 3] == 0)] == 60)
    assert np.array_equal(out[view.rgba[..., 3] == 255], view.bgr[view.rgba[..., 3] == 255])
    with pytest.raises(HiatrackError, match="image is 319x240"):
        renderer.overlay(grey[:, 1:], MODEL, _pose(), cam)
    renderer.delete()  # the renderer starts a new context on the next render
    again = renderer.render(MODEL, _pose(), cam)
    assert np.array_equal(again.rgba, view.rgba)


def test_camera_looking_away_renders_nothing(renderer):
    cam = _ideal_rig().cameras[0]
    away = Camera.look_at("AWAY", cam.K, cam.dist, cam.center, 2 * cam.center, size=SIZE)
    view = renderer.render(MODEL, _pose(), away, labels=True)
    assert not view.rgba.any() and not view.depth.any() and not view.labels.any()
    bad = _pose()
    bad[7] = np.nan
    with pytest.raises(HiatrackError, match="non-finite"):
        renderer.render(MODEL, bad, cam)


def test_missing_opengl_is_a_one_line_hiatrack_error():
    """With an OpenGL platform that cannot load, the renderer says what to install."""
    import importlib.util

    if importlib.util.find_spec("pyrender") is None:
        pytest.skip("pyrender is not installed")
    code = (
        "from hiatrack.body import default_model, rest_pose\n"
        "from hiatrack.synth.rig import RigSpec, corner_rig\n"
        "from hiatrack.render.shaded import ShadedRenderer\n"
        "from hiatrack.errors import HiatrackError\n"
        "cam = corner_rig(RigSpec(size=(32, 24))).cameras[0]\n"
        "try:\n"
        "    ShadedRenderer().render(default_model(), rest_pose(), cam)\n"
        "except HiatrackError as exc:\n"
        "    print('ERROR', exc)\n"
    )
    env = dict(os.environ, PYOPENGL_PLATFORM="no-such-platform")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("ERROR")]
    assert len(lines) == 1 and EGL_HINT in lines[0]
    assert "libgl1 libegl1" in lines[0]


def test_missing_pyrender_says_so(monkeypatch):
    from hiatrack.render import shaded

    monkeypatch.setitem(sys.modules, "pyrender", None)  # `import pyrender` now fails
    with pytest.raises(HiatrackError, match="needs pyrender: pip install pyrender"):
        shaded._import_pyrender()
    with pytest.raises(HiatrackError, match="needs pyrender"):
        ShadedRenderer().render(MODEL, _pose(), _ideal_rig().cameras[0])
