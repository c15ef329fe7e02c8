"""contour.json and contours.h5 (FORMATS.md, "Contours"), and the overlays."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from hiatrack.contours.dp import SearchConfig
from hiatrack.contours.hermite import HermiteContour
from hiatrack.contours.overlay import CONTOUR_COLOUR, draw_contour, search_region
from hiatrack.contours.synthetic import cornered_shape
from hiatrack.errors import HiatrackError
from hiatrack.io.contour_json import (
    dumps_contour_json,
    loads_contour_json,
    read_contour_json,
    write_contour_json,
)
from hiatrack.io.contours_h5 import read_contours, write_contours


def test_contour_json_round_trip(tmp_path):
    c = cornered_shape((100.1, 80.3), 47.7, rotation_deg=13.0)
    path = tmp_path / "contour.json"
    write_contour_json(path, c)
    back = read_contour_json(path)
    np.testing.assert_array_equal(back.points, c.points)
    np.testing.assert_array_equal(back.tangents_in, c.tangents_in)
    np.testing.assert_array_equal(back.tangents_out, c.tangents_out)
    doc = json.loads(path.read_text())
    assert set(doc) == {"closed", "points", "tangents"} and doc["closed"] is True
    assert np.shape(doc["tangents"]) == (8, 2, 2)
    # without tangents: Catmull-Rom through the points
    smooth = loads_contour_json(dumps_contour_json(c, tangents=False))
    np.testing.assert_allclose(smooth.tangents_in, HermiteContour.from_points(c.points).tangents_in)
    open_c = loads_contour_json('{"closed": false, "points": [[0, 0], [10, 5]]}')
    assert not open_c.closed and open_c.n_segments == 1


@pytest.mark.parametrize("text,match", [
    ("[1, 2]", "JSON object"),
    ("{", "not valid JSON"),
    ('{"points": [[0, 0], [1, 0], [1, 1]]}', "closed"),
    ('{"closed": 1, "points": [[0, 0], [1, 0], [1, 1]]}', "true or false"),
    ('{"closed": true}', "points"),
    ('{"closed": true, "points": [[0, 0], [1, 0]]}', "at least 3"),
    ('{"closed": true, "points": [[0, 0], [1, 0], [1]]}', r"points\[2\]"),
    ('{"closed": true, "points": [[0, 0], [1, 0], [1, "a"]]}', r"points\[2\]"),
    ('{"closed": true, "points": [[0, 0], [1, 0], [1, 1]], "tangent": []}', "unknown key"),
    ('{"closed": true, "points": [[0, 0], [1, 0], [1, 1]], "tangents": [[[1, 0], [1, 0]]]}',
     "one"),
    ('{"closed": true, "points": [[0, 0], [1, 0], [1, 1]], '
     '"tangents": [[[1, 0], [1, 0]], [[1, 0], [1, 0]], [[1, 0]]]}', r"tangents\[2\]"),
])
def test_contour_json_errors_name_the_key(text, match):
    with pytest.raises(HiatrackError, match=match) as info:
        loads_contour_json(text, "init.json")
    assert str(info.value).startswith("init.json") and "\n" not in str(info.value)


def test_contour_json_missing_file(tmp_path):
    with pytest.raises(HiatrackError, match="not found"):
        read_contour_json(tmp_path / "nope.json")


def test_contours_h5_layout_and_round_trip(tmp_path, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    rng = np.random.default_rng(0)
    T, N, S = 3, 5, 40
    data = dict(control_points=rng.normal(size=(T, N, 2)), tangents_in=rng.normal(size=(T, N, 2)),
                tangents_out=rng.normal(size=(T, N, 2)), energy=rng.uniform(size=T),
                transform=rng.normal(size=(T, 4)), polyline=rng.normal(size=(T, S, 2)))
    path = tmp_path / "c.h5"
    write_contours(path, *data.values(), closed=True, samples_per_segment=8,
                   frame_keys=["a", "b", "c"], converged=[True, False, True],
                   match_score=[0.1, np.nan, 0.3], centre_px=[4.0, 5.0], config_json="{}",
                   polarity=-1, command="hiatrack snake x")
    with h5py.File(path, "r") as h5:  # FORMATS.md, read with plain h5py
        assert h5.attrs["format"] == "hiatrack-contours" and h5.attrs["format_version"] == 1
        for key in ("hiatrack_version", "created", "command", "units_length", "units_angle"):
            assert key in h5.attrs
        assert h5.attrs["created"].startswith("2023-11-14")
        for name, value in data.items():
            assert h5[name].shape == value.shape and h5[name].dtype == np.float64
            np.testing.assert_array_equal(h5[name][()], value)
    track = read_contours(path)
    assert track.n_frames == 3 and track.closed and track.frame_keys == ("a", "b", "c")
    np.testing.assert_array_equal(track.converged, [True, False, True])
    np.testing.assert_array_equal(track.centre_px, [4.0, 5.0])
    assert track.attrs["polarity"] == -1
    contour = track.contour(1)
    np.testing.assert_array_equal(contour.points, data["control_points"][1])
    first = path.read_bytes()
    write_contours(path, *data.values(), closed=True, samples_per_segment=8,
                   frame_keys=["a", "b", "c"], converged=[True, False, True],
                   match_score=[0.1, np.nan, 0.3], centre_px=[4.0, 5.0], config_json="{}",
                   polarity=-1, command="hiatrack snake x")
    assert path.read_bytes() == first  # bit for bit
    with pytest.raises(ValueError, match="inconsistent shapes"):
        write_contours(tmp_path / "bad.h5", data["control_points"], data["tangents_in"],
                       data["tangents_out"], data["energy"][:2], data["transform"],
                       data["polyline"], closed=True, samples_per_segment=8)
    assert not (tmp_path / "bad.h5").exists()
    with pytest.raises(HiatrackError, match="not found"):
        read_contours(tmp_path / "none.h5")
    (tmp_path / "x.h5").write_text("nope")
    with pytest.raises(HiatrackError, match="HDF5"):
        read_contours(tmp_path / "x.h5")


def test_overlay_draws_contour_points_and_search_region():
    c = cornered_shape((80.0, 60.0), 50.0)
    grey = np.full((120, 160), 50, np.uint8)
    out = draw_contour(grey, c)
    assert out.shape == (120, 160, 3) and out.dtype == np.uint8
    x, y = np.round(c.evaluate([0.5])[0]).astype(int)  # middle of the first segment
    assert tuple(out[y, x]) == pytest.approx(CONTOUR_COLOUR, abs=60)
    assert np.all(grey == 50)  # the input is untouched
    search = SearchConfig()
    curves, grid = search_region(c, search)
    assert len(curves) == 2 * c.n_segments and grid.shape == (8, 9, 2)
    for k, curve in enumerate(curves):  # the cubics keep the control points fixed
        j = k // 2
        np.testing.assert_allclose(curve[0], c.points[j])
        np.testing.assert_allclose(curve[-1], c.points[(j + 1) % 8])
    with_search = draw_contour(grey, c, search=(curves, grid))
    assert (with_search != out).any()
    assert draw_contour(np.zeros((120, 160), np.uint16), c).dtype == np.uint8
