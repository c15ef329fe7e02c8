"""Tracking with the acquired body model instead of the true one (issue 6;
``make experiments``).

The subject of the bundled ``two-elbow-rotation`` recording is the default
adult, the same body as the bundled acquisition views ``fixtures/
acquisition``. The model is acquired (:func:`hiatrack.acquisition.fit.
acquire`) from those views (``--source fixture``: the 320 x 240 FORMATS.md
folder read by ``hiatrack acquire-model``'s reader) or from FRONT and SIDE
label images ray-cast at ``--size`` (``--source render``, default 640 x 480);
then the recording is tracked twice by ``hiatrack track``'s action (default
configuration), from the true first pose (the tracking alone, no bootstrap),
once with the true model and once with the acquired one. Printed: the MPJPE
(15 joints, mm, mean over the frames; the joints are those the tracker
reports, i.e. of the model it tracks with) and the worst frame for both, and
the difference, against the acceptance of issue 6 (at most 10 mm).

The tracker takes about 10 s per frame at 320 x 240 on this machine, hence
the default ``--frames 0:8``; ``--frames all`` tracks all 30.

Usage: python experiments/acquisition_tracking.py [--frames 0:8|all]
           [--source fixture|render] [--size 640x480] [--out DIR]
Writes DIR/acquired_model.json, DIR/true.h5 and DIR/acquired.h5
(default out/acquisition_tracking).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RECORDING = "two-elbow-rotation"
#: Acceptance of issue 6: extra MPJPE (mm) of the acquired model.
TOLERANCE_MM = 10.0


def acquired_model(source: str, size):
    """The model acquired from the bundled views or from rendered ones, and
    a one-line description of where it came from."""
    from hiatrack.acquisition.fit import acquire

    if source == "fixture":
        from hiatrack.io.acquisition import read_acquisition

        folder = ROOT / "fixtures" / "acquisition"
        inputs = read_acquisition(folder)
        result = acquire(inputs.labels, inputs.cameras)
        h, w = next(iter(inputs.labels.values())).shape
        return result.model, f"fixtures/acquisition ({w} x {h})"
    from hiatrack.body import default_model
    from hiatrack.synth.acquisition import acquisition_pose, acquisition_rig, label_views

    truth = default_model()
    pose = acquisition_pose(truth)
    rig = acquisition_rig(truth, pose, size)
    result = acquire(label_views(truth, pose, rig.cameras), {c.name: c for c in rig})
    where = f"ray-cast FRONT and SIDE labels of the default adult ({size[0]} x {size[1]})"
    return result.model, where


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", default="0:8", help="A:B (frames A .. B-1) or 'all'")
    ap.add_argument("--source", choices=["fixture", "render"], default="fixture",
                    help="acquire from fixtures/acquisition or from ray-cast views")
    ap.add_argument("--size", default="640x480", help="image size of --source render")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "acquisition_tracking")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import dataclasses

    from hiatrack.acquisition.evaluation import segment_lengths
    from hiatrack.actions.track import run_track
    from hiatrack.io.model_json import read_model, write_model
    from hiatrack.io.track_h5 import read_track

    rec = ROOT / "fixtures" / RECORDING
    truth = read_track(rec / "ground_truth" / "track.h5")
    true_model_path = rec / "ground_truth" / "model.json"
    frames = None if args.frames == "all" else tuple(int(v) for v in args.frames.split(":"))
    args.out.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    size = tuple(int(v) for v in args.size.lower().split("x"))
    model, where = acquired_model(args.source, size)
    model = dataclasses.replace(model, name=f"acquired ({args.source})")
    acquired_path = args.out / "acquired_model.json"
    write_model(acquired_path, model)
    print(f"acquired from {where} in {time.perf_counter() - t0:.1f} s")
    seg_t = segment_lengths(read_model(true_model_path))
    seg_f = segment_lengths(model)
    print("segment length error %: " + "  ".join(
        f"{k} {100.0 * (seg_f[k] / seg_t[k] - 1.0):+.1f}" for k in seg_t))

    init = truth.poses[:, 0]
    results = {}
    for label, path in (("true", true_model_path), ("acquired", acquired_path)):
        summary = run_track(rec, path, args.out / f"{label}.h5", n_people=truth.n_humans,
                            init_pose=init, frames=frames, progress=False)
        tr = read_track(args.out / f"{label}.h5")
        err = np.linalg.norm(tr.joints - truth.joints[:, tr.frames], axis=3).mean(axis=2)
        results[label] = (err[0], summary, tr)
        print(f"tracked {len(tr.frames)} frames with the {label} model: "
              f"{summary.seconds / max(summary.frames, 1):.1f} s/frame")
        sys.stdout.flush()

    print(f"\n{RECORDING}, frames {args.frames}, from the true first pose")
    print(f"{'model':>10} {'MPJPE mm':>9} {'worst':>7} {'lost':>5}")
    for label, (err, _summary, tr) in results.items():
        print(f"{label:>10} {err.mean():9.1f} {err.max():7.1f} "
              f"{int(np.sum(tr.status[0] == 2)):5d}")
    diff = results["acquired"][0].mean() - results["true"][0].mean()
    ok = diff <= TOLERANCE_MM
    print(f"\nMPJPE difference (acquired - true): {diff:+.1f} mm "
          f"({'met' if ok else 'NOT met'}: at most {TOLERANCE_MM:.0f} mm)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
