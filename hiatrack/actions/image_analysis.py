"""Load and save around the image analysis: the background images of a
recording (read, or estimated from its frames when missing) and the debug
pictures of ``--debug-dir``.

Debug layout (the tracker's ``--debug-dir DIR``)::

    DIR/<frame:06d>/<camera>_<picture>.png

with the pictures of :func:`hiatrack.imaging.debug.debug_pictures`
(``original``, ``edges``, ``foreground_edges``, ``axis``, ``assignment``,
``unit_<name>``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError


@dataclasses.dataclass(frozen=True)
class Backgrounds:
    """The empty scene of every camera of a recording.

    Attributes
    ----------
    images : dict of str to (H, W, 3) uint8 BGR
    estimated : tuple of str
        Cameras without ``background/<camera>.png`` whose image was
        estimated as the per-pixel temporal median of a frame sample.
    n_samples : int
        Frames in that sample.
    """

    images: dict
    estimated: tuple
    n_samples: int

    def message(self) -> str | None:
        """One line saying which backgrounds were estimated, or None."""
        if not self.estimated:
            return None
        return (f"no background image for camera(s) {', '.join(self.estimated)}: estimated "
                f"as the temporal median of {self.n_samples} frames")


def load_backgrounds(layout, *, n_samples: int = 25, progress: bool = False) -> Backgrounds:
    """Background images of a recording (FORMATS.md ``background/<camera>.png``).

    Cameras without one get the per-pixel temporal median over
    ``n_samples`` frames spread evenly over the recording
    (:func:`~hiatrack.imaging.foreground.estimate_background`): right where
    the people move enough for every pixel to be empty in most of the
    sample.

    Parameters
    ----------
    layout : RecordingLayout
        :func:`hiatrack.io.recording.open_recording`.
    n_samples : int, keyword-only
    progress : bool, keyword-only
        A progress bar while frames are read.
    """
    from tqdm import tqdm

    from hiatrack.imaging.foreground import estimate_background, sample_frame_indices
    from hiatrack.io.frames import read_image

    if n_samples < 1:
        raise HiatrackError(f"background estimation needs at least 1 frame, got {n_samples}")
    images, estimated = {}, []
    missing = [name for name in layout.rig.names if name not in layout.backgrounds]
    for name in layout.rig.names:
        if name in layout.backgrounds:
            images[name] = read_image(layout.backgrounds[name])
            size = tuple(layout.rig.camera(name).size)
            if (images[name].shape[1], images[name].shape[0]) != size:
                raise HiatrackError(f"{layout.backgrounds[name]}: background of camera "
                                    f"{name!r} is {images[name].shape[1]}x"
                                    f"{images[name].shape[0]}, the camera {size[0]}x{size[1]}")
    indices = sample_frame_indices(layout.n_frames, n_samples)
    with tqdm(total=len(missing) * len(indices), desc="estimating backgrounds", unit="img",
              disable=None if progress else True, leave=False) as bar:
        for name in missing:
            source = layout.sources[name]
            keys = source.keys()
            frames = []
            for i in indices:
                frames.append(source.read(keys[int(i)]))
                bar.update()
            images[name] = estimate_background(np.stack(frames), n_samples=None)
            estimated.append(name)
    return Backgrounds(images, tuple(estimated), len(indices))


def write_debug_pictures(folder: str | Path, frame: int, camera: str, pictures: dict) -> list:
    """Write one camera's debug pictures of a frame as PNG.

    Returns
    -------
    list of Path
        The files written, ``folder/<frame:06d>/<camera>_<name>.png``.
    """
    from hiatrack.io.frames import write_image

    out = Path(folder) / f"{int(frame):06d}"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, image in pictures.items():
        path = out / f"{camera}_{name}.png"
        write_image(path, image)
        written.append(path)
    return written
