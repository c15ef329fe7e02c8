"""Per-camera starting values: intrinsics from board views
(``cv2.calibrateCamera``, Zhang's method) and board poses (``cv2.solvePnP``).

These are only starting values; the joint bundle adjustment
(:mod:`.bundle`) refines them with every view of every camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.calibration.board import Board
from hiatrack.calibration.detect import BoardDetection
from hiatrack.camera import Camera
from hiatrack.errors import HiatrackError


@dataclass(frozen=True, eq=False)
class IntrinsicsEstimate:
    """Starting intrinsics of one camera.

    Attributes
    ----------
    camera : Camera
        Intrinsics and distortion; pose is the identity.
    rms_px : float
        RMS reprojection error of ``cv2.calibrateCamera``.
    views : int
        Board views used.
    constrained : bool
        True when too few views forced a fixed principal point and aspect
        ratio and no distortion.
    """

    camera: Camera
    rms_px: float
    views: int
    constrained: bool


def estimate_intrinsics(
    name: str,
    detections: list[BoardDetection],
    board: Board,
    image_size: tuple[int, int],
    *,
    model: str = "full",
) -> IntrinsicsEstimate:
    """Calibrate one camera from its board views with ``cv2.calibrateCamera``.

    Parameters
    ----------
    name : str
    detections : list of BoardDetection
        At least one view.
    board : Board
    image_size : (width, height)
    model : {"full", "fix_k3", "pinhole"}
        As :data:`hiatrack.calibration.bundle.INTRINSICS_MODES`.

    Returns
    -------
    IntrinsicsEstimate
        With fewer than three views the principal point is held at the image
        centre, the pixels square and the lens distortion-free (Zhang's
        method needs three views of a plane for the full model).
    """
    import cv2

    obj = [board.object_points[d.ids].astype(np.float32) for d in detections]
    img = [d.corners_px.astype(np.float32).reshape(-1, 1, 2) for d in detections]
    w, h = image_size
    f0 = 1.2 * max(w, h)
    K0 = np.array([[f0, 0, (w - 1) / 2], [0, f0, (h - 1) / 2], [0, 0, 1.0]])
    constrained = len(detections) < 3
    no_dist = (cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2
               | cv2.CALIB_FIX_K3)
    if constrained:
        flags = (cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_FIX_PRINCIPAL_POINT
                 | cv2.CALIB_FIX_ASPECT_RATIO | no_dist)
    elif model == "pinhole":
        flags = cv2.CALIB_FIX_ASPECT_RATIO | no_dist | cv2.CALIB_USE_INTRINSIC_GUESS
    elif model == "fix_k3":
        flags = cv2.CALIB_FIX_K3
    else:
        flags = 0
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    try:
        rms, K, dist, _, _ = cv2.calibrateCamera(obj, img, (w, h), K0.copy(), np.zeros(5),
                                                 flags=flags, criteria=criteria)
    except cv2.error as exc:
        msg = str(exc).strip().splitlines()[-1]
        raise HiatrackError(f"camera {name}: cv2.calibrateCamera failed on its "
                            f"{len(detections)} board views ({msg})") from None
    if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0):
        raise HiatrackError(f"camera {name}: its {len(detections)} board views give no usable "
                            "intrinsics (degenerate views?)")
    dist = np.asarray(dist, dtype=np.float64).ravel()[:5]
    if model == "pinhole":
        dist = np.zeros(5)
    K = np.asarray(K, dtype=np.float64)
    cam = Camera(name=name, K=K, dist=dist, R=np.eye(3), t=np.zeros(3), size=(w, h))
    return IntrinsicsEstimate(cam, float(rms), len(detections), constrained)


def estimate_board_pose(detection: BoardDetection, camera: Camera, board: Board):
    """Board pose in one camera from one view (``cv2.solvePnP``, IPPE for
    planar targets, then Levenberg–Marquardt refinement).

    Returns
    -------
    (R_board_to_cam, t_board_to_cam, rms_px) or None
        ``(3, 3)``, ``(3,)`` mm and the view's RMS reprojection error; None
        when no pose fits (a degenerate view), which callers drop.
    """
    import cv2

    obj = board.object_points[detection.ids]
    img = detection.corners_px
    try:
        ok, rvec, tvec = cv2.solvePnP(obj, img, camera.K, camera.dist, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            ok, rvec, tvec = cv2.solvePnP(obj, img, camera.K, camera.dist)
        if not ok:
            return None
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, camera.K, camera.dist, rvec, tvec)
    except cv2.error:
        return None
    if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec)) and tvec.ravel()[2] > 0):
        return None
    proj, _ = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    R, _ = cv2.Rodrigues(rvec)
    return R, tvec.ravel().astype(np.float64), rms
