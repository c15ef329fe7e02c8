"""``make bench``: milliseconds per head-EKF step (predict + update, eq.
5.1-5.4, Joseph form) for N = 10, 30, 100 features, plain EKF and the
iterated EKF with 3 updates (the ``hiatrack head-ekf`` default), the latter
with the ray-offset extension (``--ray-offsets``: 7 + 3N states) and
that with fixed-lag smoothing (``--lag 10``: 60 more states), the batch
smoothing of the IEKF-3's track (``--smooth``, seconds for the whole
sequence), and for comparison one batch bundle adjustment of the same 30
frames (``scipy.optimize.least_squares``), issue 9.

Random features on a 200 mm sphere turning 1.5 degrees a frame in front of
a 1700 px camera, all visible. Single process.
Usage: python bench/bench_head_ekf.py [--frames T] [--repeat R]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def scene(n, frames, rng):
    from hiatrack.geometry import rodrigues_to_matrix

    pts = rng.normal(size=(n, 3))
    pts = 90.0 * pts / np.linalg.norm(pts, axis=1, keepdims=True)
    pts[:, 2] = -np.abs(pts[:, 2])  # the half facing the camera
    R = rodrigues_to_matrix(np.outer(np.radians(1.5) * np.arange(frames), [0.2, 1.0, 0.1]))
    t = np.array([0.0, 0.0, 1300.0])
    cam = np.einsum("tij,nj->tni", R, pts) + t
    uv = 1700.0 * cam[..., :2] / cam[..., 2:] + rng.uniform(-1, 1, (frames, n, 2))
    return uv, cam[0, :, 2], R, t, pts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from hiatrack.sfm.bundle import bundle_adjust
    from hiatrack.sfm.ekf import EkfConfig, run_filter
    from hiatrack.sfm.smooth import SmoothConfig, smooth_track

    print(f"head EKF, {args.frames} frames, best of {args.repeat}")
    print(f"{'N':>4} {'state':>5} {'EKF ms/step':>11} {'IEKF-3 ms/step':>14} "
          f"{'+ray offsets':>12} {'+lag 10':>8} {'smooth s':>8} {'BA s (30 frames)':>16} "
          f"{'BA / EKF run':>12}")
    # warm-up (imports, first calls into LAPACK) outside the timings
    uv, depth, *_ = scene(10, args.frames, np.random.default_rng(0))
    run_filter(uv, np.arange(args.frames), EkfConfig(focal_px=1700.0, fixed_feature=0,
                                                     fixed_depth_mm=float(depth[0])))
    for n in (10, 30, 100):
        rng = np.random.default_rng(n)
        uv, depth, R, t, pts = scene(n, args.frames, rng)
        times, results = {}, {}
        for it, offsets, lag in ((1, False, 0), (3, False, 0), (3, True, 0), (3, True, 10)):
            cfg = EkfConfig(focal_px=1700.0, fixed_feature=0, fixed_depth_mm=float(depth[0]),
                            init_depth_mm=1250.0, centre_depth_mm=1300.0, sigma_px=0.6,
                            iterations=it, ray_offsets=offsets, lag_frames=lag)
            best = np.inf
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                results[it, offsets, lag] = run_filter(uv, np.arange(args.frames), cfg)
                best = min(best, time.perf_counter() - t0)
            times[it, offsets, lag] = best
        res = results[3, False, 0]
        smooth = np.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            smooth_track(uv, 1700.0, 0, res.rotation, res.translation, res.points_head,
                         SmoothConfig(sigma_px=0.6))
            smooth = min(smooth, time.perf_counter() - t0)
        cam0 = pts + t
        t0 = time.perf_counter()
        R_rel = R @ R[0].T
        t_rel = t - np.einsum("tij,j->ti", R_rel, t)
        bundle_adjust(uv, 1700.0, (0.0, 0.0), 0, R_rel, t_rel,
                      cam0 + rng.normal(0, 3, cam0.shape))
        ba = time.perf_counter() - t0
        per = {k: 1e3 * v / (args.frames - 1) for k, v in times.items()}
        print(f"{n:4d} {7 + n:5d} {per[1, False, 0]:11.3f} {per[3, False, 0]:14.3f} "
              f"{per[3, True, 0]:12.3f} {per[3, True, 10]:8.3f} {smooth:8.2f} {ba:16.2f} "
              f"{ba / times[1, False, 0]:11.0f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
