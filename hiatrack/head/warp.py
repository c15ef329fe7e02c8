"""Warping the generic head model to a frontal view (§5.3, Figure 5.1b)
and texture mapping it from that view (Figure 5.1c).

The landmarks' image positions are back-projected onto the plane
``Z = Z0`` (the distance from the camera to the centre of the head, which
sets the model's scale). The same Delaunay triangulation is laid over the
model's landmark XY and the image landmarks' XY; every other vertex keeps
its barycentric coordinates in its model triangle and takes the same
combination of the image triangle's corners (a vertex outside every
triangle uses the triangle it is least outside of, extrapolated linearly).
Z is scaled by the ratio of the eye distance in the warped and the generic
model, and the head is centred at depth ``Z0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.head.shape import HeadMesh

_EYES = (("r_eye_outer", "r_eye_inner"), ("l_eye_outer", "l_eye_inner"))


@dataclass(frozen=True, eq=False)
class WarpResult:
    """A warped model.

    Attributes
    ----------
    mesh : HeadMesh
        Vertices in the frontal view's camera frame, mm.
    z_scale : float
        The eye-distance ratio applied to Z.
    triangles : (K, 3) int
        The landmark triangulation (indices into ``landmark_names``).
    landmark_names : tuple of str
        The landmarks used.
    """

    mesh: HeadMesh
    z_scale: float
    triangles: np.ndarray
    landmark_names: tuple


def barycentric(points_xy: np.ndarray, tri_xy: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (M, K, 3) of points (M, 2) in triangles
    (K, 3, 2)."""
    a, b, c = tri_xy[:, 0], tri_xy[:, 1], tri_xy[:, 2]
    v0, v1 = b - a, c - a
    det = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    d = points_xy[:, None, :] - a[None]
    l1 = (d[..., 0] * v1[None, :, 1] - d[..., 1] * v1[None, :, 0]) / det[None]
    l2 = (v0[None, :, 0] * d[..., 1] - v0[None, :, 1] * d[..., 0]) / det[None]
    return np.stack([1 - l1 - l2, l1, l2], axis=-1)


def warp_to_frontal(model: HeadMesh, landmarks_px: dict, focal_px: float, principal_point,
                    depth_mm: float) -> WarpResult:
    """Warp a head model (head frame, frontal pose) to image landmarks.

    Parameters
    ----------
    model : HeadMesh
        Generic model, head frame (x right, y down, face towards -z).
    landmarks_px : dict of str to (2,) float
        Landmark pixel positions in the frontal view (names of
        :data:`~hiatrack.head.shape.LANDMARKS`; others are ignored).
    focal_px : float
    principal_point : (2,) float, px
    depth_mm : float
        ``Z0``.

    Returns
    -------
    WarpResult

    Raises
    ------
    HiatrackError
        Fewer than four usable landmarks, the four eye corners missing, or
        a degenerate triangulation.
    """
    from scipy.spatial import Delaunay

    names = tuple(n for n in model.landmarks if n in landmarks_px)
    missing_eyes = [n for pair in _EYES for n in pair if n not in landmarks_px]
    if missing_eyes:
        raise HiatrackError(f"warp: the eye corners set the depth scale; missing "
                            f"{', '.join(missing_eyes)}")
    if len(names) < 4:
        raise HiatrackError(f"warp: needs at least 4 model landmarks, got {len(names)} "
                            f"({', '.join(names)})")
    pp = np.asarray(principal_point, np.float64)
    img = np.array([landmarks_px[n] for n in names], np.float64)
    img_xy = (img - pp) * depth_mm / focal_px
    mod_xy = np.array([model.vertices[model.landmarks[n], :2] for n in names])
    try:
        tri = Delaunay(mod_xy).simplices
    except Exception as exc:  # scipy raises QhullError for collinear input
        raise HiatrackError(f"warp: cannot triangulate the model landmarks ({exc})") from None
    lam = barycentric(model.vertices[:, :2], mod_xy[tri])
    best = np.argmax(lam.min(axis=2), axis=1)  # containing triangle, or least outside
    w = lam[np.arange(len(lam)), best]
    xy = np.einsum("mk,mkd->md", w, img_xy[tri[best]])

    def eye_distance(points_xy):
        centres = [np.mean([points_xy[names.index(n)] for n in pair], axis=0) for pair in _EYES]
        return float(np.linalg.norm(centres[0] - centres[1]))

    z_scale = eye_distance(img_xy) / eye_distance(mod_xy)
    verts = np.column_stack([xy, depth_mm + z_scale * model.vertices[:, 2]])
    return WarpResult(HeadMesh(verts, model.faces.copy(), dict(model.landmarks)), z_scale,
                      tri, names)


def texture_colors(mesh: HeadMesh, image_bgr: np.ndarray, focal_px: float,
                   principal_point) -> np.ndarray:
    """Vertex colours (V, 3) uint8 RGB sampled from the frontal image at the
    projections of the vertices that face the camera; the others take the
    colour of the nearest facing vertex (texture mapping, Figure 5.1c)."""
    from scipy.spatial import cKDTree

    v = mesh.vertices
    pp = np.asarray(principal_point, np.float64)
    px = focal_px * v[:, :2] / v[:, 2:3] + pp
    n = mesh.vertex_normals()
    facing = np.sum(n * -v, axis=1) > 0
    img = np.asarray(image_bgr)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    h, w = img.shape[:2]
    inside = facing & (px[:, 0] >= 0) & (px[:, 0] <= w - 1) & (px[:, 1] >= 0) & \
        (px[:, 1] <= h - 1)
    colors = np.full((len(v), 3), 128, np.uint8)
    if not inside.any():
        return colors
    cols = np.round(px[inside]).astype(int)
    colors[inside] = img[cols[:, 1], cols[:, 0], ::-1]
    if (~inside).any():
        _, j = cKDTree(v[inside]).query(v[~inside])
        colors[~inside] = colors[np.flatnonzero(inside)[j]]
    return colors
