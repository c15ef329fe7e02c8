"""Image folders and video files: a camera's frames (FORMATS.md).

A camera's frames are the image files of its folder in natural sort order
(``2.png`` before ``10.png``), or the frames of one video file
``<camera>.mp4|.avi|.mov|.mkv``. A frame's *key* is its file stem (so
``cam1/0001.png`` and ``cam2/0001.jpg`` are the same instant), or for a
video its zero-based index written with six digits (``000012``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError

IMAGE_EXTENSIONS = frozenset({
    ".png", ".jpg", ".jpeg", ".jpe", ".bmp", ".dib", ".tif", ".tiff", ".pbm", ".pgm", ".ppm",
    ".pnm", ".webp", ".jp2", ".sr", ".ras", ".exr", ".hdr", ".pic",
})
VIDEO_EXTENSIONS = frozenset({".mp4", ".avi", ".mov", ".mkv"})


def natural_key(name: str):
    """Sort key that orders embedded numbers by value: ``2.png < 10.png``."""
    return [int(tok) if tok.isdigit() else tok.lower() for tok in re.split(r"(\d+)", name)]


def read_image(path: str | Path, *, grayscale: bool = False) -> np.ndarray:
    """Read one image with OpenCV (BGR or grey, uint8 or uint16).

    Raises
    ------
    HiatrackError
        ``"<path>: cannot read image"`` when the file is missing, empty or
        not an image OpenCV can decode.
    """
    import cv2

    path = Path(path)
    data = None
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise HiatrackError(f"{path}: cannot read image ({exc.strerror or exc})") from None
    flags = cv2.IMREAD_GRAYSCALE if grayscale else cv2.IMREAD_UNCHANGED
    img = cv2.imdecode(data, flags) if data.size else None
    if img is None:
        raise HiatrackError(f"{path}: cannot read image (not an image OpenCV can decode)")
    return img


def write_image(path: str | Path, image: np.ndarray, *, jpeg_quality: int = 95) -> None:
    """Write an image (format from the suffix) atomically."""
    import cv2

    from hiatrack.io.atomic import write_bytes_atomic

    path = Path(path)
    params = []
    if path.suffix.lower() in (".jpg", ".jpeg"):
        params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]
    elif path.suffix.lower() == ".png":
        params = [cv2.IMWRITE_PNG_COMPRESSION, 3]
    try:
        ok, buf = cv2.imencode(path.suffix, image, params)
    except cv2.error:  # e.g. no encoder for the suffix
        ok = False
    if not ok:
        raise HiatrackError(f"{path}: cannot encode image")
    write_bytes_atomic(path, buf.tobytes())


@dataclass(frozen=True)
class FrameSource:
    """The frames of one camera: image files or one video.

    Attributes
    ----------
    name : str
        Camera name (folder name or video file stem).
    paths : tuple of Path
        The image files in natural order (empty for a video).
    video : Path or None
    """

    name: str
    paths: tuple = ()
    video: Path | None = None

    @property
    def location(self) -> Path:
        return self.video if self.video is not None else (self.paths[0].parent if self.paths
                                                          else Path(self.name))

    def keys(self) -> list[str]:
        """Frame keys in order (file stems, or six-digit indices for a video)."""
        if self.video is None:
            return [p.stem for p in self.paths]
        return [f"{i:06d}" for i in range(self.frame_count())]

    def frame_count(self) -> int:
        if self.video is None:
            return len(self.paths)
        import cv2

        cap = cv2.VideoCapture(str(self.video))
        try:
            if not cap.isOpened():
                raise HiatrackError(f"{self.video}: cannot open video")
            n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            if n <= 0:  # containers without a frame count: count by decoding
                n = 0
                while cap.grab():
                    n += 1
            return n
        finally:
            cap.release()

    def iter_frames(self, *, grayscale: bool = False, skip_bad: bool = False, on_bad=None):
        """Yield ``(key, label, image)`` in order; ``label`` names the frame in
        messages (file path, or ``video#index``).

        With ``skip_bad`` an unreadable image is reported to ``on_bad(label,
        message)`` and skipped instead of raising.
        """
        if self.video is None:
            for p in self.paths:
                try:
                    img = read_image(p, grayscale=grayscale)
                except HiatrackError as exc:
                    if not skip_bad:
                        raise
                    if on_bad is not None:
                        on_bad(str(p), str(exc))
                    continue
                yield p.stem, str(p), img
            return
        import cv2

        cap = cv2.VideoCapture(str(self.video))
        if not cap.isOpened():
            raise HiatrackError(f"{self.video}: cannot open video")
        try:
            i = 0
            while True:
                ok, img = cap.read()
                if not ok:
                    break
                if grayscale and img.ndim == 3:
                    img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
                yield f"{i:06d}", f"{self.video}#{i}", img
                i += 1
        finally:
            cap.release()

    def read(self, key: str, *, grayscale: bool = False) -> np.ndarray:
        """The frame with key ``key``."""
        if self.video is None:
            for p in self.paths:
                if p.stem == key:
                    return read_image(p, grayscale=grayscale)
            raise HiatrackError(f"camera {self.name}: no frame {key!r}")
        for k, _, img in self.iter_frames(grayscale=grayscale):
            if k == key:
                return img
        raise HiatrackError(f"camera {self.name}: no frame {key!r} in {self.video}")


def camera_sources(folder: str | Path) -> dict[str, FrameSource]:
    """Every camera of a folder: its sub-folders holding images and its video
    files, by camera name in natural order.

    Raises
    ------
    HiatrackError
        When a camera is both a folder and a video, or a folder holds two
        images with the same stem (two frames with one key).
    """
    folder = Path(folder)
    out: dict[str, FrameSource] = {}
    entries = sorted(folder.iterdir(), key=lambda p: natural_key(p.name))
    for entry in entries:
        if entry.name.startswith("."):
            continue
        if entry.is_dir():
            images = sorted((p for p in entry.iterdir()
                             if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS
                             and not p.name.startswith(".")),
                            key=lambda p: natural_key(p.name))
            if not images:
                continue
            stems = [p.stem for p in images]
            dupes = sorted({s for s in stems if stems.count(s) > 1})
            if dupes:
                raise HiatrackError(f"{entry}: several images share the frame name "
                                    f"{dupes[0]!r}; keep one file per frame")
            src = FrameSource(entry.name, paths=tuple(images))
        elif entry.is_file() and entry.suffix.lower() in VIDEO_EXTENSIONS:
            src = FrameSource(entry.stem, video=entry)
        else:
            continue
        if src.name in out:
            raise HiatrackError(f"{folder}: camera {src.name!r} is both a folder and a video")
        out[src.name] = src
    return dict(sorted(out.items(), key=lambda kv: natural_key(kv[0])))
