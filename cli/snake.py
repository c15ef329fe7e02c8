"""``hiatrack snake IMAGES --init contour.json -o contours.h5``."""

from __future__ import annotations

from pathlib import Path

import click


def _grid(ctx, param, value):
    try:
        a, b = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter("expected NORMALxALONG, e.g. 3x3") from None
    if a < 1 or b < 1 or a % 2 == 0 or b % 2 == 0:
        raise click.BadParameter("both counts must be odd and >= 1")
    return a, b


_POSITIVE = click.FloatRange(min=0, min_open=True)
_ODD_HELP = " (odd)"


@click.command(context_settings={"max_content_width": 100})
@click.argument("images", type=click.Path(path_type=Path))
@click.option("--init", "init", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="Initial contour, contour.json (FORMATS.md): points and optional tangents, "
                   "pixels of the first image.")
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="contours.h5 to write (FORMATS.md, 'Contours').")
@click.option("--video", type=click.Path(path_type=Path, dir_okay=False),
              help="Overlay video (.mp4 or .avi): contour and control points on every frame.")
@click.option("--png", "png_dir", type=click.Path(path_type=Path, file_okay=False),
              help="Folder for overlay frames 000000.png, 000001.png, ...")
@click.option("--show-search", is_flag=True,
              help="Draw the DP search region in the overlays (Figure 4.1b): per segment the "
                   "cubics at the ends of the tangent-direction range, and the position grids.")
@click.option("--fps", type=_POSITIVE, default=25.0, show_default=True,
              help="Frame rate of the overlay video.")
# energy (§4.3, §4.6)
@click.option("--energy", "energy_kind", type=click.Choice(["direction", "magnitude", "region"]),
              default="direction", show_default=True,
              help="Image term: gradient along the contour normal, gradient magnitude, or "
                   "grey-level mean/variance either side of each segment (Figure 4.4).")
@click.option("--polarity", type=click.Choice(["auto", "any", "positive", "negative"]),
              default="auto", show_default=True,
              help="Which way the grey level rises across the contour (along its normal, "
                   "which points into a contour drawn clockwise on the screen): measured on "
                   "the initial contour (auto), either way (any), or fixed.")
@click.option("--weight", "external_weight", type=_POSITIVE, default=4.0, show_default=True,
              help="Weight of the image term against the shape prior.")
@click.option("--no-conditioning", is_flag=True,
              help="Use the plain Sobel magnitude (scaled by its 99th percentile) instead of "
                   "the conditioned Sobel image of §4.6.")
@click.option("--condition-window", type=click.IntRange(min=3), default=15, show_default=True,
              metavar="N", help="Side of the conditioning neighbourhood, pixels" + _ODD_HELP
              + ".")
@click.option("--blur", "blur_sigma", type=click.FloatRange(min=0), default=1.0,
              show_default=True, metavar="PX", help="Gaussian blur before the Sobel operator.")
# prior (eq. 4.10-4.11)
@click.option("--sigma-position", type=_POSITIVE, default=8.0, show_default=True, metavar="PX",
              help="Prior σ of the control point positions around the expected contour.")
@click.option("--sigma-length", type=_POSITIVE, default=0.5, show_default=True,
              help="Prior σ of the tangent lengths, relative to the expected length.")
@click.option("--sigma-direction", type=_POSITIVE, default=30.0, show_default=True,
              metavar="DEG", help="Prior σ of the tangent directions (large: corners may "
                                  "form freely, e.g. from points-only initial contours).")
# DP search (§4.4, §4.6)
@click.option("--grid", default="3x3", show_default=True, callback=_grid,
              help="Candidate positions per control point: NORMALxALONG, odd counts across "
                   "and along the contour.")
@click.option("--step", "step_px", type=_POSITIVE, default=2.0, show_default=True, metavar="PX",
              help="Grid spacing at the start of a pyramid level (pixels of that level).")
@click.option("--lengths", "n_lengths", type=click.IntRange(min=1), default=3,
              show_default=True, help="N_l, tangent lengths per tangent" + _ODD_HELP + ".")
@click.option("--directions", "n_directions", type=click.IntRange(min=1), default=9,
              show_default=True, help="N_φ, tangent directions per tangent" + _ODD_HELP + ".")
@click.option("--length-range", type=click.FloatRange(min=0), default=0.3, show_default=True,
              help="Tangent lengths span l·exp(±RANGE) at the start.")
@click.option("--direction-range", type=click.FloatRange(min=0), default=20.0,
              show_default=True, metavar="DEG",
              help="Tangent directions span ±DEG at the start.")
@click.option("--min-step", type=_POSITIVE, default=0.25, show_default=True, metavar="PX",
              help="Stop when the grid spacing has shrunk below this.")
@click.option("--max-passes", type=click.IntRange(min=1), default=20, show_default=True,
              help="Most DP passes per pyramid level.")
@click.option("--closed-mode", type=click.Choice(["exact", "single-pass"]), default="exact",
              show_default=True,
              help="Closed contours: exact DP (repeated over the first point) or the "
                   "single-pass approximation.")
@click.option("--prune", "prune_keep", type=click.IntRange(min=0), default=4, show_default=True,
              help="Keep this many candidate positions per point, by gradient strength and "
                   "direction (0: no pruning).")
@click.option("--levels", type=click.IntRange(min=1), default=2, show_default=True,
              help="Image pyramid levels, coarse to fine (1: the image only).")
