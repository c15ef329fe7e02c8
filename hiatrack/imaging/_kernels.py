"""Compiled (numba) scoring kernels: ``DD̄(S, M)``'s distances for a batch
of hypotheses, and both terms of eq. 3.10 in one call
(:func:`hiatrack.imaging.score.camera_terms`), and that for every camera
at once (:func:`camera_batch_terms`); and the continued chain coordinates
of the edge grouping's tangent angles (:func:`continued_coordinates`), and the
thinning of edge linking (:func:`thin_simple_points`).

This module imports numba at its top: import it only through
:func:`hiatrack.imaging.score.compiled_scoring`, which returns None when
numba cannot be imported (the numpy paths then run instead).
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _squared_cap(threshold):
    """The smallest integer squared distance whose float32 square root
    exceeds ``threshold`` (2^62 for an infinite one): a search may stop at
    it, since every distance from it on is rejected."""
    if not np.isfinite(threshold):
        return np.int64(1) << 62
    cap = np.int64(max(threshold, 0.0) ** 2)
    while cap > 0 and np.sqrt(np.float32(cap - 1)) > threshold:
        cap -= 1
    while np.sqrt(np.float32(cap)) <= threshold:
        cap += 1
    return cap


@numba.njit(cache=True, inline="always")
def _nearest_in_row(mx, lo, hi, px, dy2, best):
    """The smallest ``dx^2 + dy2`` over the points ``lo .. hi - 1`` of one
    row (x ascending), or ``best`` if smaller: only the two points around
    ``px`` can be nearest."""
    a, b = lo, hi
    while a < b:                      # the first point with x >= px
        mid = (a + b) >> 1
        if mx[mid] < px:
            a = mid + 1
        else:
            b = mid
    if a < hi:
        dx = mx[a] - px
        d2 = dx * dx + dy2
        if d2 < best:
            best = d2
    if a > lo:
        dx = px - mx[a - 1]
        d2 = dx * dx + dy2
        if d2 < best:
            best = d2
    return best


@numba.njit(cache=True)
def scene_distances(mx, my, offsets, sx, sy, threshold, out):
    """Fill ``out`` (N, S) with the distance of every scene point to each
    hypothesis' contour points, ``inf`` beyond ``threshold`` (``inf``: no
    limit) or where a hypothesis has no points: the float32 square root of
    the smallest integer squared distance, exactly what
    :func:`~hiatrack.imaging.distance.exact_euclidean` gives (scene points
    outside the contour's bounding box grown by ``threshold`` are not
    looked at).

    A hypothesis' points in row-major order (the synthesis gives them so)
    are searched row by row from the scene point's row outwards, up and
    down, until the rows are farther than the nearest point found or than
    the threshold; in each row only the two points around the scene
    point's column can be nearest. In another order, all are compared.
    Either way the same minimum (below the threshold) as over all points.

    ``mx, my`` (P,) int64: contour pixels, hypothesis after hypothesis
    (``offsets`` (N + 1,)); ``sx, sy`` (S,) int64: scene pixels; ``out``
    is filled with inf beforehand."""
    n_hyp = offsets.size - 1
    cap = _squared_cap(threshold)
    starts = np.empty(1, np.int64)
    for h in range(n_hyp):
        a, b = offsets[h], offsets[h + 1]
        if b <= a:
            continue
        x0 = x1 = mx[a]
        y0 = y1 = my[a]
        rows = True
        for i in range(a + 1, b):
            x0 = min(x0, mx[i])
            x1 = max(x1, mx[i])
            y0 = min(y0, my[i])
            y1 = max(y1, my[i])
            if my[i] < my[i - 1] or (my[i] == my[i - 1] and mx[i] < mx[i - 1]):
                rows = False
        if rows:   # starts[r - y0]: the first point of row r (b past the last)
            n_rows = y1 - y0 + 1
            if starts.size < n_rows + 1:
                starts = np.empty(2 * (n_rows + 1), np.int64)
            r = y0
            for i in range(a, b):
                while r <= my[i]:
                    starts[r - y0] = i
                    r += 1
            while r <= y1 + 1:
                starts[r - y0] = b
                r += 1
        for s in range(sx.size):
            px, py = sx[s], sy[s]
            if px < x0 - threshold or px > x1 + threshold or py < y0 - threshold \
                    or py > y1 + threshold:
                continue
            best = cap
            if rows:
                # Down, then up: two loops spelt out (one helper with the
                # direction as an argument took 30 % more time per call).
                r = max(py, y0)
                while r <= y1:                                   # down
                    dy = r - py
                    if dy * dy >= best:
                        break
                    lo, hi = starts[r - y0], starts[r - y0 + 1]
                    if hi > lo:
                        best = _nearest_in_row(mx, lo, hi, px, dy * dy, best)
                    r += 1
                r = min(py - 1, y1)
                while r >= y0:                                   # up
                    dy = py - r
                    if dy * dy >= best:
                        break
                    lo, hi = starts[r - y0], starts[r - y0 + 1]
                    if hi > lo:
                        best = _nearest_in_row(mx, lo, hi, px, dy * dy, best)
                    r -= 1
            else:
                for i in range(a, b):
                    dx = px - mx[i]
                    dy = py - my[i]
                    d2 = dx * dx + dy * dy
                    if d2 < best:
                        best = d2
                        if best == 0:
                            break
            d = np.sqrt(np.float32(best))
            if d <= threshold:
                out[h, s] = d


@numba.njit(cache=True)
def robust_means(dd, offsets, theta, k_sigma, means):
    """:func:`hiatrack.imaging.chamfer.robust_means` with a threshold
    ``theta``: fill ``means`` (G,) from ``dd`` (N,) float64 and ``offsets``
    (G + 1,). The same sums in the same order as the numpy version's
    ``bincount``, so the same means to the bit (``k_sigma`` inf: no
    second rejection)."""
    for g in range(offsets.size - 1):
        a, b = offsets[g], offsets[g + 1]
        if b <= a:
            means[g] = 0.0
            continue
        n = 0
        s = 0.0
        for i in range(a, b):
            if dd[i] <= theta:
                n += 1
                s += dd[i]
        if np.isfinite(k_sigma):
            mu = s / max(n, 1)
            v = 0.0
            for i in range(a, b):
                if dd[i] <= theta:
                    dev = dd[i] - mu
                    v += dev * dev
            limit = mu + k_sigma * np.sqrt(v / max(n, 1))
            n = 0
            s = 0.0
            for i in range(a, b):
                if dd[i] <= theta and dd[i] <= limit:
                    n += 1
                    s += dd[i]
        means[g] = s / n if n > 0 else theta


@numba.njit(cache=True)
def chamfer_terms(model_points, offsets, scene_points, scene_map, theta, k_sigma, model_term,
                  scene_term):
    """Both directed terms of eq. 3.10 for a batch of hypotheses in one
    camera, in one call: :func:`hiatrack.imaging.score.camera_terms` with a
    threshold ``theta`` (the same lookups, distances and sums, so the same
    terms to the bit).

    ``model_points`` (P, 2) int: contour pixels ``(x, y)``, hypothesis after
    hypothesis (``offsets`` (N + 1,) int64); ``scene_points`` (S, 2) int;
    ``scene_map`` (H, W) float32 their distance map (IndexError for a
    contour pixel outside it); fills ``model_term`` and ``scene_term`` (N,)
    float64."""
    n_hyp = offsets.size - 1
    n_model = model_points.shape[0]
    H, W = scene_map.shape
    dd = np.empty(n_model)
    mx = np.empty(n_model, np.int64)
    my = np.empty(n_model, np.int64)
    for i in range(n_model):
        mx[i] = model_points[i, 0]
        my[i] = model_points[i, 1]
        if mx[i] < 0 or mx[i] >= W or my[i] < 0 or my[i] >= H:
            raise IndexError("a contour pixel lies outside the distance map")
        dd[i] = scene_map[my[i], mx[i]]
    robust_means(dd, offsets, theta, k_sigma, model_term)
    n_scene = scene_points.shape[0]
    if n_scene == 0:
        scene_term[:] = 0.0
        return
    sx = np.empty(n_scene, np.int64)
    sy = np.empty(n_scene, np.int64)
    for s in range(n_scene):
        sx[s] = scene_points[s, 0]
        sy[s] = scene_points[s, 1]
    dd_scene = np.full((n_hyp, n_scene), np.inf)
    scene_distances(mx, my, offsets, sx, sy, theta, dd_scene)
    robust_means(dd_scene.ravel(), np.arange(n_hyp + 1) * n_scene, theta, k_sigma, scene_term)


@numba.njit(cache=True)
def camera_batch_terms(points, offsets, scene_points, scene_maps, theta, k_sigma, model_term,
                       scene_term):
    """:func:`chamfer_terms` of every camera in one call.

    ``points`` (P, 2) int: contour pixels, camera ``c``'s of hypothesis
    ``h`` at ``offsets[c, h]:offsets[c, h + 1]`` (``offsets`` (C, N + 1)
    int64, each row ascending); ``scene_points`` and ``scene_maps``: tuples
    of C arrays (S_c, 2) int and (H, W) float32; fills ``model_term`` and
    ``scene_term`` (C, N) float64."""
    C, n1 = offsets.shape
    local = np.empty(n1, np.int64)
    for c in range(C):
        a = offsets[c, 0]
        for h in range(n1):
            local[h] = offsets[c, h] - a
        chamfer_terms(points[a:offsets[c, n1 - 1]], local, scene_points[c], scene_maps[c], theta,
                      k_sigma, model_term[c], scene_term[c])


@numba.njit(cache=True)
def euclidean_edt(src, roots):
    """Exact Euclidean distance (float32) from every pixel of ``src`` (H, W)
    uint8 to its nearest zero pixel: ``roots[k]`` of the integer squared
    distance ``k``, found by Meijster, Roerdink and Hesselink's two
    separable passes in integer arithmetic
    (:func:`~hiatrack.imaging.distance.exact_euclidean`). ``roots`` must
    reach ``(H - 1) ** 2 + (W - 1) ** 2``; ``src`` must hold a zero."""
    H, W = src.shape
    inf = H + W
    g = np.empty((H, W), np.int32)
    for x in range(W):
        g[0, x] = 0 if src[0, x] == 0 else inf
    for y in range(1, H):
        for x in range(W):
            g[y, x] = 0 if src[y, x] == 0 else g[y - 1, x] + 1
    for y in range(H - 2, -1, -1):
        for x in range(W):
            if g[y + 1, x] < g[y, x]:
                g[y, x] = g[y + 1, x] + 1
    out = np.empty((H, W), np.float32)
    f = np.empty(W, np.int64)
    s = np.empty(W, np.int64)
    t = np.empty(W, np.int64)
    for y in range(H):
        for x in range(W):
            f[x] = np.int64(g[y, x]) * g[y, x]
        q = 0
        s[0] = 0
        t[0] = 0
        for u in range(1, W):
            while q >= 0:
                a = t[q] - s[q]
                b = t[q] - u
                if a * a + f[s[q]] <= b * b + f[u]:
                    break
                q -= 1
            if q < 0:
                q = 0
                s[0] = u
            else:
                i = s[q]
                w = 1 + (u * u - i * i + f[u] - f[i]) // (2 * (u - i))
                if w < W:
                    q += 1
                    s[q] = u
                    t[q] = w
        for u in range(W - 1, -1, -1):
            d = u - s[q]
            out[y, u] = roots[d * d + f[s[q]]]
            if u == t[q]:
                q -= 1
    return out


@numba.njit(cache=True)
def continued_coordinates(points, starts, lengths, closed, radius, out):
    """The window of every chain point, continued past the chain's ends:
    ``out[c, i, k]`` (c = 0 for x, 1 for y; (2, N, 2 radius + 1)) is
    ``a * p[main] + b * p[mirror]`` of :func:`hiatrack.imaging.edges._tangent_angles`
    for shift ``k - radius`` (the same indices and weights, the same two
    products and sum: the same numbers). ``points`` (N, 2) float64, chains
    ``starts``, ``lengths``, ``closed`` (S,)."""
    K = 2 * radius + 1
    for s in range(starts.size):
        first, L = starts[s], lengths[s]
        for i in range(L):
            for k in range(K):
                j = i + k - radius
                low = not closed[s] and j < 0
                high = not closed[s] and j >= L
                if closed[s]:
                    m = j % L
                    if m < 0:
                        m += L
                else:
                    m = min(max(j, 0), L - 1)
                r = -j if low else 2 * (L - 1) - j
                r = min(max(r, 0), L - 1)
                a = 2.0 if (low or high) else 1.0
                b = -1.0 if (low or high) else 0.0
                for c in range(2):
                    out[c, first + i, k] = a * points[first + m, c] + b * points[first + r, c]


@numba.njit(cache=True)
def thin_simple_points(flat, index, offsets, removable, width):
    """:func:`hiatrack.imaging.edges._thin`'s passes on the padded flat
    image ``flat`` (uint8, changed in place) from its set pixels ``index``
    (ascending): in each pass the four parity classes in turn, each
    pixel's 8-neighbour code (bit k: ``flat[i + offsets[k]]``) looked up in
    ``removable``; no two pixels of a class are neighbours, so deleting
    them one by one is deleting them together. Returns the pixels left
    (ascending) once a pass deletes none."""
    while True:
        removed = 0
        for c in range(4):
            for i in index:
                if (i % width) % 2 + 2 * ((i // width) % 2) != c:
                    continue
                code = 0
                for k in range(offsets.size):
                    code |= np.int64(flat[i + offsets[k]]) << k
                if removable[code]:
                    flat[i] = 0
                    removed += 1
        if removed == 0:
            return index
        n = 0
        for i in index:
            if flat[i] != 0:
                n += 1
        kept = np.empty(n, index.dtype)
        n = 0
        for i in index:
            if flat[i] != 0:
                kept[n] = i
                n += 1
        index = kept
