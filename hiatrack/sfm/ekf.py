"""Recursive motion and structure: the extended Kalman filter of §5.2
(Azarbayejani & Pentland 1995, eq. 5.1–5.4).

The pure procedural form — :func:`predict`, :func:`update` (Joseph-form
covariance, missing measurements by leaving their rows out), :func:`fold`
(Euler increments into the global quaternion, reset to zero),
:func:`anchor` (features first seen after the start), :func:`push_lag` and
:func:`pop_lag` (fixed-lag smoothing by state augmentation) — and a thin
stateful :class:`HeadEkf` that calls them; :func:`run_filter` runs a whole sequence
and returns an :class:`EkfResult` with a status per frame: divergence is a
result, not an exception.

References
----------
A. Azarbayejani and A. Pentland, "Recursive estimation of motion,
structure, and focal length", IEEE PAMI 17(6), 1995.
B. D. O. Anderson and J. B. Moore, *Optimal Filtering* (1979), §7.3:
fixed-lag smoothing by state augmentation.
D. M. Gavrila, dissertation (1996), §5.2 and §5.4.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.geometry import matrix_to_quaternion, quaternion_to_matrix
from hiatrack.sfm.model import (
    BETA,
    N_MOTION,
    T_X,
    T_Y,
    T_ZB,
    W_X,
    W_Z,
    MeasurementModel,
    euler_to_matrix,
    measure_and_jacobian,
    object_points,
)

#: Per-frame status codes of :class:`EkfResult` (``/status`` in ekf.h5).
STATUS_OK, STATUS_PREDICTED, STATUS_DIVERGED, STATUS_START = 0, 1, 2, 3
#: Pose states copied into each lag slot (:func:`push_lag`): ``(t_X, t_Y,
#: t_Z β, ω_X, ω_Y, ω_Z)``, the first six of eq. 5.4.
N_LAG = 6
#: Motion models of :class:`EkfConfig`.
MOTION_MODELS = ("identity", "velocity")
STATUS_NAMES = {STATUS_OK: "updated", STATUS_PREDICTED: "predicted only (too few features)",
                STATUS_DIVERGED: "diverged", STATUS_START: "start"}


@dataclass(frozen=True)
class EkfConfig:
    """Initial conditions and tuning of the head EKF.

    Depths are distances from the camera centre along the optical axis, mm
    (the dissertation's "Z"); ``α = depth - 1/β``.

    Attributes
    ----------
    focal_px : float
        Focal length ``f`` (pixels); ``β = 1 / f``.
    fixed_feature : int
        Index of the feature whose α has zero variance (fixes the scale).
    fixed_depth_mm : float
        Its depth in the first frame.
    init_depth_mm : float or None
        Initial depth of the other features (default ``fixed_depth_mm``).
    feature_depths_mm : tuple of (int, float)
        Per-feature initial depths overriding ``init_depth_mm`` (index, mm).
    feature_depth_stds_mm : tuple of (int, float)
        Per-feature initial std of α overriding ``alpha_std_mm`` (index,
        mm; e.g. for depths taken from a head model, ``--init-model``).
    centre_depth_mm : float or None
        Depth of the rotation centre ``c`` (default ``init_depth_mm``); its
        x, y are those of the first-frame features' centroid at that depth.
    estimate_focal : bool
        Estimate β (initial relative std ``focal_std_rel``) or keep it fixed.
    focal_std_rel : float
    sigma_px : float
        Measurement noise, pixels (std of u and v).
    sigma_translation_mm : float
        Process noise of ``t_X, t_Y, t_Z`` per frame, mm (``t_Z β`` gets
        ``β`` times it).
    sigma_rotation_deg : float
        Process noise of the Euler increments per frame, degrees; they are
        reset to zero after every update, so this bounds the turn per frame.
    sigma_alpha_mm : float
        Process noise of the unfixed α per frame (0: rigid structure).
    motion_model : {"identity", "velocity"}
        ``"identity"``: the dissertation's identity-plus-noise dynamics
        (§5.2). ``"velocity"``: constant velocity (A&P's smooth-motion
        variant): six more states, the translational velocity of
        ``(t_X, t_Y, t_Z β)`` per frame and the angular velocity
        ``(Ω_X, Ω_Y, Ω_Z)`` per frame, appended after the α; the prediction
        is ``t⁻ = t + V``, ``ω⁻ = ω + Ω`` (``ω`` is zero after the fold, so
        the predicted interframe rotation is ``Ω``).
    sigma_velocity_mm : float
        Process noise of the translational velocity per frame, mm/frame
        (``"velocity"`` only).
    sigma_angular_velocity_deg : float
        Process noise of the angular velocity per frame, degrees/frame.
    velocity_std_mm, angular_velocity_std_deg : float
        Initial std of the velocities (their initial mean is zero).
    sigma_beta_rel : float
        Process noise of β per frame, relative.
    alpha_std_mm : float
        Initial std of the unfixed α.
    ray_offsets : bool
        Extension: also estimate each feature's anchor image position (2
        more states per feature, after the velocities, prior std
        ``sigma_px``; see :mod:`hiatrack.sfm.model`). Off: eq. 5.2 exactly.
    iterations : int
        1: the plain EKF; more: the iterated EKF (relinearize the update).
    nis_limit : float
        Divergence: the normalized innovation squared per measured
        coordinate above this ...
    diverge_frames : int
        ... for this many frames in a row; or a non-finite state, or a
        measured feature at or behind the camera.
    nis_window, nis_window_limit : int, float
        Divergence too: the mean normalized innovation squared per
        coordinate over the last ``nis_window`` updates above
        ``nis_window_limit`` (about 1 for a consistent filter; a filter
        locked on a wrong solution, e.g. the depth-reversed one, fits its
        measurements persistently worse). 0 turns this test off.
    min_features : int
        Frames measuring fewer features are predicted only.
    lag_frames : int
        Extension: fixed-lag smoothing. 0 (default): off. ``L > 0``: the
        state also carries the pose states of the last ``L`` frames (6
        each, :func:`push_lag`), which every later update corrects through
        their covariance with the current state, so each frame's pose is
        also estimated from the ``L`` frames after it
        (:attr:`EkfResult.lagged_rotation`). The filter's own estimates
        are unchanged.
    """

    focal_px: float
    fixed_feature: int
    fixed_depth_mm: float
    init_depth_mm: float | None = None
    feature_depths_mm: tuple = ()
    feature_depth_stds_mm: tuple = ()
    centre_depth_mm: float | None = None
    estimate_focal: bool = False
    focal_std_rel: float = 0.2
    sigma_px: float = 1.0
    sigma_translation_mm: float = 5.0
    sigma_rotation_deg: float = 4.0
    sigma_alpha_mm: float = 0.0
    sigma_beta_rel: float = 0.0
    motion_model: str = "identity"
    sigma_velocity_mm: float = 0.3
    sigma_angular_velocity_deg: float = 0.1
    velocity_std_mm: float = 5.0
    angular_velocity_std_deg: float = 3.0
    alpha_std_mm: float = 100.0
    ray_offsets: bool = False
    iterations: int = 1
    nis_limit: float = 100.0
    diverge_frames: int = 3
    nis_window: int = 10
    nis_window_limit: float = 3.0
    min_features: int = 3
    lag_frames: int = 0

    def __post_init__(self):
        checks = [("focal_px", self.focal_px > 0), ("fixed_depth_mm", self.fixed_depth_mm > 0),
                  ("sigma_px", self.sigma_px > 0), ("alpha_std_mm", self.alpha_std_mm > 0),
                  ("sigma_translation_mm", self.sigma_translation_mm >= 0),
                  ("sigma_rotation_deg", self.sigma_rotation_deg >= 0),
                  ("sigma_alpha_mm", self.sigma_alpha_mm >= 0),
                  ("sigma_beta_rel", self.sigma_beta_rel >= 0),
                  ("motion_model", self.motion_model in MOTION_MODELS),
                  ("sigma_velocity_mm", self.sigma_velocity_mm >= 0),
                  ("sigma_angular_velocity_deg", self.sigma_angular_velocity_deg >= 0),
                  ("velocity_std_mm", self.velocity_std_mm > 0),
                  ("angular_velocity_std_deg", self.angular_velocity_std_deg > 0),
                  ("focal_std_rel", self.focal_std_rel > 0),
                  ("iterations", self.iterations >= 1), ("nis_limit", self.nis_limit > 0),
                  ("diverge_frames", self.diverge_frames >= 1),
                  ("nis_window", self.nis_window >= 0),
                  ("nis_window_limit", self.nis_window_limit > 0),
                  ("min_features", self.min_features >= 1),
                  ("lag_frames", self.lag_frames >= 0)]
        for name, ok in checks:
            if not ok:
                raise HiatrackError(f"head EKF: bad {name} = {getattr(self, name)!r}")
        for i, std in self.feature_depth_stds_mm:
            if not (np.isfinite(std) and std > 0):
                raise HiatrackError(f"head EKF: the initial depth std of feature {i} must be "
                                    f"positive and finite, got {std!r}")
        for name in ("init_depth_mm", "centre_depth_mm"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise HiatrackError(f"head EKF: {name} must be positive, got {value!r}")

    @property
    def n_velocity(self) -> int:
        """Number of velocity states after the α (0 or 6)."""
        return 6 if self.motion_model == "velocity" else 0

    @property
    def initial_depth(self) -> float:
        return self.fixed_depth_mm if self.init_depth_mm is None else self.init_depth_mm

    def initial_depths(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Initial depths and their stds (mm) of the ``features`` (indices):
        ``init_depth_mm`` and ``alpha_std_mm`` unless overridden per feature."""
        features = np.asarray(features, np.intp)
        depth = np.full(len(features), self.initial_depth)
        std = np.full(len(features), self.alpha_std_mm)
        for table, out in ((self.feature_depths_mm, depth), (self.feature_depth_stds_mm, std)):
            for i, value in table:
                out[features == int(i)] = float(value)
        return depth, std


