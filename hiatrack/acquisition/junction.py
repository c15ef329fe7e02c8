"""Where parts meet, placed by synthesis (pure core): the shoulders, the
hips and the head–neck–torso junction.

The labels record which surface hides which where two parts meet: the
head's underside hangs in front of the neck's top and the torso's top in
front of its bottom; the upper arm covers the torso's side at the
shoulder. The contour data of the shape search leave exactly those borders
out (every pixel with another part among its neighbours), and the region
cost lets a part's silhouette cover other parts' labels for free, so
neither sees them. With label noise the head came out squarer and shorter
(its visible lower edge 4 px high in the held-back view), the torso's top
13 mm high, or the shoulders 10 mm back and 12 mm too far apart, and the
neck strip or an upper arm lost a fifth of its area in a third view.

So the model is rendered in both views
(:class:`~hiatrack.render.synthesis.Synthesizer`, z-buffered, on a crop
around the parts concerned) and a pattern search minimizes the pixels where
the rendered and the given labels differ (:func:`label_disagreement`):

* :func:`polish_limb_roots`, per limb pair (arms, legs): the skeleton's
  shoulder (hip) offset, forward, sideways and up (both sides: the skeleton
  is symmetric), with both limbs' swings; a limb seen in one view only
  cannot tell its depth there, so its middle and end joints' depth against
  the other side's costs (:data:`SYMMETRY_WEIGHT`, :data:`SYMMETRY_MM`):
  the stance's symmetry, by which it was placed (step 2 of
  ``docs/acquisition.md``).
* :func:`polish_junction`: the head's widths, length, squareness and centre
  (height, and forward; the skeleton keeps it in the mid-plane), the neck's
  radius and the torso's top (its bottom, the limbs' joints and every other
  part stay where they are). The neck keeps its convention
  (:func:`neck_extent`) relative to the moved head and torso.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.body.pose import JOINT_NAMES, PART_NAMES, POSE_INDEX

#: The parts whose labels the head–neck–torso cost compares.
JUNCTION_PARTS = ("head", "neck", "torso")

#: The head's squareness stays within the shape search's bounds.
E1_BOUNDS = (0.1, 1.2)

#: Pixels around the parts' labels that a crop keeps.
CROP_MARGIN_PX = 12

#: A limb seen in one view only: each of its middle and end joints whose
#: depth in that view differs from the other side's by SYMMETRY_MM costs
#: as much as SYMMETRY_WEIGHT of the pixels disagreeing.
SYMMETRY_WEIGHT = 0.01
SYMMETRY_MM = 5.0

#: The limb pairs of :func:`polish_limb_roots`: skeleton offset, upper and
#: lower part, middle and end joint.
LIMB_PAIRS = {"arm": ("shoulder", "upper_arm", "lower_arm", "elbow", "wrist"),
              "leg": ("hip", "upper_leg", "lower_leg", "knee", "ankle")}


def neck_extent(gap: float) -> tuple[float, float]:
    """The neck part by convention (both its ends are hidden): from 20 % of
    the head–torso gap below the neck joint to 25 % of it above the head's
    lower end. ``gap`` is the head's lower end above the neck joint (mm,
    at least 10); returns the part's centre above the neck joint and its
    half-length ``a3``."""
    gap = max(float(gap), 10.0)
    lo, hi = -0.2 * gap, 1.25 * gap
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


@dataclasses.dataclass(frozen=True, eq=False)
class JunctionFit:
    """Result of a polish: the model and pose, the searched values, the
    cost before and after (fraction of the given pixels of the compared
    parts that disagree, plus any symmetry cost) and the renderings."""

    model: object
    pose: np.ndarray
    values: dict
    cost_before: float
    cost: float
    evaluations: int


def junction_crops(labels: dict, cameras: dict, parts=("head", "neck"),
                   margin: int = CROP_MARGIN_PX) -> list:
    """Per view, ``(camera, labels)`` cropped to the labelled pixels of
    ``parts`` plus ``margin`` (the camera's principal point moved with the
    crop); views without such pixels are left out."""
    keys = [PART_NAMES.index(p) + 1 for p in parts]
    crops = []
    for name, lab in labels.items():
        ys, xs = np.nonzero(np.isin(lab, keys))
        if ys.size == 0:
            continue
        h, w = lab.shape
        y0, y1 = max(int(ys.min()) - margin, 0), min(int(ys.max()) + margin + 1, h)
        x0, x1 = max(int(xs.min()) - margin, 0), min(int(xs.max()) + margin + 1, w)
        cam = cameras[name]
        K = np.array(cam.K, dtype=np.float64)
        K[0, 2] -= x0
        K[1, 2] -= y0
        crops.append((dataclasses.replace(cam, K=K, size=(x1 - x0, y1 - y0)),
                      np.ascontiguousarray(lab[y0:y1, x0:x1])))
    return crops


def label_disagreement(rendered: list, given: list, parts=JUNCTION_PARTS) -> float:
    """Pixels where either label image shows one of ``parts`` and the two
    differ, over the given pixels of ``parts`` (summed over views)."""
    keys = [PART_NAMES.index(p) + 1 for p in parts]
    bad = total = 0
    for r, g in zip(rendered, given):
        mine, theirs = np.isin(r, keys), np.isin(g, keys)
        bad += int(((mine | theirs) & (r != g)).sum())
        total += int(theirs.sum())
    return bad / max(total, 1)


def polish_by_synthesis(model, pose, labels: dict, cameras: dict, *, parts, crop_parts,
                        apply, start: dict, steps: dict, bounds: dict | None = None,
                        penalty=None, levels: int = 4) -> JunctionFit:
    """Pattern search over ``start`` (first ``steps``; bounds four steps
    either way unless ``bounds`` gives them) minimizing the label
    disagreement of ``parts`` between the rendered ``apply(model, pose,
    values) -> (model, pose)`` and ``labels``, on crops around the labels
    of ``crop_parts``, plus ``penalty(model, pose)`` if given."""
    from hiatrack.acquisition.shape import Param, coarse_to_fine
    from hiatrack.render.synthesis import Synthesizer

    crops = junction_crops(labels, cameras, crop_parts)
    if not crops:
        return JunctionFit(model, np.asarray(pose, dtype=np.float64), dict(start), 0.0, 0.0, 0)
    given = [g for _, g in crops]

    seen = {}  # the pattern search comes back to states it has rendered

    def objective(values):
        key = tuple(sorted(values.items()))
        if key not in seen:
            m, p = apply(model, pose, values)
            views = Synthesizer(m, [c for c, _ in crops]).render(p)
            cost = label_disagreement([v.labels for v in views], given, parts)
            seen[key] = cost + (penalty(m, p) if penalty is not None else 0.0)
        return seen[key]

    lims = {k: (start[k] - 4 * s, start[k] + 4 * s) for k, s in steps.items()}
    lims.update(bounds or {})
    before = objective(start)
    res = coarse_to_fine(objective, [Param(k, start[k], *lims[k], s) for k, s in steps.items()],
                         levels=levels)
    m, p = apply(model, pose, res.values)
    return JunctionFit(m, p, dict(res.values), before, res.score, len(seen))


def junction_model(model, pose, values: dict):
    """The model and pose with the head–neck–torso values applied: the
    head's ``a1, a2, a3, e1``, its centre moved by ``dz`` (up) and ``dx``
    (forward), the neck's radius ``r`` and the torso's top moved up by
    ``dt`` (mm). The model's own values and zero offsets give it back
    unchanged but for the neck's convention."""
    from hiatrack.body.euler import euler_zyz_to_matrix
    from hiatrack.body.model import BodyModel

    sk, shapes = model.skeleton, model.shapes
    dt = values.get("dt", 0.0)
    head = dataclasses.replace(shapes["head"], a1=values["a1"], a2=values["a2"],
                               a3=values["a3"], e1=values["e1"])
    # Head centre from the neck joint, which moves up with the torso's top.
    head_at = np.array([sk.head[0] + values["dx"], 0.0, sk.head[2] + values["dz"] - dt])
    n_center, n_a3 = neck_extent(head_at[2] - head.a3)
    neck = dataclasses.replace(shapes["neck"], a1=values["r"], a2=values["r"], a3=n_a3)
    # The torso's top moves by dt, its bottom stays: its centre (the root)
    # moves by dt / 2, and the joints hung from the root move back by as much.
    half = np.array([0.0, 0.0, 0.5 * dt])
    skeleton = dataclasses.replace(
        sk, head=head_at, neck_center=np.array([sk.neck_center[0], 0.0, n_center]),
        neck=sk.neck + half, shoulder=sk.shoulder - half, hip=sk.hip - half)
    torso = dataclasses.replace(shapes["torso"], a3=shapes["torso"].a3 + 0.5 * dt)
    R = euler_zyz_to_matrix(np.radians(pose[4]), np.radians(pose[3]), np.radians(pose[5]))
    out = np.array(pose, dtype=np.float64)
    out[0:3] = out[0:3] + R @ half
    return BodyModel({**shapes, "head": head, "neck": neck, "torso": torso}, skeleton,
                     name=model.name), out


