"""Occluding-contour data and the coarse-to-fine shape search (§3.3).

"The contours of the body parts are back projected for each view onto the
plane through the 3-D major axis parallel to the image plane. This gives
3-D occluding contour data. A coarse-to-fine search procedure is used over a
reasonable range of parameter space S_k to determine the best-fitting
quadric. Fitting uses chamfer matching ... as a similarity measure between
the fitted and back-projected contours." (§3.3)

**Planes.** For a part placed at centre ``c`` and a camera, the plane is the
one through ``c`` parallel to the image plane (at camera depth ``d`` of
``c``; a 3-D axis is parallel to the image plane only in an ideal stance,
so the plane is fixed by the axis's midpoint). A pixel back-projects to the
point of its ray on that plane; with plane coordinates ``(d x_n, d y_n)``
(``x_n, y_n`` its undistorted normalized coordinates) distances are
millimetres on the plane. The fitted part's *projected contour* is the
central projection of its surface onto the same plane from the camera
centre: ``(d X/Z, d Y/Z)`` of its camera-frame points; every part is a
convex super-quadric, so that is the convex hull of its projected surface
points.

**Score** (a symmetric robust chamfer distance, eq. 3.8–3.10 in spirit,
in mm): the mean over the reliable data points of their distance to the
fitted contour, plus the mean over the fitted contour's samples of their
distance to the nearest data point, each distance truncated at ``tau``.
Contour samples that fall on (or within a pixel of) another part's label,
or off the image, are not scored: the data there is an occlusion boundary
and was rejected (:func:`hiatrack.acquisition.measure.reliable_contour`).
The score of a shape is the mean over the views and over the part
instances that share it (left and right limbs: fitted jointly).

**Search.** A grid over the two cross-section semi-axes (the widths seen
in the two views) at 5 × 5 relative values, then a pattern search over all
free parameters with steps halved at each of 5 levels (coordinate moves of
``± step``, accepted when they lower the score), clipped to bounds.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.body.superquadric import SuperQuadric


@dataclasses.dataclass(frozen=True, eq=False)
class PlaneData:
    """One part instance's contour data in one view.

    Attributes
    ----------
    camera : Camera
    depth : float, mm
        Camera depth of the plane.
    points : (N, 2) float64, mm
        Reliable contour points back-projected onto the plane.
    excluded : (H, W) bool
        Pixels where fitted-contour samples are not scored.
    """

    camera: object
    depth: float
    points: np.ndarray
    excluded: np.ndarray
    tree: object


def plane_data(camera, labels, label: int, contour_px, center_world,
               behind=()) -> PlaneData | None:
    """Back-project a part's reliable contour onto its plane; None without
    contour points. Fitted-contour samples on or next to another part's
    pixels are not scored, unless that part is in ``behind`` (labels of
    parts known to lie behind this one)."""
    from scipy.spatial import cKDTree

    if len(contour_px) < 3:
        return None
    depth = float(camera.world_to_camera(np.asarray(center_world)[None])[0, 2])
    xy = camera.pixels_to_normalized(np.asarray(contour_px, dtype=np.float64))
    points = depth * xy
    lab = np.asarray(labels)
    other = (lab != label) & (lab != 0) & ~np.isin(lab, np.asarray(behind, dtype=lab.dtype))
    h, w = lab.shape
    pad = np.pad(other, 1)
    excluded = np.zeros_like(other)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            excluded |= pad[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]
    excluded[0, :] = excluded[-1, :] = excluded[:, 0] = excluded[:, -1] = True
    return PlaneData(camera, depth, points, excluded, cKDTree(points))


def projected_outline(shape: SuperQuadric, R, c, data: PlaneData, *, n_u: int = 17,
                      n_v: int = 24) -> np.ndarray:
    """The fitted part's contour on a view's plane: (M, 2) convex-hull
    vertices in mm (counter-clockwise), of the part placed by rotation ``R``
    (part -> world) and centre ``c``."""
    import cv2

    pts = shape.grid(n_u, n_v) @ np.asarray(R).T + c
    pc = data.camera.world_to_camera(pts)
    z = np.maximum(pc[:, 2], 1.0)
    uv = data.depth * pc[:, :2] / z[:, None]
    hull = cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    return hull


def _segment_distances(points, poly):
    """Distances (N,) of points to a closed polygon's boundary."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    len2 = np.maximum((ab ** 2).sum(axis=1), 1e-12)
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab[None]).sum(axis=2) / len2[None], 0.0, 1.0)
    diff = ap - t[..., None] * ab[None]
    return np.sqrt((diff ** 2).sum(axis=2).min(axis=1))