@click.option("--later-levels", type=click.IntRange(min=1), default=1, show_default=True,
              help="Pyramid levels in frames after the first (template matching has placed "
                   "the contour there).")
# tracking (§4.5)
@click.option("--no-transform-search", is_flag=True,
              help="Skip template matching: the DP alone follows the contour.")
@click.option("--translation-range", type=click.FloatRange(min=0), default=10.0,
              show_default=True, metavar="PX", help="Template matching: translations ±PX.")
@click.option("--rotation-range", type=click.FloatRange(min=0), default=6.0, show_default=True,
              metavar="DEG", help="Template matching: rotations ±DEG.")
@click.option("--scale-range", type=click.FloatRange(min=0, max=1, max_open=True),
              default=0.06, show_default=True, help="Template matching: scales 1±RANGE.")
@click.option("--match-blur", type=click.FloatRange(min=0), default=2.0, show_default=True,
              metavar="PX", help="Template matching: blur of the gradient image.")
@click.option("--prediction", type=click.Choice(["constant", "polynomial"]),
              default="constant", show_default=True,
              help="Prediction of the next transformation: the last one, or a polynomial "
                   "fitted to the last ones.")
@click.option("--prediction-order", type=click.IntRange(min=0), default=1, show_default=True,
              help="Order of the polynomial prediction.")
@click.option("--prediction-window", type=click.IntRange(min=1), default=4, show_default=True,
              help="Transformations the polynomial is fitted to.")
@click.option("--samples-per-segment", type=click.IntRange(min=1), default=16,
              show_default=True, help="Points per segment in /polyline of the output.")
@click.pass_context
def snake(ctx, images, init, output, video, png_dir, show_search, fps, energy_kind, polarity,
          external_weight, no_conditioning, condition_window, blur_sigma, sigma_position,
          sigma_length, sigma_direction, grid, step_px, n_lengths, n_directions, length_range,
          direction_range, min_step, max_passes, closed_mode, prune_keep, levels, later_levels,
          no_transform_search, translation_range, rotation_range, scale_range, match_blur,
          prediction, prediction_order, prediction_window, samples_per_segment):
    """Find a Hermite deformable contour in an image, or track it through a
    sequence (chapter 4).

    IMAGES is one image, a folder of images (natural order) or a video. The
    contour is found near the initial one by dynamic programming over
    candidate control points and tangents (§4.4), coarse to fine over an image
    pyramid, minimizing an image term and a shape prior around the expected
    contour (§4.3). In a sequence every frame first finds the contour's
    translation, rotation and scale by template matching on a blurred
    gradient image around the predicted one, then its deformation by DP
    (§4.5).

    Writes OUTPUT (HDF5, atomically) and, if asked, overlay frames.
    """
    from hiatrack.actions.snake import SnakeOptions, run_snake
    from hiatrack.contours import (
        EnergyConfig,
        SearchConfig,
        ShapePrior,
        TrackingConfig,
        TransformSearchConfig,
    )
    from hiatrack.errors import HiatrackError

    for name, value in (("--condition-window", condition_window), ("--lengths", n_lengths),
                        ("--directions", n_directions)):
        if value % 2 == 0:
            raise HiatrackError(f"{name} must be odd, got {value}")
    if video is not None and video.suffix.lower() not in (".mp4", ".avi"):
        raise HiatrackError(f"{video}: --video needs a .mp4 or .avi name")
    config = TrackingConfig(
        energy=EnergyConfig(kind=energy_kind, polarity=polarity,
                            external_weight=external_weight, blur_sigma=blur_sigma,
                            conditioned=not no_conditioning, window=condition_window),
        prior=ShapePrior(sigma_position, sigma_length, sigma_direction),
        search=SearchConfig(grid=grid, step_px=step_px, n_lengths=n_lengths,
                            n_directions=n_directions, length_range=length_range,
                            direction_range_deg=direction_range, min_step_px=min_step,
                            max_passes=max_passes, closed_mode=closed_mode,
                            prune_keep=prune_keep, levels=levels),
        transform=TransformSearchConfig(enabled=not no_transform_search,
                                        translation_range_px=translation_range,
                                        rotation_range_deg=rotation_range,
                                        scale_range=scale_range, blur_sigma=match_blur),
        prediction=prediction, prediction_order=prediction_order,
        prediction_window=prediction_window, later_levels=later_levels)
    options = SnakeOptions(video=video, png_dir=png_dir, show_search=show_search, fps=fps,
                           samples_per_segment=samples_per_segment,
                           progress=ctx.obj["progress"], command=ctx.obj["command"])
    outcome = run_snake(images, init, output, config, options)
    if not ctx.obj["quiet"]:
        click.echo(format_summary(outcome))


def format_summary(outcome) -> str:
    """The lines printed after a run."""
    import numpy as np

    results = outcome.results
    energy = np.array([r.energy for r in results])
    converged = sum(r.converged for r in results)
    first = results[0].contour
    lines = [f"{outcome.output}: {len(results)} frame(s), {first.n_points} control points "
             f"({'closed' if first.closed else 'open'}), energy {energy.mean():.3f} mean, "
             f"{energy.max():.3f} max; DP converged in {converged}/{len(results)}"]
    for path in (outcome.video, outcome.png_dir):
        if path is not None:
            lines.append(f"overlay: {path}")
    return "\n".join(lines)
