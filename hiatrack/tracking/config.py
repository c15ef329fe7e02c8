"""Typed configuration of the tracker (§3.4, §3.5, §3.7), loadable from TOML.

Defaults are the dissertation's (§3.7): angles searched ±15 degrees in steps
of 5, positions ±10 cm in steps of 5 cm; the search space decomposed into
torso (root position, torso elevation and abduction: 5 parameters, 200
evaluations), then torso twist with both arms (9, 500), then the legs (8,
400). Each stage is scored on the edges of the body units its parameters
belong to.

TOML layout (every key optional; unknown keys are rejected)::

    prediction = "constant"        # or "velocity", "acceleration"
    prediction_window = 4          # T of the constant-acceleration fit
    facing_frames = 4              # several people: frames a close other facing is followed
    facing_margin = 1.25           # ... when its score is within this factor of the best's
    [search]
    angle_step = 5.0
    angle_bound = 15.0
    position_step = 50.0
    position_bound = 100.0
    rotations = "local"            # or "euler": how joint rotations are stepped
    reassign = true                # re-assign edges with the pose found before each stage
    passes = 2                     # runs of the whole decomposition per frame
    refine = 0.5                   # steps and bounds of pass i scaled by refine ** i
    steps = { root_z = 25.0 }      # per-parameter overrides
    bounds = { torso_twist = 30.0 }
    [[search.stage]]               # the decomposition, in search order
    name = "torso"
    parameters = ["root_x", "root_y", "root_z", "torso_elevation", "torso_abduction"]
    budget = 200
    [[search.stage]]
    ...
    [chamfer]
    threshold = 20.0
    [analysis]
    filter_threshold_px = 15.0
    assignment_ratio = 0.8
    [analysis.foreground]
    threshold_sigma = 5.0
    [lost]
    score_px = 6.0
    ratio = 2.5
    overlap = 0.75
    overlap_ratio = 0.9
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hiatrack.body.pose import POSE_INDEX, POSE_NAMES, UNIT_NAMES, UNIT_PARAMETERS
from hiatrack.errors import HiatrackError
from hiatrack.imaging.analysis import AnalysisConfig
from hiatrack.imaging.chamfer import ChamferConfig
from hiatrack.imaging.foreground import ForegroundConfig

PREDICTIONS = ("constant", "velocity", "acceleration")
ROTATION_CHARTS = ("local", "euler")
_POSITIONS = ("root_x", "root_y", "root_z")


def unit_of_parameter(name: str) -> int:
    """Index into UNIT_NAMES of the unit a pose parameter belongs to."""
    return next(u for u, unit in enumerate(UNIT_NAMES) if name in UNIT_PARAMETERS[unit])


@dataclasses.dataclass(frozen=True)
class SearchStage:
    """One leaf of the search-space decomposition (eq. 3.12–3.14).

    Attributes
    ----------
    name : str
    parameters : tuple of str
        Pose parameters searched in this stage (the others stay at their
        current values: best for earlier stages, predicted for later ones).
    budget : int
        Hypotheses evaluated at most.
    units : tuple of int
        Body units whose edges score the stage: those its parameters belong
        to (derived).
    """

    name: str
    parameters: tuple
    budget: int

    def __post_init__(self):
        params = tuple(self.parameters)
        unknown = [p for p in params if p not in POSE_INDEX]
        if unknown:
            raise HiatrackError(f"search stage {self.name!r}: unknown parameter(s) "
                                f"{', '.join(unknown)}; known: {', '.join(POSE_NAMES)}")
        if not params or len(set(params)) != len(params):
            raise HiatrackError(f"search stage {self.name!r}: parameters must be distinct and "
                                "not empty")
        if not (isinstance(self.budget, int) and self.budget >= 1):
            raise HiatrackError(f"search stage {self.name!r}: budget must be an integer >= 1, "
                                f"got {self.budget!r}")
        object.__setattr__(self, "parameters", params)

    @property
    def indices(self) -> np.ndarray:
        """(P,) int64 indices of the parameters in the pose vector."""
        return np.array([POSE_INDEX[p] for p in self.parameters])

    @property
    def units(self) -> tuple:
        return tuple(sorted({unit_of_parameter(p) for p in self.parameters}))


DEFAULT_STAGES = (
    SearchStage("torso", ("root_x", "root_y", "root_z", "torso_elevation", "torso_abduction"),
                200),
    SearchStage("arms", ("torso_twist",) + POSE_NAMES[6:14], 500),
    SearchStage("legs", POSE_NAMES[14:22], 400),
)


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """The discretized neighbourhood of eq. 3.11 and its decomposition.

    Attributes
    ----------
    angle_step, angle_bound : float, degrees
        η and Δ± of every angle.
    position_step, position_bound : float, mm
        η and Δ± of the root position.
    steps, bounds : dict of str to float
        Per-parameter overrides.
    stages : tuple of SearchStage
        The leaves of the decomposition tree, in search order.
    rotations : {"local", "euler"}
        How a stage moves a Z-Y-Z joint (torso, shoulder, hip) whose
        elevation and abduction it both searches. ``"euler"`` (the
        dissertation's): lattice steps add to the Euler angles.
        ``"local"`` (default): the steps are small rotations about the
        joint's own axes, ``E = E_p̂ Ry(k_e η) ∘ Rx(k_a η) ∘ Rz(k_t η)`` as one
        rotation vector, converted back to Euler angles. Near zero elevation
        (arms and legs hanging) the Euler angles are singular: a walking
        leg's abduction jumps by 100 degrees or more between frames while
        the limb turns by 5, beyond any Euler neighbourhood; in the local
        chart every direction of swing is one step away.
    reassign : bool
        Redo the model-guided filtering and edge assignment (§3.5) with the
        pose found so far before every stage after the first. The
        dissertation assigns the edges once per frame, from the prediction;
        when the prediction is several centimetres off (a walking person,
        constant prediction) edges go to the wrong units and the true pose
        scores no better than the prediction.
    passes : int
        Times the whole decomposition is run per frame and person; each
        pass starts from the previous one's result, its edges re-assigned
        with it (with ``reassign``). A stage's budget is its total over the
        passes, shared evenly.
    refine : float
        Pass ``i`` (from 0) searches with the steps and bounds scaled by
        ``refine ** i``: 0.5 makes the second pass a half-step lattice
        around the first pass's result (coarse to fine).
    """

    angle_step: float = 5.0
    angle_bound: float = 15.0
    position_step: float = 50.0
    position_bound: float = 100.0
    steps: dict = dataclasses.field(default_factory=dict)
    bounds: dict = dataclasses.field(default_factory=dict)
    stages: tuple = DEFAULT_STAGES
    rotations: str = "local"
    reassign: bool = True
    passes: int = 2
    refine: float = 0.5

    def __post_init__(self):
        if isinstance(self.passes, bool) or not isinstance(self.passes, int) or self.passes < 1:
            raise HiatrackError(f"search: passes must be an integer >= 1, got {self.passes!r}")
        if isinstance(self.refine, bool) or not isinstance(self.refine, (int, float)) \
                or not 0 < self.refine <= 1:
            raise HiatrackError(f"search: refine must be in (0, 1], got {self.refine!r}")
        if not isinstance(self.reassign, bool):
            raise HiatrackError(f"search: reassign must be true or false, got {self.reassign!r}")
        if self.rotations not in ROTATION_CHARTS:
            raise HiatrackError(f"search: rotations must be one of {', '.join(ROTATION_CHARTS)}, "
                                f"got {self.rotations!r}")
        for name in ("angle_step", "angle_bound", "position_step", "position_bound"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise HiatrackError(f"search: {name} must be a positive number, got {v!r}")
        for what in ("steps", "bounds"):
            for k, v in getattr(self, what).items():
                if k not in POSE_INDEX:
                    raise HiatrackError(f"search.{what}: unknown parameter {k!r}")
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                    raise HiatrackError(f"search.{what}.{k} must be a positive number, got {v!r}")
        if not self.stages:
            raise HiatrackError("search: at least one stage is needed")

    def step_of(self, name: str) -> float:
        if name in self.steps:
            return float(self.steps[name])
        return self.position_step if name in _POSITIONS else self.angle_step

    def bound_of(self, name: str) -> float:
        if name in self.bounds:
            return float(self.bounds[name])
        return self.position_bound if name in _POSITIONS else self.angle_bound


@dataclasses.dataclass(frozen=True)
class LostConfig:
    """When a frame's fit is judged lost (§3.4 bootstrap re-used).

    A person's frame is lost when its final score (mean undirected chamfer
    distance per unit and camera, px) exceeds ``score_px``, or exceeds
    ``ratio`` times the median score of the last ``window`` tracked frames;
    or when its silhouette overlap (the intersection over union of its
    synthesized silhouette with its share of the foreground, averaged over
    the cameras, :func:`~hiatrack.tracking.evaluate.silhouette_overlap`)
    falls under ``overlap``, or under ``overlap_ratio`` times the median
    overlap of the last ``window`` tracked frames. The chamfer score rises
    only slowly while a fit drifts off the body (its edges are re-assigned
    to the drifting pose); the silhouette shows it.

    Attributes
    ----------
    score_px : float
    ratio : float
    overlap : float
        0 turns the absolute overlap test off.
    overlap_ratio : float
        0 turns the relative overlap test off.
    window : int
    enabled : bool
    """

    score_px: float = 6.0
    ratio: float = 2.5
    overlap: float = 0.75
    overlap_ratio: float = 0.9
    window: int = 10
    enabled: bool = True

    def __post_init__(self):
        if not self.score_px > 0 or not self.ratio > 1:
            raise HiatrackError("lost: score_px must be > 0 and ratio > 1")
        if not (0 <= self.overlap < 1 and 0 <= self.overlap_ratio < 1):
            raise HiatrackError("lost: overlap and overlap_ratio must be in [0, 1)")
        if not (isinstance(self.window, int) and self.window >= 1):
            raise HiatrackError("lost: window must be an integer >= 1")


@dataclasses.dataclass(frozen=True)
class TrackConfig:
    """Everything the tracker needs besides its inputs.

    Attributes
    ----------
    search : SearchConfig
    chamfer : ChamferConfig
    analysis : AnalysisConfig
    lost : LostConfig
    prediction : {"constant", "velocity", "acceleration"}
        §3.5: the current state (default), or a first- or second-degree
        polynomial fitted to the last ``prediction_window`` states,
        extrapolated (:func:`~hiatrack.tracking.predict.predict`).
    prediction_window : int
    facing_frames : int
        Several people bootstrapped: a person's other facing from the
        facing check (:meth:`~hiatrack.tracking.tracker.Tracker.
        bootstrap_people`) whose score is within ``facing_margin`` times
        the winner's is tracked over this many first frames beside it, and
        the lower mean score decides (:meth:`~hiatrack.tracking.tracker.
        Tracker.settle_facings`); 0 turns this off.
    facing_margin : float
    """

    search: SearchConfig = SearchConfig()
    chamfer: ChamferConfig = ChamferConfig()
    analysis: AnalysisConfig = AnalysisConfig()
    lost: LostConfig = LostConfig()
    prediction: str = "constant"
    prediction_window: int = 4
    facing_frames: int = 4
    facing_margin: float = 1.25

    def __post_init__(self):
        if self.prediction not in PREDICTIONS:
            raise HiatrackError(f"prediction must be one of {', '.join(PREDICTIONS)}, got "
                                f"{self.prediction!r}")
        if not (isinstance(self.prediction_window, int) and self.prediction_window >= 3):
            raise HiatrackError("prediction_window must be an integer >= 3 (a parabola needs 3 "
                                "states)")
        if not (isinstance(self.facing_frames, int) and self.facing_frames >= 0):
            raise HiatrackError("facing_frames must be an integer >= 0")
        if not self.facing_margin >= 1.0:
            raise HiatrackError("facing_margin must be >= 1")


def _dataclass_from(cls, table: dict, where: str, **converters):
    if not isinstance(table, dict):
        raise HiatrackError(f"{where}: must be a table")
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - fields)
    if unknown:
        raise HiatrackError(f"{where}: unknown key(s) {', '.join(unknown)}; known: "
                            f"{', '.join(sorted(fields))}")
    kwargs = {}
    for k, v in table.items():
        kwargs[k] = converters[k](v) if k in converters else v
    try:
        return cls(**kwargs)
    except HiatrackError as exc:
        raise HiatrackError(f"{where}: {exc}") from None
    except TypeError as exc:
        raise HiatrackError(f"{where}: {exc}") from None


def config_from_dict(data: dict, where: str = "config") -> TrackConfig:
    """A TrackConfig from a parsed TOML table (see the module docstring)."""

    def stages(v):
        if not isinstance(v, list):
            raise HiatrackError(f"{where}: search.stage must be an array of tables")
        return tuple(_dataclass_from(SearchStage, dict(s, parameters=tuple(s.get(
            "parameters", ()))), f"{where}: search.stage[{i}]") for i, s in enumerate(v))

    data = dict(data)
    search = data.pop("search", {})
    if isinstance(search, dict) and "stage" in search:
        search = dict(search)
        search["stages"] = search.pop("stage")
    parts = {}
    if search:
        parts["search"] = _dataclass_from(SearchConfig, search, f"{where}: [search]",
                                          stages=stages)
    if "analysis" in data:
        parts["analysis"] = _dataclass_from(
            AnalysisConfig, data.pop("analysis"), f"{where}: [analysis]",
            foreground=lambda v: _dataclass_from(ForegroundConfig, v,
                                                 f"{where}: [analysis.foreground]"))
    for key, cls in (("chamfer", ChamferConfig), ("lost", LostConfig)):
        if key in data:
            parts[key] = _dataclass_from(cls, data.pop(key), f"{where}: [{key}]")
    parts.update(data)
    return _dataclass_from(TrackConfig, parts, where)


def config_to_dict(config: TrackConfig) -> dict:
    """The resolved config as a TOML-ready dict (saved beside outputs)."""
    search = dataclasses.asdict(config.search)
    search["stage"] = [{"name": s.name, "parameters": list(s.parameters), "budget": s.budget}
                       for s in config.search.stages]
    del search["stages"]
    analysis = dataclasses.asdict(config.analysis)
    analysis["foreground"] = {k: v for k, v in analysis["foreground"].items() if v is not None}
    out = {"prediction": config.prediction, "prediction_window": config.prediction_window,
           "facing_frames": config.facing_frames, "facing_margin": config.facing_margin,
           "search": search,
           "chamfer": {k: v for k, v in dataclasses.asdict(config.chamfer).items()
                       if v is not None},
           "analysis": {k: v for k, v in analysis.items() if v is not None},
           "lost": dataclasses.asdict(config.lost)}
    return out

