"""Synthetic calibration captures with ground truth (``hiatrack synth
calibration``).

A board is placed at random but plausible poses in a rig of virtual cameras
and rendered exactly (:mod:`.board_render`), then blurred and given sensor
noise. As in the dissertation (§3.7, Figure 3.8):

* *intrinsics* views: per camera, the board held fairly close and filling
  much of the view, at varied tilts and image positions;
* *extrinsics* frames: synchronized instants with the board near the middle
  of the room facing one camera or two neighbouring ones (a printed board is
  never seen by opposite cameras at once), so the pair graph is a ring and
  a camera opposite the reference is reached along two chains;
* optionally one *floor* frame: the board lying on the floor (for
  ``--floor-frame``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from hiatrack.calibration.board import Board
from hiatrack.camera import Camera
from hiatrack.geometry import compose, invert
from hiatrack.rig import CameraRig
from hiatrack.synth.board_render import board_pattern, render_board, sample_rays


@dataclass(frozen=True)
class CaptureSpec:
    """What :func:`synthesize_capture` makes.

    Attributes
    ----------
    extrinsic_frames : int
        Synchronized instants; each faces two neighbouring cameras (or, one in
        ``single_share``, one camera).
    intrinsic_views : int
        Close-up views per camera (0: none, the cameras must then be
        calibrated from their extrinsics frames).
    floor_frame : bool
        Add one last extrinsics frame with the board on the floor.
    single_share : float
        Fraction of extrinsics frames facing a single camera.
    center_box_mm : (3, 2) float
        Range of the board centre for extrinsics frames, mm, world.
    intrinsic_depth_mm : (float, float)
        Distance range of intrinsics views along the optical axis, mm.
    min_tilt_deg, max_tilt_deg : float
        Range of the tilt of intrinsics views against the viewing direction.
    noise_sigma : float
        Sensor noise, grey levels (8-bit).
    blur_sigma : float
        Optical blur, pixels (Gaussian).
    supersample : int
        Samples per pixel side.
    """

    extrinsic_frames: int = 24
    intrinsic_views: int = 14
    floor_frame: bool = True
    single_share: float = 0.15
    center_box_mm: tuple = ((-500.0, 500.0), (-500.0, 500.0), (900.0, 1500.0))
    intrinsic_depth_mm: tuple = (2000.0, 3200.0)
    min_tilt_deg: float = 20.0
    max_tilt_deg: float = 50.0
    noise_sigma: float = 1.5
    blur_sigma: float = 0.6
    supersample: int = 3


@dataclass(frozen=True, eq=False)
class SyntheticCapture:
    """A rendered capture and its ground truth.

    Attributes
    ----------
    rig : CameraRig
        True cameras in the room frame (floor centre, +Z up).
    board : Board
    intrinsics : dict of str to list of (str, ndarray)
        Per camera, ``(file stem, (H, W) uint8 image)``.
    extrinsics : list of (str, dict of str to ndarray)
        Per synchronized frame, its file stem and every camera's image.
    board_poses : dict of str to (ndarray, ndarray)
        True ``(R_board_to_world, t_board_to_world)`` of every view, keyed
        ``"extrinsics/<stem>"`` or ``"intrinsics/<camera>/<stem>"``.
    floor_frame : str or None
        Stem of the floor frame.
    """

    rig: CameraRig
    board: Board
    intrinsics: dict
    extrinsics: list
    board_poses: dict
    floor_frame: str | None = None
    spec: CaptureSpec = field(default_factory=CaptureSpec)


@dataclass(frozen=True, eq=False)
class CapturePlan:
    """Where the board is in every view of a capture (no images yet).

    Attributes
    ----------
    intrinsics : dict of str to list of str
        Per camera, the stems of its intrinsics views.
    extrinsics : list of str
        Stems of the synchronized frames.
    board_poses : dict of str to (ndarray, ndarray)
        ``(R_board_to_world, t_board_to_world)`` per view key
        (``"intrinsics/<camera>/<stem>"`` or ``"extrinsics/<stem>"``).
    floor_frame : str or None
    """

    intrinsics: dict
    extrinsics: list
    board_poses: dict
    floor_frame: str | None


def plan_capture(rig: CameraRig, board: Board, spec: CaptureSpec,
                 rng: np.random.Generator) -> CapturePlan:
    """Draw the board poses of a capture (see the module docstring)."""
    pattern = board_pattern(board)
    poses: dict = {}
    intrinsics: dict = {}
    for cam in rig:
        stems = []
        for k in range(spec.intrinsic_views):
            stem = f"{k:03d}"
            poses[f"intrinsics/{cam.name}/{stem}"] = _intrinsic_pose(cam, board, pattern, spec, rng)
            stems.append(stem)
        intrinsics[cam.name] = stems
    n = len(rig)
    extrinsics = []
    n_single = int(round(spec.single_share * spec.extrinsic_frames))
    for k in range(spec.extrinsic_frames):
        if k < spec.extrinsic_frames - n_single:
            i = k % n
            targets = [rig.cameras[i], rig.cameras[(i + 1) % n]]
        else:
            targets = [rig.cameras[k % n]]
        stem = f"{k:06d}"
        poses[f"extrinsics/{stem}"] = _extrinsic_pose(targets, board, pattern, spec, rng)
        extrinsics.append(stem)
    floor_stem = None
    if spec.floor_frame:
        floor_stem = f"{spec.extrinsic_frames:06d}"
        poses[f"extrinsics/{floor_stem}"] = _floor_pose(rig, board, pattern, rng)
        extrinsics.append(floor_stem)
    return CapturePlan(intrinsics, extrinsics, poses, floor_stem)


def synthesize_capture(rig: CameraRig, board: Board, spec: CaptureSpec,
                       rng: np.random.Generator, *, on_image=None) -> SyntheticCapture:
    """Plan and render a calibration capture of ``board`` in ``rig``.

    Parameters
    ----------
    rig : CameraRig
        Cameras in the room frame, in ring order (neighbours adjacent).
    board : Board
    spec : CaptureSpec
    rng : numpy.random.Generator
        The only source of randomness: same seed, same capture, bit for bit.
    on_image : callable, optional
        Called with no argument after each rendered image (progress).

    Returns
    -------
    SyntheticCapture
    """
    plan = plan_capture(rig, board, spec, rng)
    pattern = board_pattern(board)
    ss = spec.supersample
    rays = {cam.name: sample_rays(cam, ss) for cam in rig}
    backgrounds = {cam.name: _background(cam.size, rng) for cam in rig}

    def shoot(cam: Camera, key: str) -> np.ndarray:
        R_bw, t_bw = plan.board_poses[key]
        R_bc, t_bc = compose(cam.R, cam.t, R_bw, t_bw)
        img = render_board(cam, rays[cam.name], pattern, R_bc, t_bc, backgrounds[cam.name], ss=ss)
        if on_image is not None:
            on_image()
        return _finish(img, spec, rng)

    intrinsics = {cam.name: [(stem, shoot(cam, f"intrinsics/{cam.name}/{stem}"))
                             for stem in plan.intrinsics[cam.name]] for cam in rig}
    poses = dict(plan.board_poses)
    if plan.floor_frame is not None:
        # So oblique a view is not always detectable: draw again until the
        # first camera's detector finds the board (what a user would do).
        from hiatrack.calibration.detect import detect_board

        key = f"extrinsics/{plan.floor_frame}"
        for _ in range(50):
            R_bw, t_bw = poses[key]
            cam = rig.cameras[0]
            R_bc, t_bc = compose(cam.R, cam.t, R_bw, t_bw)
            trial = render_board(cam, rays[cam.name], pattern, R_bc, t_bc,
                                 backgrounds[cam.name], ss=ss)
            if detect_board(_finish(trial, spec, np.random.default_rng(0)), board) is not None:
                break
            poses[key] = _floor_pose(rig, board, pattern, rng)
        else:
            raise RuntimeError("could not place a detectable floor board")
        plan = dataclasses.replace(plan, board_poses=poses)
    extrinsics = [(stem, {cam.name: shoot(cam, f"extrinsics/{stem}") for cam in rig})
                  for stem in plan.extrinsics]
    return SyntheticCapture(rig, board, intrinsics, extrinsics, plan.board_poses,
                            plan.floor_frame, spec)


def rig_in_frame(rig: CameraRig, R_frame_to_world: np.ndarray, t_frame_to_world: np.ndarray,
                 world: str) -> CameraRig:
    """The same cameras with extrinsics expressed in another frame F, given
    F's pose in the current world; ``world`` names F in the result."""
    cams = []
    for cam in rig:
        R, t = compose(cam.R, cam.t, R_frame_to_world, t_frame_to_world)
        cams.append(cam.with_pose(R, t))
    return CameraRig(tuple(cams), world=world)


