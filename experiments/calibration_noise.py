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
    from hiatrack.calibration.rig_calibration import CalibrationConfig, calibrate_rig
    from hiatrack.geometry import rotation_angle_deg
    from hiatrack.synth.calibration import (
        CaptureSpec,
        plan_capture,
        simulated_detections,
        truth_in_reference_frame,
    )
    from hiatrack.synth.rig import corner_rig

    board = Board("checkerboard", 11, 8, 70.0)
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

            dets = simulated_detections(rig, board, plan, sigma_px=sigma, rng=rng)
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
