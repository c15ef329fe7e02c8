"""Hermite contours on single images (``make experiments``; issue 8).

Our generator's square-and-mug shape (four sharp corners, a convex and a
concave arc; side 100 px in 320 x 240, clutter behind it, spots inside,
blur 0.8 px, noise 8 grey levels), turned by a random angle in ±30°; the
initial contour's control points are each moved by 4-8 px in a random
direction. Two kinds of start:

* ``tangents``: the true tangents turned by up to ±10° and stretched by up
  to ±20 % (a user who drew the contour with its corners);
* ``points``: Catmull-Rom tangents through the moved points only (a user who
  clicked points: no corners in the start; the tangent prior is loosened,
  ``--sigma-direction 1000 --sigma-length 10``).

Prints, per energy and start, the mean and worst over the seeds of the
symmetric mean distance and the Hausdorff distance to the true boundary, and
the time per image; then the acceptance lines of issue 8 (mean < 1 px,
Hausdorff < 3 px on every image, default settings, start with tangents) and
the same figures for the harder points-only start ("extra": the exit status
does not depend on them).

Usage: python experiments/snake_accuracy.py [--seeds N] [--energies direction,magnitude,region]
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
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--energies", default="direction,magnitude,region")
    ap.add_argument("--perturbation", type=float, default=8.0, metavar="PX")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from hiatrack.contours import EnergyConfig, SearchConfig, ShapePrior, optimize_contour
    from hiatrack.contours.evaluation import boundary_error
    from hiatrack.contours.synthetic import (
        SceneSpec,
        cornered_shape,
        perturb_contour,
        render_scene,
    )

    spec = SceneSpec()
    cases = []
    for seed in range(args.seeds):
        rng = np.random.default_rng(1000 + seed)
        truth = cornered_shape((160.0, 120.0), 100.0, rotation_deg=rng.uniform(-30, 30))
        image = render_scene(truth, spec, rng)
        with_tangents = perturb_contour(truth, args.perturbation, rng, tangent_turn_deg=10,
                                        tangent_stretch=0.2)
        points_only = perturb_contour(truth, args.perturbation, rng, smooth=True)
        cases.append((truth, image, with_tangents, points_only))

    loose = ShapePrior(sigma_direction_deg=1000.0, sigma_length=10.0)
    print(f"square-and-mug, {spec.size[0]}x{spec.size[1]}, side 100 px, noise "
          f"{spec.noise_sigma:g}, clutter {spec.clutter}, points moved "
          f"{args.perturbation / 2:g}-{args.perturbation:g} px, {args.seeds} seeds")
    print(f"{'energy':<10} {'start':<9} {'init mean':>9} {'mean px':>8} {'worst':>6} "
          f"{'Hausdorff':>9} {'worst':>6} {'s/image':>8} {'passes':>6}")
    verdicts = []
    for kind in args.energies.split(","):
        energy = EnergyConfig(kind=kind)
        for start_name, index, prior in (("tangents", 2, ShapePrior()), ("points", 3, loose)):
            init_err, means, hausdorffs, times, passes = [], [], [], [], []
            for case in cases:
                truth, image, init = case[0], case[1], case[index]
                t0 = time.perf_counter()
                fit = optimize_contour(image, init, energy=energy, prior=prior,
                                       search=SearchConfig())
                times.append(time.perf_counter() - t0)
                err = boundary_error(fit.contour, truth)
                init_err.append(boundary_error(init, truth).mean_px)
                means.append(err.mean_px)
                hausdorffs.append(err.hausdorff_px)
                passes.append(fit.passes)
            print(f"{kind:<10} {start_name:<9} {np.mean(init_err):9.2f} {np.mean(means):8.3f} "
                  f"{np.max(means):6.3f} {np.mean(hausdorffs):9.3f} {np.max(hausdorffs):6.3f} "
                  f"{np.mean(times):8.2f} {np.mean(passes):6.1f}")
            verdicts.append((kind, start_name, np.max(means), np.max(hausdorffs)))
    print()
    ok = True
    for kind, start_name, worst_mean, worst_h in verdicts:
        passed = worst_mean < 1.0 and worst_h < 3.0
        issue_case = start_name == "tangents"  # the issue's case; points-only is harder
        ok &= passed or not issue_case
        print(f"{'acceptance' if issue_case else 'extra     '} {kind:<10} {start_name:<9} "
              f"worst mean {worst_mean:.3f} px (< 1), worst Hausdorff {worst_h:.3f} px (< 3): "
              f"{'PASS' if passed else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
