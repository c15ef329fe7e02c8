"""Movement templates in HDF5 (FORMATS.md, "Movement templates and matches";
``format = "hiatrack-template"``).

* ``/features`` (M, k) float64: normalized feature vectors, a row per frame;
* ``/feature_names`` (k,) str: pose parameters or ``<joint>.<axis>``;
* ``/range_low``, ``/range_high`` (k,) float64: the normalization ranges
  used (deg, mm): a value v is stored as ``(v - low) / (high - low)``;
* ``/weights`` (k,) float64: dimension weights of eq. 3.16 (extension; ones
  where absent).

Root attributes: ``label``, ``normalization`` (``"limits"`` or ``"data"``),
``source`` (where it was cut), ``members`` (training patterns of its group),
``threshold`` (suggested, where known), and the provenance of every HDF5
file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hiatrack.errors import HiatrackError
from hiatrack.io.atomic import atomic_path
from hiatrack.io.common import provenance

FORMAT = "hiatrack-template"
FORMAT_VERSION = 1


def write_template(path: str | Path, template, *, command: str | None = None) -> None:
    """Write a :class:`~hiatrack.recognition.templates.Template` atomically."""
    import h5py

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as h5:
            for key, value in provenance(FORMAT, FORMAT_VERSION, command).items():
                h5.attrs[key] = value
            h5.attrs["units_length"] = "mm"
            h5.attrs["units_angle"] = "deg"
            h5.attrs["label"] = template.label
            h5.attrs["normalization"] = template.spec.normalization
            h5.attrs["source"] = template.source
            h5.attrs["members"] = int(template.members)
            if template.threshold is not None:
                h5.attrs["threshold"] = float(template.threshold)
            h5.create_dataset("features", data=template.features)
            h5.create_dataset("feature_names", data=np.array(template.spec.names, dtype=object),
                              dtype=h5py.string_dtype("utf-8"))
            h5.create_dataset("range_low", data=template.spec.low)
            h5.create_dataset("range_high", data=template.spec.high)
            h5.create_dataset("weights", data=template.weights)


def read_template(path: str | Path):
    """Load a template; errors name the file and what is wrong.

    Returns
    -------
    Template
    """
    from hiatrack.io.common import open_h5
    from hiatrack.recognition.features import FeatureSpec
    from hiatrack.recognition.templates import Template

    path = Path(path)
    with open_h5(path, FORMAT, "template") as h5:
        try:
            features = h5["features"][()]
            names = [s.decode() if isinstance(s, bytes) else str(s)
                     for s in h5["feature_names"][()]]
            low = h5["range_low"][()]
            high = h5["range_high"][()]
            weights = h5["weights"][()] if "weights" in h5 else None
            label = _text(h5.attrs["label"])
        except KeyError as exc:
            raise HiatrackError(f"{path}: missing dataset or attribute ({exc})") from None
        normalization = _text(h5.attrs.get("normalization", "limits"))
        source = _text(h5.attrs.get("source", ""))
        members = int(h5.attrs.get("members", 1))
        threshold = h5.attrs.get("threshold")
    try:
        spec = FeatureSpec(tuple(names), low, high, normalization)
        return Template(label, features, spec, weights, source, members,
                        None if threshold is None else float(threshold))
    except HiatrackError as exc:
        raise HiatrackError(f"{path}: {exc}") from None


def _text(v) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)
