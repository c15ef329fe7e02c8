"""Render the figures of docs/body_model.md and docs/image_analysis.md.

    .venv/bin/python docs/make_figures.py [--out docs/figures]

writes ``joint_angles.png`` (the default model at rest and with each named
angle of the left arm / leg and the torso set to a few values, seen from a
fixed 3/4 front camera) and ``skeleton.png`` (the rest pose, front and side,
with the joints and the skeleton offsets labelled), and
``image_analysis.png`` (the image analysis of frame 15 of the bundled
``two-elbow-rotation`` recording, cameras FRONT and RIGHT, as in Figures
3.12–3.16; this one needs no OpenGL). Needs pyrender with
OpenGL through EGL (``libgl1 libegl1``; see docs/overlays.md). The output is
deterministic for a given Mesa / OpenCV build.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hiatrack.body import JOINT_NAMES, default_model, pose_from_dict, rest_pose
from hiatrack.camera import Camera
from hiatrack.io.frames import write_image
from hiatrack.render.mosaic import mosaic
from hiatrack.render.overlay import put_text
from hiatrack.render.shaded import ShadedRenderer, composite

TILE = (200, 236)  # joint_angles tile, pixels (w, h)
BACKGROUND = 236  # grey level behind the body
TEXT = (30, 30, 30)  # BGR

#: (angle, values, other angles held fixed so the angle shows, note)
ROWS = (
    ("l_shoulder_elevation", (0, 45, 90, 135, 180), {}, ""),
    ("l_shoulder_abduction", (-45, 0, 45, 90, 180), {"l_shoulder_elevation": 90},
     "l_shoulder_elevation = 90"),
    ("l_shoulder_twist", (-90, -45, 0, 45, 90),
     {"l_shoulder_elevation": 90, "l_elbow_flexion": 90},
     "elevation 90, elbow 90"),
    ("l_elbow_flexion", (0, 45, 90, 135), {}, ""),
    ("l_hip_elevation", (0, 30, 60, 90), {}, "l_hip_abduction = 0: sideways"),
    ("l_knee_flexion", (0, 45, 90, 135), {}, ""),
    ("torso_twist", (0, 30, 60, 90), {}, ""),
)


def _camera(name, center, target, size, f):
    w, h = size
    K = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
    return Camera.look_at(name, K, [], center, target, size=size)


def _tile(renderer, model, pose, camera, label, note):
    w, h = camera.size
    img = np.full((h, w, 3), BACKGROUND, np.uint8)
    img = composite(img, renderer.render(model, pose, camera))
    img = put_text(img, label, (5, 14), scale=0.37, color=TEXT, outline=None)
    if note:
        img = put_text(img, note, (5, 28), scale=0.32, color=(90, 90, 90), outline=None)
    return img


def joint_angles_figure(renderer, model) -> np.ndarray:
    """The labelled multiples grid: one row per angle, rest pose first."""
    standing = rest_pose((0.0, 0.0, model.standing_root_z()))
    # 3/4 front, from the subject's left (+y) and above, so that horizontal
    # directions of a raised limb stay apart in the image
    camera = _camera("THREE_QUARTER", (3000.0, 2300.0, 3200.0), (0.0, 0.0, 950.0), TILE,
                     f=370.0)
    columns = max(len(values) for _, values, _, _ in ROWS)
    tiles = []
    for angle, values, base, note in ROWS:
        for value in values:
            pose = pose_from_dict({**base, angle: value}, standing)
            tiles.append(_tile(renderer, model, pose, camera, f"{angle} = {value}", note))
        blank = np.full((TILE[1], TILE[0], 3), BACKGROUND, np.uint8)
        tiles.extend([blank] * (columns - len(values)))
    rest = _tile(renderer, model, standing, camera, "rest pose (all angles 0)",
                 "facing +x, left side +y")
    origin = camera.project(np.zeros(3))
    for axis, name in ((0, "+x"), (1, "+y")):
        tip = camera.project(np.eye(3)[axis] * 600.0)
        _arrow(rest, origin, tip, (60, 60, 60))
        rest = put_text(rest, name, (int(tip[0]) - 8, int(tip[1]) + 14), scale=0.35,
                        color=(60, 60, 60), outline=None)
    tiles[columns * 3 + columns - 1] = rest  # a free cell of the elbow row
    return mosaic(tiles, columns=columns, gap=2, background=(255, 255, 255))


def _arrow(img, a, b, color, thickness=1):
    import cv2

    shift = 4
    p = tuple(int(v) for v in np.rint(np.asarray(a) * (1 << shift)))
    q = tuple(int(v) for v in np.rint(np.asarray(b) * (1 << shift)))
    cv2.arrowedLine(img, p, q, color, thickness, cv2.LINE_AA, shift, tipLength=0.12)


def _label(img, text, x, y, color, *, align="left", target=None, scale=0.37):
    """Text whose left (or right, ``align="right"``) end is at ``x``,
    vertically centred on ``y``; with ``target`` (x, y) a thin leader line
    from that end to the target."""
    import cv2

    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    left = x - w if align == "right" else x
    if target is not None:
        end = (x + 3, y) if align == "right" else (x - 3, y)
        cv2.line(img, end, tuple(int(v) for v in np.rint(target)), (170, 170, 170), 1,
                 cv2.LINE_AA)
    return put_text(img, text, (int(left), int(y + h // 2)), scale=scale, color=color,
                    outline=(255, 255, 255))


def skeleton_figure(renderer, model) -> np.ndarray:
    """Rest pose seen from the front and from the subject's left, nearly
    orthographic (12 m away), with joints and skeleton offsets labelled."""
    import cv2

    sk = model.skeleton
    pose = rest_pose((0.0, 0.0, model.standing_root_z()))
    joints = model.joints(pose)
    J = {name: joints[i] for i, name in enumerate(JOINT_NAMES)}
    J["neck_center"] = J["neck"] + sk.neck_center
    size, f, far = (460, 520), 2300.0, 12000.0
    target = (0.0, 0.0, 930.0)
    front = _camera("FRONT", (far, 0.0, 930.0), target, size, f)
    side = _camera("SIDE", (0.0, far, 930.0), target, size, f)

    def vec(v):
        return "(" + ", ".join(f"{x:g}" for x in v) + ")"

    offset_color, joint_color = (150, 40, 0), (0, 0, 170)
    left_x, right_x = 168, 300
    panels = []
    for camera in (front, side):
        img = np.full((size[1], size[0], 3), 255, np.uint8)
        img = composite(img, renderer.render(model, pose, camera), alpha=0.45)
        px = {name: camera.project(p) for name, p in J.items()}
        if camera is front:
            offsets = (  # (from, to, label, side, dy px)
                ("neck", "head", f"head {vec(sk.head)}", "right", -8),
                ("neck", "neck_center", f"neck_center {vec(sk.neck_center)}", "right", 8),
                ("root", "neck", f"neck {vec(sk.neck)}", "right", 0),
                ("root", "l_hip", f"hip {vec(sk.hip)}", "right", 0),
                ("root", "l_shoulder", f"shoulder {vec(sk.shoulder)}", "left", -34),
                ("l_shoulder", "l_elbow", f"upper_arm_length {sk.upper_arm_length:g}",
                 "left", 0),
                ("l_elbow", "l_wrist", f"lower_arm_length {sk.lower_arm_length:g}",
                 "left", 0),
                ("l_hip", "l_knee", f"upper_leg_length {sk.upper_leg_length:g}", "left", 0),
                ("l_knee", "l_ankle", f"lower_leg_length {sk.lower_leg_length:g}",
                 "left", 0),
            )
            for a, b, _, _, _ in offsets:
                _arrow(img, px[a], px[b], offset_color, 2 if a == "root" else 1)
            for a, b, text, align, dy in offsets:
                mid = (px[a] + px[b]) / 2
                x = left_x if align == "right" else right_x
                img = _label(img, text, x, int(mid[1] + dy), offset_color, align=align,
                             target=mid)
            title = "front (camera on +x): offsets, mm, torso frame (x, y, z)"
            axes = "+y ->  (subject's left)    +z up"
        else:
            on_left = ("head", "neck", "root", "l_hip")
            for name in ("head", "neck", "root", "l_hip", "l_shoulder", "l_elbow", "l_wrist",
                         "l_knee", "l_ankle"):
                x, y = px[name]
                if name in on_left:
                    img = _label(img, name, int(x - 10), int(y), joint_color, align="right")
                else:
                    img = _label(img, name, int(x + 10), int(y), joint_color)
            title = "left side (camera on +y): joints (JOINT_NAMES)"
            axes = "<- +x  (forward)    +z up"
        for name, p in px.items():
            c = offset_color if name == "neck_center" else joint_color
            cv2.circle(img, tuple(int(v) for v in np.rint(p)), 4 if c == joint_color else 3,
                       c, -1, cv2.LINE_AA)
        img = put_text(img, title, (6, 16), scale=0.38, color=TEXT, outline=None)
        img = put_text(img, axes, (6, size[1] - 8), scale=0.36, color=(90, 90, 90),
                       outline=None)
        panels.append(img)
    return mosaic(panels, columns=2, gap=4, background=(200, 200, 200))


def image_analysis_figure() -> np.ndarray:
    """Original, edges, foreground edges, robust axis and edge assignment of
    frame 15 of fixtures/two-elbow-rotation (FRONT and RIGHT; the true pose
    as the prediction)."""
    import sys

    root = Path(__file__).resolve().parent.parent
    sys.path.insert(0, str(root))
    from hiatrack.imaging.analysis import analyze_view
    from hiatrack.imaging.axis import robust_axis
    from hiatrack.imaging.debug import debug_pictures
    from tests.imaging.conftest import load_recording

    rec = load_recording("two-elbow-rotation")
    t = 15
    truth = rec.truth(t)
    names = ("original", "edges", "foreground_edges", "axis", "assignment")
    tiles, labels = [], []
    for cam in ("FRONT", "RIGHT"):
        i = rec.rig.names.index(cam)
        image = rec.frame(cam, t)
        a = analyze_view(image, rec.backgrounds[cam], predicted=truth[i], camera=cam)
        pics = debug_pictures(image, a, predicted=truth[i],
                              axis_fit=robust_axis(a.foreground.mask, rng=t))
        tiles += [pics[n] for n in names]
        labels += [f"{cam} {n.replace('_', ' ')}" for n in names]
    return mosaic(tiles, labels, columns=len(names), gap=2)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures")
    args = parser.parse_args(argv)
    model = default_model()
    with ShadedRenderer(n_u=25, n_v=36) as renderer:
        figures = {"joint_angles.png": joint_angles_figure(renderer, model),
                   "skeleton.png": skeleton_figure(renderer, model)}
    figures["image_analysis.png"] = image_analysis_figure()
    for name, img in figures.items():
        path = args.out / name
        write_image(path, img)
        print(f"{path}: {img.shape[1]}x{img.shape[0]}, {path.stat().st_size // 1024} KB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
