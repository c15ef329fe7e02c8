"""The image analysis of §3.5 on the bundled synthetic recordings, against
their ground truth (the issue's acceptance figures).

For every frame and camera, with the true poses as the prediction:

* foreground IoU against the synthesized true silhouette, with the
  recording's background images and with backgrounds estimated from the
  frames (per-pixel temporal median of up to 25 frames);
* contour recall: the share of true occluding-contour pixels within 2 px of
  an edge pixel, for all edges, the foreground edges and the kept edges
  (after model-guided filtering);
* edge assignment accuracy: kept edge pixels given a unit present in the true
  label image within 1 px;
* torso axis (single-person recordings): the angle between the robust
  (iterative PCA) and plain PCA major axes of the foreground and the
  projected true torso-head axis (root joint to head centre; with straight
  legs together it is also the axis of the legs), degrees.

Usage: python experiments/image_analysis_on_recordings.py [RECORDING ...]
           [--debug-dir DIR]
``--debug-dir`` writes the pictures of Figures 3.12–3.16 for frame 0.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DEFAULT_RECORDINGS = ["two-elbow-rotation", "turn-walk", "handshake"]


def axis_error_deg(direction, truth):
    c = abs(float(np.dot(direction, truth)))
    return float(np.degrees(np.arccos(min(1.0, c))))


def true_axis_2d(model, pose, camera):
    """Unit 2-D direction of the projected root → head-centre line."""
    from hiatrack.body.pose import JOINT_INDEX

    joints = model.forward_kinematics(pose[None]).joints[0]
    a, b = camera.project(joints[[JOINT_INDEX["root"], JOINT_INDEX["head"]]])
    d = b - a
    return d / np.linalg.norm(d)


def run(name: str, debug_dir: Path | None) -> dict:
    from hiatrack.actions.image_analysis import write_debug_pictures
    from hiatrack.imaging.analysis import analyze_view
    from hiatrack.imaging.axis import plain_axis, robust_axis
    from hiatrack.imaging.debug import debug_pictures
    from hiatrack.imaging.evaluation import assignment_accuracy, contour_recall, mask_iou
    from hiatrack.imaging.foreground import (
        estimate_background,
        sample_frame_indices,
        subtract_background,
    )
    from tests.imaging.conftest import load_recording

    rec = load_recording(name)
    cams = rec.rig.names
    estimated = {c: estimate_background([rec.frame(c, int(t)) for t in
                                         sample_frame_indices(rec.n_frames, 25)], n_samples=None)
                 for c in cams}
    iou_bg, iou_est, recall, assign, axis_robust, axis_plain = [], [], {}, [], [], []
    right = counted = 0
    for t in range(rec.n_frames):
        truth = rec.truth(t)
        for i, c in enumerate(cams):
            image, view = rec.frame(c, t), truth[i]
            silhouette = view.labels > 0
            a = analyze_view(image, rec.backgrounds[c], predicted=view, camera=c)
            iou_bg.append(mask_iou(a.foreground.mask, silhouette))
            iou_est.append(mask_iou(subtract_background(image, estimated[c]).mask, silhouette))
            contour = np.concatenate([u for person in view.contours for u in person])
            for what, seg in (("all", a.edges), ("foreground", a.foreground_edges),
                              ("kept", a.kept)):
                r = contour_recall(contour, seg.points, silhouette.shape)
                recall.setdefault(what, [0.0, 0])
                recall[what][0] += r * len(contour)
                recall[what][1] += len(contour)
            acc, n = assignment_accuracy(a.kept.points, a.membership, view.labels)
            if n:
                right += acc * n
                counted += n
            fit = None
            if rec.poses.shape[1] == 1:
                truth_dir = true_axis_2d(rec.model, rec.poses[t, 0], rec.rig.cameras[i])
                fit = robust_axis(a.foreground.mask, rng=t)
                plain = plain_axis(a.foreground.mask, rng=t)
                if fit.ok and plain.ok:
                    axis_robust.append(axis_error_deg(fit.direction, truth_dir))
                    axis_plain.append(axis_error_deg(plain.direction, truth_dir))
            if debug_dir is not None and t == 0:
                pics = debug_pictures(image, a, predicted=view, axis_fit=fit)
                write_debug_pictures(debug_dir / name, t, c, pics)
    assign.append(right / max(counted, 1))
    return {
        "iou_bg": (np.mean(iou_bg), np.min(iou_bg)),
        "iou_est": (np.mean(iou_est), np.min(iou_est)),
        "recall": {k: v[0] / v[1] for k, v in recall.items()},
        "assign": (assign[0], counted),
        "axis": ((np.mean(axis_robust), np.max(axis_robust), np.mean(axis_plain),
                  np.max(axis_plain)) if axis_robust else None),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="*", default=DEFAULT_RECORDINGS)
    ap.add_argument("--debug-dir", type=Path, default=None)
    args = ap.parse_args(argv)
    print("foreground IoU vs true silhouette (mean / min over frames and cameras), contour "
          "recall within 2 px, edge assignment accuracy; targets >= 0.9 / 0.8 (estimated "
          "background) / 0.9 / 0.9")
    for name in args.recordings:
        r = run(name, args.debug_dir)
        print(f"\n{name}")
        print(f"  foreground IoU, background image     {r['iou_bg'][0]:.3f} / "
              f"{r['iou_bg'][1]:.3f}")
        print(f"  foreground IoU, estimated background {r['iou_est'][0]:.3f} / "
              f"{r['iou_est'][1]:.3f}")
        rec = r["recall"]
        print(f"  contour recall: all edges {rec['all']:.3f}, foreground edges "
              f"{rec['foreground']:.3f}, kept edges {rec['kept']:.3f}")
        print(f"  edge assignment accuracy {r['assign'][0]:.3f} ({r['assign'][1]} pixels)")
        if r["axis"] is not None:
            print("  torso axis error (deg, mean / max): robust PCA {:.2f} / {:.2f}, plain PCA "
                  "{:.2f} / {:.2f}".format(*r["axis"]))
    if args.debug_dir is not None:
        print(f"\ndebug pictures of frame 0: {args.debug_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
