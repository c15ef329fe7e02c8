"""Bundle adjustment of cameras and board poses.

Minimizes the reprojection error of every observed board corner over the
cameras' intrinsics and distortion, their poses and the board pose of every
view, with ``scipy.optimize.least_squares`` (trust-region reflective), a
sparse analytic Jacobian and a robust loss. This is the modern form of the
"iterative, non-linear least squares method" the dissertation used for its
intrinsic and pairwise extrinsic calibration (§3.7, Szeliski and Kang), run
here over all cameras jointly.

Model of one observation (corner ``X`` of view ``v`` seen by camera ``c``)::

    x_world = R_v X + t_v              # board -> world
    x_cam   = R_c x_world + t_c        # world -> camera
    uv      = project_c(x_cam)         # cv2.projectPoints' model

The Jacobian comes from ``cv2.projectPoints`` (derivatives with respect to
the composed pose, focal lengths, principal point and distortion) chained
with ``cv2.composeRT`` (derivatives of the composed pose with respect to
both poses).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiatrack.camera import Camera

#: How each camera's intrinsics are parametrized.
#: ``full``: fx, fy, cx, cy, k1, k2, p1, p2, k3 (OpenCV's default model).
#: ``fix_k3``: the same with k3 held at its current value.
#: ``pinhole``: one focal length f = fx = fy, cx, cy; no distortion
#: (the dissertation's model, §3.7).
#: ``fixed``: nothing of the intrinsics moves.
INTRINSICS_MODES = ("full", "fix_k3", "pinhole", "fixed")
_N_INTR = {"full": 9, "fix_k3": 8, "pinhole": 3, "fixed": 0}
LOSSES = ("linear", "huber", "soft_l1", "cauchy")


@dataclass(frozen=True, eq=False)
class Observation:
    """Corners of view ``view`` seen by camera ``camera``.

    Attributes
    ----------
    camera, view : int
        Indices into the problem's cameras and views.
    ids : (n,) int64
        Corner ids (rows of the object points).
    uv : (n, 2) float64
        Observed pixels.
    """

    camera: int
    view: int
    ids: np.ndarray
    uv: np.ndarray


@dataclass(frozen=True, eq=False)
class BundleResult:
    """Outcome of :func:`bundle_adjust`.

    Attributes
    ----------
    cameras : list of Camera
    view_R : (V, 3, 3) float64
        Board -> world rotation of each view.
    view_t : (V, 3) float64
        Board -> world translation of each view, mm.
    residuals : list of (n_o, 2) float64
        Final reprojection error (projected − observed, px) per observation.
    success : bool
    message : str
    iterations : int
        Function evaluations.
    """

    cameras: list
    view_R: np.ndarray
    view_t: np.ndarray
    residuals: list
    success: bool
    message: str
    iterations: int

    def rms(self, mask=None) -> float:
        """RMS reprojection error, px, over all corners (or the observations
        where ``mask`` is true)."""
        return rms_of(self.residuals, mask)


class BundleProblem:
    """The least-squares problem of :func:`bundle_adjust`: parameter layout,
    residuals and their sparse analytic Jacobian.

    Parameters
    ----------
    cameras, view_R, view_t, observations, object_points, intrinsics, fixed_poses
        As for :func:`bundle_adjust`.

    Attributes
    ----------
    x0 : (n_params,) float64
        The starting parameters: per camera its pose (Rodrigues vector,
        translation; omitted when fixed) then its free intrinsics (see
        :data:`INTRINSICS_MODES`), then per view its Rodrigues vector and
        translation.
    n_params, n_residuals : int
    blocks : list of (k,) int arrays
        Parameter indices of each camera and of each view.
    """

    def __init__(self, cameras, view_R, view_t, observations, object_points, *,
                 intrinsics="full", fixed_poses=frozenset()):
        import cv2

        n_cam = len(cameras)
        modes = [intrinsics] * n_cam if isinstance(intrinsics, str) else list(intrinsics)
        if len(modes) != n_cam or any(m not in INTRINSICS_MODES for m in modes):
            raise ValueError(f"intrinsics must be one of {INTRINSICS_MODES} per camera")
        if not observations:
            raise ValueError("bundle adjustment needs at least one observation")
        self.cameras = list(cameras)
        self.modes = modes
        self.observations = list(observations)
        self.object_points = np.asarray(object_points, dtype=np.float64)
        view_R = np.asarray(view_R, dtype=np.float64)
        self.n_view = len(view_R)
        # Current values of every camera's full parameter set.
        self._cam_r = np.array([c.rvec for c in cameras])
        self._cam_t = np.array([c.t for c in cameras])
        self._cam_k = np.array([[c.fx, c.fy, c.cx, c.cy] for c in cameras])
        self._cam_d = np.array([_dist5(c.dist) for c in cameras])
        view_r = np.array([cv2.Rodrigues(R)[0].ravel() for R in view_R]).reshape(-1, 3)
        view_t = np.asarray(view_t, dtype=np.float64).reshape(-1, 3)

        self.offsets = []
        pos = 0
        for c in range(n_cam):
            pose = pos if c not in fixed_poses else None
            pos += 6 if pose is not None else 0
            intr = pos if _N_INTR[modes[c]] else None
            pos += _N_INTR[modes[c]]
            self.offsets.append((pose, intr))
        self.view_offset = pos
        self.n_params = pos + 6 * self.n_view
        self.blocks = _parameter_blocks(self.offsets, modes, self.view_offset, self.n_view)

        x0 = np.empty(self.n_params)
        for c, (pose, intr) in enumerate(self.offsets):
            if pose is not None:
                x0[pose:pose + 3], x0[pose + 3:pose + 6] = self._cam_r[c], self._cam_t[c]
            if intr is not None:
                x0[intr:intr + _N_INTR[modes[c]]] = _intr_vector(modes[c], self._cam_k[c],
                                                                 self._cam_d[c])
        x0[self.view_offset:] = np.concatenate([view_r, view_t], axis=1).ravel()
        self.x0 = x0

        sizes = [len(o.ids) for o in self.observations]
        self._row_start = np.concatenate([[0], np.cumsum(sizes)]).astype(int) * 2
        self.n_residuals = int(self._row_start[-1])
        rows_list, cols_list = [], []
        for o, r0 in zip(self.observations, self._row_start[:-1]):
            cols = _columns(o, self.offsets, modes, self.view_offset)
            n = 2 * len(o.ids)
            rows_list.append(np.repeat(np.arange(r0, r0 + n), len(cols)))
            cols_list.append(np.tile(cols, n))
        self._rows = np.concatenate(rows_list)
        self._cols = np.concatenate(cols_list)
        self._cache_key = None
        self._cache = None

    def unpack(self, x):
        """Full parameter arrays from ``x``: camera Rodrigues vectors (C, 3),
        translations (C, 3), (fx, fy, cx, cy) (C, 4), distortion (C, 5), view
        Rodrigues vectors (V, 3), view translations (V, 3)."""
        r, t = self._cam_r.copy(), self._cam_t.copy()
        k, d = self._cam_k.copy(), self._cam_d.copy()
        for c, (pose, intr) in enumerate(self.offsets):
            if pose is not None:
                r[c], t[c] = x[pose:pose + 3], x[pose + 3:pose + 6]
            if intr is not None:
                n = _N_INTR[self.modes[c]]
                k[c], d[c] = _intr_from_vector(self.modes[c], x[intr:intr + n], self._cam_d[c])
        v = x[self.view_offset:].reshape(self.n_view, 6)
        return r, t, k, d, v[:, :3], v[:, 3:]

    def evaluate(self, x):
        """Residuals (n_residuals,) px (projected − observed, x then y per
        corner) and their Jacobian, a sparse CSR (n_residuals, n_params)."""
        import cv2
        from scipy.sparse import csr_matrix

        key = x.tobytes()
        if key == self._cache_key:
            return self._cache
        r, t, k, d, vr, vt = self.unpack(x)
        f = np.empty(self.n_residuals)
        vals = []
        for o, r0 in zip(self.observations, self._row_start[:-1]):
            c, v = o.camera, o.view
            (r3, t3, dr3dr1, dr3dt1, dr3dr2, dr3dt2,
             dt3dr1, dt3dt1, dt3dr2, dt3dt2) = cv2.composeRT(vr[v], vt[v], r[c], t[c])
            K = np.array([[k[c, 0], 0, k[c, 2]], [0, k[c, 1], k[c, 3]], [0, 0, 1.0]])
            uv, J = cv2.projectPoints(self.object_points[o.ids], r3, t3, K, d[c])
            n = 2 * len(o.ids)
            f[r0:r0 + n] = (uv.reshape(-1, 2) - o.uv).ravel()
            Jr, Jt = J[:, 0:3], J[:, 3:6]
            blocks = []
            pose, intr = self.offsets[c]
            if pose is not None:
                blocks.append(Jr @ dr3dr2 + Jt @ dt3dr2)
                blocks.append(Jr @ dr3dt2 + Jt @ dt3dt2)
            if intr is not None:
                blocks.append(_intr_jacobian(self.modes[c], J))
            blocks.append(Jr @ dr3dr1 + Jt @ dt3dr1)
            blocks.append(Jr @ dr3dt1 + Jt @ dt3dt1)
            vals.append(np.concatenate(blocks, axis=1).ravel())
        J = csr_matrix((np.concatenate(vals), (self._rows, self._cols)),
                       shape=(self.n_residuals, self.n_params))
        self._cache_key, self._cache = key, (f, J)
        return f, J

    def residuals(self, x):
        return self.evaluate(x)[0]

    def jacobian(self, x):
        return self.evaluate(x)[1]

    def result(self, x, sol) -> BundleResult:
        """A :class:`BundleResult` for parameters ``x``."""
        import cv2

        r, t, k, d, vr, vt = self.unpack(x)
        f, _ = self.evaluate(x)
        out_cams = []
        for c, cam in enumerate(self.cameras):
            K = np.array([[k[c, 0], 0, k[c, 2]], [0, k[c, 1], k[c, 3]], [0, 0, 1.0]])
            dist = np.zeros(5) if self.modes[c] == "pinhole" else d[c]
            out_cams.append(Camera.from_rvec(cam.name, K, dist, r[c], t[c], size=cam.size))
        residuals = [f[r0:r0 + 2 * len(o.ids)].reshape(-1, 2)
                     for o, r0 in zip(self.observations, self._row_start[:-1])]
        view_R = np.array([cv2.Rodrigues(v)[0] for v in vr]).reshape(-1, 3, 3)
        return BundleResult(out_cams, view_R, vt.copy(), residuals, bool(sol.status > 0),
                            str(sol.message), int(sol.nfev))


def bundle_adjust(
    cameras: list[Camera],
    view_R: np.ndarray,
    view_t: np.ndarray,
    observations: list[Observation],
    object_points: np.ndarray,
    *,
    intrinsics: str | list[str] = "full",
    fixed_poses: set[int] | frozenset = frozenset(),
    loss: str = "huber",
    loss_scale_px: float = 1.0,
    max_evaluations: int = 200,
    tolerance: float = 1e-10,
) -> BundleResult:
    """Refine cameras and board poses jointly.

    Parameters
    ----------
    cameras : list of Camera
        Initial cameras (their distortion vectors are used as 5-vectors:
        k1, k2, p1, p2, k3).
    view_R : (V, 3, 3) float
        Initial board -> world rotations.
    view_t : (V, 3) float
        Initial board -> world translations, mm.
    observations : list of Observation
    object_points : (n_ids, 3) float
        Board corners, mm, board frame.
    intrinsics : str or list of str
        One of :data:`INTRINSICS_MODES`, for all cameras or per camera.
    fixed_poses : set of int
        Cameras whose pose does not move (the reference camera fixes the
        gauge; without one the problem has a free rigid motion).
    loss : {"linear", "huber", "soft_l1", "cauchy"}
        Robust loss of ``scipy.optimize.least_squares``.
    loss_scale_px : float
        Residual (px) where the robust loss starts to bend.
    max_evaluations : int
        Limit on function evaluations.
    tolerance : float
        ``ftol``, ``xtol`` and ``gtol`` of the solver.

    Returns
    -------
    BundleResult
        ``success`` is False (not an exception) when the solver stopped on the
        evaluation limit.

    Notes
    -----
    The solver is ``least_squares(method="trf", tr_solver="lsmr")`` on the
    sparse Jacobian, after a change of variables ``x = x0 + P z`` with
    ``P = L^-T``, ``L L^T = J^T J`` at ``x0``. LSMR then works on ``J P``,
    whose columns are nearly orthonormal, and finds the Gauss-Newton step in
    a few iterations; on ``J`` itself (diagonal scaling only) it needs
    hundreds and the solver crawls, because bundle adjustment is badly
    conditioned (focal length against depth, rotation against translation).
    Above :data:`DENSE_PRECONDITIONER_MAX` parameters, ``P`` is the
    block-diagonal part (per camera, per view) instead.
    """
    from scipy.optimize import least_squares

    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}")
    problem = BundleProblem(cameras, view_R, view_t, observations, object_points,
                            intrinsics=intrinsics, fixed_poses=fixed_poses)
    x = problem.x0
    used = 0
    while True:
        # The preconditioner is exact at x; far from it the solver slows
        # down, so a round that has not converged after ROUND_EVALUATIONS
        # restarts with a fresh one.
        precond = _preconditioner(problem.jacobian(x), problem.blocks, problem.n_params)
        budget = min(ROUND_EVALUATIONS, max_evaluations - used)
        x_base = x
        sol = least_squares(
            lambda z, xb=x_base, pc=precond: problem.residuals(xb + pc.apply(z)),
            np.zeros(problem.n_params),
            jac=lambda z, xb=x_base, pc=precond: pc.right_multiply(
                problem.jacobian(xb + pc.apply(z))),
            method="trf",
            loss=loss,
            f_scale=loss_scale_px,
            tr_solver="lsmr",
            tr_options={"atol": 1e-12, "btol": 1e-12},
            ftol=tolerance,
            xtol=tolerance,
            gtol=tolerance,
            max_nfev=budget,
        )
        x = x_base + precond.apply(sol.x)
        used += int(sol.nfev)
        if sol.status > 0 or used >= max_evaluations:
            break
    sol.nfev = used
    return problem.result(x, sol)


def reprojection_residuals(cameras: list[Camera], view_R: np.ndarray, view_t: np.ndarray,
                           observations: list[Observation], object_points: np.ndarray) -> list:
    """Reprojection errors (projected − observed, px) of every observation
    for given cameras and board poses, as a list of (n_o, 2) arrays."""
    out = []
    for o in observations:
        cam = cameras[o.camera]
        pts_world = object_points[o.ids] @ np.asarray(view_R[o.view]).T + view_t[o.view]
        out.append(cam.project(pts_world) - o.uv)
    return out


def rms_of(residuals: list, mask=None) -> float:
    """RMS (px) of the rows of the residual arrays where ``mask`` is true."""
    res = [r for i, r in enumerate(residuals) if mask is None or mask[i]]
    if not res:
        return float("nan")
    r = np.concatenate(res)
    return float(np.sqrt(np.mean(np.sum(r * r, axis=1))))


def _dist5(dist: np.ndarray) -> np.ndarray:
    d = np.zeros(5)
    n = min(5, len(dist))
    d[:n] = dist[:n]
    if len(dist) > 5 and np.any(dist[5:]):
        raise ValueError("bundle adjustment models 5 distortion coefficients (k1, k2, p1, p2, k3)")
    return d


def _intr_vector(mode, k, d):
    if mode == "full":
        return np.concatenate([k, d])
    if mode == "fix_k3":
        return np.concatenate([k, d[:4]])
    if mode == "pinhole":
        return np.array([0.5 * (k[0] + k[1]), k[2], k[3]])
    return np.zeros(0)


def _intr_from_vector(mode, v, d_current):
    if mode == "full":
        return v[:4], v[4:9]
    if mode == "fix_k3":
        return v[:4], np.concatenate([v[4:8], d_current[4:5]])
    if mode == "pinhole":
        return np.array([v[0], v[0], v[1], v[2]]), np.zeros(5)
    raise ValueError(mode)


def _intr_jacobian(mode, J):
    """Columns of cv2.projectPoints' Jacobian for the free intrinsics:
    J[:, 6:8] focal, [8:10] principal point, [10:15] distortion."""
    if mode == "full":
        return J[:, 6:15]
    if mode == "fix_k3":
        return J[:, 6:14]
    if mode == "pinhole":
        return np.concatenate([J[:, 6:7] + J[:, 7:8], J[:, 8:10]], axis=1)
    raise ValueError(mode)


def _parameter_blocks(offsets, modes, view_offset, n_view) -> list:
    """Column indices of each camera's parameters and of each view's pose."""
    blocks = []
    for c, (pose, intr) in enumerate(offsets):
        cols = []
        if pose is not None:
            cols += range(pose, pose + 6)
        if intr is not None:
            cols += range(intr, intr + _N_INTR[modes[c]])
        if cols:
            blocks.append(np.array(cols))
    blocks += [np.arange(view_offset + 6 * v, view_offset + 6 * v + 6) for v in range(n_view)]
    return blocks


#: Solver evaluations before the preconditioner is rebuilt.
ROUND_EVALUATIONS = 20

#: Largest parameter count for the dense Cholesky preconditioner
#: (n^2 doubles: 4000 -> 128 MB).
DENSE_PRECONDITIONER_MAX = 4000


class _Preconditioner:
    """``x = x0 + P z`` with ``P = L^-T``: dense triangular factor, or sparse
    block-diagonal ``P`` (then ``J P`` stays a sparse matrix)."""

    def __init__(self, n, L=None, P_sparse=None):
        self.n, self.L, self.P_sparse = n, L, P_sparse

    def apply(self, z):
        if self.P_sparse is not None:
            return self.P_sparse @ z
        from scipy.linalg import solve_triangular

        return solve_triangular(self.L, z, trans="T", lower=True)

    def apply_transpose(self, y):
        if self.P_sparse is not None:
            return self.P_sparse.T @ y
        from scipy.linalg import solve_triangular

        return solve_triangular(self.L, y, lower=True)

    def right_multiply(self, J):
        """``J P`` (sparse) or a LinearOperator for it."""
        if self.P_sparse is not None:
            return (J @ self.P_sparse).tocsr()
        from scipy.sparse.linalg import LinearOperator

        Jt = J.T.tocsr()
        m = J.shape[0]

        def mv(v):
            return J @ self.apply(np.ravel(v))

        def rmv(u):
            return self.apply_transpose(Jt @ np.ravel(u))

        def mm(V):
            return J @ np.column_stack([self.apply(V[:, i]) for i in range(V.shape[1])])

        def rmm(U):
            W = Jt @ U
            return np.column_stack([self.apply_transpose(W[:, i]) for i in range(W.shape[1])])

        return LinearOperator((m, self.n), matvec=mv, rmatvec=rmv, matmat=mm, rmatmat=rmm,
                              dtype=np.float64)


def _preconditioner(J, blocks: list, n_params: int) -> _Preconditioner:
    JtJ = (J.T @ J).tocsr()
    if n_params <= DENSE_PRECONDITIONER_MAX:
        M = JtJ.toarray()
        d = np.diag(M).copy()
        d[d <= 0] = 1.0
        # Damping relative to each diagonal entry keeps the factor defined
        # when a direction is unobserved, without changing the solution.
        M[np.diag_indices_from(M)] = d * (1 + 1e-10) + 1e-12
        try:
            return _Preconditioner(n_params, L=np.linalg.cholesky(M))
        except np.linalg.LinAlgError:
            pass
    return _Preconditioner(n_params, P_sparse=_block_preconditioner(JtJ, blocks, n_params))


def _block_preconditioner(JtJ, blocks: list, n_params: int):
    """Sparse block-diagonal ``P`` with ``P_b = L_b^{-T}``, ``L_b L_b^T`` the
    (slightly damped) block ``b`` of ``J^T J``: ``(J P)^T (J P)`` then has
    identity diagonal blocks."""
    from scipy.sparse import coo_matrix

    rows, cols, vals = [], [], []
    for b in blocks:
        M = JtJ[b][:, b].toarray()
        scale = np.trace(M) / len(b)
        M += np.eye(len(b)) * (1e-9 * scale + 1e-12)
        try:
            Pb = np.linalg.inv(np.linalg.cholesky(M)).T
        except np.linalg.LinAlgError:  # a parameter no residual sees
            Pb = np.diag(1.0 / np.sqrt(np.maximum(np.diag(M), 1e-12)))
        r, c = np.meshgrid(b, b, indexing="ij")
        rows.append(r.ravel())
        cols.append(c.ravel())
        vals.append(Pb.ravel())
    return coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n_params, n_params)).tocsr()


def _columns(o: Observation, offsets, modes, view_offset) -> np.ndarray:
    """Parameter columns one observation depends on, in the order the
    Jacobian blocks are laid out in ``evaluate``."""
    pose, intr = offsets[o.camera]
    cols = []
    if pose is not None:
        cols.append(np.arange(pose, pose + 6))
    if intr is not None:
        cols.append(np.arange(intr, intr + _N_INTR[modes[o.camera]]))
    v0 = view_offset + 6 * o.view
    cols.append(np.arange(v0, v0 + 6))
    return np.concatenate(cols)
