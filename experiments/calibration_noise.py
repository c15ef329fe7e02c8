"""How calibration error grows with detection noise (``make experiments``).

Simulates detections (true corner projections of the bundled fixture's
capture design plus Gaussian noise; no rendering), calibrates, and prints
the worst camera's errors per noise level, over several seeds. The bundled
fixture's detector error is about 0.05 px, which is the second row.
"""

from __future__ import annotations

import sys

import numpy as np


def main() -> int:
    from hiatrack.calibration.board import Board
    from hiatrack.calibration.detect import BoardDetection
    from hiatrack.calibration.rig_calibration import (
        CalibrationConfig,
        CaptureDetections,
        calibrate_rig,
    )
    from hiatrack.geometry import rotation_angle_deg
    from hiatrack.synth.board_render import board_pattern
    from hiatrack.synth.calibration import (
        CaptureSpec,
        fully_visible,
        plan_capture,
        truth_in_reference_frame,
    )
    from hiatrack.synth.rig import corner_rig

    board = Board("checkerboard", 11, 8, 70.0)
    pattern = board_pattern(board)
    spec = CaptureSpec(floor_frame=False)  # the fixture's design
    seeds = range(3)
    print(f"{'noise px':>8} {'focal %':>8} {'pp px':>7} {'centre mm':>10} {'rot deg':>8} "
          f"{'dT norm':>8} {'RMS px':>7}   (worst camera, worst of {len(seeds)} seeds)")
    for sigma in (0.02, 0.05, 0.1, 0.2, 0.5):
        worst = np.zeros(6)
        for seed in seeds:
            rng = np.random.default_rng(seed)
            rig = corner_rig(rng=rng)
            plan = plan_capture(rig, board, spec, rng)

            def det(cam, key, rng=rng, plan=plan, sigma=sigma):
                R, t = plan.board_poses[key]
                if not fully_visible(cam, pattern, R, t):
                    return None
                uv = cam.project(board.object_points @ R.T + t)
                return BoardDetection(np.arange(len(uv)), uv + rng.normal(0, sigma, uv.shape))

            intr = {c.name: [(s, d) for s in plan.intrinsics[c.name]
                             if (d := det(c, f"intrinsics/{c.name}/{s}")) is not None]
                    for c in rig}
            extr = {s: {c.name: d for c in rig if (d := det(c, f"extrinsics/{s}")) is not None}
                    for s in plan.extrinsics}
            dets = CaptureDetections(tuple(sorted(rig.names)), {c.name: c.size for c in rig},
                                     intr, extr, tuple(plan.extrinsics))
            res = calibrate_rig(dets, board, CalibrationConfig(intrinsics_model="fix_k3"))
            truth = truth_in_reference_frame(rig, res.reference)
            for cam in res.rig:
                t = truth.camera(cam.name)
                worst = np.maximum(worst, [
                    100 * abs(cam.fx / t.fx - 1),
                    max(abs(cam.cx - t.cx), abs(cam.cy - t.cy)),
                    np.linalg.norm(cam.center - t.center),
                    rotation_angle_deg(cam.R, t.R),
                    max(d.delta_t_normalized for d in res.deviations),
                    res.rms_px,
                ])
        print(f"{sigma:8.2f} {worst[0]:8.3f} {worst[1]:7.2f} {worst[2]:10.1f} {worst[3]:8.3f} "
              f"{worst[4]:8.5f} {worst[5]:7.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
