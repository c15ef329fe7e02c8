"""Shaded renderings of the posed body mesh with pyrender (OpenGL through
EGL, offscreen), for overlays and documentation figures only: the tracker's
own synthesis (§3.5) is :mod:`hiatrack.render.synthesis`.

Cameras
-------
A :class:`~hiatrack.camera.Camera` (OpenCV: ``x_cam = R X + t``, camera
looking down +z, image y down, pixel origin at the centre of the top-left
pixel) becomes a pyrender camera as follows (:func:`opencv_to_opengl_pose`,
:func:`opengl_intrinsics`):

* pose (camera to world, OpenGL axes: x right, y up, looking down -z):
  ``[[Rᵀ diag(1, -1, -1), C], [0, 1]]`` with ``C = -Rᵀ t`` the centre;
* ``IntrinsicsCamera(fx, fy, cx + 0.5, cy + 0.5)``: OpenGL window
  coordinates put pixel centres at half-integers, OpenCV at integers.

Lens distortion
---------------
With ``distortion=True`` (the default) the view is rendered as an ideal
pinhole image (with a margin wide enough to cover the lens's field of view)
and warped through the camera's distortion with ``cv2.remap``: the map,
computed once per camera, holds for every output pixel the ideal pixel
:meth:`~hiatrack.camera.Camera.undistort_pixels` gives. Colour and alpha are
interpolated bilinearly, depth and labels taken from the nearest ideal
pixel (so they are never blended across an edge, and may sit up to half an
ideal pixel off). ``distortion=False`` ignores the lens.

Headless machines
-----------------
pyrender needs ``libgl1 libegl1`` (Mesa's software renderer, llvmpipe, is
enough). This module sets ``PYOPENGL_PLATFORM=egl`` (unless set) and
``PYGLET_HEADLESS=1`` before importing pyrender, and defines ``np.infty``
(removed in numpy 2, still used by pyrender 0.1.45). Everything heavy is
imported inside functions; when OpenGL cannot start, :class:`ShadedRenderer`
raises a :class:`~hiatrack.errors.HiatrackError` saying what to install.
"""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np

from hiatrack.errors import HiatrackError

#: The one-line hint given when OpenGL through EGL cannot start.
EGL_HINT = ("shaded overlay needs OpenGL through EGL: apt-get install libgl1 libegl1 "
            "(and PYOPENGL_PLATFORM=egl)")

_GL_FROM_CV = np.diag([1.0, -1.0, -1.0])


# --------------------------------------------------------------------------
# camera conversion (pure numpy)
# --------------------------------------------------------------------------
def opencv_to_opengl_pose(R_world_to_cam: np.ndarray, t_world_to_cam: np.ndarray) -> np.ndarray:
    """pyrender camera pose of an OpenCV camera.

    Parameters
    ----------
    R_world_to_cam : (3, 3) float
    t_world_to_cam : (3,) float, mm
        OpenCV extrinsics: ``x_cam = R X + t``.

    Returns
    -------
    pose_cam_to_world : (4, 4) float64
        OpenGL camera (x right, y up, looking down -z) to world.
    """
    R = np.asarray(R_world_to_cam, dtype=np.float64)
    t = np.asarray(t_world_to_cam, dtype=np.float64).reshape(3)
    pose = np.eye(4)
    pose[:3, :3] = R.T @ _GL_FROM_CV
    pose[:3, 3] = -R.T @ t
    return pose


def opengl_to_opencv_pose(pose_cam_to_world: np.ndarray):
    """Inverse of :func:`opencv_to_opengl_pose`.

    Returns
    -------
    R_world_to_cam : (3, 3) float64
    t_world_to_cam : (3,) float64, mm
    """
    pose = np.asarray(pose_cam_to_world, dtype=np.float64)
    R = (pose[:3, :3] @ _GL_FROM_CV).T
    return R, -R @ pose[:3, 3]


def opengl_intrinsics(K: np.ndarray):
    """``(fx, fy, cx, cy)`` for ``pyrender.IntrinsicsCamera`` from an OpenCV
    matrix ``K`` (3, 3): the principal point moves by +0.5 px because OpenGL
    puts pixel centres at half-integer window coordinates (and pyrender's
    image rows run top to bottom, like OpenCV's)."""
    K = np.asarray(K, dtype=np.float64)
    return float(K[0, 0]), float(K[1, 1]), float(K[0, 2]) + 0.5, float(K[1, 2]) + 0.5


