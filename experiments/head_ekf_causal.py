"""A causal re-solve of the head's motion, beside the EKF, on the accuracy
experiment's sequence (``make experiments``; issue 9, docs/head_ekf.md).

At every frame k, the maximum a posteriori poses and structure of frames
0..k are re-solved from scratch (``scipy.optimize.least_squares``, warm
started from frame k-1's solution with a constant-velocity extrapolation),
and frame k's rotation is kept: the estimate of a filter that keeps no
linearization from earlier frames, the most probable poses given the
frames so far. It is not a bound on a filter's error: in this valley of
rotation against relief the most probable estimate is not the most
accurate one, and the EKF errs less than this re-solve in the first 20
frames. The cost:

* the reprojection errors over ``--sigma-px`` (default Δn/√3, the noise's
  true std);
* the motion prior, ``--prior``:

  - ``constant-velocity`` (default): the prior of ``hiatrack.sfm.smooth``
    (``--sigma-accel`` deg/frame², twice that in mm/frame²), and the
    first interframe step's prior, mean 0, std ``--init-velocity-std``
    (deg and mm per frame), the filter's initial velocity;
  - ``random-walk``: the identity EKF's own, every interframe step with
    mean 0 and std ``--sigma-rotation`` deg and ``--sigma-translation`` mm
    (the rotation centre's step);
* the structure prior of the filter: each first-frame feature's depth at
  the experiment's initial depth (1250 mm, the ear features 1300 mm, the
  fixed eye corner its true depth) with std ``--depth-std``, or at its
  true depth with ``--true-depths`` (the start on its first-frame ray);
  features first seen later start 60 mm in front of the head centre with
  no prior.

The sequence, start frame, fixed feature and gauge are those of
``experiments/head_ekf_accuracy.py``. Prints, per seed, the worst frame's
rotation error and where it falls, the RMS, and the worst frame before and
after frame 20 after the start, beside the EKF's on the same tracks
(``--ekf-model``, default ``identity``, with the accuracy experiment's
settings). About 15-30 s per seed.

Usage: python experiments/head_ekf_causal.py [--seeds N] [--depth-std MM]
           [--init-velocity-std DEG] [--sigma-accel DEG] [--true-depths]
           [--prior random-walk [--sigma-rotation DEG] [--sigma-translation MM]]
           [--sigma-px PX] [--ekf-model SETTING]

``--ekf-model`` takes any setting of ``head_ekf_accuracy.py`` (``identity``,
``velocity-rays-model``, ..., and any of them with ``-lag``: its lagged
poses, ``--lag 10``).

The identity EKF's priors (docs/head_ekf.md): ``--prior random-walk
--sigma-px 2 --depth-std 100``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
from head_ekf_accuracy import (  # noqa: E402
    CENTRE_DEPTH_MM,
    EAR_DEPTH_MM,
    EAR_FEATURES,
    FIXED,
    INIT_DEPTH_MM,
    MODELS,
    experiment_config,
    setting,
)

#: Frames after the start that the printout tells apart (the turn's start,
#: where the tracks cannot yet tell rotation from relief).
EARLY_FRAMES = 20


def _fit(uv, focal_px, centre, fixed, z_fixed, rv0, c0, P0, P_prior, P_std, sigma_px,
         sigma_accel, init_velocity_std, random_walk=None):
    """MAP of frames 0..K-1 (frame 0 held); returns (rotvecs, centres, points).

    ``random_walk = (deg, mm)``: the random-walk prior on every step instead
    of the constant-velocity one."""
    from scipy.optimize import least_squares
    from scipy.sparse import coo_matrix
    from scipy.spatial.transform import Rotation

    from hiatrack.sfm.smooth import motion_prior_residuals, motion_prior_sparsity

    T, N = uv.shape[:2]
    fidx, pidx = np.nonzero(np.all(np.isfinite(uv), axis=2))
    z = uv[fidx, pidx]
    n_pose = 6 * (T - 1)
    prior_rows = np.flatnonzero(np.all(np.isfinite(P_std), axis=1))

    def unpack(p):
        rv = np.vstack([rv0[:1], p[:n_pose].reshape(T - 1, 6)[:, :3]])
        c = np.vstack([centre, p[:n_pose].reshape(T - 1, 6)[:, 3:]])
        P = p[n_pose:].reshape(N, 3).copy()
        P[fixed, 2] = z_fixed
        return rv, c, P

    def residuals(p):
        rv, c, P = unpack(p)
        x = Rotation.from_rotvec(rv[fidx]).apply(P[pidx]) + c[fidx]
        parts = [((focal_px * x[:, :2] / x[:, 2:3] - z) / sigma_px).ravel(),
                 ((P[prior_rows] - P_prior[prior_rows]) / P_std[prior_rows]).ravel()]
        if random_walk is not None:
            steps = (Rotation.from_rotvec(rv[1:]) * Rotation.from_rotvec(rv[:-1]).inv())
            parts.append(np.column_stack([np.degrees(steps.as_rotvec()) / random_walk[0],
                                          (c[1:] - c[:-1]) / random_walk[1]]).ravel())
            return np.concatenate(parts)
        step = (Rotation.from_rotvec(rv[1]) * Rotation.from_rotvec(rv[0]).inv()).as_rotvec()
        parts.append(np.concatenate([np.degrees(step), c[1] - c[0]]) / init_velocity_std)
        if T >= 3:
            parts.append(motion_prior_residuals(rv, c, sigma_accel, 2 * sigma_accel).ravel())
        return np.concatenate(parts)

    # sparsity (conservative: whole poses)
    rows, cols = [], []
    r = 2 * np.arange(len(z))
    for d in range(2):
        keep = fidx > 0
        for j in range(6):
            rows.append(r[keep] + d)
            cols.append(6 * (fidx[keep] - 1) + j)
        for j in range(3):
            rows.append(r + d)
            cols.append(n_pose + 3 * pidx + j)
    base = 2 * len(z)
    for i, row in enumerate(prior_rows):
        rows.append(base + 3 * i + np.arange(3))
        cols.append(n_pose + 3 * row + np.arange(3))
    base += 3 * len(prior_rows)
    if random_walk is not None:
        # step k (rows base + 6 (k - 1) ..) depends on poses k - 1 and k
        for k in range(1, T):
            for frame in (k - 1, k):
                if frame > 0:
                    rows.append(base + 6 * (k - 1) + np.repeat(np.arange(6), 6))
                    cols.append(6 * (frame - 1) + np.tile(np.arange(6), 6))
        n_res = base + 6 * (T - 1)
    else:
        rows.append(base + np.repeat(np.arange(6), 6))
        cols.append(np.tile(np.arange(6), 6))
        base += 6
        motion_rows, motion_cols = motion_prior_sparsity(T, base)
        rows.append(motion_rows)
        cols.append(motion_cols)
        n_res = base + 6 * max(T - 2, 0)
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    sparsity = coo_matrix((np.ones(len(rows), np.int8), (rows, cols)),
                          shape=(n_res, n_pose + 3 * N)).tocsr()
    sparsity.data[:] = 1
    p0 = np.concatenate([np.column_stack([rv0[1:], c0[1:]]).ravel(), P0.ravel()])
    sol = least_squares(residuals, p0, jac_sparsity=sparsity, method="trf", x_scale="jac",
                        max_nfev=50)
    return unpack(sol.x)


def causal_errors(seq, start, sigma_px, depth_std, init_velocity_std, sigma_accel,
                  true_depths=False, random_walk=None):
    """(T,) rotation error (degrees) of the causal re-solve at each frame."""
    from scipy.spatial.transform import Rotation

    from hiatrack.geometry import rotation_angle_deg

    spec = seq.spec
    f = spec.focal_px
    uv = seq.uv[start:] - spec.principal_point
    T, N = uv.shape[:2]
    names = list(seq.feature_names)
    fixed = names.index(FIXED)
    depth_true = seq.depth()[start]
    R_true = seq.rotation[start:] @ seq.rotation[start].T
    seen0 = np.all(np.isfinite(uv[0]), axis=1)
    depth = np.full(N, INIT_DEPTH_MM)
    for name in EAR_FEATURES:
        depth[names.index(name)] = EAR_DEPTH_MM
    depth[fixed] = depth_true[fixed]
    if true_depths:
        depth = depth_true.copy()
    mean_uv = np.mean(uv[0][seen0], axis=0)
    cz = CENTRE_DEPTH_MM
    centre = np.array([mean_uv[0] * cz / f, mean_uv[1] * cz / f, cz])
    P = np.full((N, 3), np.nan)
    P[seen0] = np.column_stack([uv[0][seen0] / f, np.ones(seen0.sum())]) \
        * depth[seen0, None] - centre
    P_prior = P.copy()
    # a prior on the depth only: the first frame's image positions are in
    # the reprojection term already
    P_std = np.where(seen0[:, None], [1e6, 1e6, depth_std], np.nan)
    rv = np.zeros((1, 3))
    c = centre[None].copy()
    errors = np.zeros(T)
    for k in range(1, T):
        if k >= 2:  # constant-velocity extrapolation
            R1, R0 = Rotation.from_rotvec(rv[-1]), Rotation.from_rotvec(rv[-2])
            rv = np.vstack([rv, (R1 * R0.inv() * R1).as_rotvec()])
            c = np.vstack([c, 2 * c[-1] - c[-2]])
        else:
            rv, c = np.vstack([rv, rv[-1]]), np.vstack([c, c[-1]])
        new = np.all(np.isfinite(uv[k]), axis=1) & ~np.isfinite(P[:, 0])
        if new.any():
            ray = np.column_stack([uv[k][new] / f, np.ones(new.sum())]) * (c[k][2] - 60.0)
            P[new] = (ray - c[k]) @ Rotation.from_rotvec(rv[k]).as_matrix()
        have = np.flatnonzero(np.isfinite(P[:, 0]))
        rv, c, P_have = _fit(uv[:k + 1][:, have], f, centre, int(np.flatnonzero(have == fixed)[0]),
                             P[fixed, 2], rv, c, P[have], P_prior[have], P_std[have], sigma_px,
                             sigma_accel, init_velocity_std, random_walk)
        P[have] = P_have
        errors[k] = rotation_angle_deg(R_true[k][None],
                                       Rotation.from_rotvec(rv[k]).as_matrix()[None])[0]
    return errors


def ekf_errors(seq, start, model="identity"):
    """(T,) rotation error (degrees) of the EKF with ``model``'s settings of
    ``experiments/head_ekf_accuracy.py`` on the same tracks (its lagged
    poses for a ``-lag`` setting)."""
    from hiatrack.geometry import quaternion_to_matrix, rotation_angle_deg
    from hiatrack.sfm.ekf import run_filter

    res = run_filter(seq.uv[start:] - seq.spec.principal_point,
                     np.arange(start, seq.n_frames), experiment_config(seq, start, setting(model)))
    R_true = seq.rotation[start:] @ seq.rotation[start].T
    R = res.rotation_matrices() if res.lagged_rotation is None \
        else quaternion_to_matrix(res.lagged_rotation)
    err = rotation_angle_deg(R_true, R)
    return np.where(np.isfinite(res.beta), err, 180.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4, help="noise seeds 0..N-1")
    ap.add_argument("--noise", type=float, default=3.0, help="Δn, pixels")
    ap.add_argument("--depth-std", type=float, default=50.0, help="structure prior, mm")
    ap.add_argument("--init-velocity-std", type=float, default=2.0,
                    help="first step's prior std, deg and mm per frame")
    ap.add_argument("--sigma-accel", type=float, default=0.05,
                    help="constant-velocity prior, deg/frame^2 (twice that in mm)")
    ap.add_argument("--true-depths", action="store_true",
                    help="centre the structure prior on the true depths")
    ap.add_argument("--prior", choices=("constant-velocity", "random-walk"),
                    default="constant-velocity", help="motion prior")
    ap.add_argument("--sigma-rotation", type=float, default=1.0,
                    help="random-walk prior: std of a step, deg per frame")
    ap.add_argument("--sigma-translation", type=float, default=1.0,
                    help="random-walk prior: std of the centre's step, mm per frame")
    def ekf_setting(name):
        if setting(name) is None:
            raise argparse.ArgumentTypeError(f"unknown setting {name!r} (one of "
                                             f"{', '.join(MODELS)}, or one with -lag)")
        return name

    ap.add_argument("--ekf-model", type=ekf_setting, default="identity",
                    help="the EKF printed beside the re-solve (head_ekf_accuracy.py's settings)")
    ap.add_argument("--sigma-px", type=float, default=None,
                    help="measurement std, px (default Δn/sqrt(3), the noise's)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    import dataclasses

    from hiatrack.synth.head import HeadSequenceSpec, synthesize_head_sequence

    spec = HeadSequenceSpec(focal_px=1700.0, frames=91, noise_px=args.noise)
    sigma_px = args.sigma_px or max(args.noise, 0.3) / np.sqrt(3.0)
    random_walk = (args.sigma_rotation, args.sigma_translation) \
        if args.prior == "random-walk" else None
    motion = (f"random-walk prior {args.sigma_rotation:g} deg, {args.sigma_translation:g} mm "
              "per frame" if random_walk else
              f"initial velocity std {args.init_velocity_std:g}, acceleration std "
              f"{args.sigma_accel:g} deg/frame^2")
    print(f"causal re-solve, Δn {args.noise:g}, σ_px {sigma_px:.2f}, depth std "
          f"{args.depth_std:g} mm{' (true depths)' if args.true_depths else ''}, {motion}")
    worst = []
    for seed in range(args.seeds):
        seq = synthesize_head_sequence(dataclasses.replace(spec), np.random.default_rng(seed),
                                       outlines=False)
        err = causal_errors(seq, seq.frontal_frame, sigma_px, args.depth_std,
                            args.init_velocity_std, args.sigma_accel, args.true_depths,
                            random_walk)
        ekf = ekf_errors(seq, seq.frontal_frame, args.ekf_model)
        worst.append(err.max())
        e = EARLY_FRAMES
        print(f"seed {seed}: rotation error worst frame {err.max():6.2f} deg (frame "
              f"{int(err.argmax())} after the start), RMS {np.sqrt(np.mean(err ** 2)):5.2f} deg; "
              f"worst in frames 0-{e - 1} / {e}-: {err[:e].max():.2f} / {err[e:].max():.2f} "
              f"deg, the {args.ekf_model} EKF's {ekf[:e].max():.2f} / {ekf[e:].max():.2f} deg",
              flush=True)
    print(f"worst frame over seeds: {min(worst):.2f}-{max(worst):.2f} deg "
          f"(the issue's target: < 3)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
