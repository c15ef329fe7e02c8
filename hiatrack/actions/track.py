"""``hiatrack track``: load a recording and a model, run the tracking cycle
frame by frame, append every finished frame to the HDF5 track and flush it,
and write the optional overlay video, pose plot and debug pictures.

Nothing is lost on failure: the track is appended and flushed frame by
frame (``--resume`` continues after the last finished frame); the video is
written to a temporary file and moved into place at the end (an
interrupted run leaves the finished track and no half video); the resolved
configuration is saved beside the track as ``<track>.config.toml``.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class TrackSummary:
    """What a run did.

    Attributes
    ----------
    frames : int
        Frames tracked in this run.
    first_frame : int
    status_counts : dict of str to int
        Over all people and frames of this run.
    mean_score : float
    seconds : float
    evaluations : int
    messages : tuple of str
    """

    frames: int
    first_frame: int
    status_counts: dict
    mean_score: float
    seconds: float
    evaluations: int
    messages: tuple


def load_config(path) -> object:
    """A TrackConfig from a TOML file (None: the defaults)."""
    from hiatrack.tracking.config import TrackConfig, config_from_dict

    if path is None:
        return TrackConfig()
    from hiatrack.io.toml import load_toml

    return config_from_dict(load_toml(path), str(path))


def parse_init_pose(value: str, n_people: int) -> np.ndarray:
    """``--init-pose``: a track file (its first row), or poses: 22 numbers /
    ``name=value`` pairs per person, people separated by ``;``."""
    from hiatrack.body.pose import parse_pose_option, rest_pose

    p = Path(value)
    if p.suffix.lower() in (".h5", ".hdf5") or p.is_file():
        from hiatrack.io.track_h5 import read_track

        tr = read_track(p)
        if tr.n_humans < n_people:
            raise HiatrackError(f"{p}: holds {tr.n_humans} people, {n_people} are tracked")
        return tr.poses[:n_people, 0].copy()
    people = [s for s in value.split(";") if s.strip()]
    if len(people) != n_people:
        raise HiatrackError(f"--init-pose: {len(people)} poses for {n_people} people "
                            "(separate people with ';')")
    return np.stack([parse_pose_option(s, base=rest_pose()) for s in people])


def _read_frame(layout, t, skip_bad):
    images = []
    for name in layout.rig.names:
        src = layout.sources[name]
        key = src.keys()[t]
        try:
            images.append(src.read(key))
        except HiatrackError as exc:
            if skip_bad:
                log.warning("frame %d: %s (recorded as lost)", t, exc)
                return None
            raise HiatrackError(f"camera {name!r} frame {t} ({key}): {exc} (use "
                                "--skip-bad-frames to record it as lost and go on)") from None
    return images


def _motion_since_reinit(poses, status) -> list:
    """The poses (T, 22) the prediction extrapolates: those since the last
    (re-)initialized frame (a re-bootstrap jumps, and a velocity or
    acceleration fitted across the jump would carry it on), finite ones
    only (skipped frames)."""
    from hiatrack.tracking.tracker import INITIALIZED

    starts = np.flatnonzero(np.asarray(status) == INITIALIZED)
    since = poses[starts[-1] if starts.size else 0:]
    return [p for p in since if np.all(np.isfinite(p))]


def _recent_overlaps(tracker, layout, backgrounds, done, window: int, skip_bad) -> list:
    """Per person, the silhouette overlaps of its last ``window`` frames
    not lost in the track ``done``, recomputed from the recording (the track
    file does not keep them) for the lost test of a resumed run."""
    from hiatrack.imaging.foreground import subtract_background
    from hiatrack.tracking.tracker import LOST

    n_people = done.n_humans
    out = [[] for _ in range(n_people)]
    rows = [i for i in range(len(done.frames)) if np.any(done.status[:, i] != LOST)]
    for i in rows[-window:]:
        images = _read_frame(layout, int(done.frames[i]), skip_bad)
        if images is None:
            continue
        masks = [subtract_background(img, bg, tracker.config.analysis.foreground).mask
                 for img, bg in zip(images, backgrounds)]
        overlap = tracker.overlaps(done.poses[:, i], masks)
        for k in range(n_people):
            if done.status[k, i] != LOST:
                out[k].append(overlap[k])
    return out


def overlay_mosaic(images, names, synth, poses) -> np.ndarray:
    """The n-view mosaic with the model contours in white (Figures 3.17,
    3.18; the displayed contours include the boundaries between parts)."""
    from hiatrack.render.mosaic import mosaic
    from hiatrack.render.overlay import draw_contours, label_contours

    tiles = [draw_contours(img, label_contours(v.labels))
             for img, v in zip(images, synth.render(poses))]
    return mosaic(tiles, names)


def write_pose_plot(track, path) -> None:
    """Pose parameters per frame (Figure 3.19): left arm, right arm, torso
    angles, root position; one column per person."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hiatrack.body.pose import POSE_INDEX
    from hiatrack.io.atomic import atomic_path

    groups = [("left arm (deg)", ["l_shoulder_abduction", "l_shoulder_elevation",
                                  "l_shoulder_twist", "l_elbow_flexion"]),
              ("right arm (deg)", ["r_shoulder_abduction", "r_shoulder_elevation",
                                   "r_shoulder_twist", "r_elbow_flexion"]),
              ("torso (deg)", ["torso_abduction", "torso_elevation", "torso_twist"]),
              ("root (cm)", ["root_x", "root_y", "root_z"])]
    K = track.n_humans
    fig, axes = plt.subplots(len(groups), K, figsize=(6 * K, 9), squeeze=False, sharex=True)
    for k in range(K):
        for row, (title, names) in enumerate(groups):
            ax = axes[row, k]
            for n in names:
                v = track.poses[k, :, POSE_INDEX[n]]
                ax.plot(track.frames, v / 10.0 if n.startswith("root") else v, label=n)
            lost = track.status[k] == 2
            if lost.any():
                ax.plot(track.frames[lost], np.zeros(lost.sum()), "rx", label="lost")
            ax.set_ylabel(title)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
        axes[0, k].set_title(f"person {k}")
        axes[-1, k].set_xlabel("frame")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)


