"""A synthetic head sequence for the head EKF and the model acquisition
(§5.4): a head turning from one profile to the other in front of one
camera (760 x 484 as in the dissertation), the image tracks of eye and
mouth corners, nostrils and skin marks, visible while their surface
normal faces the camera, with uniform noise of ±Δn pixels, the true
structure and motion, the head outline in every frame and a rendered
frontal view with its landmark positions.

The subject's head is a :class:`~hiatrack.head.shape.HeadShape` that
differs from the generic model (so warping the generic model to it has
something to do).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.head.shape import LANDMARKS, HeadMesh, HeadShape, head_mesh

#: The subject's head: narrower, longer face, bigger nose than the generic one.
SUBJECT_SHAPE = HeadShape(half_width=72.0, half_height_top=126.0, half_height_bottom=116.0,
                          half_depth_front=100.0, half_depth_back=98.0, nose_height=26.0,
                          nose_lat=-7.0, brow_height=6.0, lip_height=7.0, chin_height=8.0,
                          jaw_taper=0.26)

#: Tracked features: name -> (latitude, longitude) degrees on the head
#: surface. The first eight are landmarks of the model.
FEATURES = {
    "r_eye_outer": LANDMARKS["r_eye_outer"],
    "r_eye_inner": LANDMARKS["r_eye_inner"],
    "l_eye_inner": LANDMARKS["l_eye_inner"],
    "l_eye_outer": LANDMARKS["l_eye_outer"],
    "r_nostril": LANDMARKS["r_nostril"],
    "l_nostril": LANDMARKS["l_nostril"],
    "r_mouth": LANDMARKS["r_mouth"],
    "l_mouth": LANDMARKS["l_mouth"],
    "mark_forehead_r": (38.0, -18.0),
    "mark_forehead_l": (33.0, 24.0),
    "mark_brow_r": (24.0, -40.0),
    "mark_brow_l": (26.0, 38.0),
    "mark_temple_r": (16.0, -62.0),
    "mark_temple_l": (18.0, 60.0),
    "mark_cheek_r": (-12.0, -42.0),
    "mark_cheek_l": (-8.0, 47.0),
    "mark_jaw_r": (-30.0, -52.0),
    "mark_jaw_l": (-34.0, 50.0),
    "mark_ear_r": (-4.0, -78.0),
    "mark_ear_l": (-2.0, 80.0),
    "mark_lip_r": (-40.0, -24.0),
    "mark_chin": (-48.0, 9.0),
    "mark_nose_bridge": (6.0, 3.0),
    "mark_crown": (58.0, 10.0),
}


@dataclass(frozen=True)
class HeadSequenceSpec:
    """Settings of :func:`synthesize_head_sequence`.

    Attributes
    ----------
    size : (int, int)
        Image width, height.
    focal_px : float
        Focal length; principal point at the image centre.
    frames : int
    yaw_start_deg, yaw_end_deg : float
        Turn of the head about its vertical axis (0: frontal, ±90: profiles;
        positive turns the face towards the viewer's left).
    pitch_amplitude_deg, roll_amplitude_deg : float
        Nodding and tilting on top (sines over the sequence).
    distance_mm : float
        Depth of the head centre at the start.
    drift_mm : (float, float, float)
        Amplitudes of a smooth translation of the head centre.
    noise_px : float
        Δn: uniform noise in [-Δn, Δn] on u and v of every track.
    outline_noise_px : float
        The same for the outline points.
    max_view_angle_deg : float
        A feature is visible while the angle between its normal and the
        direction to the camera is below this.
    outline_spacing_px : float
        Spacing of the outline points.
    shape : HeadShape
        The subject's head.
    """

    size: tuple = (760, 484)
    focal_px: float = 1400.0
    frames: int = 61
    yaw_start_deg: float = -90.0
    yaw_end_deg: float = 90.0
    pitch_amplitude_deg: float = 6.0
    roll_amplitude_deg: float = 4.0
    distance_mm: float = 1300.0
    drift_mm: tuple = (30.0, 10.0, 40.0)
    noise_px: float = 0.0
    outline_noise_px: float = 0.0
    max_view_angle_deg: float = 80.0
    outline_spacing_px: float = 3.0
    shape: HeadShape = field(default=SUBJECT_SHAPE)

    def __post_init__(self):
        w, h = (int(v) for v in self.size)
        if w <= 0 or h <= 0:
            raise HiatrackError(f"synth head: bad image size {self.size}")
        if self.frames < 2:
            raise HiatrackError(f"synth head: needs at least 2 frames, got {self.frames}")
        if self.focal_px <= 0 or self.distance_mm <= 0:
            raise HiatrackError("synth head: focal length and distance must be positive")
        if self.noise_px < 0 or self.outline_noise_px < 0:
            raise HiatrackError("synth head: noise must be >= 0")
        if not 0 < self.max_view_angle_deg <= 90:
            raise HiatrackError("synth head: max view angle must be in (0, 90] degrees")

    @property
    def principal_point(self) -> np.ndarray:
        return np.array([(self.size[0] - 1) / 2.0, (self.size[1] - 1) / 2.0])

    @property
    def K(self) -> np.ndarray:
        cx, cy = self.principal_point
        return np.array([[self.focal_px, 0, cx], [0, self.focal_px, cy], [0, 0, 1.0]])


@dataclass(frozen=True, eq=False)
class HeadSequence:
    """A synthetic head sequence with its ground truth.

    Attributes
    ----------
    spec : HeadSequenceSpec
    feature_names : tuple of str
        Feature ``i`` has id ``i`` in the tracks.
    points_head : (N, 3) float64, mm, head frame
    normals_head : (N, 3) float64
    rotation : (T, 3, 3) float64
        Head -> camera.
    translation : (T, 3) float64, mm
        Head centre in the camera frame.
    uv_true : (T, N, 2) float64, px
        Exact projections.
    visible : (T, N) bool
    uv : (T, N, 2) float64, px
        Tracked positions (noisy; NaN where not visible).
    outlines : tuple of (K_t, 2) float64 arrays, px
        The head's outline per frame, clockwise on the screen from its
        top-most point.
    mesh : HeadMesh
        The subject's head (head frame).
    frontal_frame : int
        The frame closest to a frontal view.
    """

    spec: HeadSequenceSpec
    feature_names: tuple
    points_head: np.ndarray
    normals_head: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    uv_true: np.ndarray
    visible: np.ndarray
    uv: np.ndarray
    outlines: tuple
    mesh: HeadMesh
    frontal_frame: int

    @property
    def n_frames(self) -> int:
        return len(self.rotation)

    def depth(self) -> np.ndarray:
        """(T, N) true depth of every feature from the camera centre, mm."""
        return (np.einsum("tij,nj->tni", self.rotation, self.points_head)
                + self.translation[:, None])[..., 2]

    def frontal_landmarks(self) -> dict:
        """Name -> (2,) exact pixel position of the model landmarks in the
        frontal frame (what a user would click, Figure 5.6a)."""
        k = self.frontal_frame
        R, t = self.rotation[k], self.translation[k]
        out = {}
        for name, (la, lo) in LANDMARKS.items():
            p = R @ self.spec.shape.surface(la, lo) + t
            out[name] = project(p[None], self.spec)[0]
        return out


def _rot(axis: str, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(angle), np.zeros_like(angle)
    if axis == "x":
        m = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "y":
        m = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        m = [[c, -s, z], [s, c, z], [z, z, o]]
    return np.moveaxis(np.array(m), [0, 1], [-2, -1])


def head_motion(spec: HeadSequenceSpec):
    """True motion: rotations (T, 3, 3) head -> camera and head-centre
    positions (T, 3) mm. ``R = Ry(yaw) Rx(pitch) Rz(roll)``."""
    s = np.linspace(0.0, 1.0, spec.frames)
    yaw = np.radians(spec.yaw_start_deg + (spec.yaw_end_deg - spec.yaw_start_deg) * s)
    pitch = np.radians(spec.pitch_amplitude_deg) * np.sin(2 * np.pi * s)
    roll = np.radians(spec.roll_amplitude_deg) * np.sin(np.pi * s + 0.5)
    R = _rot("y", yaw) @ _rot("x", pitch) @ _rot("z", roll)
    dx, dy, dz = spec.drift_mm
    t = np.column_stack([dx * np.sin(np.pi * s), dy * np.sin(3 * np.pi * s),
                         spec.distance_mm + dz * (1 - np.cos(np.pi * s)) / 2])
    return R, t


def project(points_cam: np.ndarray, spec: HeadSequenceSpec) -> np.ndarray:
    """Pinhole projection (*, 3) camera mm -> (*, 2) px."""
    p = np.asarray(points_cam, np.float64)
    return spec.focal_px * p[..., :2] / p[..., 2:3] + spec.principal_point


def outline_from_mesh(mesh: HeadMesh, R: np.ndarray, t: np.ndarray, spec: HeadSequenceSpec,
                      supersample: int = 4) -> np.ndarray:
    """The outline of a posed mesh in the image (its silhouette's outer
    boundary), resampled at ``spec.outline_spacing_px``.

    Returns
    -------
    (K, 2) float64, px
        Clockwise on the screen, starting at the top-most point.
    """
    import cv2

    w, h = spec.size
    s = int(supersample)
    px = project(mesh.vertices @ R.T + t, spec)
    tri = np.round((px[mesh.faces] + 0.5) * s * 16).astype(np.int32)  # 4 fractional bits
    mask = np.zeros((h * s, w * s), np.uint8)
    cv2.fillPoly(mask, list(tri), 255, lineType=cv2.LINE_8, shift=4)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=cv2.contourArea)[:, 0, :].astype(np.float64)
    pts = (c + 0.5) / s - 0.5
    return resample_closed(pts, spec.outline_spacing_px)


def resample_closed(points: np.ndarray, spacing: float) -> np.ndarray:
    """Resample a closed polyline at equal arc length, clockwise on the
    screen (x right, y down), starting at its top-most point."""
    pts = np.asarray(points, np.float64)
    area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    if area < 0:  # with y down, clockwise on the screen has positive area
        pts = pts[::-1]
    closed = np.vstack([pts, pts[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(8, int(round(arc[-1] / spacing)))
    s = np.linspace(0.0, arc[-1], n, endpoint=False)
    out = np.column_stack([np.interp(s, arc, closed[:, 0]), np.interp(s, arc, closed[:, 1])])
    top = int(np.argmin(out[:, 1] + 1e-9 * out[:, 0]))
    return np.roll(out, -top, axis=0)


def synthesize_head_sequence(spec: HeadSequenceSpec = HeadSequenceSpec(),
                             rng: np.random.Generator | None = None,
                             outlines: bool = True) -> HeadSequence:
    """Make the sequence.

    Parameters
    ----------
    spec : HeadSequenceSpec
    rng : numpy.random.Generator, optional
        For the noise (default: seed 0).
    outlines : bool
        Compute the outlines (the slow part, ~10 ms a frame).

    Returns
    -------
    HeadSequence
    """
    rng = np.random.default_rng(0) if rng is None else rng
    names = tuple(FEATURES)
    lat = np.array([FEATURES[n][0] for n in names])
    lon = np.array([FEATURES[n][1] for n in names])
    pts = spec.shape.surface(lat, lon)
    nrm = spec.shape.normals(lat, lon)
    R, t = head_motion(spec)
    cam = np.einsum("tij,nj->tni", R, pts) + t[:, None]
    n_cam = np.einsum("tij,nj->tni", R, nrm)
    to_cam = -cam / np.linalg.norm(cam, axis=-1, keepdims=True)
    facing = np.sum(n_cam * to_cam, axis=-1) > np.cos(np.radians(spec.max_view_angle_deg))
    uv_true = project(cam, spec)
    w, h = spec.size
    inside = (uv_true[..., 0] >= 0) & (uv_true[..., 0] <= w - 1) & (uv_true[..., 1] >= 0) & \
        (uv_true[..., 1] <= h - 1) & (cam[..., 2] > 0)
    visible = facing & inside
    noise = rng.uniform(-spec.noise_px, spec.noise_px, uv_true.shape) if spec.noise_px else 0.0
    uv = np.where(visible[..., None], uv_true + noise, np.nan)
    mesh = head_mesh(spec.shape, n_lat=48, n_lon=72)
    outs = []
    if outlines:
        for k in range(spec.frames):
            o = outline_from_mesh(mesh, R[k], t[k], spec)
            if spec.outline_noise_px:
                o = o + rng.uniform(-spec.outline_noise_px, spec.outline_noise_px, o.shape)
            outs.append(o)
    yaw = spec.yaw_start_deg + (spec.yaw_end_deg - spec.yaw_start_deg) * \
        np.linspace(0, 1, spec.frames)
    return HeadSequence(spec=spec, feature_names=names, points_head=pts, normals_head=nrm,
                        rotation=R, translation=t, uv_true=uv_true, visible=visible, uv=uv,
                        outlines=tuple(outs), mesh=mesh,
                        frontal_frame=int(np.argmin(np.abs(yaw))))


def render_head(mesh: HeadMesh, R: np.ndarray, t: np.ndarray, spec: HeadSequenceSpec,
                marks_px: np.ndarray | None = None, supersample: int = 2) -> np.ndarray:
    """A shaded picture of a posed head (painter's algorithm, Lambert
    shading, darker hair above the brow line and at the back), BGR uint8
    (H, W, 3) on a grey background; ``marks_px`` (K, 2) drawn as dark dots
    (the tracked features)."""
    import cv2

    w, h = spec.size
    s = int(supersample)
    v_cam = mesh.vertices @ R.T + t
    px = project(v_cam, spec)
    f = mesh.faces
    fn = np.cross(v_cam[f[:, 1]] - v_cam[f[:, 0]], v_cam[f[:, 2]] - v_cam[f[:, 0]])
    fn /= np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)
    centre = v_cam[f].mean(axis=1)
    view = -centre / np.linalg.norm(centre, axis=1, keepdims=True)
    front = np.sum(fn * view, axis=1) > 0
    light = np.array([-0.4, -0.5, -1.0])
    light /= np.linalg.norm(light)
    shade = 0.25 + 0.75 * np.clip(fn @ light, 0.0, 1.0)
    v_head = mesh.vertices[f].mean(axis=1)
    hair = (v_head[:, 1] < -0.25 * np.abs(v_head[:, 1]).max()) & (v_head[:, 2] > -60.0) | \
        (v_head[:, 2] > 40.0) & (v_head[:, 1] < 40.0)
    skin = np.array([120.0, 160.0, 215.0])   # BGR
    hair_col = np.array([40.0, 55.0, 80.0])
    colour = np.where(hair[:, None], hair_col, skin) * shade[:, None]
    img = np.full((h * s, w * s, 3), 110, np.uint8)
    order = np.argsort(-centre[:, 2])
    tri = np.round((px[f] + 0.5) * s * 16).astype(np.int32)
    for i in order[front[order]]:
        cv2.fillConvexPoly(img, tri[i], tuple(float(c) for c in colour[i]), cv2.LINE_8, 4)
    if marks_px is not None:
        for p in np.asarray(marks_px, np.float64):
            if np.all(np.isfinite(p)):
                c = np.round((p + 0.5) * s * 16).astype(int)
                cv2.circle(img, (int(c[0]), int(c[1])), 3 * s * 16, (20, 20, 30), -1,
                           cv2.LINE_AA, 4)
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
