"""Robust major axes (§3.4, eq. 3.15) and their triangulation (§3.3)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import load_recording

from hiatrack.body.pose import JOINT_INDEX, PART_LABELS
from hiatrack.camera import Camera
from hiatrack.errors import HiatrackError
from hiatrack.imaging.axis import plain_axis, robust_axis, triangulate_axis

CENTER = np.array([200.0, 150.0])


def angle_between_deg(v, w) -> float:
    """Unsigned angle between two lines (directions of either sign), degrees."""
    v = np.asarray(v, float) / np.linalg.norm(v)
    w = np.asarray(w, float) / np.linalg.norm(w)
    return float(np.degrees(np.arccos(min(abs(v @ w), 1.0))))


def image_axis(angle_deg):
    """Unit direction (x, y) at ``angle_deg`` counter-clockwise from +x as
    the image is viewed (y down), and its normal."""
    th = np.radians(angle_deg)
    return np.array([np.cos(th), -np.sin(th)]), np.array([np.sin(th), np.cos(th)])


def noisy_ellipse(rng, n, a, b, angle_deg, noise_px):
    """n points uniform in an ellipse (half axes a, b px) about CENTER, plus
    Gaussian noise."""
    axis, normal = image_axis(angle_deg)
    r = np.sqrt(rng.uniform(size=n))
    phi = rng.uniform(0, 2 * np.pi, n)
    pts = CENTER + np.outer(a * r * np.cos(phi), axis) + np.outer(b * r * np.sin(phi), normal)
    return pts + rng.normal(scale=noise_px, size=pts.shape)


def arm(rng, n, angle_deg):
    """An arm sticking out sideways: a 10 x 50 px band perpendicular to the
    axis, 30 px above the centre, from 20 to 70 px off the axis."""
    axis, normal = image_axis(angle_deg)
    along = 30 + rng.uniform(-5, 5, n)
    across = rng.uniform(20, 70, n)
    return CENTER + np.outer(along, axis) + np.outer(across, normal)


@pytest.fixture(scope="module")
def body_and_arm():
    rng = np.random.default_rng(1)
    body = noisy_ellipse(rng, 5000, 80, 20, 60, 1.0)
    return body, np.concatenate([body, arm(rng, 500, 60)])


# -- robust_axis: known answers ------------------------------------------------
def test_noisy_ellipse_gives_its_axis(body_and_arm):
    body, _ = body_and_arm
    truth, _ = image_axis(60)
    fit = robust_axis(body, rng=0)
    assert fit.status == "ok" and fit.converged
    assert angle_between_deg(fit.direction, truth) < 0.5
    assert abs(fit.angle_deg - 60) < 0.5
    # the mean of 2000 of the points: about 40 / sqrt(2000) ~ 1 px along the axis
    assert np.linalg.norm(fit.center - CENTER) < 3.0
    # the segment spans the ellipse (80 px half axis, plus the noise)
    lo, hi = fit.endpoints()
    assert 150 < np.linalg.norm(hi - lo) < 170
    assert fit.distances(fit.endpoints()).max() < 1e-9


def test_arm_tilts_plain_pca_but_not_the_robust_axis(body_and_arm):
    _, pts = body_and_arm
    truth, normal = image_axis(60)
    plain = plain_axis(pts, rng=0)
    fit = robust_axis(pts, rng=0)
    plain_err = angle_between_deg(plain.direction, truth)
    robust_err = angle_between_deg(fit.direction, truth)
    print(f"\nellipse + arm: plain PCA {plain_err:.2f} deg, robust {robust_err:.2f} deg "
          f"after {fit.n_iterations} refits")
    assert plain_err > 3.0
    assert robust_err < 1.0
    # the arm points (20 px or more off the axis) are the ones removed
    sampled_arm = (fit.points - CENTER) @ normal > 25
    assert np.mean(~fit.inliers[sampled_arm]) > 0.95
    assert np.mean(fit.inliers[~sampled_arm]) > 0.9
    # Figure 3.7: the first iterate is plain PCA, the last the result
    np.testing.assert_array_equal(fit.iterates[0][0], plain.center)
    np.testing.assert_array_equal(fit.iterates[0][1], plain.direction)
    np.testing.assert_array_equal(fit.iterates[-1][1], fit.direction)
    assert len(fit.iterates) >= 3
    errs = [angle_between_deg(v, truth) for _, v in fit.iterates]
    assert errs[-1] < errs[0] / 5


def test_pca_direction_is_the_least_squares_line(body_and_arm):
    """Brute force: the direction minimizing the sum of squared perpendicular
    distances, found by scanning angles, is eq. 3.15's eigenvector."""
    _, pts = body_and_arm
    fit = plain_axis(pts, n_samples=None)
    d = pts - pts.mean(axis=0)
    angles = np.radians(np.arange(0, 180, 0.01))
    cost = [np.sum((d @ [-np.sin(a), np.cos(a)]) ** 2) for a in angles]
    best = angles[int(np.argmin(cost))]
    assert angle_between_deg(fit.direction, [np.cos(best), np.sin(best)]) < 0.01
    np.testing.assert_allclose(fit.center, pts.mean(axis=0), atol=1e-12)


