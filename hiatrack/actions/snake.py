"""``hiatrack snake``: load images and an initial contour, find or track the
contour (chapter 4), save ``contours.h5`` and the overlays.

The action between the command line and :mod:`hiatrack.contours`: it opens
the images (one file, a folder of images in natural order, or a video),
reads ``contour.json``, runs :class:`~hiatrack.contours.tracking.ContourTracker`
frame by frame with a progress bar, draws the overlays (Figure 4.1c, and
with ``show_search`` the DP search region of Figure 4.1b) to a video and/or
a PNG folder, and writes the HDF5 file atomically at the end.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError


@dataclasses.dataclass(frozen=True)
class SnakeOptions:
    """Options of :func:`run_snake` beyond the algorithm's config.

    Attributes
    ----------
    video : Path or None
        Overlay video (``.mp4`` / ``.avi``).
    png_dir : Path or None
        Folder for overlay frames ``000000.png``, ...
    show_search : bool
        Draw the DP search region (Figure 4.1b) under the contour.
    fps : float
        Frame rate of the video.
    samples_per_segment : int
        Points per segment in ``/polyline``.
    progress : bool
        Progress bar on stderr.
    command : str or None
        Command line for the provenance.
    """

    video: Path | None = None
    png_dir: Path | None = None
    show_search: bool = False
    fps: float = 25.0
    samples_per_segment: int = 16
    progress: bool = True
    command: str | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class SnakeOutcome:
    """What :func:`run_snake` did.

    Attributes
    ----------
    output : Path
    keys : list of str
        Frame keys in order.
    results : list of FrameResult
    video : Path or None
    png_dir : Path or None
    """

    output: Path
    keys: list
    results: list
    video: Path | None = None
    png_dir: Path | None = None


def open_images(path: str | Path):
    """The frames named by ``IMAGES``: one image file, a folder of images
    (natural order) or a video file.

    Returns
    -------
    FrameSource

    Raises
    ------
    HiatrackError
        When the path does not exist, or a folder holds no images.
    """
    from hiatrack.io.frames import IMAGE_EXTENSIONS, VIDEO_EXTENSIONS, FrameSource, natural_key

    path = Path(path)
    if path.is_dir():
        images = sorted((p for p in path.iterdir() if p.is_file() and not p.name.startswith(".")
                         and p.suffix.lower() in IMAGE_EXTENSIONS),
                        key=lambda p: natural_key(p.name))
        if not images:
            raise HiatrackError(f"{path}: no images in this folder")
        stems = [p.stem for p in images]
        dupes = sorted({s for s in stems if stems.count(s) > 1})
        if dupes:
            raise HiatrackError(f"{path}: several images share the frame name {dupes[0]!r}")
        return FrameSource(path.name, paths=tuple(images))
    if path.is_file():
        if path.suffix.lower() in VIDEO_EXTENSIONS:
            return FrameSource(path.stem, video=path)
        return FrameSource(path.stem, paths=(path,))
    raise HiatrackError(f"{path}: no such image, folder or video")


def _check_inside(contour, size, init_path):
    w, h = size
    pts = contour.points
    inside = (pts[:, 0] >= -0.5) & (pts[:, 0] <= w - 0.5) & (pts[:, 1] >= -0.5) & \
        (pts[:, 1] <= h - 0.5)
    if not inside.any():
        raise HiatrackError(f"{init_path}: the initial contour lies outside the {w}x{h} image")


def config_to_json(config) -> str:
    """The resolved tracking settings as JSON (saved in the output)."""
    return json.dumps(dataclasses.asdict(config), sort_keys=True)


def run_snake(images: str | Path, init: str | Path, output: str | Path, config,
              options: SnakeOptions = SnakeOptions()) -> SnakeOutcome:
    """Find (one image) or track (a sequence) a Hermite contour and save it.

    Parameters
    ----------
    images : path
        One image, a folder of images, or a video.
    init : path
        ``contour.json`` (FORMATS.md).
    output : path
        ``contours.h5`` to write.
    config : TrackingConfig
    options : SnakeOptions

    Returns
    -------
    SnakeOutcome
    """
    from tqdm import tqdm

    from hiatrack.contours.hermite import HermiteContour
    from hiatrack.contours.overlay import draw_contour, search_region
    from hiatrack.contours.tracking import ContourTracker
    from hiatrack.io.contour_json import read_contour_json
    from hiatrack.io.contours_h5 import write_contours
    from hiatrack.io.video import FrameWriter

    output = Path(output)
    source = open_images(images)
    initial: HermiteContour = read_contour_json(init)
    tracker = ContourTracker(initial, config)
    writers = []
    if options.video is not None:
        writers.append(FrameWriter(options.video, fps=options.fps))
    if options.png_dir is not None:
        writers.append(FrameWriter(options.png_dir))
    keys, results = [], []
    size = None
    total = source.frame_count()
    try:
        frames = source.iter_frames()
        for key, label, image in tqdm(frames, total=total, desc="snake", unit="frame",
                                      disable=None if options.progress else True):
            frame_size = (image.shape[1], image.shape[0])
            if size is None:
                size = frame_size
                _check_inside(initial, size, init)
            elif frame_size != size:
                raise HiatrackError(f"{label}: image is {frame_size[0]}x{frame_size[1]}, the "
                                    f"first frame {size[0]}x{size[1]}")
            result = tracker.step(image)
            keys.append(key)
            results.append(result)
            if writers:
                search = None
                if options.show_search:  # the region the DP searched from (Figure 4.1b)
                    frame_search, scale = config.search_for_frame(len(results) - 1)
                    search = search_region(result.start, frame_search, scale=scale)
                picture = draw_contour(image, result.contour, search=search)
                for writer in writers:
                    writer.write(picture)
        if not results:
            raise HiatrackError(f"{images}: no frames")
        _save(output, results, keys, tracker, config, options, write_contours)
    except BaseException:
        for writer in writers:
            writer.abort()
        raise
    for writer in writers:
        writer.close()
    return SnakeOutcome(output, keys, results, options.video, options.png_dir)


def _save(output, results, keys, tracker, config, options, write_contours):
    k = options.samples_per_segment
    transform = np.array([[r.transform.tx, r.transform.ty, np.degrees(r.transform.rotation),
                           r.transform.scale] for r in results])
    write_contours(
        output,
        np.stack([r.contour.points for r in results]),
        np.stack([r.contour.tangents_in for r in results]),
        np.stack([r.contour.tangents_out for r in results]),
        np.array([r.energy for r in results]),
        transform,
        np.stack([r.contour.sample(k) for r in results]),
        closed=results[0].contour.closed, samples_per_segment=k, frame_keys=keys,
        converged=[r.converged for r in results],
        match_score=[r.match_score for r in results], centre_px=tracker.centre,
        config_json=config_to_json(config), polarity=tracker.sign, command=options.command)
