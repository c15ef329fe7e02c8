"""Synthetic model-acquisition views (``hiatrack synth acquisition``):
FORMATS.md "Model acquisition views".

§3.3: the shape parameters are "derived in the model-acquisition stage from
the projections of occluding contours in two orthogonal views ... the human
subject facing the camera frontally and sideways", with the 2-D
segmentation of each body part given. Here the subject stands upright at the
room centre facing +x, legs slightly apart, arms hanging with the upper arms
raised sideways (:func:`acquisition_pose`); camera FRONT looks at the
subject from the front (+x), camera SIDE from the subject's left (+y). Each
camera's focal length is chosen so that the subject fills about 85 % of the
image height or width. The image is rendered like a recording frame
(:mod:`hiatrack.synth.recording`, same room and clothes); the label image
holds ``part index + 1`` of the part seen through each pixel centre (0
background), exactly the parts visible in the image.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.body.pose import N_POSE, POSE_INDEX
from hiatrack.camera import Camera
from hiatrack.rig import CameraRig


def acquisition_pose(model, *, arm_raise_deg: float = 25.0, legs_apart_deg: float = 4.0):
    """The acquisition stance: upright at the origin facing +x, each leg
    ``legs_apart_deg`` sideways, upper arms raised ``arm_raise_deg``
    sideways, elbows straight, the ankles on the floor.

    Returns
    -------
    pose : (22,) float64, mm and degrees
    """
    from hiatrack.synth.motion import put_on_floor

    pose = np.zeros(N_POSE)
    pose[2] = model.standing_root_z()
    for side in "lr":
        pose[POSE_INDEX[f"{side}_shoulder_elevation"]] = arm_raise_deg
        pose[POSE_INDEX[f"{side}_hip_elevation"]] = legs_apart_deg
    return put_on_floor(model, pose[None])[0]


def acquisition_rig(model, pose, size=(640, 480), *, distance_mm: float = 2800.0,
                    height_mm: float = 1000.0, fill: float = 0.85) -> CameraRig:
    """Cameras FRONT (on the subject's +x side) and SIDE (on its left, +y),
    ideal pinholes, aimed at the middle of the subject.

    Parameters
    ----------
    model : BodyModel
    pose : (22,) float
    size : (int, int)
        Width, height in pixels.
    distance_mm, height_mm : float
        Horizontal distance from the subject's root and height of the
        cameras.
    fill : float
        Fraction of the image height (or width, whichever binds) the subject
        spans.

    Returns
    -------
    CameraRig
        World: the room (floor z = 0, +Z up).
    """
    w, h = size
    vertices, _, _ = model.mesh_arrays(pose, 9, 12)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    target = 0.5 * (lo + hi)
    root = np.asarray(pose[:3], dtype=np.float64)
    cams = []
    for name, direction in (("FRONT", (1.0, 0.0)), ("SIDE", (0.0, 1.0))):
        center = np.array([root[0] + distance_mm * direction[0],
                           root[1] + distance_mm * direction[1], height_mm])
        probe = Camera.look_at(name, np.eye(3), np.zeros(5), center, target, size=(w, h))
        pc = probe.world_to_camera(vertices)
        xy = pc[:, :2] / pc[:, 2:3]
        f = min(fill * (w / 2) / np.max(np.abs(xy[:, 0])),
                fill * (h / 2) / np.max(np.abs(xy[:, 1])))
        K = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
        cams.append(Camera.look_at(name, K, np.zeros(5), center, target, size=(w, h)))
    return CameraRig(tuple(cams), world="room")


@dataclasses.dataclass(frozen=True, eq=False)
class AcquisitionViews:
    """Rendered acquisition views and their ground truth.

    Attributes
    ----------
    rig : CameraRig
    model : BodyModel
    pose : (22,) float64
    images : dict of str to (H, W, 3) uint8, BGR
    labels : dict of str to (H, W) uint8
        Part index + 1 of the visible part, 0 background.
    scene : Scene
    appearance : Appearance
    spec : RenderSpec
    """

    rig: CameraRig
    model: object
    pose: np.ndarray
    images: dict
    labels: dict
    scene: object
    appearance: object
    spec: object


def synthesize_acquisition(model, size, spec, seed: int, *, pose=None) -> AcquisitionViews:
    """Render the FRONT and SIDE acquisition views of ``model``.

    Parameters
    ----------
    model : BodyModel
    size : (int, int)
    spec : RenderSpec
        ``supersample`` must be 1 (the labels are those of the pixel
        centres); motion blur and camera errors are ignored.
    seed : int
        The room and outfit from ``default_rng([seed, 2])``, the sensor noise
        of camera ``c`` from ``default_rng([seed, 1, 0, c])`` (as a
        recording's frame 0).
    pose : (22,) float, optional
        Default :func:`acquisition_pose`.
    """
    from hiatrack.synth.recording import render_view
    from hiatrack.synth.scene import person_appearance, render_scene, room_scene

    if spec.supersample != 1:
        raise ValueError("acquisition views are rendered with supersample = 1")
    pose = acquisition_pose(model) if pose is None else np.asarray(pose, dtype=np.float64)
    rig = acquisition_rig(model, pose, size)
    rng = np.random.default_rng([int(seed), 2])
    scene = room_scene(rng, [c.center for c in rig])
    look = person_appearance(0, rng)
    images, labels = {}, {}
    for c, cam in enumerate(rig):
        room = render_scene(scene, cam, supersample=1)
        noise_rng = np.random.default_rng([int(seed), 1, 0, c])
        images[cam.name], hits = render_view([model], pose[None, None], cam, scene, room,
                                             [look], spec, noise_rng)
        visible = (hits.person >= 0) & (hits.depth < room.depth)
        labels[cam.name] = np.where(visible, hits.labels, 0).astype(np.uint8)
    return AcquisitionViews(rig, model, pose, images, labels, scene, look, spec)


# -- additions for the acquisition experiments (issue 6) ---------------------
def scaled_model(model, *, length: float = 1.0, width: float = 1.0, name: str = ""):
    """A body of another build: every length along the body (``a3``, the
    skeleton's z offsets and limb lengths) times ``length``, every size
    across it (``a1``, ``a2``, the skeleton's x and y offsets) times
    ``width``; squareness and taper kept.

    Returns
    -------
    BodyModel
    """
    from hiatrack.body.model import BodyModel, Skeleton
    from hiatrack.body.superquadric import SuperQuadric

    scale = np.array([width, width, length])
    shapes = {k: SuperQuadric(s.a, s.a1 * width, s.a2 * width, s.a3 * length, s.e1, s.e2,
                              s.t1, s.t2) for k, s in model.shapes.items()}
    sk = model.skeleton
    skeleton = Skeleton(
        neck=sk.neck * scale, head=sk.head * scale, neck_center=sk.neck_center * scale,
        shoulder=sk.shoulder * scale, hip=sk.hip * scale,
        upper_arm_length=sk.upper_arm_length * length,
        lower_arm_length=sk.lower_arm_length * length,
        upper_leg_length=sk.upper_leg_length * length,
        lower_leg_length=sk.lower_leg_length * length)
    return BodyModel(shapes, skeleton, name=name or model.name)


#: The three builds of the acquisition experiment: name -> (length, width) scales.
BODY_BUILDS = {"default": (1.0, 1.0), "tall-thin": (1.12, 0.82), "short-broad": (0.9, 1.22)}


def view_camera(model, pose, size, name: str, azimuth_deg: float, *,
                distance_mm: float = 2800.0, height_mm: float = 1000.0,
                fill: float = 0.85) -> Camera:
    """One more camera like those of :func:`acquisition_rig`, placed at
    ``azimuth_deg`` around the subject (0 = FRONT, on +x; 90 = SIDE, on +y;
    45 the held-back view between them)."""
    w, h = size
    vertices, _, _ = model.mesh_arrays(pose, 9, 12)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    target = 0.5 * (lo + hi)
    root = np.asarray(pose[:3], dtype=np.float64)
    a = np.radians(azimuth_deg)
    center = np.array([root[0] + distance_mm * np.cos(a), root[1] + distance_mm * np.sin(a),
                       height_mm])
    probe = Camera.look_at(name, np.eye(3), np.zeros(5), center, target, size=(w, h))
    pc = probe.world_to_camera(vertices)
    xy = pc[:, :2] / pc[:, 2:3]
    f = min(fill * (w / 2) / np.max(np.abs(xy[:, 0])), fill * (h / 2) / np.max(np.abs(xy[:, 1])))
    K = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera.look_at(name, K, np.zeros(5), center, target, size=(w, h))


def label_views(model, pose, cameras) -> dict:
    """Exact label images (ray casting, pixel centres) of a posed model:
    ``{camera name: (H, W) uint8}``, part index + 1, 0 background."""
    from hiatrack.render.reference import raycast

    return {cam.name: raycast([(model, pose)], cam).labels for cam in cameras}


def perturb_labels(labels: np.ndarray, rng: np.random.Generator, *, low_px: float = 1.0,
                   high_px: float = 2.0, correlation_px: float = 6.0) -> np.ndarray:
    """Label noise: every boundary moved in or out by 1–2 pixels at random.

    Each pixel takes the label found at a displaced position ``p + d(p)``
    (nearest pixel); ``d`` is a smooth random field (Gaussian-smoothed
    noise, correlation length ``correlation_px``) with magnitude between
    ``low_px`` and ``high_px`` and a random direction, so that along a
    boundary stretches are dilated and others eroded by up to ``high_px``.

    Parameters
    ----------
    labels : (H, W) uint8
    rng : numpy.random.Generator

    Returns
    -------
    (H, W) uint8
    """
    import cv2

    h, w = labels.shape

    def smooth(field):
        out = cv2.GaussianBlur(field.astype(np.float32), (0, 0), correlation_px)
        return out / max(float(np.std(out)), 1e-9)

    angle = np.arctan2(smooth(rng.standard_normal((h, w))), smooth(rng.standard_normal((h, w))))
    u = smooth(rng.standard_normal((h, w)))
    from math import erf, sqrt

    cdf = 0.5 * (1.0 + np.vectorize(lambda x: erf(x / sqrt(2.0)))(u))
    magnitude = low_px + (high_px - low_px) * cdf
    ys, xs = np.mgrid[0:h, 0:w]
    sx = np.clip(np.rint(xs + magnitude * np.cos(angle)), 0, w - 1).astype(np.int64)
    sy = np.clip(np.rint(ys + magnitude * np.sin(angle)), 0, h - 1).astype(np.int64)
    return np.asarray(labels)[sy, sx].astype(np.uint8)
