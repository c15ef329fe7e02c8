"""``hiatrack recognize template|match``: movement recognition with DTW (§3.6)."""

from __future__ import annotations

from pathlib import Path

import click


@click.group(context_settings={"max_content_width": 100})
def recognize():
    """Recognize movements in pose tracks by Dynamic Time Warping (§3.6).

    `template` cuts labelled reference patterns from a track; `match` runs
    them over a track and reports the dissimilarity curve D(t) of each
    (Figure 3.20b) and the detections. See docs/recognition.md.
    """


def _frame_ranges(ctx, param, value):
    from hiatrack.actions.recognize import parse_frame_range
    from hiatrack.errors import HiatrackError

    try:
        return tuple(parse_frame_range(v) for v in value)
    except HiatrackError as exc:
        raise click.BadParameter(str(exc)) from None


@recognize.command("template", context_settings={"max_content_width": 100})
@click.argument("track", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--params", metavar="NAMES",
              help="Pose parameters as features: comma-separated names or globs, e.g. "
                   "'l_shoulder_*,l_elbow_flexion' (the 22 names of FORMATS.md).")
@click.option("--joints", metavar="NAMES",
              help="Joints whose x, y, z relative to the root (mm, world axes) are features, "
                   "e.g. 'l_wrist,l_elbow' or 'l_wrist.z'.")
@click.option("--frames", "frames", multiple=True, required=True, metavar="START:STOP",
              callback=_frame_ranges,
              help="Track frames of a training pattern, STOP exclusive (10:25 is frames "
                   "10-24). Repeat for several patterns of the same movement.")
@click.option("--label", required=True, metavar="NAME",
              help="The movement's name (labels detections; no '/').")
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="Template file to write (HDF5, FORMATS.md); with --clusters K > 1, "
                   "STEM-1.h5 ... STEM-K.h5 beside it.")
@click.option("--human", type=click.IntRange(min=0), default=0, show_default=True,
              help="Which human of the track.")
@click.option("--normalization", type=click.Choice(["limits", "data"]), default="limits",
              show_default=True,
              help="Map features to [0, 1] by the joint limits of Table 3.1 (angles without "
                   "limits: +-180 deg; joints: +-1200 mm) or by the track's data range.")
@click.option("--clusters", type=click.IntRange(min=1), default=1, show_default=True,
              help="K reference patterns from the training patterns (k-medoids with the DTW "
                   "distance).")
@click.option("--variance-weights/--no-variance-weights", default=True, show_default=True,
              help="Weight each feature by the inverse spread of the training patterns warped "
                   "to their reference (needs 2 or more patterns per cluster).")
@click.option("--fill-gaps", type=click.IntRange(min=0), default=0, show_default=True,
              metavar="FRAMES",
              help="Interpolate runs of at most this many lost frames (status 2 or NaN).")
@click.pass_context
def template(ctx, track, params, joints, frames, label, output, human, normalization, clusters,
             variance_weights, fill_gaps):
    """Cut a labelled template (reference pattern) from TRACK.

    The features of the chosen frames, normalized to [0, 1], become the
    template; several --frames give several training patterns, of which
    --clusters K medoids are kept.
    """
    from hiatrack.actions.recognize import TemplateOptions, run_template

    options = TemplateOptions(params=params, joints=joints, frames=frames, label=label,
                              human=human, normalization=normalization, clusters=clusters,
                              weighting=variance_weights, fill_gaps=fill_gaps,
                              command=ctx.obj["command"])
    outcome = run_template(track, output, options)
    if not ctx.obj["quiet"]:
        for t, p in zip(outcome.templates, outcome.paths):
            extra = f", threshold {t.threshold:.4f}" if t.threshold is not None else ""
            click.echo(f"{p}: template {t.label}, {t.n_frames} frames x {t.spec.k} features "
                       f"({', '.join(t.spec.names)}), {t.members} pattern(s){extra}")


