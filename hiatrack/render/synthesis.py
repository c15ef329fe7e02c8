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
  - *Other parts* (torso, head): the convex hull (``cv2.convexHull``) of
    points of the contour generator, found where ``n · (p - C)`` changes
    sign along the rings and meridians of a surface grid (interpolated and
    put back on the surface).

  Points are projected with the lens model of :class:`~hiatrack.camera.Camera`
  (same formula, vectorized over hypotheses and cameras).
* **Rasterization** is exact for the polygon with the pixel-centre rule (a
  pixel belongs to a part when its centre is inside), computed as integer
  row spans from the polygon's edges, vectorized over all polygons.
  (``cv2.fillConvexPoly`` draws the outline too and rounds vertex rows,
  covering about half a pixel more.)
* **Occlusion by per-pixel depth where it matters.** A pixel covered by one
  part shows it. Where parts overlap, each covering part's front surface is
  intersected with the pixel's ray (the ray through the pixel centre, lens
  distortion undone: a per-camera table of undistorted normalized
  coordinates, so that the ray parameter is the camera depth): Newton's
  method on ``F^(1/m) - 1`` from the part's bounding-box entry
  (:class:`_Surface`; ``F`` the inside-outside function of eq. 3.5–3.6),
  and the nearest wins. This is right where parts interpenetrate (limb
  ends inside the torso at shoulders and hips, the thighs at the crotch,
  the neck inside head and torso: the crease is where the front surfaces
  cross) and where parts of different units overlap in any order.
* **Contours.** A pixel ``p`` showing unit ``U`` is an occluding-contour
  pixel of ``U`` when one of its 4 neighbours ``q`` shows another unit (or
  another person) whose surface at ``q`` is *farther* than ``U``'s at
  ``p``, or the background. Neighbours outside the image never make
  contours. Boundaries between two parts of the same unit, and the outline
  of ``U`` where a nearer part of another unit covers it, are not contours
  of ``U``. Only pixels where ``U`` and something else meet need depths:
  is ``U`` visible where both cover a pixel, and which side of a border
  between them is nearer. Those questions are answered by
  :meth:`_Surface.before` ("does the ray meet ``U``'s part before depth
  ``D``?", exact from ``F`` and its derivative at the ray's point at depth
  ``D``) against the depth ``D`` of the other surface, so that ``U``'s own
  depth is never solved for.

``render_changed`` keeps, per base, the coverage of the parts that do not
move and computes their per-pixel depth on demand (each pixel once); per
hypothesis only the moved parts are outlined and rasterized, and their
order against the base is decided by :meth:`_Surface.before` at the pixels
where they meet it. Its contours equal ``render``'s pixel for pixel (the
same depth for a part and a pixel in both, the same decisions). Frames:
world (mm) → camera (``x_cam = R X + t``) → pixels (origin at the centre of
the top-left pixel, x right, y down).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from hiatrack.body.pose import (
    N_PARTS,
    N_POSE,
    POSE_INDEX,
    UNIT_INDEX_OF_PART,
    UNIT_NAMES,
    UNIT_PARAMETERS,
)
from hiatrack.camera import distort
from hiatrack.errors import HiatrackError


def compiled_kernels():
    """The numba kernels (:mod:`hiatrack.render._kernels`), or None when
    numba cannot be imported (the numpy path then does the work;
    :func:`hiatrack.compiled.load_kernels`, on first use)."""
    from hiatrack.compiled import load_kernels

    return load_kernels("hiatrack.render._kernels")

N_UNITS = len(UNIT_NAMES)
#: Parts of each unit, ``UNIT_PARTS[u]`` (indices into PART_NAMES).
UNIT_PARTS = tuple(tuple(int(k) for k in np.flatnonzero(UNIT_INDEX_OF_PART == u))
                   for u in range(N_UNITS))
_UNIT_POSE_INDEX = {u: np.array([POSE_INDEX[n] for n in UNIT_PARAMETERS[u]]) for u in UNIT_NAMES}
#: Pose parameters a unit's hypotheses leave alone, per unit index.
_UNIT_FIXED = tuple(~np.isin(np.arange(N_POSE), _UNIT_POSE_INDEX[u]) for u in UNIT_NAMES)
#: Closest distance (mm, camera frame z) at which a part is drawn.
NEAR_MM = 1.0
#: (part, placement) outlines of parts that do not move kept by ``render_whole``
#: (64 bases' worth).
_STILL_OUTLINES = 64 * N_PARTS
#: Sets of still parts' outlines kept assembled by ``render_whole``, by the
#: base parameters that place them (a stage's parents along one limb share them).
_STILL_SETS = 32
#: Poses whose forward kinematics render_whole keeps (per Synthesizer).
_KEPT_KINEMATICS = 256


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

    def take(self, b) -> _Cam:
        return self

    def row(self, i) -> _Cam:
        return self

    def project(self, X, Y, Z):
        """Camera-frame coordinates (any equal shapes, mm) -> pixels (u, v),
        the formula of :meth:`Camera.camera_to_pixels`."""
        fx, fy, cx, cy = self.K
        inv_z = 1.0 / Z
        x = X * inv_z
        y = Y * inv_z
        if not any(self.dist):
            return fx * x + cx, fy * y + cy
        xd, yd = distort(x, y, self.dist)
        return fx * xd + cx, fy * yd + cy


class _CamStack:
    """Several cameras' projections, one camera per row of (B, ...)
    coordinates: the formula of :meth:`_Cam.project` with per-row
    parameters (the same operations, so each row equals its camera's)."""

    def __init__(self, cams):
        self.cams = list(cams)
        self.Kp = np.array([c.K for c in cams], dtype=np.float64)            # (B, 4)
        self.Dp = np.array([c.dist for c in cams], dtype=np.float64)         # (B, 12)
        self.distorted = bool(np.any(self.Dp))

    def take(self, b) -> _CamStack:
        """The cameras of rows ``b`` (one per point of a flat array)."""
        out = object.__new__(_CamStack)
        out.cams, out.Kp, out.Dp, out.distorted = None, self.Kp[b], self.Dp[b], self.distorted
        return out

    def row(self, i) -> _Cam:
        return self.cams[i]

    def project(self, X, Y, Z):
        shape = (len(self.Kp),) + (1,) * (np.ndim(X) - 1)
        fx, fy, cx, cy = (self.Kp[:, i].reshape(shape) for i in range(4))
        inv_z = 1.0 / Z
        x = X * inv_z
        y = Y * inv_z
        if not self.distorted:
            return fx * x + cx, fy * y + cy
        xd, yd = distort(x, y, [self.Dp[:, i].reshape(shape) for i in range(12)])
        return fx * xd + cx, fy * yd + cy


