"""Model projections drawn over camera images, as in the dissertation's
Figures 3.11 and 3.17: occluding contours in white, a colour wash of the
part-label image, and the stick skeleton of the projected joints.

Every function is pure: it takes arrays and returns a new BGR ``uint8``
image (the input is never modified). Images may be grey ``(H, W)``, BGR
``(H, W, 3)`` or BGRA ``(H, W, 4)`` (alpha dropped), ``uint8``. Points are
pixels ``(x, y)``, origin at the centre of the top-left pixel, x right,
y down (``docs/conventions.md``); masks and label images are indexed
``[row, col]``.

Label images hold ``k + 1`` for part ``PART_NAMES[k]`` and 0 for the
background, as synthesized and acquisition label images do (FORMATS.md).
"""

from __future__ import annotations

import numpy as np

from hiatrack.body.pose import JOINT_INDEX, PART_NAMES
from hiatrack.body.pose import PART_COLORS_RGB as _PART_COLORS
from hiatrack.errors import HiatrackError

#: Display colour of each part, RGB, in :data:`PART_NAMES` order: the
#: subject's left side in reds and purples, the right in greens and cyans.
PART_COLORS_RGB = np.array(_PART_COLORS, dtype=np.uint8)
PART_COLORS_RGB.setflags(write=False)

#: Colour of each label value, BGR: row ``k + 1`` is part ``PART_NAMES[k]``,
#: row 0 (background) is black and never drawn.
LABEL_PALETTE_BGR = np.vstack([np.zeros((1, 3), np.uint8), PART_COLORS_RGB[:, ::-1]])
LABEL_PALETTE_BGR.setflags(write=False)

#: Stick-figure segments between joints of :data:`~hiatrack.body.pose.JOINT_NAMES`,
#: with the part whose colour each is drawn in.
SKELETON_EDGES: tuple[tuple[str, str, str], ...] = (
    ("root", "neck", "torso"), ("neck", "head", "head"),
    ("neck", "l_shoulder", "torso"), ("l_shoulder", "l_elbow", "l_upper_arm"),
    ("l_elbow", "l_wrist", "l_lower_arm"),
    ("neck", "r_shoulder", "torso"), ("r_shoulder", "r_elbow", "r_upper_arm"),
    ("r_elbow", "r_wrist", "r_lower_arm"),
    ("root", "l_hip", "torso"), ("l_hip", "l_knee", "l_upper_leg"),
    ("l_knee", "l_ankle", "l_lower_leg"),
    ("root", "r_hip", "torso"), ("r_hip", "r_knee", "r_upper_leg"),
    ("r_knee", "r_ankle", "r_lower_leg"),
)

_SHIFT = 4  # sub-pixel bits for cv2 drawing


def to_bgr(image: np.ndarray) -> np.ndarray:
    """A BGR copy of a grey, BGR or BGRA ``uint8`` image.

    Parameters
    ----------
    image : (H, W) or (H, W, 1|3|4) uint8

    Returns
    -------
    bgr : (H, W, 3) uint8
        A new array.
    """
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise HiatrackError(f"overlay: images must be uint8, got {image.dtype}")
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim == 3 and image.shape[2] == 1:
        return np.repeat(image, 3, axis=2)
    if image.ndim == 3 and image.shape[2] in (3, 4):
        return np.ascontiguousarray(image[:, :, :3]).copy()
    raise HiatrackError(f"overlay: image must be (H, W), (H, W, 3) or (H, W, 4), "
                        f"got shape {image.shape}")


def contour_mask(contours, shape: tuple[int, int], *, thickness: int = 1) -> np.ndarray:
    """Contour pixels as a boolean mask, thickened.

    Parameters
    ----------
    contours : (N, 2) int array of pixels (x, y), or (H, W) bool mask
        Pixels outside the image are dropped.
    shape : (H, W)
    thickness : int
        1 keeps exactly the given pixels; ``t > 1`` dilates them with a
        ``t × t`` disc.

    Returns
    -------
    mask : (H, W) bool
    """
    import cv2

    h, w = int(shape[0]), int(shape[1])
    if int(thickness) < 1:
        raise HiatrackError(f"overlay: contour thickness must be >= 1, got {thickness}")
    arr = np.asarray(contours)
    if arr.dtype == bool:
        if arr.shape != (h, w):
            raise HiatrackError(f"overlay: contour mask has shape {arr.shape}, "
                                f"the image {(h, w)}")
        mask = arr.astype(np.uint8)
    else:
        arr = arr.reshape(-1, 2) if arr.size == 0 else arr
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise HiatrackError(f"overlay: contour pixels must be an (N, 2) array of (x, y) "
                                f"or an (H, W) bool mask, got shape {arr.shape}")
        if arr.size and not np.issubdtype(arr.dtype, np.integer):
            raise HiatrackError(f"overlay: contour pixels must be integers, got {arr.dtype}")
        arr = arr.astype(np.int64, copy=False)
        keep = (arr[:, 0] >= 0) & (arr[:, 0] < w) & (arr[:, 1] >= 0) & (arr[:, 1] < h)
        arr = arr[keep]
        mask = np.zeros((h, w), np.uint8)
        mask[arr[:, 1], arr[:, 0]] = 1
    t = int(thickness)
    if t > 1:
        mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (t, t)))
    return mask.astype(bool)


