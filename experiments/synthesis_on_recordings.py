"""Fast synthesis of the true poses against the bundled synthetic recordings.

For every frame and camera of a recording, the fast synthesis path
(`hiatrack.render.synthesis.Synthesizer`) draws the ground-truth poses; its
silhouette is compared with the foreground of the rendered image (pixels
that differ from the background image), and the white model contours are
drawn over the images as in the dissertation's Figures 3.11 and 3.17, in a
2 x 2 mosaic per frame written as an MP4 video (and the first frame as PNG).

Usage: python experiments/synthesis_on_recordings.py [RECORDING ...] [--out DIR]
Prints the mean and lowest silhouette IoU per recording. The IoU is bounded
by the simple background subtraction used here (blurred edges, sensor noise,
dark clothes on a dark floor), not by the synthesis, whose agreement with
the exact ray caster is measured by tests/render/test_synthesis.py.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

DEFAULT_RECORDINGS = ["two-elbow-rotation", "turn-walk", "handshake"]


def foreground(image, background, threshold=60):
    """Pixels whose colour differs from the background by more than
    ``threshold`` (sum of absolute channel differences), after a 3 x 3 median
    of the difference (sensor noise and JPEG ringing)."""
    import cv2

    diff = np.abs(image.astype(np.int16) - background.astype(np.int16)).sum(axis=2)
    diff = cv2.medianBlur(np.minimum(diff, 255).astype(np.uint8), 3)
    return diff > threshold


def shaded_first_frame(rec, model, poses, images, path):
    """The shaded mesh (pyrender) over the first frame of every camera."""
    import cv2

    from hiatrack.errors import HiatrackError
    from hiatrack.render.mosaic import mosaic
    from hiatrack.render.shaded import ShadedRenderer

    try:
        with ShadedRenderer() as renderer:
            tiles = []
            for camera, image in zip(rec.rig.cameras, images):
                for pose in poses:
                    image = renderer.overlay(image, model, pose, camera, alpha=0.7)
                tiles.append(image)
    except HiatrackError as exc:  # no OpenGL on this machine: say so, go on
        print(f"note: no shaded overlay: {exc}")
        return
    cv2.imwrite(str(path), mosaic(tiles, rec.rig.names))


def run(recording: Path, out: Path) -> dict:
    import cv2

    from hiatrack.io.frames import read_image
    from hiatrack.io.model_json import loads_model
    from hiatrack.io.recording import open_recording
    from hiatrack.io.track_h5 import read_track
    from hiatrack.io.video import FrameWriter
    from hiatrack.render.mosaic import mosaic
    from hiatrack.render.overlay import draw_contours
    from hiatrack.render.synthesis import Synthesizer

    rec = open_recording(recording)
    track = read_track(recording / "ground_truth" / "track.h5")
    model = loads_model(track.attrs["model"], "track model")
    synth = Synthesizer(model, rec.rig.cameras)
    backgrounds = {name: read_image(path) for name, path in rec.backgrounds.items()}
    frames = {name: list(src.iter_frames()) for name, src in rec.sources.items()}
    ious = []
    out.mkdir(parents=True, exist_ok=True)
    video = out / f"{recording.name}_overlay.mp4"
    with FrameWriter(video, fps=float(track.attrs.get("fps", 25.0))) as writer:
        for t in range(rec.n_frames):
            views = synth.render(track.poses[:, t])
            tiles = []
            for cam, view in zip(rec.rig.names, views):
                image = frames[cam][t][2]
                fg = foreground(image, backgrounds[cam])
                model_mask = view.labels > 0
                inter = np.logical_and(fg, model_mask).sum()
                union = np.logical_or(fg, model_mask).sum()
                ious.append(inter / max(union, 1))
                tile = image
                for person in range(track.n_humans):
                    for unit in range(5):
                        tile = draw_contours(tile, view.contours[person][unit])
                tiles.append(tile)
            frame = mosaic(tiles, rec.rig.names)
            writer.write(frame)
            if t == 0:
                cv2.imwrite(str(out / f"{recording.name}_overlay_000.png"), frame)
                shaded_first_frame(rec, model, track.poses[:, 0], [f[0][2] for f in
                                                                   frames.values()],
                                   out / f"{recording.name}_shaded_000.png")
    ious = np.array(ious)
    return {"recording": recording.name, "views": len(ious), "mean_iou": float(ious.mean()),
            "min_iou": float(ious.min()), "video": str(video)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recordings", nargs="*", type=Path)
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "synthesis")
    args = parser.parse_args(argv)
    recordings = args.recordings or [ROOT / "fixtures" / n for n in DEFAULT_RECORDINGS]
    print(f"{'recording':<22} {'views':>5} {'mean IoU':>9} {'min IoU':>8}  overlay video")
    for recording in recordings:
        r = run(recording, args.out)
        print(f"{r['recording']:<22} {r['views']:>5} {r['mean_iou']:>9.3f} {r['min_iou']:>8.3f}"
              f"  {r['video']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
