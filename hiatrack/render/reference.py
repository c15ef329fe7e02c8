"""A slow, exact ray caster of the body model: the ground truth of synthesis.

Dissertation §3.5 synthesizes the model's projection with "a standard
graphics renderer"; the fast path (:mod:`hiatrack.render.synthesis`)
approximates each part's silhouette by a convex hull. This module computes
what a perfect renderer would show, directly from the implicit surfaces of
the tapered super-quadrics (eq. 3.5–3.6), so that the fast path can be
tested against it. No OpenGL; lens distortion is exact because every sample
is back-projected with :meth:`hiatrack.camera.Camera.rays`.

Method, per camera sample (ray) and part:

1. **Cull** — the part's bounding box (``bounding_half_extent``) is
   transformed to the camera frame; when all 8 corners are in front of the
   camera, its pinhole projection (``x/z, y/z``, undistorted normalized
   coordinates) is convex and bounded by the corners' box, so only rays whose
   normalized coordinates fall in that box are traced. Otherwise (a corner
   behind or at the camera) every ray is traced.
2. **Slab** — the ray, in the part's own frame, is clipped to the box:
   ``[t0, t1]`` (mm along the unit ray; ``t0 >= 0``).
3. **March** — the inside-outside function ``F`` (< 1 inside) is sampled at
   ``n_march + 1`` evenly spaced points of ``[t0, t1]``; the first inside
   sample brackets the entry with the sample before it.
4. **Grazing rays** — a ray whose samples are all outside may still cut a
   chord shorter than the sample spacing. Around its smallest sample of
   ``F``, a golden-section search (``n_golden`` steps) finds the minimum of
   ``F`` along the ray; if it is inside, it brackets the entry.
5. **Bisect** the bracket until it is shorter than ``tolerance_mm``; the hit
   is the bracket's midpoint (within ``tolerance_mm / 2`` of the surface
   along the ray).

The nearest hit over all parts of all people wins.

Residual error: a part is missed by a ray only where the chord is shorter
than the march spacing (``(t1 - t0) / n_march``, about 10 mm / 64 for the
torso) *and* ``F`` has more than one local minimum along the ray within two
sample spacings of the smallest sample. Without taper the sub-level sets of
``F`` are scaled copies of the (convex) part, so ``F`` is unimodal along any
line and only chords below the golden-section resolution (``~1e-6`` of the
spacing) can be missed; the taper of eq. 3.6 bends the level sets slightly,
not enough to create a second minimum for the parts of the model. Where the
surface meets the ray at a tangent the depth is exact to ``tolerance_mm``
but, being a tangent, the hit/miss decision can flip for rays within about
``1e-6`` mm of the silhouette.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from hiatrack.body.pose import N_PARTS, N_POSE
from hiatrack.errors import HiatrackError

#: Rays handled together when generating and culling (rows of the temporaries).
_RAY_CHUNK = 1 << 16
#: Ray-samples evaluated together when marching (rays per chunk x samples).
_MARCH_CHUNK = 1 << 18
_INV_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@dataclasses.dataclass(frozen=True)
class RayHits:
    """What each camera sample sees (image indexing ``[row, col]``).

    Sample ``[r, c]`` is the ray through the pixel position
    ``x = (c + 0.5) / s - 0.5``, ``y = (r + 0.5) / s - 0.5`` (``s`` the
    supersampling factor; pixel origin at the centre of the top-left pixel),
    i.e. pixel ``(x, y) = (c // s, r // s)``, sub-sample ``(c % s, r % s)``.

    Attributes
    ----------
    person : (H*s, W*s) int16
        Index of the person hit (into the ``bodies`` passed), -1 background.
    part : (H*s, W*s) int16
        Index into :data:`~hiatrack.body.pose.PART_NAMES`, -1 background.
    depth : (H*s, W*s) float64, mm
        Camera-frame z of the hit, ``inf`` for background.
    normal_world : (H*s, W*s, 3) float64
        Unit outward surface normal at the hit, world frame; 0 background.
    point_part : (H*s, W*s, 3) float64, mm
        The hit point in the hit part's own frame; 0 background.
    supersample : int
        ``s``.
    """

    person: np.ndarray
    part: np.ndarray
    depth: np.ndarray
    normal_world: np.ndarray
    point_part: np.ndarray
    supersample: int

    @property
    def labels(self) -> np.ndarray:
        """(H*s, W*s) uint8 label image: part index + 1, 0 background
        (all people merged)."""
        return (self.part + 1).astype(np.uint8)


def sample_positions(size: tuple[int, int], supersample: int = 1) -> np.ndarray:
    """Pixel positions of the samples of :func:`raycast`.

    Parameters
    ----------
    size : (int, int)
        Image width W and height H, pixels.
    supersample : int
        ``s`` >= 1 sub-samples per pixel along each axis.

    Returns
    -------
    points_px : (H*s, W*s, 2) float64, pixels (x, y)
        ``[r, c] = ((c + 0.5) / s - 0.5, (r + 0.5) / s - 0.5)``.
    """
    w, h = size
    s = int(supersample)
    xs = (np.arange(w * s) + 0.5) / s - 0.5
    ys = (np.arange(h * s) + 0.5) / s - 0.5
    out = np.empty((h * s, w * s, 2))
    out[..., 0] = xs[None, :]
    out[..., 1] = ys[:, None]
    return out


def raycast(bodies: Sequence, camera, *, supersample: int = 1, tolerance_mm: float = 0.05,
            n_march: int = 64, n_golden: int = 40) -> RayHits:
    """Ray-cast the people ``bodies`` in ``camera`` (exact, slow).

    Parameters
    ----------
    bodies : sequence of (BodyModel, pose)
        One entry per person; ``pose`` (22,) float, mm and degrees.
    camera : hiatrack.camera.Camera
    supersample : int, keyword-only
        ``s`` >= 1: rays through the centres of ``s x s`` sub-pixels of every
        pixel (see :class:`RayHits`).
    tolerance_mm : float, keyword-only
        Bisection stops when the entry is bracketed this tightly (mm along
        the ray).
    n_march : int, keyword-only
        Intervals of the march along each ray's chord through a part's box.
    n_golden : int, keyword-only
        Golden-section steps for rays that graze a part between two march
        samples (each shrinks the bracket by 0.618).

    Returns
    -------
    RayHits
    """
    s = int(supersample)
    if s < 1:
        raise HiatrackError(f"raycast: supersample must be >= 1, got {supersample}")
    if not tolerance_mm > 0:
        raise HiatrackError(f"raycast: tolerance_mm must be > 0, got {tolerance_mm}")
    people = []
    for i, entry in enumerate(bodies):
        model, pose = entry
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (N_POSE,) or not np.all(np.isfinite(pose)):
            raise HiatrackError(f"raycast: pose of person {i} must be {N_POSE} finite numbers")
        kin = model.forward_kinematics(pose)
        people.append((model.part_shapes, kin.rotations, kin.centers))

    w, h = camera.size
    shape = (h * s, w * s)
    n = shape[0] * shape[1]
    points_px = sample_positions(camera.size, s).reshape(n, 2)
    xy = np.empty((n, 2))
    dirs = np.empty((n, 3))
    for a in range(0, n, _RAY_CHUNK):
        xy[a:a + _RAY_CHUNK] = camera.pixels_to_normalized(points_px[a:a + _RAY_CHUNK])
        dirs[a:a + _RAY_CHUNK] = camera.rays(points_px[a:a + _RAY_CHUNK])[1]
    del points_px
    origin = camera.center

    best_t = np.full(n, np.inf)
    person = np.full(n, -1, np.int16)
    part = np.full(n, -1, np.int16)
    point_part = np.zeros((n, 3))

    for i_person, (shapes, rotations, centers) in enumerate(people):
        for k in range(N_PARTS):
            shape_k, R, c = shapes[k], rotations[k], centers[k]
            half = shape_k.bounding_half_extent
            idx = _cull(xy, camera, R, c, half)
            if idx.size == 0:
                continue
            for a in range(0, idx.size, _RAY_CHUNK):
                sel = idx[a:a + _RAY_CHUNK]
                o_p = (origin - c) @ R          # R^T (o - c), the part frame
                d_p = dirs[sel] @ R
                t_hit = _trace_part(shape_k, half, o_p, d_p, tolerance_mm, n_march, n_golden)
                nearer = t_hit < best_t[sel]
                if not np.any(nearer):
                    continue
                win = sel[nearer]
                best_t[win] = t_hit[nearer]
                person[win] = i_person
                part[win] = k
                point_part[win] = o_p + t_hit[nearer, None] * d_p[nearer]

    hit = np.isfinite(best_t)
    depth = np.full(n, np.inf)
    normal_world = np.zeros((n, 3))
    hit_idx = np.flatnonzero(hit)
    for a in range(0, hit_idx.size, _RAY_CHUNK):
        sel = hit_idx[a:a + _RAY_CHUNK]
        p_world = origin + best_t[sel, None] * dirs[sel]
        depth[sel] = camera.world_to_camera(p_world)[:, 2]
        for i_person, (shapes, rotations, _) in enumerate(people):
            for k in range(N_PARTS):
                m = (person[sel] == i_person) & (part[sel] == k)
                if np.any(m):
                    n_part = shapes[k].normals(point_part[sel[m]])
                    normal_world[sel[m]] = n_part @ rotations[k].T
    return RayHits(person=person.reshape(shape), part=part.reshape(shape),
                   depth=depth.reshape(shape), normal_world=normal_world.reshape(shape + (3,)),
                   point_part=point_part.reshape(shape + (3,)), supersample=s)


def _cull(xy: np.ndarray, camera, R: np.ndarray, c: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Indices of the rays (normalized coordinates ``xy`` (N, 2)) that can
    meet the box ``half`` (3,) of a part at ``(R, c)``."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners_world = (signs * half) @ R.T + c
    corners_cam = camera.world_to_camera(corners_world)
    if np.any(corners_cam[:, 2] <= 1e-6):
        return np.arange(len(xy))
    uv = corners_cam[:, :2] / corners_cam[:, 2:3]
    lo, hi = uv.min(axis=0) - 1e-9, uv.max(axis=0) + 1e-9
    inside = ((xy[:, 0] >= lo[0]) & (xy[:, 0] <= hi[0])
              & (xy[:, 1] >= lo[1]) & (xy[:, 1] <= hi[1]))
    return np.flatnonzero(inside)


def _trace_part(shape, half, o_p, d_p, tolerance_mm, n_march, n_golden) -> np.ndarray:
    """Distance (mm) along each ray to its first hit of one part, ``inf``
    for a miss.

    Parameters
    ----------
    shape : SuperQuadric
    half : (3,) float64, box half extents, mm
    o_p : (3,) float64, ray origin in the part frame, mm
    d_p : (N, 3) float64, unit ray directions in the part frame
    """
    n = len(d_p)
    t_hit = np.full(n, np.inf)
    box = half * (1.0 + 1e-9) + 1e-6
    d_safe = np.where(np.abs(d_p) < 1e-300, 1e-300, d_p)
    with np.errstate(over="ignore"):
        ta = (-box - o_p) / d_safe
        tb = (box - o_p) / d_safe
    t0 = np.maximum(np.max(np.minimum(ta, tb), axis=1), 0.0)
    t1 = np.min(np.maximum(ta, tb), axis=1)
    cand = np.flatnonzero(t1 > t0)
    per_chunk = max(1, _MARCH_CHUNK // (n_march + 1))
    steps = np.arange(n_march + 1) / n_march
    for a in range(0, cand.size, per_chunk):
        sel = cand[a:a + per_chunk]
        d = d_p[sel]
        lo, span = t0[sel], t1[sel] - t0[sel]
        ts = lo[:, None] + span[:, None] * steps          # (m, n_march + 1)
        F = shape.inside_outside(o_p + ts[..., None] * d[:, None, :])
        inside = F < 1.0
        has = inside.any(axis=1)
        first = np.argmax(inside, axis=1)
        rows = np.arange(len(sel))
        t_in = np.where(has, ts[rows, first], np.inf)
        t_out = np.where(has, ts[rows, np.maximum(first - 1, 0)], np.inf)

        # Grazing rays: golden-section minimum of F around the smallest sample.
        miss = np.flatnonzero(~has)
        if miss.size:
            j = np.argmin(F[miss], axis=1)
            a_t = ts[miss, np.maximum(j - 1, 0)]
            b_t = ts[miss, np.minimum(j + 1, n_march)]
            dm = d[miss]

            def f_at(t, dm=dm):
                return shape.inside_outside(o_p + t[:, None] * dm)

            x1 = b_t - _INV_GOLDEN * (b_t - a_t)
            x2 = a_t + _INV_GOLDEN * (b_t - a_t)
            f1, f2 = f_at(x1), f_at(x2)
            best_f = np.minimum(f1, f2)
            best_x = np.where(f1 <= f2, x1, x2)
            for _ in range(n_golden):
                left = f1 <= f2                      # minimum in [a, x2]
                b_t = np.where(left, x2, b_t)
                a_t = np.where(left, a_t, x1)
                new_x = np.where(left, b_t - _INV_GOLDEN * (b_t - a_t),
                                 a_t + _INV_GOLDEN * (b_t - a_t))
                new_f = f_at(new_x)
                x1, x2, f1, f2 = (np.where(left, new_x, x2), np.where(left, x1, new_x),
                                  np.where(left, new_f, f2), np.where(left, f1, new_f))
                better = new_f < best_f
                best_f = np.where(better, new_f, best_f)
                best_x = np.where(better, new_x, best_x)
            found = best_f < 1.0
            t_in[miss[found]] = best_x[found]
            t_out[miss[found]] = ts[miss[found], np.maximum(j[found] - 1, 0)]

        hit = np.isfinite(t_in)
        if not np.any(hit):
            continue
        t_in, t_out, dh = t_in[hit], t_out[hit], d[hit]
        gap = float(np.max(t_in - t_out))
        n_bisect = max(0, math.ceil(math.log2(max(gap, tolerance_mm) / tolerance_mm)))
        for _ in range(n_bisect):
            mid = 0.5 * (t_in + t_out)
            inside_mid = shape.inside_outside(o_p + mid[:, None] * dh) < 1.0
            t_in = np.where(inside_mid, mid, t_in)
            t_out = np.where(inside_mid, t_out, mid)
        t_hit[sel[hit]] = 0.5 * (t_in + t_out)
    return t_hit
