"""Real photos: OpenCV's stereo checkerboard sample (Debian's opencv-doc,
``examples/data/left*.jpg`` and ``right*.jpg``, 9 x 6 inner corners).

Our ``hiatrack calibrate`` on those two cameras is checked against OpenCV's
own calibration of the same images: ``cv2.calibrateCamera`` per camera and
``cv2.stereoCalibrate`` for the pair, and against the intrinsics OpenCV
ships for the left camera (``left_intrinsics.yml``, computed with a fixed
aspect ratio). Skipped when opencv-doc is not installed (``make test``
installs it where it can).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from hiatrack.geometry import compose, invert, rotation_angle_deg
from hiatrack.io.calibration_toml import read_calibration

DATA = Path("/usr/share/doc/opencv-doc/examples/data")
pytestmark = pytest.mark.skipif(not (DATA / "left01.jpg").exists(),
                                reason="Debian's opencv-doc (OpenCV sample photos) not installed")


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    root = tmp_path_factory.mktemp("opencv-stereo")
    for side in ("left", "right"):
        folder = root / "extrinsics" / side
        folder.mkdir(parents=True)
        for f in sorted(DATA.glob(f"{side}[0-9][0-9].jpg")):
            shutil.copy(f, folder / f.name[len(side):])  # left01.jpg -> 01.jpg: same instant
    (root / "board.toml").write_text('type = "checkerboard"\ncolumns = 9\nrows = 6\n'
                                     "square_length = 25.0\n")
    return root


@pytest.fixture(scope="module")
def ours(photos, tmp_path_factory):
    from cli.main import main

    out = tmp_path_factory.mktemp("opencv-stereo-out") / "calibration.toml"
    assert main(["-q", "calibrate", str(photos), "-o", str(out), "--fit-k3"]) == 0
    return read_calibration(out)


def _detections(photos, side):
    import cv2

    obj, img, names = [], [], []
    grid = np.zeros((54, 3), np.float32)
    grid[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 25.0
    for f in sorted((photos / "extrinsics" / side).glob("*.jpg")):
        g = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCorners(g, (9, 6))
        if not ok:
            continue
        c = cv2.cornerSubPix(g, c, (11, 11), (-1, -1),
                             (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 1e-3))
        obj.append(grid)
        img.append(c)
        names.append(f.name)
    return obj, img, names


def test_against_opencv_calibration(photos, ours):
    import cv2

    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    cv_cams = {}
    data = {}
    for side in ("left", "right"):
        obj, img, names = _detections(photos, side)
        assert len(names) >= 10
        rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, (640, 480), None, None, criteria=crit)
        cv_cams[side] = (K, dist)
        data[side] = dict(zip(names, img))
        cam = ours.camera(side)
        assert abs(cam.fx / K[0, 0] - 1) < 0.01, side
        assert abs(cam.fy / K[1, 1] - 1) < 0.01, side
        assert abs(cam.cx - K[0, 2]) < 5 and abs(cam.cy - K[1, 2]) < 5, side
        # undistorted image of the corners agrees within half a pixel
        pts = np.concatenate(img).reshape(-1, 1, 2).astype(np.float64)
        ideal_cv = cv2.undistortPoints(pts, K, dist, P=K).reshape(-1, 2)
        ideal_ours = cam.undistort_pixels(pts.reshape(-1, 2))
        assert np.median(np.linalg.norm(ideal_cv - ideal_ours, axis=1)) < 0.5, side

    common = sorted(set(data["left"]) & set(data["right"]))
    grid = np.zeros((54, 3), np.float32)
    grid[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 25.0
    (Kl, dl), (Kr, dr) = cv_cams["left"], cv_cams["right"]
    rms, *_, R, T, _, _ = cv2.stereoCalibrate(
        [grid] * len(common), [data["left"][n] for n in common],
        [data["right"][n] for n in common], Kl, dl, Kr, dr, (640, 480),
        flags=cv2.CALIB_FIX_INTRINSIC, criteria=crit)
    left, right = ours.camera("left"), ours.camera("right")
    R_lr, t_lr = compose(right.R, right.t, *invert(left.R, left.t))
    assert rotation_angle_deg(R, R_lr) < 0.5
    assert abs(np.linalg.norm(t_lr) / np.linalg.norm(T) - 1) < 0.02  # baseline length
    cosang = np.dot(T.ravel(), t_lr) / (np.linalg.norm(T) * np.linalg.norm(t_lr))
    assert np.degrees(np.arccos(min(1.0, cosang))) < 2.0  # direction of the 8 cm baseline


def test_against_opencv_shipped_intrinsics(ours):
    """left_intrinsics.yml: OpenCV's own calibration of the left camera
    (aspect ratio fixed, so fx = fy)."""
    text = (DATA / "left_intrinsics.yml").read_text()
    block = re.search(r"camera_matrix:.*?data: \[(.*?)\]", text, re.S).group(1)
    K = np.array([float(v) for v in block.replace("\n", " ").split(",")]).reshape(3, 3)
    cam = ours.camera("left")
    assert abs(cam.fx / K[0, 0] - 1) < 0.01
    assert abs(cam.cx - K[0, 2]) < 5 and abs(cam.cy - K[1, 2]) < 5
