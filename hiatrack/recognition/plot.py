"""The figure of a recognition run (Figure 3.20), drawn with OpenCV.

Top row, (a): each template's features over its frames (normalized, 0 to 1).
Bottom, (b): each template's dissimilarity ``D(t)`` over the stream's frames,
the threshold dashed, every detection shaded from its start to its end with
a dot at its ``D``. Arrays in, a BGR image out; no files.
"""

from __future__ import annotations

import math

import numpy as np

#: BGR colours, cycled (a colour-blind-safe palette: blue, orange, green, red, …).
COLORS = ((178, 114, 0), (0, 159, 230), (115, 158, 0), (0, 94, 213), (167, 121, 204),
          (66, 228, 240), (233, 180, 86), (0, 0, 0))
_FONT = 0  # cv2.FONT_HERSHEY_SIMPLEX
_BG, _INK, _GRID = (255, 255, 255), (40, 40, 40), (225, 225, 225)


def nice_ticks(lo: float, hi: float, n: int = 5) -> np.ndarray:
    """Round tick positions covering [lo, hi] (steps of 1, 2 or 5 times a
    power of ten)."""
    if not hi > lo:
        hi = lo + 1.0
    raw = (hi - lo) / max(n, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(s * mag for s in (1, 2, 5, 10) if s * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    return np.arange(first, hi + step * 1e-6, step)


class _Axes:
    def __init__(self, img, rect, xlim, ylim):
        self.img, (self.x0, self.y0, self.x1, self.y1) = img, rect
        self.xlim, self.ylim = xlim, ylim

    def px(self, x, y):
        (a, b), (c, d) = self.xlim, self.ylim
        u = self.x0 + (np.asarray(x, float) - a) / (b - a) * (self.x1 - self.x0)
        v = self.y1 - (np.asarray(y, float) - c) / (d - c) * (self.y1 - self.y0)
        return u, v

    def frame(self, title, xlabel, ylabel, *, xint=False):
        import cv2

        img = self.img
        for t in nice_ticks(*self.ylim):
            _, v = self.px(self.xlim[0], t)
            cv2.line(img, (self.x0, int(round(v))), (self.x1, int(round(v))), _GRID, 1)
            text = f"{t:g}"
            (w, h), _ = cv2.getTextSize(text, _FONT, 0.4, 1)
            cv2.putText(img, text, (self.x0 - w - 6, int(round(v)) + h // 2), _FONT, 0.4, _INK,
                        1, cv2.LINE_AA)
        for t in nice_ticks(*self.xlim, n=8):
            if xint and t != round(t):
                continue
            u, _ = self.px(t, self.ylim[0])
            cv2.line(img, (int(round(u)), self.y1), (int(round(u)), self.y1 + 4), _INK, 1)
            text = f"{t:g}"
            (w, h), _ = cv2.getTextSize(text, _FONT, 0.4, 1)
            cv2.putText(img, text, (int(round(u)) - w // 2, self.y1 + h + 8), _FONT, 0.4, _INK,
                        1, cv2.LINE_AA)
        cv2.rectangle(img, (self.x0, self.y0), (self.x1, self.y1), _INK, 1)
        cv2.putText(img, title, (self.x0, self.y0 - 8), _FONT, 0.5, _INK, 1, cv2.LINE_AA)
        (w, _), _ = cv2.getTextSize(xlabel, _FONT, 0.45, 1)
        cv2.putText(img, xlabel, ((self.x0 + self.x1 - w) // 2, self.y1 + 36), _FONT, 0.45,
                    _INK, 1, cv2.LINE_AA)
        cv2.putText(img, ylabel, (self.x0 + 4, self.y0 + 14), _FONT, 0.4, _INK, 1, cv2.LINE_AA)

    def curve(self, x, y, color, thickness=2):
        import cv2

        x, y = np.asarray(x, float), np.asarray(y, float)
        ok = np.isfinite(y)
        # split at undefined values (NaN): each finite run is one polyline
        edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2]):
            u, v = self.px(x[a:b], np.clip(y[a:b], *self.ylim))
            pts = np.round(np.stack([u, v], 1) * 16).astype(np.int32)
            if b - a == 1:
                cv2.circle(self.img, tuple(pts[0]), 2 * 16, color, -1, cv2.LINE_AA, 4)
            else:
                cv2.polylines(self.img, [pts], False, color, thickness, cv2.LINE_AA, 4)

    def hline_dashed(self, y, color, dash=8):
        import cv2

        _, v = self.px(self.xlim[0], y)
        v = int(round(float(v)))
        for u in range(self.x0, self.x1, 2 * dash):
            cv2.line(self.img, (u, v), (min(u + dash, self.x1), v), color, 1, cv2.LINE_AA)

    def band(self, xa, xb, color, alpha=0.18):
        ua, _ = self.px(xa - 0.5, 0)
        ub, _ = self.px(xb + 0.5, 0)
        a = int(np.clip(round(float(ua)), self.x0 + 1, self.x1 - 1))
        b = int(np.clip(round(float(ub)), self.x0 + 1, self.x1 - 1))
        if b <= a:
            return
        roi = self.img[self.y0 + 1:self.y1, a:b].astype(np.float64)
        roi = (1 - alpha) * roi + alpha * np.array(color, float)
        self.img[self.y0 + 1:self.y1, a:b] = np.round(roi).astype(np.uint8)


def match_figure(templates, frames, curves, detections=(), threshold=None, *,
                 width: int = 1100) -> np.ndarray:
    """Draw Figure 3.20 for one or more templates.

    Parameters
    ----------
    templates : sequence of (label, features, names)
        ``features`` (M, k) normalized, ``names`` the k feature names.
    frames : (T,) int
        Frame numbers of the stream.
    curves : sequence of (label, dissimilarity)
        ``dissimilarity`` (T,) float, NaN where undefined; same order and
        labels as ``templates``.
    detections : sequence of Detection
        Start and end in frame numbers.
    threshold : float or sequence of float, optional
        One value, or one per template.
    width : int
        Image width in pixels.

    Returns
    -------
    image : (H, W, 3) uint8, BGR
    """
    import cv2

    frames = np.asarray(frames, dtype=np.float64)
    n = max(1, len(templates))
    top_h, bottom_h, margin = 230, 320, 70
    H = 40 + top_h + 70 + bottom_h + 60
    img = np.full((H, width, 3), _BG, np.uint8)
    color_of = {label: COLORS[i % len(COLORS)] for i, (label, _, _) in enumerate(templates)}
    # (a) the templates
    cell = (width - margin - 20) // n
    for i, (label, features, names) in enumerate(templates):
        features = np.asarray(features, dtype=np.float64)
        M = features.shape[0]
        lo = min(0.0, float(np.nanmin(features)))
        hi = max(1.0, float(np.nanmax(features)))
        x0 = margin + i * cell
        ax = _Axes(img, (x0, 40, x0 + cell - margin // 2 - 10, 40 + top_h), (0, max(M - 1, 1)),
                   (lo, hi))
        ax.frame(f"(a) template {label} ({M} frames)", "template frame", "normalized",
                 xint=True)
        for c in range(features.shape[1]):
            color = COLORS[(c + 1) % len(COLORS)] if n == 1 else tuple(
                int(v * (0.45 + 0.55 * (c + 1) / features.shape[1])) for v in color_of[label])
            ax.curve(np.arange(M), features[:, c], color, 2)
            cv2.putText(img, names[c], (ax.x1 - 150, ax.y0 + 16 + 14 * c), _FONT, 0.38, color,
                        1, cv2.LINE_AA)
    # (b) the dissimilarity curves
    y0 = 40 + top_h + 70
    values = np.concatenate([np.asarray(D, float) for _, D in curves]) if curves else np.zeros(1)
    finite = values[np.isfinite(values)]
    thresholds = ([] if threshold is None else
                  list(np.broadcast_to(np.asarray(threshold, float), (len(curves),))))
    top = max([float(finite.max()) if finite.size else 1.0] + thresholds) * 1.05
    xlim = (float(frames[0]), float(frames[-1]) if frames[-1] > frames[0] else frames[0] + 1)
    ax = _Axes(img, (margin, y0, width - 20, y0 + bottom_h), xlim, (0.0, top or 1.0))
    ax.frame("(b) DTW dissimilarity D(t) (eq. 3.22)", "frame", "D", xint=True)
    for d in detections:
        ax.band(d.start, d.end, color_of.get(d.label, COLORS[0]))
    for i, (label, D) in enumerate(curves):
        color = color_of.get(label, COLORS[i % len(COLORS)])
        if thresholds:
            ax.hline_dashed(thresholds[i], color)
        ax.curve(frames, D, color, 2)
        cv2.putText(img, label, (ax.x1 - 200, ax.y0 + 18 + 16 * i), _FONT, 0.45, color, 1,
                    cv2.LINE_AA)
    for d in detections:
        u, v = ax.px(d.end, min(d.dissimilarity, top))
        cv2.circle(img, (int(round(float(u))), int(round(float(v)))), 5,
                   color_of.get(d.label, COLORS[0]), -1, cv2.LINE_AA)
    return img
