"""``hiatrack calibrate CAPTURE -o calibration.toml``."""

from __future__ import annotations

from pathlib import Path

import click


@click.command(context_settings={"max_content_width": 100})
@click.argument("capture", type=click.Path(path_type=Path, file_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="calibration.toml to write (Anipose/Pose2Sim layout, FORMATS.md).")
@click.option("--report", type=click.Path(path_type=Path, dir_okay=False),
              help="Where to write the report [default: calibration_report.json beside OUTPUT].")
@click.option("--reference", metavar="NAME",
              help="Reference camera, whose frame is the world unless --floor-frame is given "
                   "[default: the first camera in name order].")
@click.option("--floor-frame", metavar="FILE",
              help="An extrinsics frame (file name, e.g. 000042.png) in which the board lies on "
                   "the floor: the world becomes the floor, +Z up, origin at board corner 0.")
@click.option("--no-distortion", is_flag=True,
              help="Pure pinhole as in the dissertation: one focal length and the principal "
                   "point, no lens distortion.")
@click.option("--fit-k3", is_flag=True,
              help="Also fit the sixth-order radial term k3 (OpenCV's default model); by default "
                   "k3 = 0, which suits lenses of moderate field of view.")
@click.option("--loss", type=click.Choice(["huber", "soft_l1", "cauchy", "linear"]),
              default="huber", show_default=True,
              help="Robust loss of the bundle adjustment.")
@click.option("--loss-scale", type=click.FloatRange(min=0, min_open=True), default=1.0,
              show_default=True, metavar="PX",
              help="Reprojection error (px) where the robust loss starts to bend.")
@click.option("--max-evaluations", type=click.IntRange(min=1), default=200, show_default=True,
              help="Limit on the bundle adjustment's function evaluations.")
@click.option("--epipolar-check", "epipolar_dir",
              type=click.Path(path_type=Path, file_okay=False), metavar="DIR",
              help="Write Figure 3.9 mosaics (reference-view corners and their epipolar lines in "
                   "every other view) to DIR and add the mean point-to-line distance to the "
                   "report.")
@click.option("--epipolar-max-frames", type=click.IntRange(min=0), default=0, show_default=True,
              help="At most this many mosaics, evenly spread (0: one per frame checked); the "
                   "distances always use every frame.")
@click.option("-j", "--jobs", type=click.IntRange(min=0), default=0, show_default=True,
              help="Processes for the board detection (0: one per CPU).")
@click.option("--skip-bad-images", is_flag=True,
              help="Warn about unreadable images and count them in the report instead of "
                   "stopping.")
@click.pass_context
def calibrate(ctx, capture, output, report, reference, floor_frame, no_distortion, fit_k3, loss,
              loss_scale, max_evaluations, epipolar_dir, epipolar_max_frames, jobs,
              skip_bad_images):
    """Calibrate every camera of a rig from images of a board (§3.7).

    CAPTURE holds board.toml, optional intrinsics/<camera>/ images (the board
    close to one camera) and extrinsics/<camera>/ images taken at the same
    instants by all cameras (same file name, same instant). Checkerboards and
    ChArUco boards are detected; each camera's intrinsics come from its
    intrinsics/ images (or its extrinsics/ ones), camera pairs that saw the
    board together are chained to the reference camera, and everything is
    refined by a sparse bundle adjustment.

    Writes OUTPUT and calibration_report.json (per-camera and per-pair RMS,
    and the two-chain deviations of eq. 3.25-3.27), both atomically.
    """
    from hiatrack.actions.calibrate import CalibrateOptions, run_calibrate
    from hiatrack.calibration.rig_calibration import CalibrationConfig
    from hiatrack.errors import HiatrackError

    if no_distortion and fit_k3:
        raise HiatrackError("--no-distortion and --fit-k3 contradict each other")
    model = "pinhole" if no_distortion else ("full" if fit_k3 else "fix_k3")
    config = CalibrationConfig(intrinsics_model=model, reference=reference,
                               floor_frame=floor_frame, loss=loss, loss_scale_px=loss_scale,
                               max_evaluations=max_evaluations)
    options = CalibrateOptions(report=report, epipolar_dir=epipolar_dir,
                               epipolar_max_frames=epipolar_max_frames,
                               skip_bad_images=skip_bad_images, progress=ctx.obj["progress"],
                               command=ctx.obj["command"], jobs=jobs)
    outcome = run_calibrate(capture, output, config, options)
    if not ctx.obj["quiet"]:
        click.echo(format_summary(outcome))


def format_summary(outcome) -> str:
    """The short table printed after a calibration."""
    res, rep = outcome.result, outcome.report
    lines = [f"{outcome.output}: {len(res.rig)} cameras, world = {res.rig.world}, "
             f"RMS {res.rms_px:.3f} px (start {res.initial_rms_px:.3f} px)"
             + ("" if res.converged else "  [bundle adjustment did not converge]")]
    lines.append(f"{'camera':<10} {'RMS px':>7} {'views':>6} {'intr/extr':>10} {'fx':>9} "
                 f"{'fy':>9} {'cx':>7} {'cy':>7}  chain")
    for cam in res.rig:
        s = res.cameras[cam.name]
        lines.append(f"{cam.name:<10} {s.rms_px:7.3f} {s.views:6d} "
                     f"{f'{s.intrinsics_views}/{s.extrinsics_views}':>10} {cam.fx:9.2f} "
                     f"{cam.fy:9.2f} {cam.cx:7.2f} {cam.cy:7.2f}  "
                     f"{'-'.join(res.chains[cam.name])}")
    if res.pairs:
        lines.append(f"{'pair':<21} {'RMS px':>7} {'frames':>7}")
        for p in res.pairs:
            lines.append(f"{'-'.join(p.cameras):<21} {p.rms_px:7.3f} {p.shared_frames:7d}")
    if res.deviations:
        lines.append(f"{'two chains (eq. 3.25-3.27)':<43} {'dT_norm':>9} {'dRx deg':>8} "
                     f"{'dRy deg':>8} {'dRz deg':>8}")
        for d in res.deviations:
            chains = f"{'-'.join(d.chain_a)} | {'-'.join(d.chain_b)}"
            lines.append(f"{d.camera:<8} {chains:<34} {d.delta_t_normalized:9.5f} "
                         f"{d.delta_rx_deg:8.3f} {d.delta_ry_deg:8.3f} {d.delta_rz_deg:8.3f}")
    epi = rep.get("epipolar")
    if epi and epi.get("mean_distance_px") is not None:
        lines.append(f"epipolar check: mean {epi['mean_distance_px']:.3f} px over "
                     f"{epi['points']} points, {len(outcome.mosaics)} mosaic(s)")
    skipped = rep["skipped_images"]["count"]
    if skipped:
        lines.append(f"skipped {skipped} unreadable image(s)")
    lines.append(f"report: {outcome.report_path}")
    return "\n".join(lines)
