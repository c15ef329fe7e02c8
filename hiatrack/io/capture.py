"""The calibration capture folder (input of ``calibrate``, FORMATS.md)::

    CAPTURE/
      board.toml
      intrinsics/<camera>/*.png   # optional
      extrinsics/<camera>/*.png   # synchronized: same file name, same instant

Cameras may also be video files ``<camera>.mp4`` in those folders.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hiatrack.errors import HiatrackError
from hiatrack.io.frames import FrameSource, camera_sources, natural_key


@dataclass(frozen=True)
class CaptureLayout:
    """What a capture folder holds.

    Attributes
    ----------
    root : Path
    board_file : Path
    cameras : tuple of str
        Every camera of ``extrinsics/``, in natural name order.
    intrinsics : dict of str to FrameSource
    extrinsics : dict of str to FrameSource
    """

    root: Path
    board_file: Path
    cameras: tuple
    intrinsics: dict
    extrinsics: dict


def open_capture(root: str | Path) -> CaptureLayout:
    """List a capture folder's cameras and images.

    Raises
    ------
    HiatrackError
        A missing folder or ``board.toml``, no ``extrinsics/`` cameras, or an
        ``intrinsics/`` camera that has no ``extrinsics/`` folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise HiatrackError(f"{root}: capture folder not found")
    board_file = root / "board.toml"
    if not board_file.is_file():
        raise HiatrackError(f"{board_file}: board file not found (every capture needs one; "
                            "see FORMATS.md)")
    extr_dir = root / "extrinsics"
    if not extr_dir.is_dir():
        raise HiatrackError(f"{extr_dir}: folder not found (one sub-folder of synchronized "
                            "images per camera)")
    extrinsics = camera_sources(extr_dir)
    if not extrinsics:
        raise HiatrackError(f"{extr_dir}: no camera folders with images (or videos)")
    _no_empty_cameras(extr_dir, extrinsics)
    intr_dir = root / "intrinsics"
    intrinsics: dict[str, FrameSource] = camera_sources(intr_dir) if intr_dir.is_dir() else {}
    if intr_dir.is_dir():
        _no_empty_cameras(intr_dir, intrinsics)
    stray = sorted(set(intrinsics) - set(extrinsics), key=natural_key)
    if stray:
        raise HiatrackError(f"{intr_dir / stray[0]}: camera {stray[0]!r} has intrinsics images but "
                            f"no folder in {extr_dir}")
    cameras = tuple(sorted(extrinsics, key=natural_key))
    return CaptureLayout(root, board_file, cameras, intrinsics, extrinsics)


def _no_empty_cameras(folder: Path, sources: dict) -> None:
    """A camera folder without one image file is a mistake (a wrong format,
    files not copied yet), never a camera to leave out silently."""
    for entry in sorted(folder.iterdir(), key=lambda p: natural_key(p.name)):
        if entry.is_dir() and not entry.name.startswith(".") and entry.name not in sources:
            raise HiatrackError(f"{entry}: camera folder holds no image OpenCV can read "
                                f"(png, jpg, bmp, tif, ...)")
