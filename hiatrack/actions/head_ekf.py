"""``hiatrack head-ekf`` (chapter 5): load feature tracks, run the head EKF,
save ekf.h5 and the plots of Figures 5.2–5.5; warp the generic head model to
a frontal view; collect attachment points from head outlines; and write
the synthetic head sequence of ``hiatrack synth head``.

The actions between the command line and :mod:`hiatrack.sfm` /
:mod:`hiatrack.head`: they read and check the files, convert pixels to the
filter's coordinates (lens distortion removed when a calibration is given,
principal point subtracted), call the pure cores and write the outputs
atomically.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError


@dataclasses.dataclass(frozen=True)
class ImageGeometry:
    """The camera of a monocular sequence.

    Attributes
    ----------
    focal_px : float
        ``fx`` (the filter's ``1/β``).
    principal_point : (2,) float, px
    size : (int, int)
    fy_over_fx : float
        ``v`` is scaled by ``fx / fy`` into the filter's coordinates.
    camera : Camera or None
        With a calibration: its lens distortion is removed first.
    """

    focal_px: float
    principal_point: tuple
    size: tuple
    fy_over_fx: float = 1.0
    camera: object = None

    def to_filter(self, uv_px: np.ndarray) -> np.ndarray:
        """(*, 2) observed pixels -> (*, 2) filter coordinates (ideal pixels
        relative to the principal point, v in fx units)."""
        uv = np.asarray(uv_px, np.float64)
        if self.camera is not None:
            finite = np.all(np.isfinite(uv), axis=-1)
            ideal = np.full_like(uv, np.nan)
            ideal[finite] = self.camera.undistort_pixels(uv[finite])
            uv = ideal
        out = uv - np.asarray(self.principal_point)
        out[..., 1] /= self.fy_over_fx
        return out

    def residual_to_px(self, residual: np.ndarray) -> np.ndarray:
        """(*, 2) filter-coordinate differences -> (*, 2) ideal pixels."""
        r = np.array(residual, np.float64)
        r[..., 1] *= self.fy_over_fx
        return r


def image_geometry(calibration: str | Path | None, camera_name: str | None,
                   focal_px: float | None, size) -> ImageGeometry:
    """The camera from ``--calibration`` (one camera, or ``--camera``) or
    from ``--focal`` and ``--size`` (principal point at the image centre)."""
    if calibration is not None:
        if focal_px is not None:
            raise HiatrackError("give either --calibration or --focal, not both")
        from hiatrack.io.calibration_toml import read_calibration

        rig = read_calibration(calibration)
        if camera_name is None:
            if len(rig) > 1:
                raise HiatrackError(f"{calibration}: {len(rig)} cameras; pick one with "
                                    f"--camera ({', '.join(rig.names)})")
            cam = rig.cameras[0]
        else:
            cam = rig.camera(camera_name)
        return ImageGeometry(cam.fx, (cam.cx, cam.cy), tuple(cam.size), cam.fy / cam.fx,
                             cam if np.any(cam.dist) else None)
    if focal_px is None or size is None:
        raise HiatrackError("give --calibration, or --focal and --size")
    w, h = size
    return ImageGeometry(float(focal_px), ((w - 1) / 2.0, (h - 1) / 2.0), (int(w), int(h)))


@dataclasses.dataclass(frozen=True)
class HeadEkfOptions:
    """What :func:`run_head_ekf` does beyond the filter's config.

    Attributes
    ----------
    frames : (int or None, int or None)
        ``START:STOP`` of the tracks' frame numbers (STOP exclusive).
    plot_dir : Path or None
        Folder for the Figure 5.2–5.5 plots.
    progress : bool
    command : str or None
    smooth : SmoothConfig or None
        Also smooth the whole track (:mod:`hiatrack.sfm.smooth`) with these
        settings (their ``sigma_px`` replaced by the filter's).
    init_model : Path or None
        Extension: a warped head model (``head-ekf warp``, in the camera
        frame of the filter's first frame) giving the initial depth of
        every first-frame feature whose ray meets it
        (:mod:`hiatrack.head.prior`) ...
    model_depth_std_mm : float
        ... with this initial std. A ``--feature-depth`` given explicitly
        wins over the model's. Without ``fixed_depth_mm`` in the settings,
        the fixed feature's depth is the model's on its ray (§5.4).
    """

    frames: tuple = (None, None)
    plot_dir: Path | None = None
    progress: bool = True
    command: str | None = None
    smooth: object | None = None
    init_model: Path | None = None
    model_depth_std_mm: float = 20.0


@dataclasses.dataclass(frozen=True, eq=False)
class HeadEkfOutcome:
    """What :func:`run_head_ekf` did: the result, the feature labels, the
    pixel residuals and the files written; with ``--init-model``, how many
    features started from the model and the frame it records (-1:
    unknown)."""

    output: Path
    result: object
    feature_ids: tuple
    residual_px: np.ndarray
    geometry: ImageGeometry
    plots: tuple
    smoothed: object | None = None
    smoothed_message: str | None = None
    model_features: int | None = None
    model_frame: int | None = None


def build_config(tracks, fixed_feature: str, feature_depths: dict, **settings):
    """An :class:`~hiatrack.sfm.ekf.EkfConfig` with feature labels resolved
    to indices (``feature_depths``: label -> mm)."""
    from hiatrack.sfm.ekf import EkfConfig

    fixed = tracks.index_of(fixed_feature)
    depths = tuple((tracks.index_of(k), float(v)) for k, v in feature_depths.items())
    return EkfConfig(fixed_feature=fixed, feature_depths_mm=depths, **settings)


def run_head_ekf(tracks_path: str | Path, output: str | Path, geometry: ImageGeometry,
                 fixed_feature: str, settings: dict, feature_depths: dict | None = None,
                 options: HeadEkfOptions = HeadEkfOptions()) -> HeadEkfOutcome:
    """Filter ``tracks.csv`` and write ``ekf.h5``.

    Parameters
    ----------
    tracks_path : path
    output : path
    geometry : ImageGeometry
    fixed_feature : str
        Label of the scale feature.
    settings : dict
        Keyword arguments of :class:`~hiatrack.sfm.ekf.EkfConfig` other than
        ``focal_px``, ``fixed_feature`` and ``feature_depths_mm``.
    feature_depths : dict of str to float, optional
        Per-feature initial depths.
    options : HeadEkfOptions

    Returns
    -------
    HeadEkfOutcome
    """
    from tqdm import tqdm

    from hiatrack.io.ekf_h5 import write_ekf
    from hiatrack.io.tracks_csv import read_tracks_csv
    from hiatrack.sfm.ekf import run_filter

    tracks = read_tracks_csv(tracks_path).select_frames(*options.frames)
    first = tracks.frames[0]
    seen0 = np.all(np.isfinite(tracks.uv[0]), axis=1)
    fixed_idx = tracks.index_of(fixed_feature)
    if not seen0[fixed_idx]:
        raise HiatrackError(f"{tracks_path}: the fixed feature {fixed_feature!r} is not seen "
                            f"in the first frame ({first})")
    if seen0.sum() < 3:
        raise HiatrackError(f"{tracks_path}: only {int(seen0.sum())} feature(s) in the first "
                            f"frame ({first}); the filter needs at least 3")
    uv = geometry.to_filter(tracks.uv)
    model = None
    if options.init_model is not None:
        model = read_init_model(options.init_model, first, options.frames)
        model_fixed_depth = model_depth_of(model, options.init_model, uv[0], fixed_idx,
                                           geometry.focal_px, fixed_feature)
    if settings.get("fixed_depth_mm") is None:
        # §5.4: the fixed feature's depth is "the depth of the corresponding
        # vertex in the warped model"
        if model is None:
            raise HiatrackError("give --depth (the fixed feature's depth), or --init-model to "
                                "take it from the warped model")
        settings = dict(settings, fixed_depth_mm=model_fixed_depth)
    config = build_config(tracks, fixed_feature, feature_depths or {},
                          focal_px=geometry.focal_px, **settings)
    extra = {}
    n_model = None
    if model is not None:
        config, n_model = model_prior_config(config, model, options.init_model, uv[0],
                                             options.model_depth_std_mm)
        extra.update(init_model=str(options.init_model), init_model_features=n_model)
    with tqdm(total=len(tracks.frames), desc="head EKF", unit="frame",
              disable=None if options.progress else True) as bar:
        result = run_filter(uv, tracks.frames, config, progress=bar.update)
    residual_px = np.linalg.norm(geometry.residual_to_px(result.residual_uv), axis=-1)
    result = dataclasses.replace(
        result, residual_uv=geometry.residual_to_px(result.residual_uv),
        ray_offset=None if result.ray_offset is None
        else geometry.residual_to_px(result.ray_offset))
    smoothed = smoothed_message = None
    if options.smooth is not None:
        smooth_config = dataclasses.replace(options.smooth, sigma_px=config.sigma_px)
        extra["smooth"] = dataclasses.asdict(smooth_config)
        smoothed, smoothed_message = smooth_result(uv, result, config, smooth_config)
    config_json = json.dumps({**dataclasses.asdict(config), **extra,
                              "feature_ids": list(tracks.feature_ids),
                              "fixed_feature_label": str(fixed_feature)}, sort_keys=True)
    write_ekf(output, result, tracks.feature_ids, focal_px=geometry.focal_px,
              principal_point=geometry.principal_point, image_size=geometry.size,
              fixed_feature=str(fixed_feature), config_json=config_json,
              command=options.command, smoothed=smoothed, smoothed_message=smoothed_message)
    plots = ()
    if options.plot_dir is not None:
        plots = plot_figures(options.plot_dir, result, tracks.feature_ids, residual_px,
                             geometry.size, smoothed)
    return HeadEkfOutcome(Path(output), result, tracks.feature_ids, residual_px, geometry,
                          plots, smoothed, smoothed_message, n_model,
                          None if model is None else int(model.attrs.get("frame", -1)))


def read_init_model(model_path, first_frame: int, frames=(None, None)):
    """The warped head model of ``--init-model``, checked to be fitted to
    the filter's first frame (a model of unknown frame, -1, is taken to
    be); ``frames`` is ``--frames`` for the hint."""
    from hiatrack.io.head_h5 import read_head_model

    model = read_head_model(model_path)
    frame = int(model.attrs.get("frame", -1))
    if frame >= 0 and frame != int(first_frame):
        stop = "" if frames[1] is None else str(frames[1])
        raise HiatrackError(f"{model_path}: the model is warped to frame {frame} but the "
                            f"filter starts at frame {first_frame}; start it there "
                            f"(--frames {frame}:{stop})")
    return model


def model_depth_of(model, model_path, uv_first, feature: int, focal_px: float,
                   label: str) -> float:
    """Depth (mm) at which ``feature``'s first-frame ray meets the model."""
    from hiatrack.head.prior import model_feature_depths

    depth = model_feature_depths(model.mesh.vertices, model.mesh.faces,
                                 uv_first[feature][None], focal_px)[0]
    if not np.isfinite(depth):
        raise HiatrackError(f"{model_path}: the first-frame ray of feature {label!r} misses "
                            f"the head model")
    return float(depth)


def model_prior_config(config, model, model_path, uv_first, depth_std_mm: float):
    """``config`` with the initial depths that the warped head ``model``
    (read from ``model_path``) gives the first-frame features
    (:func:`hiatrack.head.prior.with_model_depths`). Returns ``(config,
    number of features set)``."""
    from hiatrack.head.prior import with_model_depths

    z0 = float(model.attrs.get("depth_mm", float("nan")))
    try:
        return with_model_depths(config, model.mesh.vertices, model.mesh.faces, uv_first,
                                 depth_std_mm, z0 if np.isfinite(z0) and z0 > 0 else None)
    except HiatrackError as exc:
        raise HiatrackError(f"{model_path}: {exc}") from None


def smooth_result(uv, result, config, smooth_config):
    """The batch smoothing of a filtered track (:func:`hiatrack.sfm.smooth.
    smooth_track` started from it), or ``None`` with the reason when the
    filter diverged or the tracks cannot be smoothed (the filter's result is
    still written). Returns ``(SmoothResult or None, message)``."""
    from hiatrack.sfm.smooth import smooth_track

    if result.diverged:
        return None, "not smoothed: the filter diverged"
    # the filter's focal length (its own estimate with --estimate-focal)
    focal_px = 1.0 / float(result.beta[np.flatnonzero(np.isfinite(result.beta))[-1]])
    try:
        smoothed = smooth_track(uv, focal_px, config.fixed_feature, result.rotation,
                                result.translation, result.points_head, smooth_config)
    except HiatrackError as exc:
        return None, f"not {str(exc).replace('smoothing: ', 'smoothed: ', 1)}"
    state = "converged" if smoothed.success else "stopped before converging"
    message = (f"smoothed ({state}): {int(smoothed.refined.sum())} features refined, "
               f"reprojection RMS {smoothed.rms_px:.2f} px")
    return smoothed, message


def plot_figures(folder: str | Path, result, feature_ids, residual_px, size,
                 smoothed=None) -> tuple:
    """Figures 5.2–5.5 as PNG files: structure (α, cm), translation (cm),
    rotation (quaternion) and residuals (fractions of the image extent) per
    frame; a smoothed track (``SmoothResult``), when given, dotted on the
    translation and rotation plots, and the fixed-lag track (``--lag``),
    when the result holds one, dash-dotted. Returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hiatrack.io.atomic import atomic_path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    frames = result.frames
    extent = float(max(size))
    # the other tracks drawn over the filter's: (label, rotation, translation, style)
    others = []
    if smoothed is not None:
        others.append(("smoothed", smoothed.rotation, smoothed.translation, ":"))
    if result.lagged_rotation is not None:
        others.append((f"lag {result.lag_frames}", result.lagged_rotation,
                       result.lagged_translation, "-."))
    specs = [
        ("structure.png", "Figure 5.2: structure estimates α_i (cm)", result.alpha / 10.0,
         [f"α {f}" for f in feature_ids]),
        ("translation.png", "Figure 5.3: translation (cm), head -> camera",
         result.translation / 10.0, ["t_X", "t_Y", "t_Z"]),
        ("rotation.png", "Figure 5.4: rotation (unit quaternion)", result.rotation,
         ["q_0 (w)", "q_1 (x)", "q_2 (y)", "q_3 (z)"]),
        ("residuals.png", "Figure 5.5: residuals (fraction of the image extent)",
         residual_px / extent, [str(f) for f in feature_ids]),
    ]
    written = []
    for name, title, values, labels in specs:
        fig, axes = plt.subplots(1, 1, figsize=(7, 4.2), dpi=100)
        if name == "translation.png":
            # t_Z is about the distance; show it on its own axis
            axes.plot(frames, values[:, 0], label=labels[0])
            axes.plot(frames, values[:, 1], label=labels[1])
            ax2 = axes.twinx()
            ax2.plot(frames, values[:, 2], "k--", label=labels[2])
            for label, _, translation, style in others:
                t = translation / 10.0
                for j, colour in ((0, "C0"), (1, "C1")):
                    axes.plot(frames, t[:, j], style, color=colour,
                              label=f"{labels[j]} {label}")
                ax2.plot(frames, t[:, 2], style, color="k", label=f"{labels[2]} {label}")
            ax2.set_ylabel("t_Z (cm)")
            ax2.legend(loc="upper right", fontsize=7)
        else:
            for j in range(values.shape[1]):
                axes.plot(frames, values[:, j], lw=1, label=labels[j])
            for label, rotation, _, style in others if name == "rotation.png" else ():
                for j in range(4):
                    axes.plot(frames, rotation[:, j], style, color=f"C{j}",
                              label=f"{labels[j]} {label}")
        axes.set_title(title, fontsize=10)
        axes.set_xlabel("frame")
        if values.shape[1] <= 8:
            axes.legend(loc="upper left", fontsize=7, ncol=1 + len(others))
        axes.grid(alpha=0.3)
        fig.tight_layout()
        path = folder / name
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
        written.append(path)
    return tuple(written)


# -- head model acquisition --------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class WarpOutcome:
    output: Path
    warp: object
    landmark_depths: dict
    mesh_path: Path | None


def run_warp(landmarks_path, output, geometry: ImageGeometry, depth_mm: float, *,
             image_path=None, model_path=None, mesh_path=None, frame: int = -1,
             command: str | None = None) -> WarpOutcome:
    """Warp the generic (or a given) head model to the landmarks of a
    frontal view and write the model (head-model HDF5) and optionally a
    ``.ply``/``.glb``/``.obj`` mesh, textured from ``image_path``."""
    from hiatrack.head.shape import generic_head_mesh
    from hiatrack.head.warp import texture_colors, warp_to_frontal
    from hiatrack.io.head_h5 import read_head_model, write_head_model
    from hiatrack.io.tracks_csv import read_landmarks_csv

    landmarks = read_landmarks_csv(landmarks_path)
    if geometry.camera is not None:
        landmarks = {k: geometry.camera.undistort_pixels(v[None])[0] for k, v in landmarks.items()}
    landmarks = {k: np.array([v[0], geometry.principal_point[1]
                              + (v[1] - geometry.principal_point[1]) / geometry.fy_over_fx])
                 for k, v in landmarks.items()}
    model = generic_head_mesh() if model_path is None else read_head_model(model_path).mesh
    unknown = sorted(set(landmarks) - set(model.landmarks))
    if unknown and len(unknown) == len(landmarks):
        raise HiatrackError(f"{landmarks_path}: no model landmark names; the model has "
                            f"{', '.join(model.landmarks)}")
    warp = warp_to_frontal(model, landmarks, geometry.focal_px, geometry.principal_point,
                           depth_mm)
    colors = None
    if image_path is not None:
        from hiatrack.io.frames import read_image

        colors = texture_colors(warp.mesh, read_image(image_path), geometry.focal_px,
                                geometry.principal_point)
    write_head_model(output, warp.mesh, vertex_colors=colors, frame=frame, depth_mm=depth_mm,
                     z_scale=warp.z_scale, command=command)
    if mesh_path is not None:
        write_colored_mesh(mesh_path, warp.mesh.vertices, warp.mesh.faces, colors)
    depths = {k: float(warp.mesh.vertices[i, 2]) for k, i in warp.mesh.landmarks.items()}
    return WarpOutcome(Path(output), warp, depths, None if mesh_path is None else Path(mesh_path))


def write_colored_mesh(path, vertices, faces, vertex_colors=None) -> None:
    """A mesh file (suffix .ply, .glb or .obj) with optional RGB vertex
    colours, written atomically."""
    import trimesh

    from hiatrack.io.atomic import write_bytes_atomic
    from hiatrack.io.mesh import MESH_SUFFIXES

    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise HiatrackError(f"{path}: mesh format must be one of {', '.join(MESH_SUFFIXES)}")
    mesh = trimesh.Trimesh(vertices=np.asarray(vertices, np.float64),
                           faces=np.asarray(faces, np.int64), process=False)
    if vertex_colors is not None:
        rgba = np.concatenate([np.asarray(vertex_colors, np.uint8),
                               np.full((len(vertices), 1), 255, np.uint8)], axis=1)
        mesh.visual.vertex_colors = rgba
    data = mesh.export(file_type=path.suffix.lower()[1:])
    write_bytes_atomic(path, data.encode() if isinstance(data, str) else data)


def write_point_cloud(path, points) -> None:
    """A ``.ply`` point cloud, written atomically."""
    import trimesh

    from hiatrack.io.atomic import write_bytes_atomic

    path = Path(path)
    if path.suffix.lower() != ".ply":
        raise HiatrackError(f"{path}: the point cloud is written as .ply")
    data = trimesh.PointCloud(np.asarray(points, np.float64)).export(file_type="ply")
    write_bytes_atomic(path, data.encode() if isinstance(data, str) else data)


@dataclasses.dataclass(frozen=True, eq=False)
class AttachOutcome:
    output: Path
    attachments: object
    mesh_path: Path | None
    n_frames: int


def run_attach(ekf_path, outlines_path, model_path, output, *, model_frame: int | None = None,
               mesh_path=None, max_distance_mm: float = 30.0, samples: int = 48,
               progress: bool = True, smoothed: bool = False,
               lagged: bool = False) -> AttachOutcome:
    """Attachment points (§5.3) from the EKF's motion (its smoothed track
    with ``smoothed``, its fixed-lag track with ``lagged``), the head
    outlines and the warped model; writes a ``.ply`` point cloud (head
    frame) and optionally the strip mesh."""
    from hiatrack.head.attach import attachment_mesh, attachment_points
    from hiatrack.head.shape import HeadMesh
    from hiatrack.io.ekf_h5 import read_ekf
    from hiatrack.io.head_h5 import read_head_model
    from hiatrack.io.tracks_csv import read_outlines_csv
    from hiatrack.sfm.ekf import STATUS_DIVERGED

    if smoothed and lagged:
        raise HiatrackError("give --smoothed or --lagged, not both")
    ekf = read_ekf(ekf_path)
    try:
        rotation, translation = (ekf.smoothed_tracks() if smoothed else
                                 ekf.lagged_tracks() if lagged else
                                 (ekf.rotation, ekf.translation))
    except HiatrackError as exc:
        raise HiatrackError(f"{ekf_path}: {exc}") from None
    outlines = read_outlines_csv(outlines_path)
    model = read_head_model(model_path)
    frame = model_frame
    if frame is None:
        frame = int(model.attrs.get("frame", -1))
        if frame < 0 or frame not in set(ekf.frames.tolist()):
            frame = int(ekf.frames[0])
    R_m, t_m = ekf.pose(frame, smoothed, lagged)
    if not (np.all(np.isfinite(R_m)) and np.all(np.isfinite(t_m))):
        raise HiatrackError(f"{ekf_path}: no EKF pose at the model's frame {frame}")
    # the model is in the camera frame of its (frontal) frame: into the head frame
    head = HeadMesh((model.mesh.vertices - t_m) @ R_m, model.mesh.faces, model.mesh.landmarks)
    from hiatrack.geometry import quaternion_to_matrix

    ok = ekf.status != STATUS_DIVERGED
    rows = [k for k in range(len(ekf.frames)) if ok[k] and int(ekf.frames[k]) in outlines]
    if not rows:
        raise HiatrackError(f"{outlines_path}: no outline in a frame the EKF estimated "
                            f"({ekf.frames[0]}..{ekf.frames[-1]})")
    pp = np.asarray(ekf.attrs["principal_point"], np.float64)
    focal = float(ekf.attrs["focal_px"])
    att = attachment_points(head, quaternion_to_matrix(rotation[rows]), translation[rows],
                            [outlines[int(ekf.frames[k])] for k in rows], focal, pp,
                            max_distance_mm=max_distance_mm)
    if not len(att.points_head):
        raise HiatrackError("attach: no outline ray passed within "
                            f"{max_distance_mm:g} mm of the model's occluding contour")
    write_point_cloud(output, att.points_head)
    if mesh_path is not None:
        v, f = attachment_mesh(att, samples)
        if not len(f):
            raise HiatrackError("attach: fewer than two frames with attachment points; no mesh")
        write_colored_mesh(mesh_path, v, f)
    return AttachOutcome(Path(output), att, None if mesh_path is None else Path(mesh_path),
                         len(rows))


# -- synthetic sequence ------------------------------------------------------
def write_head_sequence(out: str | Path, spec, *, seed: int = 0, overwrite: bool = False,
                        command: str | None = None) -> Path:
    """Write ``hiatrack synth head``'s folder (layout in docs/head_ekf.md):
    tracks.csv, outlines.csv, calibration.toml, frontal.png,
    frontal_landmarks.csv, ground_truth/truth.h5 and ground_truth/head.ply."""
    import shutil

    from hiatrack.camera import Camera
    from hiatrack.io.calibration_toml import write_calibration
    from hiatrack.io.frames import write_image
    from hiatrack.io.head_h5 import write_head_truth
    from hiatrack.io.mesh import write_mesh
    from hiatrack.io.tracks_csv import (
        write_landmarks_csv,
        write_outlines_csv,
        write_tracks_csv,
    )
    from hiatrack.rig import CameraRig
    from hiatrack.synth.head import render_head, synthesize_head_sequence

    out = Path(out)
    if out.exists():
        if not overwrite:
            raise HiatrackError(f"{out}: already exists (use --overwrite to replace it)")
        if not (out / "ground_truth" / "truth.h5").is_file():
            raise HiatrackError(f"{out}: not a synthetic head folder; not replacing it")
        shutil.rmtree(out)
    seq = synthesize_head_sequence(spec, np.random.default_rng(seed))
    out.mkdir(parents=True)
    frames = np.arange(seq.n_frames)
    ids = [str(i) for i in range(len(seq.feature_names))]
    write_tracks_csv(out / "tracks.csv", frames, ids, seq.uv)
    write_outlines_csv(out / "outlines.csv", dict(zip(frames.tolist(), seq.outlines)))
    cam = Camera("HEAD", spec.K, np.zeros(5), np.eye(3), np.zeros(3), size=spec.size)
    write_calibration(out / "calibration.toml", CameraRig((cam,), world="HEAD"))
    k = seq.frontal_frame
    marks = seq.uv_true[k][seq.visible[k]]
    write_image(out / "frontal.png", render_head(seq.mesh, seq.rotation[k], seq.translation[k],
                                                 spec, marks_px=marks))
    write_landmarks_csv(out / "frontal_landmarks.csv", seq.frontal_landmarks())
    spec_json = json.dumps(dataclasses.asdict(spec), sort_keys=True)
    write_head_truth(out / "ground_truth" / "truth.h5", seq, seed=seed, spec_json=spec_json,
                     command=command)
    write_mesh(out / "ground_truth" / "head.ply", seq.mesh.vertices, seq.mesh.faces)
    names = "\n".join(f"{i},{n}" for i, n in enumerate(seq.feature_names))
    from hiatrack.io.atomic import write_text_atomic

    write_text_atomic(out / "ground_truth" / "features.csv", "feature,name\n" + names + "\n")
    return out