def truth_in_reference_frame(rig: CameraRig, reference: str) -> CameraRig:
    """Ground truth as ``calibrate`` reports it by default: the world is
    camera ``reference``'s frame."""
    ref = rig.camera(reference)
    R_cw, t_cw = invert(ref.R, ref.t)
    return rig_in_frame(rig, R_cw, t_cw, reference)


def truth_in_floor_frame(capture: SyntheticCapture, file_name: str | None = None) -> CameraRig:
    """Ground truth as ``calibrate --floor-frame`` reports it; ``file_name``
    (the floor frame's image file name) names the world."""
    from hiatrack.calibration.rig_calibration import R_FLOOR_TO_BOARD

    R_bw, t_bw = capture.board_poses[f"extrinsics/{capture.floor_frame}"]
    R_fw = R_bw @ R_FLOOR_TO_BOARD
    return rig_in_frame(capture.rig, R_fw, t_bw, f"floor:{file_name or capture.floor_frame}")


# -- poses --------------------------------------------------------------------
def _board_center(board: Board) -> np.ndarray:
    ox, oy = board.pattern_origin_mm
    w, h = board.pattern_size_mm
    return np.array([ox + w / 2, oy + h / 2, 0.0])


def _frame_from_normal(normal: np.ndarray, up: np.ndarray, roll_rad: float) -> np.ndarray:
    """R_board_to_world whose printed side faces ``normal`` (board z =
    -normal), x level and y pointing down as far as possible, then rolled
    in its plane."""
    z = -normal / np.linalg.norm(normal)
    x = np.cross(up, normal)  # to the right, seen from the side the normal points to
    if np.linalg.norm(x) < 1e-6:
        x = np.cross([1.0, 0.0, 0.0], normal)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    xr, yr = c * x + s * y, -s * x + c * y
    return np.stack([xr, yr, z], axis=1)


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    return (v * np.cos(angle) + np.cross(axis, v) * np.sin(angle)
            + axis * np.dot(axis, v) * (1 - np.cos(angle)))


