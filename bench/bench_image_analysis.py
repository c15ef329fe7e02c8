"""``make bench``: time of the image analysis of §3.5 per camera view.

On frame 9 of every camera of the bundled ``turn-walk`` recording (320x240)
and the same frames upscaled to 640x480 (frames, backgrounds and the
prediction's distance maps scaled alike), with the true pose as the
prediction: the milliseconds of each step (edge detection, linking,
background subtraction, curvature grouping of every chain and, as
``analyze_view`` does it, of the chains that reach the dilated foreground,
masking, unit distance maps, filtering and assignment) and the whole
``analyze_view``. Single process.

Usage: python bench/bench_image_analysis.py [--repeat N]
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _best(fn, repeat):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import cv2
    import numpy as np

    from hiatrack.imaging.analysis import AnalysisConfig, analyze_view, dilate
    from hiatrack.imaging.assign import assign_edges, filter_segments, unit_distance_maps
    from hiatrack.imaging.edges import detect_edges, link_edges, split_constant_curvature
    from hiatrack.imaging.foreground import subtract_background
    from tests.imaging.conftest import load_recording

    def filter_and_assign(segments, flat_maps):
        kept = filter_segments(segments, flat_maps.min(axis=0), cfg.filter_threshold_px)
        return assign_edges(kept.points, flat_maps, ratio=cfg.assignment_ratio)

    rec = load_recording("turn-walk")
    t = 9
    truth = rec.truth(t)
    cfg = AnalysisConfig()
    rows = {}
    for scale in (1, 2):
        totals = {}
        for i, cam in enumerate(rec.rig.names):
            image, bg = rec.frame(cam, t), rec.backgrounds[cam]
            view = truth[i]
            maps = unit_distance_maps(view)
            if scale != 1:
                size = (image.shape[1] * scale, image.shape[0] * scale)
                image = cv2.resize(image, size, interpolation=cv2.INTER_LINEAR)
                bg = cv2.resize(bg, size, interpolation=cv2.INTER_LINEAR)
                maps = np.stack([[cv2.resize(m, size, interpolation=cv2.INTER_LINEAR) * scale
                                  for m in person] for person in maps])
            steps = {}
            steps["edges"], e = _best(partial(detect_edges, image,
                                              percentile=cfg.canny_percentile), args.repeat)
            steps["linking"], seg = _best(partial(link_edges, e, min_length=5), args.repeat)
            steps["foreground"], fg = _best(partial(subtract_background, image, bg),
                                            args.repeat)
            near = dilate(fg.mask, 3)
            steps["curvature (all)"], _ = _best(
                partial(split_constant_curvature, seg,
                        tolerance_deg=cfg.curvature_tolerance_deg, min_length=5), args.repeat)
            # analyze_view's: only the chains that reach the dilated foreground
            steps["curvature"], seg = _best(
                partial(split_constant_curvature, seg, tolerance_deg=cfg.curvature_tolerance_deg,
                        min_length=5, within=near), args.repeat)
            steps["masking"], fe = _best(partial(seg.masked, near, min_length=5), args.repeat)
            flat = maps.reshape((-1,) + maps.shape[2:])
            if scale == 1:
                steps["unit maps"], _ = _best(partial(unit_distance_maps, view), args.repeat)
            steps["filter+assign"], _ = _best(partial(filter_and_assign, fe, flat), args.repeat)
            if scale == 1:
                steps["analyze_view"], _ = _best(
                    partial(analyze_view, image, bg, cfg, predicted=view, unit_maps=maps),
                    args.repeat)
            for k, v in steps.items():
                totals[k] = totals.get(k, 0.0) + v / len(rec.rig.names)
        rows[f"{320 * scale}x{240 * scale}"] = totals
    names = list(rows["320x240"])
    print(f"{'ms per view':>16} " + " ".join(f"{s:>9}" for s in rows))
    for n in names:
        print(f"{n:>16} " + " ".join(f"{rows[s].get(n, float('nan')) * 1e3:9.2f}" for s in rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
