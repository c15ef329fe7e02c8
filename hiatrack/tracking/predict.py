"""Prediction of the next pose (§3.5).

"The first implementation of the prediction component ... consisted of a
constant acceleration model for the pose parameters. In other words, a
second degree polynomial was fitted at times t, ..., t - T + 1, and its
extrapolated value at time t + 1 was used for prediction. It was found that
this prediction scheme did not necessarily perform better than the trivial
strategy of taking the current state estimate for prediction." Both are
here, with ``"velocity"`` (a first-degree polynomial) between them;
``"constant"`` is the default.

The polynomials are fitted to the root position and the hinge angles
directly, but not to the Z-Y-Z Euler angles of the torso, shoulders and
hips: near zero elevation (a limb hanging down) those jump by up to 180
degrees while the limb turns by a few. Each such rotation is fitted in the
local chart of the latest state instead, as rotation vectors
``log(R_t^T R_i)``, and the extrapolated rotation vector mapped back.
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
    mode : {"constant", "velocity", "acceleration"}, keyword-only
    window : int, keyword-only
        States fitted by the velocity and acceleration models (fewer at the
        start: with 1 state it is constant, with 2 constant velocity).

    Returns
    -------
    (22,) float64
    """
    h = np.asarray(history, np.float64)
    if h.ndim != 2 or len(h) == 0:
        raise HiatrackError("prediction needs at least one past state")
    if mode == "constant" or len(h) == 1:
        return h[-1].copy()
    if mode not in _DEGREES:
        raise HiatrackError(f"unknown prediction mode {mode!r}")
    from hiatrack.body.euler import euler_zyz_to_matrix, matrix_to_euler_zyz
    from hiatrack.geometry import matrix_to_rodrigues, rodrigues_to_matrix
    from hiatrack.tracking.evaluate import EULER_TRIPLES

    recent = h[-window:]
    n = len(recent)
    t = np.arange(n, dtype=np.float64)
    degree = min(_DEGREES[mode], n - 1)
    powers = float(n) ** np.arange(degree, -1, -1)
    out = powers @ np.polyfit(t, recent, degree)  # (degree + 1, 22) coefficients
    for e, a, tw in EULER_TRIPLES:
        R = euler_zyz_to_matrix(*np.radians(recent[:, [a, e, tw]].T))  # (n, 3, 3)
        local = matrix_to_rodrigues(R[-1].T @ R)  # (n, 3), zero at the latest
        step = powers @ np.polyfit(t, local, degree)
        phi, theta, psi = matrix_to_euler_zyz(R[-1] @ rodrigues_to_matrix(step))
        out[a], out[e], out[tw] = np.degrees(phi), np.degrees(theta), np.degrees(psi)
    return out


_DEGREES = {"velocity": 1, "acceleration": 2}
