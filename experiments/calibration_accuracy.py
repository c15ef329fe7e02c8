"""Calibration accuracy against ground truth (``make experiments``,
``make demo``).

Usage:
  python experiments/calibration_accuracy.py ESTIMATE.toml TRUTH.toml
  python experiments/calibration_accuracy.py --fixture CAPTURE   # calibrates first

Prints, per camera, the errors of focal length, principal point, camera
centre and orientation, in the calibration's own world frame (the
reference camera) and after the best rigid alignment of the whole rig
(which removes the reference camera's own error from the others), and
compares them with the acceptance bounds of the calibration issue.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

BOUNDS = {"focal %": 0.5, "pp px": 2.0, "centre mm": 10.0, "rot deg": 0.2}


def align(est, truth):
    """Rigid transform (R, t) minimizing |R c_est + t - c_truth| over camera
    centres (Kabsch); returns the aligned centres and rotations."""
    A = np.array([c.center for c in est])
    B = np.array([truth.camera(c.name).center for c in est])
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    D = np.diag([1, 1, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return {c.name: (R @ (c.center - ca) + cb, c.R @ R.T) for c in est}


def compare(est, truth) -> list[dict]:
    from hiatrack.geometry import rotation_angle_deg

    aligned = align(est, truth)
    rows = []
    for cam in est:
        t = truth.camera(cam.name)
        c_al, R_al = aligned[cam.name]
        rows.append({
            "camera": cam.name,
            "focal %": 100 * max(abs(cam.fx / t.fx - 1), abs(cam.fy / t.fy - 1)),
            "pp px": max(abs(cam.cx - t.cx), abs(cam.cy - t.cy)),
            "centre mm": float(np.linalg.norm(cam.center - t.center)),
            "rot deg": float(rotation_angle_deg(cam.R, t.R)),
            "aligned centre mm": float(np.linalg.norm(c_al - t.center)),
            "aligned rot deg": float(rotation_angle_deg(R_al, t.R)),
        })
    return rows


def print_table(rows, report=None) -> bool:
    cols = ["focal %", "pp px", "centre mm", "rot deg", "aligned centre mm", "aligned rot deg"]
    print(f"{'camera':<8}" + "".join(f"{c:>19}" for c in cols))
    for r in rows:
        print(f"{r['camera']:<8}" + "".join(f"{r[c]:>19.3f}" for c in cols))
    ok = True
    print("\nacceptance (worst camera, calibration's own world frame):")
    for key, bound in BOUNDS.items():
        worst = max(r[key] for r in rows)
        good = worst < bound
        ok &= good
        print(f"  {key:<10} {worst:8.3f}  < {bound:<5}  {'ok' if good else 'FAILED'}")
    if report is not None:
        rms = report["rms_px"]
        dts = [d["delta_t_normalized"] for d in report["chain_deviations"]]
        ok &= rms < 0.3 and (not dts or max(dts) < 0.01)
        print(f"  RMS px     {rms:8.3f}  < 0.3    {'ok' if rms < 0.3 else 'FAILED'}")
        if dts:
            print(f"  dT norm    {max(dts):8.5f}  < 0.01   {'ok' if max(dts) < 0.01 else 'FAILED'}"
                  f"   (eq. 3.25, worst of {len(dts)} cameras reached along two chains)")
        for d in report["chain_deviations"]:
            print(f"    {d['camera']:<6} {'-'.join(d['chain_a'])} vs {'-'.join(d['chain_b'])}: "
                  f"dT {d['delta_t_normalized']:.5f}, dRx {d['delta_rx_deg']:.3f}, "
                  f"dRy {d['delta_ry_deg']:.3f}, dRz {d['delta_rz_deg']:.3f} deg")
        if "epipolar" in report and report["epipolar"]["mean_distance_px"] is not None:
            print(f"  epipolar mean distance {report['epipolar']['mean_distance_px']:.3f} px")
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("estimate", nargs="?", type=Path)
    ap.add_argument("truth", nargs="?", type=Path)
    ap.add_argument("--fixture", type=Path, help="calibrate this synthetic capture first")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        if args.fixture is not None:
            from cli.main import main as cli

            est_path = Path(tmp) / "calibration.toml"
            if cli(["-q", "calibrate", str(args.fixture), "-o", str(est_path)]) != 0:
                return 1
            truth_path = args.fixture / "ground_truth" / "calibration.toml"
        elif args.estimate and args.truth:
            est_path, truth_path = args.estimate, args.truth
        else:
            ap.error("give ESTIMATE and TRUTH, or --fixture CAPTURE")
        return _compare_files(est_path, truth_path)


def _compare_files(est_path, truth_path) -> int:
    from hiatrack.io.calibration_toml import read_calibration

    report_path = est_path.with_name("calibration_report.json")
    report = json.loads(report_path.read_text()) if report_path.exists() else None
    est, truth = read_calibration(est_path), read_calibration(truth_path)
    print(f"{est_path} against {truth_path}")
    ok = print_table(compare(est, truth), report)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