@recognize.command("match", context_settings={"max_content_width": 100})
@click.argument("track", type=click.Path(path_type=Path, dir_okay=False))
@click.argument("templates", nargs=-1, required=True,
                type=click.Path(path_type=Path, dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(path_type=Path, dir_okay=False),
              help="Match file to write (HDF5, FORMATS.md): D(t) and start per template, and "
                   "the detections.")
@click.option("--csv", "write_csv", is_flag=True,
              help="Also write STEM.csv (label,frame,dissimilarity,start) and "
                   "STEM_detections.csv beside OUTPUT.")
@click.option("--plot", type=click.Path(path_type=Path, dir_okay=False), metavar="PNG",
              help="Draw the templates (Figure 3.20a) and the curves with the detections "
                   "(Figure 3.20b).")
@click.option("--threshold", type=click.FloatRange(min=0), default=None, metavar="D",
              help="Detect where D(t) <= this (D: mean |difference| per feature, in normalized "
                   "units) [default: each template's own, written by `template`: half the "
                   "template's spread about its mean frame; 0.1 where a file has none].")
@click.option("--human", type=click.IntRange(min=0), default=0, show_default=True,
              help="Which human of the track.")
@click.option("--window", type=click.IntRange(min=1), default=None, metavar="N",
              help="Frames searched backwards from each frame [default: 2M - 1 for a template "
                   "of M frames, the longest a path with slope >= 1/2 covers].")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              metavar="T",
              help="Evaluate D(t) every T-th frame only (§3.6 speed-up).")
@click.option("--prune", is_flag=True,
              help="Skip frames whose window is far from the template in feature space (a "
                   "lower bound of D above the threshold; §3.6 speed-up). D stays exact "
                   "wherever it is below the threshold.")
@click.option("--start-weight", type=click.Choice(["eq3.19", "unit"]), default="eq3.19",
              show_default=True,
              help="Weight of a path's first frame: its position j in the window, as printed "
                   "in eq. 3.19, or 1 (D is then the plain mean over the path, and the fast "
                   "matcher is incremental).")
@click.option("--engine", type=click.Choice(["fast", "plain", "windows", "incremental", "numba"]),
              default="fast", show_default=True,
              help="Matcher: fast uses the compiled numba kernels when numba is installed, "
                   "else numpy: incremental where it applies (unit start weight), else windows; "
                   "plain runs one full DTW per frame (slow; same result).")
@click.option("--no-weights", is_flag=True,
              help="Ignore the templates' feature weights (plain L1 distance of eq. 3.16).")
@click.option("--fill-gaps", type=click.IntRange(min=0), default=0, show_default=True,
              metavar="FRAMES",
              help="Interpolate runs of at most this many lost frames; other lost frames "
                   "(status 2 or NaN) are never matched.")
@click.pass_context
def match(ctx, track, templates, output, write_csv, plot, threshold, human, window, every,
          prune, start_weight, engine, no_weights, fill_gaps):
    """Match TEMPLATES over TRACK: at every frame, the best match of each
    template ending there, searched backwards over a window (§3.6).

    Lost frames (status 2, NaN) are never part of a match; D(t) is NaN where
    no match can end (stream start, lost frames, skipped frames).
    """
    from hiatrack.actions.recognize import MatchOptions, run_match

    options = MatchOptions(human=human, threshold=threshold, window=window, every=every,
                           prune=prune, start_weight=start_weight, engine=engine,
                           weighted=not no_weights, fill_gaps=fill_gaps, csv=write_csv,
                           plot=plot, progress=ctx.obj["progress"], command=ctx.obj["command"])
    outcome = run_match(track, templates, output, options)
    if not ctx.obj["quiet"]:
        click.echo(format_summary(outcome))


def format_summary(outcome) -> str:
    """The short table printed after matching."""
    lines = [f"{outcome.output}: {len(outcome.summaries)} template(s) over {outcome.n_frames} "
             f"frames ({outcome.lost} lost), {len(outcome.detections)} detection(s)"]
    lines.append(f"{'template':<20} {'M':>4} {'threshold':>9} {'min D':>8} {'at frame':>9} "
                 f"{'from':>6}  engine")
    for s in outcome.summaries:
        lines.append(f"{s.label:<20} {s.n_frames:4d} {s.threshold:9.4f} "
                     f"{s.best_dissimilarity:8.4f} {s.best_frame:9d} {s.best_start:6d}  "
                     f"{s.engine}")
    if outcome.detections:
        lines.append(f"{'detection':<20} {'start':>6} {'end':>6} {'D':>8}")
        for d in outcome.detections:
            lines.append(f"{d.label:<20} {d.start:6d} {d.end:6d} {d.dissimilarity:8.4f}")
    for p in outcome.csv_paths:
        lines.append(f"csv: {p}")
    if outcome.plot is not None:
        lines.append(f"plot: {outcome.plot}")
    return "\n".join(lines)