def _samples(poly, spacing):
    """Points along a closed polygon every ``spacing`` (mm)."""
    b = np.roll(poly, -1, axis=0)
    seg = np.linalg.norm(b - poly, axis=1)
    out = []
    for p, q, L in zip(poly, b, seg):
        n = max(int(np.ceil(L / spacing)), 1)
        t = np.arange(n) / n
        out.append(p + t[:, None] * (q - p))
    return np.concatenate(out)


def contour_score(shape: SuperQuadric, placements, datas, *, tau: float = 15.0) -> float:
    """Symmetric truncated chamfer distance (mm) of a shape against the
    data, averaged over ``(R, c, PlaneData)`` triples (module docstring)."""
    total, n = 0.0, 0
    for (R, c), data in zip(placements, datas):
        if data is None:
            continue
        poly = projected_outline(shape, R, c, data)
        d_data = np.minimum(_segment_distances(data.points, poly), tau).mean()
        px_per_mm = data.camera.fx / data.depth
        samples = _samples(poly, 0.7 / px_per_mm)
        pix = data.camera.normalized_to_pixels(samples / data.depth)
        cols = np.rint(pix[:, 0]).astype(np.int64)
        rows = np.rint(pix[:, 1]).astype(np.int64)
        h, w = data.excluded.shape
        inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
        keep = np.zeros(len(samples), bool)
        keep[inside] = ~data.excluded[rows[inside], cols[inside]]
        if keep.any():
            d_model = np.minimum(data.tree.query(samples[keep])[0], tau).mean()
            total += 0.5 * (d_data + d_model)
        else:
            total += d_data
        n += 1
    return total / max(n, 1)


@dataclasses.dataclass(frozen=True)
class Param:
    """One searched parameter: name, start value, bounds, first step, and
    whether the step is relative to the start value."""

    name: str
    start: float
    low: float
    high: float
    step: float


@dataclasses.dataclass(frozen=True, eq=False)
class SearchResult:
    """Best parameter values (dict), their score (mm) and the number of
    evaluations."""

    values: dict
    score: float
    evaluations: int


def coarse_to_fine(objective, params, *, grid=(), grid_factors=(0.7, 0.85, 1.0, 1.15, 1.3),
                   levels: int = 5, max_sweeps: int = 4) -> SearchResult:
    """Minimize ``objective(values_dict)`` over ``params`` (list of Param).

    First every combination of ``grid_factors`` times the start values of
    the parameters named in ``grid`` (the others at their start); then a
    pattern search from the best: at each of ``levels`` levels, sweeps of
    ``± step`` moves per parameter (kept when they lower the objective)
    until a sweep improves nothing, then the steps are halved.
    """
    import itertools

    values = {p.name: float(np.clip(p.start, p.low, p.high)) for p in params}
    bounds = {p.name: (p.low, p.high) for p in params}
    n_eval = 0

    def f(v):
        nonlocal n_eval
        n_eval += 1
        return float(objective(v))

    best = f(values)
    if grid:
        starts = {p.name: p.start for p in params}
        for combo in itertools.product(grid_factors, repeat=len(grid)):
            v = dict(values)
            for name, k in zip(grid, combo):
                v[name] = float(np.clip(starts[name] * k, *bounds[name]))
            s = f(v)
            if s < best:
                best, values = s, v
    steps = {p.name: p.step for p in params}
    for _ in range(levels):
        for _ in range(max_sweeps):
            improved = False
            for p in params:
                for sign in (1.0, -1.0):
                    v = dict(values)
                    v[p.name] = float(np.clip(values[p.name] + sign * steps[p.name],
                                              *bounds[p.name]))
                    if v[p.name] == values[p.name]:
                        continue
                    s = f(v)
                    if s < best - 1e-9:
                        best, values, improved = s, v, True
                        break
            if not improved:
                break
        steps = {k: 0.5 * s for k, s in steps.items()}
    return SearchResult(values, best, n_eval)
