"""Tapered super-quadrics, eq. 3.5–3.6 of the dissertation (after Metaxas [65]).

A part's own frame has its centre at the origin and its long axis along z;
``e = a (a1 C_u^ε1 C_v^ε2, a2 C_u^ε1 S_v^ε2, a3 S_u^ε1)`` for
``u ∈ [-π/2, π/2]``, ``v ∈ [-π, π]`` (eq. 3.5), with the linear taper
``s = ((t1 e3 / (a a3) + 1) e1, (t2 e3 / (a a3) + 1) e2, e3)`` (eq. 3.6):
``t > 0`` widens the part towards +z. Lengths in mm.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

from hiatrack.errors import HiatrackError

#: The parameter names of S_k (eq. 3.7), in order.
PARAMETER_NAMES = ("a", "a1", "a2", "a3", "e1", "e2", "t1", "t2")


def signed_power(x, e):
    """``sign(x) |x|^e``, the S/C functions of eq. 3.5."""
    return np.sign(x) * np.abs(x) ** e


@dataclasses.dataclass(frozen=True)
class SuperQuadric:
    """One tapered super-quadric ``S_k = (a, a1, a2, a3, e1, e2, t1, t2)``.

    Attributes
    ----------
    a : float
        Scale, > 0.
    a1, a2, a3 : float
        Semi-axes along x, y, z before scaling by ``a`` (mm when ``a = 1``), > 0.
    e1, e2 : float
        Squareness along z (``e1``) and around it (``e2``), in (0, 2]:
        1 round, → 0 square, 2 a diamond. Up to 2 the untapered solid is convex.
    t1, t2 : float
        Linear taper along x and y, in [-1, 1].
    """

    a: float
    a1: float
    a2: float
    a3: float
    e1: float
    e2: float
    t1: float = 0.0
    t2: float = 0.0

    def __post_init__(self):
        for name in PARAMETER_NAMES:
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, numbers.Real)
                    or not math.isfinite(value)):
                raise HiatrackError(f"super-quadric parameter {name} must be a finite number, "
                                    f"got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("a", "a1", "a2", "a3"):
            if getattr(self, name) <= 0:
                raise HiatrackError(f"super-quadric parameter {name} must be > 0")
        for name in ("e1", "e2"):
            if not 0.0 < getattr(self, name) <= 2.0:
                raise HiatrackError(f"super-quadric parameter {name} must be in (0, 2]")
        for name in ("t1", "t2"):
            if not -1.0 <= getattr(self, name) <= 1.0:
                raise HiatrackError(f"super-quadric parameter {name} must be in [-1, 1]")

    @classmethod
    def from_dict(cls, values: dict, *, source: str = "super-quadric") -> SuperQuadric:
        unknown = sorted(set(values) - set(PARAMETER_NAMES))
        missing = [n for n in PARAMETER_NAMES[:6] if n not in values]
        if unknown:
            raise HiatrackError(f"{source}: unknown key(s) {', '.join(unknown)}")
        if missing:
            raise HiatrackError(f"{source}: missing key(s) {', '.join(missing)}")
        try:
            return cls(**values)
        except HiatrackError as exc:
            raise HiatrackError(f"{source}: {exc}") from None

    def to_dict(self) -> dict:
        return {name: getattr(self, name) for name in PARAMETER_NAMES}

    @property
    def half_length(self) -> float:
        """Half the extent along z, ``a a3`` (mm)."""
        return self.a * self.a3

    @property
    def bounding_half_extent(self) -> np.ndarray:
        """(3,) half extents of an axis-aligned box holding the part (mm)."""
        return np.array([self.a * self.a1 * (1 + abs(self.t1)),
                         self.a * self.a2 * (1 + abs(self.t2)), self.a * self.a3])

    def surface(self, u, v) -> np.ndarray:
        """Surface points ``s(u, v)`` of eq. 3.5–3.6.

        Parameters
        ----------
        u : (*,) float, radians in [-π/2, π/2]
            Latitude (along z).
        v : (*,) float, radians in [-π, π]
            Longitude (around z); broadcast against ``u``.

        Returns
        -------
        points_part : (*, 3) float64, mm, the part's own frame
        """
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        cu = signed_power(np.cos(u), self.e1)
        e3 = self.a * self.a3 * signed_power(np.sin(u), self.e1)
        e1 = self.a * self.a1 * cu * signed_power(np.cos(v), self.e2)
        e2 = self.a * self.a2 * cu * signed_power(np.sin(v), self.e2)
        z = e3 / (self.a * self.a3)
        return np.stack([(self.t1 * z + 1.0) * e1, (self.t2 * z + 1.0) * e2, e3], axis=-1)

    def grid(self, n_u: int, n_v: int) -> np.ndarray:
        """Surface points on a (u, v) grid without duplicates: ``n_u - 2``
        rings of ``n_v`` points between the poles, plus the two poles.

        Returns
        -------
        points_part : (2 + (n_u - 2) * n_v, 3) float64, mm
            South pole first, then the rings from south to north (each ring
            at ``v = -π + 2π j / n_v``), then the north pole.
        """
        if n_u < 3 or n_v < 3:
            raise ValueError("grid needs n_u >= 3 and n_v >= 3")
        u = np.linspace(-np.pi / 2, np.pi / 2, n_u)[1:-1]
        v = -np.pi + 2 * np.pi * np.arange(n_v) / n_v
        rings = self.surface(u[:, None], v[None, :]).reshape(-1, 3)
        # Exactly on the axis: cos(π/2) is 6e-17, whose power e1 is not small.
        poles = np.array([[0.0, 0.0, -self.a * self.a3], [0.0, 0.0, self.a * self.a3]])
        return np.concatenate([poles[:1], rings, poles[1:]])

    def inside_outside(self, points_part: np.ndarray) -> np.ndarray:
        """The inside–outside function ``F``: < 1 inside, 1 on the surface,
        > 1 outside (the taper of eq. 3.6 undone first).

        ``F = ((x'/(a a1))^(2/ε2) + (y'/(a a2))^(2/ε2))^(ε2/ε1) + (z/(a a3))^(2/ε1)``
        with ``x' = x / (t1 z/(a a3) + 1)``, ``y' = y / (t2 z/(a a3) + 1)``.
        Points beyond the ends (``|z| > a a3``) or where a taper factor is not
        positive are outside.

        Parameters
        ----------
        points_part : (*, 3) float, mm, the part's own frame

        Returns
        -------
        F : (*,) float64
        """
        p = np.asarray(points_part, dtype=np.float64)
        X, Y, Z, fx, fy = self._normalized(p)
        G = np.abs(X) ** (2 / self.e2) + np.abs(Y) ** (2 / self.e2)
        F = G ** (self.e2 / self.e1) + np.abs(Z) ** (2 / self.e1)
        return np.where((fx > 0) & (fy > 0), F, np.inf)

    def _normalized(self, p):
        Z = p[..., 2] / (self.a * self.a3)
        fx = self.t1 * Z + 1.0
        fy = self.t2 * Z + 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            X = p[..., 0] / (fx * self.a * self.a1)
            Y = p[..., 1] / (fy * self.a * self.a2)
        return X, Y, Z, fx, fy

    def normals(self, points_part: np.ndarray) -> np.ndarray:
        """Outward unit normals, the normalized gradient of
        :meth:`inside_outside`, at points on (or near) the surface.

        Parameters
        ----------
        points_part : (*, 3) float, mm

        Returns
        -------
        normals_part : (*, 3) float64, unit
            At the poles and along edges where the gradient vanishes or is
            undefined, the direction of the nearest regular neighbour cannot
            be known: the axis direction ``(0, 0, ±1)`` (poles) is returned.
        """
        p = np.asarray(points_part, dtype=np.float64)
        X, Y, Z, fx, fy = self._normalized(p)
        tiny = 1e-12
        ax, ay, az = np.maximum(np.abs(X), tiny), np.maximum(np.abs(Y), tiny), np.abs(Z)
        G = ax ** (2 / self.e2) + ay ** (2 / self.e2)
        common = (2 / self.e1) * G ** (self.e2 / self.e1 - 1)
        dX = common * ax ** (2 / self.e2 - 1) * np.sign(X)
        dY = common * ay ** (2 / self.e2 - 1) * np.sign(Y)
        dZ = (2 / self.e1) * np.maximum(az, tiny) ** (2 / self.e1 - 1) * np.sign(Z)
        s = self.a
        gx = dX / (fx * s * self.a1)
        gy = dY / (fy * s * self.a2)
        gz = (dZ - dX * X * self.t1 / fx - dY * Y * self.t2 / fy) / (s * self.a3)
        g = np.stack([gx, gy, gz], axis=-1)
        norm = np.linalg.norm(g, axis=-1, keepdims=True)
        pole = np.stack([np.zeros_like(Z), np.zeros_like(Z), np.where(Z >= 0, 1.0, -1.0)], -1)
        ok = np.isfinite(norm) & (norm > 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            n = g / norm
        return np.where(ok, n, pole)

    def mesh_arrays(self, n_u: int = 17, n_v: int = 24):
        """A closed, outward-oriented triangle mesh of the surface.

        Returns
        -------
        vertices : (2 + (n_u - 2) n_v, 3) float64, mm, the part's own frame
            :meth:`grid` order.
        faces : (2 (n_u - 2) n_v, 3) int64
            Counter-clockwise seen from outside.
        """
        vertices = self.grid(n_u, n_v)
        rings, nv = n_u - 2, n_v
        idx = 1 + np.arange(rings * nv).reshape(rings, nv)
        nxt = np.roll(idx, -1, axis=1)
        south = np.stack([np.zeros(nv, np.int64), nxt[0], idx[0]], axis=1)
        north_i = len(vertices) - 1
        north = np.stack([np.full(nv, north_i), idx[-1], nxt[-1]], axis=1)
        a, b, c, d = idx[:-1], nxt[:-1], nxt[1:], idx[1:]
        quads = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                                np.stack([a, c, d], -1).reshape(-1, 3)])
        faces = np.concatenate([south, quads, north]).astype(np.int64)
        if _signed_volume(vertices, faces) < 0:
            faces = faces[:, ::-1].copy()
        return vertices, faces

    def mesh(self, n_u: int = 17, n_v: int = 24):
        """:meth:`mesh_arrays` as a ``trimesh.Trimesh`` (vertex order kept)."""
        import trimesh

        vertices, faces = self.mesh_arrays(n_u, n_v)
        return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def _signed_volume(vertices, faces) -> float:
    tri = vertices[faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)
