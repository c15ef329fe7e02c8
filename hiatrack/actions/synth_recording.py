"""``hiatrack synth recording`` and ``hiatrack synth acquisition``: load,
render (:mod:`hiatrack.synth.recording`, :mod:`hiatrack.synth.acquisition`),
write.

Recording layout (FORMATS.md "Recording" plus its ground truth)::

    OUT/
      calibration.toml                # the calibration (without camera errors)
      background/<camera>.png         # the empty room, noise-free
      <camera>/000000.jpg ...         # frames (or .png)
      ground_truth/track.h5           # FORMATS.md pose track: the true poses and joints
      ground_truth/motion.toml        # the motion, as keys (re-renders with --motion)
      ground_truth/model.json         # the body model
      ground_truth/render_calibration.toml  # the cameras that rendered (with errors)
      ground_truth/scene.json         # how it was made: command, seed, versions,
                                      # settings, the room and the outfits

Acquisition layout (FORMATS.md "Model acquisition views")::

    OUT/
      calibration.toml
      FRONT/image.png, FRONT/labels.png
      SIDE/image.png, SIDE/labels.png
      ground_truth/model.json, ground_truth/scene.json (pose, command, seed, ...)

Both are assembled under a temporary name beside ``OUT`` and renamed into
place at the end, so an interrupted run leaves no half folder. ``command``
in ``scene.json`` and in the track is the canonical command line that
remakes the folder (every setting spelled out, the output named by its
folder name), so the same settings give the same bytes wherever they run.
"""

from __future__ import annotations

import dataclasses
import json
import shlex
import shutil
from pathlib import Path

import numpy as np

from hiatrack.actions.synth_calibration import check_replaceable, prepare_output
from hiatrack.errors import HiatrackError

DEFAULT_MOTION = "two-elbow-rotation"


@dataclasses.dataclass(frozen=True)
class RecordingSettings:
    """Everything that determines a synthetic recording (the options of
    ``hiatrack synth recording``).

    Attributes
    ----------
    motion : str
        A built-in motion name or a motion file (TOML).
    frames, fps : int, float or None
        Length and frame rate of a built-in motion (None: its defaults).
    model : str or None
        ``model.json`` path; None: the default adult.
    calibration : str or None
        ``calibration.toml`` path (world: the floor frame, +Z up); None: the
        built-in 4-camera corner rig (:func:`hiatrack.synth.recording.recording_rig`).
    size : (int, int)
        Image size of the built-in rig.
    distortion : bool
        Lens distortion in the built-in rig.
    supersample, blur, noise, motion_blur, shutter, camera_error_deg, camera_error_mm
        :class:`~hiatrack.synth.recording.RenderSpec`.
    image_format : str
        ``jpg`` or ``png``.
    jpeg_quality : int
    seed : int
    """

    motion: str = DEFAULT_MOTION
    frames: int | None = None
    fps: float | None = None
    model: str | None = None
    calibration: str | None = None
    size: tuple = (640, 480)
    distortion: bool = True
    supersample: int = 1
    blur: float = 0.7
    noise: float = 2.0
    motion_blur: int = 1
    shutter: float = 0.5
    camera_error_deg: float = 0.0
    camera_error_mm: float = 0.0
    image_format: str = "jpg"
    jpeg_quality: int = 90
    seed: int = 0

    def render_spec(self):
        from hiatrack.synth.recording import RenderSpec

        return RenderSpec(supersample=self.supersample, blur_sigma=self.blur,
                          noise_sigma=self.noise, motion_blur=self.motion_blur,
                          shutter=self.shutter, camera_error_deg=self.camera_error_deg,
                          camera_error_mm=self.camera_error_mm)

    def cli_args(self) -> list[str]:
        """The options of ``hiatrack synth recording`` that give these
        settings (every one spelled out)."""
        args = ["--motion", self.motion]
        if self.frames is not None:
            args += ["--frames", str(self.frames)]
        if self.fps is not None:
            args += ["--fps", repr(float(self.fps))]
        if self.model is not None:
            args += ["--model", str(self.model)]
        if self.calibration is not None:
            args += ["--calibration", str(self.calibration)]
        else:
            args += ["--size", f"{self.size[0]}x{self.size[1]}"]
            if not self.distortion:
                args.append("--no-distortion")
        args += ["--supersample", str(self.supersample), "--blur", repr(float(self.blur)),
                 "--noise", repr(float(self.noise)), "--motion-blur", str(self.motion_blur),
                 "--shutter", repr(float(self.shutter)),
                 "--camera-error-deg", repr(float(self.camera_error_deg)),
                 "--camera-error-mm", repr(float(self.camera_error_mm)),
                 "--format", self.image_format]
        if self.image_format == "jpg":
            args += ["--jpeg-quality", str(self.jpeg_quality)]
        return args + ["--seed", str(self.seed)]

    def command(self, out_name: str) -> str:
        """The canonical command line that makes folder ``out_name``."""
        return " ".join(shlex.quote(a) for a in ["hiatrack", "synth", "recording", out_name,
                                                  *self.cli_args()])


