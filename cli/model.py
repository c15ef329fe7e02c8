"""``hiatrack model ...``: body-model utilities."""

from __future__ import annotations

from pathlib import Path

import click


def _resolution(ctx, param, value):
    try:
        n_u, n_v = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter("expected NUxNV, e.g. 17x24") from None
    if n_u < 3 or n_v < 3:
        raise click.BadParameter("both counts must be at least 3")
    return n_u, n_v


@click.group(context_settings={"max_content_width": 100})
def model():
    """Body-model utilities: write the default model, export a posed mesh."""


@model.command("export", context_settings={"max_content_width": 100})
@click.argument("model_json", metavar="MODEL")
@click.argument("output", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--pose", "pose_text", metavar="POSE",
              help="Pose to export: 22 comma-separated numbers in FORMATS.md order (mm, deg), "
                   "or name=value pairs, e.g. 'l_shoulder_elevation=90,l_elbow_flexion=45' "
                   "(the others at rest, standing on the floor) [default: the rest pose].")
@click.option("--resolution", default="17x24", show_default=True, callback=_resolution,
              help="Surface samples per part: latitudes x longitudes.")
@click.option("--no-limits", is_flag=True,
              help="Export poses outside the joint limits of Table 3.1 too.")
@click.pass_context
def export(ctx, model_json, output, pose_text, resolution, no_limits):
    """Export MODEL (a model.json, or 'default') posed as a closed mesh to
    OUTPUT (.glb, .ply or .obj; millimetres, world frame, one colour per part)."""
    from hiatrack.actions.model import export_mesh

    summary = export_mesh(model_json, output, pose_text=pose_text, resolution=resolution,
                          check_limits=not no_limits)
    if not ctx.obj["quiet"]:
        click.echo(f"wrote {output} ({summary['vertices']} vertices, {summary['faces']} faces)")


@model.command("default", context_settings={"max_content_width": 100})
@click.argument("output", type=click.Path(path_type=Path, dir_okay=False))
@click.pass_context
def default(ctx, output):
    """Write the default model (an average adult, docs/body_model.md) to OUTPUT
    (model.json, FORMATS.md), e.g. to edit or to track before acquire-model."""
    from hiatrack.actions.model import write_default_model

    write_default_model(output)
    if not ctx.obj["quiet"]:
        click.echo(f"wrote {output}")
