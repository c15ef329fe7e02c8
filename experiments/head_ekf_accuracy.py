"""Head EKF accuracy on the synthetic head sequence (``make experiments``;
issue 9).

The synthetic sequence (``hiatrack synth head`` defaults: 760 x 484, f =
1700 px, the head turning from one profile to the other over 91 frames with
some nodding, tilting and drift, 24 features tracked while they face the
camera). As in §5.4 the filter starts at the frontal view (frame 45) and
runs to the profile; the fixed feature is an eye corner (``l_eye_outer``,
the one that stays visible to the profile) with its true depth, the two
features close to the ears start at 1300 mm, all others at 1250 mm
(the dissertation's 130 / 125 cm), the rotation centre at 1300 mm.

Two motion models, each with its settings of ``hiatrack head-ekf``:

* ``identity``: §5.2's identity-plus-noise dynamics (the default,
  ``--motion identity``: ``--sigma-rotation 1 --sigma-translation 1``);
* ``velocity``: constant velocity (``--motion velocity``:
  ``--sigma-rotation 0.5 --sigma-translation 0.5``, velocity noise 0.1 deg
  and 0.2 mm per frame, initial velocity std 0.3 deg and 1 mm per frame).

and each of them again with the ray-offset extension (``identity-rays``,
``velocity-rays``: ``--ray-offsets``, each feature's first image position
estimated too instead of taken as exact). And each of those four started
from the generic head model (``identity-model``, ..., ``velocity-rays-model``:
``--init-model``, the extension of :mod:`hiatrack.head.prior`): the generic
head warped to the exact frontal landmarks at Z0 = 1300 mm and scaled
about the camera to put the fixed feature at its depth, every feature
whose first-frame ray meets it at the model's depth (std 20 mm; the ear
features too), the rotation centre at the depth of the model's centre.
``--model-relief S`` scales the warped model's depths about its centre by
S first: a flatter or deeper generic model. ``--model-depth-std MM`` changes the
std. And ``velocity-rays-model-lag``: the last with fixed-lag smoothing
(``--lag 10``, :data:`LAG_FRAMES`; ``--lag L`` here changes it): the rotation
and head-centre columns of that setting are its lagged poses, each frame's
as the filter estimates it 10 frames later (still recursive), and its
structure is the filter's own (the lag does not change it).

All: ``--sigma-px 2 --iterations 3``, rigid structure. Prints per noise
level Δn, model and seed (every seed, none left out):

* the convergence frame: frames after the start from which on every
  feature's depth (``α + 1/β``) stays within 2 % of the truth (features
  measured in at least 5 frames), and the largest relative α error at the
  end (α of eq. 5.2, whose origin lies 1/β = 1700 mm from the camera);
* the largest residual as a fraction of the image extent (max(W, H));
* the rotation error per frame (max and RMS over the sequence, degrees) and
  the error of the head centre's position (max, % of its depth);
* the final structure error of the EKF and of a batch bundle adjustment
  (``scipy.optimize.least_squares``, from the EKF's estimate) of the same
  tracks, RMS over the features in 3-D and in depth, and their ratio
  ("n/a": the bundle adjustment is exact on noise-free tracks);
* the attachment points (§5.3): the generic head warped to the frontal
  landmarks, animated with the EKF's motion, matched to the outlines
  (noise Δn on the outlines too); their distance to the true head surface
  (median and 90th percentile, mm);
* the batch smoothing of the EKF's track (``--smooth``, its defaults;
  :mod:`hiatrack.sfm.smooth`): the rotation error per frame (max, RMS),
  the head centre's error (max, % of depth), the 3-D structure error and
  its ratio to the bundle adjustment's ("S ..." columns);
* the status message (a divergence or a wrong-solution lock is a status).

Then the acceptance lines of issue 9 for each model; the exit status is
that of :data:`JUDGED_MODEL` (``velocity-rays-model-lag``; when it is not
run, of the first model run), the others' lines, the CLI default
``identity`` among them, and the smoothed track's are printed as
"(extra)". ``--models`` also takes any setting's name with ``-lag``
appended (e.g. ``identity-lag``): that setting with ``--lag``. Then reference lines for
Δn = 3 (what the tracks can tell at all): the worst-frame rotation error
of the bundle adjustment, of ``cv2.solvePnP`` given the true structure,
and of the same filter started from the true structure (the features seen
in the first frame at their true depths, std 2 mm, the others left out),
and of that filter given the exact first-frame image positions too (what
eq. 5.2's noisy rays cost); and eq. 5.2's floor for the structure.
Noise-free tracks are the same for every seed: Δn = 0
runs seed 0 only.

Usage: python experiments/head_ekf_accuracy.py [--seeds N] [--first-seed K] [--noise 0,3]
           [--focal F] [--models identity,velocity,identity-rays,velocity-rays,...]
           [--no-attach] [--model-relief S] [--model-depth-std MM] [--lag L]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

#: ``hiatrack head-ekf`` settings of each motion model (the CLI defaults).
MODELS = {
    "identity": dict(motion_model="identity", sigma_px=2.0, sigma_rotation_deg=1.0,
                     sigma_translation_mm=1.0, iterations=3),
    "velocity": dict(motion_model="velocity", sigma_px=2.0, sigma_rotation_deg=0.5,
                     sigma_translation_mm=0.5, sigma_angular_velocity_deg=0.1,
                     sigma_velocity_mm=0.2, angular_velocity_std_deg=0.3,
                     velocity_std_mm=1.0, iterations=3),
}
# the same with the ray-offset extension (``--ray-offsets``)
MODELS.update({f"{name}-rays": dict(settings, ray_offsets=True)
               for name, settings in list(MODELS.items())})
#: Initial std (mm) of the depths taken from the warped generic model
#: (``--init-model``, its ``--model-depth-std`` default).
MODEL_DEPTH_STD_MM = 20.0
# each of them started from the warped generic model's depths (``--init-model``)
MODELS.update({f"{name}-model": dict(settings, init_model=True)
               for name, settings in list(MODELS.items())})
#: Lag (frames) of the fixed-lag setting (``--lag``, ``EkfConfig.lag_frames``).
LAG_FRAMES = 10
MODELS["velocity-rays-model-lag"] = dict(MODELS["velocity-rays-model"], lag_frames=LAG_FRAMES)


def setting(name, lag=LAG_FRAMES):
    """The settings of ``name``: one of :data:`MODELS`, or any of them with
    ``-lag`` appended (that setting with ``lag_frames = lag``); ``None`` for
    an unknown name."""
    if name in MODELS:
        return dict(MODELS[name], lag_frames=lag) if MODELS[name].get("lag_frames") \
            else MODELS[name]
    if name.endswith("-lag") and name[:-4] in MODELS:
        return dict(MODELS[name[:-4]], lag_frames=lag)
    return None


#: The setting whose acceptance lines set the exit status: the tool's most
#: accurate recursive setting (``--init-model MODEL --ray-offsets --motion
#: velocity --lag 10``). The others' lines, the CLI default ``identity``
#: (the dissertation's filter) among them, are printed as "(extra)".
JUDGED_MODEL = "velocity-rays-model-lag"
FIXED = "l_eye_outer"
EAR_FEATURES = ("mark_ear_r", "mark_ear_l")
#: Initial depths (mm): every feature, the ear features, the rotation centre.
INIT_DEPTH_MM, EAR_DEPTH_MM, CENTRE_DEPTH_MM = 1250.0, 1300.0, 1300.0
BA_EXACT_MM = 0.05
#: Initial depth std (mm) of the reference run started from the true structure.
TRUE_DEPTH_STD_MM = 2.0


def warped_model(seq, relief=1.0):
    """The generic head warped to the exact frontal landmarks of ``seq``
    (``hiatrack head-ekf warp`` at Z0 = the head's distance): a
    :class:`~hiatrack.head.shape.HeadMesh` in the frontal frame's camera
    frame; ``relief`` scales its depths about Z0 (a flatter or deeper
    generic model, for the sensitivity of ``--init-model``)."""
    from hiatrack.head.shape import HeadMesh, generic_head_mesh
    from hiatrack.head.warp import warp_to_frontal

    spec = seq.spec
    mesh = warp_to_frontal(generic_head_mesh(), seq.frontal_landmarks(), spec.focal_px,
                           spec.principal_point, spec.distance_mm).mesh
    if relief == 1.0:
        return mesh
    v = mesh.vertices.copy()
    v[:, 2] = spec.distance_mm + relief * (v[:, 2] - spec.distance_mm)
    return HeadMesh(v, mesh.faces, mesh.landmarks)


def experiment_config(seq, start, settings):
    """The filter's :class:`~hiatrack.sfm.ekf.EkfConfig` on ``seq`` from frame
    ``start``: the fixed feature at its true depth, the initial depths
    above, and one model's ``settings`` (:data:`MODELS`). With
    ``init_model`` (the ``-model`` settings, ``--init-model``; ``start`` must
    be the frontal frame) the features the warped model covers start at its
    depths (std ``model_depth_std``, default :data:`MODEL_DEPTH_STD_MM`) and
    the rotation centre at its
    centre, as :func:`hiatrack.head.prior.with_model_depths` sets them."""
    from hiatrack.head.prior import with_model_depths
    from hiatrack.sfm.ekf import EkfConfig

    settings = dict(settings)
    init_model = settings.pop("init_model", False)
    relief = settings.pop("model_relief", 1.0)
    model_std = settings.pop("model_depth_std", MODEL_DEPTH_STD_MM)
    names = list(seq.feature_names)
    fixed = names.index(FIXED)
    cfg = EkfConfig(focal_px=seq.spec.focal_px, fixed_feature=fixed,
                    fixed_depth_mm=float(seq.depth()[start][fixed]),
                    init_depth_mm=INIT_DEPTH_MM,
                    feature_depths_mm=tuple((names.index(n), EAR_DEPTH_MM)
                                            for n in EAR_FEATURES),
                    centre_depth_mm=None if init_model else CENTRE_DEPTH_MM, **settings)
    if init_model:
        if start != seq.frontal_frame:
            raise ValueError("the warped model is fitted to the frontal frame; start there")
        mesh = warped_model(seq, relief)
        # the model's depths win over the ear features' guess here
        cfg = dataclasses.replace(cfg, feature_depths_mm=())
        cfg, _ = with_model_depths(cfg, mesh.vertices, mesh.faces,
                                   seq.uv[start] - seq.spec.principal_point,
                                   model_std, seq.spec.distance_mm)
    return cfg


def attachment_accuracy(seq, start, res):
    """Median and 90th percentile distance (mm) of the attachment points
    to the true head surface."""
    from scipy.spatial import cKDTree

    from hiatrack.head.attach import attachment_points
    from hiatrack.head.shape import HeadMesh, head_mesh

    spec = seq.spec
    R_est, t_est = res.rotation_matrices(), res.translation
    ok = np.all(np.isfinite(t_est), axis=1)
    warped = warped_model(seq)
    # the warped model is in the camera frame of the frontal (= first) frame
    head = HeadMesh((warped.vertices - t_est[0]) @ R_est[0], warped.faces, warped.landmarks)
    outlines = list(seq.outlines[start:])
    att = attachment_points(head, R_est[ok], t_est[ok],
                            [o for o, k in zip(outlines, ok) if k], spec.focal_px,
                            spec.principal_point)
    if not len(att.points_head):
        return float("nan"), float("nan")
    x_cam0 = att.points_head @ R_est[0].T + t_est[0]
    x_true = (x_cam0 - seq.translation[start]) @ seq.rotation[start]
    dense = head_mesh(spec.shape, 240, 360).vertices
    d, _ = cKDTree(dense).query(x_true)
    return float(np.median(d)), float(np.percentile(d, 90))


def pnp_rotation_max(seq, start, min_features=6):
    """Worst per-frame rotation error (degrees) of ``cv2.solvePnP`` on the
    noisy tracks given the *true* 3-D structure, started from the true pose
    (frames ``start`` on with at least ``min_features`` features): a
    reference for what one frame's tracks can tell at all."""
    import cv2

    from hiatrack.geometry import rotation_angle_deg

    worst = 0.0
    for t in range(start, seq.n_frames):
        seen = np.all(np.isfinite(seq.uv[t]), axis=1)
        if seen.sum() < min_features:
            continue
        # Levenberg-Marquardt from the true pose: the least-squares pose in
        # the right basin
        rvec0 = cv2.Rodrigues(seq.rotation[t])[0]
        tvec0 = seq.translation[t].reshape(3, 1).copy()
        ok, rvec, _ = cv2.solvePnP(seq.points_head[seen], seq.uv[t][seen], seq.spec.K, None,
                                   rvec0, tvec0, useExtrinsicGuess=True,
                                   flags=cv2.SOLVEPNP_ITERATIVE)
        if ok:
            R = cv2.Rodrigues(rvec)[0]
            worst = max(worst, float(rotation_angle_deg(seq.rotation[t][None], R[None])[0]))
    return worst


def evaluate(seq, start, settings, attach=True):
    from hiatrack.geometry import rotation_angle_deg
    from hiatrack.sfm.bundle import bundle_adjust
    from hiatrack.sfm.ekf import run_filter
    from hiatrack.sfm.smooth import SmoothConfig, smooth_track

    spec = seq.spec
    pp = spec.principal_point
    uv = seq.uv[start:]
    depth_true = seq.depth()[start]
    names = list(seq.feature_names)
    fixed = names.index(FIXED)
    cfg = experiment_config(seq, start, settings)
    res = run_filter(uv - pp, np.arange(start, seq.n_frames), cfg)
    # Reference: the same filter started from the true structure (the
    # features seen in the first frame at their true depths, std
    # TRUE_DEPTH_STD_MM; features first seen later left out): what the
    # motion estimate is worth without the structure to learn.
    first = np.all(np.isfinite(uv[0]), axis=1)
    known = dataclasses.replace(cfg, alpha_std_mm=TRUE_DEPTH_STD_MM, feature_depth_stds_mm=(),
                                lag_frames=0,
                                feature_depths_mm=tuple(
        (i, float(depth_true[i])) for i in np.flatnonzero(first) if i != fixed))
    uv_first = np.where(first[None, :, None], uv, np.nan)
    res_known = run_filter(uv_first - pp, np.arange(start, seq.n_frames), known)
    # ... and also given the exact first-frame image positions (eq. 5.2's
    # rays without the first frame's noise)
    uv_first[0] = np.where(first[:, None], seq.uv_true[start], np.nan)
    res_exact = run_filter(uv_first - pp, np.arange(start, seq.n_frames), known)
    n_seen = np.sum(np.all(np.isfinite(uv), axis=2), axis=0)
    judged = (res.anchor_frame == 0) & (n_seen >= 5)
    ok = np.isfinite(res.beta)
    rel = np.abs(res.depth[:, judged] - depth_true[judged]) / depth_true[judged]
    inside = np.all(rel < 0.02, axis=1) & ok
    bad = np.flatnonzero(~inside)
    conv = 0 if not len(bad) else int(bad[-1] + 1)
    last = int(np.flatnonzero(ok)[-1])
    alpha_true = depth_true - 1.0 / res.beta[last]
    alpha_rel = np.max(np.abs(res.alpha[last, judged] - alpha_true[judged])
                       / np.abs(alpha_true[judged]))
    extent = float(max(spec.size))
    resid = np.nanmax(res.residual_px[1:]) / extent
    R_true = seq.rotation[start:] @ seq.rotation[start].T
    R_est = res.rotation_matrices()
    # the poses judged: the filter's, or its fixed-lag ones (``--lag``)
    if cfg.lag_frames:
        from hiatrack.geometry import quaternion_to_matrix

        R_pose, t_pose = quaternion_to_matrix(res.lagged_rotation), res.lagged_translation
    else:
        R_pose, t_pose = R_est, res.translation
    rot = rotation_angle_deg(R_true, R_pose)
    rot = np.where(ok, rot, 180.0)  # a diverged frame counts as lost
    rot_known, rot_exact = (
        np.where(np.isfinite(r.beta), rotation_angle_deg(R_true, r.rotation_matrices()), 180.0)
        for r in (res_known, res_exact))
    c0 = seq.translation[start]
    c_est = np.einsum("tij,j->ti", R_pose, c0 - res.centre_camera) + t_pose
    c_true = seq.translation[start:]
    trans = np.linalg.norm(c_est - c_true, axis=1) / c_true[:, 2]
    trans = np.where(ok, trans, np.inf)
    P_true = seq.points_head @ seq.rotation[start].T + seq.translation[start]
    P_ekf = res.points_head + res.centre_camera
    out = dict(conv=conv, alpha_rel=alpha_rel, resid=resid, rot_max=float(rot.max()),
               rot_rms=float(np.sqrt(np.mean(rot ** 2))), trans_max=float(trans.max()),
               known_rot_max=float(rot_known.max()), exact_rot_max=float(rot_exact.max()),
               status=res.message,
               diverged=res.diverged)
    if res.diverged:
        out.update(ekf3d=np.nan, ba3d=np.nan, ekfz=np.nan, baz=np.nan, floor3d=np.nan,
                   sm_rot_max=np.nan, sm_rot_rms=np.nan, sm_trans_max=np.nan, sm3d=np.nan,
                   ba_rot_max=np.nan, pnp_rot_max=np.nan, att_med=np.nan, att_p90=np.nan)
        return out
    t_first = res.translation - np.einsum("tij,j->ti", R_est, res.centre_camera)
    ba = bundle_adjust(uv, spec.focal_px, pp, fixed, R_est, t_first, P_ekf)
    # the batch smoothing of the EKF's track (``--smooth``, its defaults)
    sm = smooth_track(uv - pp, spec.focal_px, fixed, res.rotation, res.translation,
                      res.points_head, SmoothConfig(sigma_px=cfg.sigma_px))
    R_sm = sm.rotation_matrices()
    rot_sm = rotation_angle_deg(R_true, R_sm)
    c_sm = np.einsum("tij,j->ti", R_sm, c0 - res.centre_camera) + sm.translation
    trans_sm = np.linalg.norm(c_sm - c_true, axis=1) / c_true[:, 2]
    use = judged & np.all(np.isfinite(ba.points), axis=1) & sm.refined

    def rms(P, depth_only=False):
        d = (P - P_true)[use]
        return float(np.sqrt(np.mean(d[:, 2] ** 2 if depth_only else np.sum(d ** 2, axis=1))))

    # eq. 5.2's floor: every point on the ray of its (noisy) first-frame
    # image position, at its true depth
    P_ray = np.column_stack([uv[0] - pp, np.full(len(uv[0]), spec.focal_px)]) \
        * (P_true[:, 2] / spec.focal_px)[:, None]
    out.update(sm_rot_max=float(rot_sm.max()), sm_rot_rms=float(np.sqrt(np.mean(rot_sm ** 2))),
               sm_trans_max=float(trans_sm.max()), sm3d=rms(sm.points_head + res.centre_camera))
    out.update(ekf3d=rms(P_ekf), ba3d=rms(ba.points), ekfz=rms(P_ekf, True),
               baz=rms(ba.points, True), floor3d=rms(P_ray),
               ba_rot_max=float(rotation_angle_deg(R_true, ba.rotation).max()),
               pnp_rot_max=pnp_rotation_max(seq, start))
    out["att_med"], out["att_p90"] = attachment_accuracy(seq, start, res) if attach \
        else (np.nan, np.nan)
    return out


def _ratio(a, b):
    if not np.isfinite(a) or not np.isfinite(b):
        return "    -"
    return "  n/a" if b < BA_EXACT_MM else f"{a / b:5.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4,
                    help="number of noise seeds, from --first-seed (all printed)")
    ap.add_argument("--first-seed", type=int, default=0,
                    help="start the seeds here instead (e.g. 10 with --seeds 10: seeds 10..19, "
                         "held out from the settings' choice)")
    ap.add_argument("--noise", default="0,3", help="Δn values, pixels")
    ap.add_argument("--focal", type=float, default=1700.0, help="focal length, pixels")
    ap.add_argument("--models", default=",".join(MODELS),
                    help=f"motion models ({', '.join(MODELS)})")
    ap.add_argument("--no-attach", action="store_true", help="skip the attachment points")
    ap.add_argument("--model-relief", type=float, default=1.0,
                    help="the -model settings: scale the warped model's depths about its "
                         "centre by this (sensitivity to a flatter or deeper generic model)")
    ap.add_argument("--model-depth-std", type=float, default=MODEL_DEPTH_STD_MM,
                    help="the -model settings: initial std of the model's depths, mm "
                         "(--model-depth-std of hiatrack head-ekf)")
    ap.add_argument("--lag", type=int, default=LAG_FRAMES,
                    help="the -lag setting: its lag, frames (--lag of hiatrack head-ekf)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from hiatrack.synth.head import HeadSequenceSpec, synthesize_head_sequence

    models = [m.strip() for m in args.models.split(",")]
    if args.lag < 1:
        ap.error("--lag must be at least 1")
    unknown = [m for m in models if setting(m) is None]
    if unknown:
        ap.error(f"unknown model(s) {unknown}")
    for m in models:
        MODELS[m] = setting(m, args.lag)
    if not args.model_relief > 0 or not args.model_depth_std > 0:
        ap.error("--model-relief and --model-depth-std must be positive")
    for name in [m for m in MODELS if MODELS[m].get("init_model")]:
        MODELS[name] = dict(MODELS[name], model_relief=args.model_relief,
                            model_depth_std=args.model_depth_std)
    spec0 = HeadSequenceSpec(focal_px=args.focal, frames=91)
    print(f"synthetic head, {spec0.size[0]}x{spec0.size[1]}, f {spec0.focal_px:g} px, "
          f"{spec0.frames} frames, yaw {spec0.yaw_start_deg:g}..{spec0.yaw_end_deg:g} deg, "
          f"start at the frontal frame, fixed feature {FIXED}, "
          f"seeds {args.first_seed}..{args.first_seed + args.seeds - 1}"
          + (f", model relief x{args.model_relief:g}" if args.model_relief != 1.0 else "")
          + (f", model depth std {args.model_depth_std:g} mm"
             if args.model_depth_std != MODEL_DEPTH_STD_MM else "")
          + (f", lag {args.lag}" if args.lag != LAG_FRAMES else ""))
    print(f"{'Δn':>3} {'model':>23} {'seed':>4} {'conv':>4} {'α err%':>6} {'resid%':>6} "
          f"{'rot max':>7} {'rot rms':>7} {'t max%':>6} {'EKF 3D':>6} {'BA 3D':>6} "
          f"{'ratio':>5} {'EKF z':>6} {'BA z':>6} {'ratio':>5} {'att med':>7} {'att p90':>7}"
          f" {'BA rot':>6} {'PnP rot':>7} {'floor':>5} {'S rot':>5} {'S rms':>5} {'S t%':>5}"
          f" {'S 3D':>5} {'ratio':>5}  status")
    rows = {}
    for dn in (float(v) for v in args.noise.split(",")):
        seqs = [synthesize_head_sequence(
            dataclasses.replace(spec0, noise_px=dn, outline_noise_px=dn),
            np.random.default_rng(seed), outlines=not args.no_attach)
            for seed in range(args.first_seed, args.first_seed + (args.seeds if dn > 0 else 1))]
        for model in models:
            rows[dn, model] = []
            for seed, seq in enumerate(seqs, start=args.first_seed):
                r = evaluate(seq, seq.frontal_frame, MODELS[model], not args.no_attach)
                rows[dn, model].append(r)
                print(f"{dn:3g} {model:>23} {seed:4d} {r['conv']:4d} "
                      f"{100 * r['alpha_rel']:6.2f} {100 * r['resid']:6.3f} "
                      f"{r['rot_max']:7.2f} {r['rot_rms']:7.2f} {100 * r['trans_max']:6.2f} "
                      f"{r['ekf3d']:6.2f} {r['ba3d']:6.2f} {_ratio(r['ekf3d'], r['ba3d'])} "
                      f"{r['ekfz']:6.2f} {r['baz']:6.2f} {_ratio(r['ekfz'], r['baz'])} "
                      f"{r['att_med']:7.2f} {r['att_p90']:7.2f} {r['ba_rot_max']:6.2f} "
                      f"{r['pnp_rot_max']:7.2f} {r['floor3d']:5.2f} {r['sm_rot_max']:5.2f} "
                      f"{r['sm_rot_rms']:5.2f} {100 * r['sm_trans_max']:5.2f} {r['sm3d']:5.2f} "
                      f"{_ratio(r['sm3d'], r['ba3d'])}  {r['status']}", flush=True)
    print()
    ok = True
    judged_model = JUDGED_MODEL if JUDGED_MODEL in models else models[0]
    print(f"acceptance judged on {judged_model}")

    def verdict(name, value, limit, fmt, unit="", judged=True):
        nonlocal ok
        passed = value < limit
        judged = judged and model == judged_model
        ok &= passed or not judged
        print(f"{'acceptance' if judged else '  (extra)'} {name}: {value:{fmt}}{unit} "
              f"(< {limit:g}{unit}): {'PASS' if passed else 'FAIL'}")

    for model in models:
        print(f"motion model {model}:")
        r0 = rows.get((0.0, model))
        if r0:
            verdict("Δn=0 convergence frame (every depth within 2 %), worst seed",
                    max(r["conv"] for r in r0), 15.5, "d")
            verdict("Δn=0 residual, % of the image extent, worst seed",
                    max(100 * r["resid"] for r in r0), 0.4, ".3f", " %")
        r3 = rows.get((3.0, model))
        if r3:
            verdict("Δn=3 rotation error, every frame (max over the sequence), worst seed",
                    max(r["rot_max"] for r in r3), 3.0, ".2f", " deg")
            verdict("Δn=3 rotation error, RMS over the sequence, worst seed",
                    max(r["rot_rms"] for r in r3), 3.0, ".2f", " deg", judged=False)
            verdict("Δn=3 head-centre translation error, % of depth, worst seed",
                    max(100 * r["trans_max"] for r in r3), 2.0, ".2f", " %")
            ratios = [r["ekf3d"] / r["ba3d"] for r in r3]
            verdict("Δn=3 EKF / bundle adjustment final 3-D structure error, worst seed",
                    float(np.max(ratios)), 1.5, ".2f", "x")
            verdict("Δn=3 the same, mean over seeds", float(np.mean(ratios)), 1.5, ".2f",
                    "x", judged=False)
            verdict("Δn=3 the same in depth only, worst seed",
                    float(np.max([r["ekfz"] / r["baz"] for r in r3])), 1.5, ".2f", "x",
                    judged=False)
        if r3:
            print("  (extra, --smooth) Δn=3 the batch smoothing of this track: rotation error "
                  f"every frame {np.nanmax([r['sm_rot_max'] for r in r3]):.2f} deg, RMS "
                  f"{np.nanmax([r['sm_rot_rms'] for r in r3]):.2f} deg, head centre "
                  f"{np.nanmax([100 * r['sm_trans_max'] for r in r3]):.2f} %, 3-D structure "
                  f"{np.nanmax([r['sm3d'] / r['ba3d'] for r in r3]):.2f}x the bundle "
                  "adjustment's (worst seed; a diverged filter is not smoothed)")
        if r0:
            print("  (extra, --smooth) Δn=0 the same: rotation error every frame "
                  f"{np.nanmax([r['sm_rot_max'] for r in r0]):.2f} deg")
        if r3 and model in ("identity", "velocity"):
            print("  (reference) Δn=3 worst-frame rotation error of the bundle adjustment: "
                  f"{np.nanmax([r['ba_rot_max'] for r in r3]):.2f} deg; of cv2.solvePnP "
                  "given the true structure: "
                  f"{np.nanmax([r['pnp_rot_max'] for r in r3]):.2f} deg (worst seed)")
            print("  (reference) Δn=3 worst-frame rotation error of the EKF started from the "
                  f"true structure (depth std {TRUE_DEPTH_STD_MM:g} mm), per seed: "
                  + " ".join(f"{r['known_rot_max']:.2f}" for r in r3) + " deg; the same "
                  "given the exact first-frame image positions too: "
                  + " ".join(f"{r['exact_rot_max']:.2f}" for r in r3) + " deg")
            print("  (reference) Δn=3 eq. 5.2's floor, points on their noisy first-frame "
                  "rays at the true depths, 3-D RMS / bundle adjustment's: "
                  f"{np.nanmax([r['floor3d'] / r['ba3d'] for r in r3]):.2f}x (worst seed)")
        for dn in (0.0, 3.0):
            rr = rows.get((dn, model))
            if rr and not args.no_attach:
                print(f"  (extra) Δn={dn:g} attachment points to the true surface: median "
                      f"{np.nanmax([r['att_med'] for r in rr]):.2f} mm, 90th percentile "
                      f"{np.nanmax([r['att_p90'] for r in rr]):.2f} mm (worst seed)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
