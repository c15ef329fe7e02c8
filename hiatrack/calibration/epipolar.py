"""The epipolar check of §3.7 (Figure 3.9).

Board corners picked in the reference camera's view define rays; their
images in every other view (epipolar lines, curved by lens distortion) must
pass through the same corners seen there. The mean distance of the
corresponding detected corners to those lines, in pixels, measures the
calibration in the image plane; the mosaic shows it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.calibration.detect import BoardDetection
from hiatrack.camera import epipolar_lines, point_line_distance, ray_image
from hiatrack.rig import CameraRig

#: Line colours (BGR) of the picked points, in order.
COLORS = ((0, 0, 255), (0, 200, 0), (255, 64, 0), (0, 200, 255), (255, 0, 255), (255, 255, 0))


@dataclass(frozen=True)
class EpipolarFrame:
    """Epipolar distances in one frame.

    Attributes
    ----------
    frame : str
    distances_px : dict of str to ndarray
        Per other camera, the distance (px, measured in undistorted pixels)
        of every corner it shares with the reference view to that corner's
        epipolar line.
    picked_ids : tuple of int
        The corners drawn in the mosaic.
    """

    frame: str
    distances_px: dict
    picked_ids: tuple


def pick_corners(detection: BoardDetection, n: int = 5) -> np.ndarray:
    """Up to ``n`` well-spread corner ids of a detection: its four extreme
    corners (in image x+y and x−y) and the one nearest its centre."""
    px = detection.corners_px
    s, d = px.sum(axis=1), px[:, 0] - px[:, 1]
    center = np.argmin(np.linalg.norm(px - px.mean(axis=0), axis=1))
    idx = [np.argmin(s), np.argmax(d), np.argmax(s), np.argmin(d), center]
    out = []
    for i in idx:
        if detection.ids[i] not in out:
            out.append(int(detection.ids[i]))
    return np.array(out[:n], dtype=np.int64)


def epipolar_frame(rig: CameraRig, reference: str, frame: str,
                   detections: dict[str, BoardDetection]) -> EpipolarFrame:
    """Distances of one frame's corners to the reference view's epipolar lines.

    Parameters
    ----------
    rig : CameraRig
    reference : str
    frame : str
    detections : dict of str to BoardDetection
        The frame's detections; must include the reference camera.
    """
    ref_cam = rig.camera(reference)
    ref_det = detections[reference]
    out = {}
    for name, det in detections.items():
        if name == reference:
            continue
        common = np.intersect1d(ref_det.ids, det.ids)
        if len(common) == 0:
            continue
        cam = rig.camera(name)
        lines = epipolar_lines(ref_det.subset(common), ref_cam, cam)
        out[name] = point_line_distance(det.subset(common), lines, cam)
    return EpipolarFrame(frame, out, tuple(pick_corners(ref_det).tolist()))


def epipolar_mosaic(images: dict, rig: CameraRig, reference: str, result: EpipolarFrame,
                    detections: dict[str, BoardDetection]) -> np.ndarray:
    """The picture of Figure 3.9 for one frame.

    Parameters
    ----------
    images : dict of str to ndarray
        The cameras' images of the frame (grey or BGR); a camera missing
        here gets a black tile.
    rig, reference, result, detections
        As for :func:`epipolar_frame`.

    Returns
    -------
    mosaic : (H, W, 3) uint8
        One tile per camera in rig order, reference first: the picked corners
        in the reference view; their epipolar curves, and the same corners
        where detected, in the others.
    """
    import cv2

    names = [reference] + [n for n in rig.names if n != reference]
    tw = max(rig.camera(n).size[0] for n in names)
    th = max(rig.camera(n).size[1] for n in names)
    cols = int(np.ceil(np.sqrt(len(names))))
    rows = int(np.ceil(len(names) / cols))
    mosaic = np.zeros((rows * th, cols * tw, 3), np.uint8)
    ref_cam = rig.camera(reference)
    ref_det = detections[reference]
    picked = np.array(result.picked_ids, dtype=np.int64)
    picked_px = ref_det.subset(picked)
    scale = 16  # fixed-point sub-pixel drawing
    for k, name in enumerate(names):
        cam = rig.camera(name)
        if name in images:
            tile = _to_bgr(images[name])
        else:  # the camera has no readable image of this frame
            tile = np.zeros((cam.size[1], cam.size[0], 3), np.uint8)
        det = detections.get(name)
        for j, (cid, p) in enumerate(zip(picked, picked_px)):
            color = COLORS[j % len(COLORS)]
            if name == reference:
                cv2.circle(tile, _fx(p, scale), 6 * scale, color, 2, cv2.LINE_AA, 4)
                cv2.putText(tile, str(j + 1), (int(p[0]) + 8, int(p[1]) - 8),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.5, color, 1, cv2.LINE_AA)
                continue
            curve = ray_image(p, ref_cam, cam)
            w, h = cam.size
            keep = (np.abs(curve[:, 0]) < 4 * w) & (np.abs(curve[:, 1]) < 4 * h)
            if np.count_nonzero(keep) >= 2:
                pts = np.round(curve[keep] * scale).astype(np.int32).reshape(-1, 1, 2)
                cv2.polylines(tile, [pts], False, color, 1, cv2.LINE_AA, 4)
            if det is not None and cid in det.ids:
                q = det.subset(np.array([cid]))[0]
                cv2.drawMarker(tile, (int(round(q[0])), int(round(q[1]))), color,
                               cv2.MARKER_CROSS, 12, 1, cv2.LINE_AA)
        label = name + (" (reference)" if name == reference else "")
        if name in result.distances_px:
            label += f"  mean {np.mean(result.distances_px[name]):.2f} px"
        cv2.putText(tile, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3,
                    cv2.LINE_AA)
        cv2.putText(tile, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1,
                    cv2.LINE_AA)
        r, c = divmod(k, cols)
        mosaic[r * th:r * th + tile.shape[0], c * tw:c * tw + tile.shape[1]] = tile
    return mosaic


def _fx(p, scale):
    return int(round(p[0] * scale)), int(round(p[1] * scale))


def _to_bgr(img: np.ndarray) -> np.ndarray:
    import cv2

    img = np.asarray(img)
    if img.dtype == np.uint16:
        img = (img >> 8).astype(np.uint8)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return img.copy()
