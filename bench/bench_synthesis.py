"""``make bench``: synthesized views per second (hiatrack.render.synthesis).

Full-body views (``Synthesizer.render``) and one-limb-changed views
(``Synthesizer.render_changed`` with a batch of arm hypotheses) on the
4-camera room-corner rig at 320x240 and 640x480, single process. The
issue's target is >= 20,000 one-limb-changed views/s (a 1,100-hypothesis
4-view frame in 0.25 s).

Two bases: the left arm raised 40 degrees sideways (the headline figure),
and hanging beside the torso ("hanging"), where the arm's silhouette lies
over the torso's in the oblique views and the upper arm's top is inside the
torso, so that most of its pixels need a per-pixel depth test.

``render_whole`` is the compiled z-buffer the tracker scores its hypotheses
with (every part redrawn per hypothesis; the outlines of the parts that do
not move kept between calls): the same arm batches, and a batch of
whole-body hypotheses (the root moved by up to 30 mm).

Usage: python bench/bench_synthesis.py [--batch N] [--repeat N] [--size WxH]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), sorted(times)[len(times) // 2]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=100, help="arm hypotheses per call")
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--size", action="append", default=None,
                    help="image size WxH (repeatable; default 320x240 and 640x480)")
    args = ap.parse_args(argv)
    sizes = ([tuple(int(v) for v in s.split("x")) for s in args.size] if args.size
             else [(320, 240), (640, 480)])

    sys.path.insert(0, str(ROOT))
    import numpy as np

    from hiatrack.body import default_model, rest_pose
    from hiatrack.render.synthesis import Synthesizer
    from hiatrack.synth.rig import RigSpec, corner_rig

    model = default_model()
    base = rest_pose((0.0, 0.0, model.standing_root_z()))
    base[6], base[9], base[10], base[13] = 40.0, 30.0, 20.0, 20.0
    hanging = rest_pose((0.0, 0.0, model.standing_root_z()))
    hanging[9], hanging[13] = 30.0, 20.0

    def arm_hypotheses(pose, seed):
        rng = np.random.default_rng(seed)
        hyp = np.repeat(pose[None], args.batch, axis=0)
        hyp[:, 6:10] += rng.uniform(-15.0, 15.0, (args.batch, 4))   # l_arm within +-15 deg
        hyp[:, 6] = np.abs(hyp[:, 6])
        hyp[:, 9] = np.abs(hyp[:, 9])
        return hyp

    hyp, hyp_hanging = arm_hypotheses(base, 1), arm_hypotheses(hanging, 2)
    print(f"{'rig':>10} {'what':>34} {'ms/call':>9} {'views/s':>9}")
    for size in sizes:
        rig = corner_rig(RigSpec(size=size), rng=np.random.default_rng(0))
        synth = Synthesizer(model, rig.cameras)
        n_cam = len(rig)
        synth.render(base)
        best, _ = _best(lambda s=synth: s.render(base, reuse=False), args.repeat)
        print(f"{size[0]}x{size[1]:<4} {'render (full body)':>34} {best * 1e3:9.2f} "
              f"{n_cam / best:9.0f}")
        for name, b, h in (("", base, hyp), (", hanging", hanging, hyp_hanging)):
            synth.render_changed(b, 0, "l_arm", h)            # warm: base cached
            best, _ = _best(lambda s=synth, b=b, h=h: s.render_changed(b, 0, "l_arm", h),
                            args.repeat)
            what = f"render_changed ({args.batch} arm{name})"
            print(f"{size[0]}x{size[1]:<4} {what:>34} {best * 1e3:9.2f} "
                  f"{n_cam * args.batch / best:9.0f}")
            if not name:
                frame = best / args.batch * 1100
                print(f"{'':>10} {'-> 1,100-hypothesis frame':>34} {frame * 1e3:9.1f} ms "
                      f"(target 250 ms)")
            # The compiled z-buffer (the tracker's path): every part redrawn.
            synth.render_whole(b, 0, h, unit="l_arm")         # warm: compiled, outlines kept
            best, _ = _best(lambda s=synth, b=b, h=h: s.render_whole(b, 0, h, unit="l_arm"),
                            args.repeat)
            what = f"render_whole ({args.batch} arm{name})"
            print(f"{size[0]}x{size[1]:<4} {what:>34} {best * 1e3:9.2f} "
                  f"{n_cam * args.batch / best:9.0f}")
        whole = np.repeat(base[None], args.batch, axis=0)
        whole[:, :3] += np.random.default_rng(3).uniform(-30.0, 30.0, (args.batch, 3))
        synth.render_whole(base, 0, whole)
        best, _ = _best(lambda s=synth, w=whole: s.render_whole(base, 0, w), args.repeat)
        what = f"render_whole ({args.batch} whole-body)"
        print(f"{size[0]}x{size[1]:<4} {what:>34} {best * 1e3:9.2f} "
              f"{n_cam * args.batch / best:9.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
