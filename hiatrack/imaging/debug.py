"""Pictures of the image analysis, as in the dissertation's Figures 3.12–3.16.

For one camera's frame: the original (Fig. 3.12), the linked edges (3.13),
the foreground edges (3.14), the robust axis fit over the foreground (3.15,
with the successive approximations in lighter colours as in Figure 3.7), the
kept edges coloured by body unit (3.16a) and each unit's edges with its
predicted contour (3.16b–f). Pure: arrays in, BGR ``uint8`` images out; the
writer is :func:`hiatrack.actions.image_analysis.write_debug_pictures`.
"""

from __future__ import annotations

import numpy as np

from hiatrack.body.pose import PART_COLORS_RGB, PART_NAMES, UNIT_NAMES

#: Display colour of each body unit, BGR: the colour of its main part
#: (torso, upper arms, upper legs).
UNIT_COLORS_BGR = np.array([PART_COLORS_RGB[PART_NAMES.index(p)][::-1] for p in
                            ("torso", "l_upper_arm", "r_upper_arm", "l_upper_leg",
                             "r_upper_leg")], np.uint8)
UNIT_COLORS_BGR.setflags(write=False)
#: Edge pixels assigned to two units are drawn in this colour.
SHARED_BGR = (255, 255, 255)


def _paint(image, points, color):
    pts = np.asarray(points).reshape(-1, 2)
    image[pts[:, 1], pts[:, 0]] = np.asarray(color, np.uint8)
    return image


def edge_picture(segments, *, color=(255, 255, 255)) -> np.ndarray:
    """(H, W, 3) uint8: the segments' pixels on black (Figure 3.13)."""
    h, w = segments.shape
    return _paint(np.zeros((h, w, 3), np.uint8), segments.points, color)


def foreground_edge_picture(analysis) -> np.ndarray:
    """Foreground edges over the (dark grey) foreground region (Figure 3.14)."""
    out = np.zeros(analysis.foreground.mask.shape + (3,), np.uint8)
    out[analysis.foreground.mask] = 60
    return _paint(out, analysis.foreground_edges.points, (255, 255, 255))


def axis_picture(mask, fit) -> np.ndarray:
    """The foreground region and the successive axis estimates (Figure 3.7 /
    3.15): the first (plain PCA) darkest, later ones lighter; the removed
    sample points in red.

    Parameters
    ----------
    mask : (H, W) bool
    fit : AxisFit
    """
    import cv2

    h, w = mask.shape
    out = np.zeros((h, w, 3), np.uint8)
    out[mask] = 90
    pts = np.rint(fit.points).astype(int).reshape(-1, 2)
    if len(pts) and fit.inliers.size == len(pts):
        _paint(out, pts[~fit.inliers], (0, 0, 200))
    n = len(fit.iterates)
    length = float(np.hypot(h, w))
    for i, (center, direction) in enumerate(fit.iterates):
        shade = 255 if n == 1 else int(110 + 145 * i / (n - 1))
        a = np.asarray(center) - length * np.asarray(direction)
        b = np.asarray(center) + length * np.asarray(direction)
        cv2.line(out, tuple(int(v * 16) for v in a), tuple(int(v * 16) for v in b),
                 (0, shade, shade), 1, cv2.LINE_AA, shift=4)
    return out


def assignment_pictures(analysis, predicted=None) -> dict:
    """The kept edges by body unit (Figure 3.16).

    Returns
    -------
    dict of str to (H, W, 3) uint8
        ``"assignment"``: every kept edge pixel in its unit's colour
        (:data:`UNIT_COLORS_BGR`; white where it went to two units); and
        ``"unit_<name>"`` (person 0's units; ``"p<k>_unit_<name>"`` for
        further people): the unit's edge pixels in white over its predicted
        contour in the unit's colour.
    """
    h, w = analysis.kept.shape
    pts = analysis.kept.points
    member = analysis.membership
    n_units = len(UNIT_NAMES)
    overview = np.zeros((h, w, 3), np.uint8)
    if member.shape[1]:
        unit_of = np.argmax(member, axis=1) % n_units
        assigned = member.any(axis=1)
        overview[pts[assigned, 1], pts[assigned, 0]] = UNIT_COLORS_BGR[unit_of[assigned]]
        shared = member.sum(axis=1) > 1
        _paint(overview, pts[shared], SHARED_BGR)
        rest = ~assigned
    else:
        rest = np.ones(len(pts), bool)
    _paint(overview, pts[rest], (110, 110, 110))
    pictures = {"assignment": overview}
    for k in range(analysis.n_people):
        for u, name in enumerate(UNIT_NAMES):
            pic = np.zeros((h, w, 3), np.uint8)
            if predicted is not None:
                _paint(pic, predicted.contours[k][u], UNIT_COLORS_BGR[u])
            _paint(pic, analysis.unit_points(k, u), (255, 255, 255))
            pictures[("" if k == 0 else f"p{k}_") + f"unit_{name}"] = pic
    return pictures


def debug_pictures(image, analysis, *, predicted=None, axis_fit=None) -> dict:
    """Every picture of one camera's frame, by name.

    Parameters
    ----------
    image : (H, W, 3) uint8 BGR
    analysis : ViewAnalysis
    predicted : SynthView, optional
        The prediction the analysis used (its contours are drawn).
    axis_fit : AxisFit, optional
        A robust axis of the foreground (bootstrap): adds ``"axis"``.

    Returns
    -------
    dict of str to (H, W, 3) uint8 BGR, in the order ``original``,
    ``edges``, ``foreground_edges``, [``axis``], ``assignment``,
    ``unit_*``.
    """
    from hiatrack.render.overlay import to_bgr

    pictures = {"original": to_bgr(image), "edges": edge_picture(analysis.edges),
                "foreground_edges": foreground_edge_picture(analysis)}
    if axis_fit is not None:
        pictures["axis"] = axis_picture(analysis.foreground.mask, axis_fit)
    pictures.update(assignment_pictures(analysis, predicted))
    return pictures