def opengl_projection(K: np.ndarray, size, znear: float, zfar: float) -> np.ndarray:
    """The (4, 4) OpenGL projection matrix pyrender's ``IntrinsicsCamera``
    builds for :func:`opengl_intrinsics` ``(K)`` and an image ``size``
    (w, h) — written out so that the conversion can be tested without
    OpenGL."""
    fx, fy, cx, cy = opengl_intrinsics(K)
    w, h = size
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * fx / w
    P[1, 1] = 2.0 * fy / h
    P[0, 2] = 1.0 - 2.0 * cx / w
    P[1, 2] = 2.0 * cy / h - 1.0
    P[3, 2] = -1.0
    P[2, 2] = (zfar + znear) / (znear - zfar)
    P[2, 3] = 2.0 * zfar * znear / (znear - zfar)
    return P


# --------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ShadedView:
    """One rendered view.

    Attributes
    ----------
    rgba : (H, W, 4) uint8
        Shaded colour (RGB) and coverage (alpha, 0 where nothing was drawn,
        fractional on anti-aliased edges).
    depth : (H, W) float32, mm
        Camera-frame z (the OpenCV camera's, = distance along the optical
        axis) of the nearest surface; 0 where nothing was drawn. Sampled at
        pixel centres when labels were rendered (then ``depth > 0`` is
        exactly ``labels > 0``), otherwise at one of the shaded pass's
        multisample points (within half a pixel of the centre).
    labels : (H, W) uint8 or None
        Part label of each pixel (``k + 1`` for ``PART_NAMES[k]``, 0
        background), unblended; None unless asked for.
    """

    rgba: np.ndarray
    depth: np.ndarray
    labels: np.ndarray | None = None

    @property
    def mask(self) -> np.ndarray:
        """(H, W) bool: pixels at least half covered by the body."""
        return self.rgba[:, :, 3] >= 128

    @property
    def bgr(self) -> np.ndarray:
        """(H, W, 3) uint8 shaded colour in OpenCV's channel order."""
        return np.ascontiguousarray(self.rgba[:, :, 2::-1])


