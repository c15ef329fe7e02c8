"""Prediction of the next pose (§3.5).

"The first implementation of the prediction component ... consisted of a
constant acceleration model for the pose parameters. In other words, a
second degree polynomial was fitted at times t, ..., t - T + 1, and its
extrapolated value at time t + 1 was used for prediction. It was found that
this prediction scheme did not necessarily perform better than the trivial
strategy of taking the current state estimate for prediction." Both are
here; ``"constant"`` is the default.
"""

from __future__ import annotations

import numpy as np

from hiatrack.errors import HiatrackError


def predict(history, *, mode: str = "constant", window: int = 4) -> np.ndarray:
    """The predicted pose at ``t + 1`` from the estimates up to ``t``.

    Parameters
    ----------
    history : (T, 22) float
        Past estimates of one person, oldest first (T >= 1).
    mode : {"constant", "acceleration"}, keyword-only
    window : int, keyword-only
        States fitted by the constant-acceleration model (fewer at the start:
        with 1 state it is constant, with 2 constant velocity).

    Returns
    -------
    (22,) float64
    """
    h = np.asarray(history, np.float64)
    if h.ndim != 2 or len(h) == 0:
        raise HiatrackError("prediction needs at least one past state")
    if mode == "constant" or len(h) == 1:
        return h[-1].copy()
    if mode != "acceleration":
        raise HiatrackError(f"unknown prediction mode {mode!r}")
    recent = h[-window:]
    n = len(recent)
    t = np.arange(n, dtype=np.float64)
    degree = min(2, n - 1)
    coeffs = np.polyfit(t, recent, degree)  # (degree + 1, 22)
    powers = float(n) ** np.arange(degree, -1, -1)
    return powers @ coeffs
