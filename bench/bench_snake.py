"""``make bench``: speed of the Hermite-contour DP (§4.4) and a side-by-side
with ``skimage.segmentation.active_contour`` (issue 8).

1. Milliseconds per DP pass for N = 5 .. 20 control points at the typical
   candidate counts of §4.6 (N_P = 9 on a 3 x 3 grid, N_l = 3, N_φ = 9, so
   N_T = 27): a closed circle whose segments are 40 px long (so a pass's
   work grows with N alone), the exact closed DP without and with pruning
   to N_P = 4, the single-pass approximation, and an open contour; the
   milliseconds per DP stage (one segment's N_P² N_T² table and its
   minimization) of the unpruned exact pass.
2. The same cases for both methods, error and time: our DP (default
   settings) and ``active_contour`` (the best of a small parameter sweep:
   Gaussian σ 2, α 0.01, β 0.1, γ 0.01, periodic, 2500 iterations, 25
   points per Hermite segment of the start) from the same initial contour
   (points 4-8 px off): the square-and-mug shape of our generator, and for
   comparison a smooth ellipse. Skipped without scikit-image.

Single process. Usage: python bench/bench_snake.py [--repeat N] [--seeds N]
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _best(fn, repeat):
    best = float("inf")
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def dp_pass_table(repeat: int) -> None:
    from hiatrack.contours import EnergyConfig, HermiteContour, SearchConfig, ShapePrior
    from hiatrack.contours.dp import build_candidates, dp_pass, prune_candidates
    from hiatrack.contours.energies import prepare_energy_image, segment_sample_counts

    energy, prior = EnergyConfig(), ShapePrior()
    search = SearchConfig()  # 3 x 3 grid, N_l = 3, N_φ = 9
    print(f"DP pass, N_P = {search.n_positions} (pruned: {search.prune_keep}), "
          f"N_T = {search.n_tangents} (N_l = {search.n_lengths}, N_φ = {search.n_directions}), "
          f"segments 40 px, best of {repeat}")
    print(f"{'N':>3} {'exact ms':>9} {'ms/stage':>9} {'pruned ms':>10} {'single ms':>10} "
          f"{'open ms':>8} {'image':>9}")
    for n in (5, 8, 10, 12, 15, 20):
        radius = 40.0 * n / (2 * np.pi)
        size = int(2 * radius + 60)
        yy, xx = np.mgrid[:size, :size]
        c = (size - 1) / 2
        image = np.where((xx - c) ** 2 + (yy - c) ** 2 < radius ** 2, 170, 90).astype(np.uint8)
        image = (image + np.random.default_rng(n).normal(0, 6, image.shape)).clip(0, 255)
        angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
        contour = HermiteContour.from_points(
            np.column_stack([c + radius * np.cos(angles), c + radius * np.sin(angles)]))
        eimg = prepare_energy_image(image, energy)
        counts = segment_sample_counts(contour, energy)
        cands = build_candidates(contour, search, step_px=1.0, length_range=0.3,
                                 direction_range_rad=np.radians(20))
        pruned = prune_candidates(cands, contour, eimg, energy, -1, keep=4, min_std=0.0)
        open_contour = HermiteContour(contour.points, contour.tangents_in,
                                      contour.tangents_out, closed=False)
        open_cands = build_candidates(open_contour, search, step_px=1.0, length_range=0.3,
                                      direction_range_rad=np.radians(20))
        run = partial(dp_pass, expected=contour, energy_image=eimg, config=energy,
                      prior=prior, sign=-1, sample_counts=counts)
        exact, _ = _best(partial(run, cands), repeat)
        fast, _ = _best(partial(run, pruned), repeat)
        single, _ = _best(partial(run, cands, closed_mode="single-pass"), repeat)
        opened, _ = _best(partial(dp_pass, open_cands, open_contour, eimg, energy, prior, -1,
                                  counts[:-1]), repeat)
        print(f"{n:3d} {1e3 * exact:9.1f} {1e3 * exact / n:9.2f} {1e3 * fast:10.1f} "
              f"{1e3 * single:10.1f} {1e3 * opened:8.1f} {size:4d}x{size:<4d}")


def ellipse(centre, a, b, rotation_deg, n=8):
    from hiatrack.contours import HermiteContour, SimilarityTransform

    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.column_stack([a * np.cos(t), b * np.sin(t)])
    # exact ellipse tangents for the cubic pieces (d/dt times the step 2π/n, with the
    # Hermite correction 4 tan(Δ/4) / Δ of circular arcs)
    delta = 2 * np.pi / n
    k = 4 * np.tan(delta / 4)
    tan = np.column_stack([-a * np.sin(t), b * np.cos(t)]) * k
    T = SimilarityTransform(centre[0], centre[1], np.radians(rotation_deg), 1.0, np.zeros(2))
    return HermiteContour(pts, tan, tan, True).transformed(T)


def baseline_table(seeds: int) -> None:
    try:
        from skimage.filters import gaussian
        from skimage.segmentation import active_contour
    except ImportError:
        print("\nskimage.segmentation.active_contour: scikit-image not installed, skipped")
        return
    import skimage

    from hiatrack.contours import optimize_contour
    from hiatrack.contours.evaluation import boundary_error
    from hiatrack.contours.synthetic import SceneSpec, cornered_shape, perturb_contour, render_scene

    spec = SceneSpec()
    print(f"\nside by side, {seeds} seeds per shape, 320x240, points moved 4-8 px "
          f"(scikit-image {skimage.__version__})")
    print(f"{'shape':<14} {'method':<22} {'mean px':>8} {'worst':>6} {'Hausdorff':>9} "
          f"{'worst':>6} {'s/image':>8}")
    for shape_name in ("square-and-mug", "ellipse"):
        rows = {"Hermite DP (ours)": [], "skimage active_contour": []}
        for seed in range(seeds):
            rng = np.random.default_rng(2000 + seed)
            angle = rng.uniform(-30, 30)
            truth = cornered_shape((160.0, 120.0), 100.0, rotation_deg=angle) \
                if shape_name == "square-and-mug" else ellipse((160.0, 120.0), 65, 45, angle)
            image = render_scene(truth, spec, rng)
            init = perturb_contour(truth, 8.0, rng, tangent_turn_deg=10, tangent_stretch=0.2)
            t0 = time.perf_counter()
            fit = optimize_contour(image, init)
            t_ours = time.perf_counter() - t0
            e = boundary_error(fit.contour, truth)
            rows["Hermite DP (ours)"].append((e.mean_px, e.hausdorff_px, t_ours))
            t0 = time.perf_counter()
            smooth = gaussian(image.astype(float) / 255.0, 2.0)
            snake = active_contour(smooth, init.sample(25)[:, ::-1], alpha=0.01, beta=0.1,
                                   gamma=0.01, w_line=0.0, w_edge=1.0, max_num_iter=2500,
                                   boundary_condition="periodic")
            t_sk = time.perf_counter() - t0
            e = boundary_error(snake[:, ::-1], truth)
            rows["skimage active_contour"].append((e.mean_px, e.hausdorff_px, t_sk))
        for method, values in rows.items():
            v = np.array(values)
            print(f"{shape_name:<14} {method:<22} {v[:, 0].mean():8.3f} {v[:, 0].max():6.3f} "
                  f"{v[:, 1].mean():9.3f} {v[:, 1].max():6.3f} {v[:, 2].mean():8.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=6)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    dp_pass_table(args.repeat)
    baseline_table(args.seeds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
