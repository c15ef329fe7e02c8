"""Detections on a dissimilarity curve: threshold and non-maximum suppression.

A frame ``t`` is a candidate when ``D(t) <= threshold``; its match covers the
stream rows ``start(t) … t``. Candidates are taken best first (smallest
``D``, then earliest ``t``); one is kept when its interval overlaps no
interval kept before. So each occurrence of the movement gives one
detection, at the end frame where it matches best, however many frames
around it are below the threshold.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.errors import HiatrackError


@dataclasses.dataclass(frozen=True)
class Detection:
    """One detected occurrence.

    Attributes
    ----------
    label : str
    start, end : int
        First and last stream row of the match (inclusive).
    dissimilarity : float
        ``D(end)``.
    """

    label: str
    start: int
    end: int
    dissimilarity: float


def detect(dissimilarity, start, threshold: float, *, label: str = "") -> list[Detection]:
    """Occurrences of a template from its dissimilarity curve.

    Parameters
    ----------
    dissimilarity : (T,) float64
        ``D(t)``, NaN where undefined.
    start : (T,) int64
        Row where the best path ending at ``t`` begins.
    threshold : float
        Largest ``D`` that counts as a detection.
    label : str

    Returns
    -------
    detections : list of Detection
        Non-overlapping, ordered by start.
    """
    D = np.asarray(dissimilarity, dtype=np.float64)
    s = np.asarray(start, dtype=np.int64)
    if D.shape != s.shape or D.ndim != 1:
        raise HiatrackError("dissimilarity and start must be (T,) arrays of one length")
    if not np.isfinite(threshold):
        raise HiatrackError(f"threshold must be a finite number, got {threshold!r}")
    ok = np.isfinite(D) & (D <= threshold) & (s >= 0)
    cand = np.flatnonzero(ok)
    order = cand[np.lexsort((cand, D[cand]))]
    taken = np.zeros(len(D), bool)       # rows covered by kept detections
    kept = []
    for t in order:
        a = int(s[t])
        if taken[a:t + 1].any():
            continue
        taken[a:t + 1] = True
        kept.append(Detection(label, a, int(t), float(D[t])))
    return sorted(kept, key=lambda d: (d.start, d.end))