def polish_junction(model, pose, labels: dict, cameras: dict, *, levels: int = 4) -> JunctionFit:
    """Refine the head, the neck's radius and the torso's top by the labels
    of head, neck and torso around the head and the neck in every view
    (module docstring; :func:`junction_model` gives the values' meaning).
    First steps: 4 % of the head's widths and of the neck's radius, 6 % of
    the head's length, 0.08 of ``e1``, 3 % of its dimensions for its
    centre, 1.5 % of the torso's half-length for its top."""
    head, neck, torso = (model.shapes[p] for p in ("head", "neck", "torso"))
    start = {"a1": head.a1, "a2": head.a2, "a3": head.a3, "e1": head.e1,
             "dz": 0.0, "dx": 0.0, "r": neck.a1, "dt": 0.0}
    steps = {"a1": 0.04 * head.a1, "a2": 0.04 * head.a2, "a3": 0.06 * head.a3, "e1": 0.08,
             "dz": 0.03 * head.a3, "dx": 0.03 * head.a1, "r": 0.04 * neck.a1,
             "dt": 0.015 * torso.a3}
    e1 = (max(head.e1 - 4 * steps["e1"], E1_BOUNDS[0]),
          min(head.e1 + 4 * steps["e1"], E1_BOUNDS[1]))
    return polish_by_synthesis(model, pose, labels, cameras, parts=JUNCTION_PARTS,
                               crop_parts=("head", "neck"), apply=junction_model, start=start,
                               steps=steps, bounds={"e1": e1}, levels=levels)