@dataclass(frozen=True, eq=False)
class EkfState:
    """Filter state.

    Attributes
    ----------
    x : (7 + N [+ 6] [+ 2N],) float64
        Eq. 5.4: ``(t_X, t_Y, t_Z β, ω_X, ω_Y, ω_Z, β, α_1 .. α_N)``; mm,
        unitless, radians, 1/mm, mm; with the ``"velocity"`` motion model
        followed by ``(V_X, V_Y, V_Zβ, Ω_X, Ω_Y, Ω_Z)`` (per frame: mm,
        mm, unitless, radians); with ``ray_offsets`` followed by
        ``(δu_1, δv_1, .., δu_N, δv_N)`` (pixels).
    P : (len(x), len(x)) float64
        Its covariance.
    q : (4,) float64
        Global rotation object -> camera, unit quaternion ``(w, x, y, z)``;
        the full rotation is ``E(ω) R(q)``.
    """

    x: np.ndarray
    P: np.ndarray
    q: np.ndarray

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) ``E(ω) R(q)``."""
        return euler_to_matrix(self.x[W_X:W_Z + 1]) @ quaternion_to_matrix(self.q)

    @property
    def translation_mm(self) -> np.ndarray:
        """(3,) ``(t_X, t_Y, t_Z)`` mm (``t_Z = (t_Z β) / β``)."""
        return np.array([self.x[T_X], self.x[T_Y], self.x[T_ZB] / self.x[BETA]])


@dataclass(frozen=True, eq=False)
class UpdateInfo:
    """What one :func:`update` saw.

    Attributes
    ----------
    features : (M,) intp
        Measured features.
    innovation : (M, 2) float64, px
        ``z - h(x⁻)`` before the update.
    residual : (M, 2) float64, px
        ``z - h(x⁺)`` after it (Figure 5.5).
    nis : float
        Normalized innovation squared per measured coordinate,
        ``νᵀ S⁻¹ ν / 2M`` (about 1 for a consistent filter).
    behind : bool
        A measured feature lies at or behind the camera.
    """

    features: np.ndarray
    innovation: np.ndarray
    residual: np.ndarray
    nis: float
    behind: bool


def process_noise(x: np.ndarray, config: EkfConfig, fixed: np.ndarray) -> np.ndarray:
    """Diagonal process noise ``Q`` of the dynamics.

    Parameters
    ----------
    x : (7 + N [+ 6] [+ 2N],) float64
        State (:class:`EkfState`); the ray offsets get no process noise.
    config : EkfConfig
    fixed : (N,) bool
        Features whose α gets no process noise (the scale feature).

    Returns
    -------
    Q : (len(x), len(x)) float64
    """
    n = len(fixed)
    beta = x[BETA]
    d = np.zeros(len(x))
    st = config.sigma_translation_mm
    d[[T_X, T_Y]] = st ** 2
    d[T_ZB] = (st * beta) ** 2
    d[W_X:W_Z + 1] = np.radians(config.sigma_rotation_deg) ** 2
    d[BETA] = (config.sigma_beta_rel * beta) ** 2 if config.estimate_focal else 0.0
    d[N_MOTION:N_MOTION + n] = np.where(fixed, 0.0, config.sigma_alpha_mm ** 2)
    if config.n_velocity:
        v0 = N_MOTION + n
        sv = config.sigma_velocity_mm
        d[v0:v0 + 3] = (sv ** 2, sv ** 2, (sv * beta) ** 2)
        d[v0 + 3:v0 + 6] = np.radians(config.sigma_angular_velocity_deg) ** 2
    return np.diag(d)


def transition(n_state: int, n_features: int, n_velocity: int) -> np.ndarray:
    """State transition ``F`` of the dynamics: the identity, plus
    ``t += V`` and ``ω += Ω`` when the state carries the six velocities
    after the α.

    Parameters
    ----------
    n_state : int
    n_features : int
    n_velocity : int
        0 or 6 (:attr:`EkfConfig.n_velocity`); the state's length alone
        cannot tell, since ray offsets may follow.

    Returns
    -------
    F : (n_state, n_state) float64
    """
    F = np.eye(n_state)
    v0 = N_MOTION + n_features
    if n_velocity not in (0, 6):
        raise HiatrackError(f"head EKF: n_velocity must be 0 or 6, got {n_velocity!r}")
    if n_velocity:
        for k, row in enumerate((T_X, T_Y, T_ZB, W_X, W_X + 1, W_X + 2)):
            F[row, v0 + k] = 1.0
    return F


def predict(state: EkfState, Q: np.ndarray, F: np.ndarray | None = None) -> EkfState:
    """Time update: ``x⁻ = F x``, ``P⁻ = F P Fᵀ + Q``; without ``F`` the
    identity dynamics of §5.2 (``x⁻ = x``, ``P⁻ = P + Q``)."""
    if F is None:
        return EkfState(state.x.copy(), state.P + Q, state.q.copy())
    return EkfState(F @ state.x, F @ state.P @ F.T + Q, state.q.copy())


def update(state: EkfState, z_uv: np.ndarray, features: np.ndarray, model: MeasurementModel,
           sigma_px: float, iterations: int = 1) -> tuple[EkfState, UpdateInfo]:
    """Measurement update with the Joseph-form covariance, then the fold.

    Parameters
    ----------
    state : EkfState
        Predicted state (``ω`` normally zero).
    z_uv : (M, 2) float, pixels relative to the principal point
        Measured image positions of ``features``.
    features : (M,) int
        Indices of the measured features (the missing ones have no rows).
    model : MeasurementModel
    sigma_px : float
        Measurement noise std.
    iterations : int
        1: EKF; more: iterated EKF (Gauss-Newton on the same prior).

    Returns
    -------
    state : EkfState
        Updated, with the increments folded into ``q`` (:func:`fold`).
    info : UpdateInfo
    """
    features = np.asarray(features, dtype=np.intp)
    z = np.asarray(z_uv, dtype=np.float64).reshape(-1)
    x_pred, P = state.x, state.P
    R_q = quaternion_to_matrix(state.q)
    m2 = len(z)
    R_meas = np.full(m2, float(sigma_px) ** 2)
    x_i = x_pred
    innovation0 = None
    behind = False
    for _ in range(max(1, int(iterations))):
        h, H, D = measure_and_jacobian(x_i, R_q, model, features)
        if np.any(D <= 1e-9) or not np.all(np.isfinite(h)):
            behind = True
            h = np.nan_to_num(h)
        nu = z - h.reshape(-1)
        if innovation0 is None:
            innovation0 = nu.copy()
            S0 = H @ P @ H.T + np.diag(R_meas)
        nu_lin = nu - H @ (x_pred - x_i)
        S = H @ P @ H.T + np.diag(R_meas)
        PHt = P @ H.T
        K = _solve_sym(S, PHt.T).T
        x_i = x_pred + K @ nu_lin
    n = len(x_pred)
    I_KH = np.eye(n) - K @ H
    P_new = I_KH @ P @ I_KH.T + (K * R_meas) @ K.T
    P_new = 0.5 * (P_new + P_new.T)
    nis = float(innovation0 @ _solve_sym(S0, innovation0)) / max(m2, 1)
    folded = fold(EkfState(x_i, P_new, state.q))
    post = measure_and_jacobian(folded.x, quaternion_to_matrix(folded.q), model, features,
                                jacobian=False)[0]
    info = UpdateInfo(features, innovation0.reshape(-1, 2), np.asarray(z_uv) - post, nis,
                      behind)
    return folded, info


def _solve_sym(S: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``S⁻¹ B`` for a symmetric positive definite ``S`` (Cholesky; least
    squares if it is not)."""
    try:
        L = np.linalg.cholesky(S)
        y = np.linalg.solve(L, B)
        return np.linalg.solve(L.T, y)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(S, B, rcond=None)[0]


