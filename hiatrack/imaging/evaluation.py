"""Measures of the image analysis against ground truth (synthetic
recordings): foreground IoU, contour recall, edge-assignment accuracy."""

from __future__ import annotations

import numpy as np

from hiatrack.body.pose import N_PARTS, UNIT_INDEX_OF_PART, UNIT_NAMES


def mask_iou(a, b) -> float:
    """Intersection over union of two (H, W) bool masks (1 when both are
    empty)."""
    a = np.asarray(a, bool)
    b = np.asarray(b, bool)
    union = np.count_nonzero(a | b)
    return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def contour_recall(truth_points, edge_points, shape, *, tolerance_px: float = 2.0) -> float:
    """Share of true contour pixels within ``tolerance_px`` of an edge pixel.

    Parameters
    ----------
    truth_points, edge_points : (N, 2) int, pixels (x, y)
    shape : (int, int)
        ``(H, W)``.

    Returns
    -------
    float in [0, 1] (1 without true contour pixels)
    """
    from hiatrack.imaging.distance import distance_map

    truth_points = np.asarray(truth_points).reshape(-1, 2)
    if len(truth_points) == 0:
        return 1.0
    dmap = distance_map(np.asarray(edge_points).reshape(-1, 2), shape)
    return float(np.mean(dmap[truth_points[:, 1], truth_points[:, 0]] <= tolerance_px))


def neighbourhood_units(labels, points_px, *, radius: int = 1) -> np.ndarray:
    """The body units present around each pixel in a synthesized label image.

    Parameters
    ----------
    labels : (H, W) uint8
        ``person * 11 + part + 1`` (SynthView labels), 0 background.
    points_px : (N, 2) int, pixels (x, y)
    radius : int, keyword-only
        Half-size of the square neighbourhood looked at.

    Returns
    -------
    (N, K * 5) bool
        ``[i, person * 5 + unit]``: a pixel of that unit lies within the
        ``(2 radius + 1)²`` square around point ``i``.
    """
    labels = np.asarray(labels)
    pts = np.asarray(points_px).reshape(-1, 2)
    h, w = labels.shape
    n_people = max(1, (int(labels.max()) - 1) // N_PARTS + 1) if labels.any() else 1
    n_units = len(UNIT_NAMES)
    # label value -> flat unit index (or -1 for the background)
    lut = np.full(256, -1, np.int64)
    values = np.arange(1, n_people * N_PARTS + 1)
    lut[values] = ((values - 1) // N_PARTS) * n_units + UNIT_INDEX_OF_PART[(values - 1) % N_PARTS]
    present = np.zeros((len(pts), n_people * n_units), bool)
    rows = np.arange(len(pts))
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            x = np.clip(pts[:, 0] + dx, 0, w - 1)
            y = np.clip(pts[:, 1] + dy, 0, h - 1)
            unit = lut[labels[y, x]]
            ok = unit >= 0
            present[rows[ok], unit[ok]] = True
    return present


def assignment_accuracy(points_px, membership, labels, *, radius: int = 1):
    """Share of assigned edge pixels given (at least) a right unit.

    A pixel's right units are those of the true label image within
    ``radius`` (:func:`neighbourhood_units`): an edge pixel on the border
    between an arm and the torso behind it may be right for either. Pixels
    with no person label nearby (clutter) and pixels assigned to no unit
    are not counted.

    Parameters
    ----------
    points_px : (N, 2) int, pixels (x, y)
    membership : (N, U) bool
        The assignment (:func:`~hiatrack.imaging.assign.assign_edges`).
    labels : (H, W) uint8
        True labels (``person * 11 + part + 1``).

    Returns
    -------
    accuracy : float (NaN when nothing is counted)
    counted : int
    """
    truth = neighbourhood_units(labels, points_px, radius=radius)
    membership = np.asarray(membership, bool)
    u = min(truth.shape[1], membership.shape[1])
    counted = truth.any(axis=1) & membership.any(axis=1)
    right = np.any(truth[:, :u] & membership[:, :u], axis=1)
    n = int(np.count_nonzero(counted))
    return (float(np.mean(right[counted])) if n else float("nan")), n
