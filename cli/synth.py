"""``hiatrack synth ...``: synthetic data with ground truth."""

from __future__ import annotations

from pathlib import Path

import click


@click.group(context_settings={"max_content_width": 100})
def synth():
    """Make synthetic captures and recordings with ground truth (they feed the
    bundled fixtures, the tests and the experiments)."""


def _size(ctx, param, value):
    try:
        w, h = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter("expected WIDTHxHEIGHT, e.g. 640x480") from None
    if w <= 0 or h <= 0:
        raise click.BadParameter("width and height must be positive")
    return w, h


@synth.command("calibration", context_settings={"max_content_width": 100})
@click.argument("out", type=click.Path(path_type=Path, file_okay=False))
@click.option("--board", "board_type", type=click.Choice(["checkerboard", "charuco"]),
              default="checkerboard", show_default=True, help="Calibration target.")
@click.option("--columns", type=click.IntRange(min=2), default=None,
              help="Checkerboard inner corners per row / ChArUco squares per row "
                   "[default: 11 / 7].")
@click.option("--rows", type=click.IntRange(min=2), default=None,
              help="Checkerboard inner corners per column / ChArUco squares per column "
                   "[default: 8 / 5].")
@click.option("--square", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="MM", help="Square side, mm [default: 70 / 120].")
@click.option("--marker", type=click.FloatRange(min=0, min_open=True), default=None,
              metavar="MM", help="ChArUco marker side, mm [default: 0.75 of the square].")
@click.option("--dictionary", default="DICT_4X4_50", show_default=True,
              help="ChArUco dictionary.")
@click.option("--frames", type=click.IntRange(min=1), default=24, show_default=True,
              help="Synchronized extrinsics frames (the board facing one or two cameras).")
@click.option("--intrinsic-views", type=click.IntRange(min=0), default=14, show_default=True,
              help="Close-up intrinsics views per camera (0: none).")
@click.option("--floor-frame/--no-floor-frame", default=True, show_default=True,
              help="Add a last extrinsics frame with the board lying on the floor.")
@click.option("--cameras", type=click.IntRange(min=2), default=4, show_default=True,
              help="Cameras, evenly around the room (4: FRONT, RIGHT, BACK, LEFT in its "
                   "corners; 2: two neighbouring corners).")
@click.option("--size", default="640x480", show_default=True, callback=_size,
              help="Image size WIDTHxHEIGHT.")
@click.option("--no-distortion", is_flag=True, help="Ideal lenses (no distortion).")
@click.option("--noise", type=click.FloatRange(min=0), default=1.5, show_default=True,
              help="Sensor noise, grey levels (standard deviation).")
@click.option("--blur", type=click.FloatRange(min=0), default=0.6, show_default=True,
              help="Optical blur, pixels (Gaussian sigma).")
@click.option("--supersample", type=click.IntRange(min=1, max=8), default=3, show_default=True,
              help="Samples per pixel side (anti-aliasing).")
@click.option("--format", "image_format", type=click.Choice(["png", "jpg"]), default="png",
              show_default=True, help="Image file format.")
@click.option("--jpeg-quality", type=click.IntRange(50, 100), default=90, show_default=True,
              help="JPEG quality with --format jpg.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Random seed: the same seed gives the same capture, bit for bit.")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")
@click.pass_context
def calibration(ctx, out, board_type, columns, rows, square, marker, dictionary, frames,
                intrinsic_views, floor_frame, cameras, size, no_distortion, noise, blur,
                supersample, image_format, jpeg_quality, seed, overwrite):
    """Render a calibration capture of a virtual rig into OUT, with the true
    calibration in OUT/ground_truth/.

    The default rig is the dissertation's: 4 cameras in the corners of a 6 m
    room facing its centre, fields of view of about 30 degrees, 640x480.
    """
    from hiatrack.actions.synth_calibration import (
        check_replaceable,
        make_capture,
        write_synthetic_capture,
    )
    from hiatrack.errors import HiatrackError

    if out.exists():  # before minutes of rendering
        if not overwrite:
            raise HiatrackError(f"{out}: already exists (use --overwrite to replace it)")
        check_replaceable(out.resolve())
    capture = make_capture(
        board_type=board_type, columns=columns, rows=rows, square=square, marker=marker,
        dictionary=dictionary, frames=frames, intrinsic_views=intrinsic_views,
        floor_frame=floor_frame, cameras=cameras, size=size, distortion=not no_distortion,
        noise=noise, blur=blur, supersample=supersample, seed=seed,
        progress=ctx.obj["progress"])
    write_synthetic_capture(out, capture, image_format=image_format, jpeg_quality=jpeg_quality,
                            seed=seed, overwrite=overwrite)
    if not ctx.obj["quiet"]:
        n = sum(len(v) for v in capture.intrinsics.values()) + len(capture.extrinsics) * len(
            capture.rig)
        click.echo(f"{out}: {len(capture.rig)} cameras, {n} images, board "
                   f"{capture.board.describe()}; truth in {out / 'ground_truth'}")


