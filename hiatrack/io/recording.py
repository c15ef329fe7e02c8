"""The recording folder (input of ``track``, FORMATS.md "Recording")::

    RECORDING/
      calibration.toml           # optional here; else given separately
      background/<camera>.png    # optional: the empty scene, one per camera
      <camera>/000000.png ...    # one folder (or video file) per camera

Every camera named in the calibration must be there with the same number of
frames; a missing camera or a frame-count mismatch is an error naming the
camera, never a silent skip. Folders that are not cameras of the calibration
(``ground_truth/``, ``background/``, notes) are ignored.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hiatrack.errors import HiatrackError
from hiatrack.io.calibration_toml import read_calibration
from hiatrack.io.frames import IMAGE_EXTENSIONS, camera_sources
from hiatrack.rig import CameraRig


@dataclass(frozen=True)
class RecordingLayout:
    """What a recording folder holds.

    Attributes
    ----------
    root : Path
    rig : CameraRig
        The calibration (the folder's or the one given).
    sources : dict of str to FrameSource
        One per camera of ``rig``, in calibration order.
    backgrounds : dict of str to Path
        ``background/<camera>.*`` where present.
    n_frames : int
    """

    root: Path
    rig: CameraRig
    sources: dict
    backgrounds: dict
    n_frames: int


def open_recording(root: str | Path, calibration: str | Path | None = None) -> RecordingLayout:
    """List a recording folder's cameras, frames and backgrounds.

    Parameters
    ----------
    root : path
    calibration : path, optional
        ``calibration.toml`` to use instead of ``root/calibration.toml``.
    """
    root = Path(root)
    if not root.is_dir():
        raise HiatrackError(f"{root}: recording folder not found")
    calib_file = Path(calibration) if calibration is not None else root / "calibration.toml"
    if not calib_file.is_file():
        raise HiatrackError(f"{calib_file}: calibration not found (put calibration.toml in the "
                            "recording or pass one)")
    rig = read_calibration(calib_file)
    found = camera_sources(root)
    sources = {}
    for name in rig.names:
        if name not in found:
            raise HiatrackError(f"{root}: camera {name!r} of {calib_file.name} has no folder or "
                                f"video in the recording")
        sources[name] = found[name]
    counts = {name: src.frame_count() for name, src in sources.items()}
    first = rig.names[0]
    for name, n in counts.items():
        if n != counts[first]:
            raise HiatrackError(f"{sources[name].location}: camera {name!r} has {n} frames, "
                                f"camera {first!r} has {counts[first]}")
    if counts[first] == 0:
        raise HiatrackError(f"{root}: the cameras hold no frames")
    backgrounds = {}
    bg_dir = root / "background"
    if bg_dir.is_dir():
        for name in rig.names:
            files = sorted(p for p in bg_dir.iterdir()
                           if p.stem == name and p.suffix.lower() in IMAGE_EXTENSIONS)
            if files:
                backgrounds[name] = files[0]
    return RecordingLayout(root, rig, sources, backgrounds, counts[first])
