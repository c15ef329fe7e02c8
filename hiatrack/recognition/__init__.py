"""Movement recognition with Dynamic Time Warping (§3.6, eq. 3.16–3.22).

* :func:`dtw` — one reference against one test pattern, the path and its
  start (:mod:`~hiatrack.recognition.dtw`);
* :func:`match_stream` — the dissimilarity curve ``D(t)`` of a reference
  over an unsegmented stream, plain or fast (:mod:`~hiatrack.recognition.stream`);
* :func:`detect` — detections by threshold and non-maximum suppression;
* :class:`FeatureSpec`, :func:`parameter_names`, :func:`joint_feature_names`
  — features from pose tracks, normalized to [0, 1]
  (:mod:`~hiatrack.recognition.features`);
* :class:`Template`, :func:`train_templates`, :func:`k_medoids`,
  :func:`variance_weights` — reference patterns
  (:mod:`~hiatrack.recognition.templates`);
* :func:`classify` — 1-nearest-neighbour classification of segmented
  sequences (:mod:`~hiatrack.recognition.classify`).

The page ``docs/recognition.md`` describes the method, the options and the
command line (``hiatrack recognize``).
"""

from hiatrack.recognition.classify import Classification, classify, distance_matrix
from hiatrack.recognition.detect import Detection, detect
from hiatrack.recognition.dtw import START_WEIGHTS, DTWResult, dtw, local_distances
from hiatrack.recognition.features import (
    FeatureSpec,
    fill_gaps,
    joint_feature_names,
    lost_frames,
    make_feature_spec,
    parameter_names,
)
from hiatrack.recognition.stream import StreamConfig, StreamMatch, match_stream
from hiatrack.recognition.templates import (
    Template,
    cut,
    k_medoids,
    pattern_distances,
    train_templates,
    variance_weights,
    warp_to_reference,
)

__all__ = [
    "START_WEIGHTS", "Classification", "DTWResult", "Detection", "FeatureSpec",
    "StreamConfig", "StreamMatch", "Template", "classify", "cut", "detect", "distance_matrix",
    "dtw", "fill_gaps", "joint_feature_names", "k_medoids", "local_distances", "lost_frames",
    "make_feature_spec", "match_stream", "parameter_names", "pattern_distances",
    "train_templates", "variance_weights", "warp_to_reference",
]
