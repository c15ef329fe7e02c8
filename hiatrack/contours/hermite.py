"""The Hermite contour representation (dissertation §4.2, eq. 4.1-4.4).

A Hermite contour interpolates its control points ``p_0 .. p_{N-1}``. Each
control point carries an incoming tangent ``τ_i^-`` and an outgoing tangent
``τ_i^+``; segment ``j`` runs from ``p_j`` (leaving with ``τ_j^+``) to
``p_{j+1}`` (arriving with ``τ_{j+1}^-``) as the cubic

    Q_j(t) = T · C_H,   T = [t³ t² t 1],   t in [0, 1]          (eq. 4.1)
    C_H = M · H_j,      H_j = [p_j  p_{j+1}  τ_j^+  τ_{j+1}^-]^T  (eq. 4.3)

with the Hermite basis matrix ``M`` below, so ``Q_j(0) = p_j``,
``Q_j(1) = p_{j+1}``, ``Q_j'(0) = τ_j^+`` and ``Q_j'(1) = τ_{j+1}^-``
(eq. 4.2). Where ``τ_i^- = τ_i^+`` the contour is smooth (C¹) at ``p_i``;
any other pair makes a corner there, which is how one representation
carries both the mug's rim and the square's corners of Figure 4.1.

An open contour has ``N - 1`` segments (``τ_0^-`` and ``τ_{N-1}^+`` are
carried but unused, the "non-values" of §4.3); a closed one has ``N``, the
last from ``p_{N-1}`` back to ``p_0``. The dissertation numbers a contour's
points ``p_0 .. p_N``; here ``N`` is the number of points.

Pixel convention (``docs/conventions.md``): points and tangents are
``(x, y)`` pixels, x right, y down, origin at the centre of the top-left
pixel. The *normal* of a curve is its tangent turned by +90° in these
coordinates, ``n = (-Q'_y, Q'_x) / |Q'|``: on the screen (y pointing down)
it points to the right of the direction of travel, so into a contour whose
points run clockwise on the screen (positive :meth:`HermiteContour.signed_area`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.errors import HiatrackError

#: Hermite basis matrix of eq. 4.3: ``C_H = HERMITE_BASIS @ [p0, p1, τ0+, τ1-]``.
HERMITE_BASIS = np.array([[2.0, -2.0, 1.0, 1.0],
                          [-3.0, 3.0, -2.0, -1.0],
                          [0.0, 0.0, 1.0, 0.0],
                          [1.0, 0.0, 0.0, 0.0]])
HERMITE_BASIS.setflags(write=False)


def hermite_weights(t, derivative: int = 0) -> np.ndarray:
    """Weights of ``[p0, p1, τ0+, τ1-]`` at parameter ``t`` (eq. 4.1-4.3).

    ``Q(t) = w[..., 0] p0 + w[..., 1] p1 + w[..., 2] τ0+ + w[..., 3] τ1-``,
    i.e. ``w = T(t) · M`` (or ``T'(t) · M``, ``T''(t) · M``).

    Parameters
    ----------
    t : array_like of shape (*,), float
        Segment parameter in [0, 1].
    derivative : {0, 1, 2}
        0: position, 1: first derivative (eq. 4.2), 2: second derivative.

    Returns
    -------
    (*, 4) float64
    """
    t = np.asarray(t, np.float64)
    one, zero = np.ones_like(t), np.zeros_like(t)
    if derivative == 0:
        powers = np.stack([t ** 3, t ** 2, t, one], axis=-1)
    elif derivative == 1:
        powers = np.stack([3 * t ** 2, 2 * t, one, zero], axis=-1)
    elif derivative == 2:
        powers = np.stack([6 * t, 2 * one, zero, zero], axis=-1)
    else:
        raise ValueError(f"derivative must be 0, 1 or 2, got {derivative}")
    return powers @ HERMITE_BASIS


def sample_parameters(count: int) -> np.ndarray:
    """``count`` parameters at the midpoints of equal steps of [0, 1]:
    ``(k + 0.5) / count``. Energies sum over these, so the end points shared
    by two segments are never counted twice.

    Returns
    -------
    (count,) float64
    """
    return (np.arange(count) + 0.5) / count


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class SimilarityTransform:
    """The transformation ``T = (t, φ, s)`` of §4.5 about a fixed centre.

    ``x' = centre + t + s R(φ) (x - centre)`` for points and ``τ' = s R(φ) τ``
    for tangents, with ``R(φ) = [[cos φ, -sin φ], [sin φ, cos φ]]`` acting on
    ``(x, y)`` pixels: a positive angle turns +x towards +y, which is
    *clockwise* on the screen (y points down).

    Attributes
    ----------
    tx, ty : float
        Translation, pixels.
    rotation : float
        φ, radians.
    scale : float
        s, > 0.
    centre : (2,) float64
        Fixed point of rotation and scaling, pixels ``(x, y)``.
    """

    tx: float = 0.0
    ty: float = 0.0
    rotation: float = 0.0
    scale: float = 1.0
    centre: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))

    def __post_init__(self):
        object.__setattr__(self, "centre", _readonly(np.reshape(self.centre, 2)))

    @property
    def params(self) -> np.ndarray:
        """``(tx, ty, rotation_rad, scale)`` as (4,) float64."""
        return np.array([self.tx, self.ty, self.rotation, self.scale], np.float64)

    @classmethod
    def from_params(cls, params, centre) -> SimilarityTransform:
        tx, ty, rotation, scale = (float(v) for v in params)
        return cls(tx, ty, rotation, scale, centre)

    @property
    def matrix(self) -> np.ndarray:
        """``s R(φ)``, (2, 2) float64."""
        c, s = np.cos(self.rotation), np.sin(self.rotation)
        return self.scale * np.array([[c, -s], [s, c]])

    def apply(self, points_px) -> np.ndarray:
        """Map points, (*, 2) -> (*, 2) pixels."""
        points_px = np.asarray(points_px, np.float64)
        return (points_px - self.centre) @ self.matrix.T + self.centre + [self.tx, self.ty]

    def apply_vectors(self, vectors) -> np.ndarray:
        """Map tangent vectors (no translation), (*, 2) -> (*, 2)."""
        return np.asarray(vectors, np.float64) @ self.matrix.T

    def inverse(self) -> SimilarityTransform:
        """The transform undoing this one (same centre)."""
        inv_rot = -self.rotation
        inv_scale = 1.0 / self.scale
        c, s = np.cos(inv_rot), np.sin(inv_rot)
        t = -inv_scale * (np.array([[c, -s], [s, c]]) @ [self.tx, self.ty])
        return SimilarityTransform(t[0], t[1], inv_rot, inv_scale, self.centre)


@dataclasses.dataclass(frozen=True, eq=False)
class HermiteContour:
    """A contour of Hermite cubics (§4.2).

    Attributes
    ----------
    points : (N, 2) float64
        Control points ``p_i``, pixels ``(x, y)``.
    tangents_in : (N, 2) float64
        Incoming tangents ``τ_i^-`` (pixels per unit segment parameter).
    tangents_out : (N, 2) float64
        Outgoing tangents ``τ_i^+``.
    closed : bool
        Whether a segment joins ``p_{N-1}`` back to ``p_0``.

    Arrays are read-only copies; make changed contours with
    :func:`dataclasses.replace`.
    """

    points: np.ndarray
    tangents_in: np.ndarray
    tangents_out: np.ndarray
    closed: bool = True

    def __post_init__(self):
        pts = np.asarray(self.points, np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise HiatrackError(f"contour points must be (N, 2), got shape {pts.shape}")
        minimum = 3 if self.closed else 2
        if len(pts) < minimum:
            raise HiatrackError(f"a {'closed' if self.closed else 'open'} contour needs at "
                                f"least {minimum} points, got {len(pts)}")
        for name in ("tangents_in", "tangents_out"):
            value = np.asarray(getattr(self, name), np.float64)
            if value.shape != pts.shape:
                raise HiatrackError(f"contour {name} must be {pts.shape}, got {value.shape}")
            if not np.all(np.isfinite(value)):
                raise HiatrackError(f"contour {name} must be finite")
            object.__setattr__(self, name, _readonly(value))
        if not np.all(np.isfinite(pts)):
            raise HiatrackError("contour points must be finite")
        object.__setattr__(self, "points", _readonly(pts))
        object.__setattr__(self, "closed", bool(self.closed))

    # ---------------------------------------------------------------- shape
    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def n_segments(self) -> int:
        return self.n_points if self.closed else self.n_points - 1

    def segment_ends(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices ``(a, b)`` of the start and end point of each segment,
        (S,) int each."""
        a = np.arange(self.n_segments)
        return a, (a + 1) % self.n_points

    def hermite_parameters(self) -> np.ndarray:
        """``H_j = [p_j, p_{j+1}, τ_j^+, τ_{j+1}^-]`` of every segment (eq. 4.3),
        (S, 4, 2) float64."""
        a, b = self.segment_ends()
        return np.stack([self.points[a], self.points[b], self.tangents_out[a],
                         self.tangents_in[b]], axis=1)

    def coefficients(self) -> np.ndarray:
        """Cubic coefficients ``C_H = M · H_j`` of every segment (eq. 4.3), rows
        for ``t³, t², t, 1``; (S, 4, 2) float64."""
        return HERMITE_BASIS @ self.hermite_parameters()

    def state_vector(self) -> np.ndarray:
        """The state vector ``H`` of eq. 4.4: ``[τ_0^-, p_0, τ_0^+, ..., τ_{N-1}^-,
        p_{N-1}, τ_{N-1}^+]`` flattened, (6 N,) float64."""
        return np.stack([self.tangents_in, self.points, self.tangents_out], axis=1).ravel()

    @classmethod
    def from_state_vector(cls, state, *, closed: bool) -> HermiteContour:
        """Inverse of :meth:`state_vector`."""
        state = np.asarray(state, np.float64)
        if state.ndim != 1 or state.size % 6:
            raise HiatrackError(f"a Hermite state vector has 6 N entries, got {state.shape}")
        blocks = state.reshape(-1, 3, 2)
        return cls(blocks[:, 1], blocks[:, 0], blocks[:, 2], closed)

    # ----------------------------------------------------------- evaluation
    def evaluate(self, u, derivative: int = 0) -> np.ndarray:
        """Points (or derivatives) at global parameters ``u``.

        Parameters
        ----------
        u : array_like of shape (M,)
            ``u = j + t`` is parameter ``t`` of segment ``j``, in
            ``[0, n_segments]`` (``u = n_segments`` is the end of the last
            segment).
        derivative : {0, 1, 2}
            Position, ``dQ/dt`` or ``d²Q/dt²``.

        Returns
        -------
        (M, 2) float64
        """
        u = np.atleast_1d(np.asarray(u, np.float64))
        if np.any((u < 0) | (u > self.n_segments)):
            raise ValueError(f"parameters must lie in [0, {self.n_segments}]")
        j = np.minimum(np.floor(u).astype(int), self.n_segments - 1)
        w = hermite_weights(u - j, derivative)
        H = self.hermite_parameters()[j]  # (M, 4, 2)
        return np.einsum("mk,mkd->md", w, H)

    def sample(self, samples_per_segment: int = 16) -> np.ndarray:
        """The densely sampled curve: ``samples_per_segment`` points per
        segment at ``t = k / samples_per_segment`` (k = 0 ..), the last point
        of an open contour added; (S, 2) float64 with ``S = N k`` (closed) or
        ``(N - 1) k + 1`` (open)."""
        return self.evaluate(self.sample_u(samples_per_segment))

    def sample_u(self, samples_per_segment: int = 16) -> np.ndarray:
        """The global parameters :meth:`sample` evaluates at."""
        k = int(samples_per_segment)
        if k < 1:
            raise ValueError("samples_per_segment must be >= 1")
        u = np.arange(self.n_segments * k) / k
        return u if self.closed else np.append(u, self.n_segments)

    def normals(self, u) -> np.ndarray:
        """Unit normals ``(-Q'_y, Q'_x) / |Q'|`` at parameters ``u``, (M, 2).

        In image coordinates (y down) this normal points to the right of the
        direction of travel as seen on the screen; for a contour whose signed
        area (:meth:`signed_area`) is positive it points inwards.
        Where ``Q' = 0`` the normal is (0, 0).
        """
        d = self.evaluate(u, 1)
        n = np.stack([-d[:, 1], d[:, 0]], axis=1)
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)

    def signed_area(self, samples_per_segment: int = 32) -> float:
        """Shoelace area of the dense closed curve, pixels²: positive when the
        points run from +x towards +y (clockwise on the screen)."""
        p = self.sample(samples_per_segment)
        q = np.roll(p, -1, axis=0)
        return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))

    def length(self, samples_per_segment: int = 64) -> float:
        """Arc length of the curve (closed: including the closing segment),
        pixels, from a dense polyline."""
        p = self.sample(samples_per_segment)
        if self.closed:
            p = np.vstack([p, p[:1]])
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    # ------------------------------------------------------------- changes
    def transformed(self, transform: SimilarityTransform) -> HermiteContour:
        """The contour mapped by a similarity transform (points and tangents)."""
        return dataclasses.replace(self, points=transform.apply(self.points),
                                   tangents_in=transform.apply_vectors(self.tangents_in),
                                   tangents_out=transform.apply_vectors(self.tangents_out))

    def scaled(self, factor: float) -> HermiteContour:
        """Coordinates multiplied by ``factor`` about the origin (for image
        pyramids: ``x_level = x / 2^level`` with ``cv2.pyrDown``)."""
        return dataclasses.replace(self, points=self.points * factor,
                                   tangents_in=self.tangents_in * factor,
                                   tangents_out=self.tangents_out * factor)

    # ----------------------------------------------------------- building
    @classmethod
    def from_points(cls, points_px, *, closed: bool = True) -> HermiteContour:
        """A smooth contour through the points: Catmull-Rom tangents
        ``τ_i^- = τ_i^+ = (p_{i+1} - p_{i-1}) / 2`` (one-sided differences at
        the ends of an open contour).

        Parameters
        ----------
        points_px : (N, 2) float
        closed : bool
        """
        p = np.asarray(points_px, np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
            raise HiatrackError(f"contour points must be (N, 2) with N >= 2, got {p.shape}")
        if closed:
            tangent = 0.5 * (np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0))
        else:
            tangent = np.empty_like(p)
            tangent[1:-1] = 0.5 * (p[2:] - p[:-2])
            tangent[0] = p[1] - p[0]
            tangent[-1] = p[-1] - p[-2]
        return cls(p, tangent, tangent, closed)

    @classmethod
    def from_polygon(cls, points_px, *, closed: bool = True) -> HermiteContour:
        """The polygon (polyline) through the points, exactly: every segment a
        straight line ``τ_j^+ = τ_{j+1}^- = p_{j+1} - p_j``, a corner at every
        vertex."""
        p = np.asarray(points_px, np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
            raise HiatrackError(f"contour points must be (N, 2) with N >= 2, got {p.shape}")
        forward = np.roll(p, -1, axis=0) - p  # p_{i+1} - p_i
        backward = p - np.roll(p, 1, axis=0)  # p_i - p_{i-1}
        if not closed:
            forward[-1] = backward[-1]
            backward[0] = forward[0]
        return cls(p, backward, forward, closed)


def tangent_length_direction(tangents) -> tuple[np.ndarray, np.ndarray]:
    """Length (pixels) and direction (radians, ``atan2(τ_y, τ_x)``) of
    tangent vectors (*, 2): the ``(l, φ)`` parametrization of §4.6."""
    tangents = np.asarray(tangents, np.float64)
    return np.linalg.norm(tangents, axis=-1), np.arctan2(tangents[..., 1], tangents[..., 0])


def wrap_angle(angle):
    """Angles wrapped to [-π, π)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi
