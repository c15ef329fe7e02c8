"""Our calibration against OpenCV's ``calibrateCamera`` and
``stereoCalibrate`` run on the same detections of the bundled capture.

They solve smaller problems (one camera, or one pair with fixed
intrinsics) where our bundle adjustment solves all cameras jointly, so they
agree closely but not exactly: focal lengths within 0.2 %, principal
points within 2 px; with the same intrinsics, pair rotations within 0.05
degrees and translations within 0.1 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from hiatrack.calibration.rig_calibration import CalibrationConfig, calibrate_rig
from hiatrack.geometry import compose, invert, rotation_angle_deg

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ours(fixture_detections):
    dets, board = fixture_detections
    return calibrate_rig(dets, board, CalibrationConfig(intrinsics_model="fix_k3"))


def _criteria():
    import cv2

    return (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)


def test_intrinsics_agree_with_calibrate_camera(fixture_detections, ours):
    import cv2

    dets, board = fixture_detections
    for cam in ours.rig:
        views = [d for _, d in dets.intrinsics.get(cam.name, [])]
        views += [dets.extrinsics[k][cam.name] for k in dets.frame_order
                  if cam.name in dets.extrinsics.get(k, {})]
        obj = [board.object_points[d.ids].astype(np.float32) for d in views]
        img = [d.corners_px.astype(np.float32) for d in views]
        rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, cam.size, None, None,
                                                 flags=cv2.CALIB_FIX_K3, criteria=_criteria())
        assert rms < 0.3
        assert abs(K[0, 0] / cam.fx - 1) < 2e-3, cam.name
        assert abs(K[1, 1] / cam.fy - 1) < 2e-3, cam.name
        assert abs(K[0, 2] - cam.cx) < 2.0 and abs(K[1, 2] - cam.cy) < 2.0, cam.name
        # same corners, same model: per-camera RMS within 10 % of each other
        assert abs(rms - ours.cameras[cam.name].rms_px) < 0.1 * rms


def test_pairs_agree_with_stereo_calibrate(fixture_detections, ours):
    import cv2

    dets, board = fixture_detections
    assert len(ours.pairs) == 4
    for p in ours.pairs:
        a, b = p.cameras
        frames = [k for k in dets.frame_order
                  if a in dets.extrinsics.get(k, {}) and b in dets.extrinsics.get(k, {})]
        assert len(frames) == p.shared_frames
        obj, pts_a, pts_b = [], [], []
        for k in frames:  # corners both saw (a refinement may have been dropped)
            da, db = dets.extrinsics[k][a], dets.extrinsics[k][b]
            common = np.intersect1d(da.ids, db.ids)
            obj.append(board.object_points[common].astype(np.float32))
            pts_a.append(da.subset(common).astype(np.float32))
            pts_b.append(db.subset(common).astype(np.float32))
        ca, cb = ours.rig.camera(a), ours.rig.camera(b)
        rms, *_, R, T, _, _ = cv2.stereoCalibrate(
            obj, pts_a, pts_b, ca.K.copy(), ca.dist.copy(), cb.K.copy(), cb.dist.copy(),
            ca.size, flags=cv2.CALIB_FIX_INTRINSIC, criteria=_criteria())
        R_ab, t_ab = compose(cb.R, cb.t, *invert(ca.R, ca.t))
        assert rotation_angle_deg(R, R_ab) < 0.05, (a, b)
        assert np.linalg.norm(T.ravel() - t_ab) / np.linalg.norm(t_ab) < 1e-3, (a, b)
        assert abs(rms - p.rms_px) < 0.2 * rms
