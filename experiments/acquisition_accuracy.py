"""Body model acquisition from two views against ground truth (issue 6;
``make experiments``).

Three builds of the body model (the default adult, a tall thin and a short
broad one: :data:`hiatrack.synth.acquisition.BODY_BUILDS`) stand in the
acquisition pose and are seen by the FRONT and SIDE cameras of ``hiatrack
synth acquisition`` (exact ray-cast labels, ``--size``, default 640 x 480);
each is acquired from clean labels and from labels whose boundaries are moved
by 1-2 px at random (:func:`hiatrack.synth.acquisition.perturb_labels`).
Printed per case: the error of every segment length (%), the IoU of every
part's visible region in a held-back third view (45 degrees between the two
used; the true model in its pose against the acquired model in its
estimated pose), the total volume error (%) and the time; then the
acceptance lines of issue 6 (clean: lengths within 3 %, IoU >= 0.9, volume
within 10 %; noisy: twice those).

Usage: python experiments/acquisition_accuracy.py [--size 640x480] [--seed 0]
       [--builds default,tall-thin,short-broad] [--no-noise]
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
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--builds", default="default,tall-thin,short-broad")
    ap.add_argument("--no-noise", action="store_true", help="Clean labels only.")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from hiatrack.acquisition.evaluation import model_volume, part_ious, segment_lengths
    from hiatrack.acquisition.fit import acquire
    from hiatrack.body import default_model
    from hiatrack.synth.acquisition import (
        BODY_BUILDS,
        acquisition_pose,
        acquisition_rig,
        label_views,
        perturb_labels,
        scaled_model,
        view_camera,
    )

    size = tuple(int(v) for v in args.size.lower().split("x"))
    kinds = ["clean"] + ([] if args.no_noise else ["noisy"])
    rows, ok_all = [], True
    for build in args.builds.split(","):
        length, width = BODY_BUILDS[build]
        truth = scaled_model(default_model(), length=length, width=width, name=build)
        pose = acquisition_pose(truth)
        rig = acquisition_rig(truth, pose, size)
        held = view_camera(truth, pose, size, "HELD", 45.0)
        clean = label_views(truth, pose, rig.cameras)
        held_true = label_views(truth, pose, [held])["HELD"]
        for kind in kinds:
            if kind == "clean":
                labels = clean
            else:
                rng = np.random.default_rng([args.seed, 6, list(BODY_BUILDS).index(build)])
                labels = {k: perturb_labels(v, rng) for k, v in clean.items()}
            t0 = time.perf_counter()
            result = acquire(labels, {c.name: c for c in rig})
            seconds = time.perf_counter() - t0
            seg_t, seg_f = segment_lengths(truth), segment_lengths(result.model)
            seg_err = {k: 100.0 * (seg_f[k] - seg_t[k]) / seg_t[k] for k in seg_t}
            held_fit = label_views(result.model, result.pose, [held])["HELD"]
            ious = part_ious(held_true, held_fit)
            vol = 100.0 * (model_volume(result.model) / model_volume(truth) - 1.0)
            factor = 1.0 if kind == "clean" else 2.0
            limb_keys = ("upper_arm", "lower_arm", "upper_leg", "lower_leg", "torso")
            ok_len = max(abs(seg_err[k]) for k in limb_keys) <= 3.0 * factor
            ok_iou = min(ious.values()) >= 1.0 - 0.1 * factor
            ok_vol = abs(vol) <= 10.0 * factor
            ok_all &= ok_len and ok_iou and ok_vol
            rows.append((build, kind, seg_err, ious, vol, seconds, ok_len, ok_iou, ok_vol))
            print(f"\n{build} / {kind} labels: {seconds:.1f} s, volume {vol:+.1f} %")
            print("  segment length error %: " + "  ".join(f"{k} {v:+.1f}"
                                                         for k, v in seg_err.items()))
            print("  held-back IoU:          " + "  ".join(f"{k} {v:.3f}"
                                                         for k, v in ious.items()))
            sys.stdout.flush()
    print("\ncase                    max |len| %  (limbs, torso)  min IoU (part)        volume %  "
          "acceptance")
    for build, kind, seg_err, ious, vol, _seconds, ok_len, ok_iou, ok_vol in rows:
        keys = ("upper_arm", "lower_arm", "upper_leg", "lower_leg", "torso")
        worst = max(keys, key=lambda k: abs(seg_err[k]))
        low = min(ious, key=ious.get)
        tol = "3 %/0.9/10 %" if kind == "clean" else "6 %/0.8/20 %"
        verdict = "met" if (ok_len and ok_iou and ok_vol) else (
            "NOT met: " + ", ".join(n for n, o in (("lengths", ok_len), ("IoU", ok_iou),
                                                  ("volume", ok_vol)) if not o))
        print(f"{build + ' / ' + kind:23s} {abs(seg_err[worst]):6.2f} ({worst:9s})      "
              f"{ious[low]:.3f} ({low:12s}) {vol:+7.1f}   {verdict} [{tol}]")
    print("\nall acceptance items met" if ok_all else "\nsome acceptance items NOT met")
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
