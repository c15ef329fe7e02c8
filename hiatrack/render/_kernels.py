"""Compiled (numba) synthesis of whole people (§3.5): outlines and z-buffer.

This module imports numba at its top: import it only through
:func:`hiatrack.render.synthesis.compiled_kernels`, which returns None when
numba cannot be imported (the numpy path then runs instead), so that
``import hiatrack`` and ``hiatrack --help`` never load numba.

* :func:`revolution_polygons` and :func:`hull_polygons`: the silhouette
  polygons of :class:`~hiatrack.render.synthesis._RevolutionOutline`
  (operation for operation: bit-identical) and of
  :class:`~hiatrack.render.synthesis._HullOutline` (the same contour-
  generator points; their hull by Andrew's monotone chain instead of
  ``cv2.convexHull``), instance by instance.
* :func:`whole_contours` draws, for a batch of hypotheses in several
  cameras, every part's polygon into one window per hypothesis and camera,
  and finds the occluding contours of the units asked for, following the
  rules of :class:`~hiatrack.render.synthesis.Synthesizer`:

  - rasterization: the pixel-centre rule of
    :func:`~hiatrack.render.synthesis.polygon_spans` (the same operations,
    so the same spans);
  - depth only where it matters: at pixels whose parts, with those of
    their 4-neighbours, belong to two units (or people), every covering
    part's front surface is found by the safeguarded Newton
    method of :meth:`_Surface.front <hiatrack.render.synthesis._Surface.front>`
    (same steps, same stopping rule) and the nearest shows (where several
    parts cover a pixel, those whose bounding box the ray enters beyond
    the nearest surface already found are skipped: Newton's result is
    never nearer than the box entry, so the same part shows). Newton's
    depth lies between the box entry and exit, so the depth intervals come
    first: a part whose interval starts beyond the nearest end of another's
    cannot show, and where one part is left it shows without Newton; a
    contour test (below) whose two intervals do not overlap is decided by
    them, and only the other tests find both depths (once per pixel). The
    same parts show and the same tests come out as with every depth found;
  - contours: a pixel showing unit ``U`` is a contour pixel of ``U`` when a
    4-neighbour inside the image shows the background, or another unit
    whose surface there is farther
    (:func:`~hiatrack.render.synthesis.unit_contours_from_depth`'s rule).

  The numpy path decides the last comparison without solving for ``U``'s
  own depth (:meth:`_Surface.before`, exact); here both depths come from
  Newton's method (steps below ``1e-3`` mm), so the two can differ where
  two surfaces cross within about that distance of a pixel's ray
  (``tests/render/test_kernels.py`` allows 1 contour pixel in 10,000; none
  differed in its cases).

* :func:`put_parts` and :func:`split_groups`: :func:`whole_contours`'
  inputs assembled (every part's polygon padded to one size) and its output
  split by unit, camera by camera (plain copies in one call each, instead
  of many small numpy ones).
* :func:`whole_batch`: a batch's placements, outlines, z-buffer and split
  in one call (cameras of one image size).
* :func:`polygon_row_spans`, :func:`front_rays` and :func:`before_rays`:
  the row spans, front depths and order tests of
  :meth:`Synthesizer.render <hiatrack.render.synthesis.Synthesizer.render>`.

No ``fastmath``: LLVM neither reassociates nor fuses, so the same
operations give the numpy path's numbers. ``error_model="numpy"``: a
division by zero gives inf or NaN (as in numpy), which the Newton
safeguards and the NaN polygons expect.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: Column layout of the per-part surface rows (``Synthesizer._whole_static``).
S_L, S_RX, S_RY, S_T1, S_T2, S_HX, S_HY, S_HZ, S_A, S_B, S_C, S_M = range(12)
N_SURFACE = 12

_NEWTON_STEPS = 12
_NEWTON_TOL_MM = 1e-3


@numba.njit(cache=True, error_model="numpy", inline="always")
def _pow_code(p):
    """``4 p`` when ``p`` is a multiple of 1/4 from 0 to 8 (:func:`_pow`
    then takes products and square roots), else -1 (``pow``)."""
    n4 = round(4.0 * p)
    if abs(4.0 * p - n4) > 1e-12 or n4 < 0 or n4 > 32:
        return -1
    return int(n4)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _pow(x, p, code):
    """``x ** p`` for ``x >= 0``, ``code`` from :func:`_pow_code`: products
    and square roots for multiples of 1/4 up to 8 (the numpy path's
    ``_power``), ``pow`` otherwise."""
    if code < 0:
        return x ** p
    # The common ones spelt out (the same products as the loop below).
    if code == 8:
        return x * x
    if code == 4:
        return x
    if code == 16:
        return ((x * x) * x) * x
    if code == 12:
        return (x * x) * x
    if code == 20:
        return (((x * x) * x) * x) * x
    if code == 10:
        return (x * x) * math.sqrt(x)
    if code == 6:
        return x * math.sqrt(x)
    whole = code // 4
    rest = code % 4
    out = 1.0
    first = True
    for _ in range(whole):
        if first:
            out = x
            first = False
        else:
            out = out * x
    if rest & 2:
        s = math.sqrt(x)
        if first:
            out = s
            first = False
        else:
            out = out * s
    if rest & 1:
        q = math.sqrt(math.sqrt(x))
        if first:
            out = q
        else:
            out = out * q
    return out


@numba.njit(cache=True, error_model="numpy", inline="always")
def _sign(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@numba.njit(cache=True, error_model="numpy", inline="always")
def _untaper(p, d, r, t, Z, dZ):
    """One lateral coordinate divided by its tapered radius ``r (1 + t Z)``,
    and its derivative along the ray (``_Surface.eval``'s operations)."""
    if t != 0.0:
        f = 1.0 + t * Z
        X = p / (r * f)
        return X, (d / r - X * t * dZ) / f
    return p / r, d / r


@numba.njit(cache=True, error_model="numpy", inline="always")
def _codes(s):
    """:func:`_pow_code` of the exponents :func:`_eval` raises to."""
    a, b, c = s[S_A], s[S_B], s[S_C]
    return (_pow_code(a), _pow_code(a - 1.0), _pow_code(b), _pow_code(b - 1.0), _pow_code(c),
            _pow_code(c - 1.0))


@numba.njit(cache=True, error_model="numpy")
def _eval(s, px, py, pz, dx, dy, dz, codes):
    """``F`` (eq. 3.5–3.6) and ``dF/dz`` along ``d`` at ``p``:
    :meth:`_Surface.eval` (``codes``: :func:`_codes` of ``s``)."""
    L, rx, ry, t1, t2 = s[S_L], s[S_RX], s[S_RY], s[S_T1], s[S_T2]
    a, b, c = s[S_A], s[S_B], s[S_C]
    Z = pz / L
    dZ = dz / L
    X, dX = _untaper(px, dx, rx, t1, Z, dZ)
    Y, dY = _untaper(py, dy, ry, t2, Z, dZ)
    if a == 2.0:
        G = X * X + Y * Y
        dG = 2.0 * (X * dX + Y * dY)
    else:
        ax, ay = abs(X), abs(Y)
        G = _pow(ax, a, codes[0]) + _pow(ay, a, codes[0])
        dG = a * (_pow(ax, a - 1.0, codes[1]) * _sign(X) * dX
                  + _pow(ay, a - 1.0, codes[1]) * _sign(Y) * dY)
    if b == 1.0:
        F, dF = G, dG
    elif b == 2.0:
        F, dF = G * G, 2.0 * G * dG
    else:
        G = max(G, 1e-300)
        F, dF = _pow(G, b, codes[2]), b * _pow(G, b - 1.0, codes[3]) * dG
    aZ = abs(Z)
    return F + _pow(aZ, c, codes[4]), dF + c * _pow(aZ, c - 1.0, codes[5]) * _sign(Z) * dZ


@numba.njit(cache=True, error_model="numpy", inline="always")
def _ray(place, xn, yn):
    """The ray of undistorted normalized pixel ``(xn, yn)`` in a part's
    frame (``place``: see :func:`_front`): origin ``ox, oy, oz`` and
    direction ``dx, dy, dz`` (unit depth)."""
    ox, oy, oz = place[9], place[10], place[11]
    dx = place[0] * xn + place[3] * yn + place[6]
    dy = place[1] * xn + place[4] * yn + place[7]
    dz = place[2] * xn + place[5] * yn + place[8]
    return ox, oy, oz, dx, dy, dz


@numba.njit(cache=True, error_model="numpy", inline="always")
def _box_entry(s, ox, oy, oz, dx, dy, dz):
    """Depths ``z0, z1`` where the ray enters and leaves the part's
    bounding box (``z1 <= z0``: it misses the box)."""
    z0 = -np.inf
    z1 = np.inf
    for o, d, h in ((ox, dx, s[S_HX]), (oy, dy, s[S_HY]), (oz, dz, s[S_HZ])):
        if abs(d) < 1e-300:
            d = 1e-300
        lo_ = (-h - o) / d
        hi_ = (h - o) / d
        if hi_ < lo_:
            lo_, hi_ = hi_, lo_
        z0 = max(z0, lo_)
        z1 = min(z1, hi_)
    return z0, z1


@numba.njit(cache=True, error_model="numpy")
def _front(s, place, xn, yn):
    """Depth (mm) of the first surface point along the ray of undistorted
    normalized pixel ``(xn, yn)``: :meth:`_Surface.front` for one ray.

    ``place`` holds the part -> camera rotation (row-major, 9) and the camera
    centre in the part frame (3)."""
    ox, oy, oz, dx, dy, dz = _ray(place, xn, yn)
    z0, z1 = _box_entry(s, ox, oy, oz, dx, dy, dz)
    return _newton(s, ox, oy, oz, dx, dy, dz, z0, z1)


@numba.njit(cache=True, error_model="numpy")
def _newton(s, ox, oy, oz, dx, dy, dz, z0, z1):
    """:func:`_front` from the box entry ``z0`` and exit ``z1``: never less
    than ``z0`` (``z0`` itself when the ray misses the box)."""
    if not z1 > z0:
        return z0
    m = s[S_M]
    n_roots = 0 if m == 1.0 else (1 if m == 2.0 else (2 if m == 4.0 else 3))
    z, top, lo, hi = z0, z1, z0, np.inf
    codes = _codes(s)
    for _ in range(_NEWTON_STEPS):
        F, dF = _eval(s, ox + z * dx, oy + z * dy, oz + z * dz, dx, dy, dz, codes)
        inside = F < 1.0
        if inside:
            hi = z
        elif dF < 0.0:
            lo = z
        r = F
        for _ in range(n_roots):
            r = math.sqrt(r)
        zn = min(z + (1.0 - r) * m * F / (r * dF), top)
        bad = (not zn > lo) or (not zn < hi) or (inside and dF >= 0.0)
        bracketed = math.isfinite(hi)
        if bad and bracketed:
            zn = 0.5 * (lo + hi)
        if bad and not bracketed:
            return z
        step = abs(zn - z)
        z = zn
        if step <= _NEWTON_TOL_MM:
            break
    return z


@numba.njit(cache=True, error_model="numpy")
def _spans(poly, n_vert, y_lo, n_rows, W, H, xl, xr):
    """:func:`polygon_spans` of one polygon over rows ``y_lo ..``: fills
    ``xl``, ``xr`` (n_rows,) with the crossing abscissae (inf / -inf)."""
    for i in range(n_rows):
        xl[i] = np.inf
        xr[i] = -np.inf
    area2 = 0.0
    for k in range(n_vert):
        k1 = (k + 1) % n_vert
        area2 += poly[k, 0] * poly[k1, 1] - poly[k1, 0] * poly[k, 1]
    if not math.isfinite(area2) or area2 == 0.0:
        return
    lo_row = max(y_lo, 0)
    hi_row = min(y_lo + n_rows - 1, H - 1)
    for k in range(n_vert):
        k1 = (k + 1) % n_vert
        x0, y0, x1, y1 = poly[k, 0], poly[k, 1], poly[k1, 0], poly[k1, 1]
        dy = y1 - y0
        if dy == 0.0:
            continue
        ra = max(math.ceil(min(y0, y1)), lo_row)
        rb = min(math.floor(max(y0, y1)), hi_row)
        if rb < ra:
            continue
        slope = (x1 - x0) / dy
        right = (dy > 0.0) == (area2 > 0.0)
        for r in range(int(ra), int(rb) + 1):
            x = x0 + (r - y0) * slope
            if right:
                xr[r - y_lo] = x
            else:
                xl[r - y_lo] = x


@numba.njit(cache=True, error_model="numpy")
def polygon_row_spans(poly, y_lo, n_rows, W, H):
    """:func:`~hiatrack.render.synthesis.polygon_spans` of one polygon (V,
    2) over rows ``y_lo ..``: ``cl, cr`` (n_rows,) int64 (the same
    crossings, clipped and rounded alike)."""
    xl = np.empty(n_rows)
    xr = np.empty(n_rows)
    _spans(poly, poly.shape[0], y_lo, n_rows, W, H, xl, xr)
    cl = np.empty(n_rows, np.int64)
    cr = np.empty(n_rows, np.int64)
    for i in range(n_rows):
        cl[i] = int(max(math.ceil(min(max(xl[i], -1.0), float(W))), 0.0))
        cr[i] = int(min(math.floor(min(max(xr[i], -1.0), float(W))), W - 1.0))
    return cl, cr


@numba.njit(cache=True, error_model="numpy")
def _window(poly, W, H, rows, nv, cols):
    """Rows of each polygon (P, 2) -> ``rows`` (``y_lo > y_hi``: not drawn)
    and the inclusive pixel box over them all ``(X0, Y0, X1, Y1)``
    (``X1 < X0`` when nothing is drawn); polygon ``p``'s vertices are
    ``poly[p, :nv[p]]``; ``cols`` (P, 2) each drawn polygon's columns, one
    more on either side (for the rounding of its crossings)."""
    X0, Y0, X1, Y1 = W, H, -1, -1
    for p in range(poly.shape[0]):
        rows[p, 0], rows[p, 1] = 0, -1
        ok = True
        ymin, ymax, xmin, xmax = np.inf, -np.inf, np.inf, -np.inf
        for k in range(nv[p]):
            x, y = poly[p, k, 0], poly[p, k, 1]
            if not (math.isfinite(x) and math.isfinite(y)):
                ok = False
                break
            ymin, ymax = min(ymin, y), max(ymax, y)
            xmin, xmax = min(xmin, x), max(xmax, x)
        if not ok:
            continue
        lo = max(int(math.ceil(ymin)), 0)
        hi = min(int(math.floor(ymax)), H - 1)
        if hi < lo:
            continue
        rows[p, 0], rows[p, 1] = lo, hi
        cols[p, 0], cols[p, 1] = int(math.ceil(xmin)) - 1, int(math.floor(xmax)) + 1
        Y0, Y1 = min(Y0, lo), max(Y1, hi)
        X0 = min(X0, max(int(math.ceil(xmin)), 0))
        X1 = max(X1, min(int(math.floor(xmax)), W - 1))
    if Y1 < Y0:
        X1 = X0 - 1
    return X0, Y0, X1, Y1


@numba.njit(cache=True, error_model="numpy")
def _wanted_box(poly, group, want, rows, nv):
    """Inclusive pixel box ``(X0, Y0, X1, Y1)`` of the polygons of the
    wanted groups (rows and vertex counts from :func:`_window`; ``X1 <
    X0``: none drawn)."""
    X0, Y0, X1, Y1 = 1 << 30, 1 << 30, -1, -1
    for p in range(poly.shape[0]):
        if not want[group[p]] or rows[p, 1] < rows[p, 0]:
            continue
        Y0, Y1 = min(Y0, rows[p, 0]), max(Y1, rows[p, 1])
        for k in range(nv[p]):
            X0 = min(X0, int(math.ceil(poly[p, k, 0])))
            X1 = max(X1, int(math.floor(poly[p, k, 0])))
    if Y1 < Y0:
        X1 = X0 - 1
    return X0, Y0, X1, Y1


@numba.njit(cache=True, error_model="numpy", inline="always")
def _depth(r, cc, X0, Y0, W, lab, places, surfaces, xn, yn, zb, zset, zlo, zhi):
    """Depth of the part shown at window pixel ``(r, cc)``, found once:
    :func:`_front` from the box interval ``zlo, zhi`` already found there
    (``zhi == zlo`` where the ray misses the box, which :func:`_newton`
    then returns, as :func:`_front` does)."""
    if not zset[r, cc]:
        f = (r + Y0 - 1) * W + (cc + X0 - 1)
        p = lab[r, cc]
        ox, oy, oz, dx, dy, dz = _ray(places[p], xn[f], yn[f])
        zb[r, cc] = _newton(surfaces[p], ox, oy, oz, dx, dy, dz, zlo[r, cc], zhi[r, cc])
        zset[r, cc] = True
    return zb[r, cc]


@numba.njit(cache=True, error_model="numpy")
def _one_view(poly, places, surfaces, group, same, want, W, H, xn, yn, rows, nv, cols, box, out):
    """Contour pixels ``(x, y, group)`` of one hypothesis in one camera
    into ``out``; returns how many. Only the pixels of ``box`` are drawn:
    it must hold every pixel of the wanted groups and 2 more around them
    (a contour pixel's neighbour, whose depth is decided by its own
    neighbours), or reach the edge of everything drawn."""
    P = poly.shape[0]
    X0, Y0, X1, Y1 = box[0], box[1], box[2], box[3]
    if X1 < X0:
        return 0
    # Window: image rows Y0-1..Y1+1, columns X0-1..X1+1.
    Rw, Cw = Y1 - Y0 + 3, X1 - X0 + 3
    pmask = np.zeros((Rw, Cw), np.int64)
    lab = np.full((Rw, Cw), -1, np.int8)
    # Depths are set (and read) only where two groups meet.
    zb = np.empty((Rw, Cw))
    zset = np.zeros((Rw, Cw), np.bool_)
    zlo = np.empty((Rw, Cw))              # the shown part's depth interval
    zhi = np.empty((Rw, Cw))
    xl = np.empty(Rw, np.float64)  # spans of a part's rows in the window
    xr = np.empty(Rw, np.float64)
    entry = np.empty(P)                   # covering parts sorted by box entry
    leave = np.empty(P)
    cand = np.empty(P, np.int64)
    ray = np.empty((P, 6))                # each covering part's ray in its frame
    for p in range(P):
        y_lo, y_hi = max(rows[p, 0], Y0), min(rows[p, 1], Y1)   # the window's rows
        if y_hi < y_lo or cols[p, 1] < X0 or cols[p, 0] > X1:
            continue
        n_rows = y_hi - y_lo + 1
        _spans(poly[p], nv[p], y_lo, n_rows, W, H, xl, xr)
        pb = np.int64(1) << p
        for i in range(n_rows):
            cl = max(math.ceil(min(max(xl[i], -1.0), float(W))), 0.0, float(X0))
            cr = min(math.floor(min(max(xr[i], -1.0), float(W))), W - 1.0, float(X1))
            if cr < cl:
                continue
            r = y_lo + i - Y0 + 1
            for x in range(int(cl), int(cr) + 1):
                cc = x - X0 + 1
                pmask[r, cc] |= pb
                lab[r, cc] = p
    # Depth only where two groups meet: among the parts covering a pixel or
    # its 4-neighbours. Where all of them belong to one group (one unit of
    # one person: the elbow, the neck inside head and torso) the pixel shows
    # that group whichever part is in front, and no neighbour of another
    # group compares depths with it.
    #
    # Where they meet, each covering part's depth interval along the ray
    # comes first: from its box entry to its box exit (the entry when the
    # ray misses the box), which holds its Newton depth. A part whose
    # interval starts beyond the nearest end of another's cannot show; when
    # one part is left it shows, and its depth is found only if a contour
    # test below cannot be decided by the intervals either (``zset``).
    for r in range(1, Rw - 1):
        for cc in range(1, Cw - 1):
            if pmask[r, cc] == 0:
                continue
            bits = (pmask[r, cc] | pmask[r - 1, cc] | pmask[r + 1, cc] | pmask[r, cc - 1]
                    | pmask[r, cc + 1])
            if (bits & ~same[lab[r, cc]]) == 0:
                continue
            f = (r + Y0 - 1) * W + (cc + X0 - 1)
            bits = pmask[r, cc]
            best, best_p = np.inf, lab[r, cc]
            if (bits & (bits - 1)) == 0:          # one part
                ox, oy, oz, dx, dy, dz = _ray(places[best_p], xn[f], yn[f])
                z0, z1 = _box_entry(surfaces[best_p], ox, oy, oz, dx, dy, dz)
                zlo[r, cc], zhi[r, cc] = z0, (z1 if z1 > z0 else z0)
                continue
            # Several: sorted by box entry (ties to the lowest part index),
            # those that can show by their intervals.
            n = 0
            near = np.inf
            for p in range(P):
                if (bits >> p) & 1:
                    ox, oy, oz, dx, dy, dz = _ray(places[p], xn[f], yn[f])
                    ray[p, 0], ray[p, 1], ray[p, 2] = ox, oy, oz
                    ray[p, 3], ray[p, 4], ray[p, 5] = dx, dy, dz
                    z0, z1 = _box_entry(surfaces[p], ox, oy, oz, dx, dy, dz)
                    near = min(near, z1 if z1 > z0 else z0)
                    k = n
                    while k > 0 and entry[k - 1] > z0:
                        entry[k], leave[k], cand[k] = entry[k - 1], leave[k - 1], cand[k - 1]
                        k -= 1
                    entry[k], leave[k], cand[k] = z0, z1, p
                    n += 1
            while n > 1 and entry[n - 1] > near:
                n -= 1
            if n == 1:
                p = cand[0]
                lab[r, cc] = p
                zlo[r, cc], zhi[r, cc] = entry[0], (leave[0] if leave[0] > entry[0] else entry[0])
                continue
            # Newton's method, nearest box entries first: a part whose box
            # the ray enters beyond the nearest surface found cannot show.
            for k in range(n):
                if entry[k] > best:
                    continue
                p = cand[k]
                z = _newton(surfaces[p], ray[p, 0], ray[p, 1], ray[p, 2], ray[p, 3], ray[p, 4],
                            ray[p, 5], entry[k], leave[k])
                if z < best or (z == best and z < np.inf and p < best_p):
                    best, best_p = z, p
            zb[r, cc] = best
            zlo[r, cc] = zhi[r, cc] = best
            zset[r, cc] = True
            lab[r, cc] = best_p
    # Contours in row-major order. A pixel whose 4 neighbours show its own
    # group is no contour pixel (the window's border rows and columns are in
    # the image unless the window touches its edge).
    gimg = np.full((Rw, Cw), -1, np.int8)
    for r in range(1, Rw - 1):
        for cc in range(1, Cw - 1):
            p = lab[r, cc]
            if p >= 0:
                gimg[r, cc] = group[p]
    inside = Y0 >= 1 and X0 >= 1 and Y1 <= H - 2 and X1 <= W - 2
    n_out = 0
    for r in range(1, Rw - 1):
        y = r + Y0 - 1
        for cc in range(1, Cw - 1):
            u = gimg[r, cc]
            if u < 0:
                continue
            if not want[u]:
                continue
            if (inside and gimg[r - 1, cc] == u and gimg[r + 1, cc] == u
                    and gimg[r, cc - 1] == u and gimg[r, cc + 1] == u):
                continue
            x = cc + X0 - 1
            edge = False
            for k in range(4):
                qr, qc = r, cc
                if k == 0:
                    qr = r - 1
                elif k == 1:
                    qr = r + 1
                elif k == 2:
                    qc = cc - 1
                else:
                    qc = cc + 1
                qy, qx = qr + Y0 - 1, qc + X0 - 1
                if qy < 0 or qy >= H or qx < 0 or qx >= W:
                    continue
                q = lab[qr, qc]
                if q < 0:
                    edge = True
                    break
                if group[q] == u:
                    continue
                # Is the neighbour's surface farther? By the intervals where
                # they do not overlap, else by both depths.
                if zhi[r, cc] < zlo[qr, qc]:
                    edge = True
                    break
                if zlo[r, cc] >= zhi[qr, qc]:
                    continue
                z = _depth(r, cc, X0, Y0, W, lab, places, surfaces, xn, yn, zb, zset, zlo, zhi)
                zq = _depth(qr, qc, X0, Y0, W, lab, places, surfaces, xn, yn, zb, zset, zlo, zhi)
                if z < zq:
                    edge = True
                    break
            if edge:
                out[n_out, 0] = x
                out[n_out, 1] = y
                out[n_out, 2] = u
                n_out += 1
    return n_out


@numba.njit(cache=True, error_model="numpy", inline="always")
def _take_polygon(src, dst, nv, p):
    """``src`` (V', 2) into ``dst[p]`` without the copies of its last vertex
    that pad it (they add nothing to its box, its area or its edges);
    ``nv[p]`` its vertices."""
    k = src.shape[0] - 1
    while k > 0 and src[k, 0] == src[k - 1, 0] and src[k, 1] == src[k - 1, 1]:
        k -= 1
    for i in range(k + 1):
        dst[p, i, 0] = src[i, 0]
        dst[p, i, 1] = src[i, 1]
    nv[p] = k + 1


@numba.njit(cache=True, error_model="numpy")
def whole_contours(poly, places, index, still_poly, still_places, still_index, surfaces, group,
                   want, W, H, xn, yn):
    """Occluding contours of the wanted groups for a batch of hypotheses
    in several cameras of one image size.

    One thread: with numba's parallel loop over the (camera, hypothesis)
    pairs, a second process on this 2-core machine (another tracking run,
    or the test suite's second worker) made it 8 times slower (diagnostic
    run).

    Parameters
    ----------
    poly : (C, B, M, V, 2) float64
        Silhouette polygons (pixels) of the parts that move, in every
        hypothesis and camera, each padded by repeating its last vertex; a
        polygon holding NaN is not drawn.
    places : (C, B, M, 12) float64
        Part -> camera rotation (row-major) and camera centre in the part
        frame, per instance.
    index : (M,) int64
        The part (row of ``surfaces``) of each.
    still_poly, still_places, still_index : (C, S, V', 2), (C, S, 12), (S,)
        The same of the parts that are the same in every hypothesis; every
        part is in ``index`` or in ``still_index`` (P = M + S <= 63).
    surfaces : (P, 12) float64
        Surface rows of the parts (:data:`N_SURFACE` columns).
    group : (P,) int64
        ``person * 5 + unit`` of each part (< 63).
    want : (G,) bool
        Groups whose contours are returned.
    W, H : int
    xn, yn : (C, H W) float64
        Undistorted normalized coordinates of the pixel centres, per camera.

    Returns
    -------
    points : (N, 3) int32
        ``(x, y, group)`` of every contour pixel, camera by camera and
        hypothesis by hypothesis, each in row-major order.
    counts : (C, B) int64
        Points of each camera and hypothesis.
    """
    C, B, M = poly.shape[0], poly.shape[1], poly.shape[2]
    P = surfaces.shape[0]
    n = C * B
    # One hypothesis' polygons and placements in one camera.
    cur = np.empty((P, max(poly.shape[3], still_poly.shape[2]), 2))
    cur_places = np.empty((P, 12))
    # Parts of each part's group, as bits: a pixel's 4-neighbourhood holds
    # two groups when its parts are not all in the first one's.
    same = np.zeros(P, np.int64)
    for p in range(P):
        for k in range(P):
            if group[k] == group[p]:
                same[p] |= np.int64(1) << k
    rows = np.empty((P, 2), np.int64)
    nv = np.empty(P, np.int64)
    cols = np.empty((P, 2), np.int64)
    box = np.empty(4, np.int64)
    counts = np.zeros(n, np.int64)
    out = np.empty((4096, 3), np.int32)
    n_out = 0
    for it in range(n):
        ci, bi = it // B, it % B
        for j in range(M):
            _take_polygon(poly[ci, bi, j], cur, nv, index[j])
            cur_places[index[j]] = places[ci, bi, j]
        if bi == 0:
            for j in range(still_index.size):
                _take_polygon(still_poly[ci, j], cur, nv, still_index[j])
                cur_places[still_index[j]] = still_places[ci, j]
        X0, Y0, X1, Y1 = _window(cur, W, H, rows, nv, cols)
        if X1 < X0:
            continue
        # Only around the wanted groups' parts (a limb's hypotheses: the
        # limb, not the whole person).
        x0, y0, x1, y1 = _wanted_box(cur, group, want, rows, nv)
        if x1 < x0:
            continue
        X0, Y0 = max(X0, x0 - 2), max(Y0, y0 - 2)
        X1, Y1 = min(X1, x1 + 2), min(Y1, y1 + 2)
        box[0], box[1], box[2], box[3] = X0, Y0, X1, Y1
        need = n_out + (X1 - X0 + 1) * (Y1 - Y0 + 1)   # at most every pixel
        if need > out.shape[0]:
            grown = np.empty((max(need, 2 * out.shape[0]), 3), np.int32)
            grown[:n_out] = out[:n_out]
            out = grown
        counts[it] = _one_view(cur, cur_places, surfaces, group, same, want, W, H,
                               xn[ci], yn[ci], rows, nv, cols, box, out[n_out:])
        n_out += counts[it]
    out = out[:n_out]
    return out, counts.reshape(C, B)


@numba.njit(cache=True)
def put_parts(polys, places, index, poly, place):
    """``polys[:, :, index] = poly`` and ``places[:, :, index] = place``
    (:func:`whole_contours`' inputs), each polygon padded to ``polys``'
    V vertices by repeating its last one.

    ``poly`` (C, B', M, V', 2) with V' <= V and ``place`` (C, B', M, 12):
    B' is the hypotheses' B, or 1 for parts that are the same in every
    hypothesis; ``index`` (M,) int64."""
    C, B, V = polys.shape[0], polys.shape[1], polys.shape[3]
    Bp, M, Vp = poly.shape[1], poly.shape[2], poly.shape[3]
    for c in range(C):
        for b in range(B):
            bs = b if Bp > 1 else 0
            for j in range(M):
                g = index[j]
                for k in range(V):
                    kk = min(k, Vp - 1)
                    polys[c, b, g, k, 0] = poly[c, bs, j, kk, 0]
                    polys[c, b, g, k, 1] = poly[c, bs, j, kk, 1]
                for q in range(12):
                    places[c, b, g, q] = place[c, bs, j, q]


@numba.njit(cache=True)
def split_groups(points, counts, groups):
    """The contour pixels of :func:`whole_contours` regrouped: camera by
    camera, for each of ``groups`` (U,) in turn, its pixels hypothesis by
    hypothesis in their order (each hypothesis' row-major).

    Returns
    -------
    xy : (N', 2) int32
        ``(x, y)`` of the pixels of the groups asked for.
    offsets : (C, U, B + 1) int64
        ``xy[offsets[c, u, h]:offsets[c, u, h + 1]]`` are group ``u``'s
        pixels of hypothesis ``h`` in camera ``c``.
    """
    C, B = counts.shape
    U = groups.size
    xy = np.empty((points.shape[0], 2), np.int32)
    offsets = np.empty((C, U, B + 1), np.int64)
    n = 0
    start = 0
    for c in range(C):
        first = start
        for u in range(U):
            g = groups[u]
            at = first
            for h in range(B):
                offsets[c, u, h] = n
                for i in range(at, at + counts[c, h]):
                    if points[i, 2] == g:
                        xy[n, 0] = points[i, 0]
                        xy[n, 1] = points[i, 1]
                        n += 1
                at += counts[c, h]
            offsets[c, u, B] = n
            start = at
    return xy[:n], offsets


@numba.njit(cache=True, error_model="numpy", inline="always")
def _spow(x, e):
    """``sign(x) |x|^e`` (``signed_power``); ``|x|^1`` is ``|x|`` exactly."""
    if e == 1.0:
        return _sign(x) * abs(x)
    return _sign(x) * abs(x) ** e


@numba.njit(cache=True, error_model="numpy", inline="always")
def _project(X, Y, Z, fx, fy, cx, cy, d, distorted):
    """:meth:`_Cam.project <hiatrack.render.synthesis._Cam.project>` of one point."""
    inv_z = 1.0 / Z
    x = X * inv_z
    y = Y * inv_z
    if distorted:
        r2 = x * x + y * y
        r4 = r2 * r2
        r6 = r4 * r2
        radial = (1 + d[0] * r2 + d[1] * r4 + d[4] * r6) / (1 + d[5] * r2 + d[6] * r4 + d[7] * r6)
        a1 = 2 * x * y
        xd = x * radial + d[2] * a1 + d[3] * (r2 + 2 * x * x) + d[8] * r2 + d[9] * r4
        yd = y * radial + d[2] * (r2 + 2 * y * y) + d[3] * a1 + d[10] * r2 + d[11] * r4
        x, y = xd, yd
    return fx * x + cx, fy * y + cy


@numba.njit(cache=True, error_model="numpy")
def _clip01_nan(v):
    """``np.clip(np.nan_to_num(v), 0, 1)``."""
    if v != v:
        return 0.0
    return min(max(v, 0.0), 1.0)


@numba.njit(cache=True, error_model="numpy")
def revolution_polygons(z, rho, drho, cheb, Rc, tc, Kp, Dp, distorted, near):
    """:meth:`_RevolutionOutline.polygons <hiatrack.render.synthesis._RevolutionOutline.polygons>`
    instance by instance (the same operations).

    Parameters
    ----------
    z, rho, drho : (J,) float64
        The ring table.
    cheb : (n,) float64
        Chebyshev positions in [0, 1].
    Rc, tc : (B, 3, 3), (B, 3) float64
        Part -> camera transforms.
    Kp, Dp : (B, 4), (B, 12) float64
        Per instance ``fx, fy, cx, cy`` and the 12 distortion coefficients.
    distorted : bool
    near : float
        Closest depth drawn (mm).

    Returns
    -------
    (B, 2 n, 2) float64
        Outline pixels; NaN rows where the camera is inside the part or the
        part reaches behind ``near``.
    """
    B = Rc.shape[0]
    J = z.size
    ns = cheb.size
    out = np.empty((B, 2 * ns, 2))
    q = np.empty(J)
    px = np.empty(2 * ns)
    py = np.empty(2 * ns)
    pz = np.empty(2 * ns)
    for b in range(B):
        R = Rc[b]
        t = tc[b]
        Cx = -(R[0, 0] * t[0] + R[1, 0] * t[1] + R[2, 0] * t[2])
        Cy = -(R[0, 1] * t[0] + R[1, 1] * t[1] + R[2, 1] * t[2])
        Cz = -(R[0, 2] * t[0] + R[1, 2] * t[1] + R[2, 2] * t[2])
        Cr = max(math.sqrt(Cx * Cx + Cy * Cy), 1e-9)
        cphi, sphi = Cx / Cr, Cy / Cr
        j_lo, j_hi = -1, -1
        for j in range(J):
            q[j] = (rho[j] - drho[j] * (z[j] - Cz)) / Cr
            if abs(q[j]) <= 1.0:
                if j_lo < 0:
                    j_lo = j
                j_hi = j
        ok = j_lo >= 0
        if not ok:
            j_lo, j_hi = 0, J - 1
        f_lo = 0.0
        if j_lo > 0:
            qa, qb = q[j_lo - 1], q[j_lo]
            f_lo = j_lo - _clip01_nan((_sign(qa) - qb) / (qa - qb))
        f_hi = J - 1.0
        if j_hi < J - 1:
            qa, qb = q[j_hi + 1], q[j_hi]
            f_hi = j_hi + _clip01_nan((_sign(qa) - qb) / (qa - qb))
        for k in range(ns):
            f = f_lo + (f_hi - f_lo) * cheb[k]
            i0 = min(int(f), J - 2)
            w = f - i0
            zz = z[i0] * (1 - w) + z[i0 + 1] * w
            rr = rho[i0] * (1 - w) + rho[i0 + 1] * w
            dr = drho[i0] * (1 - w) + drho[i0 + 1] * w
            qs = min(max((rr - dr * (zz - Cz)) / Cr, -1.0), 1.0)
            ss = math.sqrt(1.0 - qs * qs)
            px[k] = rr * (cphi * qs - sphi * ss)
            py[k] = rr * (sphi * qs + cphi * ss)
            pz[k] = zz
            m = 2 * ns - 1 - k
            px[m] = rr * (cphi * qs + sphi * ss)
            py[m] = rr * (sphi * qs - cphi * ss)
            pz[m] = zz
        bad = not ok
        fx, fy, cx, cy = Kp[b, 0], Kp[b, 1], Kp[b, 2], Kp[b, 3]
        d = Dp[b]
        for k in range(2 * ns):
            X = R[0, 0] * px[k] + R[0, 1] * py[k] + R[0, 2] * pz[k] + t[0]
            Y = R[1, 0] * px[k] + R[1, 1] * py[k] + R[1, 2] * pz[k] + t[1]
            Z = R[2, 0] * px[k] + R[2, 1] * py[k] + R[2, 2] * pz[k] + t[2]
            if Z < near:
                bad = True
                Z = near
            out[b, k, 0], out[b, k, 1] = _project(X, Y, Z, fx, fy, cx, cy, d, distorted)
        if bad:
            out[b] = np.nan
    return out


@numba.njit(cache=True, error_model="numpy")
def _cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


@numba.njit(cache=True, error_model="numpy", inline="always")
def _before_xy(pts, i, j):
    """Whether point ``i`` comes before point ``j`` sorted by x, then y, then
    index (the order of a stable sort on y, then a stable sort on x)."""
    xi, xj = pts[i, 0], pts[j, 0]
    if xi != xj:
        return xi < xj
    yi, yj = pts[i, 1], pts[j, 1]
    if yi != yj:
        return yi < yj
    return i < j


@numba.njit(cache=True, error_model="numpy")
def _sort_xy(pts, n, order, tmp):
    """``order[:n]``: the indices of ``pts[:n]`` sorted by x, then y, then
    index (bottom-up merge sort; ``tmp`` (n,) scratch). For coordinates
    without NaN this is the order of the two stable sorts it replaces."""
    for i in range(n):
        order[i] = i
    # Runs of 8 by insertion, then merges.
    run = 8
    for lo in range(0, n, run):
        hi = min(lo + run, n)
        for i in range(lo + 1, hi):
            k = order[i]
            j = i - 1
            while j >= lo and _before_xy(pts, k, order[j]):
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = k
    width = run
    src, dst = order, tmp
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if _before_xy(pts, src[j], src[i]):
                    dst[k] = src[j]
                    j += 1
                else:
                    dst[k] = src[i]
                    i += 1
                k += 1
            while i < mid:
                dst[k] = src[i]
                i += 1
                k += 1
            while j < hi:
                dst[k] = src[j]
                j += 1
                k += 1
        src, dst = dst, src
        width *= 2
    if src is not order:
        for i in range(n):
            order[i] = src[i]


@numba.njit(cache=True, error_model="numpy")
def _hull(pts, n, out, order, tmp):
    """Convex hull of ``pts[:n]`` (Andrew's monotone chain, collinear points
    dropped) into ``out``, counter-clockwise in (x, y); returns its size.
    ``order``, ``tmp``: (n,) int64 scratch."""
    _sort_xy(pts, n, order, tmp)
    k = 0
    for i in range(n):
        p = pts[order[i]]
        while k >= 2 and _cross(out[k - 2], out[k - 1], p) <= 0.0:
            k -= 1
        out[k, 0], out[k, 1] = p[0], p[1]
        k += 1
    lower = k + 1
    for i in range(n - 2, -1, -1):
        p = pts[order[i]]
        while k >= lower and _cross(out[k - 2], out[k - 1], p) <= 0.0:
            k -= 1
        out[k, 0], out[k, 1] = p[0], p[1]
        k += 1
    return k - 1


@numba.njit(cache=True, error_model="numpy")
def hull_tables(shape, u, v, N, grid):
    """What :func:`hull_polygons` needs of a shape besides its grid, computed
    once: the surface's factors on the rings and meridians
    (``cos u``, ``sin u`` to the power e1, ``cos v``, ``sin v`` to the
    power e2: (2, n_u), (2, n_v)), the normals as planes (3, n_u, n_v) and
    the grid's largest distance from the origin."""
    e1, e2 = shape[4], shape[5]
    n_u, n_v = u.size, v.size
    ring = np.empty((2, n_u))
    for i in range(n_u):
        ring[0, i] = _spow(math.cos(u[i]), e1)
        ring[1, i] = _spow(math.sin(u[i]), e1)
    mer = np.empty((2, n_v))
    for j in range(n_v):
        mer[0, j] = _spow(math.cos(v[j]), e2)
        mer[1, j] = _spow(math.sin(v[j]), e2)
    planes = np.empty((3, n_u, n_v))
    for i in range(n_u):
        for j in range(n_v):
            for k in range(3):
                planes[k, i, j] = N[i, j, k]
    reach = 0.0
    for k in range(grid.shape[0]):
        reach = max(reach, math.sqrt(grid[k, 0] ** 2 + grid[k, 1] ** 2 + grid[k, 2] ** 2))
    return ring, mer, planes, reach


@numba.njit(cache=True, error_model="numpy")
def hull_polygons(shape, u, v, s, N, grid, Rc, tc, Kp, Dp, distorted, near, ring, mer, planes,
                  reach):
    """:meth:`_HullOutline.polygons <hiatrack.render.synthesis._HullOutline.polygons>`
    instance by instance: the contour generator located on the rings and
    meridians of the surface grid, put back on the surface, projected, and
    its convex hull.

    Parameters
    ----------
    shape : (8,) float64
        ``a, a1, a2, a3, e1, e2, t1, t2``.
    u, v : (n_u,), (n_v,) float64
        Grid latitudes and longitudes.
    s, N : (n_u, n_v), (n_u, n_v, 3) float64
        ``n · p`` and the outward normals ``n`` at the grid points.
    grid : (G, 3) float64
        The surface grid points (the poles once).
    Rc, tc, Kp, Dp, distorted, near
        As :func:`revolution_polygons`.
    ring, mer, planes, reach
        :func:`hull_tables` of the shape.

    Returns
    -------
    polys : (B, V, 2) float64
        Hull vertices, each polygon padded by repeating its last vertex;
        NaN where the part reaches behind ``near``.
    """
    a, a1, a2, a3, e1, e2, t1, t2 = (shape[0], shape[1], shape[2], shape[3], shape[4],
                                     shape[5], shape[6], shape[7])
    B = Rc.shape[0]
    n_u, n_v = u.size, v.size
    du, dv = u[1] - u[0], 2 * np.pi / n_v
    cap = 2 * n_u * n_v + grid.shape[0]
    pts = np.empty((cap, 2))
    one = np.empty((cap + 1, 2))            # one instance's hull
    order = np.empty(cap, np.int64)
    tmp = np.empty(cap, np.int64)
    hulls = np.empty((B, 256, 2))
    sizes = np.zeros(B, np.int64)
    g = np.empty((n_u, n_v))
    pos = np.empty((n_u, n_v), np.bool_)
    Nx, Ny, Nz = planes[0], planes[1], planes[2]
    for b in range(B):
        R = Rc[b]
        t = tc[b]
        fx, fy, cx, cy = Kp[b, 0], Kp[b, 1], Kp[b, 2], Kp[b, 3]
        d = Dp[b]
        behind = False
        # No grid point can be nearer than near (1 mm spare for rounding).
        far = t[2] - reach - 1.0 >= near
        for k in range(0 if far else grid.shape[0]):
            Z = R[2, 0] * grid[k, 0] + R[2, 1] * grid[k, 1] + R[2, 2] * grid[k, 2] + t[2]
            if Z < near:
                behind = True
                break
        if behind:
            sizes[b] = -1
            continue
        Cx = -(R[0, 0] * t[0] + R[1, 0] * t[1] + R[2, 0] * t[2])
        Cy = -(R[0, 1] * t[0] + R[1, 1] * t[1] + R[2, 1] * t[2])
        Cz = -(R[0, 2] * t[0] + R[1, 2] * t[1] + R[2, 2] * t[2])
        for i in range(n_u):
            for j in range(n_v):
                gij = s[i, j] - (Nx[i, j] * Cx + Ny[i, j] * Cy + Nz[i, j] * Cz)
                g[i, j] = gij
                pos[i, j] = gij > 0
        m = 0
        for i in range(n_u):
            for j in range(n_v):
                jn = j + 1 if j + 1 < n_v else 0
                ring_change = pos[i, j] != pos[i, jn]
                mer_change = i < n_u - 1 and pos[i, j] != pos[i + 1, j]
                if not (ring_change or mer_change):
                    continue
                for along in range(2):
                    if along == 0:
                        if not ring_change:
                            continue
                        g0, g1 = g[i, j], g[i, jn]
                        vv = v[j] + g0 / (g0 - g1) * dv
                        cu, su = ring[0, i], ring[1, i]
                        cv, sv = _spow(math.cos(vv), e2), _spow(math.sin(vv), e2)
                    else:
                        if not mer_change:
                            continue
                        g0, g1 = g[i, j], g[i + 1, j]
                        uu = u[i] + g0 / (g0 - g1) * du
                        cu, su = _spow(math.cos(uu), e1), _spow(math.sin(uu), e1)
                        cv, sv = mer[0, j], mer[1, j]
                    pz = a * a3 * su
                    ex = a * a1 * cu * cv
                    ey = a * a2 * cu * sv
                    zr = pz / (a * a3)
                    px = (t1 * zr + 1.0) * ex
                    py = (t2 * zr + 1.0) * ey
                    X = R[0, 0] * px + R[0, 1] * py + R[0, 2] * pz + t[0]
                    Y = R[1, 0] * px + R[1, 1] * py + R[1, 2] * pz + t[1]
                    Z = R[2, 0] * px + R[2, 1] * py + R[2, 2] * pz + t[2]
                    pts[m, 0], pts[m, 1] = _project(X, Y, max(Z, near),
                                                    fx, fy, cx, cy, d, distorted)
                    m += 1
        if m < 3:                                 # no outline found: the grid's hull
            m = 0
            for k in range(grid.shape[0]):
                X = R[0, 0] * grid[k, 0] + R[0, 1] * grid[k, 1] + R[0, 2] * grid[k, 2] + t[0]
                Y = R[1, 0] * grid[k, 0] + R[1, 1] * grid[k, 1] + R[1, 2] * grid[k, 2] + t[1]
                Z = R[2, 0] * grid[k, 0] + R[2, 1] * grid[k, 1] + R[2, 2] * grid[k, 2] + t[2]
                pts[m, 0], pts[m, 1] = _project(X, Y, Z, fx, fy, cx, cy, d, distorted)
                m += 1
        n = _hull(pts, m, one, order, tmp)
        if n > hulls.shape[1]:
            grown = np.empty((B, max(n, 2 * hulls.shape[1]), 2))
            for q in range(b):
                for k in range(sizes[q]):
                    grown[q, k] = hulls[q, k]
            hulls = grown
        for k in range(n):
            hulls[b, k, 0], hulls[b, k, 1] = one[k, 0], one[k, 1]
        sizes[b] = n
    V = max(1, sizes.max())
    out = np.empty((B, V, 2))
    for b in range(B):
        n = sizes[b]
        if n < 1:
            out[b] = np.nan
            continue
        out[b, :n] = hulls[b, :n]
        out[b, n:] = hulls[b, n - 1]
    return out


@numba.njit(cache=True, error_model="numpy")
def camera_placements(R_cam, t_cam, R, c):
    """Part -> camera transforms of part instances in every camera, and
    their placements: :func:`~hiatrack.render.synthesis._compose_rows` and
    :func:`~hiatrack.render.synthesis._camera_in_part` (the same
    operations) over cameras ``R_cam`` (C, 3, 3), ``t_cam`` (C, 3) and
    part -> world transforms ``R`` (N, 3, 3), ``c`` (N, 3).

    Returns
    -------
    Rc, tc : (C N, 3, 3), (C N, 3) float64
        Camera-major (camera 0's N instances first).
    places : (C N, 12) float64
        ``Rc`` row-major and the camera centre in the part frame.
    """
    C, N = R_cam.shape[0], R.shape[0]
    Rc = np.empty((C * N, 3, 3))
    tc = np.empty((C * N, 3))
    places = np.empty((C * N, 12))
    for k in range(C):
        A = R_cam[k]
        for n in range(N):
            m = k * N + n
            B = R[n]
            for i in range(3):
                for j in range(3):
                    Rc[m, i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
                tc[m, i] = (A[i, 0] * c[n, 0] + A[i, 1] * c[n, 1] + A[i, 2] * c[n, 2]) + t_cam[k, i]
            for i in range(3):
                for j in range(3):
                    places[m, 3 * i + j] = Rc[m, i, j]
            for i in range(3):
                places[m, 9 + i] = -(Rc[m, 0, i] * tc[m, 0] + Rc[m, 1, i] * tc[m, 1]
                                     + Rc[m, 2, i] * tc[m, 2])
    return Rc, tc, places



@numba.njit(cache=True, error_model="numpy")
def whole_batch(R_cam, t_cam, Kc, Dc, distorted, near, Rm, cm, index, kind, row,
                rev_z, rev_rho, rev_drho, rev_cheb,
                h_shape, h_u, h_v, h_s, h_N, h_grid, h_ring, h_mer, h_planes, h_reach,
                still_poly, still_places, still_index, surfaces, group, want, W, H, xn, yn,
                groups):
    """``render_whole``'s compiled steps in one call: the moving parts'
    placements (:func:`camera_placements`) and outlines
    (:func:`revolution_polygons` or :func:`hull_polygons`, instance by
    instance, so the same polygons), the z-buffer (:func:`whole_contours`)
    and the pixels by group (:func:`split_groups`).

    Parameters
    ----------
    R_cam, t_cam : (C, 3, 3), (C, 3) float64
        The cameras.
    Kc, Dc : (C, 4), (C, 12) float64
        Their intrinsics and distortion.
    distorted : bool
        Whether any camera is distorted.
    near : float
    Rm, cm : (B, M, 3, 3), (B, M, 3) float64
        Part -> world transforms of the moving parts in every hypothesis.
    index, kind, row : (M,) int64
        Each moving part's part number, outline kind (0 revolution, 1
        hull) and row of its kind's tables.
    rev_z, rev_rho, rev_drho, rev_cheb : (S_r, J), (S_r, J), (S_r, J), (S_r, n)
        The revolution outlines' tables.
    h_shape, h_u, h_v, h_s, h_N, h_grid, h_ring, h_mer, h_planes, h_reach
        The hull outlines' (:func:`hull_polygons`; ``h_u``, ``h_v`` shared,
        the others stacked by row).
    still_poly, ..., groups
        As :func:`whole_contours` and :func:`split_groups`.

    Returns
    -------
    xy, offsets
        As :func:`split_groups`.
    """
    C = R_cam.shape[0]
    B, M = Rm.shape[0], Rm.shape[1]
    n = C * B
    Kp = np.empty((n, 4))
    Dp = np.empty((n, 12))
    for c in range(C):
        for b in range(B):
            Kp[c * B + b] = Kc[c]
            Dp[c * B + b] = Dc[c]
    polys = []
    places = []
    V = 1
    for j in range(M):
        Rc, tc, place = camera_placements(R_cam, t_cam, np.ascontiguousarray(Rm[:, j]),
                                          np.ascontiguousarray(cm[:, j]))
        r = row[j]
        if kind[j] == 0:
            poly = revolution_polygons(rev_z[r], rev_rho[r], rev_drho[r], rev_cheb[r], Rc, tc,
                                       Kp, Dp, distorted, near)
        else:
            poly = hull_polygons(h_shape[r], h_u, h_v, h_s[r], h_N[r], h_grid[r], Rc, tc, Kp,
                                 Dp, distorted, near, h_ring[r], h_mer[r], h_planes[r],
                                 h_reach[r])
        V = max(V, poly.shape[1])
        polys.append(poly)
        places.append(place)
    mpoly = np.empty((C, B, M, V, 2))
    mplace = np.empty((C, B, M, 12))
    for j in range(M):
        poly, place = polys[j], places[j]
        Vj = poly.shape[1]
        for c in range(C):
            for b in range(B):
                i = c * B + b
                for k in range(V):
                    kk = min(k, Vj - 1)
                    mpoly[c, b, j, k, 0] = poly[i, kk, 0]
                    mpoly[c, b, j, k, 1] = poly[i, kk, 1]
                for q in range(12):
                    mplace[c, b, j, q] = place[i, q]
    pts, counts = whole_contours(mpoly, mplace, index, still_poly, still_places, still_index,
                                 surfaces, group, want, W, H, xn, yn)
    return split_groups(pts, counts, groups)


@numba.njit(cache=True, error_model="numpy")
def front_rays(surface, places, h, xn, yn, out):
    """:meth:`_Surface.front <hiatrack.render.synthesis._Surface.front>` of
    many rays (:func:`_front` each): ray ``i`` of instance ``h[i]`` (placement
    row ``places[h[i]]``, :func:`_front`'s 12 numbers) through the undistorted
    normalized pixel ``(xn[i], yn[i])``; fills ``out`` (M,)."""
    for i in range(h.size):
        out[i] = _front(surface, places[h[i]], xn[i], yn[i])


@numba.njit(cache=True, error_model="numpy")
def before_rays(surface, revolution, rx2, rmax2, places, frames, h, xn, yn, D, out):
    """:meth:`_Surface.before <hiatrack.render.synthesis._Surface.before>`'s
    test of rays whose depth range leaves it open (``_before_frame``, or
    ``_before_revolution`` for parts of revolution; the same operations):
    does ray ``i`` of instance ``h[i]`` meet the part before depth ``D[i]``?
    ``places`` as :func:`front_rays`; ``frames`` (B, 6) each instance's z
    axis and centre in the camera frame; fills ``out`` (M,) bool."""
    L, t1 = surface[S_L], surface[S_T1]
    b, c = surface[S_B], surface[S_C]
    hx, hy, hz = surface[S_HX], surface[S_HY], surface[S_HZ]
    codes = _codes(surface)
    for i in range(h.size):
        k = h[i]
        x, y, d = xn[i], yn[i], D[i]
        if not revolution:
            ox, oy, oz, dx, dy, dz = _ray(places[k], x, y)
            px, py, pz = ox + d * dx, oy + d * dy, oz + d * dz
            if abs(pz) > hz:
                out[i] = pz * dz > 0.0
            elif abs(px) > hx:
                out[i] = px * dx > 0.0
            elif abs(py) > hy:
                out[i] = py * dy > 0.0
            else:
                F, dF = _eval(surface, px, py, pz, dx, dy, dz, codes)
                out[i] = (F < 1.0) or (dF > 0.0)
            continue
        ax, ay, az = frames[k, 0], frames[k, 1], frames[k, 2]
        cx, cy, cz = frames[k, 3], frames[k, 4], frames[k, 5]
        wx, wy, wz = d * x - cx, d * y - cy, d - cz
        zeta = ax * wx + ay * wy + az * wz
        dzeta = ax * x + ay * y + az
        rho2 = wx * wx + wy * wy + wz * wz - zeta * zeta
        drho2 = 2.0 * (wx * x + wy * y + wz - zeta * dzeta)
        if abs(zeta) > L:
            out[i] = zeta * dzeta > 0.0
            continue
        if rho2 > rmax2:
            out[i] = drho2 > 0.0
            continue
        Z = zeta / L
        dZ = dzeta / L
        if t1 != 0.0:
            f = 1.0 + t1 * Z
            G = rho2 / (rx2 * f * f)
            dG = drho2 / (rx2 * f * f) - 2.0 * G * t1 * dZ / f
        else:
            G, dG = rho2 / rx2, drho2 / rx2
        if b == 2.0:
            F, dF = G * G, 2.0 * G * dG
        elif b == 1.0:
            F, dF = G, dG
        else:
            G = max(G, 1e-300)
            F, dF = _pow(G, b, codes[2]), b * _pow(G, b - 1.0, codes[3]) * dG
        aZ = abs(Z)
        F = F + _pow(aZ, c, codes[4])
        dF = dF + c * _pow(aZ, c - 1.0, codes[5]) * _sign(Z) * dZ
        out[i] = (F < 1.0) or (dF > 0.0)