# -- loading ---------------------------------------------------------------------------------
def load_model(path):
    """The body model of ``path`` (``model.json``), or the default adult."""
    if path is None:
        from hiatrack.body.model import default_model

        return default_model()
    from hiatrack.io.model_json import read_model

    return read_model(path)


def resolve_motion(spec: str, model, *, frames=None, fps=None):
    """A built-in motion by name, or a motion file.

    ``frames`` and ``fps`` change a built-in motion; a file sets its own.
    """
    from hiatrack.synth.motion import BUILTIN_MOTIONS, builtin_motion

    if spec in BUILTIN_MOTIONS:
        return builtin_motion(spec, model, n_frames=frames, fps=fps)
    path = Path(spec)
    if not path.exists():
        raise HiatrackError(f"{spec}: no such motion file, nor a built-in motion "
                            f"({', '.join(BUILTIN_MOTIONS)})")
    if frames is not None or fps is not None:
        raise HiatrackError(f"{spec}: --frames and --fps apply to built-in motions; a motion "
                            "file sets its own 'frames' and 'fps'")
    from hiatrack.io.motion_toml import read_motion

    return read_motion(path)


def load_rig(settings: RecordingSettings):
    """The calibration file's rig (checked to have a floor world), or the
    built-in rig drawn from ``default_rng([seed, 0])``."""
    if settings.calibration is None:
        from hiatrack.synth.recording import recording_rig

        return recording_rig(settings.size, rng=np.random.default_rng([settings.seed, 0]),
                             distortion=settings.distortion)
    from hiatrack.io.calibration_toml import read_calibration

    rig = read_calibration(settings.calibration)
    if rig.world in rig.names:
        raise HiatrackError(f"{settings.calibration}: the world frame is camera {rig.world}'s; "
                            "a synthetic room needs a floor frame (+Z up, floor z = 0), e.g. "
                            "the calibrate --floor-frame result")
    return rig


def parse_frames_range(text: str | None, n_frames: int) -> range:
    """``"A:B"`` (B exclusive; either may be left out) -> range within
    ``[0, n_frames)``; None: every frame."""
    if text is None:
        return range(n_frames)
    try:
        a, b = text.split(":")
        start = int(a) if a.strip() else 0
        stop = int(b) if b.strip() else n_frames
    except ValueError:
        raise HiatrackError(f"--frames-range: expected START:STOP (e.g. 0:2), got {text!r}") \
            from None
    if not 0 <= start < stop <= n_frames:
        raise HiatrackError(f"--frames-range {text}: must lie within 0:{n_frames} and hold "
                            "at least one frame")
    return range(start, stop)


# -- writing ---------------------------------------------------------------------------------