def draw_contours(image: np.ndarray, contours, *, color=(255, 255, 255),
                  thickness: int = 1) -> np.ndarray:
    """Paint contour pixels (white by default), as the model contours of
    Figures 3.11 and 3.17.

    Parameters
    ----------
    image : (H, W) or (H, W, 3|4) uint8
    contours : (N, 2) int pixels (x, y), or (H, W) bool mask
        E.g. the output of :func:`label_contours` or the synthesis module's
        occluding contours.
    color : (3,) int, BGR
    thickness : int
        See :func:`contour_mask`.

    Returns
    -------
    out : (H, W, 3) uint8, BGR
    """
    out = to_bgr(image)
    mask = contour_mask(contours, out.shape[:2], thickness=thickness)
    out[mask] = np.asarray(color, dtype=np.uint8)
    return out


def label_contours(labels: np.ndarray, *, between_parts: bool = True) -> np.ndarray:
    """Boundary pixels of a label image, for display.

    A foreground pixel is on the contour when one of its 4 neighbours holds
    a different label: the silhouette outline, and (``between_parts``) also
    every boundary between two touching parts, drawn on both sides, as the
    dissertation's figures show the model's contours for visual purposes
    (the tracker itself matches only occluding contours, §3.5). Pixels on
    the image border are not counted as touching the outside.

    Parameters
    ----------
    labels : (H, W) int
        0 background, ``k + 1`` part ``k`` (any non-negative values < 65536).
    between_parts : bool
        False: only the silhouette outline (foreground next to background).

    Returns
    -------
    mask : (H, W) bool
    """
    import cv2

    labels = np.asarray(labels)
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise HiatrackError(f"overlay: a label image must be (H, W) integers, "
                            f"got {labels.dtype} {labels.shape}")
    if labels.size and (labels.min() < 0 or labels.max() > 65535):
        raise HiatrackError("overlay: label values must lie in 0..65535")
    lab = labels.astype(np.uint16)
    if not between_parts:
        lab = (lab > 0).astype(np.uint16)
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    # max / min over the 4-neighbourhood (the border replicates nothing: cv2's
    # default border value leaves max/min unchanged there)
    hi = cv2.dilate(lab, cross)
    lo = cv2.erode(lab, cross)
    return (lab > 0) & ((hi != lab) | (lo != lab))


def draw_labels(image: np.ndarray, labels: np.ndarray, *, alpha: float = 0.5,
                palette: np.ndarray = LABEL_PALETTE_BGR) -> np.ndarray:
    """Wash each labelled pixel with its part's colour.

    ``out = (1 - alpha) * image + alpha * palette[label]`` where label > 0;
    background pixels are unchanged.

    Parameters
    ----------
    image : (H, W) or (H, W, 3|4) uint8
    labels : (H, W) int
        0 background, ``k + 1`` part ``k``; values beyond the palette raise.
    alpha : float in [0, 1]
    palette : (L, 3) uint8, BGR
        Colour of each label value (row 0 unused).

    Returns
    -------
    out : (H, W, 3) uint8, BGR
    """
    out = to_bgr(image)
    labels = np.asarray(labels)
    if labels.shape != out.shape[:2] or not np.issubdtype(labels.dtype, np.integer):
        raise HiatrackError(f"overlay: label image {labels.dtype} {labels.shape} does not "
                            f"match the image {out.shape[:2]}")
    if not 0.0 <= float(alpha) <= 1.0:
        raise HiatrackError(f"overlay: alpha must lie in [0, 1], got {alpha}")
    palette = np.asarray(palette, dtype=np.uint8)
    fg = labels > 0
    if not fg.any():
        return out
    values = labels[fg]
    if values.max() >= len(palette) or values.min() < 0:
        raise HiatrackError(f"overlay: label value {int(values.max())} has no palette colour "
                            f"(palette has {len(palette)} entries)")
    blend = (1.0 - alpha) * out[fg] + alpha * palette[values].astype(np.float64)
    out[fg] = np.clip(np.rint(blend), 0, 255).astype(np.uint8)
    return out


