"""The experiment of Figure 3.20 (``make experiments``): a template of the
left arm cut from one performer's elbow rotation finds another performer's.

The template: the bundled ``fixtures/two-elbow-rotation`` ground-truth track,
frames 2:17 (the elbows rotate forward, shoulder abduction 0 to 60 degrees
in 14 frames), features ``l_shoulder_*, l_elbow_flexion``
(``hiatrack recognize template``). The other performer
(``hiatrack.recognition.synthetic.elbow_rotation_performance``): a wave
first, then the same movement slower (0 to 55 degrees in 21 frames, frames
48-69), then the left arm raised forward, with tracking noise on every
angle. ``hiatrack recognize match`` writes the curves and Figure 3.20
(``--plot``). Printed: the detection (true start 48) and, over 20 noise
draws per noise level, how often exactly one detection starts within 2
frames of the truth.

Usage: python experiments/recognition_two_elbow_rotation.py [--out DIR]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TRACK = ROOT / "fixtures" / "two-elbow-rotation" / "ground_truth" / "track.h5"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "recognition")
    ap.add_argument("--draws", type=int, default=20)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from cli.main import main as hiatrack
    from hiatrack.io.matches_h5 import read_matches
    from hiatrack.io.template_h5 import read_template
    from hiatrack.io.track_h5 import write_track
    from hiatrack.recognition import detect, match_stream
    from hiatrack.recognition.synthetic import elbow_rotation_performance

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    template = out / "elbow-rotation.h5"
    assert hiatrack(["-q", "recognize", "template", str(TRACK), "--params",
                     "l_shoulder_*,l_elbow_flexion", "--frames", "2:17", "--label",
                     "elbow-rotation", "-o", str(template)]) == 0
    poses, joints, (first, last) = elbow_rotation_performance(np.random.default_rng(0),
                                                              noise_deg=1.0)
    other = out / "d-two-elbow-rotation.h5"
    write_track(other, np.arange(len(poses)), poses[None], joints[None], fps=25.0)
    matches = out / "matches.h5"
    assert hiatrack(["-q", "recognize", "match", str(other), str(template), "-o", str(matches),
                     "--csv", "--plot", str(out / "figure_3_20.png")]) == 0
    m = read_matches(matches)
    t = read_template(template)
    curve = m.curves[0]
    print(f"template {t.label}: {t.n_frames} frames x {t.spec.k} features from {TRACK.name}; "
          f"threshold {t.threshold:.4f}")
    print(f"other performer: {len(poses)} frames, forward rotation at frames {first}-{last} "
          "(noise 1 deg)")
    for d in m.detections:
        print(f"detection: frames {d.start}-{d.end}, D = {d.dissimilarity:.4f} "
              f"(start error {d.start - first:+d}, end error {d.end - last:+d})")
    away = np.ones(len(curve.dissimilarity), bool)
    away[first - t.n_frames:last + t.n_frames] = False
    print(f"smallest D away from the rotation: {np.nanmin(curve.dissimilarity[away]):.4f}")
    print(f"figure: {out / 'figure_3_20.png'}")
    print(f"\n{'noise deg':>9} {'one detection, |start error| <= 2':>35} {'D at detection':>15}")
    for noise in (0.5, 1.0, 1.5, 2.0, 3.0):
        good, Ds = 0, []
        for seed in range(args.draws):
            p, j, _ = elbow_rotation_performance(np.random.default_rng(seed), noise_deg=noise)
            res = match_stream(t.features, t.spec.extract(p, j), weights=t.weights)
            dets = detect(res.dissimilarity, res.start, t.threshold)
            if len(dets) == 1 and abs(dets[0].start - first) <= 2:
                good += 1
                Ds.append(dets[0].dissimilarity)
        mean = f"{np.mean(Ds):.4f}" if Ds else "-"
        print(f"{noise:9.1f} {f'{good}/{args.draws}':>35} {mean:>15}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
