"""Whole-rig calibration from board detections (dissertation §3.7).

1. Starting intrinsics per camera from its ``intrinsics/`` views, or from
   its ``extrinsics/`` views when it has none (:mod:`.intrinsics`).
2. Board pose in every camera and frame (PnP), and for every pair of
   cameras that saw the board at the same instants a relative pose,
   refined by a two-camera bundle adjustment (:mod:`.graph`).
3. The camera graph: all cameras must be connected; each camera is chained
   to the reference camera along its best chain; cameras reachable along a
   second chain get the deviations of eq. 3.25–3.27, computed from the
   pairwise estimates *before* the joint refinement, as the dissertation did.
4. Joint bundle adjustment of all intrinsics, camera poses and board poses
   (:mod:`.bundle`), the reference camera held fixed.
5. World frame: the reference camera's, or the board lying on the floor in
   a chosen frame (x along the board's columns, y against its rows, +Z up
   out of the printed side, origin at corner 0, z = 0 on the floor).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from hiatrack.calibration.board import Board
from hiatrack.calibration.bundle import (
    BundleResult,
    Observation,
    bundle_adjust,
    reprojection_residuals,
    rms_of,
)
from hiatrack.calibration.detect import MIN_CORNERS
from hiatrack.calibration.graph import (
    ChainDeviation,
    PairEstimate,
    best_chain,
    chain_deviation,
    chain_edges,
    chain_transform,
    connected_groups,
    pair_key,
)
from hiatrack.calibration.intrinsics import estimate_board_pose, estimate_intrinsics
from hiatrack.errors import HiatrackError
from hiatrack.geometry import compose, invert
from hiatrack.rig import CameraRig

log = logging.getLogger(__name__)

#: Floor frame relative to the board frame (``--floor-frame``): x along the
#: board's columns, y against its rows, z out of the printed side (up).
R_FLOOR_TO_BOARD = np.diag([1.0, -1.0, -1.0])
R_FLOOR_TO_BOARD.setflags(write=False)

#: ``--no-distortion`` maps to ``pinhole``.
INTRINSICS_MODELS = ("full", "fix_k3", "pinhole")


@dataclass(frozen=True, eq=False)
class CaptureDetections:
    """Everything the detector found in a capture.

    Attributes
    ----------
    cameras : tuple of str
        Camera names, in natural name order.
    image_sizes : dict of str to (int, int)
        Width and height of each camera's images.
    intrinsics : dict of str to list of (str, BoardDetection)
        Per camera, (file name, detection) of its intrinsics images in which
        the board was found.
    extrinsics : dict of str to dict of str to BoardDetection
        Per synchronized frame (file stem), the cameras that found the board.
    frame_order : tuple of str
        Extrinsics frames in natural order (also those without detections).
    images : dict of str to int
        Images looked at per camera (for error messages).
    frame_files : dict of str to str
        File name of each extrinsics frame (of the first camera holding it),
        which names the world of ``--floor-frame``.
    """

    cameras: tuple
    image_sizes: dict
    intrinsics: dict
    extrinsics: dict
    frame_order: tuple
    images: dict = field(default_factory=dict)
    frame_files: dict = field(default_factory=dict)


@dataclass(frozen=True)
class CalibrationConfig:
    """Options of :func:`calibrate_rig`.

    Attributes
    ----------
    intrinsics_model : {"full", "fix_k3", "pinhole"}
        ``full``: fx, fy, cx, cy and k1, k2, p1, p2, k3; ``fix_k3``: k3 = 0;
        ``pinhole``: one focal length and the principal point, no distortion
        (the dissertation's model, ``--no-distortion``).
    reference : str or None
        Reference camera; None: the first in name order.
    floor_frame : str or None
        Extrinsics frame (file name or stem) with the board on the floor.
    loss : {"linear", "huber", "soft_l1", "cauchy"}
        Robust loss of the bundle adjustment.
    loss_scale_px : float
        Where the robust loss bends, px.
    min_shared_corners : int
        Fewest corners two cameras must share in a frame for the frame to
        link them.
    max_evaluations : int
        Solver evaluation limit of the joint bundle adjustment.
    """

    intrinsics_model: str = "full"
    reference: str | None = None
    floor_frame: str | None = None
    loss: str = "huber"
    loss_scale_px: float = 1.0
    min_shared_corners: int = MIN_CORNERS
    max_evaluations: int = 200

    def __post_init__(self):
        from hiatrack.calibration.bundle import LOSSES

        if self.intrinsics_model not in INTRINSICS_MODELS:
            raise HiatrackError(f"intrinsics_model must be one of {INTRINSICS_MODELS}, "
                                f"got {self.intrinsics_model!r}")
        if self.loss not in LOSSES:
            raise HiatrackError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if not self.loss_scale_px > 0:
            raise HiatrackError(f"loss_scale_px must be positive, got {self.loss_scale_px!r}")
        if self.max_evaluations < 1:
            raise HiatrackError(f"max_evaluations must be >= 1, got {self.max_evaluations!r}")
        if self.min_shared_corners < 4:
            raise HiatrackError(f"min_shared_corners must be >= 4 (a homography), got "
                                f"{self.min_shared_corners!r}")


@dataclass(frozen=True)
class CameraStats:
    """Per-camera figures of the report."""

    rms_px: float
    views: int
    intrinsics_views: int
    extrinsics_views: int
    corners: int
    intrinsics_source: str
    initial_rms_px: float


@dataclass(frozen=True)
class PairStats:
    """Per-pair figures of the report."""

    cameras: tuple
    shared_frames: int
    shared_corners: int
    rms_px: float
    pairwise_rms_px: float


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Outcome of :func:`calibrate_rig`.

    Attributes
    ----------
    rig : CameraRig
        Calibrated cameras, in name order, in the chosen world frame.
    reference : str
    chains : dict of str to tuple of str
        Chain of pairs that gave each camera its starting pose.
    deviations : list of ChainDeviation
        Eq. 3.25–3.27 for every camera reachable along two chains (sharing
        no pair where possible, see :func:`second_chain`).
    cameras : dict of str to CameraStats
    pairs : list of PairStats
    rms_px : float
        Final RMS reprojection error over all corners.
    initial_rms_px : float
        The same with the chained starting values, before refinement.
    frames : dict of str to list of str
        Per extrinsics frame, the cameras that saw the board.
    view_poses_world : dict of str to (ndarray, ndarray)
        Board -> world pose of every view (``"extrinsics/<frame>"`` or
        ``"intrinsics/<camera>/<file>"``), in the result's world frame.
    bundle : BundleResult
    converged : bool
        False when the solver stopped on its evaluation limit.
    """

    rig: CameraRig
    reference: str
    chains: dict
    deviations: list
    cameras: dict
    pairs: list
    rms_px: float
    initial_rms_px: float
    frames: dict
    view_poses_world: dict
    bundle: BundleResult
    converged: bool
    pair_estimates: dict = field(default_factory=dict)


def calibrate_rig(detections: CaptureDetections, board: Board,
                  config: CalibrationConfig = CalibrationConfig()) -> CalibrationResult:
    """Calibrate every camera of a capture, intrinsics and extrinsics.

    Parameters
    ----------
    detections : CaptureDetections
    board : Board
    config : CalibrationConfig

    Returns
    -------
    CalibrationResult

    Raises
    ------
    HiatrackError
        A camera in which the board was never found (named); cameras not
        connected by shared frames (the groups named); an unknown reference
        camera or floor frame.
    """
    names = list(detections.cameras)
    if not names:
        raise HiatrackError("the capture holds no cameras")
    frames = {k: {c: d for c, d in v.items() if len(d) >= MIN_CORNERS}
              for k, v in detections.extrinsics.items()}
    reference = config.reference or names[0]
    if reference not in names:
        raise HiatrackError(f"reference camera {reference!r} is not in the capture; cameras are: "
                            f"{', '.join(names)}")

    # 1. starting intrinsics
    estimates = {}
    for name in names:
        intr = [d for _, d in detections.intrinsics.get(name, []) if len(d) >= MIN_CORNERS]
        extr = [frames[k][name] for k in detections.frame_order if name in frames.get(k, {})]
        if not intr and not extr:
            n = detections.images.get(name)
            seen = f" in any of its {n} images" if n is not None else ""
            raise HiatrackError(f"camera {name}: the board was not detected{seen}")
        src = "intrinsics" if intr else "extrinsics"
        est = estimate_intrinsics(name, intr or extr, board, detections.image_sizes[name],
                                  model=config.intrinsics_model)
        if est.constrained:
            log.warning("camera %s: only %d board view(s) for its intrinsics; principal point "
                        "held at the image centre to start with", name, est.views)
        estimates[name] = (est, src)
    cams0 = {n: estimates[n][0].camera for n in names}

    # 2. board pose per camera and frame, then pairs
    poses = {}
    for key in detections.frame_order:
        for name, det in list(frames.get(key, {}).items()):
            pose = estimate_board_pose(det, cams0[name], board)
            if pose is None:
                log.warning("camera %s, frame %s: no board pose fits the detection; view dropped",
                            name, key)
                del frames[key][name]
                continue
            poses[(name, key)] = pose
    pairs = _pair_estimates(names, frames, detections.frame_order, poses, cams0, board, config)

    # 3. graph, chains, deviations
    groups = connected_groups(names, pairs)
    if len(groups) > 1:
        desc = " | ".join("{" + ", ".join(g) + "}" for g in groups)
        raise HiatrackError(
            "cameras are not all connected by frames in which two of them see the board: "
            f"{desc}; add extrinsics frames that a camera of each group sees at the same time")
    chains = {reference: (reference,)}
    deviations: list[ChainDeviation] = []
    cam_R = {reference: np.eye(3)}
    cam_t = {reference: np.zeros(3)}
    for name in names:
        if name == reference:
            continue
        chain = best_chain(pairs, reference, name)
        chains[name] = tuple(chain)
        cam_R[name], cam_t[name] = chain_transform(pairs, chain)
        other = second_chain(pairs, reference, name, chain)
        if other is not None:
            deviations.append(chain_deviation(pairs, name, chain, other))

    # 4. joint bundle adjustment
    cameras = [cams0[n].with_pose(cam_R[n], cam_t[n]) for n in names]
    index = {n: i for i, n in enumerate(names)}
    view_keys, view_R, view_t, observations = [], [], [], []
    for name in names:
        for fname, det in detections.intrinsics.get(name, []):
            if len(det) < MIN_CORNERS:
                continue
            pose = estimate_board_pose(det, cams0[name], board)
            if pose is None:
                log.warning("camera %s, %s: no board pose fits the detection; view dropped",
                            name, fname)
                continue
            R_bc, t_bc, _ = pose
            R_bw, t_bw = compose(*invert(cam_R[name], cam_t[name]), R_bc, t_bc)
            observations.append(Observation(index[name], len(view_keys), det.ids, det.corners_px))
            view_keys.append(f"intrinsics/{name}/{fname}")
            view_R.append(R_bw)
            view_t.append(t_bw)
    for key in detections.frame_order:
        seen = frames.get(key, {})
        if not seen:
            continue
        best = max(seen, key=lambda n: (len(seen[n]), -index[n]))
        R_bc, t_bc, _ = poses[(best, key)]
        R_bw, t_bw = compose(*invert(cam_R[best], cam_t[best]), R_bc, t_bc)
        v = len(view_keys)
        view_keys.append(f"extrinsics/{key}")
        view_R.append(R_bw)
        view_t.append(t_bw)
        for name in sorted(seen, key=index.get):
            det = seen[name]
            observations.append(Observation(index[name], v, det.ids, det.corners_px))
    view_R, view_t = np.array(view_R), np.array(view_t)
    initial = reprojection_residuals(cameras, view_R, view_t, observations, board.object_points)
    mode = config.intrinsics_model
    result = bundle_adjust(cameras, view_R, view_t, observations, board.object_points,
                           intrinsics=mode, fixed_poses={index[reference]}, loss=config.loss,
                           loss_scale_px=config.loss_scale_px,
                           max_evaluations=config.max_evaluations)
    if not result.success:
        log.warning("bundle adjustment stopped before converging: %s", result.message)

    # 5. world frame
    out_cams = result.cameras
    view_R_w, view_t_w = result.view_R, result.view_t
    world = reference
    if config.floor_frame is not None:
        key = _find_frame(config.floor_frame, detections.frame_order)
        vkey = f"extrinsics/{key}"
        if vkey not in view_keys:
            raise HiatrackError(f"floor frame {config.floor_frame!r}: no camera detected the board "
                                "in it")
        v = view_keys.index(vkey)
        R_fw = result.view_R[v] @ R_FLOOR_TO_BOARD
        t_fw = result.view_t[v]
        out_cams = [c.with_pose(*compose(c.R, c.t, R_fw, t_fw)) for c in out_cams]
        R_wf, t_wf = invert(R_fw, t_fw)
        view_R_w, view_t_w = compose(R_wf, t_wf, result.view_R, result.view_t)
        world = f"floor:{detections.frame_files.get(key, key)}"  # FORMATS: the file name
    rig = CameraRig(tuple(out_cams), world=world)

    # statistics
    cam_stats = {}
    for name in names:
        i = index[name]
        mask = [o.camera == i for o in observations]
        n_intr = sum(1 for o in observations
                     if o.camera == i and view_keys[o.view].startswith("intrinsics/"))
        cam_stats[name] = CameraStats(
            rms_px=result.rms(mask),
            views=int(sum(mask)),
            intrinsics_views=n_intr,
            extrinsics_views=int(sum(mask)) - n_intr,
            corners=int(sum(len(o.ids) for o, m in zip(observations, mask) if m)),
            intrinsics_source=estimates[name][1],
            initial_rms_px=rms_of(initial, mask),
        )
    pair_stats = []
    for (a, b), p in sorted(pairs.items(), key=lambda kv: (index[kv[0][0]], index[kv[0][1]])):
        shared = {f"extrinsics/{k}" for k in p.frames}
        mask = [o.camera in (index[a], index[b]) and view_keys[o.view] in shared
                for o in observations]
        pair_stats.append(PairStats((p.a, p.b), len(p.frames), p.corners, result.rms(mask),
                                    p.rms_px))
    return CalibrationResult(
        rig=rig,
        reference=reference,
        chains=chains,
        deviations=deviations,
        cameras=cam_stats,
        pairs=pair_stats,
        rms_px=result.rms(),
        initial_rms_px=rms_of(initial),
        frames={k: sorted(frames[k], key=index.get) for k in detections.frame_order
                if frames.get(k)},
        view_poses_world={k: (view_R_w[i], view_t_w[i]) for i, k in enumerate(view_keys)},
        bundle=result,
        converged=result.success,
        pair_estimates=pairs,
    )


def second_chain(pairs: dict, reference: str, camera: str, chain) -> list | None:
    """The chain compared with ``chain`` in eq. 3.25–3.27: the best one that
    shares no pair with it (the dissertation's BACK via LEFT and via RIGHT),
    or, when the graph has none, the best one that differs from it in at
    least one pair. None when ``chain`` is the only way."""
    other = best_chain(pairs, reference, camera, excluded=chain_edges(chain))
    if other is not None:
        return other
    best, best_cost = None, np.inf
    for edge in chain_edges(chain):
        cand = best_chain(pairs, reference, camera, excluded=frozenset({edge}))
        if cand is None:
            continue
        cost = sum(pairs[pair_key(a, b)].cost for a, b in zip(cand, cand[1:]))
        if cost < best_cost:
            best, best_cost = cand, cost
    return best


def _find_frame(name: str, frame_order) -> str:
    """The extrinsics frame key (stem) for a file name or stem."""
    from pathlib import PurePath

    for cand in (name, PurePath(name).stem, PurePath(name).name):
        if cand in frame_order:
            return cand
    raise HiatrackError(f"floor frame {name!r} is not an extrinsics frame of the capture")


def _pair_estimates(names, frames, frame_order, poses, cams0, board, config) -> dict:
    """Relative pose of every pair of cameras sharing frames.

    For each pair the per-frame relative poses are candidates; the one that
    best transfers the board from camera a to camera b over all shared
    frames (least median reprojection error) starts a two-camera bundle
    adjustment with fixed intrinsics.
    """
    pairs = {}
    for ia, a in enumerate(names):
        for b in names[ia + 1:]:
            shared = []
            n_corners = 0
            for key in frame_order:
                seen = frames.get(key, {})
                if a in seen and b in seen:
                    common = np.intersect1d(seen[a].ids, seen[b].ids)
                    if len(common) >= config.min_shared_corners:
                        shared.append(key)
                        n_corners += len(common)
            if not shared:
                continue
            est = _refine_pair(a, b, shared, frames, poses, cams0, board)
            pairs[pair_key(a, b)] = PairEstimate(a, b, est[0], est[1], tuple(shared), n_corners,
                                                 est[2])
    return pairs


def _refine_pair(a, b, shared, frames, poses, cams0, board):
    cam_a, cam_b = cams0[a], cams0[b]
    cands = []
    for key in shared:
        R_a, t_a, _ = poses[(a, key)]
        R_b, t_b, _ = poses[(b, key)]
        cands.append(compose(R_b, t_b, *invert(R_a, t_a)))
    step = max(1, len(cands) // 40)
    best, best_err = None, np.inf
    for R_ab, t_ab in cands[::step]:
        errs = []
        for key in shared:
            R_a, t_a, _ = poses[(a, key)]
            det = frames[key][b]
            R_pred, t_pred = compose(R_ab, t_ab, R_a, t_a)
            uv = cam_b.with_pose(R_pred, t_pred).project(board.object_points[det.ids])
            errs.append(np.linalg.norm(uv - det.corners_px, axis=1))
        err = float(np.median(np.concatenate(errs)))
        if err < best_err:
            best, best_err = (R_ab, t_ab), err
    R_ab, t_ab = best
    cameras = [cam_a.with_pose(np.eye(3), np.zeros(3)), cam_b.with_pose(R_ab, t_ab)]
    view_R, view_t, obs = [], [], []
    for v, key in enumerate(shared):
        R_a, t_a, _ = poses[(a, key)]
        view_R.append(R_a)
        view_t.append(t_a)
        for ci, name in enumerate((a, b)):
            det = frames[key][name]
            obs.append(Observation(ci, v, det.ids, det.corners_px))
    res = bundle_adjust(cameras, np.array(view_R), np.array(view_t), obs, board.object_points,
                        intrinsics="fixed", fixed_poses={0}, loss="huber", max_evaluations=100)
    cam = res.cameras[1]
    return cam.R, cam.t, res.rms()

