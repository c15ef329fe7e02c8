"""``hiatrack acquire-model``: body model acquisition from two views (§3.3)."""

from __future__ import annotations

from pathlib import Path

import click


@click.command("acquire-model", context_settings={"max_content_width": 100})
@click.argument("acquisition", type=click.Path(path_type=Path, file_okay=False))
@click.option("-o", "--output", type=click.Path(path_type=Path, dir_okay=False), required=True,
              help="Where to write the fitted model (model.json, FORMATS.md).")
@click.option("--calibration", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="calibration.toml of the two cameras [default: ACQUISITION/calibration.toml].")
@click.option("--overlay", "overlay_dir", type=click.Path(path_type=Path, file_okay=False),
              default=None,
              help="Also write pictures into this folder: each view with the fitted model's "
                   "contours in white (Figure 3.2) and a shaded rendering of the whole model "
                   "(Figure 3.3).")
@click.option("--mesh", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="Also export the fitted model at rest (all angles zero, standing on the "
                   "floor) as a mesh (.glb, .ply or .obj), as 'hiatrack model export' does.")
@click.pass_context
def acquire_model(ctx, acquisition, output, calibration, overlay_dir, mesh):
    """Acquire a body model from a front and a side view (§3.3).

    ACQUISITION is a folder with two camera folders, each with image.png and
    labels.png (the part labels of FORMATS.md), and calibration.toml. The
    views must be roughly orthogonal: one facing the subject, one from the
    side, the subject upright with the upper arms raised sideways. Every
    part's 2-D axes are triangulated into 3-D axes and joints, and each
    part's super-quadric is fitted by a coarse-to-fine search that matches
    its projected contour to the part's labelled outline in both views
    (left and right limbs share one shape). See docs/acquisition.md.
    """
    from hiatrack.actions.acquire import run_acquire

    summary = run_acquire(acquisition, output, calibration=calibration, overlay=overlay_dir,
                          mesh=mesh, progress=ctx.obj["progress"])
    if not ctx.obj["quiet"]:
        click.echo(f"{summary.output}: model from {summary.front} (front) and {summary.side} "
                   f"(side), {summary.angle_deg:.0f} degrees apart; height "
                   f"{summary.height_mm:.0f} mm, mean contour distance "
                   f"{summary.mean_score_mm:.1f} mm, {summary.seconds:.1f} s")
