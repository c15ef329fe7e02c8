"""``make bench``: tracking speed (frames/s, hypotheses/s) with the default
budgets (200 + 500 + 400 = 1,100 hypotheses per frame and person).

Tracks a few frames of the bundled ``two-elbow-rotation`` recording (4
cameras, 320x240) from its true first pose (frame 0 tracked once before
the timings: the compiled kernels load on their first call), and the same
frames of a
640x480 rendering of that motion made on the fly (``hiatrack synth
recording``, into a temporary folder). Compared, in the same run, with a
plain implementation of the evaluation: every hypothesis synthesized in
full in every view (``Synthesizer.render``) and scored on every unit of the
stage with distance maps of the whole image (the undirected chamfer of
eq. 3.10, ``undirected_chamfer``), timed on a sample of hypotheses and
scaled to the frame's budget. The issue's target: >= 2 frames/s at 320x240.
"CPU fr/s" divides the frames by this process' CPU time instead of the
wall time: this virtual machine loses time to its host (steal) by the
minute, which slows the wall clock and not the CPU time.

Then, for 320x240, where the time goes: the same frames tracked again with
timers around the compiled kernels and the main numpy steps, each
component's own time (its callees' taken out) per frame, and the rest (the
search, pose bookkeeping and array assembly in Python) as the difference
from the step's time. The timers cost about 1 µs per call, a few ms
per frame (about 3,500 calls at 320x240).

Usage: python bench/bench_tracking.py [--frames N] [--no-640] [--no-breakdown]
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


#: (label, module, attribute) of the timed components of the breakdown; a
#: class attribute as "Class.method".
COMPONENTS = (
    ("hypotheses' outlines and z-buffer (compiled)", "hiatrack.render._kernels", "whole_batch"),
    ("z-buffer and contours (compiled)", "hiatrack.render._kernels", "whole_contours"),
    ("part outlines (compiled)", "hiatrack.render._kernels", "hull_polygons"),
    ("part outlines (compiled)", "hiatrack.render._kernels", "revolution_polygons"),
    ("part outlines (compiled)", "hiatrack.render._kernels", "camera_placements"),
    ("chamfer terms (compiled)", "hiatrack.imaging._kernels", "camera_batch_terms"),
    ("chamfer terms (compiled)", "hiatrack.imaging._kernels", "chamfer_terms"),
    ("scene distance maps", "hiatrack.imaging.distance", "exact_euclidean"),
    ("forward kinematics (compiled)", "hiatrack.body.model", "BodyModel.forward_kinematics"),
    ("lattice states to poses (compiled + numpy)", "hiatrack.tracking.evaluate", "step_locally"),
    ("image analysis and re-assignment", "hiatrack.imaging.analysis", "analyze_view"),
    ("image analysis and re-assignment", "hiatrack.imaging.analysis", "reassign"),
    ("full synthesis (for the analysis)", "hiatrack.render.synthesis", "Synthesizer.render"),
)


class Breakdown:
    """Exclusive wall time per label of the functions it wraps."""

    def __init__(self):
        self.seconds: dict = {}
        self.calls: dict = {}
        self._stack: list = []
        self._undo: list = []

    def _wrap(self, label, f):
        def timed(*args, **kwargs):
            self._stack.append(0.0)
            t0 = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - t0
                inner = self._stack.pop()
                self.seconds[label] = self.seconds.get(label, 0.0) + elapsed - inner
                self.calls[label] = self.calls.get(label, 0) + 1
                if self._stack:
                    self._stack[-1] += elapsed
        return timed

    def __enter__(self):
        import importlib

        for label, module, name in COMPONENTS:
            owner = importlib.import_module(module)
            if "." in name:
                cls, name = name.split(".")
                owner = getattr(owner, cls)
            f = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
            self._undo.append((owner, name, f))
            setattr(owner, name, self._wrap(label, f))
        return self

    def __exit__(self, *exc):
        for owner, name, f in reversed(self._undo):
            setattr(owner, name, f)
        self._undo.clear()


def setup(recording: Path):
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
    return layout, tracker, bgs, truth.poses[:, 0].copy()


def frame_images(layout, t):
    return [layout.sources[n].read(layout.sources[n].keys()[t]) for n in layout.rig.names]


def breakdown(recording: Path, n_frames: int, label: str) -> None:
    """Print where a frame's time goes (:data:`COMPONENTS`)."""
    layout, tracker, bgs, poses = setup(recording)
    tracker.synth.render(poses)
    tracker.synth.render_whole(poses, 0, poses[:1])
    tracker.step(frame_images(layout, 0), bgs, poses)
    frames = [frame_images(layout, t) for t in range(1, n_frames + 1)]
    with Breakdown() as b:
        t0 = time.perf_counter()
        for images in frames:
            poses = tracker.step(images, bgs, poses).poses
        total = time.perf_counter() - t0
    rows = sorted(b.seconds.items(), key=lambda kv: -kv[1])
    rows.append(("the rest: search, poses, assembly (Python)", total - sum(b.seconds.values())))
    print(f"\nwhere the time goes, {label} ({n_frames} frames tracked again, each part's own "
          "time):")
    print(f"  {'component':<44} {'ms/frame':>9} {'share':>6} {'calls/frame':>12}")
    for name, sec in rows:
        calls = b.calls.get(name)
        print(f"  {name:<44} {sec / n_frames * 1e3:9.0f} {sec / total * 100:5.0f}% "
              f"{'' if calls is None else format(calls / n_frames, '.0f'):>12}")
    print(f"  {'total (' + format(n_frames / total, '.2f') + ' frames/s with the timers)':<44} "
          f"{total / n_frames * 1e3:9.0f} {100:5.0f}%")


