"""``make bench``: tracking speed (frames/s, hypotheses/s) with the default
budgets (200 + 500 + 400 = 1,100 hypotheses per frame and person).

Tracks a few frames of the bundled ``two-elbow-rotation`` recording (4
cameras, 320x240) from its true first pose, and the same frames of a
640x480 rendering of that motion made on the fly (``hiatrack synth
recording``, into a temporary folder). Compared, in the same run, with a
plain implementation of the evaluation: every hypothesis synthesized in
full in every view (``Synthesizer.render``) and scored on every unit of the
stage with distance maps of the whole image (the undirected chamfer of
eq. 3.10, ``undirected_chamfer``), timed on a sample of hypotheses and
scaled to the frame's budget. The issue's target: >= 2 frames/s at 320x240.

Usage: python bench/bench_tracking.py [--frames N] [--no-640]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def plain_seconds_per_hypothesis(tracker, scene, poses, n=12) -> float:
    """Full re-synthesis and full-image chamfer maps for n arm-stage
    hypotheses (timed), per hypothesis."""
    from hiatrack.imaging.chamfer import undirected_chamfer
    from hiatrack.tracking.config import DEFAULT_STAGES

    stage = DEFAULT_STAGES[1]
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    for _ in range(n):
        hyp = poses.copy()
        hyp[0, stage.indices] += rng.integers(-3, 4, len(stage.indices)) * 5.0
        views = tracker.synth.render(hyp, reuse=False)
        for c, v in enumerate(views):
            for u in stage.units:
                undirected_chamfer(v.contours[0][u], scene.points[c][0][u], scene.shapes[c],
                                   tracker.config.chamfer)
    return (time.perf_counter() - t) / n


def bench(recording: Path, n_frames: int, label: str) -> None:
    sys.path.insert(0, str(ROOT))
    from hiatrack.io.frames import read_image
    from hiatrack.io.model_json import read_model
    from hiatrack.io.recording import open_recording
    from hiatrack.io.track_h5 import read_track
    from hiatrack.tracking.tracker import Tracker

    layout = open_recording(recording)
    model = read_model(recording / "ground_truth" / "model.json")
    truth = read_track(recording / "ground_truth" / "track.h5")
    tracker = Tracker(model, layout.rig.cameras)
    bgs = [read_image(layout.backgrounds[n]) for n in layout.rig.names]
    poses = truth.poses[:, 0].copy()
    # Load the compiled kernels (numba's cache; compiled on a fresh clone's
    # first run) outside the timings: once per process.
    t0 = time.perf_counter()
    tracker.synth.render(poses)
    tracker.synth.render_whole(poses, 0, poses[:1])
    warm = time.perf_counter() - t0
    t_total, t_analysis, evals = 0.0, 0.0, 0
    for t in range(1, n_frames + 1):
        images = [layout.sources[n].read(layout.sources[n].keys()[t]) for n in layout.rig.names]
        t0 = time.perf_counter()
        _, scene, _ = tracker.analyze(images, bgs, poses)
        t_analysis += time.perf_counter() - t0
        t0 = time.perf_counter()
        est = tracker.step(images, bgs, poses)
        t_total += time.perf_counter() - t0
        evals += int(est.evaluations.sum())
        poses = est.poses
    per_frame = t_total / n_frames
    plain = plain_seconds_per_hypothesis(tracker, scene, poses)
    budget = sum(s.budget for s in tracker.config.search.stages)
    plain_frame = plain * budget + t_analysis / n_frames
    print(f"{label:>8} {1 / per_frame:9.2f} {evals / t_total:8.0f} "
          f"{t_analysis / n_frames * 1e3:12.0f} {1 / plain_frame:12.3f} "
          f"{plain_frame / per_frame:7.1f}x   (kernels loaded in {warm:.1f} s)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--no-640", action="store_true")
    args = ap.parse_args(argv)
    print(f"{'size':>8} {'frames/s':>9} {'hyp/s':>8} {'analysis ms':>12} "
          f"{'plain fr/s':>12} {'speed-up':>8}   (target >= 2 frames/s at 320x240)")
    bench(ROOT / "fixtures" / "two-elbow-rotation", args.frames, "320x240")
    if not args.no_640:
        from cli.main import main as hiatrack

        with tempfile.TemporaryDirectory() as tmp:
            rec = Path(tmp) / "rec640"
            rc = hiatrack(["-q", "synth", "recording", str(rec), "--motion",
                           "two-elbow-rotation", "--size", "640x480",
                           "--frames-range", f"0:{args.frames + 1}"])
            if rc != 0:
                print("could not render the 640x480 recording")
                return 1
            bench(rec, args.frames, "640x480")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
