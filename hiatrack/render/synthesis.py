"""Fast synthesis of model views: labels and per-unit occluding contours.

The synthesis component of §3.5 renders the model in every camera so that
the similarity measure of §3.4 (chamfer matching, eq. 3.8–3.10) can compare
the *occluding contours* of each body unit (torso_head, l_arm, r_arm, l_leg,
r_leg) with the scene's edges. Edges where two touching parts of the same
unit meet are left out of matching. This module computes exactly that, fast,
for many pose hypotheses at once; :mod:`hiatrack.render.reference` is the
slow, exact ray caster it is tested against.

Design (see ``docs/synthesis.md``):

* **Silhouettes.** Every part is a convex tapered super-quadric, so its
  silhouette is convex and is drawn as a polygon whose vertices lie on the
  part's projected outline.

  - *Parts of revolution* (``a1 == a2``, ``e2 == 1``, ``t1 == t2``: every
    limb and the neck of the default model): the contour generator is found
    analytically. On the ring of radius ``ρ(z)`` at height ``z`` a point is
    on the contour generator when its normal is perpendicular to the ray
    from the camera centre ``C`` (part frame), i.e.
    ``cos(φ - φ_C) = q(z) = (ρ - ρ'(z) (z - C_z)) / C_ρ``. For a convex
    profile the rings with ``|q| <= 1`` form one interval; it is sampled at
    Chebyshev positions of a fine ring table (dense where the outline turns:
    at the part's ends, and over the full circle when the part points at
    the camera), giving ``2 n`` ordered outline points without any hull.
  - *Other parts* (torso, head): the convex hull (``cv2.convexHull``) of the
    projected surface grid.

  Points are projected with the lens model of :class:`~hiatrack.camera.Camera`
  (same formula, vectorized over hypotheses).
* **Rasterization** is exact for the polygon with the pixel-centre rule (a
  pixel belongs to a part when its centre is inside), computed as integer
  row spans from the polygon's edges, vectorized over all polygons.
  (``cv2.fillConvexPoly`` draws the outline too and rounds vertex rows,
  covering about half a pixel more.)
* **Occlusion** by the painter's algorithm: parts are ordered by the camera
  depth of their centres (ties: lower global part index farther); a pixel
  shows the nearest part covering it.
* **Contours.** A pixel ``p`` showing unit ``U`` is an occluding-contour
  pixel of ``U`` when one of its 4 neighbours ``q`` shows another unit (or
  another person) that is *farther* than ``p``'s part, or the background.
  Neighbours outside the image never make contours. Boundaries between two
  parts of the same unit, and the outline of ``U`` where a nearer part of
  another unit covers it, are not contours of ``U``.

Depth order is approximate where parts interpenetrate (at the shoulders and
hips the limb's end lies inside the torso, the neck between head and torso)
and where parts of different units overlap with their centres in the other
order: the whole limb is drawn in front of or behind the whole torso. Within
a unit the order does not matter for that unit's contour. ``render_changed``
paints the unchanged parts once per base as painter's values (uint8) and
slots the moved parts between them per hypothesis; its contours equal
``render``'s pixel for pixel. Frames: world (mm) → camera (``x_cam = R X + t``) →
pixels (origin at the centre of the top-left pixel, x right, y down).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.body.pose import (
    N_PARTS,
    N_POSE,
    POSE_INDEX,
    UNIT_INDEX_OF_PART,
    UNIT_NAMES,
    UNIT_PARAMETERS,
)
from hiatrack.errors import HiatrackError

N_UNITS = len(UNIT_NAMES)
#: Parts of each unit, ``UNIT_PARTS[u]`` (indices into PART_NAMES).
UNIT_PARTS = tuple(tuple(int(k) for k in np.flatnonzero(UNIT_INDEX_OF_PART == u))
                   for u in range(N_UNITS))
_UNIT_POSE_INDEX = {u: np.array([POSE_INDEX[n] for n in UNIT_PARAMETERS[u]]) for u in UNIT_NAMES}
#: Closest distance (mm, camera frame z) at which a part is drawn.
NEAR_MM = 1.0


# --------------------------------------------------------------------------
# Results
@dataclasses.dataclass(frozen=True)
class SynthView:
    """One camera's synthesized view of K people.

    Attributes
    ----------
    camera : str
        Camera name.
    labels : (H, W) uint8
        ``person * 11 + part + 1`` of the visible part at each pixel (part
        indexes :data:`~hiatrack.body.pose.PART_NAMES`), 0 background. With
        one person this is the part label of FORMATS.md.
    contours : tuple of tuple of (N, 2) int32
        ``contours[person][unit]``: the unit's occluding-contour pixels
        ``(x, y)``, in row-major order (sorted by y, then x).
    part_boxes : (K, 11, 4) int32
        Inclusive pixel box ``(x0, y0, x1, y1)`` of each part's silhouette
        clipped to the image (before occlusion); ``-1`` where it misses the
        image.
    """

    camera: str
    labels: np.ndarray
    contours: tuple
    part_boxes: np.ndarray

    def contour_mask(self, person: int, unit: int) -> np.ndarray:
        """(H, W) bool image of ``contours[person][unit]``."""
        mask = np.zeros(self.labels.shape, bool)
        pts = self.contours[person][unit]
        mask[pts[:, 1], pts[:, 0]] = True
        return mask


@dataclasses.dataclass(frozen=True)
class ChangedView:
    """One camera's contours of the moved unit for a batch of hypotheses.

    Attributes
    ----------
    camera : str
    size : (int, int)
        Image width W and height H.
    points : (N, 2) int32
        Contour pixels ``(x, y)`` of all hypotheses, hypothesis by
        hypothesis, each in row-major order.
    offsets : (n_hypotheses + 1,) int64
        Hypothesis ``h`` owns ``points[offsets[h]:offsets[h + 1]]``.
    """

    camera: str
    size: tuple
    points: np.ndarray
    offsets: np.ndarray

    def contour(self, h: int) -> np.ndarray:
        """(N_h, 2) int32 contour pixels ``(x, y)`` of hypothesis ``h``."""
        return self.points[self.offsets[h]:self.offsets[h + 1]]

    @property
    def counts(self) -> np.ndarray:
        """(n_hypotheses,) int64 contour pixels per hypothesis."""
        return np.diff(self.offsets)

    @property
    def flat_index(self) -> np.ndarray:
        """(N,) int64 ``y * W + x``, for ``np.take`` in a flattened distance map."""
        return self.points[:, 1].astype(np.int64) * self.size[0] + self.points[:, 0]


# --------------------------------------------------------------------------
# Camera projection, vectorized
@dataclasses.dataclass(frozen=True)
class _Cam:
    name: str
    R: np.ndarray
    t: np.ndarray
    K: tuple
    dist: tuple
    size: tuple

    @classmethod
    def of(cls, camera) -> _Cam:
        d = np.zeros(12)
        d[: camera.dist.size] = camera.dist
        return cls(camera.name, np.array(camera.R), np.array(camera.t),
                   (camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2]),
                   tuple(float(v) for v in d), tuple(camera.size))

    def project(self, X, Y, Z):
        """Camera-frame coordinates (any equal shapes, mm) -> pixels (u, v),
        the formula of :meth:`Camera.camera_to_pixels`."""
        k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = self.dist
        fx, fy, cx, cy = self.K
        inv_z = 1.0 / Z
        x = X * inv_z
        y = Y * inv_z
        if not any(self.dist):
            return fx * x + cx, fy * y + cy
        r2 = x * x + y * y
        r4 = r2 * r2
        r6 = r4 * r2
        radial = (1 + k1 * r2 + k2 * r4 + k3 * r6) / (1 + k4 * r2 + k5 * r4 + k6 * r6)
        a1 = 2 * x * y
        xd = x * radial + p1 * a1 + p2 * (r2 + 2 * x * x) + s1 * r2 + s2 * r4
        yd = y * radial + p1 * (r2 + 2 * y * y) + p2 * a1 + s3 * r2 + s4 * r4
        return fx * xd + cx, fy * yd + cy


def _compose(R_cam, t_cam, R, c):
    """Part -> camera transforms ``R_cam R``, ``R_cam c + t_cam`` for (B, 3, 3)
    ``R`` and (B, 3) ``c``, written elementwise so that every batch element
    is computed identically whatever the batch size."""
    Rc = (R_cam[None, :, 0, None] * R[:, None, 0, :] + R_cam[None, :, 1, None] * R[:, None, 1, :]
          + R_cam[None, :, 2, None] * R[:, None, 2, :])
    tc = (R_cam[None, :, 0] * c[:, None, 0] + R_cam[None, :, 1] * c[:, None, 1]
          + R_cam[None, :, 2] * c[:, None, 2]) + t_cam
    return Rc, tc


def _apply(Rc, tc, px, py, pz):
    """Points (B, V) or (V,) in the part frame -> camera frame (B, V) each."""
    X = Rc[:, 0, 0, None] * px + Rc[:, 0, 1, None] * py + Rc[:, 0, 2, None] * pz + tc[:, 0, None]
    Y = Rc[:, 1, 0, None] * px + Rc[:, 1, 1, None] * py + Rc[:, 1, 2, None] * pz + tc[:, 1, None]
    Z = Rc[:, 2, 0, None] * px + Rc[:, 2, 1, None] * py + Rc[:, 2, 2, None] * pz + tc[:, 2, None]
    return X, Y, Z


# --------------------------------------------------------------------------
# Silhouette polygons
def is_revolution(shape) -> bool:
    """Whether a super-quadric is a surface of revolution about its z axis
    (``a1 == a2``, ``e2 == 1``, ``t1 == t2``)."""
    return shape.a1 == shape.a2 and shape.e2 == 1.0 and shape.t1 == shape.t2


class _RevolutionOutline:
    """Analytic outline of a tapered super-quadric of revolution.

    Profile ``ρ(z) = a a1 |cos u|^e1 (1 + t z / (a a3))``, ``z = a a3
    sgn(sin u) |sin u|^e1``, tabulated at ``n_table`` latitudes ``u`` (open
    interval, so ``ρ'`` is finite), with ``ρ' = dρ/dz``.
    """

    def __init__(self, shape, n_table: int, n_samples: int):
        L = shape.a * shape.a3
        r = shape.a * shape.a1
        e, tap = shape.e1, shape.t1
        u = -np.pi / 2 + np.pi * (np.arange(n_table) + 0.5) / n_table
        su, cu = np.sin(u), np.cos(u)
        z = L * np.sign(su) * np.abs(su) ** e
        r0 = r * cu ** e
        dz = L * e * np.abs(su) ** (e - 1) * cu
        dr0 = -r * e * cu ** (e - 1) * su
        g = 1 + tap * z / L
        self.z = z
        self.rho = r0 * g
        self.drho = (dr0 * g + r0 * tap / L * dz) / dz
        self.n_table = n_table
        i = np.arange(n_samples)
        self.cheb = (1 - np.cos(np.pi * i / (n_samples - 1))) / 2
        self.n_vertices = 2 * n_samples

    def polygons(self, Rc, tc, cam: _Cam):
        """(B, 2 n, 2) outline pixels for part -> camera transforms (B, 3, 3),
        (B, 3); rows with the camera inside the part come back NaN."""
        # Camera centre in the part frame: -Rc^T tc.
        Cx = -(Rc[:, 0, 0] * tc[:, 0] + Rc[:, 1, 0] * tc[:, 1] + Rc[:, 2, 0] * tc[:, 2])
        Cy = -(Rc[:, 0, 1] * tc[:, 0] + Rc[:, 1, 1] * tc[:, 1] + Rc[:, 2, 1] * tc[:, 2])
        Cz = -(Rc[:, 0, 2] * tc[:, 0] + Rc[:, 1, 2] * tc[:, 1] + Rc[:, 2, 2] * tc[:, 2])
        Cr = np.maximum(np.sqrt(Cx * Cx + Cy * Cy), 1e-9)
        cphi, sphi = Cx / Cr, Cy / Cr
        q = (self.rho - self.drho * (self.z - Cz[:, None])) / Cr[:, None]     # (B, J)
        valid = np.abs(q) <= 1.0
        J = self.n_table
        rows = np.arange(len(q))
        j_lo = np.argmax(valid, axis=1)
        j_hi = J - 1 - np.argmax(valid[:, ::-1], axis=1)
        ok = valid[rows, j_lo]
        # Fractional crossings of |q| = 1 just outside [j_lo, j_hi].
        prev = np.maximum(j_lo - 1, 0)
        qa, qb = q[rows, prev], q[rows, j_lo]
        with np.errstate(divide="ignore", invalid="ignore"):
            fr = (np.sign(qa) - qb) / (qa - qb)
        f_lo = np.where(j_lo > 0, j_lo - np.clip(np.nan_to_num(fr), 0, 1), 0.0)
        nxt = np.minimum(j_hi + 1, J - 1)
        qa, qb = q[rows, nxt], q[rows, j_hi]
        with np.errstate(divide="ignore", invalid="ignore"):
            fr = (np.sign(qa) - qb) / (qa - qb)
        f_hi = np.where(j_hi < J - 1, j_hi + np.clip(np.nan_to_num(fr), 0, 1), J - 1.0)
        f = f_lo[:, None] + (f_hi - f_lo)[:, None] * self.cheb                  # (B, n)
        i0 = np.minimum(f.astype(np.int64), J - 2)
        w = f - i0
        z = self.z[i0] * (1 - w) + self.z[i0 + 1] * w
        rho = self.rho[i0] * (1 - w) + self.rho[i0 + 1] * w
        drho = self.drho[i0] * (1 - w) + self.drho[i0 + 1] * w
        qs = np.clip((rho - drho * (z - Cz[:, None])) / Cr[:, None], -1.0, 1.0)
        ss = np.sqrt(1.0 - qs * qs)
        c, s = cphi[:, None], sphi[:, None]
        # phi = phi_C + psi (one branch, in order), phi_C - psi (the other, reversed).
        cos_p, sin_p = c * qs - s * ss, s * qs + c * ss
        cos_m, sin_m = (c * qs + s * ss)[:, ::-1], (s * qs - c * ss)[:, ::-1]
        px = np.concatenate([rho * cos_p, rho[:, ::-1] * cos_m], axis=1)
        py = np.concatenate([rho * sin_p, rho[:, ::-1] * sin_m], axis=1)
        pz = np.concatenate([z, z[:, ::-1]], axis=1)
        X, Y, Z = _apply(Rc, tc, px, py, pz)
        bad = ~ok | np.any(Z < NEAR_MM, axis=1)
        u, v = cam.project(X, Y, np.where(Z < NEAR_MM, NEAR_MM, Z))
        poly = np.stack([u, v], axis=-1)
        poly[bad] = np.nan
        return poly


class _HullOutline:
    """Convex hull of the projected surface grid of any convex part."""

    def __init__(self, shape, n_u: int, n_v: int):
        g = shape.grid(n_u, n_v)
        self.gx, self.gy, self.gz = g[:, 0].copy(), g[:, 1].copy(), g[:, 2].copy()

    def polygons(self, Rc, tc, cam: _Cam):
        """List of B (V_b, 2) float64 hull polygons (NaN (1, 2) when the part
        reaches behind the camera)."""
        import cv2

        X, Y, Z = _apply(Rc, tc, self.gx, self.gy, self.gz)
        u, v = cam.project(X, Y, np.where(Z < NEAR_MM, NEAR_MM, Z))
        pts = np.stack([u, v], axis=-1)
        out = []
        for b in range(len(pts)):
            if np.any(Z[b] < NEAR_MM):
                out.append(np.full((1, 2), np.nan))
                continue
            idx = cv2.convexHull(pts[b].astype(np.float32), returnPoints=False)[:, 0]
            out.append(pts[b, idx])
        return out


def _pad_polygons(polys: list) -> np.ndarray:
    """Ragged polygons -> (B, V_max, 2), each padded by repeating its last vertex."""
    vmax = max(len(p) for p in polys)
    out = np.empty((len(polys), vmax, 2))
    for b, p in enumerate(polys):
        out[b, : len(p)] = p
        out[b, len(p):] = p[-1]
    return out


def polygon_spans(poly: np.ndarray, row0: np.ndarray, n_rows: int, size) -> tuple:
    """Exact pixel-centre rasterization of convex polygons as row spans.

    Parameters
    ----------
    poly : (B, V, 2) float64, pixels (x, y)
        Convex polygons in order (either orientation); repeated vertices
        allowed; a polygon holding NaN is empty.
    row0 : (B,) int64
        First image row of each polygon's window.
    n_rows : int
        Rows per window.
    size : (int, int)
        Image width W and height H: rows and columns outside are empty.

    Returns
    -------
    cl, cr : (B, n_rows) int64
        Row ``row0[b] + i`` of polygon ``b`` covers the pixels
        ``cl[b, i] <= x <= cr[b, i]`` (pixel centres inside the closed
        polygon); ``cl > cr`` where it covers none.
    """
    W, H = size
    B, V, _ = poly.shape
    x0, y0 = poly[..., 0], poly[..., 1]
    x1, y1 = np.roll(x0, -1, axis=1), np.roll(y0, -1, axis=1)
    area2 = np.sum(x0 * y1 - x1 * y0, axis=1)
    dy = y1 - y0
    with np.errstate(invalid="ignore"):
        ra = np.ceil(np.minimum(y0, y1))
        rb = np.floor(np.maximum(y0, y1))
        lo = np.maximum(row0, 0)[:, None]
        hi = np.minimum(row0 + n_rows - 1, H - 1)[:, None]
        ra = np.maximum(ra, lo)
        rb = np.minimum(rb, hi)
        good = (dy != 0) & np.isfinite(area2)[:, None] & (area2 != 0)[:, None] & (rb >= ra)
    count = np.where(good, rb - ra + 1, 0).astype(np.int64).ravel()
    total = int(count.sum())
    xl = np.full(B * n_rows, np.inf)
    xr = np.full(B * n_rows, -np.inf)
    if total:
        edge = np.repeat(np.arange(B * V), count)
        start = np.cumsum(count) - count
        r = ra.ravel()[edge] + (np.arange(total) - start[edge])
        with np.errstate(invalid="ignore", divide="ignore"):
            slope = ((x1 - x0) / dy).ravel()
        x = x0.ravel()[edge] + (r - y0.ravel()[edge]) * slope[edge]
        b = edge // V
        slot = b * n_rows + (r.astype(np.int64) - row0[b])
        right = ((dy > 0) == (area2 > 0)[:, None]).ravel()[edge]
        xr[slot[right]] = x[right]
        xl[slot[~right]] = x[~right]
    cl = np.maximum(np.ceil(np.clip(xl, -1.0, W)), 0).astype(np.int64).reshape(B, n_rows)
    cr = np.minimum(np.floor(np.clip(xr, -1.0, W)), W - 1).astype(np.int64).reshape(B, n_rows)
    return cl, cr


def _span_masks(cl, cr, c0, n_cols):
    """(B, R, C) bool masks of spans (B, R) in windows starting at column c0 (B,)."""
    ar = np.arange(n_cols)
    lo = (cl - c0[:, None])[..., None]
    hi = (cr - c0[:, None])[..., None]
    return (ar >= lo) & (ar <= hi)


def _max4(O):
    """Maximum over the 4 neighbours, for the interior of (B, R, C) arrays:
    (B, R - 2, C - 2)."""
    return np.maximum(np.maximum(O[:, :-2, 1:-1], O[:, 2:, 1:-1]),
                      np.maximum(O[:, 1:-1, :-2], O[:, 1:-1, 2:]))


# --------------------------------------------------------------------------
class Synthesizer:
    """Synthesizes label images and per-unit occluding contours of people in
    a set of cameras (dissertation §3.5, the synthesis component).

    Parameters
    ----------
    model : BodyModel or sequence of BodyModel
        The body (all people), or one per person.
    cameras : sequence of Camera or CameraRig
    n_u, n_v : int, keyword-only
        Surface grid of the parts that are not of revolution (torso, head),
        whose silhouettes are convex hulls of the projected grid.
    n_table : int, keyword-only
        Latitudes in the ring table of parts of revolution.
    n_samples : int, keyword-only
        Outline points per side of a part of revolution (``2 n_samples``
        polygon vertices).
    """

    def __init__(self, model, cameras, *, n_u: int = 25, n_v: int = 48, n_table: int = 96,
                 n_samples: int = 16):
        self.models = tuple(model) if isinstance(model, (list, tuple)) else (model,)
        self.cameras = tuple(cameras)
        if not self.cameras:
            raise HiatrackError("synthesis needs at least one camera")
        self._cams = tuple(_Cam.of(c) for c in self.cameras)
        self._outlines = []
        for m in self.models:
            outs = []
            for shape in m.part_shapes:
                if is_revolution(shape):
                    outs.append(_RevolutionOutline(shape, n_table, n_samples))
                else:
                    outs.append(_HullOutline(shape, n_u, n_v))
            self._outlines.append(tuple(outs))
        self._base_cache: dict = {}

    # -- helpers ---------------------------------------------------------
    def _model(self, person: int):
        return self.models[person if len(self.models) > 1 else 0]

    def _outline(self, person: int, part: int):
        return self._outlines[person if len(self._outlines) > 1 else 0][part]

    def _check_poses(self, poses) -> np.ndarray:
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim == 1:
            poses = poses[None]
        if poses.ndim != 2 or poses.shape[1] != N_POSE or not np.all(np.isfinite(poses)):
            raise HiatrackError(f"synthesis: poses must be (K, {N_POSE}) finite numbers, "
                                f"got shape {poses.shape}")
        if len(self.models) > 1 and len(poses) != len(self.models):
            raise HiatrackError(f"synthesis: {len(poses)} poses for {len(self.models)} models")
        if len(poses) * N_PARTS >= 255:
            raise HiatrackError("synthesis: at most 23 people (uint8 labels)")
        return poses

    def _kinematics(self, poses):
        """Rotations (K, 11, 3, 3), centres (K, 11, 3)."""
        Rs, cs = [], []
        for i, pose in enumerate(poses):
            kin = self._model(i).forward_kinematics(pose[None])
            Rs.append(kin.rotations[0])
            cs.append(kin.centers[0])
        return np.stack(Rs), np.stack(cs)

    def _part(self, person, part, R, c, cam):
        """Polygons (B, V, 2) and painter's depths (B,) float32 (camera z of
        the part centre, mm) of one part for part -> world transforms
        R (B, 3, 3), c (B, 3)."""
        Rc, tc = _compose(cam.R, cam.t, R, c)
        out = self._outline(person, part).polygons(Rc, tc, cam)
        poly = out if isinstance(out, np.ndarray) else _pad_polygons(out)
        return poly, tc[:, 2].astype(np.float32)

    # -- full views ------------------------------------------------------
    def render(self, poses) -> list[SynthView]:
        """Synthesize every camera's view of K people.

        Parameters
        ----------
        poses : (K, 22) or (22,) float
            One pose per person (mm, degrees).

        Returns
        -------
        list of SynthView, one per camera (in camera order).
        """
        poses = self._check_poses(poses)
        R, c = self._kinematics(poses)
        return [self._render_camera(cam, R, c) for cam in self._cams]

    def _rasterize_parts(self, cam, R, c, exclude=()):
        """Spans and depths of every part instance not in ``exclude``.

        Returns a list over global part indices ``person * 11 + part`` of
        ``None`` (not drawn / off the image) or ``(row0, cl, cr, box, depth)``
        with box ``(x0, y0, x1, y1)`` inclusive."""
        K = len(R)
        out = [None] * (K * N_PARTS)
        for i in range(K):
            for k in range(N_PARTS):
                g = i * N_PARTS + k
                if g in exclude:
                    continue
                poly, depth = self._part(i, k, R[i, k][None], c[i, k][None], cam)
                span = _spans_box(poly[0], cam.size)
                if span is not None:
                    out[g] = span + (depth,)
        return out

    @staticmethod
    def _draw(zbuf, labels, part, value):
        """Z-buffer one rasterized part into ``zbuf`` (and ``labels``)."""
        row0, cl, cr, (x0, y0, x1, y1), depth = part
        sub = zbuf[y0:y1 + 1, x0:x1 + 1]
        rows = slice(y0 - row0, y1 - row0 + 1)
        m = _span_masks(cl[None, rows], cr[None, rows], np.array([x0]), x1 - x0 + 1)[0]
        d = depth[0]
        closer = m & (d < sub)
        sub[closer] = d
        if labels is not None:
            labels[y0:y1 + 1, x0:x1 + 1][closer] = value

    def _render_camera(self, cam, R, c) -> SynthView:
        W, H = cam.size
        K = len(R)
        parts = self._rasterize_parts(cam, R, c)
        boxes = np.full((K * N_PARTS, 4), -1, np.int32)
        for g, p in enumerate(parts):
            if p is not None:
                boxes[g] = p[3]
        zbuf = np.full((H, W), np.inf, np.float32)
        labels = np.zeros((H, W), np.uint8)
        for g, p in enumerate(parts):
            if p is not None:
                self._draw(zbuf, labels, p, g + 1)
        # Per-unit depth images: the nearest surface of each (person, unit).
        n_groups = K * N_UNITS
        unit_z = np.full((n_groups, H, W), np.inf, np.float32)
        for g, p in enumerate(parts):
            if p is not None:
                self._draw(unit_z[(g // N_PARTS) * N_UNITS + UNIT_INDEX_OF_PART[g % N_PARTS]],
                           None, p, 0)
        contours = []
        for i in range(K):
            b = boxes[i * N_PARTS:(i + 1) * N_PARTS]
            b = b[b[:, 0] >= 0]
            if len(b) == 0:
                contours.append(tuple(np.zeros((0, 2), np.int32) for _ in range(N_UNITS)))
                continue
            x0, y0 = max(b[:, 0].min() - 1, 0), max(b[:, 1].min() - 1, 0)
            x1, y1 = min(b[:, 2].max() + 1, W - 1), min(b[:, 3].max() + 1, H - 1)
            win = (slice(None), slice(y0, y1 + 1), slice(x0, x1 + 1))
            uz = np.pad(unit_z[win], ((0, 0), (1, 1), (1, 1)), constant_values=-np.inf)
            per_unit = []
            for u in range(N_UNITS):
                gi = i * N_UNITS + u
                others = np.min(np.delete(uz, gi, axis=0), axis=0) if n_groups > 1 else \
                    np.full(uz.shape[1:], np.inf, np.float32)
                own = uz[gi]
                edge = _unit_edges(own[None], others[None])
                per_unit.append(_nonzero_xy(edge[0], x0, y0))
            contours.append(tuple(per_unit))
        for a in contours:
            for p in a:
                p.setflags(write=False)
        labels.setflags(write=False)
        return SynthView(cam.name, labels, tuple(contours), boxes.reshape(K, N_PARTS, 4))

    # -- one unit changed ------------------------------------------------
    def render_changed(self, base_poses, person: int, unit, hypotheses) -> list[ChangedView]:
        """Occluding contours of one unit for many hypotheses of its pose.

        Everything that does not move is drawn once per base (and cached):
        the other people and the person's other parts, as one depth image
        per camera. Per hypothesis and camera only the moved parts are
        outlined, rasterized and depth-tested, vectorized over the batch.

        Parameters
        ----------
        base_poses : (K, 22) or (22,) float
            Poses of all people (mm, degrees).
        person : int
            The person whose unit moves.
        unit : int or str
            Index into :data:`~hiatrack.body.pose.UNIT_NAMES` or its name.
            For an arm or a leg the hypotheses may differ from the base only
            in that unit's 4 parameters; for ``torso_head`` every part of the
            person moves, and any of the person's parameters may differ.
        hypotheses : (N, 22) float
            Full poses of ``person``.

        Returns
        -------
        list of ChangedView, one per camera: the unit's contour pixels in
        each hypothesis, identical to ``render`` of the base poses with
        ``person``'s pose replaced by the hypothesis.
        """
        base = self._check_poses(base_poses)
        if not 0 <= person < len(base):
            raise HiatrackError(f"synthesis: person {person} out of range 0..{len(base) - 1}")
        if isinstance(unit, str):
            if unit not in UNIT_NAMES:
                raise HiatrackError(f"synthesis: unknown unit {unit!r}; known: "
                                    f"{', '.join(UNIT_NAMES)}")
            unit = UNIT_NAMES.index(unit)
        unit = int(unit)
        if not 0 <= unit < N_UNITS:
            raise HiatrackError(f"synthesis: unit {unit} out of range 0..{N_UNITS - 1}")
        hyp = np.asarray(hypotheses, dtype=np.float64)
        if hyp.ndim != 2 or hyp.shape[1] != N_POSE or not np.all(np.isfinite(hyp)):
            raise HiatrackError(f"synthesis: hypotheses must be (N, {N_POSE}) finite numbers")
        if unit != 0:
            fixed = np.ones(N_POSE, bool)
            fixed[_UNIT_POSE_INDEX[UNIT_NAMES[unit]]] = False
            if np.any(hyp[:, fixed] != base[person, fixed]):
                raise HiatrackError(f"synthesis: hypotheses for {UNIT_NAMES[unit]} change "
                                    "parameters outside that unit")
            moved = UNIT_PARTS[unit]
        else:
            moved = tuple(range(N_PARTS))
        prep = self._prepare_base(base, person, moved)
        kin = self._model(person).forward_kinematics(hyp)
        return [self._changed_camera(cam, pc, person, unit, moved, kin)
                for cam, pc in zip(self._cams, prep)]

    def _prepare_base(self, base, person, moved):
        """Per camera: the painted image of everything that does not move,
        as painter's values ``(rank + 1) * (S + 1)`` (rank far to near, 0
        background, the dtype's maximum outside the image, a 1-pixel border),
        and the sorted depths of those parts."""
        key = (base.tobytes(), person, moved)
        hit = self._base_cache.get(key)
        if hit is not None:
            return hit
        R, c = self._kinematics(base)
        exclude = {person * N_PARTS + k for k in moved}
        stride = len(moved) + 1
        prep = []
        for cam in self._cams:
            W, H = cam.size
            parts = self._rasterize_parts(cam, R, c, exclude)
            drawn = [(float(p[4][0]), g) for g, p in enumerate(parts) if p is not None]
            # Far to near; equal depths: the later index counts as nearer.
            drawn.sort(key=lambda dg: (-dg[0], dg[1]))
            n = len(drawn)
            dtype = np.uint8 if (n + 1) * stride <= 255 else np.uint16
            maxv = np.iinfo(dtype).max
            values = np.full((H + 2, W + 2), maxv, dtype)
            inner = values[1:-1, 1:-1]
            inner[:] = 0
            for rank, (_, g) in enumerate(drawn):
                row0, cl, cr, (x0, y0, x1, y1), _ = parts[g]
                rows = slice(y0 - row0, y1 - row0 + 1)
                m = _span_masks(cl[None, rows], cr[None, rows], np.array([x0]), x1 - x0 + 1)[0]
                inner[y0:y1 + 1, x0:x1 + 1][m] = (rank + 1) * stride
            depths = np.array([d for d, _ in drawn], np.float32)
            prep.append(dict(values=values, depths=depths, stride=stride, maxv=maxv,
                             dtype=dtype))
        if len(self._base_cache) >= 4:
            self._base_cache.pop(next(iter(self._base_cache)))
        self._base_cache[key] = prep
        return prep

    def _changed_camera(self, cam, pc, person, unit, moved, kin) -> ChangedView:
        W, H = cam.size
        polys, depths = [], []
        for k in moved:
            poly, depth = self._part(person, k, kin.rotations[:, k], kin.centers[:, k], cam)
            polys.append(poly)
            depths.append(depth)
        depths = np.stack(depths, axis=1)                                   # (N, S)
        dtype, maxv, stride = pc["dtype"], pc["maxv"], pc["stride"]
        # Painter's value of each moved part: between the base parts farther
        # and nearer than it (strictly farther counts), ordered among the
        # moved parts by the same rule.
        slot = np.sum(pc["depths"][None, None, :] > depths[..., None], axis=2)
        sub = 1 + np.sum(depths[:, None, :] > depths[:, :, None], axis=2)
        value = (slot * stride + sub).astype(dtype)                       # (N, S)

        # Window of each hypothesis: bounding box of its moved parts + 1 px.
        allp = np.concatenate(polys, axis=1)
        with np.errstate(invalid="ignore"):
            lo = np.floor(np.nanmin(allp, axis=1))
            hi = np.ceil(np.nanmax(allp, axis=1))
        finite = np.all(np.isfinite(lo), axis=1)
        x_lo = np.clip(np.where(finite, lo[:, 0], 0), 0, W - 1).astype(np.int64) - 1
        x_hi = np.clip(np.where(finite, hi[:, 0], 0), 0, W - 1).astype(np.int64) + 1
        y_lo = np.clip(np.where(finite, lo[:, 1], 0), 0, H - 1).astype(np.int64) - 1
        y_hi = np.clip(np.where(finite, hi[:, 1], 0), 0, H - 1).astype(np.int64) + 1
        Rn = int(np.max(y_hi - y_lo)) + 1
        Cn = int(np.max(x_hi - x_lo)) + 1
        r0 = np.minimum(y_lo, H + 1 - Rn)
        c0 = np.minimum(x_lo, W + 1 - Cn)
        from numpy.lib.stride_tricks import sliding_window_view

        others = sliding_window_view(pc["values"], (Rn, Cn))[r0 + 1, c0 + 1]   # (N, Rn, Cn)
        own = None
        for j, k in enumerate(moved):
            cl, cr = polygon_spans(polys[j], r0, Rn, cam.size)
            v = _span_masks_fast(cl, cr, c0, Cn) * value[:, j, None, None]
            if UNIT_INDEX_OF_PART[k] == unit:
                own = v if own is None else np.maximum(own, v, out=own)
            else:
                others = np.maximum(others, v)
        visible = own > others
        O = np.where(visible, maxv, others)
        m4 = np.minimum(np.minimum(O[:, :-2, 1:-1], O[:, 2:, 1:-1]),
                        np.minimum(O[:, 1:-1, :-2], O[:, 1:-1, 2:]))
        edge = visible[:, 1:-1, 1:-1]
        edge &= m4 < own[:, 1:-1, 1:-1]
        points, offsets = _nonzero_stack(edge, c0 + 1, r0 + 1)
        return ChangedView(cam.name, (W, H), points, offsets)


def _span_masks_fast(cl, cr, c0, n_cols):
    """:func:`_span_masks` with small integers: (x - lo) as unsigned <= width."""
    lo = cl - c0[:, None]
    width = cr - cl
    empty = width < 0
    if n_cols <= 255:
        dt, ar = np.uint8, np.arange(n_cols, dtype=np.uint8)
        lo = np.where(empty, 255, lo).astype(dt)
    else:
        dt, ar = np.uint16, np.arange(n_cols, dtype=np.uint16)
        lo = np.where(empty, 65535, lo).astype(dt)
    width = np.where(empty, 0, width).astype(dt)
    return (ar - lo[..., None]) <= width[..., None]


def _spans_box(poly, size):
    """Spans of one polygon (V, 2) over its own rows: (row0, cl, cr, box)
    or None when it misses the image."""
    W, H = size
    if not np.all(np.isfinite(poly)):
        return None
    y_lo = int(max(np.ceil(poly[:, 1].min()), 0))
    y_hi = int(min(np.floor(poly[:, 1].max()), H - 1))
    if y_hi < y_lo:
        return None
    cl, cr = polygon_spans(poly[None], np.array([y_lo]), y_hi - y_lo + 1, size)
    cl, cr = cl[0], cr[0]
    filled = cl <= cr
    if not np.any(filled):
        return None
    rows = np.flatnonzero(filled)
    box = (int(cl[filled].min()), y_lo + int(rows[0]), int(cr[filled].max()),
           y_lo + int(rows[-1]))
    return y_lo, cl, cr, box


def _unit_edges(own, others):
    """Contour pixels of a unit from depth images (B, R, C) of its own parts
    and of everything else (inf background, -inf outside the image, which a
    1-pixel border of the windows must hold): (B, R - 2, C - 2) bool.

    ``p`` is a contour pixel when the unit is visible there (``own <
    others``) and a 4-neighbour ``q`` where it is not visible shows
    something farther than ``own(p)`` (``others(q) > own(p)``)."""
    visible = own < others
    O = np.where(visible, np.float32(-np.inf), others)
    inner = own[:, 1:-1, 1:-1]
    return visible[:, 1:-1, 1:-1] & (_max4(O) > inner)


def _nonzero_xy(mask, x0, y0):
    """(N, 2) int32 (x, y) of a 2-D bool mask, row-major, offset by (x0, y0)."""
    import cv2

    pts = cv2.findNonZero(mask.view(np.uint8))
    if pts is None:
        return np.zeros((0, 2), np.int32)
    pts = pts.reshape(-1, 2)
    pts[:, 0] += x0
    pts[:, 1] += y0
    return pts


def _nonzero_stack(mask, x0, y0):
    """Nonzero pixels of a stack of windows (N, R, C), each placed at
    (x0[h], y0[h]): points (total, 2) int32 and offsets (N + 1,)."""
    import cv2

    N, R, C = mask.shape
    pts = cv2.findNonZero(np.ascontiguousarray(mask).view(np.uint8).reshape(N * R, C))
    if pts is None:
        return np.zeros((0, 2), np.int32), np.zeros(N + 1, np.int64)
    pts = pts.reshape(-1, 2)
    h = pts[:, 1] // R
    pts[:, 1] = pts[:, 1] - h * R + y0[h]
    pts[:, 0] += x0[h].astype(np.int32)
    offsets = np.zeros(N + 1, np.int64)
    np.cumsum(np.bincount(h, minlength=N), out=offsets[1:])
    return pts, offsets


def unit_contours_from_depth(labels: np.ndarray, depth: np.ndarray, person=None) -> list:
    """Per-unit occluding contours of a label image with per-pixel depth
    (e.g. from :func:`hiatrack.render.reference.raycast`), by the rule of
    this module with depth compared pixel by pixel.

    Parameters
    ----------
    labels : (H, W) int
        Part index + 1, 0 background.
    depth : (H, W) float
        Depth of each pixel's surface (inf background).
    person : (H, W) int, optional
        Person index per pixel (-1 background): units of different people
        differ.

    Returns
    -------
    masks : list of (H, W) bool
        For one person, one per unit; with ``person``, index
        ``person * 5 + unit``.
    """
    labels = np.asarray(labels).astype(np.int64)
    unit = np.where(labels > 0, UNIT_INDEX_OF_PART[np.maximum(labels - 1, 0)], -1)
    if person is not None:
        unit = np.where(labels > 0, np.asarray(person) * N_UNITS + unit, -1)
    n = int(unit.max()) + 1 if unit.max() >= 0 else N_UNITS
    n = max(n, N_UNITS)
    up = np.pad(unit, 1, constant_values=-2)
    dp = np.pad(np.asarray(depth, dtype=np.float64), 1, constant_values=-np.inf)
    masks = []
    centre_u, centre_d = up[1:-1, 1:-1], dp[1:-1, 1:-1]
    for u in range(n):
        in_u = centre_u == u
        edge = np.zeros_like(in_u)
        for sl in ((slice(0, -2), slice(1, -1)), (slice(2, None), slice(1, -1)),
                   (slice(1, -1), slice(0, -2)), (slice(1, -1), slice(2, None))):
            qu, qd = up[sl], dp[sl]
            edge |= in_u & (qu != u) & (qu != -2) & (qd > centre_d)
        masks.append(edge)
    return masks
