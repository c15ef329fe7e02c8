"""Robustness of the tracker: MPJPE, and the frames lost or re-initialized,
under image noise, fewer cameras, calibration error and model shape error
(issue 5's sweep).

Every condition tracks the first frames of the ``two-elbow-rotation``
motion (4 cameras, 320x240) from the true first pose with the default
configuration, so that the figures measure the tracking alone:

* image noise σ: the recording re-rendered with ``--noise`` 2 (bundled), 6, 12;
* cameras: the bundled recording tracked with 2 (FRONT, RIGHT), 3 and 4 cameras;
* calibration error: re-rendered with every camera turned by 0.5 degree
  (``--camera-error-deg 0.5``) or moved by 1 % of its distance to the
  centre of the room (``--camera-error-mm``), tracked with the true
  calibration;
* model shape error: the bundled recording tracked with every part's size
  ``a`` scaled by 0.9 and 1.1.

Usage: python experiments/tracking_robustness.py [--frames N]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
REC = ROOT / "fixtures" / "two-elbow-rotation"


def track_error(recording, model, frames, calibration=None) -> tuple[float, float, int, int]:
    """MPJPE mean and worst (mm) over frames 1 .. frames-1, and how many of
    them were lost and re-initialized."""
    from hiatrack.actions.track import run_track
    from hiatrack.io.track_h5 import read_track

    truth = read_track(REC / "ground_truth" / "track.h5")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "t.h5"
        run_track(recording, model, out, calibration=calibration, init_pose=truth.poses[:, 0],
                  frames=(0, frames), progress=False)
        tr = read_track(out)
    err = np.linalg.norm(tr.joints[0] - truth.joints[0, tr.frames], axis=2).mean(axis=1)
    status = tr.status[0, 1:]
    return (float(err[1:].mean()), float(err[1:].max()), int(np.sum(status == 2)),
            int(np.sum(status == 1)))


def render(tmp: Path, name: str, frames: int, *extra) -> Path:
    from cli.main import main as hiatrack

    out = tmp / name
    rc = hiatrack(["-q", "synth", "recording", str(out), "--motion", "two-elbow-rotation",
                   "--size", "320x240", "--frames-range", f"0:{frames}", *extra])
    if rc != 0:
        raise SystemExit(f"could not render {name}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8)
    args = ap.parse_args(argv)
    from hiatrack.io.calibration_toml import read_calibration, write_calibration
    from hiatrack.rig import CameraRig

    n = args.frames
    model = REC / "ground_truth" / "model.json"
    rig = read_calibration(REC / "calibration.toml")
    centre = np.array([0.0, 0.0, 900.0])
    dist = np.mean([np.linalg.norm(c.center - centre) for c in rig.cameras])
    rows = []
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        rows.append(("baseline (noise 2, 4 cameras)", track_error(REC, model, n)))
        for sigma in (6.0, 12.0):
            rec = render(tmp, f"noise{sigma:g}", n, "--noise", str(sigma))
            rows.append((f"image noise sigma {sigma:g}", track_error(rec, model, n)))
        for k in (2, 3):
            sub = tmp / f"cams{k}.toml"
            write_calibration(sub, CameraRig(rig.cameras[:k], rig.world))
            rows.append((f"{k} cameras", track_error(REC, model, n, calibration=sub)))
        rec = render(tmp, "rot", n, "--camera-error-deg", "0.5")
        rows.append(("calibration: cameras turned 0.5 deg", track_error(rec, model, n)))
        rec = render(tmp, "shift", n, "--camera-error-mm", f"{0.01 * dist:.1f}")
        rows.append((f"calibration: cameras moved 1 % ({0.01 * dist:.0f} mm)",
                     track_error(rec, model, n)))
        for scale in (0.9, 1.1):
            doc = json.loads(model.read_text())
            for part in doc["parts"].values():
                part["a"] *= scale
            m = tmp / f"model{scale}.json"
            m.write_text(json.dumps(doc))
            rows.append((f"model part sizes x{scale}", track_error(REC, m, n)))
    print(f"two-elbow-rotation, frames 1..{n - 1} from the true first pose; MPJPE mm")
    print(f"{'condition':>42} {'mean':>7} {'worst':>7} {'lost':>5} {'re-init':>7}")
    for name, (mean, worst, lost, reinit) in rows:
        print(f"{name:>42} {mean:7.1f} {worst:7.1f} {lost:5d} {reinit:7d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