def test_one_refit_follows_the_mean_plus_two_sigma_rule(body_and_arm):
    _, pts = body_and_arm
    fit = robust_axis(pts, rng=3, max_iterations=1)
    c, v = fit.iterates[0]
    d = np.abs((fit.points - c) @ np.array([-v[1], v[0]]))
    keep = d <= d.mean() + 2.0 * d.std()
    np.testing.assert_array_equal(fit.inliers, keep)
    ref = plain_axis(fit.points[keep], n_samples=None)
    np.testing.assert_allclose(fit.center, ref.center, atol=1e-12)
    np.testing.assert_allclose(fit.direction, ref.direction, atol=1e-12)
    assert len(fit.iterates) == 2 and not fit.converged


def test_final_fit_is_the_pca_of_its_inliers(body_and_arm):
    _, pts = body_and_arm
    fit = robust_axis(pts, rng=5)
    ref = plain_axis(fit.points[fit.inliers], n_samples=None)
    np.testing.assert_allclose(fit.center, ref.center, atol=1e-12)
    np.testing.assert_allclose(fit.direction, ref.direction, atol=1e-12)
    np.testing.assert_allclose(fit.eigenvalues, ref.eigenvalues, rtol=1e-12)


def test_tolerance_and_iteration_limit(body_and_arm):
    _, pts = body_and_arm
    loose = robust_axis(pts, rng=0, tolerance=1.0)
    assert loose.n_iterations == 1 and loose.converged
    capped = robust_axis(pts, rng=0, tolerance=0.0, max_iterations=2)
    assert capped.n_iterations <= 2
    assert plain_axis(pts, rng=0).n_iterations == 0
    assert not plain_axis(pts, rng=0).converged


def test_rasterized_mask_and_conventions():
    """A rasterized ellipse (pixel-centre rule) at 30 degrees; points from a
    mask are (col, row)."""
    rows, cols = np.mgrid[0:300, 0:400]
    axis, normal = image_axis(30)
    p = np.stack([cols - CENTER[0], rows - CENTER[1]], axis=-1)
    mask = (p @ axis / 60) ** 2 + (p @ normal / 15) ** 2 <= 1
    fit = robust_axis(mask, n_samples=None)
    assert fit.status == "ok"
    assert angle_between_deg(fit.direction, axis) < 0.1
    np.testing.assert_allclose(fit.center, CENTER, atol=1e-9)  # point symmetric
    assert fit.direction[1] < 0  # up in the image
    lo, hi = fit.endpoints()
    assert lo[1] > hi[1]  # row 0 is the lower end
    np.testing.assert_allclose(lo, CENTER - 60 * axis, atol=1.5)
    np.testing.assert_allclose(hi, CENTER + 60 * axis, atol=1.5)
    # the same points given as (x, y) give the same fit, sample for sample
    r, c = np.nonzero(mask)
    same = robust_axis(np.stack([c, r], axis=1).astype(float), rng=7)
    from_mask = robust_axis(mask, rng=7)
    np.testing.assert_array_equal(same.points, from_mask.points)
    np.testing.assert_array_equal(same.direction, from_mask.direction)
    # a downward-pointing eigenvector is flipped: the region upside down
    flipped = robust_axis(mask[::-1], n_samples=None)
    assert flipped.direction[1] < 0 and abs(flipped.angle_deg - 150) < 0.1


