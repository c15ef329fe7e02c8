"""``hiatrack recognize template`` and ``hiatrack recognize match``: load a pose
track, cut or match templates (:mod:`hiatrack.recognition`), save.

Frames on the command line and in the output files are the track's frame
numbers (its ``/frames``); ``--frames A:B`` is ``A … B-1`` like the other
``START:STOP`` options of hiatrack.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError

log = logging.getLogger(__name__)

#: Detection threshold on D when neither --threshold nor the template gives one:
#: a tenth of each feature's range, on average over the path.
DEFAULT_THRESHOLD = 0.1


def parse_frame_range(text: str) -> tuple[int, int]:
    """``"A:B"`` to ``(A, B)``, B exclusive, ``A < B``."""
    try:
        a, b = (int(v) for v in str(text).split(":"))
    except ValueError:
        raise HiatrackError(f"--frames: expected START:STOP (e.g. 10:25), got {text!r}") \
            from None
    if not a < b:
        raise HiatrackError(f"--frames {text}: START must be smaller than STOP")
    return a, b


def _human(track, path, human: int) -> int:
    if not 0 <= human < track.n_humans:
        raise HiatrackError(f"{path}: human {human} not in the track (it holds "
                            f"{track.n_humans}: 0..{track.n_humans - 1})")
    return human


def stream_features(track, human: int, spec, *, fill_gap: int = 0):
    """A track's normalized features for one human, lost frames NaN.

    Returns
    -------
    features : (T, k) float64
    lost : (T,) bool
    """
    from hiatrack.recognition.features import fill_gaps, lost_frames, raw_features

    raw = raw_features(spec.names, track.poses[human], track.joints[human])
    lost = lost_frames(raw, track.status[human])
    raw[lost] = np.nan
    if fill_gap > 0:
        raw, lost = fill_gaps(raw, lost, fill_gap)
    return spec.normalize(raw), lost


# -- template -------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class TemplateOptions:
    """Options of :func:`run_template`.

    Attributes
    ----------
    params : str or None
        Pose parameters (comma-separated names or globs).
    joints : str or None
        Joints whose positions relative to the root are features.
    frames : tuple of (int, int)
        One or more frame ranges ``(A, B)``, B exclusive: the training
        patterns.
    label : str
    human : int
    normalization : {"limits", "data"}
    clusters : int
        K reference patterns from the training patterns.
    weighting : bool
        Dimension weights from the variance of the warped members.
    fill_gaps : int
        Bridge lost runs of at most this many frames.
    command : str or None
    """

    params: str | None
    joints: str | None
    frames: tuple
    label: str
    human: int = 0
    normalization: str = "limits"
    clusters: int = 1
    weighting: bool = True
    fill_gaps: int = 0
    command: str | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class TemplateOutcome:
    templates: list
    paths: list


def run_template(track_path, output, options: TemplateOptions) -> TemplateOutcome:
    """Cut training patterns from a track and write K template files.

    With one cluster the template goes to ``output``; with K > 1 to
    ``<stem>-1.h5 … <stem>-K.h5`` beside it, labelled ``<label>-1 …``.
    """
    from hiatrack.io.template_h5 import write_template
    from hiatrack.io.track_h5 import read_track
    from hiatrack.recognition.features import (
        fill_gaps,
        joint_feature_names,
        lost_frames,
        make_feature_spec,
        parameter_names,
        raw_features,
    )
    from hiatrack.recognition.templates import check_label, cut, train_templates

    check_label(options.label)
    if not options.frames:
        raise HiatrackError("give at least one --frames START:STOP")
    track_path, output = Path(track_path), Path(output)
    track = read_track(track_path)
    h = _human(track, track_path, options.human)
    names = parameter_names(options.params) + joint_feature_names(options.joints)
    if not names:
        raise HiatrackError("no features: give --params and/or --joints")
    raw = raw_features(names, track.poses[h], track.joints[h])
    lost = lost_frames(raw, track.status[h])
    raw[lost] = np.nan
    if options.fill_gaps > 0:
        raw, lost = fill_gaps(raw, lost, options.fill_gaps)
    spec = make_feature_spec(names, normalization=options.normalization, training=raw)
    features = spec.normalize(raw)
    patterns, sources = [], []
    for a, b in options.frames:
        patterns.append(cut(features, track.frames, lost, a, b))
        sources.append(f"{track_path.name} human {h} frames {a}:{b}")
    if options.clusters > len(patterns):
        raise HiatrackError(f"--clusters {options.clusters}: only {len(patterns)} training "
                            "pattern(s) (give one --frames per pattern)")
    templates = train_templates(patterns, options.label, spec, n_clusters=options.clusters,
                                weighting=options.weighting, sources=sources)
    if len(templates) == 1:
        paths = [output]
    else:
        paths = [output.with_name(f"{output.stem}-{g + 1}{output.suffix or '.h5'}")
                 for g in range(len(templates))]
    for t, p in zip(templates, paths):
        write_template(p, t, command=options.command)
    return TemplateOutcome(templates, paths)


# -- match ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class MatchOptions:
    """Options of :func:`run_match`.

    Attributes
    ----------
    human : int
    threshold : float or None
        Detection threshold on D; None: each template's suggested one, else
        :data:`DEFAULT_THRESHOLD`.
    window : int or None
        N; None: ``2M - 1``.
    every : int
        t*: evaluate every t*-th frame.
    prune : bool
        Skip frames whose lower bound exceeds the threshold.
    start_weight : {"eq3.19", "unit"}
    engine : {"fast", "plain", "windows", "incremental", "numba"}
    weighted : bool
        Use the templates' dimension weights.
    fill_gaps : int
    csv : bool
    plot : Path or None
    progress : bool
    command : str or None
    """

    human: int = 0
    threshold: float | None = None
    window: int | None = None
    every: int = 1
    prune: bool = False
    start_weight: str = "eq3.19"
    engine: str = "fast"
    weighted: bool = True
    fill_gaps: int = 0
    csv: bool = False
    plot: Path | None = None
    progress: bool = True
    command: str | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class TemplateSummary:
    label: str
    path: Path
    n_frames: int
    threshold: float
    best_dissimilarity: float
    best_frame: int
    best_start: int
    engine: str


@dataclasses.dataclass(frozen=True, eq=False)
class MatchOutcome:
    output: Path
    n_frames: int
    lost: int
    summaries: list
    detections: list
    csv_paths: tuple = ()
    plot: Path | None = None


def run_match(track_path, template_paths, output, options: MatchOptions) -> MatchOutcome:
    """Match templates over a track; write the match file (and CSV, plot)."""
    from tqdm import tqdm

    from hiatrack.io.matches_h5 import Matches, TemplateCurve, write_matches, write_matches_csv
    from hiatrack.io.template_h5 import read_template
    from hiatrack.io.track_h5 import read_track
    from hiatrack.recognition.detect import Detection, detect
    from hiatrack.recognition.stream import StreamConfig, match_stream

    track_path, output = Path(track_path), Path(output)
    if not template_paths:
        raise HiatrackError("give at least one template file")
    track = read_track(track_path)
    h = _human(track, track_path, options.human)
    T = track.frames.shape[0]
    templates = [read_template(p) for p in template_paths]
    seen = {}
    for p, t in zip(template_paths, templates):
        if t.label in seen:
            raise HiatrackError(f"{p}: label {t.label!r} is also the label of {seen[t.label]}; "
                                "labels must differ")
        seen[t.label] = p
        if t.n_frames > T:
            raise HiatrackError(f"{p}: template {t.label} ({t.n_frames} frames) is longer than "
                                f"the stream ({T} frames of {track_path})")
    frames = track.frames
    curves, detections, summaries = [], [], []
    lost_any = np.zeros(T, bool)
    bar = tqdm(total=T * len(templates), unit="frame", desc="recognize",
               disable=None if options.progress else True)
    try:
        for p, t in zip(template_paths, templates):
            X, lost = stream_features(track, h, t.spec, fill_gap=options.fill_gaps)
            lost_any |= lost
            threshold = (options.threshold if options.threshold is not None
                         else t.threshold if t.threshold is not None else DEFAULT_THRESHOLD)
            config = StreamConfig(window=options.window, start_weight=options.start_weight,
                                  every=options.every,
                                  prune_above=threshold if options.prune else None,
                                  engine=options.engine)
            weights = t.weights if options.weighted else None
            done = [0]

            def progress(n, done=done):
                done[0] += n
                bar.update(n)

            m = match_stream(t.features, X, weights=weights, config=config, progress=progress)
            bar.update(T - done[0])
            start_frames = np.where(m.start >= 0, frames[np.maximum(m.start, 0)], -1)
            curves.append(TemplateCurve(t.label, np.asarray(m.dissimilarity), start_frames, {
                "template": str(p), "n_frames": t.n_frames, "feature_names": list(t.spec.names),
                "window": m.window, "start_weight": options.start_weight,
                "threshold": float(threshold), "weighted": bool(options.weighted),
                "engine": m.engine}))
            for d in detect(m.dissimilarity, m.start, threshold, label=t.label):
                detections.append(Detection(d.label, int(frames[d.start]), int(frames[d.end]),
                                            d.dissimilarity))
            D = m.dissimilarity
            if np.isfinite(D).any():
                b = int(np.nanargmin(D))
                best = (float(D[b]), int(frames[b]), int(frames[m.start[b]]))
            else:
                best = (float("nan"), -1, -1)
            summaries.append(TemplateSummary(t.label, Path(p), t.n_frames, float(threshold),
                                             *best, m.engine))
    finally:
        bar.close()
    detections.sort(key=lambda d: (d.start, d.end, d.label))
    matches = Matches(frames, curves, detections, {"track": str(track_path), "human": h})
    write_matches(output, matches, command=options.command)
    csv = write_matches_csv(output, matches) if options.csv else ()
    if options.plot is not None:
        from hiatrack.io.frames import write_image
        from hiatrack.recognition.plot import match_figure

        image = match_figure([(t.label, t.features, t.spec.names) for t in templates], frames,
                             [(c.label, c.dissimilarity) for c in curves], detections,
                             [s.threshold for s in summaries])
        write_image(options.plot, image)
    return MatchOutcome(output, T, int(lost_any.sum()), summaries, detections, tuple(csv),
                        options.plot)
