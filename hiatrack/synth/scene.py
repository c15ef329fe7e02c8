"""The room of synthetic recordings and the look of the people in it.

§3.7 describes the dissertation's recording room: "the background is fairly
complex; many regions contain bar-like structures and some regions are
highly textured (observe the two VCR racks ...)"; "the subjects wear
tight-fitting clothes. Their sleeves are of contrasting colors". The
synthetic room imitates that:

* a square room (floor, four walls, ceiling) around the cameras, floor
  tiles or planks, painted walls with a skirting board;
* along the walls: posters (stripes, checks, mottled prints), bookshelves
  and equipment racks (finely textured), doors, radiators, wall-mounted
  horizontal bars on brackets, free-standing vertical poles and tables with
  bar-like legs;
* nothing on the *stage*, the floor disk where people move, and nothing
  between any camera and the stage (every object's bounding box is checked
  against the lines of sight from each camera to points around the stage).

Everything is rendered exactly by ray casting the primitives (rectangles,
axis-aligned boxes, axis-aligned cylinders), with procedural textures on the
hit points and Lambert shading from one fixed light plus ambient light; the
people use the same light (:func:`shade_people`). Colours are linear RGB
in [0, 1]; :mod:`hiatrack.synth.recording` turns them into 8-bit BGR images.

World frame: the room's, floor at z = 0, +Z up, mm.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hiatrack.body.pose import N_PARTS, PART_NAMES

_CHUNK = 1 << 16


# -- appearance of surfaces ----------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Surface:
    """A procedural surface texture.

    Attributes
    ----------
    texture : str
        ``paint`` (plain, faint mottling), ``mottled`` (two colours mixed by
        noise), ``tiles`` (square tiles of side ``scale_mm`` with grout of
        ``color2``), ``planks`` (boards ``scale_mm`` wide with wood grain),
        ``stripes`` and ``checker`` (``color``/``color2``, period
        ``scale_mm``, stripes turned by ``angle_deg``), ``books`` (shelves
        ``scale_mm`` high full of books), ``rack`` (equipment units
        ``scale_mm`` high with slots and lights), ``metal`` (plain, glossy).
    color, color2 : (3,) float
        Linear RGB in [0, 1].
    scale_mm : float
    angle_deg : float
    """

    texture: str
    color: tuple
    color2: tuple = (0.0, 0.0, 0.0)
    scale_mm: float = 100.0
    angle_deg: float = 0.0


@dataclasses.dataclass(frozen=True)
class Quad:
    """The rectangle ``origin + a u + b v``, ``a, b`` in [0, 1] (two-sided).

    Attributes
    ----------
    origin, u, v : (3,) float, mm, world
        ``u`` and ``v`` orthogonal; the texture's 2-D coordinates are
        ``(a |u|, b |v|)`` mm.
    surface : Surface
    name : str
    """

    origin: tuple
    u: tuple
    v: tuple
    surface: Surface
    name: str = ""


@dataclasses.dataclass(frozen=True)
class Box:
    """An axis-aligned box ``lo <= p <= hi`` (mm, world)."""

    lo: tuple
    hi: tuple
    surface: Surface
    name: str = ""


@dataclasses.dataclass(frozen=True)
class Cylinder:
    """A closed cylinder of radius ``radius`` along world axis ``axis`` (0 x,
    1 y, 2 z) from ``start`` (its axis point with the lowest coordinate along
    ``axis``) for ``length`` mm."""

    start: tuple
    axis: int
    length: float
    radius: float
    surface: Surface
    name: str = ""


@dataclasses.dataclass(frozen=True)
class Lighting:
    """One directional light plus ambient light (Lambert shading).

    Attributes
    ----------
    direction_world : (3,) float
        Unit vector towards the light.
    ambient, diffuse : float
        Shade = ambient + diffuse * max(0, n · direction).
    """

    direction_world: tuple = (0.3, 0.2, 0.93)
    ambient: float = 0.5
    diffuse: float = 0.6

    def shade(self, normals_world: np.ndarray) -> np.ndarray:
        """(M, 3) unit normals -> (M,) shading factors."""
        light = np.asarray(self.direction_world, dtype=np.float64)
        light = light / np.linalg.norm(light)
        return self.ambient + self.diffuse * np.maximum(normals_world @ light, 0.0)


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """A room: primitives, lighting, and the noise table of its textures.

    Attributes
    ----------
    quads, boxes, cylinders : tuple
    lighting : Lighting
    noise_perm : (512,) int64
        Permutation table (doubled) of the value noise of every texture.
    room_half_mm : float
        Walls at x, y = ±room_half_mm.
    height_mm : float
        Ceiling height.
    stage_radius_mm : float
        Radius of the free floor disk about the room centre.
    """

    quads: tuple
    boxes: tuple
    cylinders: tuple
    lighting: Lighting
    noise_perm: np.ndarray
    room_half_mm: float
    height_mm: float
    stage_radius_mm: float

    def to_dict(self) -> dict:
        """A JSON-able description (for ``ground_truth/scene.json``)."""
        def prim(p):
            d = dataclasses.asdict(p)
            return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}

        return {"room_half_mm": self.room_half_mm, "height_mm": self.height_mm,
                "stage_radius_mm": self.stage_radius_mm,
                "lighting": dataclasses.asdict(self.lighting),
                "quads": [prim(q) for q in self.quads], "boxes": [prim(b) for b in self.boxes],
                "cylinders": [prim(c) for c in self.cylinders]}


# -- value noise -----------------------------------------------------------------------------
def value_noise(points: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """Smooth value noise in [0, 1] (trilinear interpolation of hashed
    lattice values, smoothstep fade).

    Parameters
    ----------
    points : (M, 3) float
        In noise units (one lattice cell per unit).
    perm : (512,) int
        Doubled permutation of 0..255.

    Returns
    -------
    (M,) float64
    """
    p = np.asarray(points, dtype=np.float64)
    i = np.floor(p)
    f = p - i
    i = i.astype(np.int64) & 255
    f = f * f * (3 - 2 * f)
    out = np.zeros(len(p))
    for dx in (0, 1):
        wx = f[:, 0] if dx else 1 - f[:, 0]
        hx = perm[i[:, 0] + dx]
        for dy in (0, 1):
            wy = f[:, 1] if dy else 1 - f[:, 1]
            hy = perm[hx + ((i[:, 1] + dy) & 255)]
            for dz in (0, 1):
                wz = f[:, 2] if dz else 1 - f[:, 2]
                h = perm[hy + ((i[:, 2] + dz) & 255)]
                out += wx * wy * wz * (h / 255.0)
    return out


def fbm(points: np.ndarray, perm: np.ndarray, octaves: int = 3) -> np.ndarray:
    """Fractal sum of :func:`value_noise` octaves, in [0, 1]."""
    total, amp, norm = np.zeros(len(points)), 1.0, 0.0
    p = np.asarray(points, dtype=np.float64)
    for k in range(octaves):
        total += amp * value_noise(p * (2.0 ** k) + 17.0 * k, perm)
        norm += amp
        amp *= 0.5
    return total / norm


def _hash2(i: np.ndarray, j: np.ndarray, perm: np.ndarray, salt: int = 0) -> np.ndarray:
    """Hash of integer lattice cells to [0, 1]."""
    i = np.asarray(i, dtype=np.int64) & 255
    j = np.asarray(j, dtype=np.int64) & 255
    return perm[perm[perm[i] + j] + (salt & 255)] / 255.0


# -- textures --------------------------------------------------------------------------------
def texture_color(surface: Surface, xy_mm: np.ndarray, p_world: np.ndarray,
                  perm: np.ndarray) -> np.ndarray:
    """Albedo of a surface at hit points.

    Parameters
    ----------
    surface : Surface
    xy_mm : (M, 2) float, mm
        2-D coordinates on the surface.
    p_world : (M, 3) float, mm
        The hit points (for 3-D noise).
    perm : (512,) int

    Returns
    -------
    (M, 3) float64, linear RGB
    """
    c1 = np.asarray(surface.color, dtype=np.float64)
    c2 = np.asarray(surface.color2, dtype=np.float64)
    s = float(surface.scale_mm)
    x, y = xy_mm[:, 0], xy_mm[:, 1]
    kind = surface.texture
    if kind in ("paint", "metal"):
        n = value_noise(p_world / (400.0 if kind == "paint" else 150.0), perm)
        return c1 * (0.95 + 0.1 * n)[:, None]
    if kind == "mottled":
        n = fbm(p_world / s, perm, 4)
        m = np.clip((n - 0.35) / 0.3, 0.0, 1.0)[:, None]
        return c1 * (1 - m) + c2 * m
    if kind in ("stripes", "checker"):
        a = math.radians(surface.angle_deg)
        u = x * math.cos(a) + y * math.sin(a)
        v = -x * math.sin(a) + y * math.cos(a)
        if kind == "stripes":
            on = (np.floor(u / s).astype(np.int64) % 2) == 0
        else:
            on = ((np.floor(u / s) + np.floor(v / s)).astype(np.int64) % 2) == 0
        return np.where(on[:, None], c1, c2)
    if kind == "tiles":
        i, j = np.floor(x / s), np.floor(y / s)
        fx, fy = x / s - i, y / s - j
        grout = 6.0 / s
        edge = (fx < grout) | (fy < grout)
        jitter = 0.88 + 0.24 * _hash2(i, j, perm)
        speck = 0.94 + 0.12 * value_noise(p_world / 25.0, perm)
        col = c1 * (jitter * speck)[:, None]
        return np.where(edge[:, None], c2, col)
    if kind == "planks":
        j = np.floor(y / s)
        offset = _hash2(j, 0, perm, 7) * 1800.0
        i = np.floor((x + offset) / 1200.0)
        tone = 0.8 + 0.35 * _hash2(i, j, perm, 3)
        grain = value_noise(np.stack([(x + offset) / 300.0, y / 9.0, j], axis=1), perm)
        col = c1 * (tone * (0.85 + 0.3 * grain))[:, None]
        fy = y / s - j
        fx = (x + offset) / 1200.0 - i
        gap = (fy < 4.0 / s) | (fx < 4.0 / 1200.0)
        return np.where(gap[:, None], c2, col)
    if kind == "books":
        row = np.floor(y / s)
        fy = y / s - row
        board = fy > 0.88
        # book widths 25-60 mm: cells of 40 mm with a hashed boundary shift
        cell = np.floor((x + 13.0 * row) / 40.0)
        hue = _hash2(cell, row, perm, 11)
        height = 0.55 + 0.3 * _hash2(cell, row, perm, 5)
        palette = np.array([[0.55, 0.1, 0.08], [0.1, 0.25, 0.5], [0.75, 0.65, 0.3],
                            [0.15, 0.4, 0.2], [0.85, 0.85, 0.8], [0.3, 0.15, 0.35],
                            [0.9, 0.45, 0.1], [0.2, 0.2, 0.22]])
        col = palette[(hue * len(palette)).astype(np.int64) % len(palette)]
        col = col * (0.8 + 0.4 * _hash2(cell, row + 50, perm, 2))[:, None]
        gap = ((x + 13.0 * row) / 40.0 - cell) < 0.08
        empty = (fy < 1 - height) | gap
        col = np.where(empty[:, None], c2 * 0.5, col)
        return np.where(board[:, None], c1, col)
    if kind == "rack":
        row = np.floor(y / s)
        fy = y / s - row
        unit = _hash2(row, 1, perm, 9)
        col = np.where((unit > 0.5)[:, None], c1, c1 * 0.6 + 0.4 * c2)
        slot = (np.abs(fy - 0.45) < 0.06) & ((x % 420.0) > 60.0)
        led_cell = np.floor(x / 35.0)
        led = (np.abs(fy - 0.75) < 0.07) & ((x / 35.0 - led_cell) < 0.4) & (
            _hash2(led_cell, row, perm, 4) > 0.6)
        seam = fy < 0.04
        col = np.where(slot[:, None], c2 * 0.3, col)
        col = np.where(led[:, None], np.array([0.9, 0.8, 0.2]), col)
        return np.where(seam[:, None], c2 * 0.2, col)
    raise ValueError(f"unknown texture {kind!r}")


# -- ray casting the room --------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class SceneRender:
    """The room seen by one camera, per sample (``[row, col]``, like
    :class:`hiatrack.render.reference.RayHits`).

    Attributes
    ----------
    color : (H*s, W*s, 3) float64, linear RGB, shaded
    depth : (H*s, W*s) float64, mm, camera-frame z (``inf`` where nothing is hit)
    supersample : int
    """

    color: np.ndarray
    depth: np.ndarray
    supersample: int


def render_scene(scene: Scene, camera, *, supersample: int = 1) -> SceneRender:
    """Ray-cast the room into ``camera`` (exact, with lens distortion).

    Parameters
    ----------
    scene : Scene
    camera : hiatrack.camera.Camera
        In the room's world frame.
    supersample : int
        ``s × s`` rays per pixel, placed as in
        :func:`hiatrack.render.reference.sample_positions`.

    Returns
    -------
    SceneRender
    """
    from hiatrack.render.reference import sample_positions

    s = int(supersample)
    w, h = camera.size
    pts = sample_positions(camera.size, s).reshape(-1, 2)
    n = len(pts)
    color = np.zeros((n, 3))
    depth = np.full(n, np.inf)
    origin = camera.center
    prims = list(scene.quads) + list(scene.boxes) + list(scene.cylinders)
    for a in range(0, n, _CHUNK):
        xy = camera.pixels_to_normalized(pts[a:a + _CHUNK])
        d_cam = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
        dirs = d_cam @ camera.R
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        col, t = _cast(scene, prims, camera, origin, xy, dirs)
        color[a:a + _CHUNK] = col
        z = (dirs @ camera.R.T)[:, 2] * t
        depth[a:a + _CHUNK] = np.where(np.isfinite(t), z, np.inf)
    return SceneRender(color.reshape(h * s, w * s, 3), depth.reshape(h * s, w * s), s)


def _candidates(prim, camera, xy: np.ndarray) -> np.ndarray | None:
    """Indices of the rays (normalized coordinates ``xy``) that can meet the
    primitive's bounding box; None: all of them (the box reaches behind the
    camera)."""
    lo, hi = _aabb(_corners(prim))
    lo, hi = np.asarray(lo) - 1.0, np.asarray(hi) + 1.0
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    pc = camera.world_to_camera(corners)
    if np.any(pc[:, 2] <= 1.0):
        return None
    uv = pc[:, :2] / pc[:, 2:3]
    u0, v0 = uv.min(axis=0)
    u1, v1 = uv.max(axis=0)
    return np.flatnonzero((xy[:, 0] >= u0) & (xy[:, 0] <= u1) & (xy[:, 1] >= v0)
                          & (xy[:, 1] <= v1))


def _cast(scene: Scene, prims, camera, origin: np.ndarray, xy: np.ndarray, dirs: np.ndarray):
    """Nearest hit of each ray and its shaded colour: ((N, 3), (N,) t mm)."""
    n = len(dirs)
    best = np.full(n, np.inf)
    which = np.full(n, -1, np.int64)
    normal = np.zeros((n, 3))
    for k, prim in enumerate(prims):
        sel = _candidates(prim, camera, xy)
        if sel is None:
            sel = np.arange(n)
        if not sel.size:
            continue
        t, nrm = _intersect(prim, origin, dirs[sel])
        nearer = t < best[sel]
        if np.any(nearer):
            win = sel[nearer]
            best[win] = t[nearer]
            which[win] = k
            normal[win] = nrm[nearer]
    color = np.zeros((n, 3))
    for k, prim in enumerate(prims):
        sel = np.flatnonzero(which == k)
        if not sel.size:
            continue
        p = origin + best[sel, None] * dirs[sel]
        xy_s = _surface_coords(prim, p, normal[sel])
        albedo = texture_color(prim.surface, xy_s, p, scene.noise_perm)
        shade = scene.lighting.shade(normal[sel])
        if prim.surface.texture == "metal":  # a little gloss towards the light
            light = np.asarray(scene.lighting.direction_world, np.float64)
            light = light / np.linalg.norm(light)
            refl = dirs[sel] - 2 * np.sum(dirs[sel] * normal[sel], axis=1)[:, None] * normal[sel]
            shade = shade + 0.35 * np.maximum(refl @ light, 0.0) ** 12
        color[sel] = np.clip(albedo * shade[:, None], 0.0, 1.0)
    return color, best


def _intersect(prim, origin, dirs):
    """Distance to ``prim`` along each unit ray (``inf`` when missed) and the
    unit normal facing the ray."""
    n = len(dirs)
    eps = 1e-6
    if isinstance(prim, Quad):
        o, u, v = (np.asarray(a, dtype=np.float64) for a in (prim.origin, prim.u, prim.v))
        nrm = np.cross(u, v)
        nrm /= np.linalg.norm(nrm)
        denom = dirs @ nrm
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((o - origin) @ nrm) / denom
        p = origin + t[:, None] * dirs
        a = (p - o) @ u / (u @ u)
        b = (p - o) @ v / (v @ v)
        hit = np.isfinite(t) & (t > eps) & (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
        normals = np.where((denom > 0)[:, None], -nrm, nrm)
        return np.where(hit, t, np.inf), normals
    if isinstance(prim, Box):
        lo, hi = np.asarray(prim.lo, np.float64), np.asarray(prim.hi, np.float64)
        d = np.where(np.abs(dirs) < 1e-12, 1e-12, dirs)
        t1 = (lo - origin) / d
        t2 = (hi - origin) / d
        tmin = np.minimum(t1, t2)
        tmax = np.maximum(t1, t2)
        t_near = tmin.max(axis=1)
        t_far = tmax.min(axis=1)
        hit = (t_near <= t_far) & (t_near > eps)
        axis = tmin.argmax(axis=1)
        normals = np.zeros((n, 3))
        normals[np.arange(n), axis] = -np.sign(d[np.arange(n), axis])
        return np.where(hit, t_near, np.inf), normals
    if isinstance(prim, Cylinder):
        k = prim.axis
        a0, a1 = [i for i in range(3) if i != k]
        c = np.asarray(prim.start, np.float64)
        r = float(prim.radius)
        oc = origin - c
        dx, dy = dirs[:, a0], dirs[:, a1]
        A = dx * dx + dy * dy
        B = 2 * (oc[a0] * dx + oc[a1] * dy)
        C = oc[a0] ** 2 + oc[a1] ** 2 - r * r
        disc = B * B - 4 * A * C
        ok = (disc >= 0) & (A > 1e-12)
        sq = np.sqrt(np.where(ok, disc, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            t_side = np.where(ok, (-B - sq) / (2 * A), np.inf)
        along = oc[k] + t_side * dirs[:, k]
        side_hit = ok & (t_side > eps) & (along >= 0) & (along <= prim.length)
        t = np.where(side_hit, t_side, np.inf)
        normals = np.zeros((n, 3))
        p_side = oc + t_side[:, None] * dirs
        normals[:, a0] = p_side[:, a0] / r
        normals[:, a1] = p_side[:, a1] / r
        for end, sign in ((0.0, -1.0), (prim.length, 1.0)):  # caps
            dk = np.where(np.abs(dirs[:, k]) < 1e-12, 1e-12, dirs[:, k])
            t_cap = (end - oc[k]) / dk
            pc = oc + t_cap[:, None] * dirs
            cap = (t_cap > eps) & (pc[:, a0] ** 2 + pc[:, a1] ** 2 <= r * r) & (t_cap < t)
            t = np.where(cap, t_cap, t)
            normals[cap] = 0.0
            normals[cap, k] = sign
        normals = np.where(np.isfinite(t)[:, None], normals, 0.0)
        return t, normals
    raise TypeError(type(prim))


def _surface_coords(prim, p, normals):
    """2-D texture coordinates (mm) of hit points on a primitive."""
    if isinstance(prim, Quad):
        o, u, v = (np.asarray(a, dtype=np.float64) for a in (prim.origin, prim.u, prim.v))
        return np.stack([(p - o) @ u / np.linalg.norm(u), (p - o) @ v / np.linalg.norm(v)], 1)
    if isinstance(prim, Box):
        lo = np.asarray(prim.lo, np.float64)
        axis = np.argmax(np.abs(normals), axis=1)
        rel = p - lo
        # horizontal coordinate along the face, then height (z) where vertical
        x = np.where(axis == 0, rel[:, 1], rel[:, 0])
        y = np.where(axis == 2, rel[:, 1], rel[:, 2])
        return np.stack([x, y], 1)
    k = prim.axis
    a0, a1 = [i for i in range(3) if i != k]
    rel = p - np.asarray(prim.start, np.float64)
    ang = np.arctan2(rel[:, a1], rel[:, a0]) * prim.radius
    return np.stack([rel[:, k], ang], 1)


# -- the room --------------------------------------------------------------------------------
_WALL_COLORS = [(0.80, 0.78, 0.70), (0.72, 0.78, 0.80), (0.82, 0.74, 0.66), (0.74, 0.80, 0.70),
                (0.85, 0.83, 0.80), (0.70, 0.72, 0.78)]
_PRINT_COLORS = [(0.75, 0.2, 0.15), (0.15, 0.3, 0.6), (0.9, 0.75, 0.2), (0.1, 0.1, 0.12),
                 (0.95, 0.95, 0.92), (0.2, 0.55, 0.3), (0.55, 0.25, 0.5), (0.9, 0.5, 0.15)]


def _pick(rng, items):
    return items[int(rng.integers(len(items)))]


def room_scene(rng: np.random.Generator, camera_centers=(), *, room_half_mm: float | None = None,
               height_mm: float = 3000.0, stage_radius_mm: float = 1100.0,
               lighting: Lighting = Lighting()) -> Scene:
    """A cluttered room around a stage at the origin (see the module docstring).

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness (same generator state, same room).
    camera_centers : (C, 3) float, mm, world
        Nothing is placed between a camera and the stage; the room is made
        large enough to hold the cameras.
    room_half_mm : float, optional
        Half the side of the square room; default 3000 mm or 200 mm beyond
        the farthest camera.
    height_mm : float
        Ceiling height.
    stage_radius_mm : float
        Radius of the floor disk kept free and in view.
    lighting : Lighting

    Returns
    -------
    Scene
    """
    centers = np.asarray(camera_centers, dtype=np.float64).reshape(-1, 3)
    if room_half_mm is None:
        far = np.max(np.abs(centers[:, :2])) + 200.0 if len(centers) else 0.0
        room_half_mm = max(3000.0, float(far))
    H = float(room_half_mm)
    top = max(float(height_mm), float(centers[:, 2].max()) + 300.0 if len(centers) else 0.0)
    perm = rng.permutation(256)
    perm = np.concatenate([perm, perm]).astype(np.int64)
    quads, boxes, cylinders = [], [], []

    # floor and ceiling
    if rng.random() < 0.5:
        floor = Surface("tiles", _pick(rng, [(0.55, 0.55, 0.52), (0.62, 0.58, 0.5),
                                            (0.45, 0.47, 0.5)]), (0.25, 0.25, 0.25),
                        float(rng.choice([300.0, 400.0, 500.0])))
    else:
        floor = Surface("planks", _pick(rng, [(0.55, 0.38, 0.22), (0.62, 0.48, 0.3)]),
                        (0.12, 0.08, 0.05), float(rng.choice([140.0, 180.0])))
    quads.append(Quad((-H, -H, 0.0), (2 * H, 0.0, 0.0), (0.0, 2 * H, 0.0), floor, "floor"))
    quads.append(Quad((-H, -H, top), (2 * H, 0.0, 0.0), (0.0, 2 * H, 0.0),
                      Surface("paint", (0.85, 0.85, 0.83)), "ceiling"))
    walls = _walls(H)
    wall_colors = rng.permutation(len(_WALL_COLORS))
    for w, (o, along, inward) in enumerate(walls):
        color = _WALL_COLORS[int(wall_colors[w])]
        quads.append(Quad(tuple(o), tuple(along * 2 * H), (0.0, 0.0, top),
                          Surface("paint", color), f"wall{w}"))
        # skirting board
        lo, hi = _aabb([o, o + along * 2 * H + inward * 18.0 + np.array([0, 0, 90.0])])
        boxes.append(Box(lo, hi, Surface("paint", (0.35, 0.3, 0.27)), f"skirting{w}"))

    blockers = _stage_points(stage_radius_mm)

    def free(lo, hi) -> bool:
        lo, hi = np.asarray(lo) - 60.0, np.asarray(hi) + 60.0
        # off the stage (horizontally) ...
        nearest = np.clip([0.0, 0.0], lo[:2], hi[:2])
        if np.hypot(*nearest) < stage_radius_mm + 150.0:
            return False
        # ... not right in front of a lens, and not between any camera and the stage
        for c in centers:
            if np.linalg.norm(c - np.clip(c, lo, hi)) < 1500.0:
                return False
            if _segments_hit_box(c, blockers, lo, hi):
                return False
        return True

    # objects along each wall: intervals along the wall are taken in turn
    for o, along, inward in walls:
        taken: list = []

        def place(width, rng=rng, taken=taken):
            for _ in range(30):
                a = float(rng.uniform(300.0, 2 * H - 300.0 - width))
                if all(a + width < b0 - 100.0 or a > b1 + 100.0 for b0, b1 in taken):
                    return a
            return None

        kinds = ["shelf", "rack", "door", "radiator", "bars", "poster", "poster", "poster",
                 "table"]
        order = [kinds[int(i)] for i in rng.permutation(len(kinds))]
        for kind in order:
            if kind == "shelf":
                width = float(rng.uniform(800.0, 1400.0))
                depth, height = float(rng.uniform(280.0, 360.0)), float(rng.uniform(1500, 2000))
            elif kind == "rack":
                width, depth, height = float(rng.uniform(500, 700)), 450.0, float(
                    rng.uniform(1000, 1500))
            elif kind == "door":
                width, depth, height = 900.0, 30.0, 2050.0
            elif kind == "radiator":
                width, depth, height = float(rng.uniform(700, 1200)), 90.0, 600.0
            elif kind == "bars":
                width, depth, height = float(rng.uniform(1200, 2400)), 250.0, 0.0
            elif kind == "table":
                width, depth, height = float(rng.uniform(900, 1400)), float(
                    rng.uniform(500, 700)), 730.0
            else:
                width, depth, height = float(rng.uniform(400, 900)), 4.0, float(
                    rng.uniform(500, 1100))
            a = place(width)
            if a is None:
                continue
            p0 = o + along * a
            made = _wall_object(kind, rng, p0, along, inward, width, depth, height, top)
            lo_all, hi_all = _aabb([np.asarray(x) for prim in made for x in _corners(prim)])
            if kind != "poster" and not free(lo_all, hi_all):
                continue
            taken.append((a, a + width))
            for prim in made:
                (quads if isinstance(prim, Quad) else boxes if isinstance(prim, Box)
                 else cylinders).append(prim)

    # free-standing vertical poles near the walls
    n_poles = int(rng.integers(4, 8))
    placed = 0
    for _ in range(200):
        if placed >= n_poles:
            break
        r = float(rng.uniform(22.0, 45.0))
        x, y = rng.uniform(-H + 150, H - 150, size=2)
        if max(abs(x), abs(y)) < H - 900:  # near a wall only
            continue
        lo, hi = (x - r, y - r, 0.0), (x + r, y + r, top)
        if not free(lo, hi):
            continue
        cylinders.append(Cylinder((float(x), float(y), 0.0), 2, top, r,
                                  Surface("metal", _pick(rng, [(0.6, 0.6, 0.62),
                                                               (0.25, 0.25, 0.27),
                                                               (0.7, 0.2, 0.15)])), "pole"))
        placed += 1
    # free-standing barres: a horizontal bar on two posts, parallel to a wall
    n_barres = int(rng.integers(2, 4))
    placed = 0
    for _ in range(200):
        if placed >= n_barres:
            break
        o, along, inward = walls[int(rng.integers(4))]
        length = float(rng.uniform(1000.0, 1800.0))
        a = float(rng.uniform(300.0, 2 * H - 300.0 - length))
        p0 = o + along * a + inward * float(rng.uniform(300.0, 700.0))
        z = float(rng.uniform(900.0, 1300.0))
        r = float(rng.uniform(15.0, 25.0))
        surface = Surface("metal", _pick(rng, [(0.75, 0.75, 0.78), (0.2, 0.2, 0.22),
                                               (0.6, 0.45, 0.25)]))
        k = 0 if abs(along[0]) > 0.5 else 1
        start = p0 if along[k] > 0 else p0 + along * length
        parts = [Cylinder((float(start[0]), float(start[1]), z), k, length, r, surface, "barre")]
        for end in (p0, p0 + along * length):
            parts.append(Cylinder((float(end[0]), float(end[1]), 0.0), 2, z, 25.0, surface,
                                  "barre post"))
        lo, hi = _aabb([x for prim in parts for x in _corners(prim)])
        if not free(lo, hi):
            continue
        cylinders.extend(parts)
        placed += 1
    return Scene(tuple(quads), tuple(boxes), tuple(cylinders), lighting, perm, H, top,
                 float(stage_radius_mm))


def _walls(H):
    """(origin, along (unit), inward normal) of each wall, counter-clockwise."""
    return [
        (np.array([-H, -H, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])),
        (np.array([H, -H, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([-1.0, 0.0, 0.0])),
        (np.array([H, H, 0.0]), np.array([-1.0, 0.0, 0.0]), np.array([0.0, -1.0, 0.0])),
        (np.array([-H, H, 0.0]), np.array([0.0, -1.0, 0.0]), np.array([1.0, 0.0, 0.0])),
    ]


def _aabb(points):
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return tuple(float(v) for v in pts.min(axis=0)), tuple(float(v) for v in pts.max(axis=0))


def _corners(prim):
    if isinstance(prim, Quad):
        o, u, v = (np.asarray(a, np.float64) for a in (prim.origin, prim.u, prim.v))
        return [o, o + u, o + v, o + u + v]
    if isinstance(prim, Box):
        return [np.asarray(prim.lo), np.asarray(prim.hi)]
    s = np.asarray(prim.start, np.float64)
    e = s.copy()
    e[prim.axis] += prim.length
    r = np.full(3, prim.radius)
    r[prim.axis] = 0.0
    return [s - r, s + r, e - r, e + r]


def _wall_object(kind, rng, p0, along, inward, width, depth, height, top):
    """The primitives of one object standing against a wall at ``p0``."""
    up = np.array([0.0, 0.0, 1.0])
    off = inward * 2.0  # just off the wall surface
    if kind == "shelf":
        lo, hi = _aabb([p0 + off, p0 + off + along * width + inward * depth + up * height])
        return [Box(lo, hi, Surface("books", (0.45, 0.32, 0.2), (0.2, 0.15, 0.1),
                                    float(rng.uniform(300, 380))), "shelf")]
    if kind == "rack":
        lo, hi = _aabb([p0 + off, p0 + off + along * width + inward * depth + up * height])
        return [Box(lo, hi, Surface("rack", _pick(rng, [(0.15, 0.15, 0.17), (0.5, 0.5, 0.52)]),
                                    (0.8, 0.8, 0.8), float(rng.uniform(90, 140))), "rack")]
    if kind == "door":
        out = [Quad(tuple(p0 + inward * 3.0), tuple(along * width), tuple(up * height),
                    Surface("planks", (0.5, 0.33, 0.2), (0.15, 0.1, 0.06), 150.0,), "door")]
        for a in (0.0, width - 60.0):  # frame posts and lintel
            lo, hi = _aabb([p0 + along * a, p0 + along * (a + 60.0) + inward * 40.0
                            + up * (height + 60.0)])
            out.append(Box(lo, hi, Surface("paint", (0.9, 0.9, 0.88)), "door frame"))
        lo, hi = _aabb([p0 + up * height, p0 + along * width + inward * 40.0
                        + up * (height + 60.0)])
        out.append(Box(lo, hi, Surface("paint", (0.9, 0.9, 0.88)), "door frame"))
        return out
    if kind == "radiator":
        z0 = 150.0
        lo, hi = _aabb([p0 + off + up * z0, p0 + off + along * width + inward * depth
                        + up * (z0 + height)])
        a = 0.0 if abs(along[0]) > 0.5 else 90.0
        return [Box(lo, hi, Surface("stripes", (0.92, 0.92, 0.9), (0.55, 0.55, 0.55), 30.0, a),
                    "radiator")]
    if kind == "bars":
        out = []
        k = 0 if abs(along[0]) > 0.5 else 1
        n_bars = int(rng.integers(1, 3))
        gap = float(rng.uniform(120.0, 260.0))
        for b in range(n_bars):
            z = float(rng.uniform(850.0, 1300.0)) + b * gap
            r = float(rng.uniform(15.0, 25.0))
            start = p0 + inward * (depth * 0.6) + up * z
            if along[k] < 0:
                start = start + along * width
            out.append(Cylinder(tuple(start), k, width, r,
                                Surface("metal", _pick(rng, [(0.75, 0.75, 0.78),
                                                             (0.55, 0.4, 0.25)])), "bar"))
            for a in (150.0, width - 150.0):  # brackets
                c = p0 + along * a + up * z
                lo, hi = _aabb([c - along * 20 - up * 20, c + along * 20 + up * 20
                                + inward * depth * 0.6])
                out.append(Box(lo, hi, Surface("paint", (0.3, 0.3, 0.3)), "bracket"))
        return out
    if kind == "table":
        out = []
        z = height
        lo, hi = _aabb([p0 + inward * 50.0 + up * (z - 30.0),
                        p0 + inward * (50.0 + depth) + along * width + up * z])
        out.append(Box(lo, hi, Surface("paint", _pick(rng, [(0.6, 0.45, 0.3), (0.85, 0.85, 0.85),
                                                            (0.3, 0.3, 0.32)])), "table top"))
        for a in (40.0, width - 40.0):
            for d in (90.0, 10.0 + depth):
                c = p0 + along * a + inward * d
                out.append(Cylinder((float(c[0]), float(c[1]), 0.0), 2, z - 30.0, 18.0,
                                    Surface("metal", (0.2, 0.2, 0.22)), "table leg"))
        return out
    # poster
    z0 = float(rng.uniform(700.0, min(1500.0, top - height - 100.0)))
    texture = _pick(rng, ["stripes", "checker", "mottled", "stripes", "mottled"])
    c1, c2 = rng.choice(len(_PRINT_COLORS), size=2, replace=False)
    scale = float(rng.uniform(30.0, 120.0)) if texture != "mottled" else float(
        rng.uniform(60.0, 200.0))
    return [Quad(tuple(p0 + inward * 3.0 + up * z0), tuple(along * width), tuple(up * height),
                 Surface(texture, _PRINT_COLORS[int(c1)], _PRINT_COLORS[int(c2)], scale,
                         float(rng.choice([0.0, 90.0, 45.0, 30.0]))), "poster")]


def _stage_points(radius):
    """Points around and on the stage whose lines of sight must stay clear."""
    pts = [(0.0, 0.0, z) for z in (0.0, 700.0, 1400.0, 2100.0)]
    for ang in np.radians(np.arange(0, 360, 30)):
        for z in (0.0, 1000.0, 2100.0):
            pts.append((radius * math.cos(ang), radius * math.sin(ang), z))
    return np.array(pts)


def _segments_hit_box(c, points, lo, hi) -> bool:
    """Whether any segment from ``c`` (3,) to ``points`` (M, 3) meets the box."""
    d = points - c
    d = np.where(np.abs(d) < 1e-9, 1e-9, d)
    t1 = (lo - c) / d
    t2 = (hi - c) / d
    t_near = np.minimum(t1, t2).max(axis=1)
    t_far = np.maximum(t1, t2).min(axis=1)
    return bool(np.any((t_near <= t_far) & (t_far >= 0) & (t_near <= 1)))


# -- the people ------------------------------------------------------------------------------
#: Outfits of tight-fitting clothes with contrasting sleeves (§3.7):
#: (shirt, upper sleeves, lower sleeves, trousers, lower legs), linear RGB.
OUTFITS = (
    ((0.12, 0.2, 0.55), (0.8, 0.12, 0.08), (0.95, 0.78, 0.12), (0.12, 0.12, 0.14),
     (0.32, 0.32, 0.36)),
    ((0.12, 0.5, 0.2), (0.95, 0.5, 0.08), (0.2, 0.3, 0.8), (0.42, 0.27, 0.16),
     (0.2, 0.14, 0.1)),
    ((0.7, 0.1, 0.15), (0.92, 0.92, 0.88), (0.1, 0.12, 0.4), (0.25, 0.28, 0.45),
     (0.12, 0.12, 0.12)),
)
SKIN_TONES = ((0.87, 0.66, 0.52), (0.72, 0.5, 0.36), (0.5, 0.33, 0.22), (0.93, 0.76, 0.64))
HAIR_COLORS = ((0.1, 0.07, 0.05), (0.3, 0.18, 0.08), (0.75, 0.6, 0.3), (0.05, 0.05, 0.05))


@dataclasses.dataclass(frozen=True)
class Appearance:
    """How one person looks.

    Attributes
    ----------
    part_colors : tuple of 11 (3,) float
        Albedo of each part, :data:`PART_NAMES` order, linear RGB.
    hair_color : (3,) float
        The top and back of the head.
    texture_amplitude : float
        Relative albedo variation of the cloth (value noise).
    texture_scale_mm : float
        Size of the cloth's noise cells.
    """

    part_colors: tuple
    hair_color: tuple
    texture_amplitude: float = 0.08
    texture_scale_mm: float = 25.0


def person_appearance(index: int, rng: np.random.Generator) -> Appearance:
    """Outfit ``index`` of :data:`OUTFITS` (people differ) with skin and hair
    drawn from ``rng``: shirt on the torso, one colour on the upper arms,
    another on the lower arms, trousers, a darker shade on the lower legs,
    skin on the head and neck."""
    shirt, upper, lower, trousers, shins = OUTFITS[index % len(OUTFITS)]
    skin = SKIN_TONES[int(rng.integers(len(SKIN_TONES)))]
    hair = HAIR_COLORS[int(rng.integers(len(HAIR_COLORS)))]
    by_part = {"head": skin, "neck": skin, "torso": shirt,
               "l_upper_arm": upper, "r_upper_arm": upper, "l_lower_arm": lower,
               "r_lower_arm": lower, "l_upper_leg": trousers, "r_upper_leg": trousers,
               "l_lower_leg": shins, "r_lower_leg": shins}
    return Appearance(tuple(tuple(by_part[p]) for p in PART_NAMES), tuple(hair))


def shade_people(hits, models, appearances, lighting: Lighting, perm: np.ndarray) -> np.ndarray:
    """Shaded colour of every sample that hits a person.

    Parameters
    ----------
    hits : hiatrack.render.reference.RayHits
    models : sequence of BodyModel
        One per person (for the head's hair line).
    appearances : sequence of Appearance
    lighting : Lighting
    perm : (512,) int
        Noise table (:attr:`Scene.noise_perm`).

    Returns
    -------
    color : (H*s, W*s, 3) float64, linear RGB; 0 where no person is hit.
    """
    person = hits.person.reshape(-1)
    part = hits.part.reshape(-1)
    normals = hits.normal_world.reshape(-1, 3)
    points = hits.point_part.reshape(-1, 3)
    out = np.zeros((person.size, 3))
    for i, (model, look) in enumerate(zip(models, appearances)):
        colors = np.asarray(look.part_colors, dtype=np.float64)
        for k in range(N_PARTS):
            sel = np.flatnonzero((person == i) & (part == k))
            if not sel.size:
                continue
            p = points[sel]
            albedo = np.repeat(colors[k][None], sel.size, axis=0)
            if PART_NAMES[k] == "head":
                shape = model.part_shapes[k]
                zn = p[:, 2] / (shape.a * shape.a3)
                xn = p[:, 0] / (shape.a * shape.a1)
                hair = (zn > 0.35) | ((xn < -0.2) & (zn > -0.45))
                albedo[hair] = look.hair_color
            noise = value_noise(p / look.texture_scale_mm + 31.0 * (k + 11 * i), perm)
            albedo *= (1.0 + look.texture_amplitude * (2 * noise - 1))[:, None]
            out[sel] = np.clip(albedo * lighting.shade(normals[sel])[:, None], 0.0, 1.0)
    return out.reshape(hits.person.shape + (3,))