def run_track(recording, model_path, out, *, calibration=None, config=None, n_people: int = 1,
              init_pose=None, resume: bool = False, video=None, plot=None, debug_dir=None,
              frames=None, skip_bad_frames: bool = False, progress: bool = True,
              command: str | None = None) -> TrackSummary:
    """Track a recording (see the module docstring).

    Parameters
    ----------
    recording : path
        FORMATS.md recording folder.
    model_path : path
        ``model.json``.
    out : path
        The track (HDF5).
    calibration : path, optional
        Instead of ``recording/calibration.toml``.
    config : TrackConfig, optional
    n_people : int
    init_pose : (K, 22) float, optional
        The first frame's poses (else the bootstrap).
    resume : bool
        Continue an existing track after its last finished frame.
    video, plot, debug_dir : path, optional
    frames : (int, int), optional
        First frame and end (exclusive).
    skip_bad_frames : bool
        An unreadable frame is recorded as lost (status 2, the predicted
        pose) instead of stopping the run.
    progress : bool
    command : str, optional
        Recorded in the track.
    """
    import time

    from tqdm import tqdm

    from hiatrack.actions.image_analysis import load_backgrounds, write_debug_pictures
    from hiatrack.imaging.debug import debug_pictures
    from hiatrack.io.atomic import atomic_path
    from hiatrack.io.model_json import dumps_model, read_model
    from hiatrack.io.recording import open_recording
    from hiatrack.io.track_h5 import TrackWriter, read_track
    from hiatrack.tracking.config import TrackConfig, config_to_dict
    from hiatrack.tracking.tracker import INITIALIZED, LOST, Tracker

    config = TrackConfig() if config is None else config
    out = Path(out)
    layout = open_recording(recording, calibration)
    model = read_model(model_path)
    calib_file = Path(calibration) if calibration else Path(recording) / "calibration.toml"
    start, stop = (0, layout.n_frames) if frames is None else frames
    stop = min(stop, layout.n_frames)
    if not 0 <= start < stop:
        raise HiatrackError(f"{recording}: frames {start}:{stop} outside 0:{layout.n_frames}")
    history = [[] for _ in range(n_people)]
    scores = [[] for _ in range(n_people)]
    overlaps = [[] for _ in range(n_people)]  # silhouette overlaps (lost test)
    done = None                               # the track resumed
    if resume and out.exists():
        done = read_track(out)
        if done.n_humans != n_people:
            raise HiatrackError(f"{out}: holds {done.n_humans} people, not {n_people}; cannot "
                                "resume")
        if len(done.frames):
            start = int(done.frames[-1]) + 1
            for k in range(n_people):
                history[k] = _motion_since_reinit(done.poses[k], done.status[k])
                scores[k] = [s for s, st in zip(done.score[k], done.status[k]) if st != LOST]
    elif init_pose is not None:
        init_pose = np.asarray(init_pose, np.float64).reshape(n_people, -1)
    backgrounds = load_backgrounds(layout, progress=progress)
    messages = []
    if backgrounds.message():
        messages.append(backgrounds.message())
        log.warning(backgrounds.message())
    bgs = [backgrounds.images[n] for n in layout.rig.names]
    tracker = Tracker(model, layout.rig.cameras, config, n_people=n_people)
    if done is not None and len(done.frames):
        overlaps = _recent_overlaps(tracker, layout, bgs, done, config.lost.window,
                                    skip_bad_frames)
    out.parent.mkdir(parents=True, exist_ok=True)
    from hiatrack.io.toml import dumps_toml

    with atomic_path(out.with_name(out.name + ".config.toml")) as tmp:
        tmp.write_text(dumps_toml(config_to_dict(config)))
    writer = TrackWriter(out, n_people, calibration_text=calib_file.read_text(),
                         model_text=dumps_model(model), command=command, resume=resume)
    video_writer = None
    status_counts = {"tracked": 0, "initialized": 0, "lost": 0}
    all_scores, evaluations, n_done = [], 0, 0
    t0 = time.perf_counter()
    try:
        if video is not None:
            from hiatrack.io.video import FrameWriter

            video_writer = FrameWriter(video)
        bar = tqdm(range(start, stop), desc="tracking", unit="frame",
                   disable=None if progress else True)
        for t in bar:
            images = _read_frame(layout, t, skip_bad_frames)
            if history[0]:
                predicted = tracker.predict(history)
            else:
                predicted = None
            if images is None:
                poses = predicted if predicted is not None else np.full((n_people, 22), np.nan)
                est_scores = np.full(n_people, np.nan)
                status = np.full(n_people, LOST, np.int8)
                n_eval = np.zeros(n_people, np.int64)
            else:
                boot_eval = np.zeros(n_people, np.int64)
                first = predicted is None
                if first:
                    if init_pose is not None:
                        predicted = init_pose
                    elif n_people > 1:
                        predicted, boot_eval, how, others = tracker.bootstrap_people(images, bgs)
                        if predicted is None:
                            raise HiatrackError(f"frame {t}: cannot start from the images "
                                                f"({how}); give --init-pose")
                        if others and config.facing_frames:
                            ahead = [f for f in (_read_frame(layout, u, skip_bad_frames)
                                                 for u in range(t, min(t + config.facing_frames,
                                                                       stop)))
                                     if f is not None]
                            predicted, n_ahead, switched = tracker.settle_facings(
                                ahead, bgs, predicted, others)
                            boot_eval = boot_eval + n_ahead
                            for k in switched:
                                log.info("person %d: the other facing fits the first %d frames "
                                         "better; started from it", k, len(ahead))
                    else:
                        pose, n, how = tracker.bootstrap(images, bgs, np.zeros((1, 22)), 0)
                        if pose is None:
                            raise HiatrackError(f"frame {t}: no person found to start from "
                                                f"({how}); give --init-pose")
                        predicted = pose[None]
                        boot_eval[0] = n
                est = tracker.step(images, bgs, predicted, scores, recent_overlaps=overlaps)
                poses, est_scores, status = est.poses, est.scores, est.status.copy()
                n_eval = est.evaluations + boot_eval
                if first:
                    status[status == 0] = INITIALIZED
                if debug_dir is not None:
                    for c, (img, a, v) in enumerate(zip(images, est.analyses,
                                                        est.predicted_views)):
                        write_debug_pictures(debug_dir, t, layout.rig.names[c],
                                             debug_pictures(img, a, predicted=v))
            joints = np.stack([tracker.model(k).forward_kinematics(poses[k][None]).joints[0]
                               for k in range(n_people)])
            writer.append(t, poses, joints, score=est_scores, status=status,
                          evaluations=n_eval)
            if video_writer is not None and images is not None:
                video_writer.write(overlay_mosaic(images, layout.rig.names, tracker.synth,
                                                  poses))
            for k in range(n_people):
                if status[k] == INITIALIZED:  # a new start: nothing to extrapolate across
                    history[k] = []
                if np.all(np.isfinite(poses[k])):
                    history[k].append(poses[k])
                if status[k] != LOST:
                    scores[k].append(est_scores[k])
                    overlaps[k].append(est.overlaps[k])
                status_counts[("tracked", "initialized", "lost")[int(status[k])]] += 1
            all_scores.extend(s for s in est_scores if np.isfinite(s))
            evaluations += int(n_eval.sum())
            n_done += 1
            finite = est_scores[np.isfinite(est_scores)]
            bar.set_postfix(score=f"{finite.mean():.2f}px" if finite.size else "lost",
                            hyp_s=f"{evaluations / (time.perf_counter() - t0):.0f}")
        if video_writer is not None:
            video_writer.close()
            video_writer = None
    finally:
        writer.close()
        if video_writer is not None:
            video_writer.abort()
    if plot is not None:
        write_pose_plot(read_track(out), plot)
    return TrackSummary(n_done, start, status_counts,
                        float(np.mean(all_scores)) if all_scores else float("nan"),
                        time.perf_counter() - t0, evaluations, tuple(messages))
