"""``make bench``: pose hypotheses scored per second (synthesis + robust chamfer).

A hypothesis is one arm pose of the left arm, evaluated as the tracker does:
its occluding contour synthesized in the 4 views of the room-corner rig
(``Synthesizer.render_changed``) and scored by the undirected robust chamfer
distance of eq. 3.10 against the scene edges assigned to the arm, summed over
the cameras (``hiatrack.imaging.score.score_changed``; θ = 20 px). The scene
edges are the arm's true contour in the base pose with every pixel jittered by
up to 1 px, 10 % of its pixels dropped, and clutter pixels nearby. Printed:
hypotheses per second for batches of 18 (one expansion of the 9-parameter
arms stage of §3.4) and 100, at 320x240 and 640x480, and the share of time
in synthesis and in scoring (``method="auto"``), and the scoring time of
the two ways to the scene term (brute-force pairs, box distance maps).
Single process.

Usage: python bench/bench_chamfer.py [--repeat N] [--size WxH]
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--size", action="append", default=None,
                    help="image size WxH (repeatable; default 320x240 and 640x480)")
    args = ap.parse_args(argv)
    sizes = ([tuple(int(v) for v in s.split("x")) for s in args.size] if args.size
             else [(320, 240), (640, 480)])

    sys.path.insert(0, str(ROOT))
    import numpy as np

    from hiatrack.body import default_model, rest_pose
    from hiatrack.body.pose import UNIT_NAMES
    from hiatrack.imaging.chamfer import ChamferConfig
    from hiatrack.imaging.score import SceneEdges, score_changed
    from hiatrack.render.synthesis import Synthesizer
    from hiatrack.synth.rig import RigSpec, corner_rig

    model = default_model()
    base = rest_pose((0.0, 0.0, model.standing_root_z()))
    base[6], base[9], base[10], base[13] = 40.0, 30.0, 20.0, 20.0
    unit = UNIT_NAMES.index("l_arm")
    config = ChamferConfig(threshold=20.0)

    print(f"{'size':>8} {'batch':>6} {'hyp/s':>8} {'ms/batch':>9} {'synthesis':>10} "
          f"{'scoring':>8}")
    for size in sizes:
        rng = np.random.default_rng(0)
        rig = corner_rig(RigSpec(size=size), rng=np.random.default_rng(0))
        synth = Synthesizer(model, rig.cameras)
        w, h = size
        points = []
        for view in synth.render(base):
            per_unit = []
            for c in view.contours[0]:
                keep = rng.random(len(c)) > 0.1
                c = c[keep] + rng.integers(-1, 2, (int(keep.sum()), 2))
                if len(c):
                    clutter = c[rng.integers(0, len(c), len(c) // 5)] + rng.integers(
                        -12, 13, (len(c) // 5, 2))
                    c = np.concatenate([c, clutter])
                per_unit.append(np.clip(c, 0, [w - 1, h - 1]))
            points.append([per_unit])
        scene = SceneEdges(points, [(h, w)] * len(rig))
        for c in range(len(rig)):  # once per frame in the tracker: not timed
            scene.distance_map(c, 0, unit)
        for batch in (18, 100):
            hyp = np.repeat(base[None], batch, axis=0)
            hyp[:, 6:10] += rng.uniform(-15.0, 15.0, (batch, 4))
            hyp[:, 6] = np.abs(hyp[:, 6])
            hyp[:, 9] = np.abs(hyp[:, 9])
            views = synth.render_changed(base, 0, unit, hyp)  # warm: base cached
            t_syn = _best(partial(synth.render_changed, base, 0, unit, hyp), args.repeat)
            t_score = _best(partial(score_changed, views, scene, 0, unit, config), args.repeat)
            total = t_syn + t_score
            print(f"{w}x{h:<4} {batch:6d} {batch / total:8.0f} {total * 1e3:9.2f} "
                  f"{t_syn / total:10.0%} {t_score / total:8.0%}")
        # the two ways to the scene term DD̄(S, M), same result, last batch
        times = {m: _best(partial(score_changed, views, scene, 0, unit, config, method=m),
                          args.repeat) for m in ("pairs", "box")}
        print(f"{'':>8} scoring {batch} hypotheses: brute-force pairs {times['pairs'] * 1e3:.1f} "
              f"ms, box distance maps {times['box'] * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
