"""A procedural head: a smooth closed surface, its triangle mesh and named
landmarks (our own construction, deterministic; §5.3 and Figure 5.1a).

Head frame: origin at the head centre (about ear level, halfway between
face and back), x towards the viewer's right in a frontal view (the
subject's left), y down, z into the head (the face looks along -z). So a
head seen frontally by a camera has the camera's axes.

The surface is a radial function over directions
``d(lat, lon) = (cos lat sin lon, -sin lat, -cos lat cos lon)``: latitude
+90° at the top of the head, longitude 0 at the face and +90° at the
subject's left ear. Its radius is an ellipsoid with separate front / back and
top / bottom semi-axes, plus Gaussian bumps for the nose, the brows, the
lips and the chin, with the jaw narrowing below the ears.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Landmarks of the generic model (the features of §5.4 used for warping):
#: name -> (latitude, longitude), degrees.
LANDMARKS = {
    "r_eye_outer": (12.0, -31.0),
    "r_eye_inner": (12.0, -11.0),
    "l_eye_inner": (12.0, 11.0),
    "l_eye_outer": (12.0, 31.0),
    "r_nostril": (-14.0, -8.0),
    "l_nostril": (-14.0, 8.0),
    "r_mouth": (-32.0, -17.0),
    "l_mouth": (-32.0, 17.0),
    "chin": (-62.0, 0.0),
    "top": (90.0, 0.0),
    "r_side": (0.0, -90.0),
    "l_side": (0.0, 90.0),
}

#: Landmarks that the warp places by their image position in a frontal view.
WARP_LANDMARKS = tuple(LANDMARKS)


@dataclass(frozen=True)
class HeadShape:
    """Parameters of the procedural head (mm; angles in degrees).

    Attributes
    ----------
    half_width : float
        Semi-axis along x (ear to ear / 2).
    half_height_top, half_height_bottom : float
        Semi-axes up (to the crown) and down (to under the chin).
    half_depth_front, half_depth_back : float
        Semi-axes to the face and to the back of the head.
    nose_height : float
        Height of the nose bump above the ellipsoid.
    nose_lat : float
        Latitude of the nose bump's centre.
    brow_height, lip_height, chin_height : float
        Bumps of the brows, lips and chin.
    jaw_taper : float
        Fraction by which the width shrinks from ear level to the chin.
    """

    half_width: float = 76.0
    half_height_top: float = 122.0
    half_height_bottom: float = 112.0
    half_depth_front: float = 96.0
    half_depth_back: float = 102.0
    nose_height: float = 22.0
    nose_lat: float = -6.0
    brow_height: float = 5.0
    lip_height: float = 6.0
    chin_height: float = 6.0
    jaw_taper: float = 0.22

    def directions(self, lat_deg, lon_deg) -> np.ndarray:
        """(*, 3) unit directions of ``(lat, lon)`` in degrees."""
        lat, lon = np.radians(lat_deg), np.radians(lon_deg)
        return np.stack([np.cos(lat) * np.sin(lon), -np.sin(lat), -np.cos(lat) * np.cos(lon)],
                        axis=-1)

    def surface(self, lat_deg, lon_deg) -> np.ndarray:
        """Surface points (*, 3), mm, head frame, at ``(lat, lon)`` degrees."""
        lat = np.asarray(lat_deg, dtype=np.float64)
        lon = np.asarray(lon_deg, dtype=np.float64)
        d = self.directions(lat, lon)
        b = np.where(d[..., 1] < 0, self.half_height_top, self.half_height_bottom)
        c = np.where(d[..., 2] < 0, self.half_depth_front, self.half_depth_back)
        rho = 1.0 / np.sqrt((d[..., 0] / self.half_width) ** 2 + (d[..., 1] / b) ** 2
                            + (d[..., 2] / c) ** 2)
        lon_w = (lon + 180.0) % 360.0 - 180.0

        def bump(lat0, lon0, s_lat, s_lon):
            return np.exp(-0.5 * (((lat - lat0) / s_lat) ** 2 + ((lon_w - lon0) / s_lon) ** 2))

        rho = rho + self.nose_height * bump(self.nose_lat, 0.0, 9.0, 5.5)
        rho = rho + self.brow_height * (bump(20.0, -20.0, 5.0, 12.0) + bump(20.0, 20.0, 5.0, 12.0))
        rho = rho + self.lip_height * bump(-30.0, 0.0, 5.0, 12.0)
        rho = rho + self.chin_height * bump(-58.0, 0.0, 7.0, 12.0)
        p = rho[..., None] * d
        # jaw: narrower below ear level (smoothstep in y from 0 to the chin)
        s = np.clip(p[..., 1] / self.half_height_bottom, 0.0, 1.0)
        p[..., 0] *= 1.0 - self.jaw_taper * s * s * (3 - 2 * s)
        return p

    def normals(self, lat_deg, lon_deg, step_deg: float = 1e-3) -> np.ndarray:
        """Outward unit normals (*, 3) by central differences of
        :meth:`surface` (latitudes clipped to ±89.9° at the poles)."""
        lat = np.clip(np.asarray(lat_deg, dtype=np.float64), -89.9, 89.9)
        lon = np.asarray(lon_deg, dtype=np.float64)
        d_lat = self.surface(lat + step_deg, lon) - self.surface(lat - step_deg, lon)
        d_lon = self.surface(lat, lon + step_deg) - self.surface(lat, lon - step_deg)
        n = np.cross(d_lon, d_lat)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        # outward: away from the centre
        sign = np.sign(np.sum(n * self.surface(lat, lon), axis=-1, keepdims=True))
        return n * np.where(sign == 0, 1.0, sign)

    def landmark_points(self) -> dict:
        """Name -> (3,) point of every landmark in :data:`LANDMARKS`."""
        return {k: self.surface(*v) for k, v in LANDMARKS.items()}


@dataclass(frozen=True, eq=False)
class HeadMesh:
    """A triangle mesh with named landmark vertices.

    Attributes
    ----------
    vertices : (V, 3) float64, mm, head frame
    faces : (F, 3) int64
        Counter-clockwise seen from outside (outward normals).
    landmarks : dict of str to int
        Name -> vertex index.
    """

    vertices: np.ndarray
    faces: np.ndarray
    landmarks: dict

    def landmark_points(self) -> dict:
        return {k: self.vertices[i] for k, i in self.landmarks.items()}

    def vertex_normals(self) -> np.ndarray:
        """(V, 3) area-weighted outward vertex normals."""
        v = self.vertices
        f = self.faces
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        vn = np.zeros_like(v)
        for k in range(3):
            np.add.at(vn, f[:, k], fn)
        return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)

    def face_normals(self) -> np.ndarray:
        """(F, 3) unit outward face normals."""
        v, f = self.vertices, self.faces
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        return fn / np.maximum(np.linalg.norm(fn, axis=1, keepdims=True), 1e-300)

    def transformed(self, R: np.ndarray, t: np.ndarray) -> HeadMesh:
        """The mesh moved by ``x -> R x + t``."""
        return HeadMesh(self.vertices @ np.asarray(R).T + np.asarray(t), self.faces,
                        dict(self.landmarks))


def head_mesh(shape: HeadShape = HeadShape(), n_lat: int = 36, n_lon: int = 48) -> HeadMesh:
    """Triangulate a :class:`HeadShape` on a latitude-longitude grid.

    Parameters
    ----------
    shape : HeadShape
    n_lat : int
        Latitude bands (rings ``n_lat - 1`` plus the two poles).
    n_lon : int
        Vertices per ring.

    Returns
    -------
    HeadMesh
        The vertex nearest to each landmark's direction is moved onto the
        landmark's surface point and carries its name (the top of the head is
        the north pole).
    """
    lats = np.linspace(90.0, -90.0, n_lat + 1)[1:-1]
    lons = np.linspace(-180.0, 180.0, n_lon, endpoint=False)
    LA, LO = np.meshgrid(lats, lons, indexing="ij")
    grid_lat = np.concatenate([[90.0], LA.ravel(), [-90.0]])
    grid_lon = np.concatenate([[0.0], LO.ravel(), [0.0]])
    verts = shape.surface(grid_lat, grid_lon)
    faces = []
    ring = lambda i, j: 1 + i * n_lon + (j % n_lon)  # noqa: E731
    south = 1 + (n_lat - 1) * n_lon
    for j in range(n_lon):
        faces.append((0, ring(0, j + 1), ring(0, j)))
        faces.append((south, ring(n_lat - 2, j), ring(n_lat - 2, j + 1)))
    for i in range(n_lat - 2):
        for j in range(n_lon):
            a, b = ring(i, j), ring(i, j + 1)
            c, d = ring(i + 1, j), ring(i + 1, j + 1)
            faces.append((a, b, d))
            faces.append((a, d, c))
    faces = np.array(faces, dtype=np.int64)
    # orient outward
    v = verts
    fn = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    if np.sum(fn * v[faces].mean(axis=1)) < 0:
        faces = faces[:, ::-1].copy()
    landmarks = {}
    dirs = verts / np.linalg.norm(verts, axis=1, keepdims=True)
    for name, (la, lo) in LANDMARKS.items():
        target = shape.directions(la, lo)
        free = np.ones(len(verts), bool)
        free[list(landmarks.values())] = False
        idx = int(np.argmax(np.where(free, dirs @ target, -np.inf)))
        verts[idx] = shape.surface(la, lo)
        landmarks[name] = idx
    return HeadMesh(verts, faces, landmarks)


def generic_head_mesh() -> HeadMesh:
    """The generic head model shipped with hiatrack (Figure 5.1a): the
    default :class:`HeadShape` on a 36 x 48 grid (1682 vertices)."""
    return head_mesh(HeadShape())
