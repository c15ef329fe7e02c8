"""Writing overlay output: a video file, or a folder of numbered PNG frames.

* A **video** (``.mp4`` with fourcc ``mp4v``, ``.avi`` with ``MJPG``,
  through ``cv2.VideoWriter``) is written to a hidden temporary file in the
  same folder and renamed onto its name when closed, so a failed or
  interrupted run leaves nothing under the final name (and an older video
  there untouched). Frames must all have the first frame's size; odd widths
  and heights are padded to even ones (the last column / row repeated),
  since the codecs' 4:2:0 colour would otherwise crop them.
* A **frame folder** holds ``000000.png``, ``000001.png``, … (six digits,
  the frame keys of FORMATS.md), each written atomically and losslessly.

:class:`FrameWriter` picks one from the path: a ``.mp4`` / ``.avi`` suffix
is a video, anything else a folder.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError

#: Video suffixes and the fourcc each is written with.
VIDEO_FOURCC = {".mp4": "mp4v", ".avi": "MJPG"}


def _as_bgr_uint8(frame: np.ndarray, where: str) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.dtype != np.uint8:
        raise HiatrackError(f"{where}: video frames must be uint8, got {frame.dtype}")
    if frame.ndim == 2:
        return np.repeat(frame[:, :, None], 3, axis=2)
    if frame.ndim == 3 and frame.shape[2] in (1, 3, 4):
        if frame.shape[2] == 1:
            return np.repeat(frame, 3, axis=2)
        return np.ascontiguousarray(frame[:, :, :3])
    raise HiatrackError(f"{where}: a frame must be (H, W), (H, W, 3) or (H, W, 4), "
                        f"got shape {frame.shape}")


class VideoFileWriter:
    """Frames to one video file, renamed into place on :meth:`close`.

    Parameters
    ----------
    path : path
        ``.mp4`` or ``.avi`` (another suffix needs ``fourcc``).
    fps : float
        Frame rate written into the file.
    fourcc : str, optional
        Four-character codec code; default from :data:`VIDEO_FOURCC`.
    size : (int, int), optional
        Frame width and height; opening the encoder then happens here and
        not at the first frame.

    Raises
    ------
    HiatrackError
        When the folder cannot hold the file, or OpenCV cannot open an
        encoder for the suffix, fourcc and size (raised here when ``size``
        is given, else by the first :meth:`write`).
    """

    def __init__(self, path, *, fps: float = 25.0, fourcc: str | None = None,
                 size: tuple[int, int] | None = None):
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        self.fourcc = fourcc or VIDEO_FOURCC.get(suffix)
        if self.fourcc is None or len(self.fourcc) != 4:
            raise HiatrackError(f"{self.path}: no video codec for suffix {suffix!r}; use "
                                f"{' or '.join(VIDEO_FOURCC)} or give a four-letter fourcc")
        if not float(fps) > 0:
            raise HiatrackError(f"{self.path}: frame rate must be > 0, got {fps}")
        self.fps = float(fps)
        self.count = 0
        self._writer = None
        self._size = None  # (w, h) of the frames given
        self._closed = True  # until the temporary file exists
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=f".tmp{suffix}",
                                       dir=self.path.parent)
        except OSError as exc:
            raise HiatrackError(f"{self.path}: cannot write a video here "
                                f"({exc.strerror or exc})") from None
        os.close(fd)
        self._tmp = Path(tmp)
        self._closed = False
        if size is not None:
            try:
                self._open(tuple(int(s) for s in size))
            except BaseException:
                self.abort()
                raise

    def _open(self, size: tuple[int, int]) -> None:
        import cv2

        w, h = size
        if w <= 0 or h <= 0:
            raise HiatrackError(f"{self.path}: frame size must be positive, got {w}x{h}")
        even = (w + (w & 1), h + (h & 1))
        writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*self.fourcc),
                                 self.fps, even, True)
        if not writer.isOpened():
            writer.release()
            raise HiatrackError(f"{self.path}: cannot open a video writer (fourcc "
                                f"{self.fourcc}, {even[0]}x{even[1]} at {self.fps:g} fps)")
        self._writer, self._size = writer, (w, h)

    def write(self, frame: np.ndarray) -> None:
        """Append one frame.

        Parameters
        ----------
        frame : (H, W) or (H, W, 3|4) uint8
            Grey or BGR(A) (alpha dropped); the size of the first frame.
        """
        if self._closed:
            raise HiatrackError(f"{self.path}: the video is already closed")
        bgr = _as_bgr_uint8(frame, f"{self.path} frame {self.count}")
        h, w = bgr.shape[:2]
        if self._writer is None:
            self._open((w, h))
        elif (w, h) != self._size:
            raise HiatrackError(f"{self.path}: frame {self.count} is {w}x{h}, the video "
                                f"{self._size[0]}x{self._size[1]}")
        if w & 1 or h & 1:
            bgr = np.pad(bgr, ((0, h & 1), (0, w & 1), (0, 0)), mode="edge")
        self._writer.write(np.ascontiguousarray(bgr))
        self.count += 1

    def close(self) -> Path | None:
        """Finish the file and rename it onto :attr:`path`.

        Returns
        -------
        Path or None
            The video, or None when no frame was written (then no file is
            left at all).
        """
        if self._closed:
            return self.path if self.count else None
        self._closed = True
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        if self.count == 0:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._tmp)
            return None
        try:
            from hiatrack.io.atomic import _umask

            with open(self._tmp, "rb+") as f:
                os.fsync(f.fileno())
            os.chmod(self._tmp, 0o666 & ~_umask())
            os.replace(self._tmp, self.path)
        except OSError as exc:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._tmp)
            raise HiatrackError(f"{self.path}: cannot finish the video "
                                f"({exc.strerror or exc})") from None
        return self.path

    def abort(self) -> None:
        """Stop and remove the temporary file; :attr:`path` is not touched."""
        self._closed = True
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self._tmp)

    def __del__(self):
        if not getattr(self, "_closed", True):
            self.abort()


class PngFolderWriter:
    """Frames to ``<folder>/000000.png``, ``000001.png``, …, each written
    atomically (:func:`hiatrack.io.frames.write_image`). Existing files of
    the same names are replaced; others in the folder are left alone.

    Parameters
    ----------
    folder : path
        Created if missing.
    start : int
        Number of the first frame.
    """

    def __init__(self, folder, *, start: int = 0):
        self.path = Path(folder)
        if self.path.exists() and not self.path.is_dir():
            raise HiatrackError(f"{self.path}: exists and is not a folder (frame folders hold "
                                "000000.png, ...; give a .mp4 or .avi name for a video)")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise HiatrackError(f"{self.path}: cannot create the frame folder "
                                f"({exc.strerror or exc})") from None
        self.start = int(start)
        self.count = 0

    def write(self, frame: np.ndarray) -> Path:
        """Write the next frame losslessly.

        Parameters
        ----------
        frame : (H, W) or (H, W, 3|4) uint8 or uint16
            Grey, BGR or BGRA.

        Returns
        -------
        Path
            The file written.
        """
        from hiatrack.io.frames import write_image

        frame = np.asarray(frame)
        if frame.dtype not in (np.uint8, np.uint16) or frame.ndim not in (2, 3):
            raise HiatrackError(f"{self.path}: frame {self.count} must be a uint8 or uint16 "
                                f"image, got {frame.dtype} {frame.shape}")
        target = self.path / f"{self.start + self.count:06d}.png"
        write_image(target, frame)
        self.count += 1
        return target

    def close(self) -> Path:
        return self.path

    def abort(self) -> None:
        """Nothing to undo: every frame written is complete."""


class FrameWriter:
    """Write frames to a video or a PNG folder, chosen by the path.

    ``.mp4`` / ``.avi`` (any case) → :class:`VideoFileWriter`; any other
    path → :class:`PngFolderWriter`. As a context manager it closes on
    success and aborts on an exception (a video then leaves no file; PNG
    frames already written stay).

    Parameters
    ----------
    path : path
    fps : float
        Video frame rate (ignored for a folder).
    fourcc : str, optional
        Video codec override.

    Examples
    --------
    >>> with FrameWriter(out / "overlay.mp4", fps=25) as writer:  # doctest: +SKIP
    ...     for frame in frames:
    ...         writer.write(frame)
    """

    def __init__(self, path, *, fps: float = 25.0, fourcc: str | None = None):
        path = Path(path)
        if path.suffix.lower() in VIDEO_FOURCC:
            self.kind = "video"
            self._out = VideoFileWriter(path, fps=fps, fourcc=fourcc)
        else:
            self.kind = "frames"
            self._out = PngFolderWriter(path)
        self.path = path

    @property
    def count(self) -> int:
        """Frames written so far."""
        return self._out.count

    def write(self, frame: np.ndarray) -> None:
        """Append one frame (see the chosen writer's ``write``)."""
        self._out.write(frame)

    def close(self):
        """Finish; returns the video or folder path (None for a video
        without frames)."""
        return self._out.close()

    def abort(self) -> None:
        self._out.abort()

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
