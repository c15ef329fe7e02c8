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
        At most this many mosaics (frames evenly spread; 0: all); the
        distances in the report use every eligible frame.
    skip_bad_images : bool
        Warn about and count unreadable images instead of stopping.
    progress : bool
        Show progress bars (on stderr).
    jobs : int
        Processes for the board detection; 0: one per CPU.
    """

    report: Path | None = None
    epipolar_dir: Path | None = None
    epipolar_max_frames: int = 0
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
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx)
        try:
            results = pool.map(_detect_file, [(p, board) for _, _, p in items], chunksize=4)
            for (part, name, path), (size, det, error) in zip(items, results):
                if error is not None:
                    if not skip_bad_images:
                        raise HiatrackError(error)
                    on_bad(str(path), error)
                    continue
                yield part, name, path.stem, str(path), size, det
        finally:
            # on an error (or Ctrl-C) stop at once instead of finishing every image
            pool.shutdown(wait=True, cancel_futures=True)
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
    frame_files: dict = {}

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
                frame_files.setdefault(key, key if "#" in label else Path(label).name)
                if det is not None:
                    extrinsics.setdefault(key, {})[name] = det
            elif det is not None:
                intrinsics.setdefault(name, []).append((Path(label).name, det))
            bar.update(1)
    for name in layout.cameras:
        if name not in sizes:
            where = layout.extrinsics[name].location
            raise HiatrackError(f"camera {name}: no readable image in {where}")
    for name, source in layout.intrinsics.items():
        if not intrinsics.get(name):
            log.warning("camera %s: the board was found in none of the images of %s; its "
                        "intrinsics come from its extrinsics views", name, source.location)
    order = tuple(sorted(frame_keys, key=natural_key))
    dets = CaptureDetections(layout.cameras, sizes, intrinsics, extrinsics, order, counts,
                             frame_files)
    return dets, skipped


def _check_writable(folder: Path, what: str) -> None:
    """Fail early (before minutes of work) when ``folder`` cannot take files."""
    import tempfile

    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".hiatrack-write-test."):
            pass
    except OSError as exc:
        raise HiatrackError(f"{folder}: cannot write the {what} there "
                            f"({exc.strerror or exc})") from None


def cpu_count() -> int:
    """CPUs this process may use (affinity-aware)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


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

    Notes
    -----
    Order of the outputs: ``calibration.toml`` and the report are written
    together (both or neither, :func:`hiatrack.io.atomic.write_texts_atomic`),
    then the epipolar mosaics, which replace the ``epipolar_*.png`` of an
    earlier run in that folder.
    """
    from hiatrack.calibration.rig_calibration import calibrate_rig
    from hiatrack.io.atomic import write_texts_atomic
    from hiatrack.io.board_toml import read_board
    from hiatrack.io.calibration_report import build_report, dumps_report
    from hiatrack.io.calibration_toml import dumps_calibration
    from hiatrack.io.capture import open_capture

    output = Path(output)
    report_path = Path(options.report) if options.report else output.with_name(
        "calibration_report.json")
    for path, what in ((output, "calibration"), (report_path, "report")):
        if path.is_dir():
            raise HiatrackError(f"{path}: is a folder; the {what} needs a file name")
        _check_writable(path.parent, what)
    if options.epipolar_dir is not None:
        if Path(options.epipolar_dir).exists() and not Path(options.epipolar_dir).is_dir():
            raise HiatrackError(f"{options.epipolar_dir}: --epipolar-check needs a folder")
        _check_writable(Path(options.epipolar_dir), "epipolar mosaics")
    layout = open_capture(capture)
    board = read_board(layout.board_file)
    log.info("capture %s: %d cameras (%s), board: %s", layout.root, len(layout.cameras),
             ", ".join(layout.cameras), board.describe())

    t0 = time.perf_counter()
    jobs = options.jobs if options.jobs > 0 else cpu_count()
    detections, skipped = detect_capture(layout, board, skip_bad_images=options.skip_bad_images,
                                         progress=options.progress, jobs=jobs)
    t1 = time.perf_counter()
    result = calibrate_rig(detections, board, config)
    t2 = time.perf_counter()
    epipolar, drawings = None, []
    if options.epipolar_dir is not None:
        epipolar, drawings = _epipolar_check(layout, detections, result, options)
    t3 = time.perf_counter()
    timing = {"detection": t1 - t0, "optimization": t2 - t1, "epipolar_check": t3 - t2}
    report = build_report(result, board, config, command=options.command, skipped=skipped,
                          epipolar=epipolar, timing=timing)
    try:
        write_texts_atomic({output: dumps_calibration(result.rig),
                            report_path: dumps_report(report)})
        mosaics = _write_mosaics(Path(options.epipolar_dir), drawings) if drawings else []
    except OSError as exc:
        raise HiatrackError(f"{exc.filename or output}: cannot write ({exc.strerror or exc})"
                            ) from None
    return CalibrateOutcome(result, report, output, report_path, mosaics)


def _write_mosaics(folder: Path, drawings) -> list:
    from hiatrack.io.frames import write_image

    keep = {f"epipolar_{frame}.png" for frame, _ in drawings}
    for old in folder.glob("epipolar_*.png"):
        if old.name not in keep:
            old.unlink()
    paths = []
    for frame, mosaic in drawings:
        path = folder / f"epipolar_{frame}.png"
        write_image(path, mosaic)
        paths.append(path)
    return paths


def _epipolar_check(layout, detections, result, options):
    """Distances for every frame the reference camera shares with another
    camera, and the mosaics (``(frame, image)``, not yet written) of up to
    ``epipolar_max_frames`` of them (0: all)."""
    from hiatrack.calibration.epipolar import epipolar_frame, epipolar_mosaic

    ref = result.reference
    rig = result.rig
    frames = []
    for key in detections.frame_order:
        seen = detections.extrinsics.get(key, {})
        if ref in seen and len(seen) > 1:
            frames.append(epipolar_frame(rig, ref, key, seen))
    frames = [f for f in frames if f.distances_px]
    drawings = []
    if frames:
        n = len(frames) if options.epipolar_max_frames <= 0 else min(
            len(frames), options.epipolar_max_frames)
        chosen = [frames[i] for i in sorted({int(i) for i in np.linspace(0, len(frames) - 1, n)})]
        images = _read_frames(layout, rig.names, [fr.frame for fr in chosen])
        for fr in chosen:
            mosaic = epipolar_mosaic(images[fr.frame], rig, ref, fr,
                                     detections.extrinsics[fr.frame])
            drawings.append((fr.frame, mosaic))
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
        "mosaics": [f"epipolar_{frame}.png" for frame, _ in drawings],
        "measured_in": "undistorted pixels",
    }
    return summary, drawings


def _read_frames(layout, names, keys) -> dict:
    """``{frame: {camera: image}}`` for the given frames, one pass per camera;
    a camera without a readable image of a frame is left out of it (its tile
    stays blank)."""
    wanted = set(keys)
    out: dict = {k: {} for k in keys}
    for name in names:
        source = layout.extrinsics[name]
        for key, _, img in source.iter_frames(skip_bad=True):
            if key in wanted:
                out[key][name] = img
    return out