def _compose_rows(R_cam, t_cam, R, c):
    """:func:`_compose` with one camera per row, R_cam (B, 3, 3), t_cam (B, 3):
    the same operations, so each row equals :func:`_compose` of its camera."""
    Rc = (R_cam[:, :, 0, None] * R[:, None, 0, :] + R_cam[:, :, 1, None] * R[:, None, 1, :]
          + R_cam[:, :, 2, None] * R[:, None, 2, :])
    tc = (R_cam[:, :, 0] * c[:, None, 0] + R_cam[:, :, 1] * c[:, None, 1]
          + R_cam[:, :, 2] * c[:, None, 2]) + t_cam
    return Rc, tc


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
        kern = compiled_kernels()
        if kern is not None:
            Kp, Dp, distorted = _camera_rows(cam, len(Rc))
            return kern.revolution_polygons(self.z, self.rho, self.drho, self.cheb,
                                            np.ascontiguousarray(Rc, np.float64),
                                            np.ascontiguousarray(tc, np.float64), Kp, Dp,
                                            distorted, NEAR_MM)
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
    """Outline of any convex part: the convex hull of points of its contour
    generator.

    On a ``(u, v)`` grid of the surface (eq. 3.5, the poles included), the
    function ``g = n · (p - C)`` (outward normal ``n``, camera centre ``C``,
    part frame) is negative on the side facing the camera and positive on
    the other; the contour generator is where it changes sign. Each sign
    change along a ring or a meridian is located by linear interpolation in
    ``(u, v)`` and put back on the surface, so its projection lies on the
    outline (to second order in the grid step). The hull of those points is
    the silhouette polygon, inscribed only by the chords between neighbouring
    outline points. (The hull of the projected grid itself, the fallback when
    fewer than 3 sign changes are found, is inscribed by up to ~0.1 px more:
    grid points near the outline are not on it.)
    """

    def __init__(self, shape, n_u: int, n_v: int):
        self.shape = shape
        g = shape.grid(n_u, n_v)
        self.gx, self.gy, self.gz = g[:, 0].copy(), g[:, 1].copy(), g[:, 2].copy()
        u = np.linspace(-np.pi / 2, np.pi / 2, n_u)
        v = -np.pi + 2 * np.pi * np.arange(n_v) / n_v
        P = shape.surface(u[:, None], v[None, :])
        L = shape.a * shape.a3
        P[0], P[-1] = (0.0, 0.0, -L), (0.0, 0.0, L)       # exact poles
        N = shape.normals(P)
        N[0], N[-1] = (0.0, 0.0, -1.0), (0.0, 0.0, 1.0)
        self.u, self.v = u, v
        self.du, self.dv = u[1] - u[0], 2 * np.pi / n_v
        self.N = N
        self.s = np.sum(N * P, axis=-1)
        self._shape_row = np.array([shape.a, shape.a1, shape.a2, shape.a3, shape.e1, shape.e2,
                                    shape.t1, shape.t2], np.float64)
        self._grid = np.ascontiguousarray(np.stack([self.gx, self.gy, self.gz], axis=1))
        self._tables = None     # hull_tables of the compiled kernel, on first use

    def tables(self, kern) -> tuple:
        """The compiled kernel's per-shape tables
        (:func:`hiatrack.render._kernels.hull_tables`), on first use."""
        if self._tables is None:
            self._tables = kern.hull_tables(self._shape_row, self.u, self.v, self.N, self._grid)
        return self._tables

    def _generator(self, C):
        """Contour-generator points (M, 3), part frame, and the instance of
        each (M,) int64, ascending, for camera centres C (B, 3)."""
        g = self.s - (self.N[..., 0] * C[:, 0, None, None] + self.N[..., 1] * C[:, 1, None, None]
                      + self.N[..., 2] * C[:, 2, None, None])               # (B, n_u, n_v)
        pos = g > 0
        b1, i1, j1 = np.nonzero(pos != np.roll(pos, -1, axis=2))         # along the rings
        j1n = (j1 + 1) % self.v.size
        g0, g1 = g[b1, i1, j1], g[b1, i1, j1n]
        u1 = self.u[i1]
        v1 = self.v[j1] + g0 / (g0 - g1) * self.dv
        b2, i2, j2 = np.nonzero(pos[:, :-1] != pos[:, 1:])              # along the meridians
        g0, g1 = g[b2, i2, j2], g[b2, i2 + 1, j2]
        u2 = self.u[i2] + g0 / (g0 - g1) * self.du
        v2 = self.v[j2]
        b = np.concatenate([b1, b2])
        order = np.argsort(b, kind="stable")
        P = self.shape.surface(np.concatenate([u1, u2])[order], np.concatenate([v1, v2])[order])
        return P, b[order]

    def polygons(self, Rc, tc, cam: _Cam):
        """List of B (V_b, 2) float64 hull polygons (NaN (1, 2) when the part
        reaches behind the camera); compiled, (B, V, 2) with each polygon
        padded by repeating its last vertex."""
        import cv2

        kern = compiled_kernels()
        if kern is not None:
            Kp, Dp, distorted = _camera_rows(cam, len(Rc))
            return kern.hull_polygons(self._shape_row, self.u, self.v, self.s, self.N,
                                      self._grid, np.ascontiguousarray(Rc, np.float64),
                                      np.ascontiguousarray(tc, np.float64), Kp, Dp, distorted,
                                      NEAR_MM, *self.tables(kern))

        B = len(Rc)
        Zg = (Rc[:, 2, 0, None] * self.gx + Rc[:, 2, 1, None] * self.gy
              + Rc[:, 2, 2, None] * self.gz + tc[:, 2, None])
        behind = np.any(Zg < NEAR_MM, axis=1)
        C = _camera_in_part(Rc, tc)
        P, b = self._generator(C)
        Rb, tb = Rc[b], tc[b]
        X = Rb[:, 0, 0] * P[:, 0] + Rb[:, 0, 1] * P[:, 1] + Rb[:, 0, 2] * P[:, 2] + tb[:, 0]
        Y = Rb[:, 1, 0] * P[:, 0] + Rb[:, 1, 1] * P[:, 1] + Rb[:, 1, 2] * P[:, 2] + tb[:, 1]
        Z = Rb[:, 2, 0] * P[:, 0] + Rb[:, 2, 1] * P[:, 1] + Rb[:, 2, 2] * P[:, 2] + tb[:, 2]
        u, v = cam.take(b).project(X, Y, np.where(Z < NEAR_MM, NEAR_MM, Z))
        pts = np.stack([u, v], axis=-1)
        bounds = np.searchsorted(b, np.arange(B + 1))
        out = []
        for i in range(B):
            if behind[i]:
                out.append(np.full((1, 2), np.nan))
                continue
            q = pts[bounds[i]:bounds[i + 1]]
            if len(q) < 3:                                  # no outline found: grid hull
                Xg, Yg, Zg_ = _apply(Rc[i:i + 1], tc[i:i + 1], self.gx, self.gy, self.gz)
                q = np.stack(cam.row(i).project(Xg[0], Yg[0], Zg_[0]), axis=-1)
            idx = cv2.convexHull(q.astype(np.float32), returnPoints=False)[:, 0]
            out.append(q[idx])
        return out


def _without_unit(base, person: int, unit: int) -> np.ndarray:
    """``base`` (K, 22) with the parameters of ``person``'s ``unit`` zeroed
    (the whole person for unit 0): what the parts that do not move depend
    on."""
    masked = base.copy()
    if unit == 0:
        masked[person] = 0.0
    else:
        masked[person, _UNIT_POSE_INDEX[UNIT_NAMES[unit]]] = 0.0
    return masked


def _camera_rows(cam, B):
    """Per-instance intrinsics (B, 4), distortion (B, 12) and whether any is
    distorted, of a :class:`_Cam` or :class:`_CamStack` (compiled outlines)."""
    if isinstance(cam, _CamStack):
        return (np.ascontiguousarray(cam.Kp), np.ascontiguousarray(cam.Dp),
                bool(cam.distorted))
    return (np.array([cam.K] * B, np.float64), np.array([cam.dist] * B, np.float64),
            bool(any(cam.dist)))


def _camera_in_part(Rc, tc):
    """(B, 3) camera centres ``-R_cᵀ t_c`` in the part frames of part -> camera
    transforms (B, 3, 3), (B, 3), written elementwise."""
    return -np.stack([Rc[:, 0, i] * tc[:, 0] + Rc[:, 1, i] * tc[:, 1] + Rc[:, 2, i] * tc[:, 2]
                      for i in range(3)], axis=1)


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


# --------------------------------------------------------------------------
# Ray queries on a tapered super-quadric (per-pixel depth where parts overlap)
#: Newton steps at most, and the step (mm) below which a ray counts as converged.
_NEWTON_STEPS = 12
_NEWTON_TOL_MM = 1e-3
#: Elements (hypotheses x window pixels) of one chunk's window stacks in
#: render_changed, and rays per chunk of the per-pixel depth tests: numpy
#: temporaries that stay in cache run about twice as fast.
_STACK_ELEMENTS = 1 << 20
_RAY_CHUNK = 8192
#: 4-neighbourhood structuring element (cv2 morphology).
_CROSS = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8)


def _power(p: float):
    """``x -> x ** p`` for arrays ``x >= 0``: products and square roots where
    ``p`` is a multiple of 1/4 up to 8 (exact IEEE operations, cheap),
    ``np.power`` otherwise."""
    n4 = round(4 * p)
    if abs(4 * p - n4) > 1e-12 or not 0 <= n4 <= 32:
        return lambda x: np.power(x, p)
    whole, rest = divmod(n4, 4)

    def f(x):
        out = None
        for _ in range(whole):
            out = x if out is None else out * x
        if rest & 2:
            s = np.sqrt(x)
            out = s if out is None else out * s
        if rest & 1:
            q = np.sqrt(np.sqrt(x))
            out = q if out is None else out * q
        return np.ones_like(x) if out is None else out
    return f