def limb_root_model(model, pose, values: dict, limb: str = "arm"):
    """The model and pose with the limb pair's values applied: the
    skeleton's shoulder (``limb="arm"``) or hip offset moved by ``sx, sy,
    sz`` (mm, forward, outwards on the left and so mirrored on the right,
    up) and the swings ``lp, lq, rp, rq`` of the left and right limb
    (:func:`~hiatrack.acquisition.region.limb_swing`)."""
    from hiatrack.acquisition.region import swing_angles
    from hiatrack.body.model import BodyModel

    joint = LIMB_PAIRS[limb][0]
    sk = model.skeleton
    skeleton = dataclasses.replace(
        sk, **{joint: getattr(sk, joint) + [values["sx"], values["sy"], values["sz"]]})
    out = np.array(pose, dtype=np.float64)
    for side in "lr":
        e, a = swing_angles(values[f"{side}p"], values[f"{side}q"])
        out[POSE_INDEX[f"{side}_{joint}_elevation"]] = e
        out[POSE_INDEX[f"{side}_{joint}_abduction"]] = a
    return BodyModel(model.shapes, skeleton, name=model.name), out


def polish_limb_roots(model, pose, labels: dict, cameras: dict, limb: str = "arm", *,
                      step_mm: float = 4.0, step_deg: float = 1.0,
                      levels: int = 4) -> JunctionFit:
    """Refine the shoulders' (``limb="arm"``) or the hips' offset and both
    limbs' swings by the labels of the torso and the four limb parts around
    the limbs in every view (module docstring; :func:`limb_root_model`
    gives the values' meaning). First steps ``step_mm`` and ``step_deg``."""
    from hiatrack.acquisition.region import SEEN_FRACTION, limb_swing

    joint, upper, lower, middle, end = LIMB_PAIRS[limb]
    limbs = tuple(f"{s}_{p}" for p in (upper, lower) for s in "lr")
    start = {"sx": 0.0, "sy": 0.0, "sz": 0.0}
    for side in "lr":
        start[f"{side}p"], start[f"{side}q"] = limb_swing(
            pose[POSE_INDEX[f"{side}_{joint}_elevation"]],
            pose[POSE_INDEX[f"{side}_{joint}_abduction"]])
    steps = {k: step_mm if k.startswith("s") else step_deg for k in start}
    # A limb seen in one view only keeps the other side's depth there.
    one_view = []
    for side in "lr":
        key = PART_NAMES.index(f"{side}_{upper}") + 1
        areas = {name: int((lab == key).sum()) for name, lab in labels.items()}
        seen = [name for name, a in areas.items() if a >= SEEN_FRACTION * max(areas.values())]
        if len(seen) == 1:
            axis = np.asarray(cameras[seen[0]].R, dtype=np.float64)[2]
            other = "r" if side == "l" else "l"
            pairs = [(JOINT_NAMES.index(f"{side}_{j}"), JOINT_NAMES.index(f"{other}_{j}"))
                     for j in (middle, end)]
            one_view.append((axis, pairs))

    def penalty(m, p):
        if not one_view:
            return 0.0
        joints = m.joints(p)
        return SYMMETRY_WEIGHT * sum(float(((joints[a] - joints[b]) @ axis / SYMMETRY_MM) ** 2)
                                     for axis, pairs in one_view for a, b in pairs)

    def apply(m, p, values):
        return limb_root_model(m, p, values, limb)

    return polish_by_synthesis(model, pose, labels, cameras, parts=("torso",) + limbs,
                               crop_parts=limbs, apply=apply, start=start, steps=steps,
                               penalty=penalty, levels=levels)
