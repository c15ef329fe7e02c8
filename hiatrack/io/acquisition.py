"""Reading an ``ACQUISITION`` folder (FORMATS.md "Model acquisition views").

```
ACQUISITION/
  calibration.toml           # optional here; else --calibration FILE
  <camera>/image.png         # the subject seen from the front or the side
  <camera>/labels.png        # 8-bit label image of the visible parts, same size
```
Checks, each a one-line :class:`HiatrackError` naming the file, camera or
part: the folder and both files of each camera exist; exactly two camera
folders (a sub-folder holding ``image.png`` or ``labels.png``), each a camera
of the calibration, whose image size matches; ``labels.png`` is one channel
(or three equal ones) of values 0..11 and the size of ``image.png``; every
view labels the head, the neck and the torso, and at least one side of every
limb part (the far-side limbs are hidden in the side view); every limb part
is labelled in at least one view; the two cameras' optical axes are between
60 and 120 degrees apart (roughly orthogonal; the message gives the angle).
A part counts as labelled with at least :data:`MIN_PART_PIXELS` pixels.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from hiatrack.body.pose import N_PARTS, PART_LABELS, PART_NAMES
from hiatrack.errors import HiatrackError

#: Fewer labelled pixels than this: the part is missing in that view.
MIN_PART_PIXELS = 10
#: Accepted angle between the two optical axes, degrees.
ORTHOGONAL_RANGE_DEG = (60.0, 120.0)


@dataclasses.dataclass(frozen=True, eq=False)
class AcquisitionInput:
    """The two views of an acquisition folder.

    Attributes
    ----------
    folder : Path
    cameras : dict of str to Camera
        The two views' cameras (from the calibration), in name order.
    images : dict of str to (H, W, 3) uint8, BGR
    labels : dict of str to (H, W) uint8
    calibration : Path
        The calibration file used.
    angle_deg : float
        Angle between the two optical axes.
    """

    folder: Path
    cameras: dict
    images: dict
    labels: dict
    calibration: Path
    angle_deg: float


def read_labels(path: Path) -> np.ndarray:
    """An 8-bit label image: one channel, or three equal channels."""
    import cv2

    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except OSError:
        data = np.zeros(0, np.uint8)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None:
        raise HiatrackError(f"{path}: cannot read label image")
    if image.ndim == 3:
        if image.shape[2] == 4:
            image = image[:, :, :3]
        if not (np.array_equal(image[:, :, 0], image[:, :, 1])
                and np.array_equal(image[:, :, 0], image[:, :, 2])):
            raise HiatrackError(f"{path}: label image must have one channel of part values "
                                "(FORMATS.md), got a colour image")
        image = image[:, :, 0]
    if image.dtype != np.uint8:
        if image.max() > 255:
            raise HiatrackError(f"{path}: label values must be 8-bit (0..{N_PARTS})")
        image = image.astype(np.uint8)
    if image.max() > N_PARTS:
        bad = sorted(int(v) for v in np.unique(image) if v > N_PARTS)
        raise HiatrackError(f"{path}: label value(s) {', '.join(map(str, bad[:5]))} are not "
                            f"parts (0 background, 1..{N_PARTS}; FORMATS.md)")
    return image


def optical_axes_angle(cam_a, cam_b) -> float:
    """Angle (degrees) between two cameras' optical axes (world)."""
    a, b = cam_a.R[2], cam_b.R[2]
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


def check_parts(labels: dict) -> None:
    """The part checks of the module docstring (``labels``: view -> image)."""
    counts = {v: np.bincount(lab.ravel(), minlength=N_PARTS + 1) for v, lab in labels.items()}
    for v in labels:
        for part in ("head", "neck", "torso"):
            if counts[v][PART_LABELS[part]] < MIN_PART_PIXELS:
                raise HiatrackError(f"{v}/labels.png: part {part} (label "
                                    f"{PART_LABELS[part]}) is missing in view {v}")
        for base in ("upper_arm", "lower_arm", "upper_leg", "lower_leg"):
            left, right = f"l_{base}", f"r_{base}"
            if max(counts[v][PART_LABELS[left]], counts[v][PART_LABELS[right]]) < MIN_PART_PIXELS:
                raise HiatrackError(f"{v}/labels.png: parts {left} ({PART_LABELS[left]}) and "
                                    f"{right} ({PART_LABELS[right]}) are both missing in view "
                                    f"{v}")
    for part in PART_NAMES[3:]:
        if all(counts[v][PART_LABELS[part]] < MIN_PART_PIXELS for v in labels):
            raise HiatrackError(f"part {part} (label {PART_LABELS[part]}) is missing in both "
                                f"views ({', '.join(labels)})")


def read_acquisition(folder, calibration=None) -> AcquisitionInput:
    """Read and check an acquisition folder (module docstring).

    Parameters
    ----------
    folder : path
    calibration : path, optional
        ``calibration.toml``; default ``folder/calibration.toml``.
    """
    from hiatrack.io.calibration_toml import read_calibration
    from hiatrack.io.frames import read_image

    folder = Path(folder)
    if not folder.is_dir():
        raise HiatrackError(f"{folder}: acquisition folder not found")
    cal = Path(calibration) if calibration is not None else folder / "calibration.toml"
    if not cal.is_file():
        raise HiatrackError(f"{cal}: calibration file not found"
                            + ("" if calibration is not None else
                               " (put calibration.toml in the folder or pass --calibration)"))
    rig = read_calibration(cal)
    views = sorted(p.name for p in folder.iterdir()
                   if p.is_dir() and ((p / "image.png").exists() or (p / "labels.png").exists()))
    if len(views) != 2:
        raise HiatrackError(f"{folder}: expected two camera folders with image.png and "
                            f"labels.png, found {len(views)}"
                            + (f" ({', '.join(views)})" if views else ""))
    cameras, images, labels = {}, {}, {}
    for v in views:
        for name in ("image.png", "labels.png"):
            if not (folder / v / name).is_file():
                raise HiatrackError(f"{folder / v / name}: missing")
        if v not in rig.names:
            raise HiatrackError(f"{folder / v}: no camera {v!r} in {cal} "
                                f"(cameras: {', '.join(rig.names)})")
        cam = rig.camera(v)
        image = read_image(folder / v / "image.png")
        lab = read_labels(folder / v / "labels.png")
        ih, iw = image.shape[:2]
        lh, lw = lab.shape
        if (lh, lw) != (ih, iw):
            raise HiatrackError(f"{folder / v / 'labels.png'}: size {lw}x{lh} differs from "
                                f"image.png's {iw}x{ih}")
        if tuple(cam.size) != (iw, ih):
            raise HiatrackError(f"{folder / v / 'image.png'}: size {iw}x{ih} differs from camera "
                                f"{v}'s {cam.size[0]}x{cam.size[1]} in {cal}")
        cameras[v], images[v], labels[v] = cam, image, lab
    angle = optical_axes_angle(cameras[views[0]], cameras[views[1]])
    lo, hi = ORTHOGONAL_RANGE_DEG
    if not lo <= angle <= hi:
        raise HiatrackError(f"views {views[0]} and {views[1]} are {angle:.0f} degrees apart "
                            f"(optical axes); acquisition needs roughly orthogonal views "
                            f"({lo:.0f}-{hi:.0f} degrees)")
    check_parts(labels)
    return AcquisitionInput(folder, cameras, images, labels, cal, angle)
