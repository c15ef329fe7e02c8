"""``hiatrack head-ekf tracks.csv ... -o ekf.h5`` and its ``warp`` and
``attach`` subcommands (chapter 5)."""

from __future__ import annotations

from pathlib import Path

import click

_POSITIVE = click.FloatRange(min=0, min_open=True)
_NONNEG = click.FloatRange(min=0)
_FILTER = "filter"


class _FilterByDefault(click.Group):
    """A group whose bare form (a first argument that is no subcommand
    name) runs the filter; ``--help`` shows the filter's options too."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and args[0] not in ("-h", "--help"):
            args = [_FILTER, *args]
        return super().parse_args(ctx, args)

    def format_help(self, ctx, formatter):
        super().format_help(ctx, formatter)
        cmd = self.commands[_FILTER]
        sub = click.Context(cmd, info_name=ctx.info_name, parent=ctx.parent)
        formatter.write_paragraph()
        with formatter.section("Filter options (hiatrack head-ekf TRACKS ...)"):
            rows = [r for r in (p.get_help_record(sub) for p in cmd.get_params(sub)) if r]
            formatter.write_dl(rows)

    def list_commands(self, ctx):
        return [c for c in super().list_commands(ctx) if c != _FILTER]


def _frames(ctx, param, value):
    if value is None:
        return (None, None)
    try:
        a, b = value.split(":")
        return (int(a) if a else None, int(b) if b else None)
    except ValueError:
        raise click.BadParameter("expected START:STOP, e.g. 30:91") from None


def _depths(ctx, param, values):
    out = {}
    for v in values:
        try:
            k, d = v.split("=")
            out[k.strip()] = float(d)
        except ValueError:
            raise click.BadParameter(f"expected ID=MM, got {v!r}") from None
        if not out[k.strip()] > 0:
            raise click.BadParameter(f"depth of {k!r} must be positive")
    return out


def _by_model(value, motion_model):
    """The random-walk process noise of translation (mm) and rotation (deg)
    per frame: the option's value, else 0.5 with the constant-velocity model
    and 1 with the identity model (the settings of
    experiments/head_ekf_accuracy.py)."""
    if value is not None:
        return value
    return 0.5 if motion_model == "velocity" else 1.0


def _camera_options(f):
    for opt in reversed([
        click.option("--calibration", type=click.Path(path_type=Path, dir_okay=False),
                     help="calibration.toml of the camera (lens distortion is removed)."),
        click.option("--camera", "camera_name", metavar="NAME",
                     help="Which camera of a calibration with several."),
        click.option("--focal", "focal_px", type=_POSITIVE, metavar="F",
                     help="Focal length, pixels (instead of --calibration; no distortion)."),
        click.option("--size", type=(click.IntRange(min=1), click.IntRange(min=1)),
                     metavar="W H", help="Image size with --focal (principal point at "
                                         "its centre)."),
    ]):
        f = opt(f)
    return f


@click.group(cls=_FilterByDefault, context_settings={"max_content_width": 100},
             no_args_is_help=True)
def head_ekf():
    """Head motion and structure by an extended Kalman filter, and head
    model acquisition (chapter 5).

    \b
    hiatrack head-ekf TRACKS --focal F --size W H --fix-feature ID --depth Z -o ekf.h5
        Recursive motion and structure (§5.2, eq. 5.1-5.4) from monocular
        feature tracks (tracks.csv: frame,feature,u,v); writes ekf.h5
        (FORMATS.md) and with --plot the curves of Figures 5.2-5.5.
    hiatrack head-ekf warp LANDMARKS --focal F --size W H --depth Z0 -o model.h5
        Warp the generic head model to a frontal view (§5.3, Figure 5.1).
    hiatrack head-ekf attach EKF OUTLINES MODEL -o points.ply
        Attachment points from head outlines (§5.3, Figures 5.7-5.8).

    Lengths in mm; a depth is the distance from the camera along its
    optical axis.
    """


@head_ekf.command(_FILTER, context_settings={"max_content_width": 100}, hidden=True)
@click.argument("tracks", type=click.Path(path_type=Path, dir_okay=False))
@_camera_options
@click.option("--fix-feature", "fixed_feature", required=True, metavar="ID",
              help="Feature whose depth is fixed (zero variance): sets the scale.")
@click.option("--depth", "depth_mm", type=_POSITIVE, metavar="Z",
              help="Depth of the fixed feature in the first frame, mm [required unless "
                   "--init-model gives it: the model's depth on its ray, as in §5.4].")
@click.option("--init-depth", "init_depth_mm", type=_POSITIVE, metavar="Z0",
              help="Initial depth of the other features, mm [default: the fixed "
                   "feature's depth].")
@click.option("--feature-depth", "feature_depths", multiple=True, callback=_depths,
              metavar="ID=Z", help="Initial depth of one feature (repeatable).")
@click.option("--init-model", type=click.Path(path_type=Path, dir_okay=False), metavar="MODEL",
              help="Extension: a head model from 'head-ekf warp' fitted to the first "
                   "frame; every first-frame feature whose ray meets it starts at the "
                   "model's depth there (its relief relative to --fix-feature, which keeps "
                   "--depth if given; the model is scaled about the camera to put it there) "
                   "with std --model-depth-std, and without --centre-depth the rotation "
                   "centre lies at the depth of the model's centre. --feature-depth wins; "
                   "features missing the model keep --init-depth. What it gains: "
                   "docs/head_ekf.md.")
@click.option("--model-depth-std", "model_depth_std_mm", type=_POSITIVE, default=20.0,
              show_default=True, metavar="MM",
              help="--init-model: initial std of the model's depths (the generic model's "
                   "shape error).")
@click.option("--centre-depth", "centre_depth_mm", type=_POSITIVE, metavar="Z",
              help="Depth of the rotation centre (the head's centre) [default: the "
                   "model centre's with --init-model, else --init-depth].")
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="ekf.h5 to write (FORMATS.md, 'Feature tracks and head EKF').")
@click.option("--plot", "plot_dir", type=click.Path(path_type=Path, file_okay=False),
              help="Folder for structure.png, translation.png, rotation.png, residuals.png "
                   "(Figures 5.2-5.5).")
@click.option("--frames", callback=_frames, metavar="START:STOP",
              help="Only these frame numbers (STOP exclusive); the first one starts the "
                   "filter.")
@click.option("--estimate-focal", is_flag=True,
              help="Estimate β = 1/f too (initial std --focal-std of f).")
@click.option("--focal-std", "focal_std_rel", type=_POSITIVE, default=0.2, show_default=True,
              help="Initial relative std of β with --estimate-focal.")
@click.option("--sigma-px", type=_POSITIVE, default=2.0, show_default=True, metavar="PX",
              help="Measurement noise std (uniform ±Δn has std Δn/√3).")
@click.option("--motion", "motion_model", type=click.Choice(["identity", "velocity"]),
              default="identity", show_default=True,
              help="Dynamics: §5.2's identity plus noise, or constant velocity (six velocity "
                   "states after the α; see docs/head_ekf.md for when it helps).")
@click.option("--sigma-translation", "sigma_translation_mm", type=_NONNEG, metavar="MM",
              help="Process noise of the translation per frame [default: 0.5 with --motion "
                   "velocity, 1 with identity].")
@click.option("--sigma-rotation", "sigma_rotation_deg", type=_NONNEG, metavar="DEG",
              help="Process noise of the Euler increments per frame [default: 0.5 with "
                   "--motion velocity, 1 with identity].")
@click.option("--sigma-velocity", "sigma_velocity_mm", type=_NONNEG, default=0.2,
              show_default=True, metavar="MM",
              help="--motion velocity: process noise of the velocity, mm/frame per frame.")
@click.option("--sigma-angular-velocity", "sigma_angular_velocity_deg", type=_NONNEG,
              default=0.1, show_default=True, metavar="DEG",
              help="--motion velocity: process noise of the angular velocity, deg/frame per "
                   "frame.")
@click.option("--velocity-std", "velocity_std_mm", type=_POSITIVE, default=1.0,
              show_default=True, metavar="MM",
              help="--motion velocity: initial std of the velocity (mean 0), mm/frame.")
@click.option("--angular-velocity-std", "angular_velocity_std_deg", type=_POSITIVE,
              default=0.3, show_default=True, metavar="DEG",
              help="--motion velocity: initial std of the angular velocity (mean 0), "
                   "deg/frame.")
@click.option("--sigma-alpha", "sigma_alpha_mm", type=_NONNEG, default=0.0, show_default=True,
              metavar="MM", help="Process noise of the structure per frame (0: rigid).")
@click.option("--sigma-beta", "sigma_beta_rel", type=_NONNEG, default=0.0, show_default=True,
              help="Relative process noise of β per frame (with --estimate-focal).")
@click.option("--alpha-std", "alpha_std_mm", type=_POSITIVE, default=100.0, show_default=True,
              metavar="MM", help="Initial std of the unfixed depths.")
@click.option("--ray-offsets", is_flag=True,
              help="Extension: also estimate each feature's first image position (2 more "
                   "states per feature, prior std --sigma-px) instead of taking it as exact "
                   "(eq. 5.2). Written to /ray_offset. What it gains: docs/head_ekf.md.")
@click.option("--lag", "lag_frames", type=click.IntRange(min=0), default=0, show_default=True,
              metavar="L",
              help="Extension: fixed-lag smoothing, still recursive: the state also carries "
                   "the poses of the last L frames, which later updates correct, so each "
                   "frame's pose is also estimated from the L frames after it (L frames "
                   "late; 0: off). Written to /lagged_* beside the filter's own estimates; "
                   "docs/head_ekf.md.")
@click.option("--smooth", is_flag=True,
              help="Extension: after filtering, also refine the whole track at once "
                   "(maximum a posteriori poses and structure of all frames, with a "
                   "constant-velocity motion prior; hiatrack.sfm.smooth). Written to "
                   "/smoothed_* beside the filter's own estimates; docs/head_ekf.md.")
@click.option("--smooth-sigma-rotation", "smooth_sigma_rotation_deg", type=_POSITIVE,
              default=0.3, show_default=True, metavar="DEG",
              help="--smooth: std of the change of the interframe rotation per frame "
                   "(angular acceleration, deg/frame^2); raise it for fast motion.")
@click.option("--smooth-sigma-translation", "smooth_sigma_translation_mm", type=_POSITIVE,
              default=0.5, show_default=True, metavar="MM",
              help="--smooth: std of the rotation centre's second difference (mm/frame^2).")
@click.option("--iterations", type=click.IntRange(min=1), default=3, show_default=True,
              help="Update iterations (1: plain EKF; more: iterated EKF).")
@click.option("--nis-limit", type=_POSITIVE, default=100.0, show_default=True,
              help="Divergence: normalized innovation squared per coordinate above this ...")
@click.option("--diverge-frames", type=click.IntRange(min=1), default=3, show_default=True,
              help="... for this many frames in a row.")
@click.option("--nis-window", type=click.IntRange(min=0), default=10, show_default=True,
              help="Divergence too: the mean normalized innovation over this many updates "
                   "(0: off) ...")
@click.option("--nis-window-limit", type=_POSITIVE, default=3.0, show_default=True,
              help="... above this (a filter locked on a wrong, e.g. depth-reversed, "
                   "solution).")
@click.option("--min-features", type=click.IntRange(min=1), default=3, show_default=True,
              help="Frames with fewer measured features are predicted only.")
@click.pass_context
def filter_(ctx, tracks, calibration, camera_name, focal_px, size, fixed_feature, depth_mm,
            init_depth_mm, feature_depths, init_model, model_depth_std_mm, centre_depth_mm,
            output, plot_dir, frames,
            estimate_focal, focal_std_rel, sigma_px, motion_model, sigma_translation_mm,
            sigma_rotation_deg, sigma_velocity_mm, sigma_angular_velocity_deg,
            velocity_std_mm, angular_velocity_std_deg, sigma_alpha_mm, sigma_beta_rel,
            alpha_std_mm, ray_offsets, lag_frames, smooth, smooth_sigma_rotation_deg,
            smooth_sigma_translation_mm, iterations, nis_limit, diverge_frames, nis_window,
            nis_window_limit, min_features):
    """Run the head EKF on TRACKS (tracks.csv)."""
    from hiatrack.actions.head_ekf import HeadEkfOptions, image_geometry, run_head_ekf

    if init_model is None and ctx.get_parameter_source("model_depth_std_mm") \
            is not click.core.ParameterSource.DEFAULT:
        raise click.UsageError("--model-depth-std needs --init-model")
    geometry = image_geometry(calibration, camera_name, focal_px, size)
    settings = dict(fixed_depth_mm=depth_mm, init_depth_mm=init_depth_mm,
                    centre_depth_mm=centre_depth_mm, estimate_focal=estimate_focal,
                    focal_std_rel=focal_std_rel, sigma_px=sigma_px, motion_model=motion_model,
                    sigma_translation_mm=_by_model(sigma_translation_mm, motion_model),
                    sigma_rotation_deg=_by_model(sigma_rotation_deg, motion_model),
                    sigma_velocity_mm=sigma_velocity_mm,
                    sigma_angular_velocity_deg=sigma_angular_velocity_deg,
                    velocity_std_mm=velocity_std_mm,
                    angular_velocity_std_deg=angular_velocity_std_deg,
                    sigma_alpha_mm=sigma_alpha_mm,
                    sigma_beta_rel=sigma_beta_rel, alpha_std_mm=alpha_std_mm,
                    ray_offsets=ray_offsets, iterations=iterations, nis_limit=nis_limit,
                    diverge_frames=diverge_frames,
                    nis_window=nis_window, nis_window_limit=nis_window_limit,
                    min_features=min_features, lag_frames=lag_frames)
    smooth_config = None
    if smooth:
        from hiatrack.sfm.smooth import SmoothConfig

        smooth_config = SmoothConfig(sigma_rotation_deg=smooth_sigma_rotation_deg,
                                     sigma_translation_mm=smooth_sigma_translation_mm)
    options = HeadEkfOptions(frames=frames, plot_dir=plot_dir, progress=ctx.obj["progress"],
                             command=ctx.obj["command"], smooth=smooth_config,
                             init_model=init_model, model_depth_std_mm=model_depth_std_mm)
    outcome = run_head_ekf(tracks, output, geometry, fixed_feature, settings, feature_depths,
                           options)
    if outcome.model_frame == -1:
        click.echo(f"warning: {init_model} does not record the frame it was warped to "
                   f"(head-ekf warp --frame); taken to be the filter's first frame, "
                   f"{int(outcome.result.frames[0])}", err=True)
    if not ctx.obj["quiet"]:
        import numpy as np

        res = outcome.result
        ok = np.isfinite(res.beta)
        line = (f"{outcome.output}: {res.message}; residual "
                f"{np.nanmean(outcome.residual_px):.2f} px mean, "
                f"{np.nanmax(outcome.residual_px[ok]) if ok.any() else float('nan'):.2f} px max")
        click.echo(line)
        if outcome.model_features is not None:
            click.echo(f"{outcome.output}: {outcome.model_features} feature(s) started at "
                       f"the depths of {init_model}")
        if outcome.smoothed_message is not None:
            click.echo(f"{outcome.output}: {outcome.smoothed_message}")
        for path in outcome.plots:
            click.echo(f"plot: {path}")


@head_ekf.command("warp", context_settings={"max_content_width": 100})
@click.argument("landmarks", type=click.Path(path_type=Path, dir_okay=False))
@_camera_options
@click.option("--depth", "depth_mm", required=True, type=_POSITIVE, metavar="Z0",
              help="Distance from the camera to the centre of the head, mm (sets the scale).")
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="Warped head model to write (HDF5, docs/head_ekf.md).")
@click.option("--image", type=click.Path(path_type=Path, dir_okay=False),
              help="The frontal image: texture (vertex colours) for the model.")
@click.option("--mesh", "mesh_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Also write the warped mesh (.ply, .glb or .obj; textured with --image).")
@click.option("--model", "model_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Head model to warp [default: the generic model shipped with hiatrack].")
@click.option("--frame", type=int, default=-1, show_default=True,
              help="Frame number of the frontal view (attach poses the model there; "
                   "the filter's --init-model must start there).")
@click.pass_context
def warp(ctx, landmarks, calibration, camera_name, focal_px, size, depth_mm, output, image,
         mesh_path, model_path, frame):
    """Warp a head model to a frontal view (§5.3, Figure 5.1).

    LANDMARKS is a landmarks.csv (name,u,v) with the model landmarks in the
    frontal image: r_eye_outer, r_eye_inner, l_eye_inner, l_eye_outer,
    r_nostril, l_nostril, r_mouth, l_mouth, chin, top, r_side, l_side (the
    four eye corners are required; r_ is the side on the image's left).
    """
    from hiatrack.actions.head_ekf import image_geometry, run_warp

    geometry = image_geometry(calibration, camera_name, focal_px, size)
    outcome = run_warp(landmarks, output, geometry, depth_mm, image_path=image,
                       model_path=model_path, mesh_path=mesh_path, frame=frame,
                       command=ctx.obj["command"])
    if not ctx.obj["quiet"]:
        d = outcome.landmark_depths
        eyes = ", ".join(f"{k} {d[k]:.0f}" for k in ("r_eye_outer", "r_eye_inner",
                                                     "l_eye_inner", "l_eye_outer") if k in d)
        click.echo(f"{outcome.output}: {len(outcome.warp.landmark_names)} landmarks, Z scale "
                   f"{outcome.warp.z_scale:.3f}; landmark depths (mm): {eyes}")
        if outcome.mesh_path is not None:
            click.echo(f"mesh: {outcome.mesh_path}")


@head_ekf.command("attach", context_settings={"max_content_width": 100})
@click.argument("ekf", type=click.Path(path_type=Path, dir_okay=False))
@click.argument("outlines", type=click.Path(path_type=Path, dir_okay=False))
@click.argument("model", type=click.Path(path_type=Path, dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="Attachment points to write (.ply point cloud, head frame, mm).")
@click.option("--mesh", "mesh_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Also write the outline strips as a mesh (.ply, .glb or .obj; Figure 5.7).")
@click.option("--model-frame", type=int, default=None,
              help="Frame number whose EKF pose places the model [default: the model's "
                   "--frame, else the EKF's first frame].")
@click.option("--max-distance", "max_distance_mm", type=_POSITIVE, default=30.0,
              show_default=True, metavar="MM",
              help="Drop outline rays passing farther than this from the model's contour.")
@click.option("--samples", type=click.IntRange(min=3), default=48, show_default=True,
              help="Points per outline in the mesh.")
@click.option("--smoothed", is_flag=True,
              help="Move the model with the smoothed track (/smoothed_*, written by "
                   "head-ekf --smooth) instead of the filter's.")
@click.option("--lagged", is_flag=True,
              help="Move the model with the fixed-lag track (/lagged_*, written by "
                   "head-ekf --lag) instead of the filter's.")
@click.pass_context
def attach(ctx, ekf, outlines, model, output, mesh_path, model_frame, max_distance_mm,
           samples, smoothed, lagged):
    """Attachment points from head outlines (§5.3, Figures 5.7-5.8).

    EKF is the filter's ekf.h5, OUTLINES an outlines.csv (frame,point,u,v),
    MODEL the warped model of `hiatrack head-ekf warp`. In every frame the
    model is moved with the EKF motion; each outline point's ray is matched
    to the nearest vertex of the model's occluding contour, and the ray's
    closest point to it, in the head frame, is kept.
    """
    from hiatrack.actions.head_ekf import run_attach

    outcome = run_attach(ekf, outlines, model, output, model_frame=model_frame,
                         mesh_path=mesh_path, max_distance_mm=max_distance_mm,
                         samples=samples, progress=ctx.obj["progress"], smoothed=smoothed,
                         lagged=lagged)
    if not ctx.obj["quiet"]:
        import numpy as np

        att = outcome.attachments
        click.echo(f"{outcome.output}: {len(att.points_head)} attachment points from "
                   f"{outcome.n_frames} frames; ray-to-contour distance "
                   f"{np.median(att.ray_distance):.1f} mm median")
        if outcome.mesh_path is not None:
            click.echo(f"mesh: {outcome.mesh_path}")