def fold(state: EkfState) -> EkfState:
    """Fold the Euler increments into the global quaternion and reset them:
    ``R(q') = E(ω) R(q)``, ``ω' = 0``; the covariance is kept (the ω block
    now describes the error of the new global rotation). The quaternion's
    sign follows the old one (no jumps in the curves of Figure 5.4)."""
    x = state.x.copy()
    R = euler_to_matrix(x[W_X:W_Z + 1]) @ quaternion_to_matrix(state.q)
    q = matrix_to_quaternion(R)
    if q @ state.q < 0:
        q = -q
    x[W_X:W_Z + 1] = 0.0
    return EkfState(x, state.P.copy(), q)


def anchor(state: EkfState, model: MeasurementModel, features: np.ndarray, uv: np.ndarray,
           depths_mm: np.ndarray, alpha_std_mm,
           offset_var: float | None = None) -> tuple[EkfState, MeasurementModel]:
    """Start features first seen now: their eq. 5.2 rays are those of
    ``uv`` in the current camera frame, posed with the current estimate.

    Parameters
    ----------
    state : EkfState
        The current (updated) state; ``ω`` must be zero (after :func:`fold`).
    model : MeasurementModel
    features : (K,) int
    uv : (K, 2) float, pixels relative to the principal point
    depths_mm : (K,) float
        Initial depths from the camera centre.
    alpha_std_mm : float or (K,) float
        Their initial std (no correlation with the rest of the state).
    offset_var : float, optional
        Initial variance of their ray offsets (px², zero mean); required
        when the state carries them.

    Returns
    -------
    state, model
    """
    features = np.asarray(features, dtype=np.intp)
    x, P = state.x.copy(), state.P.copy()
    j = N_MOTION + features
    x[j] = np.asarray(depths_mm, np.float64) - 1.0 / x[BETA]
    P[j, :] = 0.0
    P[:, j] = 0.0
    P[j, j] = np.asarray(alpha_std_mm, np.float64) ** 2
    if model.offset_start >= 0:
        if offset_var is None:
            raise HiatrackError("head EKF: anchor needs offset_var when the state carries "
                                "ray offsets")
        o = np.concatenate([model.offset_start + 2 * features,
                            model.offset_start + 2 * features + 1])
        x[o] = 0.0
        P[o, :] = 0.0
        P[:, o] = 0.0
        P[o, o] = offset_var
    uv0 = model.uv0.copy()
    uv0[features] = uv
    aR = np.array(model.anchor_R)
    aT = np.array(model.anchor_t)
    aR[features] = quaternion_to_matrix(state.q)
    aT[features] = state.translation_mm
    return EkfState(x, P, state.q.copy()), dataclasses.replace(model, uv0=uv0, anchor_R=aR,
                                                                anchor_t=aT)


