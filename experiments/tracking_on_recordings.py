"""Tracking accuracy on the bundled synthetic recordings (issue 5's figures).

Runs ``hiatrack track`` (the action, default configuration: ±15°/5°,
±10 cm/5 cm, 200/500/400 evaluations over two coarse-to-fine passes) over
each recording and compares the tracked joints with the ground truth: mean
per-joint position error (MPJPE, 15 joints, mm) over frames, the worst
frame, and the frames lost or re-initialized. Every recording starts from
the bootstrap (several people: found on the floor, the foreground split
between them, each bootstrapped in turn).

Usage: python experiments/tracking_on_recordings.py [RECORDING ...] [--frames A:B]
           [--out DIR] [--from-truth] [--prediction MODE] [--config FILE]
``--from-truth`` starts every recording from its true first poses (the
tracking alone, without the bootstrap).
Writes DIR/<recording>/track.h5 and overlay.mp4 (default out/tracking).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DEFAULT_RECORDINGS = ["two-elbow-rotation", "turn-walk", "handshake"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="*", default=DEFAULT_RECORDINGS)
    ap.add_argument("--frames", default=None, help="A:B, frames A .. B-1")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "tracking")
    ap.add_argument("--no-video", action="store_true")
    ap.add_argument("--from-truth", action="store_true",
                    help="start from the true first poses, not the bootstrap")
    ap.add_argument("--prediction", choices=["constant", "velocity", "acceleration"],
                    default=None, help="instead of the default configuration's (constant)")
    ap.add_argument("--config", type=Path, default=None, help="a tracker config (TOML)")
    args = ap.parse_args(argv)
    import dataclasses

    from hiatrack.actions.track import load_config

    config = load_config(args.config)
    if args.prediction:
        config = dataclasses.replace(config, prediction=args.prediction)
    from hiatrack.actions.track import run_track
    from hiatrack.io.track_h5 import read_track

    frames = None if args.frames is None else tuple(int(v) for v in args.frames.split(":"))
    print(f"{'recording':>20} {'frames':>6} {'MPJPE mm':>9} {'worst':>7} {'lost':>5} "
          f"{'re-init':>7} {'s/frame':>8} {'hyp/s':>6}")
    for name in args.recordings:
        rec = ROOT / "fixtures" / name
        truth = read_track(rec / "ground_truth" / "track.h5")
        people = truth.n_humans
        out = args.out / name
        init = truth.poses[:, 0] if args.from_truth else None
        summary = run_track(rec, rec / "ground_truth" / "model.json", out / "track.h5",
                            n_people=people, init_pose=init, frames=frames, config=config,
                            video=None if args.no_video else out / "overlay.mp4",
                            progress=False)
        tr = read_track(out / "track.h5")
        rows = tr.frames
        err = np.linalg.norm(tr.joints - truth.joints[:, rows], axis=3).mean(axis=2)  # (K, T)
        for k in range(people):
            label = name if people == 1 else f"{name}[{k}]"
            print(f"{label:>20} {len(rows):6d} {err[k].mean():9.1f} {err[k].max():7.1f} "
                  f"{int(np.sum(tr.status[k] == 2)):5d} {int(np.sum(tr.status[k, 1:] == 1)):7d} "
                  f"{summary.seconds / max(summary.frames, 1):8.2f} "
                  f"{summary.evaluations / summary.seconds:6.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