def fully_visible(cam: Camera, pattern, R_bw, t_bw, *, margin_px: float = 6.0,
                  max_angle_deg: float = 65.0) -> bool:
    """True when the whole board outline is inside ``cam``'s image (with a
    margin) and its printed side faces the camera within ``max_angle_deg``."""
    x0, y0, x1, y1 = pattern.extent_mm
    outline = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=np.float64)
    s = np.linspace(0, 1, 9)[:, None, None]
    edges = (outline[None] * (1 - s) + np.roll(outline, -1, axis=0)[None] * s).reshape(-1, 3)
    pts_world = edges @ R_bw.T + t_bw
    pts_cam = cam.world_to_camera(pts_world)
    if np.any(pts_cam[:, 2] <= 100.0):
        return False
    center_world = _board_center(pattern.board) @ R_bw.T + t_bw
    to_cam = cam.center - center_world
    normal = -R_bw[:, 2]
    cos_a = np.dot(normal, to_cam) / np.linalg.norm(to_cam)
    if cos_a < np.cos(np.radians(max_angle_deg)):
        return False
    uv = cam.camera_to_pixels(pts_cam)
    w, h = cam.size
    return bool(np.all((uv >= margin_px) & (uv <= [w - 1 - margin_px, h - 1 - margin_px])))


def _extrinsic_pose(targets, board, pattern, spec: CaptureSpec, rng):
    box = np.asarray(spec.center_box_mm, dtype=np.float64)
    up = np.array([0.0, 0.0, 1.0])
    for _ in range(2000):
        p = rng.uniform(box[:, 0], box[:, 1])
        dirs = [(c.center - p) / np.linalg.norm(c.center - p) for c in targets]
        normal = np.sum(dirs, axis=0)
        normal /= np.linalg.norm(normal)
        normal = _rotate(normal, up, np.radians(rng.uniform(-12, 12)))
        side = np.cross(normal, up)
        normal = _rotate(normal, side, np.radians(rng.uniform(-15, 15)))
        R_bw = _frame_from_normal(normal, up, np.radians(rng.uniform(-25, 25)))
        t_bw = p - R_bw @ _board_center(board)
        if all(fully_visible(c, pattern, R_bw, t_bw) for c in targets):
            return R_bw, t_bw
    raise RuntimeError("could not place the board in view of " + ", ".join(c.name for c in targets))


def _intrinsic_pose(cam: Camera, board, pattern, spec: CaptureSpec, rng):
    w, h = cam.size
    up_cam = np.array([0.0, -1.0, 0.0])
    lo, hi = spec.intrinsic_depth_mm
    for _ in range(2000):
        uv = rng.uniform([0.3 * w, 0.3 * h], [0.7 * w, 0.7 * h])
        _, d = cam.rays(uv[None])
        depth = rng.uniform(lo, hi)
        d_cam = cam.R @ d[0]
        p_cam = d_cam / d_cam[2] * depth
        normal_cam = -d_cam
        # Tilt by an angle in [min, max] about a random axis in the image
        # plane: strongly tilted views are what fix the principal point.
        tilt = np.radians(rng.uniform(spec.min_tilt_deg, spec.max_tilt_deg))
        phi = rng.uniform(0, 2 * np.pi)
        normal_cam = _rotate(normal_cam, np.array([np.cos(phi), np.sin(phi), 0.0]), tilt)
        R_bc = _frame_from_normal(normal_cam, up_cam, np.radians(rng.uniform(-30, 30)))
        t_bc = p_cam - R_bc @ _board_center(board)
        R_bw, t_bw = compose(*invert(cam.R, cam.t), R_bc, t_bc)
        if fully_visible(cam, pattern, R_bw, t_bw, max_angle_deg=60.0):
            return R_bw, t_bw
    raise RuntimeError(f"could not place the board in view of {cam.name}")