def _positive_size(ctx, param, value):
    return None if value is None else _size(ctx, param, value)


@synth.command("recording", context_settings={"max_content_width": 100})
@click.argument("out", type=click.Path(path_type=Path, file_okay=False))
@click.option("--motion", default="two-elbow-rotation", show_default=True, metavar="NAME|FILE",
              help="A built-in motion (two-elbow-rotation, turn-walk, wave, handshake) or a "
                   "motion file (TOML, see docs/motions.md).")
@click.option("--frames", type=click.IntRange(min=1), default=None,
              help="Length of a built-in motion [default: its own, 20-40 frames].")
@click.option("--fps", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Frame rate of a built-in motion [default: 25].")
@click.option("--model", "model_file", type=click.Path(path_type=Path, dir_okay=False),
              default=None, help="Body model (model.json) [default: the default adult].")
@click.option("--calibration", "calibration_file",
              type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Cameras (calibration.toml) with a floor world frame (+Z up) [default: "
                   "4 cameras in the corners of a 6 m room].")
@click.option("--size", default=None, callback=_positive_size,
              help="Image size WIDTHxHEIGHT of the built-in cameras [default: 640x480].")
@click.option("--no-distortion", is_flag=True, help="Ideal lenses in the built-in cameras.")
@click.option("--supersample", type=click.IntRange(min=1, max=8), default=1, show_default=True,
              help="Rays per pixel side (anti-aliasing; slow).")
@click.option("--blur", type=click.FloatRange(min=0), default=0.7, show_default=True,
              help="Optical blur, pixels (Gaussian sigma).")
@click.option("--noise", type=click.FloatRange(min=0), default=2.0, show_default=True,
              help="Sensor noise, grey levels (standard deviation).")
@click.option("--motion-blur", type=click.IntRange(min=1, max=16), default=1,
              show_default=True, help="Renders averaged per frame (1: no motion blur).")
@click.option("--shutter", type=click.FloatRange(min=0, max=1), default=0.5, show_default=True,
              help="Exposure time as a fraction of the frame interval (with --motion-blur).")
@click.option("--camera-error-deg", type=click.FloatRange(min=0), default=0.0,
              show_default=True,
              help="Render with every camera turned by this angle (random axis); the "
                   "recording keeps the true calibration.")
@click.option("--camera-error-mm", type=click.FloatRange(min=0), default=0.0,
              show_default=True,
              help="Render with every camera moved by this distance (random direction).")
@click.option("--format", "image_format", type=click.Choice(["jpg", "png"]), default="jpg",
              show_default=True, help="Frame file format (backgrounds are PNG).")
@click.option("--jpeg-quality", type=click.IntRange(50, 100), default=90, show_default=True,
              help="JPEG quality with --format jpg.")
@click.option("--frames-range", default=None, metavar="START:STOP",
              help="Write only these frames' images (STOP exclusive), e.g. to check a "
                   "bundled fixture quickly; the ground truth is written in full.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Random seed: the same seed gives the same recording, bit for bit.")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it is a synthetic folder.")
@click.pass_context
def recording(ctx, out, motion, frames, fps, model_file, calibration_file, size, no_distortion,
              supersample, blur, noise, motion_blur, shutter, camera_error_deg,
              camera_error_mm, image_format, jpeg_quality, frames_range, seed, overwrite):
    """Render a multi-view recording of people moving in a cluttered room
    into OUT (FORMATS.md "Recording"), with the true poses in
    OUT/ground_truth/track.h5.
    """
    from hiatrack.actions.synth_recording import RecordingSettings, write_recording
    from hiatrack.errors import HiatrackError

    if calibration_file is not None and (size is not None or no_distortion):
        raise HiatrackError("--size and --no-distortion apply to the built-in cameras, not "
                            f"to {calibration_file}")
    settings = RecordingSettings(
        motion=motion, frames=frames, fps=fps,
        model=None if model_file is None else str(model_file),
        calibration=None if calibration_file is None else str(calibration_file),
        size=size or (640, 480), distortion=not no_distortion, supersample=supersample,
        blur=blur, noise=noise, motion_blur=motion_blur, shutter=shutter,
        camera_error_deg=camera_error_deg, camera_error_mm=camera_error_mm,
        image_format=image_format, jpeg_quality=jpeg_quality, seed=seed)
    path = write_recording(out, settings, frames_range=frames_range, overwrite=overwrite,
                           progress=ctx.obj["progress"])
    if not ctx.obj["quiet"]:
        from hiatrack.io.calibration_toml import read_calibration

        cams = read_calibration(path / "calibration.toml").names
        n = len(list((path / cams[0]).iterdir()))
        click.echo(f"{out}: {len(cams)} cameras x {n} frames; truth in "
                   f"{out / 'ground_truth' / 'track.h5'}")


@synth.command("acquisition", context_settings={"max_content_width": 100})
@click.argument("out", type=click.Path(path_type=Path, file_okay=False))
@click.option("--model", "model_file", type=click.Path(path_type=Path, dir_okay=False),
              default=None, help="Body model (model.json) [default: the default adult].")
@click.option("--size", default="640x480", show_default=True, callback=_size,
              help="Image size WIDTHxHEIGHT.")
@click.option("--blur", type=click.FloatRange(min=0), default=0.7, show_default=True,
              help="Optical blur, pixels (Gaussian sigma).")
@click.option("--noise", type=click.FloatRange(min=0), default=2.0, show_default=True,
              help="Sensor noise, grey levels (standard deviation).")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Random seed (room, clothes, noise).")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it is a synthetic folder.")
@click.pass_context
def acquisition(ctx, out, model_file, size, blur, noise, seed, overwrite):
    """Render the two model-acquisition views (FORMATS.md "Model acquisition
    views") of a body model into OUT: FRONT and SIDE images with part
    labels, the subject upright with the upper arms raised 25 degrees
    sideways; the true model in OUT/ground_truth/model.json.
    """
    from hiatrack.actions.synth_recording import AcquisitionSettings, write_acquisition

    settings = AcquisitionSettings(model=None if model_file is None else str(model_file),
                                   size=size, blur=blur, noise=noise, seed=seed)
    write_acquisition(out, settings, overwrite=overwrite)
    if not ctx.obj["quiet"]:
        click.echo(f"{out}: FRONT and SIDE views with labels; truth in "
                   f"{out / 'ground_truth' / 'model.json'}")


@synth.command("head", context_settings={"max_content_width": 100})
@click.argument("out", type=click.Path(path_type=Path, file_okay=False))
@click.option("--frames", type=click.IntRange(min=2), default=91, show_default=True,
              help="Frames of the turn.")
@click.option("--yaw-start", type=float, default=-90.0, show_default=True, metavar="DEG",
              help="Head turn at the first frame (0: frontal, ±90: profiles).")
@click.option("--yaw-end", type=float, default=90.0, show_default=True, metavar="DEG",
              help="Head turn at the last frame.")
@click.option("--noise", "noise_px", type=click.FloatRange(min=0), default=0.0,
              show_default=True, metavar="PX",
              help="Δn: uniform noise in [-Δn, Δn] pixels on every track coordinate.")
@click.option("--outline-noise", "outline_noise_px", type=click.FloatRange(min=0), default=0.0,
              show_default=True, metavar="PX", help="The same on the outline points.")
@click.option("--focal", "focal_px", type=click.FloatRange(min=0, min_open=True),
              default=1700.0, show_default=True, metavar="F", help="Focal length, pixels.")
@click.option("--size", default="760x484", show_default=True, callback=_size,
              help="Image size WIDTHxHEIGHT.")
@click.option("--distance", "distance_mm", type=click.FloatRange(min=0, min_open=True),
              default=1300.0, show_default=True, metavar="MM",
              help="Depth of the head centre at the start.")
@click.option("--max-view-angle", "max_view_angle_deg", type=click.FloatRange(0, 90, min_open=True),
              default=80.0, show_default=True, metavar="DEG",
              help="A feature is tracked while its surface normal is within this angle of "
                   "the direction to the camera.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Random seed of the noise.")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it is a synthetic head folder.")
@click.pass_context
def head(ctx, out, frames, yaw_start, yaw_end, noise_px, outline_noise_px, focal_px, size,
         distance_mm, max_view_angle_deg, seed, overwrite):
    """Write a synthetic head sequence into OUT (chapter 5): a head turning
    from one profile to the other in front of one camera, with tracks.csv
    (eye and mouth corners, nostrils, skin marks, each tracked while it faces
    the camera), outlines.csv (the head's outline per frame),
    calibration.toml, frontal.png with frontal_landmarks.csv, and the true
    structure and motion in OUT/ground_truth/ (docs/head_ekf.md).
    """
    from hiatrack.actions.head_ekf import write_head_sequence
    from hiatrack.synth.head import HeadSequenceSpec

    spec = HeadSequenceSpec(size=size, focal_px=focal_px, frames=frames,
                            yaw_start_deg=yaw_start, yaw_end_deg=yaw_end,
                            distance_mm=distance_mm, noise_px=noise_px,
                            outline_noise_px=outline_noise_px,
                            max_view_angle_deg=max_view_angle_deg)
    path = write_head_sequence(out, spec, seed=seed, overwrite=overwrite,
                               command=ctx.obj["command"])
    if not ctx.obj["quiet"]:
        from hiatrack.io.head_h5 import read_head_truth

        truth = read_head_truth(path / "ground_truth" / "truth.h5")
        click.echo(f"{out}: {frames} frames, {len(truth.feature_ids)} features, frontal view "
                   f"at frame {truth.attrs['frontal_frame']}; truth in {out / 'ground_truth'}")