class _Surface:
    """Ray queries on one tapered super-quadric, in its own frame.

    A ray is ``p(z) = o + z d`` with ``o`` the camera centre in the part frame
    and ``d = R_cᵀ (x_n, y_n, 1)`` for the undistorted normalized coordinates
    ``(x_n, y_n)`` of the pixel (``R_c`` part -> camera), so that the ray
    parameter ``z`` *is* the camera-frame depth (mm).

    ``F`` is the inside-outside function of eq. 3.5–3.6
    (:meth:`SuperQuadric.inside_outside`); ``F^(ε1/2)`` is homogeneous of
    degree 1 without taper (a gauge of the convex part), hence convex along
    any ray. :meth:`front` runs Newton's method on ``F^(1/m) - 1`` with ``m``
    the largest of 1, 2, 4, 8 not above ``2/ε1`` (square roots only; still a
    convex power of the gauge, so Newton from the box entry approaches the
    front root from outside without overshooting; the taper bends this
    slightly, so overshoots are caught by a bisection bracket). Measured
    against dense sampling of ``F`` along the ray: within 1e-7 mm
    (tests/render/test_synthesis.py), 4–6 steps for most rays.
    """

    def __init__(self, shape):
        self.L = shape.a * shape.a3
        self.rx = shape.a * shape.a1
        self.ry = shape.a * shape.a2
        self.t1, self.t2 = shape.t1, shape.t2
        self.half = shape.bounding_half_extent * (1.0 + 1e-9) + 1e-6
        self.a, self.b, self.c = 2.0 / shape.e2, shape.e2 / shape.e1, 2.0 / shape.e1
        self.pa, self.pa1 = _power(self.a), _power(self.a - 1.0)
        self.pb, self.pb1 = _power(self.b), _power(self.b - 1.0)
        self.pc, self.pc1 = _power(self.c), _power(self.c - 1.0)
        self.revolution = is_revolution(shape)
        self.rx2 = self.rx * self.rx
        self.rmax = self.half[0]
        self.rmax2 = self.rmax * self.rmax
        m = 1
        while 2 * m <= self.c + 1e-12 and m < 8:
            m *= 2
        self.m = m
        #: The compiled kernels' surface row (:data:`hiatrack.render._kernels.N_SURFACE`).
        self.row = np.array([self.L, self.rx, self.ry, self.t1, self.t2, *self.half, self.a,
                             self.b, self.c, self.m], np.float64)

    def _root(self, F):
        r = F
        for _ in range({1: 0, 2: 1, 4: 2, 8: 3}[self.m]):
            r = np.sqrt(r)
        return r

    def eval(self, px, py, pz, dx, dy, dz):
        """``F`` at points ``p`` and its derivative ``dF/dz`` along ``d``
        (arrays of equal shape; inside the bounding box, where the taper
        factors are positive)."""
        Z = pz / self.L
        dZ = dz / self.L
        if self.t1:
            fx = 1.0 + self.t1 * Z
            X = px / (self.rx * fx)
            dX = (dx / self.rx - X * self.t1 * dZ) / fx
        else:
            X, dX = px / self.rx, dx / self.rx
        if self.t2:
            fy = 1.0 + self.t2 * Z
            Y = py / (self.ry * fy)
            dY = (dy / self.ry - Y * self.t2 * dZ) / fy
        else:
            Y, dY = py / self.ry, dy / self.ry
        if self.a == 2.0:
            G = X * X + Y * Y
            dG = 2.0 * (X * dX + Y * dY)
        else:
            ax, ay = np.abs(X), np.abs(Y)
            G = self.pa(ax) + self.pa(ay)
            dG = self.a * (self.pa1(ax) * np.sign(X) * dX + self.pa1(ay) * np.sign(Y) * dY)
        if self.b == 1.0:
            F, dF = G, dG
        elif self.b == 2.0:
            F, dF = G * G, 2.0 * G * dG
        else:
            G = np.maximum(G, 1e-300)
            F, dF = self.pb(G), self.b * self.pb1(G) * dG
        aZ = np.abs(Z)
        return F + self.pc(aZ), dF + self.c * self.pc1(aZ) * np.sign(Z) * dZ

    def slab(self, ox, oy, oz, dx, dy, dz):
        """Ray parameters ``(z0, z1)`` where the rays enter and leave the
        part's bounding box (``z0 >= z1``: the box is missed)."""
        z0 = z1 = None
        for o, d, h in ((ox, dx, self.half[0]), (oy, dy, self.half[1]), (oz, dz, self.half[2])):
            d = np.where(np.abs(d) < 1e-300, 1e-300, d)
            a, b = (-h - o) / d, (h - o) / d
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            z0 = lo if z0 is None else np.maximum(z0, lo)
            z1 = hi if z1 is None else np.minimum(z1, hi)
        return z0, z1

    def front(self, pl, h, xn, yn):
        """Depth (ray parameter, mm) of the first surface point of each ray.

        Newton's method from the box entry, safeguarded by bisection once an
        inside point brackets the root; each ray is frozen once its step is
        below ``_NEWTON_TOL_MM`` (so a ray's result does not depend on the
        others in the batch). A ray that misses the surface (inside the
        polygon, outside the part, by a few hundredths of a pixel) stops
        near its closest approach (``dF/dz >= 0`` outside).

        Parameters
        ----------
        pl : _Placed
            The part instances.
        h : (M,) int64 or None
            Instance of each ray (None: instance 0 for all).
        xn, yn : (M,) float64
            Undistorted normalized pixel coordinates.

        Returns
        -------
        z : (M,) float64, mm
        """
        kern = compiled_kernels()
        if kern is not None:    # the same steps ray by ray, compiled
            z = np.empty(np.size(xn))
            hh = np.zeros(z.size, np.int64) if h is None else np.asarray(h, np.int64)
            kern.front_rays(self.row, pl.rows, hh, np.ascontiguousarray(xn, np.float64),
                            np.ascontiguousarray(yn, np.float64), z)
            return z
        if xn.size > _RAY_CHUNK:
            return np.concatenate([
                self.front(pl, None if h is None else h[a:a + _RAY_CHUNK], xn[a:a + _RAY_CHUNK],
                           yn[a:a + _RAY_CHUNK]) for a in range(0, xn.size, _RAY_CHUNK)])
        ox, oy, oz, dx, dy, dz = np.broadcast_arrays(*pl.rays(h, xn, yn))
        with np.errstate(all="ignore"):
            z0, z1 = self.slab(ox, oy, oz, dx, dy, dz)
            z = z0.copy()
            act = np.flatnonzero(z1 > z0)
            # Per active ray: the ray, the box exit, and the bracket of the
            # front root: lo outside on the way in, hi inside (inf: none yet).
            o = [ox[act], oy[act], oz[act], dx[act], dy[act], dz[act], z1[act], z0[act],
                 np.full(act.size, np.inf)]
            for _ in range(_NEWTON_STEPS):
                if act.size == 0:
                    break
                ax, ay, az, bx, by, bz, top, lo, hi = o
                za = z[act]
                F, dF = self.eval(ax + za * bx, ay + za * by, az + za * bz, bx, by, bz)
                inside = F < 1.0
                hi = np.where(inside, za, hi)
                lo = np.where(~inside & (dF < 0.0), za, lo)
                r = self._root(F)
                zn = np.minimum(za + (1.0 - r) * self.m * F / (r * dF), top)
                # Newton leaving the bracket, or heading for the exit from
                # inside: bisect (taper makes F slightly non-convex).
                bad = ~(zn > lo) | ~(zn < hi) | (inside & (dF >= 0.0))
                bracketed = np.isfinite(hi)
                zn = np.where(bad & bracketed, 0.5 * (lo + hi), zn)
                # Outside, no longer approaching, nothing inside seen: a miss
                # (closest approach); stop there.
                stop = bad & ~bracketed
                zn = np.where(stop, za, zn)
                z[act] = zn
                keep = ~(stop | (np.abs(zn - za) <= _NEWTON_TOL_MM))
                act = act[keep]
                o = [w[keep] for w in (ax, ay, az, bx, by, bz, top, lo, hi)]
        return z

    def before(self, pl, h, D, flat, table):
        """Whether the rays of pixels ``flat`` meet the part before depth
        ``D`` (mm): its front surface is nearer than the ray's point ``q`` at
        depth ``D``.

        Exact without solving for the front depth, for rays that meet the
        part (the pixel is inside its silhouette polygon): ``D`` beyond the
        part's depth range decides at once; ``q`` inside (``F < 1``) means
        the ray entered earlier; outside the part but inside its bounding
        box (cylinder for parts of revolution), the part lies behind ``q``
        when ``F`` still decreases along the ray (``F`` is unimodal along a
        ray through the convex part) and in front of it when ``F`` increases;
        outside the bounding volume, on the side where the ray re-enters it.

        Parameters
        ----------
        pl : _Placed
            The part instances.
        h : (M,) int64 or None
            Instance of each ray (None: instance 0 for all).
        D : (M,) float64, mm
        flat : (M,) int64
            Pixel of each ray, ``y W + x``.
        table : ((H W,) float64, (H W,) float64)
            Undistorted normalized coordinates ``(x_n, y_n)`` of the camera's
            pixels (gathered only for rays the depth range leaves open).

        Returns
        -------
        (M,) bool
        """
        res = D > pl.take(pl.zhi, h)
        sel = np.flatnonzero(~res & (D >= pl.take(pl.zlo, h)))
        if not sel.size:
            return res
        kern = compiled_kernels()
        if kern is not None:    # the same tests, compiled
            hh = np.zeros(sel.size, np.int64) if h is None else np.asarray(h, np.int64)[sel]
            f = flat[sel]
            out = np.empty(sel.size, bool)
            kern.before_rays(self.row, self.revolution, self.rx2, self.rmax2, pl.rows,
                             pl.frames, hh, table[0][f], table[1][f],
                             np.ascontiguousarray(D[sel], np.float64), out)
            res[sel] = out
            return res
        test = self._before_revolution if self.revolution else self._before_frame
        with np.errstate(all="ignore"):
            for a in range(0, sel.size, _RAY_CHUNK):
                s = sel[a:a + _RAY_CHUNK]
                f = flat[s]
                res[s] = test(pl, None if h is None else h[s], table[0][f], table[1][f], D[s])
        return res

    def _before_frame(self, pl, h, xn, yn, D):
        ox, oy, oz, dx, dy, dz = pl.rays(h, xn, yn)
        px, py, pz = ox + D * dx, oy + D * dy, oz + D * dz
        F, dF = self.eval(px, py, pz, dx, dy, dz)
        res = (F < 1.0) | (dF > 0.0)
        hx, hy, hz = self.half
        res = np.where(np.abs(py) > hy, py * dy > 0.0, res)
        res = np.where(np.abs(px) > hx, px * dx > 0.0, res)
        return np.where(np.abs(pz) > hz, pz * dz > 0.0, res)

    def _before_revolution(self, pl, h, xn, yn, D):
        """:meth:`before` for parts of revolution, in the camera frame: the
        ray's point ``w = D (xn, yn, 1) - c`` from the part centre has axial
        coordinate ``ζ = a·w`` and squared radius ``|w|² - ζ²``."""
        ax, ay, az = pl.take(pl.axis, h)
        cx, cy, cz = pl.take(pl.tc, h)
        wx, wy, wz = D * xn - cx, D * yn - cy, D - cz
        zeta = ax * wx + ay * wy + az * wz
        dzeta = ax * xn + ay * yn + az
        rho2 = wx * wx + wy * wy + wz * wz - zeta * zeta
        drho2 = 2.0 * (wx * xn + wy * yn + wz - zeta * dzeta)
        Z = zeta / self.L
        dZ = dzeta / self.L
        if self.t1:
            f = 1.0 + self.t1 * Z
            G = rho2 / (self.rx2 * f * f)
            dG = drho2 / (self.rx2 * f * f) - 2.0 * G * self.t1 * dZ / f
        else:
            G, dG = rho2 / self.rx2, drho2 / self.rx2
        if self.b == 2.0:
            F, dF = G * G, 2.0 * G * dG
        elif self.b == 1.0:
            F, dF = G, dG
        else:
            G = np.maximum(G, 1e-300)
            F, dF = self.pb(G), self.b * self.pb1(G) * dG
        aZ = np.abs(Z)
        F = F + self.pc(aZ)
        dF = dF + self.c * self.pc1(aZ) * np.sign(Z) * dZ
        res = (F < 1.0) | (dF > 0.0)
        res = np.where(rho2 > self.rmax2, drho2 > 0.0, res)
        return np.where(np.abs(zeta) > self.L, zeta * dzeta > 0.0, res)


