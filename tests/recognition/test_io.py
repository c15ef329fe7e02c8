"""Template and match files (hiatrack.io.template_h5, hiatrack.io.matches_h5):
the FORMATS.md layouts read back with plain h5py, round trips, CSV, errors."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from hiatrack.errors import HiatrackError
from hiatrack.io.matches_h5 import (
    Matches,
    TemplateCurve,
    read_matches,
    write_matches,
    write_matches_csv,
)
from hiatrack.io.template_h5 import read_template, write_template
from hiatrack.recognition import Detection, Template, make_feature_spec


def _template():
    spec = make_feature_spec(("l_shoulder_abduction", "l_elbow_flexion"))
    f = np.linspace(0, 1, 12).reshape(6, 2)
    return Template("elbow", f, spec, [0.5, 1.5], "t.h5 human 0 frames 2:8", 1, 0.03)


def test_template_layout_and_round_trip(tmp_path):
    t = _template()
    path = tmp_path / "T.h5"
    write_template(path, t, command="hiatrack recognize template t.h5")
    with h5py.File(path, "r") as h5:
        assert h5.attrs["format"] == "hiatrack-template"
        assert h5.attrs["format_version"] == 1 and h5.attrs["label"] == "elbow"
        assert h5.attrs["units_angle"] == "deg"
        assert h5.attrs["command"] == "hiatrack recognize template t.h5"
        assert h5["features"].shape == (6, 2) and h5["features"].dtype == np.float64
        assert [s.decode() for s in h5["feature_names"][()]] == list(t.spec.names)
        assert np.array_equal(h5["range_low"][()], t.spec.low)
        assert np.array_equal(h5["range_high"][()], t.spec.high)
    back = read_template(path)
    assert back.label == "elbow" and back.spec.names == t.spec.names
    assert np.array_equal(back.features, t.features)
    assert np.array_equal(back.weights, t.weights) and back.threshold == 0.03
    assert back.source == t.source


def test_template_errors(tmp_path):
    with pytest.raises(HiatrackError, match="not found"):
        read_template(tmp_path / "none.h5")
    (tmp_path / "x.h5").write_text("no")
    with pytest.raises(HiatrackError, match="not an HDF5"):
        read_template(tmp_path / "x.h5")
    with h5py.File(tmp_path / "y.h5", "w") as h5:
        h5.attrs["format"] = "hiatrack-track"
    with pytest.raises(HiatrackError, match="expected 'hiatrack-template'"):
        read_template(tmp_path / "y.h5")
    with h5py.File(tmp_path / "z.h5", "w") as h5:
        h5.attrs["format"] = "hiatrack-template"
        h5.attrs["label"] = "a"
    with pytest.raises(HiatrackError, match="missing"):
        read_template(tmp_path / "z.h5")


def _matches():
    frames = np.arange(100, 110)
    D = np.full(10, np.nan)
    D[4:] = [0.5, 0.2, 0.05, 0.1, 0.3, 0.4]
    start = np.where(np.isfinite(D), frames - 3, -1)
    curves = [TemplateCurve("elbow", D, start, {"n_frames": 4, "feature_names": ["a", "b"],
                                                "threshold": 0.1}),
              TemplateCurve("wave", D * 2, start, {"n_frames": 4})]
    dets = [Detection("elbow", 103, 106, 0.05)]
    return Matches(frames, curves, dets, {"track": "t.h5", "human": 0})


def test_matches_layout_round_trip_and_csv(tmp_path):
    path = tmp_path / "m.h5"
    m = _matches()
    write_matches(path, m)
    with h5py.File(path, "r") as h5:
        assert h5.attrs["format"] == "hiatrack-matches"
        g = h5["templates/elbow"]
        assert g["dissimilarity"].dtype == np.float64 and g["dissimilarity"].shape == (10,)
        assert g["start"].dtype == np.int64
        assert np.isnan(g["dissimilarity"][0]) and g["start"][0] == -1
        det = h5["detections"][()]
        assert det.dtype.names == ("label", "start", "end", "dissimilarity")
        assert det[0]["label"].decode() == "elbow" and det[0]["end"] == 106
    back = read_matches(path)
    assert [c.label for c in back.curves] == ["elbow", "wave"]
    assert np.array_equal(back.curves[0].dissimilarity, m.curves[0].dissimilarity,
                          equal_nan=True)
    assert back.curves[0].attrs["feature_names"] == ["a", "b"]
    assert back.detections == m.detections and back.attrs["human"] == 0
    curves_csv, det_csv = write_matches_csv(path, m)
    lines = curves_csv.read_text().splitlines()
    assert lines[0] == "label,frame,dissimilarity,start" and len(lines) == 21
    assert lines[1] == "elbow,100,,-1" and lines[7] == "elbow,106,0.05,103"
    assert det_csv.read_text().splitlines() == ["label,start,end,dissimilarity",
                                                "elbow,103,106,0.05"]
    dup = Matches(m.frames, [m.curves[0], m.curves[0]], [], {})
    with pytest.raises(HiatrackError, match="repeat"):
        write_matches(tmp_path / "d.h5", dup)