def _finish(out: Path, tmp: Path) -> None:
    if out.exists():
        shutil.rmtree(out)
    tmp.rename(out)


def _made_with() -> dict:
    """The library versions that the image bytes depend on (as calib-4cam's
    ``scene.json``)."""
    import cv2

    return {"numpy": np.__version__, "opencv": cv2.__version__}


def _cameras_dict(rig) -> dict:
    return {cam.name: {"rotation": cam.rvec.tolist(), "translation": cam.t.tolist()}
            for cam in rig}


def write_recording(out, settings: RecordingSettings, *, frames_range: str | None = None,
                    overwrite: bool = False, progress: bool = False) -> Path:
    """Render and write a synthetic recording (layout: module docstring).

    Parameters
    ----------
    out : path
    settings : RecordingSettings
    frames_range : str, optional
        ``"A:B"``: write only these frames' images; the ground truth, the
        calibration and the backgrounds are written in full.
    overwrite : bool
        Replace ``out`` if it is a synthetic folder.
    progress : bool
        Progress bar on a terminal.

    Returns
    -------
    Path
        ``out``, resolved.
    """
    from tqdm import tqdm

    from hiatrack.io.atomic import write_text_atomic
    from hiatrack.io.calibration_toml import dumps_calibration
    from hiatrack.io.frames import write_image
    from hiatrack.io.model_json import dumps_model
    from hiatrack.io.motion_toml import dumps_motion
    from hiatrack.io.track_h5 import write_track
    from hiatrack.synth.recording import iter_frames, plan_recording, render_background

    if settings.image_format not in ("jpg", "png"):
        raise HiatrackError(f"image format must be jpg or png, got {settings.image_format!r}")
    model = load_model(settings.model)
    motion = resolve_motion(settings.motion, model, frames=settings.frames, fps=settings.fps)
    rig = load_rig(settings)
    frames = parse_frames_range(frames_range, motion.n_frames)
    out_path = Path(out).resolve()
    if out_path.exists() and not overwrite:  # before minutes of rendering
        raise HiatrackError(f"{out_path}: already exists (use --overwrite to replace it)")
    if out_path.exists():
        check_replaceable(out_path)
    spec = settings.render_spec()
    plan = plan_recording(model, rig, motion, spec, settings.seed)
    command = settings.command(out_path.name)
    calibration_text = dumps_calibration(rig)
    model_text = dumps_model(model)
    ext = "." + settings.image_format
    total = len(rig) * (1 + len(frames))
    out_path, tmp = prepare_output(out_path, overwrite)
    try:
        with tqdm(total=total, desc="rendering", unit="img", leave=False,
                  disable=None if progress else True) as bar:
            rooms = {}
            for cam in plan.render_rig:
                rooms[cam.name] = render_background(plan, cam)
                write_image(tmp / "background" / f"{cam.name}.png", rooms[cam.name][1])
                bar.update(1)
            for cam in rig:
                (tmp / cam.name).mkdir(parents=True, exist_ok=True)
            for f, images in iter_frames(plan, rooms, frames):
                for name, img in images.items():
                    write_image(tmp / name / f"{f:06d}{ext}", img,
                                jpeg_quality=settings.jpeg_quality)
                bar.update(len(images))
        write_text_atomic(tmp / "calibration.toml", calibration_text)
        gt = tmp / "ground_truth"
        gt.mkdir()
        write_track(gt / "track.h5", np.arange(plan.n_frames), plan.poses, plan.joints,
                    calibration_text=calibration_text, model_text=model_text, fps=motion.fps,
                    command=command)
        write_text_atomic(gt / "motion.toml", dumps_motion(motion))
        write_text_atomic(gt / "model.json", model_text)
        write_text_atomic(gt / "render_calibration.toml", dumps_calibration(plan.render_rig))
        scene = {
            "format": "hiatrack-synthetic-recording",
            "format_version": 1,
            "command": command,
            # what the bytes depend on: same settings and versions, same files
            "made_with": _made_with(),
            "seed": settings.seed,
            "settings": {k: (list(v) if isinstance(v, tuple) else v)
                         for k, v in dataclasses.asdict(settings).items()},
            "motion": {"name": motion.name, "fps": motion.fps, "frames": motion.n_frames,
                       "people": [p.name for p in motion.people]},
            "render": dataclasses.asdict(spec),
            "cameras": list(rig.names),
            "render_cameras": _cameras_dict(plan.render_rig),
            "people": [dataclasses.asdict(a) for a in plan.appearances],
            "room": plan.scene.to_dict(),
            "note": "world = the room: floor z = 0, +Z up, mm; render_cameras: rotation = "
                    "Rodrigues vector world -> camera, translation mm; colours linear RGB",
        }
        write_text_atomic(gt / "scene.json", _json(scene))
        _finish(out_path, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_path


def _json(doc) -> str:
    return json.dumps(doc, indent=1, default=_jsonable) + "\n"


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


# -- acquisition -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class AcquisitionSettings:
    """Options of ``hiatrack synth acquisition``."""

    model: str | None = None
    size: tuple = (640, 480)
    blur: float = 0.7
    noise: float = 2.0
    seed: int = 0

    def cli_args(self) -> list[str]:
        args = [] if self.model is None else ["--model", str(self.model)]
        return args + ["--size", f"{self.size[0]}x{self.size[1]}", "--blur",
                       repr(float(self.blur)), "--noise", repr(float(self.noise)),
                       "--seed", str(self.seed)]

    def command(self, out_name: str) -> str:
        return " ".join(shlex.quote(a) for a in ["hiatrack", "synth", "acquisition", out_name,
                                                  *self.cli_args()])


def write_acquisition(out, settings: AcquisitionSettings, *, overwrite: bool = False) -> Path:
    """Render and write synthetic acquisition views (layout: module
    docstring)."""
    from hiatrack.io.atomic import write_text_atomic
    from hiatrack.io.calibration_toml import dumps_calibration
    from hiatrack.io.frames import write_image
    from hiatrack.io.model_json import dumps_model
    from hiatrack.synth.acquisition import synthesize_acquisition
    from hiatrack.synth.recording import RenderSpec

    model = load_model(settings.model)
    out_path = Path(out).resolve()
    if out_path.exists() and not overwrite:
        raise HiatrackError(f"{out_path}: already exists (use --overwrite to replace it)")
    spec = RenderSpec(blur_sigma=settings.blur, noise_sigma=settings.noise)
    views = synthesize_acquisition(model, tuple(settings.size), spec, settings.seed)
    out_path, tmp = prepare_output(out_path, overwrite)
    try:
        write_text_atomic(tmp / "calibration.toml", dumps_calibration(views.rig))
        for name in views.rig.names:
            write_image(tmp / name / "image.png", views.images[name])
            write_image(tmp / name / "labels.png", views.labels[name])
        gt = tmp / "ground_truth"
        gt.mkdir()
        write_text_atomic(gt / "model.json", dumps_model(model))
        from hiatrack.body.pose import POSE_NAMES

        scene = {
            "format": "hiatrack-synthetic-acquisition",
            "format_version": 1,
            "command": settings.command(out_path.name),
            "made_with": _made_with(),
            "seed": settings.seed,
            "settings": {k: (list(v) if isinstance(v, tuple) else v)
                         for k, v in dataclasses.asdict(settings).items()},
            "pose": {n: float(v) for n, v in zip(POSE_NAMES, views.pose)},
            "render": dataclasses.asdict(spec),
            "person": dataclasses.asdict(views.appearance),
            "room": views.scene.to_dict(),
            "note": "world = the room: floor z = 0, +Z up, mm; the subject faces +x; "
                    "labels: part index + 1 (FORMATS.md), 0 background",
        }
        write_text_atomic(gt / "scene.json", _json(scene))
        _finish(out_path, tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_path
