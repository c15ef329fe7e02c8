"""``hiatrack calibrate``: load a capture, detect, calibrate, save.

The action layer between the command line and the pure algorithms: it
reads files (through :mod:`hiatrack.io`), shows progress, calls
:func:`hiatrack.calibration.rig_calibration.calibrate_rig` and writes
``calibration.toml``, ``calibration_report.json`` and the epipolar-check
mosaics. Both output files are first written completely to temporary files
and only then renamed into place, so a failed run leaves neither.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CalibrateOptions:
    """Options of :func:`run_calibrate` beyond the algorithm's config.

    Attributes
    ----------
    report : Path or None
        Report path; None: ``calibration_report.json`` beside the output.
    epipolar_dir : Path or None
        Write the epipolar-check mosaics there (and add the check to the
        report).
    epipolar_max_frames : int
        At most this many mosaics (frames evenly spread); the distances in
        the report use every eligible frame.
    skip_bad_images : bool
        Warn about and count unreadable images instead of stopping.
    progress : bool
        Show progress bars (on stderr).
    jobs : int
        Processes for the board detection; 0: one per CPU.
    """

    report: Path | None = None
    epipolar_dir: Path | None = None
    epipolar_max_frames: int = 12
    skip_bad_images: bool = False
    progress: bool = True
    command: str | None = None
    jobs: int = 1


@dataclass(frozen=True, eq=False)
class CalibrateOutcome:
    """What :func:`run_calibrate` did."""

    result: object
    report: dict
    output: Path
    report_path: Path
    mosaics: list = field(default_factory=list)


def _detect_file(args):
    """Worker: read one image and detect the board (for the process pool).
    Returns (size, detection or None, error message or None)."""
    from hiatrack.calibration.detect import detect_board
    from hiatrack.io.frames import read_image

    path, board = args
    try:
        img = read_image(path, grayscale=True)
    except HiatrackError as exc:
        return None, None, str(exc)
    return (img.shape[1], img.shape[0]), detect_board(img, board), None


def _frames(layout, board, *, skip_bad_images, on_bad, jobs):
    """Yield (part, camera, key, label, size, detection) for every image of
    the capture, in order; detection runs in ``jobs`` processes when the
    cameras are image folders."""
    from hiatrack.calibration.detect import detect_board

    parts = [("intrinsics", n, s) for n, s in layout.intrinsics.items()]
    parts += [("extrinsics", n, s) for n, s in layout.extrinsics.items()]
    if jobs > 1 and all(s.video is None for _, _, s in parts):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        items = [(part, name, p) for part, name, s in parts for p in s.paths]
        ctx = multiprocessing.get_context("fork" if "fork" in
                                          multiprocessing.get_all_start_methods() else None)
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            results = pool.map(_detect_file, [(p, board) for _, _, p in items], chunksize=4)
            for (part, name, path), (size, det, error) in zip(items, results):
                if error is not None:
                    if not skip_bad_images:
                        raise HiatrackError(error)
                    on_bad(str(path), error)
                    continue
                yield part, name, path.stem, str(path), size, det
        return
    for part, name, source in parts:
        for key, label, img in source.iter_frames(grayscale=True, skip_bad=skip_bad_images,
                                                  on_bad=on_bad):
            yield part, name, key, label, (img.shape[1], img.shape[0]), detect_board(img, board)


def detect_capture(layout, board, *, skip_bad_images=False, progress=True, jobs=1):
    """Detect the board in every image of a capture.

    Parameters
    ----------
    layout : CaptureLayout
    board : Board
    skip_bad_images : bool
        Count unreadable images instead of stopping at the first.
    progress : bool
        Progress bar on stderr.
    jobs : int
        Worker processes for the detection (image folders only).

    Returns
    -------
    detections : CaptureDetections
    skipped : list of (str, str)
        Unreadable images (file, reason) when ``skip_bad_images``.
    """
    from tqdm import tqdm

    from hiatrack.calibration.rig_calibration import CaptureDetections
    from hiatrack.io.frames import natural_key

    skipped: list = []
    sizes: dict = {}
    counts: dict = {}
    intrinsics: dict = {}
    extrinsics: dict = {}
    frame_keys: set = set()

    def on_bad(label, message):
        log.warning("skipping %s", message)
        skipped.append((label, message.split(": ", 1)[-1]))

    sources = list(layout.intrinsics.values()) + list(layout.extrinsics.values())
    has_video = any(s.video is not None for s in sources)
    total = None if has_video else sum(len(s.paths) for s in sources)
    # disable=None: tqdm draws the bar only on a terminal, not into logs.
    with tqdm(total=total, desc="detecting board", unit="img",
              disable=None if progress else True, leave=False) as bar:
        for part, name, key, label, (w, h), det in _frames(
                layout, board, skip_bad_images=skip_bad_images, on_bad=on_bad, jobs=jobs):
            if name not in sizes:
                sizes[name] = (w, h)
            elif sizes[name] != (w, h):
                raise HiatrackError(f"{label}: image is {w}x{h} but camera {name}'s other "
                                    f"images are {sizes[name][0]}x{sizes[name][1]}")
            counts[name] = counts.get(name, 0) + 1
            if part == "extrinsics":
                frame_keys.add(key)
                if det is not None:
                    extrinsics.setdefault(key, {})[name] = det
            elif det is not None:
                intrinsics.setdefault(name, []).append((Path(label).name, det))
            bar.update(1)
    for name in layout.cameras:
        if name not in sizes:
            where = layout.extrinsics[name].location
            raise HiatrackError(f"camera {name}: no readable image in {where}")
    order = tuple(sorted(frame_keys, key=natural_key))
    dets = CaptureDetections(layout.cameras, sizes, intrinsics, extrinsics, order, counts)
    return dets, skipped


def run_calibrate(capture: str | Path, output: str | Path, config, options: CalibrateOptions):
    """Calibrate the capture folder ``capture`` into ``output``.

    Parameters
    ----------
    capture : path
        Capture folder (FORMATS.md).
    output : path
        ``calibration.toml`` to write.
    config : CalibrationConfig
    options : CalibrateOptions

    Returns
    -------
    CalibrateOutcome
    """
    from hiatrack.calibration.rig_calibration import calibrate_rig
    from hiatrack.io.atomic import atomic_path
    from hiatrack.io.board_toml import read_board
    from hiatrack.io.calibration_report import build_report, dumps_report
    from hiatrack.io.calibration_toml import dumps_calibration
    from hiatrack.io.capture import open_capture

    output = Path(output)
    report_path = Path(options.report) if options.report else output.with_name(
        "calibration_report.json")
    layout = open_capture(capture)
    board = read_board(layout.board_file)
    log.info("capture %s: %d cameras (%s), board: %s", layout.root, len(layout.cameras),
             ", ".join(layout.cameras), board.describe())

    t0 = time.perf_counter()
    jobs = options.jobs if options.jobs > 0 else (os.cpu_count() or 1)
    detections, skipped = detect_capture(layout, board, skip_bad_images=options.skip_bad_images,
                                         progress=options.progress, jobs=jobs)
    t1 = time.perf_counter()
    result = calibrate_rig(detections, board, config)
    t2 = time.perf_counter()
    epipolar, mosaics = None, []
    if options.epipolar_dir is not None:
        epipolar, mosaics = _epipolar_check(layout, detections, result, options)
    t3 = time.perf_counter()
    timing = {"detection": t1 - t0, "optimization": t2 - t1, "epipolar_check": t3 - t2}
    report = build_report(result, board, config, command=options.command, skipped=skipped,
                          epipolar=epipolar, timing=timing)
    # Write both files completely before either replaces anything.
    with atomic_path(output) as tmp_cal, atomic_path(report_path) as tmp_rep:
        tmp_cal.write_text(dumps_calibration(result.rig), encoding="utf-8")
        tmp_rep.write_text(dumps_report(report), encoding="utf-8")
    return CalibrateOutcome(result, report, output, report_path, mosaics)


def _epipolar_check(layout, detections, result, options):
    """Distances for every frame the reference camera shares with another
    camera; mosaics for up to ``epipolar_max_frames`` of them."""
    from hiatrack.calibration.epipolar import epipolar_frame, epipolar_mosaic
    from hiatrack.io.frames import write_image

    ref = result.reference
    rig = result.rig
    frames = []
    for key in detections.frame_order:
        seen = detections.extrinsics.get(key, {})
        if ref in seen and len(seen) > 1:
            frames.append(epipolar_frame(rig, ref, key, seen))
    frames = [f for f in frames if f.distances_px]
    out_dir = Path(options.epipolar_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    mosaics = []
    if frames:
        n = min(len(frames), max(options.epipolar_max_frames, 0))
        chosen = sorted({int(i) for i in np.linspace(0, len(frames) - 1, n)}) if n else []
        for i in chosen:
            fr = frames[i]
            images = {name: layout.extrinsics[name].read(fr.frame) for name in rig.names}
            mosaic = epipolar_mosaic(images, rig, ref, fr, detections.extrinsics[fr.frame])
            path = out_dir / f"epipolar_{fr.frame}.png"
            write_image(path, mosaic)
            mosaics.append(path)
    else:
        log.warning("epipolar check: the reference camera %s shares no frame with another camera",
                    ref)
    per_cam: dict = {}
    for fr in frames:
        for name, d in fr.distances_px.items():
            per_cam.setdefault(name, []).append(d)
    all_d = np.concatenate([np.concatenate(v) for v in per_cam.values()]) if per_cam else None
    summary = {
        "reference": ref,
        "mean_distance_px": float(np.mean(all_d)) if all_d is not None else None,
        "max_distance_px": float(np.max(all_d)) if all_d is not None else None,
        "points": int(all_d.size) if all_d is not None else 0,
        "frames": [fr.frame for fr in frames],
        "cameras": {name: {"mean_distance_px": float(np.mean(np.concatenate(v))),
                           "points": int(sum(len(x) for x in v))}
                    for name, v in per_cam.items()},
        "mosaics": [p.name for p in mosaics],
        "measured_in": "undistorted pixels",
    }
    return summary, mosaics