def test_horizontal_axis_points_to_plus_x():
    pts = np.stack([np.arange(50.0), np.full(50, 7.0)], axis=1)
    fit = robust_axis(pts)
    np.testing.assert_allclose(fit.direction, [1.0, 0.0], atol=1e-12)
    assert fit.angle_deg == 0.0 and fit.elongation == np.inf


def test_deterministic_with_a_seed(body_and_arm):
    _, pts = body_and_arm
    a = robust_axis(pts, rng=np.random.default_rng(11))
    b = robust_axis(pts, rng=np.random.default_rng(11))
    c = robust_axis(pts, rng=12)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.direction, b.direction)
    np.testing.assert_array_equal(a.inliers, b.inliers)
    assert not np.array_equal(a.points, c.points)  # another sample...
    assert angle_between_deg(a.direction, c.direction) < 1.0  # ...about the same axis
    np.testing.assert_array_equal(robust_axis(pts).direction, robust_axis(pts).direction)
    assert len(robust_axis(pts, n_samples=300, rng=0).points) == 300
    assert len(robust_axis(pts, n_samples=None).points) == len(pts)


# -- robust_axis: degenerate input ---------------------------------------------
@pytest.mark.parametrize("n", [0, 1, 2])
def test_too_few_points(n):
    fit = robust_axis(np.arange(2.0 * n).reshape(n, 2))
    assert fit.status == "too_few_points" and not fit.ok
    assert np.all(np.isnan(fit.direction)) and np.all(np.isnan(fit.endpoints()))
    assert fit.iterates == ()
    assert robust_axis(np.zeros((5, 5), bool)).status == "too_few_points"


def test_disc_has_no_major_axis():
    rows, cols = np.mgrid[0:100, 0:100]
    disc = (cols - 50) ** 2 + (rows - 50) ** 2 <= 30 ** 2
    for fit in (robust_axis(disc, n_samples=None), robust_axis(disc, rng=0),
                plain_axis(disc, rng=1)):
        assert fit.status == "degenerate"
        assert np.all(np.isnan(fit.direction))
        np.testing.assert_allclose(fit.center, [50, 50], atol=1.0)
    same = np.ones((10, 2)) * 4.0
    assert robust_axis(same).status == "degenerate"
    slightly = (cols - 50) ** 2 + ((rows - 50) * 1.05) ** 2 <= 30 ** 2
    assert robust_axis(slightly, n_samples=None).status == "degenerate"
    elongated = (cols - 50) ** 2 + ((rows - 50) * 1.3) ** 2 <= 30 ** 2
    fit = robust_axis(elongated, n_samples=None)
    assert fit.status == "ok" and angle_between_deg(fit.direction, [1, 0]) < 0.1


@pytest.mark.parametrize("bad, kwargs", [
    (np.zeros((4, 4, 2), bool), {}),
    (np.zeros((10, 3)), {}),
    (np.zeros((10, 10), np.uint8), {}),
    (np.array([[0.0, 1.0], [np.nan, 2.0], [3.0, 4.0]]), {}),
    (np.zeros((10, 2)), {"rng": "seed"}),
    (np.zeros((10, 2)), {"n_samples": 0}),
    (np.zeros((10, 2)), {"n_samples": 2.5}),
    (np.zeros((10, 2)), {"k_sigma": "2"}),
    (np.zeros((10, 2)), {"k_sigma": 0.0}),
    (np.zeros((10, 2)), {"max_iterations": -1}),
    (np.zeros((10, 2)), {"tolerance": -1.0}),
    (np.zeros((10, 2)), {"min_elongation": 0.5}),
])
def test_bad_input_is_an_error(bad, kwargs):
    with pytest.raises(HiatrackError):
        robust_axis(bad, **kwargs)


def test_result_is_read_only(body_and_arm):
    fit = robust_axis(body_and_arm[0])
    for a in (fit.center, fit.direction, fit.inliers, fit.points, fit.iterates[0][1]):
        with pytest.raises(ValueError):
            a[0] = 1


