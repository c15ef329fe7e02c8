"""``hiatrack synth calibration``: write a synthetic calibration capture.

Layout written (the capture of FORMATS.md plus its ground truth)::

    OUT/
      board.toml
      intrinsics/<camera>/000.<ext> ...
      extrinsics/<camera>/000000.<ext> ...
      ground_truth/calibration.toml         # world = the reference camera
      ground_truth/calibration_floor.toml   # world = floor frame (if any)
      ground_truth/scene.json               # settings, seed, board poses and
                                            # cameras in the room frame
"""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError


def make_capture(*, board_type="checkerboard", columns=None, rows=None, square=None, marker=None,
                 dictionary="DICT_4X4_50", frames=24, intrinsic_views=14, floor_frame=True,
                 cameras=4, size=(640, 480), distortion=True, noise=1.5, blur=0.6,
                 supersample=3, seed=0, progress=False):
    """Build the board, rig and spec from command-line values and render.

    Defaults: an 11 x 8 inner-corner checkerboard of 70 mm squares, or a 7 x 5
    ChArUco board of 120 mm squares with 90 mm markers; the 4-camera corner
    rig of :func:`hiatrack.synth.rig.corner_rig` (``cameras`` other than 4
    are named cam0, cam1, ... evenly around the room).
    """
    from tqdm import tqdm

    from hiatrack.calibration.board import Board
    from hiatrack.synth.calibration import CaptureSpec, synthesize_capture
    from hiatrack.synth.rig import RigSpec, corner_rig

    try:
        if board_type == "checkerboard":
            board = Board("checkerboard", columns or 11, rows or 8, square or 70.0)
        else:
            sq = square or 120.0
            board = Board("charuco", columns or 7, rows or 5, sq, marker or 0.75 * sq, dictionary)
            board.opencv_charuco_board()
    except Exception as exc:
        raise HiatrackError(f"board: {exc}") from None
    names = ("FRONT", "RIGHT", "BACK", "LEFT") if cameras == 4 else tuple(
        f"cam{i}" for i in range(cameras))
    rng = np.random.default_rng(seed)
    rig = corner_rig(RigSpec(names=names, size=tuple(size)), rng=rng, distortion=distortion)
    spec = CaptureSpec(extrinsic_frames=frames, intrinsic_views=intrinsic_views,
                       floor_frame=floor_frame, noise_sigma=noise, blur_sigma=blur,
                       supersample=supersample)
    total = cameras * (intrinsic_views + frames + int(floor_frame))
    with tqdm(total=total, desc="rendering", unit="img", disable=None if progress else True,
              leave=False) as bar:
        try:
            return synthesize_capture(rig, board, spec, rng, on_image=lambda: bar.update(1))
        except RuntimeError as exc:  # a pose could not be placed in view
            raise HiatrackError(f"synthetic capture: {exc}") from None


def write_synthetic_capture(out: str | Path, capture, *, reference: str | None = None,
                            image_format: str = "png", jpeg_quality: int = 90, seed=None,
                            overwrite: bool = False) -> Path:
    """Write a :class:`~hiatrack.synth.calibration.SyntheticCapture` to ``out``.

    The folder is assembled under a temporary name beside ``out`` and renamed
    into place at the end, so an interrupted run leaves no half capture.
    """
    from hiatrack.io.board_toml import write_board
    from hiatrack.io.calibration_toml import dumps_calibration
    from hiatrack.io.frames import natural_key, write_image
    from hiatrack.synth.calibration import (
        truth_in_floor_frame,
        truth_in_reference_frame,
    )

    out, tmp = prepare_output(out, overwrite)
    ext = "." + image_format.lower().lstrip(".")
    try:
        write_board(tmp / "board.toml", capture.board)
        for cam, views in capture.intrinsics.items():
            for stem, img in views:
                write_image(tmp / "intrinsics" / cam / f"{stem}{ext}", img,
                            jpeg_quality=jpeg_quality)
        for stem, imgs in capture.extrinsics:
            for cam, img in imgs.items():
                write_image(tmp / "extrinsics" / cam / f"{stem}{ext}", img,
                            jpeg_quality=jpeg_quality)
        gt = tmp / "ground_truth"
        gt.mkdir()
        ref = reference or sorted(capture.rig.names, key=natural_key)[0]
        (gt / "calibration.toml").write_text(
            dumps_calibration(_sorted_rig(truth_in_reference_frame(capture.rig, ref))),
            encoding="utf-8")
        if capture.floor_frame is not None:
            (gt / "calibration_floor.toml").write_text(
                dumps_calibration(_sorted_rig(truth_in_floor_frame(
                    capture, f"{capture.floor_frame}{ext}"))), encoding="utf-8")
        import cv2

        scene = {
            "format": "hiatrack-synthetic-calibration",
            "format_version": 1,
            # what the bytes depend on: same seed and versions, same files
            "made_with": {"numpy": np.__version__, "opencv": cv2.__version__},
            "seed": seed,
            "reference": ref,
            "floor_frame": capture.floor_frame,
            "image_format": ext[1:],
            "jpeg_quality": jpeg_quality if ext in (".jpg", ".jpeg") else None,
            "spec": {k: (list(v) if isinstance(v, tuple) else v)
                     for k, v in asdict(capture.spec).items()},
            "board_poses": {
                key: {"R_board_to_world": np.asarray(R).tolist(),
                      "t_board_to_world_mm": np.asarray(t).tolist()}
                for key, (R, t) in capture.board_poses.items()
            },
            "room_cameras": {
                cam.name: {"rotation": cam.rvec.tolist(), "translation": cam.t.tolist()}
                for cam in capture.rig
            },
            "note": "board_poses and room_cameras are in the room frame (floor centre, +Z up, "
                    "mm; rotation = Rodrigues vector world -> camera)",
        }
        (gt / "scene.json").write_text(json.dumps(scene, indent=1) + "\n", encoding="utf-8")
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def prepare_output(out, overwrite: bool) -> tuple[Path, Path]:
    """Check that a synthetic output folder may be written (``--overwrite``
    replaces only a synthetic folder) and make its empty temporary twin,
    ``.<name>.partial`` beside it, to be renamed into place at the end.

    Returns
    -------
    out : Path
        Resolved.
    tmp : Path
    """
    out = Path(out).resolve()
    if out.exists():
        if not overwrite:
            raise HiatrackError(f"{out}: already exists (use --overwrite to replace it)")
        check_replaceable(out)
    tmp = out.with_name(f".{out.name}.partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    return out, tmp


def check_replaceable(out: Path) -> None:
    """``--overwrite`` replaces only a synthetic folder (one holding
    ``ground_truth/scene.json``), never another folder."""
    if out.is_dir() and not (out / "ground_truth" / "scene.json").is_file():
        raise HiatrackError(f"{out}: not a synthetic capture (no ground_truth/scene.json); "
                            "refusing to replace it")
    if out.exists() and not out.is_dir():
        raise HiatrackError(f"{out}: exists and is not a folder")


def _sorted_rig(rig):
    from hiatrack.io.frames import natural_key
    from hiatrack.rig import CameraRig

    cams = sorted(rig.cameras, key=lambda c: natural_key(c.name))
    return CameraRig(tuple(cams), world=rig.world)