def composite(image: np.ndarray, view: ShadedView | np.ndarray, *,
              alpha: float = 1.0) -> np.ndarray:
    """Blend a rendering over an image.

    ``out = image (1 - a) + rgb a`` with ``a = alpha × coverage``.

    Parameters
    ----------
    image : (H, W) or (H, W, 3|4) uint8
        Grey or BGR(A).
    view : ShadedView or (H, W, 4) uint8 RGBA
    alpha : float in [0, 1]
        Opacity of the body.

    Returns
    -------
    out : (H, W, 3) uint8, BGR
    """
    from hiatrack.render.overlay import to_bgr

    out = to_bgr(image)
    rgba = view.rgba if isinstance(view, ShadedView) else np.asarray(view)
    if rgba.shape != out.shape[:2] + (4,) or rgba.dtype != np.uint8:
        raise HiatrackError(f"shaded overlay: rendering {rgba.dtype} {rgba.shape} does not "
                            f"match the image {out.shape[:2]}")
    if not 0.0 <= float(alpha) <= 1.0:
        raise HiatrackError(f"shaded overlay: alpha must lie in [0, 1], got {alpha}")
    a = rgba[:, :, 3:4].astype(np.float32) * np.float32(alpha / 255.0)
    blend = out.astype(np.float32) * (1.0 - a) + rgba[:, :, 2::-1].astype(np.float32) * a
    return np.clip(np.rint(blend), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------
# pyrender
# --------------------------------------------------------------------------
def _import_pyrender():
    """Import pyrender headless (EGL), or raise HiatrackError with the fix."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    os.environ.setdefault("PYGLET_HEADLESS", "1")
    if "infty" not in np.__dict__:
        np.infty = np.inf  # noqa: NPY201 (numpy 2 removed it; pyrender 0.1.45 uses it)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            import pyrender
    except ModuleNotFoundError as exc:
        if exc.name in ("pyrender", "trimesh", "OpenGL"):
            raise HiatrackError(f"shaded overlay needs pyrender: pip install pyrender "
                                f"({exc.name} is not installed)") from None
        raise HiatrackError(f"{EGL_HINT}; {_one_line(exc)}") from None
    except Exception as exc:  # OpenGL / EGL libraries missing or unusable
        raise HiatrackError(f"{EGL_HINT}; {_one_line(exc)}") from None
    return pyrender


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip()


@dataclasses.dataclass(frozen=True)
class _Warp:
    """Distortion warp of one camera: render ``size`` with principal point
    shifted by ``offset``, then ``cv2.remap`` with ``map_x``, ``map_y``."""

    size: tuple[int, int]
    offset: tuple[int, int]
    map_x: np.ndarray | None
    map_y: np.ndarray | None


def _warp_for(camera, distortion: bool, max_margin: float = 0.5) -> _Warp:
    """Render size, principal-point offset and remap tables of a camera.

    The margin on each side is what the ideal pixels of the image's
    distorted pixels reach beyond it (plus 2 px), at most ``max_margin``
    times the image size; pixels whose lens model does not invert (the
    round trip misses by > 0.01 px) stay empty.
    """
    w, h = camera.size
    if not distortion or camera.dist.size == 0 or not np.any(camera.dist):
        return _Warp((w, h), (0, 0), None, None)
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    px = np.stack([xs.ravel(), ys.ravel()], axis=1)
    ideal = camera.undistort_pixels(px)
    back = camera.normalized_to_pixels((ideal - camera.K[:2, 2]) / np.diag(camera.K)[:2])
    good = np.all(np.isfinite(ideal), axis=1) & (np.max(np.abs(back - px), axis=1) < 0.01)
    lim_x, lim_y = max_margin * w, max_margin * h
    good &= ((ideal[:, 0] > -lim_x) & (ideal[:, 0] < w - 1 + lim_x)
             & (ideal[:, 1] > -lim_y) & (ideal[:, 1] < h - 1 + lim_y))
    if not good.any():
        raise HiatrackError(f"camera {camera.name!r}: lens distortion does not invert "
                            "anywhere in the image")
    gi = ideal[good]
    left = int(np.ceil(max(0.0, -gi[:, 0].min()))) + 2
    top = int(np.ceil(max(0.0, -gi[:, 1].min()))) + 2
    right = int(np.ceil(max(0.0, gi[:, 0].max() - (w - 1)))) + 2
    bottom = int(np.ceil(max(0.0, gi[:, 1].max() - (h - 1)))) + 2
    ideal[~good] = -1e6
    map_x = (ideal[:, 0] + left).astype(np.float32).reshape(h, w)
    map_y = (ideal[:, 1] + top).astype(np.float32).reshape(h, w)
    return _Warp((w + left + right, h + top + bottom), (left, top), map_x, map_y)


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted vertex normals of a mesh whose faces are
    counter-clockwise seen from outside (parts share no vertices, so each
    part's normals are its own)."""
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                  vertices[faces[:, 2]] - vertices[faces[:, 0]])
    n = np.zeros_like(vertices)
    idx = faces.ravel()
    for axis in range(3):
        n[:, axis] = np.bincount(idx, weights=np.repeat(fn[:, axis], 3),
                                 minlength=len(vertices))
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(norm > 0, norm, 1.0)