def push_lag(state: EkfState) -> EkfState:
    """Fixed-lag smoothing by state augmentation (Anderson & Moore §7.3):
    append a copy of the pose states ``x[:N_LAG]`` (``t_X, t_Y, t_Z β,
    ω``) with their covariance and cross-covariance.

    The copy has identity dynamics and no process noise, and no
    measurement depends on it (its Jacobian columns are zero), so
    :func:`predict` and :func:`update` leave the other states' estimates
    as they would be without it; every later update corrects the copy
    through its covariance with the measured states: it becomes the
    estimate of this frame's pose given the later frames too. Call it
    after the update and fold (its ``ω`` is then the error of ``q``, and
    the frame's rotation is ``E(ω_copy) R(q)`` with this ``q``, which the
    caller keeps, :func:`lagged_pose`).

    Parameters
    ----------
    state : EkfState

    Returns
    -------
    EkfState
        ``N_LAG`` states longer, the copy last.
    """
    x, P = state.x, state.P
    n = len(x)
    x2 = np.concatenate([x, x[:N_LAG]])
    P2 = np.empty((n + N_LAG, n + N_LAG))
    P2[:n, :n] = P
    P2[:n, n:] = P[:, :N_LAG]
    P2[n:, :n] = P[:N_LAG]
    P2[n:, n:] = P[:N_LAG, :N_LAG]
    return EkfState(x2, P2, state.q.copy())