@dataclasses.dataclass(frozen=True)
class _Placed:
    """B placed instances of one part, seen from one camera: per-component
    rows (3, B) or (9, B) so that per-ray gathers are contiguous.

    Attributes
    ----------
    R9 : (9, B) float64
        Part -> camera rotation ``R_c``, row-major entries.
    origin : (3, B) float64, mm
        Camera centre in the part frame, ``-R_cᵀ t_c``.
    tc : (3, B) float64, mm
        Part centre in the camera frame.
    axis : (3, B) float64
        The part's z axis in the camera frame.
    zlo, zhi : (B,) float64, mm
        Camera depth range of the part's bounding volume.
    """

    R9: np.ndarray
    origin: np.ndarray
    tc: np.ndarray
    axis: np.ndarray
    zlo: np.ndarray
    zhi: np.ndarray

    @classmethod
    def of(cls, surface, Rc, tc) -> _Placed:
        """Instances with part -> camera transforms Rc (B, 3, 3), tc (B, 3)."""
        R9 = np.ascontiguousarray(Rc.reshape(-1, 9).T)
        origin = np.ascontiguousarray(_camera_in_part(Rc, tc).T)
        axis = np.ascontiguousarray(Rc[:, :, 2].T)
        if surface.revolution:
            az = np.abs(Rc[:, 2, 2])
            extent = surface.L * az + surface.rmax * np.sqrt(np.maximum(1.0 - az * az, 0.0))
        else:
            extent = (np.abs(Rc[:, 2, 0]) * surface.half[0] + np.abs(Rc[:, 2, 1]) * surface.half[1]
                      + np.abs(Rc[:, 2, 2]) * surface.half[2])
        extent = extent * (1.0 + 1e-9) + 1e-6
        return cls(R9, origin, np.ascontiguousarray(tc.T), axis, tc[:, 2] - extent,
                   tc[:, 2] + extent)

    @classmethod
    def concat(cls, places) -> _Placed:
        """The instances of several placements, back to back."""
        return cls(*(np.concatenate([getattr(p, f.name) for p in places], axis=-1)
                     for f in dataclasses.fields(cls)))

    def subset(self, sl) -> _Placed:
        """Instances ``sl`` (a slice)."""
        return _Placed(*(getattr(self, f.name)[..., sl] for f in dataclasses.fields(self)))

    @functools.cached_property
    def rows(self) -> np.ndarray:
        """(B, 12) each instance's rotation (row-major) and camera centre in
        the part frame (the compiled kernels' placements)."""
        return np.ascontiguousarray(np.concatenate([self.R9, self.origin]).T)

    @functools.cached_property
    def frames(self) -> np.ndarray:
        """(B, 6) each instance's z axis and centre in the camera frame."""
        return np.ascontiguousarray(np.concatenate([self.axis, self.tc]).T)

    @staticmethod
    def take(v, h):
        """Per-ray values of per-instance rows ``v`` ((B,) or (k, B))."""
        return v[..., 0] if h is None else np.take(v, h, axis=-1)

    def rays(self, h, xn, yn):
        """Rays of pixels ``(xn, yn)`` (M,) in the frames of instances ``h``:
        origin and direction components ``(ox, oy, oz, dx, dy, dz)``, the
        direction ``R_cᵀ (xn, yn, 1)`` so that the ray parameter is depth."""
        R = self.take(self.R9, h)
        o = self.take(self.origin, h)
        dx = R[0] * xn + R[3] * yn + R[6]
        dy = R[1] * xn + R[4] * yn + R[7]
        dz = R[2] * xn + R[5] * yn + R[8]
        return o[0], o[1], o[2], dx, dy, dz


# --------------------------------------------------------------------------
# Per-unit occluding contours with per-pixel depth where it matters
def _flat_nonzero(mask):
    """Flat indices (int64, ascending) of the True entries of a contiguous
    bool array whose last axis has the window width (``cv2.findNonZero`` on
    the rows: several times faster than ``np.flatnonzero`` here)."""
    import cv2

    C = mask.shape[-1]
    pts = cv2.findNonZero(mask.view(np.uint8).reshape(-1, C))
    if pts is None:
        return np.zeros(0, np.int64)
    pts = pts.reshape(-1, 2).astype(np.int64)
    return pts[:, 1] * C + pts[:, 0]


def _unit_contours(own, code, d_oth, before):
    """Occluding-contour pixels of one unit in a stack of windows.

    Parameters
    ----------
    own : (B, R, C) bool, contiguous
        Covered by a part of the unit (never on the 1-pixel border).
    code : (B, R, C) uint8, contiguous
        Bit 0: ``own``; bit 1: covered by any other part (other units, other
        people); bit 2: outside the image.
    d_oth : callable
        ``d_oth(idx) -> (M,) float64``: depth (mm) of the nearest other
        surface at flat indices ``idx`` into the stack (pixels with bit 1).
    before : callable
        ``before(idx, D) -> (M,) bool``: the unit's nearest surface at
        ``idx`` (ascending flat indices) is nearer than ``D``.

    Returns
    -------
    edge : (E,) int64
        Ascending flat indices of the contour pixels: ``p`` shows the unit
        (``own``, and nearer than the others where they cover it too) and a
        4-neighbour ``q`` inside the image does not, showing the background
        or a surface farther than the unit at ``p``.

    Only pixels where the unit and something else meet need depths: where
    both cover the pixel (is the unit visible?) and pairs ``(p, q)`` across
    the border between the unit and the others (which one is in front?).
    Everything after the two dense passes works on sparse pixel lists.
    """
    import cv2

    C = own.shape[2]
    offsets = (-C, C, -1, 1)
    f_code = code.reshape(-1)
    both = _flat_nonzero(code == 3)
    if both.size:
        hidden = both[~before(both, d_oth(both))]
        f_code[hidden] |= 8                         # bit 3: the unit is hidden here
    else:
        hidden = both
    # Candidates: the unit's pixels with a 4-neighbour outside it (own minus
    # its erosion), and the neighbours of its hidden pixels.
    own8 = own.view(np.uint8).reshape(-1, C)
    border = cv2.subtract(own8, cv2.erode(own8, _CROSS))
    f_border = border.reshape(-1)
    for o in offsets:
        f_border[hidden + o] = 1
    cand = _flat_nonzero(border.view(bool).reshape(own.shape))
    cand = cand[(f_code[cand] & 9) == 1]           # showing the unit
    is_edge = np.zeros(cand.size, bool)
    ps, qs = [], []
    for o in offsets:
        q = cand + o
        cq = f_code[q]
        is_edge |= cq == 0                          # background neighbour
        pair = np.flatnonzero(((cq & 2) != 0) & ((cq & 9) != 1))  # another surface at q
        ps.append(pair)
        qs.append(q[pair])
    ps, qs = np.concatenate(ps), np.concatenate(qs)
    keep = np.flatnonzero(~is_edge[ps])
    keep = keep[np.argsort(ps[keep], kind="stable")]    # ascending
    ps, qs = ps[keep], qs[keep]
    if ps.size:
        is_edge[ps[before(cand[ps], d_oth(qs))]] = True
    return cand[is_edge]


# --------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Raster:
    """One rasterized part instance: row spans, inclusive box, box-sized
    mask and its placement in the camera."""

    row0: int
    cl: np.ndarray
    cr: np.ndarray
    box: tuple
    mask: np.ndarray
    place: _Placed


