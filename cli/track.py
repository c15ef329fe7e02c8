"""``hiatrack track``: 3-D whole-body pose tracking of a recording."""

from __future__ import annotations

from pathlib import Path

import click


def _frames(ctx, param, value):
    if value is None:
        return None
    try:
        a, b = value.split(":")
        start = int(a) if a else 0
        stop = int(b) if b else 1 << 62
    except ValueError:
        raise click.BadParameter("expected A:B (B exclusive), e.g. 0:10") from None
    if start < 0 or stop <= start:
        raise click.BadParameter("need 0 <= A < B")
    return start, stop


@click.command("track", context_settings={"max_content_width": 100})
@click.argument("recording", type=click.Path(path_type=Path, file_okay=False))
@click.option("--model", "model_path", type=click.Path(path_type=Path, dir_okay=False),
              required=True, help="Body model (model.json, FORMATS.md), e.g. from "
                                  "acquire-model or `hiatrack model default`.")
@click.option("-o", "--output", "out", type=click.Path(path_type=Path, dir_okay=False),
              required=True, help="Pose track to write (HDF5, FORMATS.md), appended and "
                                  "flushed frame by frame; the resolved configuration is saved "
                                  "beside it as OUTPUT.config.toml.")
@click.option("--calibration", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="calibration.toml to use instead of RECORDING/calibration.toml.")
@click.option("--config", "config_path", type=click.Path(path_type=Path, dir_okay=False),
              default=None, help="Tracker configuration (TOML): search steps and bounds, the "
                                 "decomposition stages and budgets, chamfer threshold, image "
                                 "analysis, lost-track test (docs/tracking.md). Unknown keys are "
                                 "errors.")
@click.option("--people", type=click.IntRange(min=1), default=1, show_default=True,
              help="People to track, all synthesized together (occlusion between them is "
                   "modelled). Without --init-pose they are found on the floor and bootstrapped "
                   "in turn, each one's facing checked, and a close other facing tracked over "
                   "the first frames beside it (config facing_frames, docs/tracking.md).")
@click.option("--init-pose", default=None,
              help="First-frame poses instead of the bootstrap: a track file (its first row), or "
                   "per person 22 numbers or name=value pairs, people separated by ';'.")
@click.option("--prediction", type=click.Choice(["constant", "velocity", "acceleration"]),
              default=None,
              help="Prediction of the next pose: the current estimate, or a first- (velocity) or "
                   "second-degree (acceleration) polynomial over the last states, joint "
                   "rotations extrapolated as rotations [default: the config's, constant].")
@click.option("--frames", callback=_frames, default=None, metavar="A:B",
              help="Track frames A .. B-1 only.")
@click.option("--resume", is_flag=True,
              help="Continue an interrupted run: OUTPUT keeps its finished frames and tracking "
                   "goes on after the last one.")
@click.option("--video", type=click.Path(path_type=Path), default=None,
              help="Overlay: the views in a mosaic with the model contours in white (.mp4, .avi, "
                   "or a folder of PNG frames).")
@click.option("--plot", type=click.Path(path_type=Path, dir_okay=False), default=None,
              help="PNG of the pose parameters per frame (as Figure 3.19).")
@click.option("--debug-dir", type=click.Path(path_type=Path, file_okay=False), default=None,
              help="Write the image-analysis pictures of every frame and camera here "
                   "(DIR/<frame>/<camera>_<picture>.png).")
@click.option("--skip-bad-frames", is_flag=True,
              help="Record an unreadable frame as lost (status 2) and go on, instead of "
                   "stopping.")
@click.pass_context
def track(ctx, recording, model_path, out, calibration, config_path, people, init_pose,
          prediction, frames, resume, video, plot, debug_dir, skip_bad_frames):
    """Track the 3-D pose (22 parameters) of every person in RECORDING by
    synthesis, robust chamfer matching and decomposed best-first search
    (dissertation §3.4–3.5).

    RECORDING is a folder with one sub-folder (or video) of frames per camera
    of the calibration, optionally background/<camera>.png (else estimated
    from the frames). Each frame is predicted, analysed (edges, foreground,
    edge assignment to body units) and searched; the first frame, and any
    frame judged lost, starts from the bootstrap (one upright person) unless
    --init-pose is given.
    """
    import dataclasses

    from hiatrack.actions.track import load_config, parse_init_pose, run_track

    config = load_config(config_path)
    if prediction is not None:
        config = dataclasses.replace(config, prediction=prediction)
    init = None if init_pose is None else parse_init_pose(init_pose, people)
    summary = run_track(recording, model_path, out, calibration=calibration, config=config,
                        n_people=people, init_pose=init, resume=resume, video=video, plot=plot,
                        debug_dir=debug_dir, frames=frames, skip_bad_frames=skip_bad_frames,
                        progress=ctx.obj["progress"], command=ctx.obj["command"])
    if not ctx.obj["quiet"]:
        counts = ", ".join(f"{v} {k}" for k, v in summary.status_counts.items())
        rate = summary.frames / summary.seconds if summary.seconds > 0 else float("nan")
        click.echo(f"{out}: {summary.frames} frames from {summary.first_frame} ({counts}), "
                   f"mean score {summary.mean_score:.2f} px, {summary.evaluations} hypotheses, "
                   f"{rate:.2f} frames/s")
        for line in summary.messages:
            click.echo(f"note: {line}")
