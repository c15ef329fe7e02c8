"""How closely hiatrack's calibration agrees with OpenCV's own
(``make experiments``).

1. The bundled capture: per camera, ``cv2.calibrateCamera`` on the same
   detections (all of its views); per pair, ``cv2.stereoCalibrate`` on the
   corners both cameras saw, with our intrinsics held.
2. OpenCV's stereo sample photos (Debian's opencv-doc, if installed):
   ``hiatrack calibrate --fit-k3`` against ``cv2.calibrateCamera`` and
   ``cv2.stereoCalibrate`` on the same photos, and against the intrinsics
   OpenCV ships for the left camera.

The tests in tests/calibration/test_opencv_*.py assert bounds on these.
"""

from __future__ import annotations

import re
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PHOTOS = Path("/usr/share/doc/opencv-doc/examples/data")
CRITERIA = (3, 200, 1e-12)  # cv2.TERM_CRITERIA_COUNT | EPS


def bundled(capture: Path) -> None:
    import cv2

    from hiatrack.actions.calibrate import detect_capture
    from hiatrack.calibration.rig_calibration import CalibrationConfig, calibrate_rig
    from hiatrack.geometry import compose, invert, rotation_angle_deg
    from hiatrack.io.board_toml import read_board
    from hiatrack.io.capture import open_capture

    layout = open_capture(capture)
    board = read_board(layout.board_file)
    dets, _ = detect_capture(layout, board, progress=False)
    ours = calibrate_rig(dets, board, CalibrationConfig(intrinsics_model="fix_k3"))
    print(f"{capture.name}: ours against cv2.calibrateCamera (same detections, k3 = 0)")
    print(f"  {'camera':<8} {'d fx %':>8} {'d fy %':>8} {'d cx px':>8} {'d cy px':>8}")
    for cam in ours.rig:
        views = [d for _, d in dets.intrinsics.get(cam.name, [])]
        views += [dets.extrinsics[k][cam.name] for k in dets.frame_order
                  if cam.name in dets.extrinsics.get(k, {})]
        _, K, _, _, _ = cv2.calibrateCamera(
            [board.object_points[d.ids].astype(np.float32) for d in views],
            [d.corners_px.astype(np.float32) for d in views], cam.size, None, None,
            flags=cv2.CALIB_FIX_K3, criteria=CRITERIA)
        print(f"  {cam.name:<8} {100 * (cam.fx / K[0, 0] - 1):8.3f} "
              f"{100 * (cam.fy / K[1, 1] - 1):8.3f} {cam.cx - K[0, 2]:8.2f} "
              f"{cam.cy - K[1, 2]:8.2f}")
    print("  pairs against cv2.stereoCalibrate (our intrinsics held)")
    print(f"  {'pair':<14} {'d rot deg':>10} {'d T %':>8}")
    for p in ours.pairs:
        a, b = p.cameras
        obj, pa, pb = [], [], []
        for k in ours.pair_estimates[p.cameras].frames:
            da, db = dets.extrinsics[k][a], dets.extrinsics[k][b]
            common = np.intersect1d(da.ids, db.ids)
            obj.append(board.object_points[common].astype(np.float32))
            pa.append(da.subset(common).astype(np.float32))
            pb.append(db.subset(common).astype(np.float32))
        ca, cb = ours.rig.camera(a), ours.rig.camera(b)
        *_, R, T, _, _ = cv2.stereoCalibrate(obj, pa, pb, ca.K.copy(), ca.dist.copy(),
                                             cb.K.copy(), cb.dist.copy(), ca.size,
                                             flags=cv2.CALIB_FIX_INTRINSIC, criteria=CRITERIA)
        R_ab, t_ab = compose(cb.R, cb.t, *invert(ca.R, ca.t))
        dT = 100 * np.linalg.norm(T.ravel() - t_ab) / np.linalg.norm(t_ab)
        print(f"  {a + '-' + b:<14} {rotation_angle_deg(R, R_ab):10.4f} {dT:8.4f}")


def photos() -> None:
    import cv2

    from cli.main import main as cli
    from hiatrack.geometry import compose, invert, rotation_angle_deg
    from hiatrack.io.calibration_toml import read_calibration

    if not (PHOTOS / "left01.jpg").exists():
        print("OpenCV stereo photos: skipped (Debian's opencv-doc is not installed)")
        return
    grid = np.zeros((54, 3), np.float32)
    grid[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 25.0
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        found = {}
        for side in ("left", "right"):
            (root / "extrinsics" / side).mkdir(parents=True)
            found[side] = {}
            for f in sorted(PHOTOS.glob(f"{side}[0-9][0-9].jpg")):
                dst = root / "extrinsics" / side / f.name[len(side):]
                shutil.copy(f, dst)
                g = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
                ok, c = cv2.findChessboardCorners(g, (9, 6))
                if ok:
                    found[side][dst.name] = cv2.cornerSubPix(g, c, (11, 11), (-1, -1),
                                                             (3, 30, 1e-3))
        (root / "board.toml").write_text('type = "checkerboard"\ncolumns = 9\nrows = 6\n'
                                         "square_length = 25.0\n")
        if cli(["-q", "calibrate", str(root), "-o", str(root / "c.toml"), "--fit-k3"]) != 0:
            return
        ours = read_calibration(root / "c.toml")
    print("OpenCV stereo photos (9 x 6, 25 mm): ours against OpenCV on the same photos")
    cv = {}
    for side in ("left", "right"):
        views = list(found[side].values())
        _, K, d, _, _ = cv2.calibrateCamera([grid] * len(views), views, (640, 480), None, None,
                                            criteria=CRITERIA)
        cv[side] = (K, d)
        cam = ours.camera(side)
        print(f"  {side:<6} d fx {100 * (cam.fx / K[0, 0] - 1):+.3f} %, "
              f"d cx {cam.cx - K[0, 2]:+.2f} px, d cy {cam.cy - K[1, 2]:+.2f} px")
    text = (PHOTOS / "left_intrinsics.yml").read_text()
    block = re.search(r"camera_matrix:.*?data: \[(.*?)\]", text, re.S).group(1)
    K_shipped = np.array([float(v) for v in block.replace("\n", " ").split(",")]).reshape(3, 3)
    print(f"  left against left_intrinsics.yml: d fx "
          f"{100 * (ours.camera('left').fx / K_shipped[0, 0] - 1):+.3f} %")
    common = sorted(set(found["left"]) & set(found["right"]))
    *_, R, T, _, _ = cv2.stereoCalibrate(
        [grid] * len(common), [found["left"][n] for n in common],
        [found["right"][n] for n in common], *cv["left"], *cv["right"], (640, 480),
        flags=cv2.CALIB_FIX_INTRINSIC, criteria=CRITERIA)
    left, right = ours.camera("left"), ours.camera("right")
    R_lr, t_lr = compose(right.R, right.t, *invert(left.R, left.t))
    cosang = np.dot(T.ravel(), t_lr) / (np.linalg.norm(T) * np.linalg.norm(t_lr))
    print(f"  pair: d rot {rotation_angle_deg(R, R_lr):.3f} deg, baseline "
          f"{np.linalg.norm(t_lr):.2f} mm vs {np.linalg.norm(T):.2f} mm, direction "
          f"{np.degrees(np.arccos(min(1.0, cosang))):.2f} deg apart")


def main() -> int:
    bundled(ROOT / "fixtures" / "calib-4cam")
    photos()
    return 0


if __name__ == "__main__":
    sys.exit(main())
