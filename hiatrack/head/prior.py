"""Initial feature depths for the head EKF from the warped head model.

Extension (off by default; ``hiatrack head-ekf --init-model``). §5.4 takes
one number from the warped generic model: the depth of the fixed eye
corner ("the depth of the corresponding vertex in the warped model"), and
starts every other feature at a guess (125 or 130 cm). The model warped to
the first (frontal) frame says more: each feature's first-frame ray meets
its surface at a depth. Those depths, with the model scaled about the
camera centre to put the fixed feature at its given depth, are the head's
relief up to the generic model's error; given to the filter as
its initial structure with a std of that size (2 cm by default, where the
guess has 10), they give it the relief that it otherwise learns slowly
from a flat start, linearizing the early frames at a flattened head.
``docs/head_ekf.md`` has what this gains and what it does not.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.errors import HiatrackError

#: Rays intersected with all faces at once, in blocks of this many.
_RAY_BLOCK = 64


def ray_mesh_depths(vertices_cam: np.ndarray, faces: np.ndarray,
                    rays_cam: np.ndarray) -> np.ndarray:
    """Depth of the first surface point along rays from the camera centre.

    The Möller–Trumbore ray–triangle test against every face (both sides
    count), vectorized over faces; the nearest hit in front of the camera.

    Parameters
    ----------
    vertices_cam : (V, 3) float, mm, camera frame (origin at the centre of
        projection, z along the optical axis)
    faces : (F, 3) int
    rays_cam : (R, 3) float
        Ray directions with positive z, e.g. ``(x / f, y / f, 1)`` for the
        ideal pixel ``(x, y)`` relative to the principal point.

    Returns
    -------
    (R,) float64, mm
        The hit's z (its depth from the camera along the optical axis);
        NaN where the ray misses the mesh.
    """
    V = np.asarray(vertices_cam, np.float64)
    F = np.asarray(faces, np.intp)
    d = np.asarray(rays_cam, np.float64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise HiatrackError("ray_mesh_depths: vertices must be (V, 3) and faces (F, 3)")
    if d.ndim != 2 or d.shape[1] != 3:
        raise HiatrackError(f"ray_mesh_depths: rays must be (R, 3), got {d.shape}")
    out = np.full(len(d), np.nan)
    if not len(F) or not len(d):
        return out
    a = V[F[:, 0]]
    e1 = V[F[:, 1]] - a
    e2 = V[F[:, 2]] - a
    s = -a  # ray origin (the camera centre) minus the triangle's first vertex
    q = np.cross(s, e1)  # (F, 3)
    q_e2 = np.einsum("fk,fk->f", q, e2)
    for lo in range(0, len(d), _RAY_BLOCK):
        dd = d[lo:lo + _RAY_BLOCK]
        p = np.cross(dd[:, None, :], e2[None])  # (B, F, 3)
        det = np.einsum("bfk,fk->bf", p, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(np.abs(det) > 1e-12, 1.0 / det, np.nan)
            u = np.einsum("bfk,fk->bf", p, s) * inv
            v = (dd @ q.T) * inv
            t = q_e2[None] * inv
        hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        t = np.where(hit, t, np.inf).min(axis=1)
        out[lo:lo + len(dd)] = np.where(np.isfinite(t), t * dd[:, 2], np.nan)
    return out


def model_feature_depths(vertices_cam: np.ndarray, faces: np.ndarray, uv: np.ndarray,
                         focal_px: float) -> np.ndarray:
    """Depths at which the features' rays meet a head model.

    Parameters
    ----------
    vertices_cam : (V, 3) float, mm
        The warped model (``hiatrack head-ekf warp``), in the camera frame
        of the frame that ``uv`` is from.
    faces : (F, 3) int
    uv : (N, 2) float, ideal pixels relative to the principal point (``v``
        in ``fx`` units: the filter's coordinates); NaN: not seen
    focal_px : float

    Returns
    -------
    (N,) float64, mm
        NaN for features not seen or whose ray misses the model.
    """
    uv = np.asarray(uv, np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise HiatrackError(f"model_feature_depths: uv must be (N, 2), got {uv.shape}")
    depth = np.full(len(uv), np.nan)
    seen = np.all(np.isfinite(uv), axis=1)
    rays = np.column_stack([uv[seen] / float(focal_px), np.ones(int(seen.sum()))])
    depth[seen] = ray_mesh_depths(vertices_cam, faces, rays)
    return depth


def with_model_depths(config, vertices_cam: np.ndarray, faces: np.ndarray,
                      uv_first: np.ndarray, depth_std_mm: float,
                      model_centre_depth_mm: float | None = None):
    """An EKF config whose first-frame features start at the model's depths.

    Parameters
    ----------
    config : :class:`~hiatrack.sfm.ekf.EkfConfig`
    vertices_cam, faces
        The warped model in the camera frame of the filter's first frame.
    uv_first : (N, 2) float, the filter's coordinates of the first frame
        (NaN: not seen)
    depth_std_mm : float
        Initial std of those depths (``--model-depth-std``).
    model_centre_depth_mm : float, optional
        Depth of the model's head centre (the warp's ``Z0``).

    Returns
    -------
    config : EkfConfig
        The model is scaled about the camera centre so that the fixed
        feature's depth is ``config.fixed_depth_mm`` (the same image, the
        model's shape, the fixed feature's scale): every depth of
        :func:`model_feature_depths` times ``fixed_depth_mm / model depth of
        the fixed feature``. Those depths and ``depth_std_mm`` are added to
        ``feature_depths_mm`` and ``feature_depth_stds_mm`` for every
        feature whose ray meets the model, except the fixed feature and
        those that ``config`` gives a depth already. With
        ``model_centre_depth_mm`` and no ``config.centre_depth_mm``, the
        rotation centre's depth is the model's centre's, scaled the same
        way (its x, y stay those of the filter's default).
    n_set : int
        How many features got a model depth.
    """
    if not (np.isfinite(depth_std_mm) and depth_std_mm > 0):
        raise HiatrackError(f"the model depths' std must be positive and finite, got "
                            f"{depth_std_mm!r}")
    fixed = int(config.fixed_feature)
    depth = model_feature_depths(vertices_cam, faces, uv_first, config.focal_px)
    if not np.isfinite(depth[fixed]):
        raise HiatrackError("the fixed feature's first-frame ray misses the head model")
    scale = float(config.fixed_depth_mm) / depth[fixed]
    depth = depth * scale
    centre = config.centre_depth_mm
    if centre is None and model_centre_depth_mm is not None:
        centre = float(model_centre_depth_mm) * scale
    given = {int(i) for i, _ in config.feature_depths_mm} | {fixed}
    use = [int(i) for i in np.flatnonzero(np.isfinite(depth)) if int(i) not in given]
    config = dataclasses.replace(
        config,
        feature_depths_mm=tuple(config.feature_depths_mm) + tuple(
            (i, float(depth[i])) for i in use),
        feature_depth_stds_mm=tuple(config.feature_depth_stds_mm) + tuple(
            (i, float(depth_std_mm)) for i in use),
        centre_depth_mm=centre)
    return config, len(use)
