"""Hermite contour tracking over a 60-frame sequence (``make experiments``;
issue 8).

Our generator's square-and-mug shape (side 90 px, 320 x 240, fixed cluttered
background, spots carried by the object, noise 8 grey levels) moves along a
Lissajous path (±55 px, ±30 px), turns back and forth (25°), grows and
shrinks (±15 %) and slowly changes its arcs and skew; up to about 6 px,
2.6° and 1.6 % per frame. The tracker (§4.5: template matching, then DP)
starts from the true contour of frame 0, or with ``--perturb`` from one
whose points are 4-8 px off.

Prints per frame the error of the contour the DP started from (after
template matching) and of the result (symmetric mean distance and
Hausdorff distance to the true boundary), the rotation and scale found next
to the true ones, the DP passes and the time; then the acceptance line of
issue 8 (mean error under 1.5 px in every frame). ``--video`` writes the
overlays.

Usage: python experiments/snake_sequence.py [--frames 60] [--perturb] [--video out.mp4]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--perturb", action="store_true",
                    help="start from a contour whose points are 4-8 px off")
    ap.add_argument("--prediction", choices=["constant", "polynomial"], default="constant")
    ap.add_argument("--video", type=Path, help="overlay video (.mp4) or PNG folder")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from hiatrack.contours import ContourTracker, TrackingConfig
    from hiatrack.contours.evaluation import boundary_error
    from hiatrack.contours.overlay import draw_contour
    from hiatrack.contours.synthetic import perturb_contour, synthetic_sequence

    seq = synthetic_sequence(args.frames, seed=args.seed)
    init = seq.contours[0]
    if args.perturb:
        init = perturb_contour(init, 8.0, np.random.default_rng(args.seed), tangent_turn_deg=10,
                               tangent_stretch=0.2)
    config = TrackingConfig(prediction=args.prediction)
    tracker = ContourTracker(init, config)
    writer = None
    if args.video is not None:
        from hiatrack.io.video import FrameWriter

        writer = FrameWriter(args.video, fps=15)
    print(f"{args.frames} frames, {seq.images.shape[2]}x{seq.images.shape[1]}, prediction "
          f"{args.prediction}, start {'perturbed 4-8 px' if args.perturb else 'true contour'}")
    print(f"{'frame':>5} {'start mean':>10} {'start H':>8} {'mean px':>8} {'Hausdorff':>9} "
          f"{'rot deg':>8} {'true':>7} {'scale':>6} {'true':>6} {'passes':>6} {'s':>5}")
    means, hausdorffs, times = [], [], []
    rot0 = None
    for k in range(args.frames):
        t0 = time.perf_counter()
        result = tracker.step(seq.images[k])
        times.append(time.perf_counter() - t0)
        err = boundary_error(result.contour, seq.contours[k])
        start = boundary_error(result.start, seq.contours[k])
        means.append(err.mean_px)
        hausdorffs.append(err.hausdorff_px)
        rot = np.degrees(result.transform.rotation)
        rot0 = rot if rot0 is None else rot0
        print(f"{k:5d} {start.mean_px:10.3f} {start.hausdorff_px:8.3f} {err.mean_px:8.3f} "
              f"{err.hausdorff_px:9.3f} {rot - rot0:8.2f} {seq.transforms[k, 2]:7.2f} "
              f"{result.transform.scale:6.3f} {seq.transforms[k, 3]:6.3f} {result.passes:6d} "
              f"{times[-1]:5.2f}")
        if writer is not None:
            writer.write(draw_contour(seq.images[k], result.contour))
    if writer is not None:
        writer.close()
    means = np.array(means)
    print()
    print(f"mean error over frames {means.mean():.3f} px, worst frame {means.max():.3f} px "
          f"(frame {int(means.argmax())}); Hausdorff worst {max(hausdorffs):.3f} px; "
          f"{np.mean(times):.2f} s per frame")
    passed = bool(means.max() < 1.5)
    print(f"acceptance: mean error under 1.5 px in every frame: {'PASS' if passed else 'FAIL'}")
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
