"""Load–call–save of ``hiatrack acquire-model``: read the acquisition
folder, fit the model (:func:`hiatrack.acquisition.fit.acquire`, a progress
bar over the parts), write ``model.json`` and optionally the rest-pose mesh
and the overlay pictures (Figures 3.2 and 3.3)."""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class AcquireSummary:
    """What a run did: output paths, view names, the angle between them
    (degrees), the model's standing height (mm), the mean final contour
    distance over the shapes (mm), seconds, and notes (e.g. why the shaded
    rendering was skipped)."""

    output: Path
    front: str
    side: str
    angle_deg: float
    height_mm: float
    mean_score_mm: float
    seconds: float
    written: tuple
    notes: tuple


def model_height(model) -> float:
    """Standing height (mm) of a model at rest: floor to the top of the head."""
    from hiatrack.body.pose import rest_pose

    pose = rest_pose((0.0, 0.0, model.standing_root_z()))
    vertices, _, _ = model.mesh_arrays(pose, 17, 24)
    return float(vertices[:, 2].max())


def write_overlays(out_dir: Path, inputs, result) -> tuple[list, list]:
    """Figure 3.2: each view with the fitted model's contours in white;
    Figure 3.3: a shaded rendering of the whole model (pyrender), or, where
    OpenGL is unavailable, its part labels. Returns (written, notes)."""
    from hiatrack.io.frames import write_image
    from hiatrack.render.overlay import draw_labels, label_contours
    from hiatrack.render.synthesis import Synthesizer

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = list(inputs.cameras)
    views = Synthesizer(result.model, [inputs.cameras[v] for v in names]).render(result.pose)
    written, notes = [], []
    for v, view in zip(names, views):
        image = inputs.images[v].copy()
        image[label_contours(view.labels)] = 255
        role = "front" if v == result.front else "side"
        path = out_dir / f"{role}_{v}_contours.png"
        write_image(path, image)
        written.append(path)
    cam = inputs.cameras[result.front]
    try:
        from hiatrack.render.shaded import render_shaded

        shaded = render_shaded(result.model, result.pose, cam)
        picture = np.full(shaded.bgr.shape, 255, np.uint8)
        alpha = shaded.rgba[:, :, 3:4] / 255.0
        picture = (alpha * shaded.bgr + (1 - alpha) * picture).astype(np.uint8)
    except HiatrackError as exc:
        notes.append(f"shaded rendering skipped ({exc}); wrote the part labels instead")
        picture = draw_labels(np.full(inputs.images[result.front].shape, 255, np.uint8),
                              views[names.index(result.front)].labels, alpha=1.0)
    path = out_dir / "model.png"
    write_image(path, picture)
    written.append(path)
    return written, notes


def run_acquire(folder, output, *, calibration=None, overlay=None, mesh=None,
                progress: bool = True) -> AcquireSummary:
    """``hiatrack acquire-model``: see the module docstring."""
    from tqdm import tqdm

    from hiatrack.acquisition.fit import acquire, progress_steps
    from hiatrack.body.pose import PART_COLORS_RGB, rest_pose
    from hiatrack.io.acquisition import read_acquisition
    from hiatrack.io.mesh import MESH_SUFFIXES, write_mesh
    from hiatrack.io.model_json import write_model

    output = Path(output)
    if mesh is not None and Path(mesh).suffix.lower() not in MESH_SUFFIXES:
        raise HiatrackError(f"{mesh}: mesh format must be one of {', '.join(MESH_SUFFIXES)}")
    t0 = time.perf_counter()
    inputs = read_acquisition(folder, calibration)
    bar = tqdm(total=progress_steps(), desc="fitting parts", unit="part",
               disable=None if progress else True)
    try:
        result = acquire(inputs.labels, inputs.cameras,
                         progress=lambda name: (bar.set_postfix_str(name), bar.update(1)))
    finally:
        bar.close()
    model = dataclasses.replace(result.model, name=f"acquired from {Path(folder).name}")
    result = dataclasses.replace(result, model=model)
    write_model(output, model)
    written = [output]
    if mesh is not None:
        pose = rest_pose((0.0, 0.0, model.standing_root_z()))
        vertices, faces, part_of_face = model.mesh_arrays(pose)
        write_mesh(mesh, vertices, faces, np.array(PART_COLORS_RGB, np.uint8)[part_of_face])
        written.append(Path(mesh))
    notes = []
    if overlay is not None:
        files, notes = write_overlays(Path(overlay), inputs, result)
        written += files
    for note in notes:
        log.warning(note)
    score = float(np.mean([f.score for f in result.fits.values()]))
    return AcquireSummary(output, result.front, result.side, result.view_angle_deg,
                          model_height(model), score, time.perf_counter() - t0, tuple(written),
                          tuple(notes))