def bench(recording: Path, n_frames: int, label: str) -> None:
    layout, tracker, bgs, poses = setup(recording)
    # Load the compiled kernels (numba's cache; compiled on a fresh clone's
    # first run) outside the timings, once per process: frame 0 tracked
    # once (each kernel loads on its first call) and forgotten.
    t0 = time.perf_counter()
    tracker.synth.render(poses)
    tracker.synth.render_whole(poses, 0, poses[:1])
    tracker.step(frame_images(layout, 0), bgs, poses)
    warm = time.perf_counter() - t0
    t_total, t_cpu, t_analysis, evals = 0.0, 0.0, 0.0, 0
    for t in range(1, n_frames + 1):
        images = frame_images(layout, t)
        t0 = time.perf_counter()
        _, scene, _ = tracker.analyze(images, bgs, poses)
        t_analysis += time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        est = tracker.step(images, bgs, poses)
        t_total += time.perf_counter() - t0
        t_cpu += time.process_time() - c0
        evals += int(est.evaluations.sum())
        poses = est.poses
    per_frame = t_total / n_frames
    plain = plain_seconds_per_hypothesis(tracker, scene, poses)
    budget = sum(s.budget for s in tracker.config.search.stages)
    plain_frame = plain * budget + t_analysis / n_frames
    print(f"{label:>8} {1 / per_frame:9.2f} {n_frames / t_cpu:8.2f} {evals / t_total:8.0f} "
          f"{t_analysis / n_frames * 1e3:12.0f} {1 / plain_frame:12.3f} "
          f"{plain_frame / per_frame:7.1f}x   (kernels loaded in {warm:.1f} s)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--no-640", action="store_true")
    ap.add_argument("--no-breakdown", action="store_true",
                    help="skip the table of where the 320x240 time goes")
    args = ap.parse_args(argv)
    print(f"{'size':>8} {'frames/s':>9} {'CPU fr/s':>8} {'hyp/s':>8} {'analysis ms':>12} "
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
    if not args.no_breakdown:
        breakdown(ROOT / "fixtures" / "two-elbow-rotation", args.frames, "320x240")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