# -- triangulate_axis ----------------------------------------------------------
K = np.array([[800.0, 0, 319.5], [0, 800.0, 239.5], [0, 0, 1]])
DISTORTION = np.array([-0.25, 0.08, 0.001, -0.0005, 0.0])
SEGMENT = np.array([[100.0, -50.0, 300.0], [-80.0, 120.0, 1700.0]])  # mm, lower end first
TRUE_DIR = (SEGMENT[1] - SEGMENT[0]) / np.linalg.norm(SEGMENT[1] - SEGMENT[0])


def two_cameras(dist):
    a = Camera.look_at("A", K, dist, (2500.0, -300.0, 1000.0), (0.0, 0.0, 1000.0))
    b = Camera.look_at("B", K, dist, (300.0, 2600.0, 1100.0), (0.0, 0.0, 1000.0))
    return a, b


def line_distance(point, direction, x):
    return float(np.linalg.norm(np.cross(x - point, direction)))


@pytest.mark.parametrize("dist", [np.zeros(5), DISTORTION], ids=["pinhole", "distorted"])
def test_triangulation_is_exact_without_noise(dist):
    cam_a, cam_b = two_cameras(dist)
    seg_a, seg_b = cam_a.project(SEGMENT), cam_b.project(SEGMENT)
    if dist.any():  # the distortion is real: ignoring it gives another line
        assert np.abs(cam_a.undistort_pixels(seg_a) - seg_a).max() > 4
        pin_a, pin_b = (dataclasses.replace(c, dist=np.zeros(5)) for c in (cam_a, cam_b))
        wrong = triangulate_axis(pin_a, seg_a, pin_b, seg_b)
        assert np.abs(wrong.endpoints - SEGMENT).max() > 10.0
    axis = triangulate_axis(cam_a, seg_a, cam_b, seg_b)
    assert axis.status == "ok" and axis.ok
    length = np.linalg.norm(SEGMENT[1] - SEGMENT[0])
    np.testing.assert_allclose(axis.direction, TRUE_DIR, atol=1e-9)
    np.testing.assert_allclose(axis.endpoints, SEGMENT, atol=1e-6 * length)
    np.testing.assert_allclose(axis.point, SEGMENT.mean(axis=0), atol=1e-6 * length)
    assert axis.distances(SEGMENT).max() < 1e-6 * length
    assert 45 < axis.angle_deg <= 90
    # order of the rows and of the views does not matter
    other = triangulate_axis(cam_b, seg_b[::-1], cam_a, seg_a[::-1])
    np.testing.assert_allclose(other.direction, axis.direction, atol=1e-12)
    np.testing.assert_allclose(other.endpoints, axis.endpoints, atol=1e-6)
    np.testing.assert_allclose(other.angle_deg, axis.angle_deg, atol=1e-9)


