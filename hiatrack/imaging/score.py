"""Scoring pose hypotheses against the scene edges: the fast path of §3.4.

The score of a hypothesis for a body unit is the undirected robust chamfer
distance (eq. 3.10) between the unit's synthesized occluding contour ``M``
and the scene edge pixels assigned to the unit ``S``, computed per camera
and summed over the cameras (``aggregate="sum"``, the default; ``"mean"``
divides by the number of cameras). Lower is better; pixels.

Two terms per camera:

* ``DD̄(M, S)``: the scene distance map of the unit is computed once per
  frame (:class:`SceneEdges` caches it); the term is a lookup at the model
  contour pixels of all hypotheses at once.
* ``DD̄(S, M)``: needs the distance to each hypothesis' contour, so a model
  distance map is computed per hypothesis — but only inside the
  hypothesis' bounding box grown by ``ceil(θ) + 1``: a scene point outside
  that box is farther than θ from every model point and is rejected
  outright by the outlier rule, so the box map gives exactly the term of a
  full-image map. The points are rejected without being looked at.
  With numba, one compiled call does the batch instead
  (:func:`compiled_scoring`): for each scene point in a hypothesis' θ box,
  the smallest integer squared distance to its contour pixels, rounded to
  the float32 square root as the maps are: the same distances, so the same
  scores to the bit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.imaging.chamfer import DEFAULT_CHAMFER, ChamferConfig, robust_means
from hiatrack.imaging.distance import exact_euclidean

AGGREGATES = ("sum", "mean")
METHODS = ("auto", "pairs", "box")
#: ``method="auto"`` takes brute-force pairs up to this many (scene point,
#: model point) pairs per hypothesis, box distance maps beyond (measured by
#: ``bench/bench_chamfer.py``).
_AUTO_PAIRS = 15_000


def compiled_scoring():
    """The numba scoring kernel (:mod:`hiatrack.imaging._kernels`), or None
    when numba cannot be imported (the numpy paths then run;
    :func:`hiatrack.compiled.load_kernels`, on first use)."""
    from hiatrack.compiled import load_kernels

    return load_kernels("hiatrack.imaging._kernels")


class SceneEdges:
    """The scene edge pixels of every body unit in every camera, and their
    distance maps (computed on first use, then kept).

    Parameters
    ----------
    points : sequence over cameras of sequence over people of sequence over
        units of (N, 2) int, pixels (x, y)
        ``points[camera][person][unit]``, e.g. from
        :func:`~hiatrack.imaging.assign.assign_edges`.
    shapes : sequence of (int, int)
        ``(H, W)`` of every camera's image.
    metric : {"euclidean", "chamfer23"}, keyword-only
        Metric of the scene distance maps.
    maps : MapCache, optional, keyword-only
        Where the distance maps are kept and looked up besides this object
        (:class:`~hiatrack.imaging.distance.MapCache`: the scenes of a
        frame's re-analyses share most units' edges).
    """

    def __init__(self, points, shapes, *, metric: str = "euclidean", maps=None):
        self.points = tuple(tuple(tuple(np.ascontiguousarray(np.asarray(u, np.int32)
                                                             .reshape(-1, 2))
                                        for u in person) for person in cam) for cam in points)
        self.shapes = tuple((int(s[0]), int(s[1])) for s in shapes)
        if len(self.shapes) != len(self.points):
            raise HiatrackError(f"scene edges: {len(self.points)} cameras of points, "
                                f"{len(self.shapes)} image shapes")
        self.metric = metric
        self._maps: dict = {}
        self._shared = maps

    @property
    def n_cameras(self) -> int:
        return len(self.points)

    def distance_map(self, camera: int, person: int, unit: int) -> np.ndarray:
        """(H, W) float32 distance map of the unit's scene edges in a camera
        (``inf`` everywhere when the unit has no edge pixel there)."""
        key = (camera, person, unit)
        if key not in self._maps:
            from hiatrack.imaging.distance import distance_map

            one = distance_map if self._shared is None else self._shared
            self._maps[key] = one(self.points[camera][person][unit], self.shapes[camera],
                                  metric=self.metric)
        return self._maps[key]

    def camera_tuples(self, person: int, unit: int) -> tuple:
        """The unit's scene points and distance maps in every camera, as two
        tuples (:func:`score_points`)."""
        key = ("tuples", person, unit)
        if key not in self._maps:
            self._maps[key] = (tuple(self.points[c][person][unit] for c in range(self.n_cameras)),
                               tuple(self.distance_map(c, person, unit)
                                     for c in range(self.n_cameras)))
        return self._maps[key]


@dataclasses.dataclass(frozen=True)
class HypothesisScores:
    """Scores of a batch of hypotheses (pixels, lower is better).

    Attributes
    ----------
    total : (N,) float64
        Sum (or mean) over cameras of ``per_camera``.
    per_camera : (C, N) float64
        Undirected distance ``D̄(M, S)`` (eq. 3.10) per camera.
    model_term : (C, N) float64
        ``DD̄(M, S)``: model contour to scene edges.
    scene_term : (C, N) float64
        ``DD̄(S, M)``: scene edges to model contour.
    """

    total: np.ndarray
    per_camera: np.ndarray
    model_term: np.ndarray
    scene_term: np.ndarray


def score_changed(views, scene: SceneEdges, person: int, unit: int,
                  config: ChamferConfig = DEFAULT_CHAMFER, *,
                  aggregate: str = "sum", method: str = "auto") -> HypothesisScores:
    """Score hypotheses of one unit from their synthesized contours.

    Parameters
    ----------
    views : sequence of ChangedView, one per camera
        :meth:`~hiatrack.render.synthesis.Synthesizer.render_changed` output:
        the unit's contour pixels per hypothesis.
    scene : SceneEdges
    person, unit : int
        Whose unit's scene edges to match (unit indexes
        :data:`~hiatrack.body.pose.UNIT_NAMES`).
    config : ChamferConfig
    aggregate : {"sum", "mean"}, keyword-only
        Over cameras.
    method : {"auto", "pairs", "box"}, keyword-only
        How ``DD̄(S, M)`` is computed (same result): "box", a model distance
        map per hypothesis inside its box; "pairs", brute force over all
        (scene point, model point) pairs, vectorized over the hypotheses
        (faster for the few hundred pixels of a unit at these image sizes);
        "auto" takes the compiled kernel (:func:`compiled_scoring`: brute
        force per scene point in the hypothesis' θ box, in one call for the
        batch) when numba loads, else picks by the number of pairs.
    """
    if aggregate not in AGGREGATES:
        raise HiatrackError(f"score: unknown aggregate {aggregate!r}; known: "
                            f"{', '.join(AGGREGATES)}")
    if method not in METHODS:
        raise HiatrackError(f"score: unknown method {method!r}; known: {', '.join(METHODS)}")
    if len(views) != scene.n_cameras:
        raise HiatrackError(f"score: {len(views)} views for {scene.n_cameras} cameras")
    model_terms, scene_terms = [], []
    for c, view in enumerate(views):
        m, s = camera_terms(view.points, view.offsets, scene.points[c][person][unit],
                            scene.distance_map(c, person, unit), config, method=method)
        model_terms.append(m)
        scene_terms.append(s)
    model_term = np.array(model_terms).reshape(len(views), -1)
    scene_term = np.array(scene_terms).reshape(len(views), -1)
    per_camera = 0.5 * (model_term + scene_term)
    total = per_camera.sum(axis=0)
    if aggregate == "mean":
        total = total / max(len(views), 1)
    return HypothesisScores(total, per_camera, model_term, scene_term)


def score_points(points, offsets, scene: SceneEdges, person: int, units,
                 config: ChamferConfig = DEFAULT_CHAMFER) -> np.ndarray:
    """:func:`score_changed`'s totals (``aggregate="sum"``) of several units
    from their contour pixels unsplit
    (:meth:`~hiatrack.render.synthesis.Synthesizer.whole_points`).

    Parameters
    ----------
    points : (P, 2) int32
        Contour pixels ``(x, y)``.
    offsets : (C, U, N + 1) int64
        ``points[offsets[c, k, h]:offsets[c, k, h + 1]]`` are unit
        ``units[k]``'s pixels of hypothesis ``h`` in camera ``c``.
    scene : SceneEdges
    person : int
    units : sequence of int
    config : ChamferConfig

    Returns
    -------
    (N, U) float64
        Per hypothesis and unit, the sum over cameras of the undirected
        chamfer distance (the same numbers as :func:`score_changed`).
    """
    points = np.ascontiguousarray(np.asarray(points).reshape(-1, 2))
    offsets = np.asarray(offsets, np.int64)
    n_cam, n_units, n1 = offsets.shape
    if n_cam != scene.n_cameras:
        raise HiatrackError(f"score: {n_cam} views for {scene.n_cameras} cameras")
    kernels = compiled_scoring()
    out = np.empty((n1 - 1, n_units))
    for k, unit in enumerate(units):
        if kernels is None or config.threshold is None:
            views = [_PointsView(points[offsets[c, k, 0]:offsets[c, k, -1]],
                                 offsets[c, k] - offsets[c, k, 0]) for c in range(n_cam)]
            out[:, k] = score_changed(views, scene, person, int(unit), config).total
            continue
        model_term, scene_term = np.empty((n_cam, n1 - 1)), np.empty((n_cam, n1 - 1))
        scene_points, scene_maps = scene.camera_tuples(person, int(unit))
        kernels.camera_batch_terms(points, np.ascontiguousarray(offsets[:, k]), scene_points,
                                   scene_maps, float(config.threshold), float(config.k_sigma),
                                   model_term, scene_term)
        out[:, k] = (0.5 * (model_term + scene_term)).sum(axis=0)
    return out


@dataclasses.dataclass(frozen=True)
class _PointsView:
    """What :func:`score_changed` reads of a view: its contour pixels and
    their offsets."""

    points: np.ndarray
    offsets: np.ndarray


def camera_terms(model_points, offsets, scene_points, scene_map,
                 config: ChamferConfig = DEFAULT_CHAMFER, *, method: str = "auto"):
    """The two directed terms of eq. 3.10 for a batch of model contours in
    one camera.

    Parameters
    ----------
    model_points : (P, 2) int, pixels (x, y)
        All hypotheses' contour pixels, hypothesis after hypothesis.
    offsets : (N + 1,) int
        Hypothesis ``h`` owns ``model_points[offsets[h]:offsets[h + 1]]``.
    scene_points : (S, 2) int, pixels (x, y)
    scene_map : (H, W) float32
        Distance map of ``scene_points``.
    config : ChamferConfig
    method : {"auto", "pairs", "box"}, keyword-only
        See :func:`score_changed`.

    Returns
    -------
    model_term, scene_term : (N,) float64
        ``DD̄(M_h, S)`` and ``DD̄(S, M_h)``.
    """
    model_points = np.asarray(model_points)
    offsets = np.asarray(offsets, np.int64)
    n_hyp = offsets.size - 1
    kernels = compiled_scoring() if method == "auto" else None
    if kernels is not None and config.threshold is not None:   # all in one compiled call
        model_term, scene_term = np.empty(n_hyp), np.empty(n_hyp)
        kernels.chamfer_terms(np.ascontiguousarray(model_points.reshape(-1, 2)), offsets,
                              np.ascontiguousarray(np.asarray(scene_points).reshape(-1, 2)),
                              scene_map, float(config.threshold), float(config.k_sigma),
                              model_term, scene_term)
        return model_term, scene_term
    h, w = scene_map.shape
    if model_points.size:
        flat = model_points[:, 1].astype(np.int64) * w + model_points[:, 0]
        dd_model = scene_map.ravel()[flat]
    else:
        dd_model = np.zeros(0)
    model_term = _means(kernels, dd_model, offsets, config)
    n_scene = len(scene_points)
    if n_scene == 0:
        return model_term, np.zeros(n_hyp)
    if kernels is not None:
        dd_scene = np.full((n_hyp, n_scene), np.inf)
        kernels.scene_distances(
            model_points[:, 0].astype(np.int64), model_points[:, 1].astype(np.int64), offsets,
            scene_points[:, 0].astype(np.int64), scene_points[:, 1].astype(np.int64),
            np.inf if config.threshold is None else float(config.threshold), dd_scene)
    elif method == "pairs" or (method == "auto" and n_scene * len(model_points) <= _AUTO_PAIRS
                               * max(n_hyp, 1)):
        dd_scene = _scene_distances_pairs(model_points, offsets, scene_points, config.threshold)
    else:
        dd_scene = _scene_distances(model_points, offsets, scene_points, (h, w),
                                    config.threshold)
    scene_term = _means(kernels, dd_scene.ravel(), np.arange(n_hyp + 1) * n_scene, config)
    return model_term, scene_term


def _means(kernels, dd, offsets, config):
    """The means of :func:`~hiatrack.imaging.chamfer.robust_means`, by the
    numba kernel when ``kernels`` are loaded and θ is set (the same to the
    bit)."""
    if kernels is None or config.threshold is None:
        return robust_means(dd, offsets, config)[0]
    out = np.empty(len(offsets) - 1)
    kernels.robust_means(np.asarray(dd, np.float64).ravel(), np.asarray(offsets, np.int64),
                         float(config.threshold), float(config.k_sigma), out)
    return out


def _scene_distances_pairs(model_points, offsets, scene_points, threshold,
                           max_pairs: int = 1 << 22):
    """(N, S) distance of every scene point to each hypothesis' contour, by
    brute force over all (scene point, model point) pairs, vectorized over
    the hypotheses in chunks of at most ``max_pairs`` pairs (``inf`` beyond
    ``threshold`` or without contour)."""
    n_hyp = offsets.size - 1
    n_scene = len(scene_points)
    out = np.full((n_hyp, n_scene), np.inf)
    counts = np.diff(offsets)
    nonempty = np.flatnonzero(counts > 0)
    if nonempty.size == 0:
        return out
    sx = scene_points[:, 0].astype(np.float32)[:, None]
    sy = scene_points[:, 1].astype(np.float32)[:, None]
    mx = model_points[:, 0].astype(np.float32)
    my = model_points[:, 1].astype(np.float32)
    per_chunk = max(1, max_pairs // max(n_scene, 1))
    i = 0
    while i < nonempty.size:
        # hypotheses nonempty[i:j] whose points fit in one chunk
        start = offsets[nonempty[i]]
        j = int(np.searchsorted(offsets[nonempty + 1], start + per_chunk, side="right"))
        j = max(j, i + 1)
        hs = nonempty[i:j]
        stop = offsets[hs[-1] + 1]
        dx = sx - mx[start:stop]
        dy = sy - my[start:stop]
        d2 = dx * dx
        d2 += dy * dy
        local = offsets[hs] - start
        # hypotheses between hs (empty ones) own no points: reduceat over the
        # nonempty ones only
        out[hs] = np.sqrt(np.minimum.reduceat(d2, local, axis=1)).T
        i = j
    if threshold is not None:
        out[out > threshold] = np.inf
    return out


def _scene_distances(model_points, offsets, scene_points, shape, threshold):
    """(N, S) distance of every scene point to each hypothesis' contour
    (``inf`` where farther than the threshold's box, or no contour)."""

    n_hyp = offsets.size - 1
    h, w = shape
    sx = scene_points[:, 0].astype(np.int64)
    sy = scene_points[:, 1].astype(np.int64)
    out = np.full((n_hyp, len(scene_points)), np.inf)
    grow = w + h if threshold is None else math.ceil(threshold) + 1
    counts = np.diff(offsets)
    nonempty = np.flatnonzero(counts > 0)
    if nonempty.size == 0:
        return out
    mx, my = model_points[:, 0], model_points[:, 1]
    starts = offsets[nonempty]
    x0 = np.maximum(np.minimum.reduceat(mx, starts) - grow, 0)
    x1 = np.minimum(np.maximum.reduceat(mx, starts) + grow, w - 1)
    y0 = np.maximum(np.minimum.reduceat(my, starts) - grow, 0)
    y1 = np.minimum(np.maximum.reduceat(my, starts) + grow, h - 1)
    inside = ((sx[None] >= x0[:, None]) & (sx[None] <= x1[:, None])
              & (sy[None] >= y0[:, None]) & (sy[None] <= y1[:, None]))
    # The map is computed on the bounding box of the contour and the scene
    # points inside the θ box: exact there, as every model point is inside.
    bx0 = np.minimum(np.minimum.reduceat(mx, starts), np.where(inside, sx, w).min(axis=1))
    bx1 = np.maximum(np.maximum.reduceat(mx, starts), np.where(inside, sx, -1).max(axis=1))
    by0 = np.minimum(np.minimum.reduceat(my, starts), np.where(inside, sy, h).min(axis=1))
    by1 = np.maximum(np.maximum.reduceat(my, starts), np.where(inside, sy, -1).max(axis=1))
    any_inside = inside.any(axis=1)
    for i, hyp in enumerate(nonempty):
        if not any_inside[i]:
            continue
        sel = np.flatnonzero(inside[i])
        ox, oy = bx0[i], by0[i]
        src = np.full((by1[i] - oy + 1, bx1[i] - ox + 1), 255, np.uint8)
        pts = model_points[offsets[hyp]:offsets[hyp + 1]]
        src[pts[:, 1] - oy, pts[:, 0] - ox] = 0
        dmap = exact_euclidean(src)
        out[hyp, sel] = dmap[sy[sel] - oy, sx[sel] - ox]
    return out