def _floor_pose(rig: CameraRig, board, pattern, rng):
    """The board flat on the floor, printed side up, just beyond the room
    centre seen from the first camera (with lenses of 30 degrees looking at
    the middle of the room, that is where the floor enters the view; nearer
    it is below the image, farther it is too oblique to detect)."""
    cam = rig.cameras[0]
    toward = np.array([cam.center[0], cam.center[1], 0.0])
    horiz = toward / np.linalg.norm(toward)
    for _ in range(2000):
        dist = rng.uniform(-0.22, -0.08) * np.linalg.norm(toward)
        p = horiz * dist
        # Board z = -Z (printed side up); its x axis across the camera's view.
        x = np.cross([0.0, 0.0, 1.0], horiz)
        yaw = np.radians(rng.uniform(-8, 8))
        x = _rotate(x, np.array([0.0, 0, 1]), yaw)
        z = np.array([0.0, 0.0, -1.0])
        y = np.cross(z, x)
        R_bw = np.stack([x, y, z], axis=1)
        t_bw = p - R_bw @ _board_center(board)
        if fully_visible(cam, pattern, R_bw, t_bw, max_angle_deg=68.0):
            return R_bw, t_bw
    raise RuntimeError(f"could not place the floor board in view of {cam.name}")


# -- imaging ------------------------------------------------------------------
def _background(size, rng) -> np.ndarray:
    """A smooth room-like grey background, different per camera."""
    w, h = size
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    img = np.full((h, w), rng.uniform(90, 120))
    for _ in range(3):
        fx, fy = rng.uniform(0.5, 2.5, size=2) * 2 * np.pi / np.array([w, h])
        img += rng.uniform(5, 15) * np.sin(fx * xx + fy * yy + rng.uniform(0, 2 * np.pi))
    img += np.linspace(-10, 10, h)[:, None]
    return img


def _finish(img: np.ndarray, spec: CaptureSpec, rng) -> np.ndarray:
    import cv2

    if spec.blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), spec.blur_sigma, borderType=cv2.BORDER_REFLECT)
    if spec.noise_sigma > 0:
        img = img + rng.normal(0.0, spec.noise_sigma, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def simulated_detections(rig: CameraRig, board: Board, plan: CapturePlan, *, sigma_px: float,
                         rng: np.random.Generator, drop=()):
    """Detections of a planned capture without rendering: the true corner
    projections of every view in which the whole board is visible, plus
    Gaussian noise of ``sigma_px`` per coordinate (for experiments and tests
    of the calibration alone).

    Parameters
    ----------
    rig, board, plan
        As for :func:`plan_capture` and its result.
    sigma_px : float
        Noise per coordinate, px.
    rng : numpy.random.Generator
    drop : iterable of (str, str)
        ``(camera, view-key prefix)`` pairs whose detections are left out
        (``("LEFT", "")``: every view of LEFT).

    Returns
    -------
    CaptureDetections
        Cameras in natural name order; intrinsics file names ``<stem>.png``.
    """
    from hiatrack.calibration.detect import BoardDetection
    from hiatrack.calibration.rig_calibration import CaptureDetections
    from hiatrack.io.frames import natural_key

    pattern = board_pattern(board)
    drop = tuple(drop)

    def detect(cam: Camera, key: str):
        if any(cam.name == c and key.startswith(p) for c, p in drop):
            return None
        R, t = plan.board_poses[key]
        if not fully_visible(cam, pattern, R, t):
            return None
        uv = cam.project(board.object_points @ R.T + t)
        return BoardDetection(np.arange(len(uv)), uv + rng.normal(0.0, sigma_px, uv.shape))

    intrinsics = {cam.name: [(f"{s}.png", d) for s in plan.intrinsics[cam.name]
                             if (d := detect(cam, f"intrinsics/{cam.name}/{s}")) is not None]
                  for cam in rig}
    extrinsics = {s: {cam.name: d for cam in rig if (d := detect(cam, f"extrinsics/{s}"))
                      is not None} for s in plan.extrinsics}
    images = {cam.name: len(plan.intrinsics[cam.name]) + len(plan.extrinsics) for cam in rig}
    return CaptureDetections(tuple(sorted(rig.names, key=natural_key)),
                             {cam.name: cam.size for cam in rig}, intrinsics, extrinsics,
                             tuple(plan.extrinsics), images)