def pop_lag(state: EkfState, n_core: int) -> tuple[EkfState, np.ndarray]:
    """Remove the oldest lag slot (the ``N_LAG`` states at ``n_core``, right
    after the filter's own states) and return its values.

    Parameters
    ----------
    state : EkfState
        With at least one slot (:func:`push_lag`).
    n_core : int
        Length of the filter's own state (without slots).

    Returns
    -------
    state : EkfState
        Without that slot (the marginal of the rest).
    values : (N_LAG,) float64
        Its ``(t_X, t_Y, t_Z β, ω_X, ω_Y, ω_Z)``.
    """
    x, P = state.x, state.P
    if len(x) < n_core + N_LAG:
        raise HiatrackError("head EKF: no lag slot to remove")
    keep = np.r_[0:n_core, n_core + N_LAG:len(x)]
    values = x[n_core:n_core + N_LAG].copy()
    return EkfState(x[keep], P[np.ix_(keep, keep)], state.q.copy()), values


def lagged_pose(values: np.ndarray, q: np.ndarray, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """A lag slot's pose.

    Parameters
    ----------
    values : (N_LAG,) float
        The slot (:func:`pop_lag`).
    q : (4,) float
        The global quaternion of its frame (when it was pushed).
    beta : float
        β to turn ``t_Z β`` into ``t_Z`` (the current estimate).

    Returns
    -------
    q : (4,) float64
        ``E(ω) R(q)`` as a unit quaternion (sign kept near ``q``).
    t : (3,) float64, mm
        ``(t_X, t_Y, t_Z)``.
    """
    values = np.asarray(values, np.float64)
    q = np.asarray(q, np.float64)
    q_out = matrix_to_quaternion(euler_to_matrix(values[W_X:W_Z + 1]) @ quaternion_to_matrix(q))
    if q_out @ q < 0:
        q_out = -q_out
    return q_out, np.array([values[T_X], values[T_Y], values[T_ZB] / beta])


def initial_state(uv_first: np.ndarray, seen: np.ndarray, config: EkfConfig):
    """Initial state, covariance and model from the first frame.

    Parameters
    ----------
    uv_first : (N, 2) float, pixels relative to the principal point
        First-frame image positions (NaN for features not seen).
    seen : (N,) bool
        Features seen in the first frame (the fixed one must be).
    config : EkfConfig

    Returns
    -------
    state : EkfState
    model : MeasurementModel
    fixed : (N,) bool
    """
    n = len(uv_first)
    if not 0 <= config.fixed_feature < n:
        raise HiatrackError(f"head EKF: fixed feature index {config.fixed_feature} out of range")
    if not seen[config.fixed_feature]:
        raise HiatrackError("head EKF: the fixed feature is not seen in the first frame")
    beta = 1.0 / config.focal_px
    nv = config.n_velocity
    depth, alpha_std = config.initial_depths(np.arange(n))
    depth[config.fixed_feature] = config.fixed_depth_mm
    centre_depth = config.initial_depth if config.centre_depth_mm is None \
        else config.centre_depth_mm
    uv0 = np.where(seen[:, None], uv_first, 0.0)
    mean_uv = uv0[seen].mean(axis=0)
    centre = np.array([mean_uv[0] * centre_depth * beta, mean_uv[1] * centre_depth * beta,
                       centre_depth - 1.0 / beta])
    no = 2 * n if config.ray_offsets else 0
    x = np.zeros(N_MOTION + n + nv + no)
    x[BETA] = beta
    x[N_MOTION:N_MOTION + n] = depth - 1.0 / beta
    p = np.zeros(N_MOTION + n + nv + no)
    p[BETA] = (config.focal_std_rel * beta) ** 2 if config.estimate_focal else 0.0
    fixed = np.zeros(n, bool)
    fixed[config.fixed_feature] = True
    p[N_MOTION:N_MOTION + n] = np.where(fixed, 0.0, alpha_std ** 2)
    if nv:
        v0 = N_MOTION + n
        vs = config.velocity_std_mm
        p[v0:v0 + 3] = (vs ** 2, vs ** 2, (vs * beta) ** 2)
        p[v0 + 3:v0 + 6] = np.radians(config.angular_velocity_std_deg) ** 2
    if no:
        p[N_MOTION + n + nv:] = np.repeat(np.where(seen, config.sigma_px ** 2, 0.0), 2)
    state = EkfState(x, np.diag(p), np.array([1.0, 0.0, 0.0, 0.0]))
    model = MeasurementModel.first_frame(uv0, centre)
    if no:
        model = dataclasses.replace(model, offset_start=N_MOTION + n + nv)
    return state, model, fixed


class HeadEkf:
    """The stateful filter: holds an :class:`EkfState` and a
    :class:`~hiatrack.sfm.model.MeasurementModel` and calls the pure
    functions.

    Attributes
    ----------
    state : EkfState
    model : MeasurementModel
    config : EkfConfig
    fixed : (N,) bool
    """

    def __init__(self, state: EkfState, model: MeasurementModel, config: EkfConfig,
                 fixed: np.ndarray):
        self.state = state
        self.model = model
        self.config = config
        self.fixed = np.asarray(fixed, bool)
        #: Length of the filter's own state; lag slots follow it.
        self.n_core = len(state.x)
        #: The global quaternion of each lag slot's frame, oldest first.
        self.lag_quaternions: list[np.ndarray] = []

    @classmethod
    def start(cls, uv_first, seen, config: EkfConfig) -> HeadEkf:
        """The filter at the first frame (:func:`initial_state`)."""
        state, model, fixed = initial_state(np.asarray(uv_first, np.float64),
                                            np.asarray(seen, bool), config)
        return cls(state, model, config, fixed)

    def predict(self) -> None:
        Q = process_noise(self.state.x, self.config, self.fixed)
        F = transition(len(self.state.x), len(self.fixed), self.config.n_velocity) \
            if self.config.n_velocity else None
        self.state = predict(self.state, Q, F)

    def update(self, z_uv, features) -> UpdateInfo:
        self.state, info = update(self.state, z_uv, features, self.model, self.config.sigma_px,
                                  self.config.iterations)
        return info

    def anchor(self, features, uv, depths_mm, alpha_std_mm=None) -> None:
        """Start ``features`` (:func:`anchor`); ``alpha_std_mm`` (scalar or
        per feature) defaults to the config's ``alpha_std_mm``."""
        std = self.config.alpha_std_mm if alpha_std_mm is None else alpha_std_mm
        self.state, self.model = anchor(self.state, self.model, features, uv, depths_mm,
                                        std, self.config.sigma_px ** 2)

    def step(self, z_uv, features) -> UpdateInfo:
        """Predict, then update with the measured ``features``."""
        self.predict()
        return self.update(z_uv, features)

    def fold(self) -> None:
        """Fold ``ω`` into the quaternion (:func:`fold`; :meth:`update` does
        it, a frame that is predicted only needs it)."""
        self.state = fold(self.state)

    def push_lag(self) -> None:
        """Start a lag slot for the current frame (:func:`push_lag`)."""
        self.state = push_lag(self.state)
        self.lag_quaternions.append(self.state.q.copy())

    def pop_lag(self) -> tuple[np.ndarray, np.ndarray]:
        """Remove the oldest lag slot; returns its pose ``(q, t)``
        (:func:`pop_lag`, :func:`lagged_pose`)."""
        self.state, values = pop_lag(self.state, self.n_core)
        return lagged_pose(values, self.lag_quaternions.pop(0), self.state.x[BETA])

    def lagged_poses(self, state: EkfState | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
        """The pose ``(q, t)`` of every lag slot, oldest first, in ``state``
        (default the current one; e.g. the state before an update that
        diverged), without removing them."""
        s = self.state if state is None else state
        return [lagged_pose(s.x[self.n_core + N_LAG * i:self.n_core + N_LAG * (i + 1)], q,
                            s.x[BETA]) for i, q in enumerate(self.lag_quaternions)]

    def points_object(self) -> np.ndarray:
        """(N, 3) structure in the object frame (A&P coordinates), mm."""
        return object_points(self.state.x, self.model)


@dataclass(frozen=True, eq=False)
class EkfResult:
    """A filtered sequence (the datasets of ekf.h5, FORMATS.md).

    Attributes
    ----------
    frames : (T,) int64
    translation : (T, 3) float64, mm
        Head frame -> camera: ``x_cam = R(rotation) x_head + translation``
        (OpenCV camera frame, origin at the centre of projection). The head
        frame has the camera's axes at the first frame and its origin at the
        rotation centre ``c``.
    rotation : (T, 4) float64
        Unit quaternions ``(w, x, y, z)``, head -> camera.
    beta : (T,) float64, 1/mm
    alpha : (T, N) float64, mm
        NaN before a feature is anchored.
    residual_uv : (T, N, 2) float64, px
        Measured minus estimated image positions after the update (NaN
        where not measured).
    state_std : (T, 7 + N) float64
        Square roots of the covariance diagonal.
    status : (T,) int8
        ``STATUS_*`` codes.
    nis : (T,) float64
        :attr:`UpdateInfo.nis` (NaN where not updated).
    translation_state : (T, 3) float64, mm
        The filter's own ``(t_X, t_Y, t_Z)`` (translation of the rotation
        centre from its first-frame position).
    points_head : (N, 3) float64, mm
        Final structure in the head frame (NaN for features never seen).
    depth : (T, N) float64, mm
        ``α + 1/β``.
    centre_camera : (3,) float64, mm
        The rotation centre in the first frame's camera frame.
    anchor_frame : (N,) int64
        Row of each feature's anchor frame (-1: never seen).
    message : str
        One line: how the run ended.
    velocity : (T, 6) float64
        ``"velocity"`` motion model: translational velocity of the rotation
        centre (mm/frame) and angular velocity ``Ω`` (radians/frame); NaN
        with the identity model.
    velocity_std : (T, 6) float64
        Their standard deviations.
    ray_offset : (T, N, 2) float64, px, or None
        ``ray_offsets`` only: the estimated ``(δu, δv)`` of each feature's
        anchor image position (NaN before it is anchored).
    lagged_translation, lagged_rotation : (T, 3), (T, 4) float64, or None
        ``lag_frames = L > 0`` only: the fixed-lag smoothed pose of each
        frame, in the conventions of ``translation`` and ``rotation``: its
        estimate after frame ``k + L`` (the last ``L`` frames: after the last
        frame; in a run that diverges at frame ``d``, the frames from
        ``d - L`` on: after frame ``d - 1``, and NaN from ``d`` on).
    lag_frames : int
        That ``L`` (0: none).
    """

    frames: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    beta: np.ndarray
    alpha: np.ndarray
    residual_uv: np.ndarray
    state_std: np.ndarray
    status: np.ndarray
    nis: np.ndarray
    translation_state: np.ndarray
    points_head: np.ndarray
    depth: np.ndarray
    centre_camera: np.ndarray
    anchor_frame: np.ndarray
    message: str
    velocity: np.ndarray | None = None
    velocity_std: np.ndarray | None = None
    ray_offset: np.ndarray | None = None
    lagged_translation: np.ndarray | None = None
    lagged_rotation: np.ndarray | None = None
    lag_frames: int = 0

    @property
    def residual_px(self) -> np.ndarray:
        """(T, N) Euclidean residual, pixels."""
        return np.linalg.norm(self.residual_uv, axis=-1)

    @property
    def diverged(self) -> bool:
        return bool(np.any(self.status == STATUS_DIVERGED))

    def rotation_matrices(self) -> np.ndarray:
        """(T, 3, 3) head -> camera."""
        return quaternion_to_matrix(self.rotation)


def run_filter(uv: np.ndarray, frames: np.ndarray, config: EkfConfig,
               progress=None) -> EkfResult:
    """Run the EKF over a sequence of feature positions.

    Parameters
    ----------
    uv : (T, N, 2) float, pixels relative to the principal point
        ``NaN`` where a feature is not measured. Row 0 is the first frame:
        it defines the object frame and the rays of eq. 5.2.
    frames : (T,) int
        Frame numbers (for the result).
    config : EkfConfig
    progress : callable, optional
        Called once per frame (e.g. a tqdm's ``update``).

    Returns
    -------
    EkfResult
    """
    uv = np.asarray(uv, dtype=np.float64)
    T, n = uv.shape[:2]
    seen = np.all(np.isfinite(uv), axis=2)
    filt = HeadEkf.start(uv[0], seen[0], config)
    n_state = N_MOTION + n
    nv = config.n_velocity
    out = {k: np.full(s, np.nan) for k, s in (
        ("translation", (T, 3)), ("rotation", (T, 4)), ("beta", (T,)), ("alpha", (T, n)),
        ("residual", (T, n, 2)), ("std", (T, n_state)), ("nis", (T,)),
        ("tstate", (T, 3)), ("depth", (T, n)), ("velocity", (T, 6)),
        ("velocity_std", (T, 6)), ("ray_offset", (T, n, 2)), ("lag_translation", (T, 3)),
        ("lag_rotation", (T, 4)))}
    status = np.full(T, STATUS_DIVERGED, np.int8)
    anchored = seen[0].copy()
    anchor_frame = np.where(anchored, 0, -1).astype(np.int64)
    bad_run = 0
    recent_nis = []
    message = f"{T} frames, {n} features"
    centre = filt.model.centre

    def record(k, code):
        s = filt.state
        beta = s.x[BETA]
        out["rotation"][k] = s.q
        t_ap = s.translation_mm
        out["tstate"][k] = t_ap
        out["translation"][k] = centre + t_ap + np.array([0.0, 0.0, 1.0 / beta])
        out["beta"][k] = beta
        alpha = s.x[N_MOTION:n_state]
        out["alpha"][k] = np.where(anchored, alpha, np.nan)
        out["depth"][k] = np.where(anchored, alpha + 1.0 / beta, np.nan)
        std = np.sqrt(np.clip(np.diag(s.P), 0.0, None))
        out["std"][k] = std[:n_state]
        if nv:
            scale = np.array([1.0, 1.0, 1.0 / beta, 1.0, 1.0, 1.0])
            out["velocity"][k] = s.x[n_state:n_state + nv] * scale
            out["velocity_std"][k] = std[n_state:n_state + nv] * scale
        if config.ray_offsets:
            o = n_state + nv
            out["ray_offset"][k] = np.where(anchored[:, None],
                                            s.x[o:o + 2 * n].reshape(n, 2), np.nan)
        status[k] = code

    lag = config.lag_frames
    lag_rows = []  # the row of each lag slot, oldest first

    def record_lagged(row, pose, beta):
        q, t_ap = pose
        out["lag_rotation"][row] = q
        out["lag_translation"][row] = centre + t_ap + np.array([0.0, 0.0, 1.0 / beta])

    def push_lag(k):
        if lag:
            filt.push_lag()
            lag_rows.append(k)
            if len(lag_rows) > lag:
                record_lagged(lag_rows.pop(0), filt.pop_lag(), filt.state.x[BETA])

    record(0, STATUS_START)
    push_lag(0)
    lag_state = None  # the state the remaining slots are read from (None: the last)
    out["residual"][0][seen[0]] = 0.0
    if progress is not None:
        progress()
    for k in range(1, T):
        filt.predict()
        measured = np.flatnonzero(seen[k] & anchored)
        code = STATUS_PREDICTED
        before = filt.state
        if len(measured) >= config.min_features:
            info = filt.update(uv[k, measured], measured)
            code = STATUS_OK
            ok = np.all(np.isfinite(filt.state.x)) and np.all(np.isfinite(filt.state.P))
            bad_run = bad_run + 1 if info.nis > config.nis_limit else 0
            recent_nis = (recent_nis + [info.nis])[-config.nis_window:] if config.nis_window \
                else []
            window_bad = (config.nis_window > 0 and len(recent_nis) == config.nis_window
                          and float(np.mean(recent_nis)) > config.nis_window_limit)
            if info.behind or not ok or bad_run >= config.diverge_frames or window_bad:
                why = ("a feature at or behind the camera" if info.behind else
                       "non-finite state" if not ok else
                       f"innovations {info.nis:.0f}x their expected size for "
                       f"{bad_run} frames" if bad_run >= config.diverge_frames else
                       f"mean normalized innovation {np.mean(recent_nis):.1f} over the last "
                       f"{config.nis_window} updates (> {config.nis_window_limit:g}): locked "
                       f"on a wrong solution (e.g. depth-reversed)?")
                message = f"diverged at frame {int(frames[k])}: {why}"
                lag_state = before
                break
            out["residual"][k, measured] = info.residual
            out["nis"][k] = info.nis
        else:
            filt.fold()  # the predicted increment (``Ω`` with constant velocity)
        new = np.flatnonzero(seen[k] & ~anchored)
        if len(new):
            filt.anchor(new, uv[k, new], *config.initial_depths(new))
            anchored[new] = True
            anchor_frame[new] = k
            out["residual"][k, new] = 0.0
        record(k, code)
        push_lag(k)
        if progress is not None:
            progress()
    else:
        n_pred = int(np.sum(status == STATUS_PREDICTED))
        message += " filtered" + (f" ({n_pred} predicted only)" if n_pred else "")
    if lag:
        last = filt.state if lag_state is None else lag_state
        for row, pose in zip(lag_rows, filt.lagged_poses(last)):
            record_lagged(row, pose, last.x[BETA])
    pts = filt.points_object() - centre
    pts[~anchored] = np.nan
    return EkfResult(
        frames=np.asarray(frames, np.int64), translation=out["translation"],
        rotation=out["rotation"], beta=out["beta"], alpha=out["alpha"],
        residual_uv=out["residual"], state_std=out["std"], status=status, nis=out["nis"],
        translation_state=out["tstate"], points_head=pts, depth=out["depth"],
        centre_camera=centre + np.array([0.0, 0.0, 1.0 / filt.state.x[BETA]]),
        anchor_frame=anchor_frame, message=message, velocity=out["velocity"],
        velocity_std=out["velocity_std"],
        ray_offset=out["ray_offset"] if config.ray_offsets else None,
        lagged_translation=out["lag_translation"] if lag else None,
        lagged_rotation=out["lag_rotation"] if lag else None, lag_frames=lag)