def draw_skeleton(image: np.ndarray, joints_px: np.ndarray, *, color=None,
                  thickness: int = 2, joint_radius: int = 3,
                  joint_color=(255, 255, 255)) -> np.ndarray:
    """The stick figure of projected joints.

    Parameters
    ----------
    image : (H, W) or (H, W, 3|4) uint8
    joints_px : (15, 2) float, pixels (x, y)
        Joints in :data:`~hiatrack.body.pose.JOINT_NAMES` order, e.g.
        ``camera.project(model.joints(pose))``. Non-finite joints (not
        visible, behind the camera) and the segments touching them are
        skipped.
    color : (3,) int BGR, optional
        One colour for every segment; default: each segment in the colour of
        its part (:data:`SKELETON_EDGES`, :data:`LABEL_PALETTE_BGR`).
    thickness : int
        Segment width, pixels (anti-aliased).
    joint_radius : int
        Radius of the joint dots, pixels; 0 draws none.
    joint_color : (3,) int, BGR

    Returns
    -------
    out : (H, W, 3) uint8, BGR
    """
    import cv2

    out = to_bgr(image)
    joints = np.asarray(joints_px, dtype=np.float64)
    if joints.shape != (len(JOINT_INDEX), 2):
        raise HiatrackError(f"overlay: joints must have shape ({len(JOINT_INDEX)}, 2) "
                            f"(JOINT_NAMES order), got {joints.shape}")
    ok = np.all(np.isfinite(joints), axis=1)
    # keep cv2's fixed-point coordinates inside int32
    ok &= np.all(np.abs(np.where(ok[:, None], joints, 0.0)) < 1e6, axis=1)
    fixed = np.zeros(joints.shape, np.int64)
    fixed[ok] = np.rint(joints[ok] * (1 << _SHIFT)).astype(np.int64)
    for a, b, part in SKELETON_EDGES:
        i, j = JOINT_INDEX[a], JOINT_INDEX[b]
        if not (ok[i] and ok[j]):
            continue
        c = color if color is not None else LABEL_PALETTE_BGR[PART_NAMES.index(part) + 1]
        cv2.line(out, tuple(int(v) for v in fixed[i]), tuple(int(v) for v in fixed[j]),
                 tuple(int(v) for v in c), int(thickness), cv2.LINE_AA, _SHIFT)
    if joint_radius > 0:
        for k in np.flatnonzero(ok):
            cv2.circle(out, tuple(int(v) for v in fixed[k]), int(joint_radius) << _SHIFT,
                       tuple(int(v) for v in joint_color), -1, cv2.LINE_AA, _SHIFT)
    return out


def overlay_model(image: np.ndarray, *, labels: np.ndarray | None = None, contours=None,
                  joints_px: np.ndarray | None = None, alpha: float = 0.4,
                  contour_thickness: int = 1, contour_color=(255, 255, 255)) -> np.ndarray:
    """The model over an image: label colours, then contours, then the
    skeleton (each optional), in the manner of Figures 3.11 and 3.17.

    Parameters
    ----------
    image : (H, W) or (H, W, 3|4) uint8
    labels : (H, W) int, optional
        Part-label image (:func:`draw_labels`, ``alpha``).
    contours : (N, 2) int pixels (x, y) or (H, W) bool, optional
        Drawn in ``contour_color`` (:func:`draw_contours`). Pass
        ``label_contours(labels)`` to outline every part of a label image.
    joints_px : (15, 2) float, optional
        Projected joints (:func:`draw_skeleton`).

    Returns
    -------
    out : (H, W, 3) uint8, BGR
    """
    out = to_bgr(image)
    if labels is not None:
        out = draw_labels(out, labels, alpha=alpha)
    if contours is not None:
        out = draw_contours(out, contours, color=contour_color, thickness=contour_thickness)
    if joints_px is not None:
        out = draw_skeleton(out, joints_px)
    return out


def put_text(image: np.ndarray, text: str, org, *, scale: float = 0.45,
             color=(255, 255, 255), outline=(0, 0, 0), thickness: int = 1) -> np.ndarray:
    """Text with a one-pixel outline, legible over any background.

    Parameters
    ----------
    image : (H, W) or (H, W, 3|4) uint8
    text : str
        ASCII (cv2's Hershey font); several lines split at ``\\n``.
    org : (x, y) int
        Bottom-left corner of the first line, pixels.
    scale : float
        ``cv2.FONT_HERSHEY_SIMPLEX`` scale (0.45 is about 10 px tall).
    color, outline : (3,) int, BGR; ``outline=None`` draws none.

    Returns
    -------
    out : (H, W, 3) uint8, BGR
    """
    import cv2

    out = to_bgr(image)
    font = cv2.FONT_HERSHEY_SIMPLEX
    x, y = int(org[0]), int(org[1])
    for line in str(text).split("\n"):
        (_, th), base = cv2.getTextSize(line, font, scale, thickness)
        if outline is not None:
            cv2.putText(out, line, (x, y), font, scale, tuple(int(v) for v in outline),
                        thickness + 2, cv2.LINE_AA)
        cv2.putText(out, line, (x, y), font, scale, tuple(int(v) for v in color), thickness,
                    cv2.LINE_AA)
        y += th + base + 2
    return out


__all__ = [
    "LABEL_PALETTE_BGR", "PART_COLORS_RGB", "SKELETON_EDGES", "contour_mask",
    "draw_contours", "draw_labels", "draw_skeleton", "label_contours", "overlay_model",
    "put_text", "to_bgr",
]
