"""Synthetic test images with known boundaries (our own generator).

The test case of Figure 4.1 is a mug standing before a square pattern: smooth
arcs (the mug's rim) and sharp corners (the square), and "a curved
horizontal segment joining at the corner". :func:`cornered_shape` makes such
a shape: a square whose top side is replaced by a circular arc bulging
outwards and whose left side bends inwards in a gentle arc, with straight
bottom and right sides; arcs meet straight sides at sharp corners.

The shape *is* a Hermite contour (arcs as Hermite cubics with the standard
``4 r tan(Δ/4)`` tangents, which differ from true circles by under 0.03 %
of the radius), so the true boundary is known exactly: the dense sampling
of that contour. :func:`render_scene` draws it, anti-aliased, in front of a
cluttered background (lines, rectangles and ellipses, all darker than the
object so that its boundary keeps one polarity), with spots inside the
object away from the boundary, optical blur and Gaussian noise.
:func:`synthetic_sequence` moves, rotates, scales and slowly deforms it over
a fixed cluttered scene, and :func:`perturb_contour` makes the initial
contours of the experiments.

Pixel convention: ``(x, y)``, x right, y down, origin at the centre of the
top-left pixel; images ``[row, col]``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.contours.evaluation import dense_polyline
from hiatrack.contours.hermite import HermiteContour, SimilarityTransform


def _arc(start, end, sagitta: float, pieces: int):
    """A circular arc from ``start`` to ``end`` bulging by ``sagitta`` towards
    the chord's normal ``(-u_y, u_x)`` (negative: the other way), as Hermite
    pieces.

    Returns
    -------
    points : (pieces + 1, 2)
    tangents : (pieces + 1, 2)
        Hermite tangent (``4 r tan(Δ/4)`` along the circle) at each point,
        for pieces of angle ``Δ``.
    """
    start, end = np.asarray(start, np.float64), np.asarray(end, np.float64)
    d = end - start
    c = np.linalg.norm(d)
    u = d / c
    n = np.array([-u[1], u[0]])
    if abs(sagitta) < 1e-9:
        t = np.linspace(0, 1, pieces + 1)[:, None]
        return start + t * d, np.tile(d / pieces, (pieces + 1, 1))
    if sagitta < 0:
        n, sagitta = -n, -sagitta
    r = (c * c / 4 + sagitta * sagitta) / (2 * sagitta)
    mid = 0.5 * (start + end)
    centre = mid + (sagitta - r) * n
    beta = np.arctan2(c / 2, r - sagitta)
    psi = np.linspace(-beta, beta, pieces + 1)
    points = centre + r * (np.cos(psi)[:, None] * n + np.sin(psi)[:, None] * u)
    direction = -np.sin(psi)[:, None] * n + np.cos(psi)[:, None] * u
    delta = 2 * beta / pieces
    return points, 4 * r * np.tan(delta / 4) * direction


def cornered_shape(centre=(160.0, 120.0), size: float = 100.0, *, bulge: float = 0.3,
                   side_bend: float = 0.12, rotation_deg: float = 0.0,
                   skew: float = 0.0) -> HermiteContour:
    """The square-and-mug shape: sharp corners joined to smooth arcs.

    Local layout (before rotation; y down): a square of side ``size``;
    bottom and right sides straight (with a control point at their middle),
    the top side an arc bulging upwards by ``bulge * size`` (control point
    at its apex), the left side an arc bending inwards by ``side_bend *
    size``. Eight control points, four corners.

    Parameters
    ----------
    centre : (2,) float
        Centre of the square, pixels.
    size : float
        Side, pixels.
    bulge, side_bend : float
        Sagittas of the top and left arcs as fractions of ``size``.
    rotation_deg : float
        Turn about the centre (+x towards +y).
    skew : float
        Horizontal shift of the top corners as a fraction of ``size`` (a slow
        deformation for sequences).

    Returns
    -------
    HermiteContour
        Closed; points run bottom-left, bottom-middle, bottom-right,
        right-middle, top-right, top apex, top-left, left-middle.
    """
    h = size / 2.0
    bl, br = np.array([-h, h]), np.array([h, h])
    tr, tl = np.array([h + skew * size, -h]), np.array([-h + skew * size, -h])
    # bottom (left to right), right side (up), top arc (right to left), left side (down);
    # each piece: 3 points (corner, middle, next corner) and their Hermite tangents
    pieces = [_arc(bl, br, 0.0, 2), _arc(br, tr, 0.0, 2), _arc(tr, tl, bulge * size, 2),
              _arc(tl, bl, -side_bend * size, 2)]
    pts, t_in, t_out = [], [], []
    for k, (p, t) in enumerate(pieces):
        pts += [p[0], p[1]]
        t_out += [t[0], t[1]]
        t_in += [pieces[k - 1][1][2], t[1]]  # at the corner: the previous piece's end
    transform = SimilarityTransform(centre[0], centre[1], np.radians(rotation_deg), 1.0,
                                    np.zeros(2))
    return HermiteContour(np.array(pts), np.array(t_in), np.array(t_out),
                          True).transformed(transform)


@dataclasses.dataclass(frozen=True)
class SceneSpec:
    """How :func:`render_scene` draws a frame.

    Attributes
    ----------
    size : (int, int)
        Image width and height, pixels.
    object_grey, background_grey : float
        Grey levels of the object and of the plain background.
    noise_sigma : float
        Gaussian sensor noise, grey levels.
    blur_sigma : float
        Optical blur, pixels.
    clutter : int
        Clutter items behind the object (lines, rectangles, ellipses).
    spots : int
        Spots inside the object, at least ``spot_margin_px`` from its edge.
    spot_margin_px : float
    supersample : int
        Samples per pixel side for anti-aliasing.
    """

    size: tuple = (320, 240)
    object_grey: float = 170.0
    background_grey: float = 90.0
    noise_sigma: float = 8.0
    blur_sigma: float = 0.8
    clutter: int = 30
    spots: int = 6
    spot_margin_px: float = 6.0
    supersample: int = 4


def clutter_layer(spec: SceneSpec, rng: np.random.Generator) -> np.ndarray:
    """The background with clutter, at ``supersample`` resolution, float32.

    Clutter grey levels lie below ``object_grey - 40`` so the object's
    boundary keeps its polarity (brighter inside) everywhere.
    """
    import cv2

    f = spec.supersample
    w, h = spec.size
    ramp = np.linspace(-12, 12, w * f, dtype=np.float32)[None, :]
    canvas = np.full((h * f, w * f), spec.background_grey, np.float32) + ramp
    top = max(10.0, spec.object_grey - 40.0)
    for _ in range(spec.clutter):
        grey = float(rng.uniform(10.0, top))
        kind = rng.integers(3)
        cx, cy = rng.uniform(0, w) * f, rng.uniform(0, h) * f
        if kind == 0:
            angle = rng.uniform(0, np.pi)
            length = rng.uniform(20, 120) * f
            dx, dy = np.cos(angle) * length / 2, np.sin(angle) * length / 2
            cv2.line(canvas, (int(cx - dx), int(cy - dy)), (int(cx + dx), int(cy + dy)), grey,
                     int(rng.integers(1, 4) * f), cv2.LINE_AA)
        elif kind == 1:
            rect = ((float(cx), float(cy)), (float(rng.uniform(8, 50) * f),
                                             float(rng.uniform(8, 50) * f)),
                    float(rng.uniform(0, 180)))
            box = cv2.boxPoints(rect).astype(np.int32)
            cv2.fillConvexPoly(canvas, box, grey, cv2.LINE_AA)
        else:
            axes = (int(rng.uniform(4, 25) * f), int(rng.uniform(4, 25) * f))
            cv2.ellipse(canvas, (int(cx), int(cy)), axes, float(rng.uniform(0, 180)), 0, 360,
                        grey, -1, cv2.LINE_AA)
    return canvas


def random_spots(contour: HermiteContour, spec: SceneSpec,
                 rng: np.random.Generator) -> np.ndarray:
    """``spec.spots`` random spots inside the contour's bounding box.

    Returns
    -------
    (spots, 4) float64
        ``x, y, radius`` (pixels) and grey level; :func:`render_scene` draws
        those lying at least ``spot_margin_px`` inside the object.
    """
    lo, hi = contour.points.min(axis=0), contour.points.max(axis=0)
    xy = rng.uniform(lo, hi, (spec.spots, 2))
    return np.column_stack([xy, rng.uniform(2, 6, spec.spots),
                            rng.uniform(0, 255, spec.spots)])


def render_scene(contour: HermiteContour, spec: SceneSpec, rng: np.random.Generator, *,
                 background: np.ndarray | None = None, spots=None) -> np.ndarray:
    """One grey image of the object over a cluttered background.

    Parameters
    ----------
    contour : HermiteContour
        The object's boundary (closed), pixels.
    spec : SceneSpec
    rng : numpy.random.Generator
        Clutter (when ``background`` is None), spots and noise.
    background : (H f, W f) float32, optional
        A :func:`clutter_layer` to reuse (sequences keep one scene).
    spots : (K, 4) float, optional
        Spots ``x, y, radius, grey`` to draw where they lie inside the object
        with the margin (default: :func:`random_spots`).

    Returns
    -------
    (H, W) uint8
    """
    import cv2

    f = spec.supersample
    w, h = spec.size
    canvas = (clutter_layer(spec, rng) if background is None else background).copy()
    boundary = dense_polyline(contour, 0.25)
    shift = 4
    ss = (f * (boundary + 0.5) - 0.5) * (1 << shift)  # supersampled pixel coordinates
    mask = np.zeros_like(canvas, np.uint8)
    cv2.fillPoly(mask, [np.round(ss).astype(np.int32)], 255, cv2.LINE_8, shift)
    shade = spec.object_grey + np.linspace(-6, 6, h * f, dtype=np.float32)[:, None]
    canvas = np.where(mask > 0, shade, canvas).astype(np.float32)
    # spots inside, away from the boundary
    inside = cv2.distanceTransform(mask, cv2.DIST_L2, 5) / f
    if spots is None:
        spots = random_spots(contour, spec, rng)
    for x, y, radius, grey in np.asarray(spots, np.float64).reshape(-1, 4):
        xi, yi = int(round((x + 0.5) * f - 0.5)), int(round((y + 0.5) * f - 0.5))
        if 0 <= yi < h * f and 0 <= xi < w * f and \
                inside[yi, xi] > radius + spec.spot_margin_px:
            cv2.circle(canvas, (xi, yi), int(radius * f), float(grey), -1, cv2.LINE_AA)
    image = cv2.resize(canvas, (w, h), interpolation=cv2.INTER_AREA)
    if spec.blur_sigma > 0:
        image = cv2.GaussianBlur(image, (0, 0), spec.blur_sigma)
    image = image + rng.normal(0.0, spec.noise_sigma, image.shape).astype(np.float32)
    return np.clip(np.round(image), 0, 255).astype(np.uint8)


def perturb_contour(contour: HermiteContour, max_px: float, rng: np.random.Generator, *,
                    min_fraction: float = 0.5, tangent_turn_deg: float = 0.0,
                    tangent_stretch: float = 0.0, smooth: bool = False) -> HermiteContour:
    """An initial contour: every control point moved by ``max_px`` at most.

    Parameters
    ----------
    contour : HermiteContour
        The true contour.
    max_px : float
        Largest displacement of a control point, pixels.
    rng : numpy.random.Generator
    min_fraction : float
        Displacement lengths are uniform in ``[min_fraction, 1] * max_px``
        (directions uniform), so every point is really off.
    tangent_turn_deg : float
        Turn each tangent by a uniform angle in ``±tangent_turn_deg``.
    tangent_stretch : float
        Scale each tangent's length by ``exp(u)``, ``u`` uniform in ``±stretch``.
    smooth : bool
        Discard the tangents and make Catmull-Rom ones from the moved points
        (a user who only clicked points: no corners in the start).

    Returns
    -------
    HermiteContour
    """
    n = contour.n_points
    radius = max_px * rng.uniform(min_fraction, 1.0, n)
    angle = rng.uniform(0, 2 * np.pi, n)
    points = contour.points + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], 1)
    if smooth:
        return HermiteContour.from_points(points, closed=contour.closed)

    def jitter(tangents):
        turn = np.radians(rng.uniform(-tangent_turn_deg, tangent_turn_deg, n))
        stretch = np.exp(rng.uniform(-tangent_stretch, tangent_stretch, n))
        c, s = np.cos(turn), np.sin(turn)
        tx, ty = tangents[:, 0], tangents[:, 1]
        return stretch[:, None] * np.stack([c * tx - s * ty, s * tx + c * ty], 1)

    return HermiteContour(points, jitter(contour.tangents_in), jitter(contour.tangents_out),
                          contour.closed)


@dataclasses.dataclass(frozen=True, eq=False)
class SyntheticSequence:
    """A moving, rotating, scaling, slowly deforming shape over a fixed scene.

    Attributes
    ----------
    images : (T, H, W) uint8
    contours : tuple of HermiteContour
        The true boundary in every frame.
    transforms : (T, 4) float64
        The true rigid part ``(tx, ty, rotation_deg, scale)`` relative to
        frame 0, about the shape's centre in frame 0.
    centre : (2,) float64
        That centre, pixels.
    """

    images: np.ndarray
    contours: tuple
    transforms: np.ndarray
    centre: np.ndarray


def synthetic_sequence(n_frames: int = 60, *, spec: SceneSpec = SceneSpec(),
                       size: float = 90.0, translation_px=(55.0, 30.0),
                       rotation_deg: float = 25.0, scale_range: float = 0.15,
                       deformation: float = 1.0, seed: int = 0) -> SyntheticSequence:
    """The tracking sequence: the shape of :func:`cornered_shape` moves along
    a Lissajous path, turns back and forth by ``rotation_deg``, grows and
    shrinks by ``scale_range`` and slowly changes its arcs and skew.

    Parameters
    ----------
    n_frames : int
    spec : SceneSpec
    size : float
        Side of the square at scale 1, pixels.
    translation_px : (float, float)
        Amplitudes of the path in x and y.
    rotation_deg, scale_range : float
        Amplitudes of the turn and of the relative scale change.
    deformation : float
        Factor on the slow shape changes (0: rigid).
    seed : int

    Returns
    -------
    SyntheticSequence
    """
    rng = np.random.default_rng(seed)
    w, h = spec.size
    centre = np.array([w / 2.0, h / 2.0])
    background = clutter_layer(spec, rng)
    spots_ref = random_spots(cornered_shape(centre, size), spec, rng)  # carried by the object
    phase = 2 * np.pi * np.arange(n_frames) / max(n_frames, 1)
    images, contours, transforms = [], [], []
    for k in range(n_frames):
        a = phase[k]
        tx = translation_px[0] * np.sin(a)
        ty = translation_px[1] * np.sin(2 * a)
        rot = rotation_deg * np.sin(a + 0.5) - rotation_deg * np.sin(0.5)
        scale = 1.0 + scale_range * np.sin(1.5 * a)
        shape = cornered_shape(centre, size, bulge=0.3 + 0.08 * deformation * np.sin(a),
                               side_bend=0.12 + 0.05 * deformation * np.cos(a) -
                               0.05 * deformation, skew=0.06 * deformation * np.sin(0.5 * a))
        T = SimilarityTransform(tx, ty, np.radians(rot), scale, centre)
        truth = shape.transformed(T)
        contours.append(truth)
        transforms.append([tx, ty, rot, scale])
        spots = spots_ref.copy()
        spots[:, :2] = T.apply(spots_ref[:, :2])
        spots[:, 2] *= scale
        images.append(render_scene(truth, spec, rng, background=background, spots=spots))
    return SyntheticSequence(np.stack(images), tuple(contours), np.array(transforms), centre)
