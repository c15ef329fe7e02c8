"""``make bench``: wall time of calibrating the bundled 4-camera capture,
and the share spent in board detection vs optimization.

Usage: python bench/bench_calibration.py [CAPTURE] [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("capture", nargs="?", type=Path, default=ROOT / "fixtures" / "calib-4cam")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=0, help="detection processes (0: per CPU)")
    args = ap.parse_args(argv)

    import cv2

    from hiatrack.actions.calibrate import CalibrateOptions, run_calibrate
    from hiatrack.calibration.rig_calibration import CalibrationConfig

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = run_calibrate(args.capture, Path(tmp) / "calibration.toml",
                                CalibrationConfig(intrinsics_model="fix_k3"),
                                CalibrateOptions(progress=False, jobs=args.jobs))
            wall = time.perf_counter() - t0
            t = out.report["timing_s"]
            rows.append((wall, t["detection"], t["optimization"]))
    rows.sort()
    wall, det, opt = rows[len(rows) // 2]  # the median run, with its own breakdown
    n_images = sum(out.result.cameras[c].views for c in out.result.cameras)
    bundle = out.result.bundle
    n_corners = sum(len(r) for r in bundle.residuals)
    print(f"calibrate {args.capture.name}: {len(out.result.rig)} cameras, {n_images} board views, "
          f"{n_corners} corners (median of {args.repeat} runs, OpenCV threads "
          f"{cv2.getNumThreads()}, detection processes {args.jobs or os.cpu_count()})")
    print(f"  wall time      {wall:7.2f} s")
    print(f"  detection      {det:7.2f} s  ({100 * det / wall:4.1f} %)")
    print(f"  optimization   {opt:7.2f} s  ({100 * opt / wall:4.1f} %)  "
          f"[joint bundle adjustment: {bundle.iterations} evaluations]")
    other = wall - det - opt
    print(f"  rest (I/O)     {other:7.2f} s  ({100 * other / wall:4.1f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