class Synthesizer:
    """Synthesizes label images and per-unit occluding contours of people in
    a set of cameras (dissertation §3.5, the synthesis component).

    Parameters
    ----------
    model : BodyModel or sequence of BodyModel
        The body (all people), or one per person.
    cameras : sequence of Camera or CameraRig
    n_u, n_v : int, keyword-only
        Surface grid of the parts that are not of revolution (torso, head)
        on which their contour generator is located (rings and meridians).
    n_table : int, keyword-only
        Latitudes in the ring table of parts of revolution.
    n_samples : int, keyword-only
        Outline points per side of a part of revolution (``2 n_samples``
        polygon vertices).
    """

    def __init__(self, model, cameras, *, n_u: int = 33, n_v: int = 64, n_table: int = 96,
                 n_samples: int = 32):
        self.models = tuple(model) if isinstance(model, (list, tuple)) else (model,)
        self.cameras = tuple(cameras)
        if not self.cameras:
            raise HiatrackError("synthesis needs at least one camera")
        self._cams = tuple(_Cam.of(c) for c in self.cameras)
        self._hull_grid = (n_u, n_v)
        self._outlines = []
        self._surfaces = []
        # One outline and one surface per distinct shape (left and right limbs
        # share theirs): outlines and depth queries are batched over them.
        outlines, surfaces = {}, {}
        for m in self.models:
            outs = []
            for shape in m.part_shapes:
                if shape not in outlines:
                    outlines[shape] = (_RevolutionOutline(shape, n_table, n_samples)
                                       if is_revolution(shape) else _HullOutline(shape, n_u, n_v))
                outs.append(outlines[shape])
            self._outlines.append(tuple(outs))
            self._surfaces.append(tuple(surfaces.setdefault(s, _Surface(s))
                                        for s in m.part_shapes))
        # Undistorted normalized coordinates of every pixel centre, per camera:
        # the rays along which overlapping parts are depth-tested.
        self._rays = []
        for camera in self.cameras:
            w, h = camera.size
            ys, xs = np.divmod(np.arange(w * h), w)
            xy = camera.pixels_to_normalized(np.stack([xs, ys], axis=1).astype(np.float64))
            self._rays.append((np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])))
        self._base_cache: dict = {}
        self._kernel_cache: dict = {}       # constant inputs, kept kinematics and views
        self._raster_cache: dict = {}

    # -- helpers ---------------------------------------------------------
    def _model(self, person: int):
        return self.models[person if len(self.models) > 1 else 0]

    def _outline(self, person: int, part: int):
        return self._outlines[person if len(self._outlines) > 1 else 0][part]

    def _surface(self, person: int, part: int) -> _Surface:
        return self._surfaces[person if len(self._surfaces) > 1 else 0][part]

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
        """Rotations (K, 11, 3, 3), centres (K, 11, 3), read-only; each
        person's kept for the last ``_KEPT_KINEMATICS`` poses, and the last
        call's result (a search's bases repeat)."""
        last = self._kernel_cache.get("last kinematics")
        if last is not None and last[0] == poses.tobytes():
            return last[1]
        kept = self._kernel_cache.setdefault("kinematics", {})
        Rs, cs = [], []
        for i, pose in enumerate(poses):
            key = (i, pose.tobytes())
            got = kept.get(key)
            if got is None:
                kin = self._model(i).forward_kinematics(pose[None])
                got = (kin.rotations[0], kin.centers[0])
                if len(kept) >= _KEPT_KINEMATICS:
                    kept.pop(next(iter(kept)))
                kept[key] = got
            Rs.append(got[0])
            cs.append(got[1])
        out = (np.stack(Rs), np.stack(cs))
        for a in out:
            a.flags.writeable = False
        self._kernel_cache["last kinematics"] = (poses.tobytes(), out)
        return out

    def _part(self, person, part, R, c, cam):
        """Polygons (B, V, 2) and placements of one part for part -> world
        transforms R (B, 3, 3), c (B, 3)."""
        Rc, tc = _compose(cam.R, cam.t, R, c)
        out = self._outline(person, part).polygons(Rc, tc, cam)
        poly = out if isinstance(out, np.ndarray) else _pad_polygons(out)
        return poly, _Placed.of(self._surface(person, part), Rc, tc)

    def _front(self, ci, person, part, place, flat, h=None):
        """Depth (mm) of a part's front surface along the rays of pixels
        ``flat`` (``y W + x``) of camera ``ci``, of instance ``h[i]`` of
        ``place`` (instance 0 without ``h``)."""
        xn, yn = self._rays[ci][0][flat], self._rays[ci][1][flat]
        return self._surface(person, part).front(place, h, xn, yn)

    def _batched(self, method, items, *extra):
        """Run :class:`_Surface` ``method`` ('front' or 'before') on many
        ``(person, part, place, h, *arrays)`` items, one call per distinct
        surface (the result for a ray does not depend on its batch), with
        ``extra`` arguments appended: the list of per-item results."""
        by_surface = {}
        for i, item in enumerate(items):
            by_surface.setdefault(id(self._surface(*item[:2])), []).append(i)
        out = [None] * len(items)
        for members in by_surface.values():
            places, hs, cols, base = [], [], [], 0
            for i in members:
                place, h, *arrays = items[i][2:]
                places.append(place)
                hs.append(np.full(arrays[0].size, base, np.int64) if h is None else h + base)
                cols.append(arrays)
                base += place.zlo.size
            sizes = [a[0].size for a in cols]
            arrays = [np.concatenate(col) for col in zip(*cols)]
            surface = self._surface(*items[members[0]][:2])
            res = getattr(surface, method)(_Placed.concat(places), np.concatenate(hs), *arrays,
                                           *extra)
            for i, piece in zip(members, np.split(res, np.cumsum(sizes)[:-1])):
                out[i] = piece
        return out

    def _before(self, ci, person, part, place, flat, D, h=None):
        """:meth:`_Surface.before` for the rays of pixels ``flat`` (see
        :meth:`_front`)."""
        return self._surface(person, part).before(place, h, D, flat, self._rays[ci])

    # -- full views ------------------------------------------------------
    def render(self, poses, *, reuse: bool = True) -> list[SynthView]:
        """Synthesize every camera's view of K people.

        Parameters
        ----------
        poses : (K, 22) or (22,) float
            One pose per person (mm, degrees).
        reuse : bool, keyword-only
            Return the views of the last poses again when they are the same
            (a tracker's stages often leave the poses); False draws anew
            (benchmarks).

        Returns
        -------
        list of SynthView, one per camera (in camera order); their arrays
        are read-only.
        """
        poses = self._check_poses(poses)
        key = poses.tobytes()
        last = self._kernel_cache.get("last render")
        if reuse and last is not None and last[0] == key:
            return list(last[1])
        views = self._render(poses)
        for v in views:
            v.labels.flags.writeable = False
            v.part_boxes.flags.writeable = False
            for person in v.contours:
                for unit in person:
                    unit.flags.writeable = False
        self._kernel_cache["last render"] = (key, tuple(views))
        return views

    def _render(self, poses):
        R, c = self._kinematics(poses)
        views = [self._render_prepare(ci, cam, len(R), parts) for ci, (cam, parts)
                 in enumerate(zip(self._cams, self._rasterize_all(R, c)))]
        # Front depths of every part at its pixels that need one, all cameras at once.
        items, owners = [], []
        for ci, v in enumerate(views):
            xs, ys = self._rays[ci]
            for j, (g, _, _, flat) in enumerate(v.get("todo", ())):
                items.append((g // N_PARTS, g % N_PARTS, v["parts"][g].place, None, xs[flat],
                              ys[flat]))
                owners.append((ci, j))
        depths = [[] for _ in views]
        for (ci, _), z in zip(owners, self._batched("front", items)):
            depths[ci].append(z)
        return [self._render_finish(ci, cam, v, depths[ci])
                for ci, (cam, v) in enumerate(zip(self._cams, views))]

    def _rasterize_all(self, R, c, exclude=()):
        """Spans of every part instance not in ``exclude`` in every camera,
        the outlines of all instances of a shape computed together: per
        camera, a list over global part indices ``person * 11 + part`` of
        ``None`` (not drawn / off the image) or a :class:`_Raster` (box
        ``(x0, y0, x1, y1)`` inclusive)."""
        K = len(R)
        jobs = {}
        for ci in range(len(self._cams)):
            for i in range(K):
                for k in range(N_PARTS):
                    if i * N_PARTS + k not in exclude:
                        outline = self._outline(i, k)
                        jobs.setdefault(id(outline), (outline, []))[1].append((ci, i, k))
        out = [[None] * (K * N_PARTS) for _ in self._cams]
        for outline, inst in jobs.values():
            cams = [self._cams[ci] for ci, _, _ in inst]
            Rc, tc = _compose_rows(np.stack([cm.R for cm in cams]),
                                   np.stack([cm.t for cm in cams]),
                                   np.stack([R[i, k] for _, i, k in inst]),
                                   np.stack([c[i, k] for _, i, k in inst]))
            polys = outline.polygons(Rc, tc, _CamStack(cams))
            polys = polys if isinstance(polys, np.ndarray) else _pad_polygons(polys)
            places = _Placed.of(self._surface(*inst[0][1:]), Rc, tc)
            for b, (ci, i, k) in enumerate(inst):
                span = _spans_box(polys[b], cams[b].size)
                if span is None:
                    continue
                row0, cl, cr, box = span
                x0, y0, x1, y1 = box
                rows = slice(y0 - row0, y1 - row0 + 1)
                mask = _span_masks(cl[None, rows], cr[None, rows], np.array([x0]),
                                   x1 - x0 + 1)[0]
                out[ci][i * N_PARTS + k] = _Raster(row0, cl, cr, box, mask,
                                                   places.subset(slice(b, b + 1)))
        return out

    def _render_prepare(self, ci, cam, K, parts) -> dict:
        """Rasterize one camera's parts; find the pixels that need depths.

        Everything lives in one window over all parts + 1 px, in padded
        image coordinates (pixel ``(x, y)`` at ``[y + 1 - Y0, x + 1 - X0]``;
        the image border is marked ``outside``). Coverage is kept per
        (person, unit) group: ``cov`` (G, Rw, Cw)."""
        W, H = cam.size
        boxes = np.full((K * N_PARTS, 4), -1, np.int32)
        drawn = [g for g, p in enumerate(parts) if p is not None]
        for g in drawn:
            boxes[g] = parts[g].box
        v = dict(K=K, parts=parts, boxes=boxes, drawn=drawn)
        if not drawn:
            return v
        b = boxes[drawn]
        X0, Y0 = int(b[:, 0].min()), int(b[:, 1].min())
        X1, Y1 = int(b[:, 2].max()) + 2, int(b[:, 3].max()) + 2
        Rw, Cw = Y1 - Y0 + 1, X1 - X0 + 1
        outside = np.zeros((Rw, Cw), bool)
        ry, rx = np.arange(Y0, Y1 + 1), np.arange(X0, X1 + 1)
        outside[(ry == 0) | (ry == H + 1)] = True
        outside[:, (rx == 0) | (rx == W + 1)] = True
        group_of = {g: (g // N_PARTS) * N_UNITS + int(UNIT_INDEX_OF_PART[g % N_PARTS])
                    for g in drawn}
        groups = sorted(set(group_of.values()))
        gi_of = {grp: i for i, grp in enumerate(groups)}
        cov = np.zeros((len(groups), Rw, Cw), bool)
        cnt = np.zeros((Rw, Cw), np.uint8)
        lab = np.zeros((Rw, Cw), np.uint8)
        slices = {}
        for g in drawn:
            x0, y0, x1, y1 = parts[g].box
            sl = (slice(y0 + 1 - Y0, y1 + 2 - Y0), slice(x0 + 1 - X0, x1 + 2 - X0))
            slices[g] = sl
            m = parts[g].mask
            cov[gi_of[group_of[g]]][sl] |= m
            cnt[sl] += m
            lab[sl][m] = g + 1
        # Depth is needed where two parts cover a pixel (which one shows?)
        # and where a pixel borders another unit's coverage (which side of
        # the border is nearer?); one part alone shows without a depth.
        dil = cov.copy()
        dil[:, 1:] |= cov[:, :-1]
        dil[:, :-1] |= cov[:, 1:]
        dil[:, :, 1:] |= cov[:, :, :-1]
        dil[:, :, :-1] |= cov[:, :, 1:]
        need = (cnt >= 2) | ((cnt == 1) & (dil.sum(axis=0) >= 2))
        todo = []
        for g in drawn:
            sl = slices[g]
            rr, cc = np.nonzero(parts[g].mask & need[sl])
            if rr.size:
                rr += sl[0].start
                cc += sl[1].start
                todo.append((g, rr, cc, (rr + Y0 - 1) * W + (cc + X0 - 1)))
        v.update(X0=X0, Y0=Y0, X1=X1, Y1=Y1, outside=outside, group_of=group_of, groups=groups,
                 gi_of=gi_of, cov=cov, lab=lab, slices=slices, todo=todo)
        return v

    def _render_finish(self, ci, cam, v, depths) -> SynthView:
        """Labels and contours of one camera from :meth:`_render_prepare`
        and the front depths of its ``todo`` pixels."""
        W, H = cam.size
        K, parts, boxes, drawn = v["K"], v["parts"], v["boxes"], v["drawn"]
        labels = np.zeros((H, W), np.uint8)
        if not drawn:
            empty = tuple(np.zeros((0, 2), np.int32) for _ in range(N_UNITS))
            labels.setflags(write=False)
            return SynthView(cam.name, labels, (empty,) * K, boxes.reshape(K, N_PARTS, 4))
        X0, Y0, X1, Y1 = v["X0"], v["Y0"], v["X1"], v["Y1"]
        cov, lab, slices, gi_of, group_of = v["cov"], v["lab"], v["slices"], v["gi_of"], v[
            "group_of"]
        G, Rw, Cw = cov.shape
        # The nearest part where several cover a pixel; per-group depths.
        zbest = np.full((Rw, Cw), np.inf)
        unit_z = np.full((G, Rw, Cw), np.inf)
        for (g, rr, cc, _), z in zip(v["todo"], depths):
            better = z < zbest[rr, cc]
            zbest[rr[better], cc[better]] = z[better]
            lab[rr[better], cc[better]] = g + 1
            uz = unit_z[gi_of[group_of[g]]]
            uz[rr, cc] = np.minimum(uz[rr, cc], z)
        iy0, ix0 = max(Y0 - 1, 0), max(X0 - 1, 0)
        iy1, ix1 = min(Y1 - 1, H - 1), min(X1 - 1, W - 1)
        labels[iy0:iy1 + 1, ix0:ix1 + 1] = lab[iy0 + 1 - Y0:iy1 + 2 - Y0,
                                               ix0 + 1 - X0:ix1 + 2 - X0]
        # Contours of every group at once: a stack of G windows.
        count = cov.sum(axis=0, dtype=np.uint8)
        code = (cov.view(np.uint8) | ((count > cov).view(np.uint8) << 1)
                | (v["outside"].view(np.uint8) << 2))
        per = Rw * Cw
        memo = [None, None]

        def where(idx):
            if memo[0] is idx:
                return memo[1]
            h = idx // per
            rem = idx - h * per
            r = rem // Cw
            out = h, r, rem - r * Cw
            memo[0], memo[1] = idx, out
            return out

        def d_oth(idx):
            h, r, cc = where(idx)
            z = unit_z[:, r, cc]
            z[h, np.arange(idx.size)] = np.inf
            return z.min(axis=0)

        def before(idx, D):
            h, r, cc = where(idx)
            items, sels = [], []
            for g in drawn:
                sl = slices[g]
                rr, cq = r - sl[0].start, cc - sl[1].start
                mh, mw = parts[g].mask.shape
                sel = np.flatnonzero((h == gi_of[group_of[g]]) & (rr >= 0) & (rr < mh)
                                     & (cq >= 0) & (cq < mw))
                sel = sel[parts[g].mask[rr[sel], cq[sel]]]
                if sel.size:
                    flat = (r[sel] + Y0 - 1) * W + (cc[sel] + X0 - 1)
                    items.append((g // N_PARTS, g % N_PARTS, parts[g].place, None, D[sel],
                                  flat))
                    sels.append(sel)
            res = np.zeros(idx.size, bool)
            for sel, hit in zip(sels, self._batched("before", items, self._rays[ci])):
                res[sel] |= hit
            return res

        edge = _unit_contours(cov, code, d_oth, before)
        h, r, cc = where(edge)
        pts = np.stack([cc + (X0 - 1), r + (Y0 - 1)], axis=1).astype(np.int32)
        bounds = np.searchsorted(h, np.arange(G + 1))
        by_group = {grp: pts[bounds[i]:bounds[i + 1]] for grp, i in gi_of.items()}
        contours = []
        for i in range(K):
            per_unit = []
            for u in range(N_UNITS):
                p = by_group.get(i * N_UNITS + u, np.zeros((0, 2), np.int32))
                p.setflags(write=False)
                per_unit.append(p)
            contours.append(tuple(per_unit))
        labels.setflags(write=False)
        return SynthView(cam.name, labels, tuple(contours), boxes.reshape(K, N_PARTS, 4))

    # -- one unit changed ------------------------------------------------
    def render_changed(self, base_poses, person: int, unit, hypotheses) -> list[ChangedView]:
        """Occluding contours of one unit for many hypotheses of its pose.

        Everything that does not move is drawn once per base (and cached):
        the other people and the person's other parts, as one coverage
        image per camera, with their per-pixel depth computed on demand and
        kept. Per hypothesis and camera only the moved parts are outlined,
        rasterized and depth-tested, vectorized over the batch.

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
        (views,) = self.render_changed_units(base_poses, person, unit, hypotheses).values()
        return views

    def render_changed_units(self, base_poses, person: int, unit, hypotheses, units=None) -> dict:
        """:meth:`render_changed` with the contours of several units.

        With ``unit = "torso_head"`` every part of the person moves, and the
        contours of any of the person's units can be drawn from the same
        rasterization (e.g. the arms when the torso twists); for a limb,
        only that limb's.

        Parameters
        ----------
        base_poses, person, unit, hypotheses
            As :meth:`render_changed`.
        units : sequence of int or str, optional
            Units whose contours to return (default: ``unit`` alone).

        Returns
        -------
        dict of int to list of ChangedView
            Unit index to one ChangedView per camera.
        """
        base, unit, moved, units, hyp = self._unit_request(base_poses, person, unit, hypotheses,
                                                           (unit,) if units is None else units)
        prep = self._prepare_base(base, person, moved)
        kin = self._model(person).forward_kinematics(hyp)
        per_camera = [self._changed_camera(ci, cam, pc, person, units, moved, kin)
                      for ci, (cam, pc) in enumerate(zip(self._cams, prep))]
        return {u: [views[i] for views in per_camera] for i, u in enumerate(units)}

    def _unit_request(self, base_poses, person, unit, hypotheses, units):
        """Checked arguments of :meth:`render_changed_units` and
        :meth:`render_whole`: base poses (K, 22), the unit index, the parts
        it moves, the unit indices of ``units`` and the hypotheses (N, 22)."""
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
            fixed = _UNIT_FIXED[unit]
            if np.any(hyp[:, fixed] != base[person, fixed]):
                raise HiatrackError(f"synthesis: hypotheses for {UNIT_NAMES[unit]} change "
                                    "parameters outside that unit")
            moved = UNIT_PARTS[unit]
        else:
            moved = tuple(range(N_PARTS))
        units = tuple(UNIT_NAMES.index(u) if isinstance(u, str) else int(u) for u in units)
        moved_units = {int(UNIT_INDEX_OF_PART[k]) for k in moved}
        if not units or any(u not in moved_units for u in units):
            raise HiatrackError(f"synthesis: contours of {units} asked for hypotheses of "
                                f"{UNIT_NAMES[unit]}; only units that move can be drawn")
        return base, unit, moved, units, hyp

    def render_whole(self, base_poses, person: int, hypotheses, units=None, *,
                     unit=0) -> dict:
        """Contours of a person's units for many hypotheses of one of its
        units, every part redrawn per hypothesis, compiled.

        The same contours as :meth:`render_changed_units` (but for pixels
        where two surfaces cross within ``1e-3`` mm of the ray:
        :mod:`hiatrack.render._kernels`): every part of every person drawn
        into one z-buffer per hypothesis and camera by numba; the outlines
        of the parts that do not move are computed once. Without numba, or
        with more than 5 people, it is :meth:`render_changed_units`.

        Parameters
        ----------
        base_poses : (K, 22) float
            Everybody's poses (``person``'s is replaced by each hypothesis).
        person : int
        hypotheses : (N, 22) float
        units : sequence of int or str, optional
            Units whose contours to return (default all five with ``unit``
            the torso, else ``unit`` alone).
        unit : int or str, keyword-only
            The unit the hypotheses move (default ``"torso_head"``: the
            whole person); a limb's hypotheses may change only its
            parameters.

        Returns
        -------
        dict of int to list of ChangedView
            Unit index to one ChangedView per camera.
        """
        if units is None:
            whole = unit == 0 or unit == UNIT_NAMES[0]
            units = tuple(range(N_UNITS)) if whole else (unit,)
        got = self.whole_points(base_poses, person, hypotheses, units, unit=unit)
        if got is None:
            return self.render_changed_units(base_poses, person, unit, hypotheses, units=units)
        xy, offsets, units = got
        out = {u: [] for u in units}
        for ci, cam in enumerate(self._cams):
            for k, u in enumerate(units):
                at = offsets[ci, k]
                out[u].append(ChangedView(cam.name, tuple(cam.size), xy[at[0]:at[-1]],
                                          at - at[0]))
        return out

    def whole_points(self, base_poses, person: int, hypotheses, units, *, unit=0):
        """:meth:`render_whole`'s contour pixels, not split into views.

        Parameters
        ----------
        base_poses, person, hypotheses, unit
            As :meth:`render_whole`.
        units : sequence of int or str
            Units whose contours to return.

        Returns
        -------
        (xy, offsets, units) or None
            ``xy`` (N, 2) int32 pixels ``(x, y)``; ``offsets`` (n_cam, U,
            B + 1) int64: ``xy[offsets[c, k, h]:offsets[c, k, h + 1]]`` are
            unit ``units[k]``'s pixels of hypothesis ``h`` in camera ``c``,
            in row-major order; ``units`` the unit indices. None without
            numba, or with more than 5 people
            (:meth:`render_changed_units` then).
        """
        kern = compiled_kernels()
        if kern is None:
            return None
        base, unit, moved, units, hyp = self._unit_request(base_poses, person, unit, hypotheses,
                                                           units)
        K = len(base)
        if K * N_PARTS > 63:
            return None
        B, P = len(hyp), K * N_PARTS
        # A limb's hypotheses move only that limb's parts.
        kin = self._model(person).forward_kinematics(hyp, limbs=None if unit == 0 else (unit - 1,))
        mv, still, want, groups = self._whole_request(K, person, moved, units)
        # The moving parts (in the order of ``mv``) and the still ones,
        # which the kernel takes once for every hypothesis (kept by the
        # base's parameters that place them).
        Rm = np.ascontiguousarray(kin.rotations[:, list(moved)])
        cm = np.ascontiguousarray(kin.centers[:, list(moved)])
        n_cam = len(self._cams)
        bases = self._kernel_cache.setdefault("still by base", {})
        key = (_without_unit(base, person, unit).tobytes(), person, unit)
        got = bases.get(key)
        if got is None:
            R, c = self._kinematics(base)
            got = self._still_inputs(R.reshape(P, 3, 3)[still], c.reshape(P, 3)[still], still)
            if len(bases) >= _STILL_SETS:
                bases.pop(next(iter(bases)))
            bases[key] = got
        s_poly, s_place = got
        surf, group = self._whole_static(K)
        sizes = {cam.size for cam in self._cams}
        if len(sizes) == 1:     # everything in one compiled call
            W, H = self._cams[0].size
            xn, yn = self._all_rays()
            kinds, rows, tables = self._outline_tables(K)
            xy, offsets = kern.whole_batch(*self._camera_rows_all(), NEAR_MM, Rm, cm, mv,
                                           kinds[mv], rows[mv], *tables, s_poly, s_place, still,
                                           surf, group, want, W, H, xn, yn, groups)
            return xy, offsets, units
        # Cameras of several image sizes: one z-buffer call per camera.
        jobs = self._whole_inputs(Rm, cm, mv)
        V = max(poly.shape[3] for _, poly, _ in jobs)
        polys = np.empty((n_cam, B, len(mv), V, 2))
        places = np.empty((n_cam, B, len(mv), 12))
        for index, poly, place in jobs:
            kern.put_parts(polys, places, np.searchsorted(mv, index), poly, place)
        runs = [[ci] for ci in range(n_cam)]
        parts = []
        for cams in runs:
            W, H = self._cams[cams[0]].size
            key = ("rays", tuple(cams))
            if key not in self._kernel_cache:
                self._kernel_cache[key] = tuple(np.stack([self._rays[ci][i] for ci in cams])
                                              for i in (0, 1))
            xn, yn = self._kernel_cache[key]
            sel = slice(None) if len(cams) == n_cam else cams
            pts, counts = kern.whole_contours(polys[sel], places[sel], mv, s_poly[sel],
                                              s_place[sel], still, surf, group, want, W, H, xn, yn)
            parts.append(kern.split_groups(pts, counts, groups))
        # Their pixels one after the other.
        shift = np.cumsum([0] + [len(xy) for xy, _ in parts[:-1]])
        return (np.concatenate([xy for xy, _ in parts]),
                np.concatenate([off + at for (_, off), at in zip(parts, shift)]), units)

    def _whole_request(self, K, person, moved, units):
        """The global indices of the moving parts (ascending) and of the
        still ones, the wanted groups as a mask (K * 5,) and as indices."""
        key = ("request", K, person, tuple(moved), tuple(units))
        if key not in self._kernel_cache:
            mv = np.array([person * N_PARTS + k for k in moved], np.int64)
            still = np.array([g for g in range(K * N_PARTS) if g not in set(mv.tolist())],
                             np.int64)
            groups = np.array([person * N_UNITS + u for u in units], np.int64)
            want = np.zeros(K * N_UNITS, bool)
            want[groups] = True
            self._kernel_cache[key] = (mv, still, want, groups)
        return self._kernel_cache[key]

    def _all_rays(self):
        """Every camera's undistorted normalized pixel centres, stacked
        (n_cam, H W) twice (cameras of one image size)."""
        key = ("rays", tuple(range(len(self._cams))))
        if key not in self._kernel_cache:
            self._kernel_cache[key] = tuple(np.stack([r[i] for r in self._rays]) for i in (0, 1))
        return self._kernel_cache[key]

    def _camera_rows_all(self):
        """``whole_batch``'s camera arguments: rotations, translations,
        intrinsics (n_cam, 4), distortion (n_cam, 12), whether any is
        distorted."""
        if "camera rows all" not in self._kernel_cache:
            stack = _CamStack(self._cams)
            self._kernel_cache["camera rows all"] = (*self._camera_stack(),
                                                     np.ascontiguousarray(stack.Kp),
                                                     np.ascontiguousarray(stack.Dp),
                                                     bool(stack.distorted))
        return self._kernel_cache["camera rows all"]

    def _outline_tables(self, K):
        """Each of K people's parts' outline kind (0 revolution, 1 hull) and
        row of its kind's tables (K*11,), and the tables stacked
        (``whole_batch``'s ``rev_*`` and ``h_*`` arguments)."""
        key = ("outline tables", K)
        if key not in self._kernel_cache:
            kern = compiled_kernels()
            revs, hulls, kinds, rows = [], [], [], []
            for g in range(K * N_PARTS):
                o = self._outline(g // N_PARTS, g % N_PARTS)
                own = revs if isinstance(o, _RevolutionOutline) else hulls
                if not any(o is x for x in own):
                    own.append(o)
                kinds.append(0 if own is revs else 1)
                rows.append(next(i for i, x in enumerate(own) if x is o))
            hull_tables = [o.tables(kern) for o in hulls]
            n_t, n_s = (len(revs[0].z), len(revs[0].cheb)) if revs else (2, 2)
            rev = (np.array([o.z for o in revs]).reshape(-1, n_t),
                   np.array([o.rho for o in revs]).reshape(-1, n_t),
                   np.array([o.drho for o in revs]).reshape(-1, n_t),
                   np.array([o.cheb for o in revs]).reshape(-1, n_s))
            if hulls:
                h0 = hulls[0]
                hull = (np.array([o._shape_row for o in hulls]), h0.u, h0.v,
                        np.array([o.s for o in hulls]), np.array([o.N for o in hulls]),
                        np.array([o._grid for o in hulls]),
                        *(np.array([t[i] for t in hull_tables], np.float64) for i in range(4)))
            else:
                n_u, n_v = self._hull_grid
                hull = (np.empty((0, 8)), np.zeros(n_u), np.zeros(n_v), np.empty((0, n_u, n_v)),
                        np.empty((0, n_u, n_v, 3)), np.empty((0, 1, 3)), np.empty((0, 2, n_u)),
                        np.empty((0, 2, n_v)), np.empty((0, 3, n_u, n_v)), np.empty(0))
            tables = tuple(np.ascontiguousarray(a, np.float64) for a in rev + hull)
            self._kernel_cache[key] = (np.array(kinds, np.int64), np.array(rows, np.int64),
                                       tables)
        return self._kernel_cache[key]

    def _whole_static(self, K):
        """Surface rows (K*11, 12) and groups ``person * 5 + unit`` (K*11,)
        of every part of K people (:func:`hiatrack.render._kernels.whole_contours`)."""
        key = ("whole", K)
        if key not in self._kernel_cache:
            rows, group = [], []
            for i in range(K):
                for k in range(N_PARTS):
                    rows.append(self._surface(i, k).row)
                    group.append(i * N_UNITS + int(UNIT_INDEX_OF_PART[k]))
            self._kernel_cache[key] = (np.array(rows, np.float64), np.array(group, np.int64))
        return self._kernel_cache[key]

    def _still_inputs(self, R, c, parts):
        """Polygons (n_cam, M, V, 2) and placements (n_cam, M, 12) of parts
        that do not move (R (M, 3, 3), c (M, 3); ``parts`` (M,) their
        global indices), as :meth:`_whole_inputs` computes them, each
        polygon padded by repeating its last vertex; the outlines of the
        last ``_STILL_OUTLINES`` (part, placement) pairs kept (a search's
        successive parents share most parts' placements)."""
        n_cam = len(self._cams)
        if not len(parts):
            return np.empty((n_cam, 0, 1, 2)), np.empty((n_cam, 0, 12))
        cache = self._kernel_cache.setdefault("still", {})
        keys = [(int(g), R[j].tobytes(), c[j].tobytes()) for j, g in enumerate(parts)]
        got = [cache.get(key) for key in keys]
        todo = [j for j, one in enumerate(got) if one is None]
        if todo:
            at = {int(parts[j]): j for j in todo}
            for index, poly, place in self._whole_inputs(R[todo][None], c[todo][None],
                                                         parts[todo]):
                for i, g in enumerate(index):
                    j = at[int(g)]
                    got[j] = (poly[:, 0, i], place[:, 0, i])
                    if len(cache) >= _STILL_OUTLINES:
                        cache.pop(next(iter(cache)))
                    cache[keys[j]] = got[j]
        V = max(poly.shape[1] for poly, _ in got)
        polys = np.empty((n_cam, len(got), V, 2))
        for j, (poly, _) in enumerate(got):
            polys[:, j, :poly.shape[1]] = poly
            polys[:, j, poly.shape[1]:] = poly[:, -1:]
        return polys, np.stack([place for _, place in got], axis=1)

    def _whole_inputs(self, R, c, parts):
        """Polygons and placements of part instances, as a list of jobs
        ``(index, polys, places)``: global parts ``parts`` (M,) (``person *
        11 + part``) with part -> world transforms R (B, M, 3, 3), c (B, M,
        3); the outlines of all instances of a shape computed together, one
        job each: ``index`` (M',) int64 its parts (of ``parts``), ``polys``
        (n_cam, B, M', V, 2) and ``places`` (n_cam, B, M', 12) (compiled
        kernels only)."""
        B = R.shape[0]
        n_cam = len(self._cams)
        jobs = {}
        for j, g in enumerate(parts):
            outline = self._outline(int(g) // N_PARTS, int(g) % N_PARTS)
            jobs.setdefault(id(outline), (outline, []))[1].append(j)
        kern = compiled_kernels()
        R_cam, t_cam = self._camera_stack()
        out = []
        for outline, members in jobs.values():
            m = np.array(members)
            n = B * len(m)
            # _compose_rows and _camera_in_part of every camera and instance
            Rc, tc, place = kern.camera_placements(R_cam, t_cam,
                                                   np.ascontiguousarray(R[:, m].reshape(-1, 3, 3)),
                                                   np.ascontiguousarray(c[:, m].reshape(-1, 3)))
            poly = outline.polygons(Rc, tc, self._projections(n))
            poly = poly if isinstance(poly, np.ndarray) else _pad_polygons(poly)
            out.append((np.asarray(parts, np.int64)[m], poly.reshape(n_cam, B, len(m), -1, 2),
                        place.reshape(n_cam, B, len(m), 12)))
        return out

    def _camera_stack(self):
        """Every camera's rotation (n_cam, 3, 3) and translation (n_cam, 3)."""
        if "cameras" not in self._kernel_cache:
            self._kernel_cache["cameras"] = (np.stack([cm.R for cm in self._cams]),
                                             np.stack([cm.t for cm in self._cams]))
        return self._kernel_cache["cameras"]

    def _projections(self, n) -> _CamStack:
        """Every camera's projection repeated n times (n_cam n rows)."""
        key = ("camera rows", n)
        if key not in self._kernel_cache:
            self._kernel_cache[key] = _CamStack([cm for cm in self._cams for _ in range(n)])
        return self._kernel_cache[key]

    def _prepare_base(self, base, person, moved):
        """Per camera: the coverage of everything that does not move
        (``cover``: 0 background, 2 covered, 4 outside the image, with a
        1-pixel border), its rasterized parts, and the per-pixel depth of its
        nearest surface (``depth``, (H W,) float64, NaN until computed)."""
        # The moved parts are not drawn: their parameters do not matter.
        unit = 0 if len(moved) == N_PARTS else int(UNIT_INDEX_OF_PART[moved[0]])
        key = (_without_unit(base, person, unit).tobytes(), person, moved)
        hit = self._base_cache.get(key)
        if hit is not None:
            return hit
        R, c = self._kinematics(base)
        exclude = {person * N_PARTS + k for k in moved}
        # Rasters of parts are kept by their placement: successive bases of a
        # search share most parts.
        K = len(base)
        rasters, missing = {}, []
        for g in range(K * N_PARTS):
            if g in exclude:
                continue
            i, k = divmod(g, N_PARTS)
            pkey = (i, k, R[i, k].tobytes(), c[i, k].tobytes())
            got = self._raster_cache.get(pkey)
            if got is None:
                missing.append((g, pkey))
            else:
                rasters[g] = got
        if missing:
            todo = {g for g, _ in missing}
            fresh = self._rasterize_all(R, c, set(range(K * N_PARTS)) - todo)
            if len(self._raster_cache) > 4096:
                self._raster_cache.clear()
            for g, pkey in missing:
                rasters[g] = self._raster_cache[pkey] = [fresh[ci][g]
                                                         for ci in range(len(self._cams))]
        all_parts = [[rasters[g][ci] if g in rasters else None for g in range(K * N_PARTS)]
                     for ci in range(len(self._cams))]
        prep = []
        for cam, parts in zip(self._cams, all_parts):
            W, H = cam.size
            cover = np.full((H + 2, W + 2), 4, np.uint8)
            cover[1:-1, 1:-1] = 0
            drawn = []
            for g, p in enumerate(parts):
                if p is None:
                    continue
                x0, y0, x1, y1 = p.box
                cover[y0 + 1:y1 + 2, x0 + 1:x1 + 2][p.mask] = 2
                drawn.append((g, p))
            prep.append(dict(cover=cover, parts=drawn, depth=np.full(W * H, np.nan)))
        if len(self._base_cache) >= 16:
            self._base_cache.pop(next(iter(self._base_cache)))
        self._base_cache[key] = prep
        return prep

    def _base_depth(self, ci, pc, flat):
        """Depth (mm) of the nearest base surface at pixels ``flat`` (``y W +
        x``; inf where no base part covers), computed once per pixel."""
        D = pc["depth"][flat]
        todo = np.isnan(D)
        if not todo.any():
            return D
        u = np.unique(flat[todo])
        W = self._cams[ci].size[0]
        y, x = np.divmod(u, W)
        z = np.full(u.size, np.inf)
        xs, ys = self._rays[ci]
        items, sels = [], []
        for g, p in pc["parts"]:
            r = y - p.row0
            ok = (r >= 0) & (r < p.cl.size)
            r = np.where(ok, r, 0)
            sel = np.flatnonzero(ok & (p.cl[r] <= x) & (x <= p.cr[r]))
            if sel.size:
                items.append((g // N_PARTS, g % N_PARTS, p.place, None, xs[u[sel]], ys[u[sel]]))
                sels.append(sel)
        for sel, zg in zip(sels, self._batched("front", items)):
            z[sel] = np.minimum(z[sel], zg)
        pc["depth"][u] = z
        return pc["depth"][flat]

    def _changed_camera(self, ci, cam, pc, person, units, moved, kin) -> list[ChangedView]:
        W, H = cam.size
        polys, places = [], []
        for k in moved:
            poly, place = self._part(person, k, kin.rotations[:, k], kin.centers[:, k], cam)
            polys.append(poly)
            places.append(place)
        # Window of each hypothesis: bounding box of its moved parts + 1 px.
        # (Polygons behind the camera are all NaN, which fmin/fmax skip.)
        allp = np.ascontiguousarray(np.concatenate(polys, axis=1).transpose(0, 2, 1))
        lo = np.floor(np.fmin.reduce(allp, axis=2))
        hi = np.ceil(np.fmax.reduce(allp, axis=2))
        finite = np.all(np.isfinite(lo) & np.isfinite(hi), axis=1)
        x_lo = np.clip(np.where(finite, lo[:, 0], 0), 0, W - 1).astype(np.int64) - 1
        x_hi = np.clip(np.where(finite, hi[:, 0], 0), 0, W - 1).astype(np.int64) + 1
        y_lo = np.clip(np.where(finite, lo[:, 1], 0), 0, H - 1).astype(np.int64) - 1
        y_hi = np.clip(np.where(finite, hi[:, 1], 0), 0, H - 1).astype(np.int64) + 1
        # Hypotheses in consecutive chunks whose stacks of common windows
        # stay small (cache-sized temporaries; a window fits its chunk).
        rows, cols = y_hi - y_lo + 1, x_hi - x_lo + 1
        points, counts = [[] for _ in units], [[] for _ in units]
        start, N = 0, len(x_lo)
        while start < N:
            stop, R_, C_ = start + 1, rows[start], cols[start]
            while stop < N:
                R2, C2 = max(R_, rows[stop]), max(C_, cols[stop])
                if (stop + 1 - start) * R2 * C2 > _STACK_ELEMENTS:
                    break
                R_, C_, stop = R2, C2, stop + 1
            sl = slice(start, stop)
            chunk = self._changed_chunk(
                ci, cam, pc, person, units, moved, [p[sl] for p in polys],
                [p.subset(sl) for p in places], int(R_), int(C_), y_lo[sl], x_lo[sl])
            for i, (pts, cnt) in enumerate(chunk):
                points[i].append(pts)
                counts[i].append(cnt)
            start = stop
        views = []
        for i in range(len(units)):
            offsets = np.zeros(N + 1, np.int64)
            np.cumsum(np.concatenate(counts[i]), out=offsets[1:])
            views.append(ChangedView(cam.name, (W, H), np.concatenate(points[i]), offsets))
        return views

    def _changed_chunk(self, ci, cam, pc, person, units, moved, polys, places, Rn, Cn, y_lo,
                       x_lo):
        """Per unit of ``units``: contour pixels (M, 2) int32 and counts per
        hypothesis of one chunk of hypotheses, in a stack of (Rn, Cn) windows
        placed at (x_lo, y_lo) (or inward, at the image's far edges)."""
        W, H = cam.size
        r0 = np.minimum(y_lo, H + 1 - Rn)
        c0 = np.minimum(x_lo, W + 1 - Cn)
        from numpy.lib.stride_tricks import sliding_window_view

        # Base coverage code: 0 background, 2 covered, 4 outside the image.
        base_code = sliding_window_view(pc["cover"], (Rn, Cn))[r0 + 1, c0 + 1]  # (N, Rn, Cn)
        square = [_span_masks_fast(*polygon_spans(polys[j], r0, Rn, cam.size), c0, Cn)
                  for j in range(len(moved))]
        masks = [m.reshape(-1) for m in square]
        corner = r0 * W + c0        # image index of each window's (0, 0)
        return [self._chunk_unit_contours(ci, pc, person, unit, moved, places, square, masks,
                                          base_code, r0, c0, Rn, Cn, corner, W)
                for unit in units]

    def _chunk_unit_contours(self, ci, pc, person, unit, moved, places, square, masks, base_code,
                             r0, c0, Rn, Cn, corner, W):
        """Contours of one unit in a chunk (see :meth:`_changed_chunk`)."""
        # Where base parts cover, when moved parts of other units share bit 1.
        flat_base = ((base_code == 2).reshape(-1) if len(moved) > len(UNIT_PARTS[unit])
                     else None)
        code = base_code.copy()
        own = None
        for j, k in enumerate(moved):
            m = square[j]
            if UNIT_INDEX_OF_PART[k] == unit:
                own = m.copy() if own is None else np.logical_or(own, m, out=own)
            else:
                code |= m.view(np.uint8) << 1
        code |= own.view(np.uint8)
        own_parts = [j for j, k in enumerate(moved) if UNIT_INDEX_OF_PART[k] == unit]
        oth_parts = [j for j, k in enumerate(moved) if UNIT_INDEX_OF_PART[k] != unit]
        per = Rn * Cn
        memo = [None, None]

        def pixels(idx):
            if memo[0] is idx:
                return memo[1]
            h = idx // per
            rem = idx - h * per
            out = h, corner[h] + rem + (rem // Cn) * (W - Cn)
            memo[0], memo[1] = idx, out
            return out

        def d_oth(idx):
            h, flat = pixels(idx)
            D = np.full(idx.size, np.inf)
            covered = (code.reshape(-1)[idx] & 2) != 0 if flat_base is None else flat_base[idx]
            sel = np.flatnonzero(covered)
            if sel.size:
                D[sel] = self._base_depth(ci, pc, flat[sel])
            for j in oth_parts:
                sel = np.flatnonzero(masks[j][idx])
                if sel.size:
                    z = self._front(ci, person, moved[j], places[j], flat[sel], h[sel])
                    D[sel] = np.minimum(D[sel], z)
            return D

        def before(idx, D):
            h, flat = pixels(idx)
            res = np.zeros(idx.size, bool)
            for j in own_parts:
                sel = np.flatnonzero(masks[j][idx] & ~res)
                if sel.size:
                    res[sel] = self._before(ci, person, moved[j], places[j], flat[sel], D[sel],
                                            h[sel])
            return res

        edge = _unit_contours(own, code, d_oth, before)
        h = edge // per
        rem = edge - h * per
        r = rem // Cn
        points = np.stack([c0[h] + (rem - r * Cn), r0[h] + r], axis=1).astype(np.int32)
        return points, np.bincount(h, minlength=len(r0))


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
    kern = compiled_kernels()
    if kern is not None:    # the same spans, compiled
        cl, cr = kern.polygon_row_spans(np.ascontiguousarray(poly, np.float64), y_lo,
                                        y_hi - y_lo + 1, W, H)
    else:
        cl, cr = polygon_spans(poly[None], np.array([y_lo]), y_hi - y_lo + 1, size)
        cl, cr = cl[0], cr[0]
    filled = cl <= cr
    if not np.any(filled):
        return None
    rows = np.flatnonzero(filled)
    box = (int(cl[filled].min()), y_lo + int(rows[0]), int(cr[filled].max()),
           y_lo + int(rows[-1]))
    return y_lo, cl, cr, box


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
