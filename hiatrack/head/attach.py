"""Head shape from occluding contours: attachment points (§5.3, Figures
5.7–5.8).

In every frame the model is animated with the EKF's motion; the vertices on
its occluding contour (those of an edge between a face turned towards and a
face turned away from the camera) are found, and each head-outline point's
ray is matched to the contour vertex it passes closest to. The point of the
ray nearest that vertex is the attachment point; moved into the head frame,
the attachment points of all frames make a point cloud around the head, and
the outlines of consecutive frames, resampled to the same count, a mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.head.shape import HeadMesh


@dataclass(frozen=True, eq=False)
class Attachments:
    """Attachment points of a sequence.

    Attributes
    ----------
    points_head : (M, 3) float64, mm, head frame
    frame_index : (M,) int64
        Row of the frame (into the poses given).
    outline_param : (M,) float64
        Position along the frame's outline, in [0, 1).
    ray_distance : (M,) float64, mm
        Distance from the ray to its contour vertex.
    """

    points_head: np.ndarray
    frame_index: np.ndarray
    outline_param: np.ndarray
    ray_distance: np.ndarray


def _edges_faces(faces: np.ndarray):
    """Unique edges (E, 2) and the two faces of each (E, 2); -1 on a border."""
    f = np.asarray(faces)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    owner = np.tile(np.arange(len(f)), 3)
    key = np.sort(e, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, owner = key[order], owner[order]
    uniq, start, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    two = np.full((len(uniq), 2), -1, np.int64)
    two[:, 0] = owner[start]
    has2 = counts >= 2
    two[has2, 1] = owner[start[has2] + 1]
    return uniq, two


def occluding_vertices(mesh: HeadMesh, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Indices of the vertices on the occluding contour of the mesh posed by
    ``x -> R x + t`` (camera at the origin)."""
    v = mesh.vertices @ np.asarray(R).T + np.asarray(t)
    f = mesh.faces
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    front = np.sum(fn * v[f].mean(axis=1), axis=1) < 0
    edges, two = _edges_faces(f)
    ok = two[:, 1] >= 0
    rim = ok & (front[two[:, 0]] != np.where(ok, front[np.maximum(two[:, 1], 0)], False))
    return np.unique(edges[rim])


def attachment_points(mesh_head: HeadMesh, rotations: np.ndarray, translations: np.ndarray,
                      outlines: list, focal_px: float, principal_point, *,
                      max_distance_mm: float = 30.0) -> Attachments:
    """Attachment points of every frame.

    Parameters
    ----------
    mesh_head : HeadMesh
        The (warped) model in the head frame of the motion.
    rotations : (T, 3, 3) float
        Head -> camera.
    translations : (T, 3) float, mm
    outlines : list of T (K_t, 2) float arrays, px
        Head outlines (closed, in order); an empty array skips a frame.
    focal_px : float
    principal_point : (2,) float, px
    max_distance_mm : float
        Matches whose ray passes farther from the vertex are dropped.

    Returns
    -------
    Attachments
    """
    pp = np.asarray(principal_point, np.float64)
    pts, fidx, param, dist = [], [], [], []
    for k, outline in enumerate(outlines):
        outline = np.asarray(outline, np.float64)
        R, t = np.asarray(rotations[k]), np.asarray(translations[k])
        if len(outline) == 0 or not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            continue
        rim = occluding_vertices(mesh_head, R, t)
        if not len(rim):
            continue
        p = mesh_head.vertices[rim] @ R.T + t                        # (V, 3) camera
        d = np.column_stack([(outline - pp) / focal_px, np.ones(len(outline))])
        d /= np.linalg.norm(d, axis=1, keepdims=True)               # (K, 3)
        along = d @ p.T                                              # (K, V)
        perp2 = np.sum(p * p, axis=1)[None] - along ** 2
        j = np.argmin(perp2, axis=1)
        s = along[np.arange(len(d)), j]
        dd = np.sqrt(np.maximum(perp2[np.arange(len(d)), j], 0.0))
        keep = (dd <= max_distance_mm) & (s > 0)
        x_cam = d[keep] * s[keep, None]
        pts.append((x_cam - t) @ R)                                  # R^T (x - t)
        fidx.append(np.full(int(keep.sum()), k, np.int64))
        param.append(np.flatnonzero(keep) / len(outline))
        dist.append(dd[keep])
    if not pts:
        z = np.zeros(0)
        return Attachments(np.zeros((0, 3)), z.astype(np.int64), z, z)
    return Attachments(np.concatenate(pts), np.concatenate(fidx), np.concatenate(param),
                       np.concatenate(dist))


def attachment_mesh(att: Attachments, samples: int = 48):
    """A mesh through the attachment points: each frame's outline resampled
    to ``samples`` points by its outline parameter (periodic linear
    interpolation), consecutive frames joined by triangle strips (Figure
    5.7).

    Returns
    -------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    """
    frames = np.unique(att.frame_index)
    rings = []
    grid = np.arange(samples) / samples
    for k in frames:
        sel = att.frame_index == k
        if sel.sum() < 3:
            continue
        s = att.outline_param[sel]
        p = att.points_head[sel]
        order = np.argsort(s)
        s, p = s[order], p[order]
        s_ext = np.concatenate([s - 1, s, s + 1])
        p_ext = np.concatenate([p, p, p])
        rings.append(np.column_stack([np.interp(grid, s_ext, p_ext[:, c]) for c in range(3)]))
    if len(rings) < 2:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64)
    verts = np.concatenate(rings)
    faces = []
    for r in range(len(rings) - 1):
        a0, b0 = r * samples, (r + 1) * samples
        for i in range(samples):
            j = (i + 1) % samples
            faces.append((a0 + i, b0 + i, b0 + j))
            faces.append((a0 + i, b0 + j, a0 + j))
    return verts, np.array(faces, np.int64)
