"""``make bench``: time to acquire one subject's body model (issue 6).

The default adult in the acquisition stance, FRONT and SIDE label images
ray-cast at each ``--sizes`` (default 320x240 and 640x480); printed per size:
seconds for :func:`hiatrack.acquisition.fit.acquire` (measurements,
triangulation, two shape searches over the 7 shapes, three joint-refinement
renderings, the region refinements and the three polishes where parts meet,
about 330 cropped renderings), the best of ``--repeat`` runs, and the
shape-score evaluations.
Single process.

Usage: python bench/bench_acquisition.py [--sizes 320x240,640x480] [--repeat 1]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="320x240,640x480")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from hiatrack.acquisition.fit import acquire
    from hiatrack.body import default_model
    from hiatrack.synth.acquisition import acquisition_pose, acquisition_rig, label_views

    model = default_model()
    pose = acquisition_pose(model)
    print(f"size        seconds (best of {args.repeat})   shape evaluations")
    for text in args.sizes.split(","):
        size = tuple(int(v) for v in text.lower().split("x"))
        rig = acquisition_rig(model, pose, size)
        labels = label_views(model, pose, rig.cameras)
        cams = {c.name: c for c in rig}
        best, evals = float("inf"), 0
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            result = acquire(labels, cams)
            best = min(best, time.perf_counter() - t0)
            evals = sum(f.evaluations for f in result.fits.values())
        print(f"{text:10s}  {best:8.2f}               {evals}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