def _round_up(n: int, step: int = 32) -> int:
    return -(-int(n) // step) * step


class ShadedRenderer:
    """Shaded, per-part coloured renderings of a body model (pyrender, EGL).

    Holds one OpenGL context (a ``pyrender.OffscreenRenderer``), reused from
    view to view, and the distortion warp of each camera it has seen; free
    the context with :meth:`delete` or use the renderer as a context manager.
    The offscreen framebuffers follow the render size (the camera's, plus
    the distortion margin, rounded up to 32 px so that the views of a rig
    usually share one size); a change of size reallocates them (~5 ms).
    There is deliberately one context, not one per size: pyrender's EGL
    ``delete()`` terminates the EGL display that all its contexts share.

    Parameters
    ----------
    colors_rgb : (11, 3) uint8
        Colour of each part in :data:`~hiatrack.body.pose.PART_NAMES` order
        (default :data:`~hiatrack.render.overlay.PART_COLORS_RGB`), as
        displayed (sRGB) where the surface faces the light.
    n_u, n_v : int
        Mesh resolution of each part (:meth:`BodyModel.mesh_arrays`).
    ambient : float
        Ambient light level, 0..1.
    light_intensity : float
        Strength of the light at the camera (a head light).

    Raises
    ------
    HiatrackError
        When pyrender is not installed or OpenGL through EGL cannot start
        (the message names what to install); raised by the first render.
    """

    def __init__(self, *, colors_rgb=None, n_u: int = 17, n_v: int = 24,
                 ambient: float = 0.35, light_intensity: float = 2.5):
        from hiatrack.render.overlay import PART_COLORS_RGB

        colors = np.asarray(PART_COLORS_RGB if colors_rgb is None else colors_rgb, np.float64)
        if colors.ndim != 2 or colors.shape[1] != 3:
            raise HiatrackError(f"shaded overlay: colours must be (parts, 3) RGB, "
                                f"got shape {colors.shape}")
        # pyrender's shader writes colour ** (1 / 2.2): give it linear colours
        self._linear = (np.clip(colors, 0, 255) / 255.0) ** 2.2
        self.n_u, self.n_v = int(n_u), int(n_v)
        self.ambient = float(ambient)
        self.light_intensity = float(light_intensity)
        self._offscreen_renderer = None
        self._warps: dict = {}
        self._pyrender = None

    # -- resources -----------------------------------------------------
    def _offscreen(self, size):
        if self._pyrender is None:
            self._pyrender = _import_pyrender()
        r = self._offscreen_renderer
        if r is None:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", DeprecationWarning)
                    r = self._pyrender.OffscreenRenderer(*size)
            except Exception as exc:  # no EGL display / device / GL context
                raise HiatrackError(f"{EGL_HINT}; {_one_line(exc)}") from None
            self._offscreen_renderer = r
        r.viewport_width, r.viewport_height = size
        return r

    def _warp(self, camera, distortion: bool) -> _Warp:
        key = (camera.K.tobytes(), camera.dist.tobytes(), camera.size, bool(distortion))
        warp = self._warps.get(key)
        if warp is None:
            if len(self._warps) >= 16:
                self._warps.pop(next(iter(self._warps)))
            warp = self._warps[key] = _warp_for(camera, distortion)
        return warp

    def delete(self) -> None:
        """Free the OpenGL context; the renderer may be used again after."""
        r, self._offscreen_renderer = self._offscreen_renderer, None
        if r is not None:
            r.delete()

    def __enter__(self) -> ShadedRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.delete()

    def __del__(self):
        try:
            self.delete()
        except Exception:  # interpreter shutdown: GL may be gone already
            pass

    # -- rendering -----------------------------------------------------
    def render(self, model, pose: np.ndarray, camera, *, labels: bool = False,
               distortion: bool = True) -> ShadedView:
        """Render the posed body as ``camera`` sees it.

        Parameters
        ----------
        model : BodyModel
        pose : (22,) float
            Pose vector (mm, degrees; FORMATS.md order).
        camera : Camera
            Its ``size`` is the size of the result.
        labels : bool
            Also render the part-label image (a second, unblended pass with
            pyrender's SEG flag, one node per part).
        distortion : bool
            Warp through the camera's lens distortion (see the module notes);
            False renders the ideal pinhole view.

        Returns
        -------
        ShadedView
        """
        import cv2

        pr = self._pyrender = self._pyrender or _import_pyrender()
        w, h = camera.size
        vertices, faces, part_of_face = model.mesh_arrays(
            np.asarray(pose, dtype=np.float64), self.n_u, self.n_v)
        if not np.all(np.isfinite(vertices)):
            raise HiatrackError("shaded overlay: the pose has non-finite values")
        n_parts = int(part_of_face.max()) + 1
        if n_parts > len(self._linear):
            raise HiatrackError(f"shaded overlay: {n_parts} parts but {len(self._linear)} "
                                "colours")
        z = camera.world_to_camera(vertices)[:, 2]
        if not np.any(z > 0):
            return _empty_view(w, h, labels)
        znear = max(1.0, 0.5 * float(z[z > 0].min()))
        zfar = 2.0 * float(z.max()) + 10.0

        warp = self._warp(camera, distortion)
        size = (_round_up(warp.size[0]), _round_up(warp.size[1]))
        fx, fy, cx, cy = opengl_intrinsics(camera.K)
        cam = pr.IntrinsicsCamera(fx, fy, cx + warp.offset[0], cy + warp.offset[1],
                                  znear=znear, zfar=zfar)
        scene = pr.Scene(bg_color=(0.0, 0.0, 0.0, 0.0), ambient_light=(self.ambient,) * 3)
        pose_gl = opencv_to_opengl_pose(camera.R, camera.t)
        scene.add(cam, pose=pose_gl)
        scene.add(pr.DirectionalLight(color=np.ones(3), intensity=self.light_intensity),
                  pose=pose_gl)

        # the shaded pass: one primitive, colour per vertex
        part_of_vertex = np.zeros(len(vertices), np.int64)
        part_of_vertex[faces[:, 0]] = part_of_face
        colors = np.ones((len(vertices), 4), np.float32)
        colors[:, :3] = self._linear[part_of_vertex]
        white = pr.MetallicRoughnessMaterial(baseColorFactor=(1.0, 1.0, 1.0, 1.0),
                                             metallicFactor=0.0, roughnessFactor=0.8)
        body = pr.Mesh([pr.Primitive(
            positions=vertices.astype(np.float32),
            normals=_vertex_normals(vertices, faces).astype(np.float32),
            color_0=colors, indices=faces.astype(np.uint32), material=white)])
        scene.add(body)
        # the label pass: one node per part (SEG colours nodes)
        seg, part_meshes = {}, []
        if labels:
            for k in range(n_parts):
                f = faces[part_of_face == k]
                if len(f) == 0:
                    continue
                lo, hi = int(f.min()), int(f.max()) + 1
                mesh = pr.Mesh([pr.Primitive(positions=vertices[lo:hi].astype(np.float32),
                                             indices=(f - lo).astype(np.uint32))])
                mesh.is_visible = False
                part_meshes.append(mesh)
                seg[scene.add(mesh)] = (k + 1, k + 1, k + 1)

        renderer = self._offscreen(size)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                rgba, depth = renderer.render(scene, flags=pr.RenderFlags.RGBA)
                lab = None
                if labels:
                    body.is_visible = False
                    for mesh in part_meshes:
                        mesh.is_visible = True
                    # depth of this pass: one sample at each pixel centre,
                    # like the labels (the shaded pass keeps one multisample)
                    lab, depth = renderer.render(scene, flags=pr.RenderFlags.SEG,
                                                 seg_node_map=seg)
        except HiatrackError:
            raise
        except Exception as exc:
            raise HiatrackError(f"{EGL_HINT}; {_one_line(exc)}") from None
        ww, hh = warp.size
        rgba = np.ascontiguousarray(rgba[:hh, :ww])
        depth = np.ascontiguousarray(depth[:hh, :ww], dtype=np.float32)
        lab = None if lab is None else np.ascontiguousarray(lab[:hh, :ww, 0])
        if warp.map_x is not None:
            rgba = cv2.remap(rgba, warp.map_x, warp.map_y, cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            depth = cv2.remap(depth, warp.map_x, warp.map_y, cv2.INTER_NEAREST,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            if lab is not None:
                lab = cv2.remap(lab, warp.map_x, warp.map_y, cv2.INTER_NEAREST,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return ShadedView(rgba=rgba, depth=depth, labels=lab)

    def overlay(self, image: np.ndarray, model, pose: np.ndarray, camera, *,
                alpha: float = 0.7, distortion: bool = True) -> np.ndarray:
        """The shaded body blended over ``image`` (grey or BGR uint8, the
        camera's size): :meth:`render` then :func:`composite`.

        Returns
        -------
        out : (H, W, 3) uint8, BGR
        """
        h, w = np.asarray(image).shape[:2]
        if (w, h) != tuple(camera.size):
            raise HiatrackError(f"camera {camera.name!r}: image is {w}x{h}, the camera "
                                f"{camera.size[0]}x{camera.size[1]}")
        return composite(image, self.render(model, pose, camera, distortion=distortion),
                         alpha=alpha)


def _empty_view(w: int, h: int, labels: bool) -> ShadedView:
    return ShadedView(rgba=np.zeros((h, w, 4), np.uint8), depth=np.zeros((h, w), np.float32),
                      labels=np.zeros((h, w), np.uint8) if labels else None)


def render_shaded(model, pose: np.ndarray, camera, **kwargs) -> ShadedView:
    """One view with a throw-away :class:`ShadedRenderer` (keyword arguments
    go to :meth:`ShadedRenderer.render`); use a renderer for many views."""
    with ShadedRenderer() as renderer:
        return renderer.render(model, pose, camera, **kwargs)
