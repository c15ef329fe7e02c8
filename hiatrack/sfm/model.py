"""The measurement model of the head EKF: eq. 5.1–5.3 of the dissertation
(Azarbayejani & Pentland 1995), its analytic Jacobian, and the Euler
increments of the interframe rotation.

Coordinates (see ``docs/head_ekf.md``)
-------------------------------------
* Image: ``(u, v)`` are pixels relative to the principal point, x right and
  y down (``v`` rescaled by ``fx / fy`` when those differ, so one focal
  length serves both).
* A&P camera frame: axes of the OpenCV camera, origin on the optical axis
  at the *reference plane* ``Z_C = 0``, which lies ``1 / β`` in front of the
  centre of projection. With ``β = 1 / f`` (``f`` the focal length in
  pixels) and lengths in millimetres, that plane is ``f`` mm from the
  camera and a point on it at ``X_C`` mm images at ``u = X_C`` pixels, so
  eq. 5.1 holds in mm as written: ``u = X_C / (1 + Z_C β)``. The depth of a
  point from the camera centre is ``Z_C + 1 / β``.
* Structure, eq. 5.2: feature ``i`` lies on the ray of its image position
  ``(u_i, v_i)`` in its anchor frame (the first frame that sees it) at
  ``P_i = (u_i (1 + α_i β), v_i (1 + α_i β), α_i)``.
* Motion, eq. 5.3: the object frame is the A&P camera frame of the filter's
  first frame. A point ``X`` of it is seen at ``R (X - c) + c + t`` with
  ``R = E(ω) R_q``: ``R_q`` the global rotation (a unit quaternion outside
  the state), ``E(ω)`` the interframe Euler increments in the state, and
  ``t = (t_X, t_Y, (t_Z β) / β)``. ``c`` is a fixed rotation centre (the
  head centre guessed at the start). A&P rotate about the object frame's
  origin, i.e. ``c = 0``; rotating about ``c`` is the same motion with the
  translation re-expressed, ``t_AP = t + c - R c``, but under identity
  dynamics it keeps ``t`` constant while the head only turns, instead of
  sweeping it by the head's distance from the reference plane times the
  turn, which the random-walk model would have to chase.
* **Extension, ray offsets** (``EkfConfig.ray_offsets``): eq. 5.2 takes
  ``(u_i, v_i)`` as exact, so the first image position's noise stays in
  the structure for good. With ray offsets the state also carries
  ``(δu_i, δv_i)`` per feature (pixels, prior ``N(0, σ_px²)``: what the
  anchor frame's measurement says) and the ray is that of
  ``(u_i + δu_i, v_i + δv_i)``; later frames refine it. Without them the
  model is eq. 5.2 exactly.
* A feature first seen in a later frame ``a`` (with the filter's pose
  estimate ``(R_a, t_a)`` then) is ``X_i = R_a^T (P_i - c - t_a) + c`` in
  the object frame (the anchor pose is taken as exact).

State (eq. 5.4): ``x = (t_X, t_Y, t_Z β, ω_X, ω_Y, ω_Z, β, α_1 .. α_N)``,
then the six velocities of the constant-velocity model (``ekf.py``), then
the ray offsets ``(δu_1, δv_1, .., δu_N, δv_N)`` when they are on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Indices into the state vector (eq. 5.4).
T_X, T_Y, T_ZB, W_X, W_Y, W_Z, BETA = range(7)
N_MOTION = 7


def euler_to_matrix(omega: np.ndarray) -> np.ndarray:
    """Interframe rotation from Euler increments.

    Parameters
    ----------
    omega : (3,) float, radians
        ``(ω_X, ω_Y, ω_Z)``, rotations about the camera's x, y and z axes.

    Returns
    -------
    E : (3, 3) float64
        ``Rz(ω_Z) @ Ry(ω_Y) @ Rx(ω_X)`` (x first, all about fixed axes); to
        first order ``I + [ω]x``, as in A&P.
    """
    return _euler_factors(np.asarray(omega, dtype=np.float64))[0]


def euler_derivatives(omega: np.ndarray) -> np.ndarray:
    """``∂E / ∂ω_k`` of :func:`euler_to_matrix`, shape (3, 3, 3) (k first)."""
    return _euler_factors(np.asarray(omega, dtype=np.float64))[1]


def _euler_factors(omega):
    cx, sx = np.cos(omega[0]), np.sin(omega[0])
    cy, sy = np.cos(omega[1]), np.sin(omega[1])
    cz, sz = np.cos(omega[2]), np.sin(omega[2])
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    dRx = np.array([[0, 0, 0], [0, -sx, -cx], [0, cx, -sx]])
    dRy = np.array([[-sy, 0, cy], [0, 0, 0], [-cy, 0, -sy]])
    dRz = np.array([[-sz, -cz, 0], [cz, -sz, 0], [0, 0, 0]])
    E = Rz @ Ry @ Rx
    dE = np.stack([Rz @ Ry @ dRx, Rz @ dRy @ Rx, dRz @ Ry @ Rx])
    return E, dE


@dataclass(frozen=True, eq=False)
class MeasurementModel:
    """The constants of the measurement equation.

    Attributes
    ----------
    uv0 : (N, 2) float64, pixels relative to the principal point
        Each feature's image position in its anchor frame (the RHS ``(u, v)``
        of eq. 5.2).
    centre : (3,) float64, mm, A&P camera frame of the first frame
        Rotation centre ``c``.
    anchor_R : (N, 3, 3) float64
        Object-to-camera rotation at each feature's anchor frame (identity
        for features seen in the first frame).
    anchor_t : (N, 3) float64, mm
        ``(t_X, t_Y, t_Z)`` at the anchor frame (zero in the first frame).
    offset_start : int
        State index of ``δu_1`` when the state carries ray offsets, else -1.
    """

    uv0: np.ndarray
    centre: np.ndarray
    anchor_R: np.ndarray
    anchor_t: np.ndarray
    offset_start: int = -1

    @classmethod
    def first_frame(cls, uv0: np.ndarray, centre) -> MeasurementModel:
        """All features anchored in the first frame."""
        uv0 = np.asarray(uv0, dtype=np.float64)
        n = len(uv0)
        return cls(uv0, np.asarray(centre, np.float64), np.broadcast_to(np.eye(3), (n, 3, 3)),
                   np.zeros((n, 3)))

    @property
    def n_features(self) -> int:
        return len(self.uv0)


def _points_object(x: np.ndarray, model: MeasurementModel, idx: np.ndarray):
    """Object-frame points (eq. 5.2 through the anchors) and their
    derivatives with respect to α_i and β, shapes (M, 3) each, and with
    respect to the ray offsets ``(δu_i, δv_i)``, shape (M, 3, 2)."""
    beta = x[BETA]
    alpha = x[N_MOTION + idx]
    uv0 = model.uv0[idx]
    if model.offset_start >= 0:
        o = model.offset_start + 2 * idx
        uv0 = uv0 + np.column_stack([x[o], x[o + 1]])
    scale = 1.0 + alpha * beta
    P = np.column_stack([uv0[:, 0] * scale, uv0[:, 1] * scale, alpha])
    dP_dalpha = np.column_stack([uv0[:, 0] * beta, uv0[:, 1] * beta, np.ones(len(idx))])
    dP_dbeta = np.column_stack([uv0[:, 0] * alpha, uv0[:, 1] * alpha, np.zeros(len(idx))])
    # anchor: t_Z is stored in mm (the anchor's t_Z β divided by its β)
    RaT = np.swapaxes(model.anchor_R[idx], 1, 2)
    X = np.einsum("nij,nj->ni", RaT, P - model.centre - model.anchor_t[idx]) + model.centre
    dX_dalpha = np.einsum("nij,nj->ni", RaT, dP_dalpha)
    dX_dbeta = np.einsum("nij,nj->ni", RaT, dP_dbeta)
    # ∂P/∂δu = (1 + αβ, 0, 0), ∂P/∂δv = (0, 1 + αβ, 0), through the anchor
    dX_doff = RaT[:, :, :2] * scale[:, None, None]
    return X, dX_dalpha, dX_dbeta, dX_doff


def measure(x: np.ndarray, q_R: np.ndarray, model: MeasurementModel,
            features: np.ndarray | None = None) -> np.ndarray:
    """Predicted image positions, eq. 5.1–5.3.

    Parameters
    ----------
    x : (7 + N,) float64
        State, eq. 5.4.
    q_R : (3, 3) float64
        Global rotation ``R_q`` (object to camera) before the increments.
    model : MeasurementModel
    features : (M,) int, optional
        Which features (default: all).

    Returns
    -------
    uv : (M, 2) float64, pixels relative to the principal point
        ``NaN`` where a point lies at or behind the centre of projection.
    """
    return measure_and_jacobian(x, q_R, model, features, jacobian=False)[0]


def measure_and_jacobian(x: np.ndarray, q_R: np.ndarray, model: MeasurementModel,
                         features: np.ndarray | None = None, *, jacobian: bool = True):
    """Predicted image positions and the analytic Jacobian ``H = ∂h/∂x``.

    Parameters
    ----------
    x, q_R, model, features
        As in :func:`measure`.

    Returns
    -------
    uv : (M, 2) float64
        As :func:`measure` (``NaN`` behind the camera).
    H : (2M, len(x)) float64 or None
        Rows ``2m`` and ``2m + 1`` are ``∂u_m/∂x`` and ``∂v_m/∂x``.
    denominator : (M,) float64
        ``1 + Z_C β`` (the depth over the focal length; <= 0 behind the
        camera).
    """
    x = np.asarray(x, dtype=np.float64)
    idx = np.arange(model.n_features) if features is None else np.asarray(features, np.intp)
    m = len(idx)
    beta, tau = x[BETA], x[T_ZB]
    E, dE = _euler_factors(x[W_X:W_Z + 1])
    R = E @ q_R
    X, dX_dalpha, dX_dbeta, dX_doff = _points_object(x, model, idx)
    W = (X - model.centre) @ q_R.T                     # R_q (X - c)
    Y = W @ E.T + model.centre                         # E R_q (X - c) + c
    D = 1.0 + Y[:, 2] * beta + tau
    safe = np.where(D > 1e-9, D, np.nan)
    XC = Y[:, 0] + x[T_X]
    YC = Y[:, 1] + x[T_Y]
    u = XC / safe
    v = YC / safe
    uv = np.column_stack([u, v])
    if not jacobian:
        return uv, None, D
    n_state = len(x)
    H = np.zeros((2 * m, n_state))
    inv = 1.0 / safe
    rows_u, rows_v = np.arange(0, 2 * m, 2), np.arange(1, 2 * m, 2)
    # translation and t_Z β
    H[rows_u, T_X] = inv
    H[rows_v, T_Y] = inv
    H[rows_u, T_ZB] = -u * inv
    H[rows_v, T_ZB] = -v * inv

    def chain(dY, extra_dD=0.0):
        """(du, dv) for a change dY (M, 3) of the rotated point (plus a
        direct change of D)."""
        dD = beta * dY[:, 2] + extra_dD
        return (dY[:, 0] - u * dD) * inv, (dY[:, 1] - v * dD) * inv

    for k in range(3):
        dY = W @ dE[k].T
        du, dv = chain(dY)
        H[rows_u, W_X + k] = du
        H[rows_v, W_X + k] = dv
    du, dv = chain(dX_dbeta @ R.T, extra_dD=Y[:, 2])
    H[rows_u, BETA] = du
    H[rows_v, BETA] = dv
    du, dv = chain(dX_dalpha @ R.T)
    H[rows_u, N_MOTION + idx] = du
    H[rows_v, N_MOTION + idx] = dv
    if model.offset_start >= 0:
        for k in range(2):
            du, dv = chain(dX_doff[:, :, k] @ R.T)
            H[rows_u, model.offset_start + 2 * idx + k] = du
            H[rows_v, model.offset_start + 2 * idx + k] = dv
    return uv, H, D


def numeric_jacobian(x: np.ndarray, q_R: np.ndarray, model: MeasurementModel,
                     features=None, step: float = 1e-6) -> np.ndarray:
    """Central finite differences of :func:`measure` (for tests), relative
    steps ``step * max(1, |x_j|)`` (absolute ``step`` for β and the angles)."""
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for j in range(len(x)):
        h = step if j in (W_X, W_Y, W_Z) else step * max(1.0, abs(x[j]))
        if j == BETA:
            h = step * max(abs(x[j]), 1e-6)
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        cols.append(((measure(xp, q_R, model, features) - measure(xm, q_R, model, features))
                     / (2 * h)).ravel())
    return np.column_stack(cols)


def object_points(x: np.ndarray, model: MeasurementModel) -> np.ndarray:
    """(N, 3) structure in the object frame (A&P coordinates of the first
    frame, mm) from the state's α and β."""
    return _points_object(np.asarray(x, np.float64), model, np.arange(model.n_features))[0]