def test_end_points_average_the_two_views():
    """View b sees a longer stretch of the same line (from 10 % below to 20 %
    above the segment): each 3-D end point is the mean of the two views'."""
    cam_a, cam_b = two_cameras(DISTORTION)
    longer = SEGMENT[0] + np.outer([-0.1, 1.2], SEGMENT[1] - SEGMENT[0])
    axis = triangulate_axis(cam_a, cam_a.project(SEGMENT), cam_b, cam_b.project(longer[::-1]))
    np.testing.assert_allclose(axis.endpoints, 0.5 * (SEGMENT + longer), atol=1e-6)
    np.testing.assert_allclose(axis.point, axis.endpoints.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(axis.length, 1.15 * np.linalg.norm(SEGMENT[1] - SEGMENT[0]))


def test_direction_points_up_and_horizontal_axis_to_plus_x():
    cam_a, cam_b = two_cameras(DISTORTION)
    down = SEGMENT[::-1]
    axis = triangulate_axis(cam_a, cam_a.project(down), cam_b, cam_b.project(down))
    assert axis.direction[2] > 0
    np.testing.assert_allclose(axis.endpoints, SEGMENT, atol=1e-6)
    flat = np.array([[300.0, 40.0, 900.0], [-200.0, 40.0, 900.0]])
    axis = triangulate_axis(cam_a, cam_a.project(flat), cam_b, cam_b.project(flat))
    np.testing.assert_allclose(axis.direction, [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(axis.endpoints, flat[::-1], atol=1e-6)


def test_noise_gives_an_error_proportional_to_it():
    """0.5 px noise on the 2-D end points: the angle error is bounded and,
    against 0.05 px, ten times larger (the triangulation is linear in small
    errors)."""
    cam_a, cam_b = two_cameras(DISTORTION)
    seg_a, seg_b = cam_a.project(SEGMENT), cam_b.project(SEGMENT)
    rng = np.random.default_rng(0)

    def errors(noise_px, n=300):
        angle, offset = [], []
        for _ in range(n):
            axis = triangulate_axis(cam_a, seg_a + rng.normal(scale=noise_px, size=(2, 2)),
                                    cam_b, seg_b + rng.normal(scale=noise_px, size=(2, 2)))
            angle.append(angle_between_deg(axis.direction, TRUE_DIR))
            offset.append(line_distance(SEGMENT.mean(axis=0), TRUE_DIR, axis.point))
        return np.sqrt(np.mean(np.square(angle))), np.sqrt(np.mean(np.square(offset)))

    angle_05, offset_05 = errors(0.5)
    angle_005, offset_005 = errors(0.05)
    print(f"\n0.5 px noise: RMS direction error {angle_05:.3f} deg, "
          f"RMS offset of the midpoint {offset_05:.2f} mm")
    # about 1.4 * 0.5 px over a ~300 px segment = 0.13 deg per plane
    assert 0.02 < angle_05 < 0.5
    assert 0.1 < offset_05 < 5.0
    assert 0.07 < angle_005 / angle_05 < 0.14
    assert 0.07 < offset_005 / offset_05 < 0.14


def test_axis_in_the_plane_of_both_cameras_is_degenerate():
    """Both camera centres in the plane y = 0 with the axis: both views
    back-project to that one plane."""
    a = Camera.look_at("A", K, DISTORTION, (3000.0, 0.0, 1500.0), (0.0, 0.0, 900.0))
    b = Camera.look_at("B", K, DISTORTION, (-2500.0, 0.0, 900.0), (0.0, 0.0, 900.0))
    seg = np.array([[0.0, 0.0, 200.0], [150.0, 0.0, 1600.0]])
    axis = triangulate_axis(a, a.project(seg), b, b.project(seg))
    assert axis.status == "degenerate" and not axis.ok
    assert axis.angle_deg < 1e-6
    assert np.all(np.isnan(axis.direction)) and np.all(np.isnan(axis.endpoints))
    # nearly so: out of the plane by a few degrees
    seg_off = seg + [[0.0, 0.0, 0.0], [0.0, 110.0, 0.0]]
    near = triangulate_axis(a, a.project(seg_off), b, b.project(seg_off))
    assert near.status == "degenerate" and 1 < near.angle_deg < 10
    exact = triangulate_axis(a, a.project(seg_off), b, b.project(seg_off), min_angle_deg=1.0)
    assert exact.status == "ok"
    np.testing.assert_allclose(exact.endpoints, seg_off, atol=1e-6)
    # a zero-length segment spans no plane
    cam_a, cam_b = two_cameras(DISTORTION)
    point = cam_a.project(SEGMENT[:1])
    assert triangulate_axis(cam_a, np.repeat(point, 2, axis=0), cam_b,
                            cam_b.project(SEGMENT)).status == "degenerate"


@pytest.mark.parametrize("which", ["shape", "nan", "camera", "angle"])
def test_triangulation_bad_input(which):
    cam_a, cam_b = two_cameras(np.zeros(5))
    seg_a, seg_b = cam_a.project(SEGMENT), cam_b.project(SEGMENT)
    kwargs = {}
    if which == "shape":
        seg_a = seg_a.ravel()
    elif which == "nan":
        seg_b = np.full((2, 2), np.nan)
    elif which == "camera":
        cam_b = "B"
    else:
        kwargs = {"min_angle_deg": 95.0}
    with pytest.raises(HiatrackError):
        triangulate_axis(cam_a, seg_a, cam_b, seg_b, **kwargs)


# -- the bundled recording -----------------------------------------------------
# two-elbow-rotation: arms raised sideways (90 deg elevation), elbows flexed
# 90 deg, the upper arms swinging forward (shoulder abduction 0 at frames 0-2,
# about 59 deg at frames 15-18). Frame 0 (arms in the frontal plane, seen
# symmetrically from the 45-degree corner cameras) is the control; in frames
# 15 and 18 the arms stick out to one side in every view.
FRAMES = (0, 15, 18)
ARMS_ASIDE = (15, 18)
ARM_LABELS = [PART_LABELS[p] for p in ("l_upper_arm", "l_lower_arm",
                                       "r_upper_arm", "r_lower_arm")]


def true_body_axis(rec, t):
    """The 3-D axis of the torso-head configuration with the legs below it:
    the mid-ankle and the head centre (mm, world).

    With the legs straight and spread symmetrically (hip elevation 3 deg,
    abduction 0, knees straight), the body without its arms is mirror
    symmetric about the torso's long axis, the line through the root, the
    neck, the head centre and the midpoint of the ankles: the axis of the
    region once the arms are removed as outliers."""
    joints = rec.model.joints(rec.poses[t, 0])
    foot = 0.5 * (joints[JOINT_INDEX["l_ankle"]] + joints[JOINT_INDEX["r_ankle"]])
    head = joints[JOINT_INDEX["head"]]
    direction = (head - foot) / np.linalg.norm(head - foot)
    for name in ("root", "neck"):  # all on that one line
        assert line_distance(foot, direction, joints[JOINT_INDEX[name]]) < 1e-6
    return foot, head, joints[JOINT_INDEX["root"]]


@pytest.fixture(scope="module")
def recording_axes():
    rec = load_recording("two-elbow-rotation")
    out = {}
    for t in FRAMES:
        foot, head, root = true_body_axis(rec, t)
        for cam, view in zip(rec.rig.cameras, rec.truth(t)):
            mask = view.labels > 0
            ends = cam.project(np.stack([foot, head]))
            out[t, cam.name] = (robust_axis(mask, rng=t), plain_axis(mask, rng=t),
                                ends[1] - ends[0], np.isin(view.labels, ARM_LABELS).sum())
    return rec, out


def test_robust_axis_of_the_silhouettes_is_the_body_axis(recording_axes):
    rec, axes = recording_axes
    print("\nframe camera  robust  plain  (deg from the projected torso axis)")
    for (t, name), (fit, plain, truth_2d, arm_px) in axes.items():
        robust_err = angle_between_deg(fit.direction, truth_2d)
        plain_err = angle_between_deg(plain.direction, truth_2d)
        print(f"{t:5d} {name:6s} {robust_err:7.2f} {plain_err:6.2f}   "
              f"({fit.n_iterations} refits, {arm_px} arm px)")
        assert fit.status == "ok" and fit.converged
        assert robust_err < 3.0
        if t in ARMS_ASIDE:
            assert plain_err > 3.0
            assert plain_err > robust_err + 2.0


def test_triangulated_torso_axis(recording_axes):
    rec, axes = recording_axes
    cams = {c.name: c for c in rec.rig.cameras}
    print("\nframe views        3-D error  plane angle  root off the line")
    for t in FRAMES:
        foot, head, root = true_body_axis(rec, t)
        truth = head - foot
        for a, b in (("FRONT", "RIGHT"), ("FRONT", "LEFT"), ("BACK", "RIGHT")):
            axis = triangulate_axis(cams[a], axes[t, a][0].endpoints(),
                                    cams[b], axes[t, b][0].endpoints())
            err = angle_between_deg(axis.direction, truth)
            off = axis.distances(root[None])[0]
            print(f"{t:5d} {a}+{b:6s} {err:9.2f} {axis.angle_deg:12.1f} {off:10.1f} mm")
            assert axis.status == "ok" and axis.angle_deg > 80
            assert err < 3.0
            assert off < 40.0
        # opposite corners: the axis (near the room's centre) is in the plane
        # of both camera centres
        for a, b in (("FRONT", "BACK"), ("RIGHT", "LEFT")):
            axis = triangulate_axis(cams[a], axes[t, a][0].endpoints(),
                                    cams[b], axes[t, b][0].endpoints())
            print(f"{t:5d} {a}+{b:6s}  degenerate {axis.angle_deg:7.1f}")
            assert axis.status == "degenerate"
