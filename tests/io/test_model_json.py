"""Tests of model.json reading and writing (hiatrack.io.model_json): the
round trip bit for bit, the layout of FORMATS.md ("Body model") checked with
the standard json module, and errors that name the file and the key.
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from hiatrack.body import BodyModel, SuperQuadric, default_model
from hiatrack.body.model import Skeleton
from hiatrack.errors import HiatrackError
from hiatrack.io.model_json import (
    dumps_model,
    loads_model,
    model_to_dict,
    read_model,
    write_model,
)

SHAPES = ("head", "neck", "torso", "upper_arm", "lower_arm", "upper_leg", "lower_leg")
PARAMS = ("a", "a1", "a2", "a3", "e1", "e2", "t1", "t2")
SKELETON_KEYS = {"neck", "head", "neck_center", "shoulder", "hip", "upper_arm_length",
                 "lower_arm_length", "upper_leg_length", "lower_leg_length"}

# As FORMATS.md shows it (ints where it writes ints), t1/t2 left out of some parts
FORMATS_EXAMPLE = {
    "format": "hiatrack-body-model", "format_version": 1, "units": "mm",
    "parts": {
        "head": {"a": 1.0, "a1": 90, "a2": 100, "a3": 120, "e1": 0.8, "e2": 1.0, "t1": 0.0,
                 "t2": 0.0},
        "neck": {"a": 1, "a1": 50, "a2": 50, "a3": 50, "e1": 0.3, "e2": 1},
        "torso": {"a": 1, "a1": 110, "a2": 170, "a3": 300, "e1": 0.4, "e2": 0.8, "t2": 0.1},
        "upper_arm": {"a": 1, "a1": 50, "a2": 50, "a3": 150, "e1": 0.5, "e2": 1, "t1": 0.15,
                      "t2": 0.15},
        "lower_arm": {"a": 1, "a1": 40, "a2": 40, "a3": 135, "e1": 0.5, "e2": 1},
        "upper_leg": {"a": 1, "a1": 80, "a2": 80, "a3": 215, "e1": 0.5, "e2": 1},
        "lower_leg": {"a": 1, "a1": 58, "a2": 58, "a3": 225, "e1": 0.5, "e2": 1},
    },
    "skeleton": {"neck": [0, 0, 300], "head": [0, 0, 190], "neck_center": [0, 0, 40],
                 "shoulder": [0, 200, 250], "hip": [0, 95, -290], "upper_arm_length": 300,
                 "lower_arm_length": 270, "upper_leg_length": 430, "lower_leg_length": 450},
}


def example(**changes):
    doc = copy.deepcopy(FORMATS_EXAMPLE)
    doc.update(changes)
    return doc


def odd_model() -> BodyModel:
    """A model whose floats need all 17 digits."""
    rng = np.random.default_rng(0)
    shapes = {}
    for name in SHAPES:
        shapes[name] = SuperQuadric(float(rng.uniform(0.5, 2)), *rng.uniform(10, 300, 3).tolist(),
                                    *rng.uniform(0.1, 2.0, 2).tolist(),
                                    *rng.uniform(-1, 1, 2).tolist())
    skeleton = Skeleton(neck=rng.normal(size=3) * 100, head=rng.normal(size=3) * 100,
                        neck_center=rng.normal(size=3), shoulder=rng.normal(size=3) * 200,
                        hip=rng.normal(size=3) * 100, upper_arm_length=float(np.pi * 100),
                        lower_arm_length=1 / 3, upper_leg_length=430.00000000000006,
                        lower_leg_length=449.90000000000003)
    return BodyModel(shapes, skeleton, name="subject ü 1")


def assert_same_model(a: BodyModel, b: BodyModel):
    assert a.name == b.name
    for name in SHAPES:
        assert a.shapes[name].to_dict() == b.shapes[name].to_dict(), name
    da, db = a.skeleton.to_dict(), b.skeleton.to_dict()
    assert da == db
    assert a == b


# -- round trip ----------------------------------------------------------------
@pytest.mark.parametrize("model", [default_model(), odd_model()], ids=["default", "odd"])
def test_round_trip_bit_for_bit(model, tmp_path):
    text = dumps_model(model)
    back = loads_model(text)
    assert_same_model(back, model)
    assert dumps_model(back) == text
    path = tmp_path / "model.json"
    write_model(path, model)
    assert path.read_text(encoding="utf-8") == text
    assert_same_model(read_model(path), model)
    # bit for bit: every float is the same double
    for name in SHAPES:
        for p in PARAMS:
            assert (getattr(read_model(path).shapes[name], p).hex()
                    == getattr(model.shapes[name], p).hex())
    np.testing.assert_array_equal(read_model(path).skeleton.shoulder, model.skeleton.shoulder)


def test_written_file_has_the_formats_md_layout(tmp_path):
    path = tmp_path / "model.json"
    model = default_model()
    write_model(path, model)
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc["format"] == "hiatrack-body-model"
    assert doc["format_version"] == 1 and isinstance(doc["format_version"], int)
    assert doc["units"] == "mm"
    assert doc["name"] == "default adult"
    assert list(doc["parts"]) == list(SHAPES)
    for name in SHAPES:
        assert list(doc["parts"][name]) == list(PARAMS), name
        assert all(isinstance(v, float) for v in doc["parts"][name].values())
    assert set(doc["skeleton"]) == SKELETON_KEYS
    for key in ("neck", "head", "neck_center", "shoulder", "hip"):
        assert isinstance(doc["skeleton"][key], list) and len(doc["skeleton"][key]) == 3
    assert doc["parts"]["head"] == model.shapes["head"].to_dict()
    assert doc["skeleton"]["upper_arm_length"] == model.skeleton.upper_arm_length
    assert doc == model_to_dict(model)
    # the file is text a person can read: one part or skeleton key per line
    lines = path.read_text(encoding="utf-8").splitlines()
    assert sum(line.lstrip().startswith('"upper_arm"') for line in lines) == 1
    assert len(lines) == 1 + 4 + 1 + 7 + 1 + 1 + 9 + 1 + 1
    assert path.read_text(encoding="utf-8").endswith("}\n")


def test_a_model_without_a_name_has_no_name_key():
    model = BodyModel(default_model().shapes, default_model().skeleton)
    doc = json.loads(dumps_model(model))
    assert "name" not in doc
    assert loads_model(dumps_model(model)).name == ""


def test_reads_the_formats_md_example(tmp_path):
    path = tmp_path / "model.json"
    path.write_text(json.dumps(FORMATS_EXAMPLE, indent=2), encoding="utf-8")
    model = read_model(path)
    assert model.shapes["head"] == SuperQuadric(1.0, 90.0, 100.0, 120.0, 0.8, 1.0)
    assert (model.shapes["neck"].t1, model.shapes["neck"].t2) == (0.0, 0.0)  # optional
    assert (model.shapes["torso"].t1, model.shapes["torso"].t2) == (0.0, 0.1)
    np.testing.assert_array_equal(model.skeleton.hip, [0.0, 95.0, -290.0])
    assert model.skeleton.lower_leg_length == 450.0
    assert isinstance(model.skeleton.lower_leg_length, float)
    assert model.name == ""
    # provenance keys at the top level are accepted
    doc = example(name="x", hiatrack_version="0.1", created="2024-01-01T00:00:00+00:00",
                  command="hiatrack acquire-model views")
    assert loads_model(json.dumps(doc)).name == "x"
    # units may be left out (mm)
    doc = example()
    del doc["units"]
    loads_model(json.dumps(doc))


# -- errors ----------------------------------------------------------------
def write(tmp_path, doc, name="model.json"):
    path = tmp_path / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc), encoding="utf-8")
    return path


def expect_error(tmp_path, doc, *fragments):
    path = write(tmp_path, doc)
    with pytest.raises(HiatrackError) as info:
        read_model(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return message


def test_missing_file(tmp_path):
    path = tmp_path / "nope.json"
    with pytest.raises(HiatrackError, match=r"nope\.json: model file not found"):
        read_model(path)
    with pytest.raises(HiatrackError, match="cannot read"):
        read_model(tmp_path)  # a folder
    bad = tmp_path / "latin1.json"
    bad.write_bytes(b'{"name": "J\xfcrgen"}')
    with pytest.raises(HiatrackError, match=r"latin1\.json: cannot read"):
        read_model(bad)


@pytest.mark.parametrize("text, fragment", [
    ("{", "not valid JSON"),
    ("", "not valid JSON"),
    ("[1, 2]", "expected a JSON object"),
    ('"model"', "expected a JSON object"),
])
def test_not_a_model(tmp_path, text, fragment):
    expect_error(tmp_path, text, fragment)


@pytest.mark.parametrize("changes, fragments", [
    ({"format": "hiatrack-track"}, ["format", "hiatrack-body-model", "hiatrack-track"]),
    ({"format": None}, ["format"]),
    ({"format_version": 2}, ["format_version 2", "not supported"]),
    ({"format_version": "1"}, ["format_version '1'"]),
    ({"units": "m"}, ["units", "'m'"]),
    ({"colour": "red"}, ["unknown key(s) colour"]),
    ({"parts": []}, ["'parts' must be an object"]),
    ({"skeleton": [1, 2]}, ["'skeleton' must be an object"]),
])
def test_top_level_errors(tmp_path, changes, fragments):
    expect_error(tmp_path, example(**changes), *fragments)


def test_missing_top_level_keys(tmp_path):
    for key, fragment in (("format", "format"), ("format_version", "format_version"),
                          ("parts", "parts"), ("skeleton", "skeleton")):
        doc = example()
        del doc[key]
        expect_error(tmp_path, doc, fragment)


def test_part_errors(tmp_path):
    doc = example()
    del doc["parts"]["lower_leg"]
    expect_error(tmp_path, doc, "missing lower_leg")
    doc = example()
    doc["parts"]["foot"] = doc["parts"]["head"]
    expect_error(tmp_path, doc, "unknown foot")
    doc = example()
    doc["parts"]["l_upper_arm"] = doc["parts"].pop("upper_arm")  # per-side names are not shapes
    expect_error(tmp_path, doc, "missing upper_arm", "unknown l_upper_arm")
    doc = example()
    doc["parts"]["neck"] = [1, 50, 50, 50, 0.3, 1]
    expect_error(tmp_path, doc, "parts.neck must be an object")


@pytest.mark.parametrize("part, key, value, fragment", [
    ("head", "a", -1.0, "a must be > 0"),
    ("torso", "a2", 0, "a2 must be > 0"),
    ("upper_arm", "e1", 2.5, "e1 must be in (0, 2]"),
    ("upper_arm", "e2", 0.0, "e2 must be in (0, 2]"),
    ("lower_leg", "t1", 1.5, "t1 must be in [-1, 1]"),
    ("neck", "a3", "55", "a3 must be a finite number"),
    ("neck", "a1", None, "a1 must be a finite number"),
    ("neck", "a1", [55], "a1 must be a finite number"),
])
def test_bad_part_values_name_the_part_and_key(tmp_path, part, key, value, fragment):
    doc = example()
    doc["parts"][part][key] = value
    expect_error(tmp_path, doc, f"parts.{part}", fragment)


def test_non_finite_part_value(tmp_path):
    # Python's json reads NaN and Infinity, which are not JSON but appear in files
    doc = example()
    text = json.dumps(doc).replace('"a1": 90', '"a1": NaN')
    expect_error(tmp_path, text, "parts.head", "a1 must be a finite number")


@pytest.mark.parametrize("part, change, fragment", [
    ("head", {"drop": "e2"}, "missing key(s) e2"),
    ("torso", {"drop": "a"}, "missing key(s) a"),
    ("upper_leg", {"add": "t3"}, "unknown key(s) t3"),
    ("upper_leg", {"add": "E1"}, "unknown key(s) E1"),
])
def test_missing_and_unknown_part_keys(tmp_path, part, change, fragment):
    doc = example()
    if "drop" in change:
        del doc["parts"][part][change["drop"]]
    else:
        doc["parts"][part][change["add"]] = 0.0
    expect_error(tmp_path, doc, f"parts.{part}", fragment)


@pytest.mark.parametrize("change, fragment", [
    ({"drop": "hip"}, "missing key(s) hip"),
    ({"drop": "lower_arm_length"}, "missing key(s) lower_arm_length"),
    ({"add": "knee"}, "unknown key(s) knee"),
    ({"set": ("neck", [0, 300])}, "neck must be 3 finite numbers"),
    ({"set": ("shoulder", [0, 200, None])}, "shoulder must be 3 finite numbers"),
    ({"set": ("upper_arm_length", 0)}, "upper_arm_length must be a positive length"),
    ({"set": ("upper_leg_length", -430)}, "upper_leg_length must be a positive length"),
    ({"set": ("lower_leg_length", "450")}, "lower_leg_length must be a positive length"),
])
def test_skeleton_errors_name_the_key(tmp_path, change, fragment):
    doc = example()
    if "drop" in change:
        del doc["skeleton"][change["drop"]]
    elif "add" in change:
        doc["skeleton"][change["add"]] = [0, 0, 0]
    else:
        key, value = change["set"]
        doc["skeleton"][key] = value
    expect_error(tmp_path, doc, "skeleton", fragment)


@pytest.mark.parametrize("value", [["a", "b", "c"], {"x": 1}])
def test_skeleton_offset_that_is_not_numbers_names_the_key(tmp_path, value):
    doc = example()
    doc["skeleton"]["neck_center"] = value
    expect_error(tmp_path, doc, "skeleton", "neck_center")


@pytest.mark.parametrize("where", ["part", "length", "format_version"])
def test_booleans_are_not_numbers(tmp_path, where):
    doc = example()
    if where == "part":
        doc["parts"]["head"]["a"] = True
    elif where == "length":
        doc["skeleton"]["upper_arm_length"] = True
    else:
        doc["format_version"] = True
    expect_error(tmp_path, doc)


def test_errors_of_loads_model_name_the_source():
    with pytest.raises(HiatrackError, match=r"^track\.h5 model: parts\.head: missing key"):
        doc = example()
        del doc["parts"]["head"]["a"]
        loads_model(json.dumps(doc), "track.h5 model")


# -- atomic writing ----------------------------------------------------------------
def test_write_is_atomic_and_leaves_no_temporary_file(tmp_path, monkeypatch):
    path = tmp_path / "sub" / "model.json"
    write_model(path, default_model())  # creates the folder
    assert sorted(p.name for p in path.parent.iterdir()) == ["model.json"]
    before = path.read_bytes()

    import hiatrack.io.model_json as model_json

    def broken(model):
        raise RuntimeError("disk full")

    monkeypatch.setattr(model_json, "dumps_model", broken)
    with pytest.raises(RuntimeError):
        write_model(path, odd_model())
    assert path.read_bytes() == before  # the good old file is kept
    assert sorted(p.name for p in path.parent.iterdir()) == ["model.json"]


def test_model_json_floats_are_finite_shortest_repr():
    text = dumps_model(odd_model())
    assert "NaN" not in text and "Infinity" not in text
    doc = json.loads(text)
    assert doc["skeleton"]["upper_arm_length"] == math.pi * 100
    assert "314.1592653589793" in text
