"""Synthetic multi-view recordings with ground truth (``hiatrack synth
recording``): pure rendering, arrays in and out.

Per frame and camera (§3.7's set-up: four cameras in the corners of a
cluttered room, people in tight-fitting clothes with contrasting sleeves):

1. the room is ray-cast once per camera (:func:`hiatrack.synth.scene.render_scene`);
2. the people are ray-cast exactly (:func:`hiatrack.render.reference.raycast`),
   shaded with the room's light and their clothes
   (:func:`hiatrack.synth.scene.shade_people`) and composited over the room
   where they are nearer than it, sample by sample;
3. optional motion blur: the average of ``motion_blur`` renders at instants
   spread over the shutter interval (``shutter`` of a frame, centred on the
   frame's instant, which is the instant of the ground truth);
4. the samples are averaged to pixels (box filter), blurred (Gaussian
   ``blur_sigma`` px, the optics) and given Gaussian sensor noise
   (``noise_sigma`` grey levels), then rounded to 8-bit BGR.

The background image of a camera is step 4 without people and without
noise: what the median of many empty frames converges to.

Cameras may be rendered with small calibration errors
(:func:`perturb_rig`) while the recording ships the unperturbed calibration.

Randomness: independent streams of one seed. The default rig's lenses
come from ``np.random.default_rng([seed, 0])`` (in the action), the room,
the outfits and the camera errors from ``np.random.default_rng([seed, 2])``,
and the sensor noise of frame ``f`` in camera ``c`` (index in the rig) from
``np.random.default_rng([seed, 1, f, c])``, so a frame range renders the
same pixels as the whole recording, and a rig read from a file gives the
same room as the built-in one.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hiatrack.camera import Camera
from hiatrack.rig import CameraRig


@dataclasses.dataclass(frozen=True)
class RenderSpec:
    """How frames are rendered.

    Attributes
    ----------
    supersample : int
        ``s × s`` rays per pixel (1 is fine with the optical blur).
    blur_sigma : float
        Optical blur, px (Gaussian sigma; 0 none).
    noise_sigma : float
        Sensor noise, grey levels (8-bit), Gaussian.
    motion_blur : int
        Renders averaged per frame (1: off).
    shutter : float
        Exposure as a fraction of the frame interval (with ``motion_blur``).
    camera_error_deg : float
        Each rendering camera is turned by exactly this angle about a random
        axis (through its centre) ...
    camera_error_mm : float
        ... and its centre moved by exactly this distance in a random
        direction.
    """

    supersample: int = 1
    blur_sigma: float = 0.7
    noise_sigma: float = 2.0
    motion_blur: int = 1
    shutter: float = 0.5
    camera_error_deg: float = 0.0
    camera_error_mm: float = 0.0


def recording_rig(size=(320, 240), *, rng: np.random.Generator | None = None,
                  distortion: bool = True) -> CameraRig:
    """The default rig of synthetic recordings: the dissertation's four room
    corners (:func:`hiatrack.synth.rig.corner_rig`) with lenses of about 48
    degrees aimed at (0, 0, 900) mm, so that a standing person is wholly in
    view of every camera anywhere within about 0.8 m of the room centre.
    (The 30-degree lenses of §3.7 cut off the feet at the room centre at
    these camera positions.) World: the room, floor z = 0, +Z up."""
    from hiatrack.synth.rig import RigSpec, corner_rig

    spec = RigSpec(size=tuple(size), target_mm=(0.0, 0.0, 900.0),
                   hfov_deg=(48.0, 47.0, 47.5, 50.0))
    return corner_rig(spec, rng=rng, distortion=distortion)


def _axis_angle(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle_rad) * K + (1 - math.cos(angle_rad)) * K @ K


def _random_unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def perturb_rig(rig: CameraRig, error_deg: float, error_mm: float,
                rng: np.random.Generator) -> CameraRig:
    """Cameras with small pose errors: each turned by exactly ``error_deg``
    about a random axis through its centre and moved by exactly
    ``error_mm`` in a random direction (intrinsics unchanged).

    Parameters
    ----------
    rig : CameraRig
    error_deg, error_mm : float
    rng : numpy.random.Generator
        Draws 2 random directions per camera, always (also for zero errors),
        so that the rest of the random stream does not depend on them.

    Returns
    -------
    CameraRig
        Same names, order and world.
    """
    cams = []
    for cam in rig:
        axis, shift = _random_unit(rng), _random_unit(rng)
        if error_deg == 0 and error_mm == 0:
            cams.append(cam)
            continue
        dR = _axis_angle(axis, math.radians(error_deg))  # in the world, about the centre
        center = cam.center + error_mm * shift
        R = cam.R @ dR.T
        cams.append(cam.with_pose(R, -R @ center))
    return CameraRig(tuple(cams), world=rig.world)


# -- pixels ----------------------------------------------------------------------------------
def _downsample(samples: np.ndarray, s: int) -> np.ndarray:
    """(H*s, W*s, 3) -> (H, W, 3) box average."""
    if s == 1:
        return samples
    h, w = samples.shape[0] // s, samples.shape[1] // s
    return samples.reshape(h, s, w, s, -1).mean(axis=(1, 3))


def _optics(rgb: np.ndarray, blur_sigma: float) -> np.ndarray:
    """Linear RGB [0, 1] (H, W, 3) -> blurred BGR in grey levels (float)."""
    import cv2

    bgr = np.ascontiguousarray(rgb[..., ::-1] * 255.0)
    if blur_sigma > 0:
        bgr = cv2.GaussianBlur(bgr, (0, 0), blur_sigma, borderType=cv2.BORDER_REFLECT)
    return bgr


def _to_uint8(bgr: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(bgr), 0, 255).astype(np.uint8)


def background_image(room, spec: RenderSpec) -> np.ndarray:
    """The empty room as a camera records it without sensor noise.

    Parameters
    ----------
    room : SceneRender
        :func:`hiatrack.synth.scene.render_scene` of this camera.
    spec : RenderSpec

    Returns
    -------
    image : (H, W, 3) uint8, BGR
    """
    return _to_uint8(_optics(_downsample(room.color, room.supersample), spec.blur_sigma))


def composite(room, hits, colors) -> np.ndarray:
    """The people over the room, sample by sample.

    Parameters
    ----------
    room : SceneRender
    hits : RayHits
        Same camera and supersampling as ``room``.
    colors : (H*s, W*s, 3) float
        :func:`hiatrack.synth.scene.shade_people` of ``hits``.

    Returns
    -------
    (H*s, W*s, 3) float64, linear RGB
    """
    front = (hits.person >= 0) & (hits.depth < room.depth)
    return np.where(front[..., None], colors, room.color)


def render_view(models, poses_subframes, camera: Camera, scene, room, appearances,
                spec: RenderSpec, rng: np.random.Generator):
    """One camera's image of one frame.

    Parameters
    ----------
    models : sequence of BodyModel
        One per person.
    poses_subframes : (S, K, 22) float
        Poses at the ``S`` instants of the exposure (S = ``spec.motion_blur``).
    camera : Camera
        The camera that renders (possibly perturbed).
    scene : Scene
    room : SceneRender
        The room in this camera at ``spec.supersample``.
    appearances : sequence of Appearance
    spec : RenderSpec
    rng : numpy.random.Generator
        Sensor noise.

    Returns
    -------
    image : (H, W, 3) uint8, BGR
    hits : RayHits
        Of the middle instant (the frame's own).
    """
    from hiatrack.render.reference import raycast
    from hiatrack.synth.scene import shade_people

    poses_subframes = np.asarray(poses_subframes, dtype=np.float64)
    total = None
    middle = None
    for j, poses in enumerate(poses_subframes):
        hits = raycast(list(zip(models, poses)), camera, supersample=spec.supersample)
        colors = shade_people(hits, models, appearances, scene.lighting, scene.noise_perm)
        samples = composite(room, hits, colors)
        total = samples if total is None else total + samples
        if j == len(poses_subframes) // 2:
            middle = hits
    rgb = _downsample(total / len(poses_subframes), spec.supersample)
    bgr = _optics(rgb, spec.blur_sigma)
    if spec.noise_sigma > 0:
        bgr = bgr + rng.normal(0.0, spec.noise_sigma, bgr.shape)
    return _to_uint8(bgr), middle


def subframe_times(n_frames: int, spec: RenderSpec, frames=None) -> np.ndarray:
    """Instants (in frames) of every render: (T, S) with S = ``motion_blur``,
    spread evenly over ``shutter`` and centred on each frame."""
    f = np.arange(n_frames, dtype=np.float64) if frames is None else np.asarray(
        frames, dtype=np.float64)
    S = int(spec.motion_blur)
    if S <= 1:
        return f[:, None]
    offsets = (np.arange(S) + 0.5) / S - 0.5
    return f[:, None] + spec.shutter * offsets[None, :]


@dataclasses.dataclass(frozen=True, eq=False)
class RecordingPlan:
    """Everything a recording needs before its frames are rendered.

    Attributes
    ----------
    rig : CameraRig
        The calibration shipped with the recording.
    render_rig : CameraRig
        The cameras that render (``rig`` with the camera errors).
    models : tuple of BodyModel
    motion : Motion
    poses : (K, T, 22) float64
        Ground truth at every frame.
    scene : Scene
    appearances : tuple of Appearance
    spec : RenderSpec
    seed : int
    """

    rig: CameraRig
    render_rig: CameraRig
    models: tuple
    motion: object
    poses: np.ndarray
    scene: object
    appearances: tuple
    spec: RenderSpec
    seed: int

    @property
    def n_frames(self) -> int:
        return self.poses.shape[1]

    @property
    def joints(self) -> np.ndarray:
        """(K, T, 15, 3) ground-truth joints, mm, world."""
        return np.stack([m.joints(p) for m, p in zip(self.models, self.poses)])


def plan_recording(model, rig: CameraRig, motion, spec: RenderSpec, seed: int) -> RecordingPlan:
    """The room, outfits and camera errors of a recording (no images yet).

    Parameters
    ----------
    model : BodyModel
        Every person's body.
    rig : CameraRig
        World frame: the room's (floor z = 0, +Z up, mm).
    motion : Motion
    spec : RenderSpec
    seed : int
        ``np.random.default_rng([seed, 2])`` draws the room, then the
        outfits, then the camera errors; the sensor noise uses the seed per
        frame (module docstring).
    """
    from hiatrack.synth.scene import person_appearance, room_scene

    rng = np.random.default_rng([int(seed), 2])
    scene = room_scene(rng, [c.center for c in rig])
    models = tuple(model for _ in motion.people)
    appearances = tuple(person_appearance(k, rng) for k in range(motion.n_people))
    render_rig = perturb_rig(rig, spec.camera_error_deg, spec.camera_error_mm, rng)
    poses = motion.poses(model)
    return RecordingPlan(rig, render_rig, models, motion, poses, scene, appearances, spec,
                         int(seed))


def render_background(plan: RecordingPlan, camera: Camera):
    """The room in one rendering camera: (SceneRender at the spec's
    supersampling, background image (H, W, 3) uint8 BGR)."""
    from hiatrack.synth.scene import render_scene

    room = render_scene(plan.scene, camera, supersample=plan.spec.supersample)
    return room, background_image(room, plan.spec)


def render_backgrounds(plan: RecordingPlan) -> dict:
    """:func:`render_background` of every camera of ``plan.render_rig``, by name."""
    return {cam.name: render_background(plan, cam) for cam in plan.render_rig}


def iter_frames(plan: RecordingPlan, rooms: dict, frames=None):
    """Render frames one at a time.

    Parameters
    ----------
    plan : RecordingPlan
    rooms : dict
        From :func:`render_backgrounds`.
    frames : iterable of int, optional
        Frame indices (default all).

    Yields
    ------
    frame : int
    images : dict of str to (H, W, 3) uint8 BGR
        One per camera, in the rig's order.
    """
    frames = range(plan.n_frames) if frames is None else list(frames)
    times = subframe_times(plan.n_frames, plan.spec, frames)
    for row, f in enumerate(frames):
        if plan.spec.motion_blur <= 1:
            sub = plan.poses[:, f:f + 1]  # exactly the ground truth
        else:
            sub = plan.motion.poses(plan.models[0], times[row])  # (K, S, 22)
        sub = np.swapaxes(sub, 0, 1)
        images = {}
        for c, cam in enumerate(plan.render_rig):
            rng = np.random.default_rng([plan.seed, 1, int(f), c])
            images[cam.name], _ = render_view(plan.models, sub, cam, plan.scene,
                                              rooms[cam.name][0], plan.appearances, plan.spec,
                                              rng)
        yield int(f), images
