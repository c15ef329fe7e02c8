"""Tests of calibration.toml reading and writing (hiatrack.io.calibration_toml,
hiatrack.io.toml): Anipose's and Pose2Sim's files, our round trip, the exact
layout of FORMATS.md checked with the standard tomllib, and errors.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from hiatrack.camera import Camera
from hiatrack.errors import HiatrackError
from hiatrack.geometry import rodrigues_to_matrix
from hiatrack.io.calibration_toml import (
    dumps_calibration,
    loads_calibration,
    read_calibration,
    write_calibration,
)
from hiatrack.io.toml import format_value, load_toml, loads_toml
from hiatrack.rig import CameraRig

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CAMERA_KEYS = {"name", "size", "matrix", "distortions", "rotation", "translation", "fisheye"}

# As aniposelib's CameraGroup.dump writes it (the `toml` package's style,
# trailing commas and all).
ANIPOSE_TEXT = """\
[cam_0]
name = "A"
size = [ 1920, 1080,]
matrix = [ [ 1404.5, 0.0, 959.25,], [ 0.0, 1402.75, 539.5,], [ 0.0, 0.0, 1.0,],]
distortions = [ -0.215, 0.087, 0.0011, -0.0004, 0.0,]
rotation = [ 0.0, 0.0, 0.0,]
translation = [ 0.0, 0.0, 0.0,]
fisheye = false

[cam_1]
name = "B"
size = [ 1920, 1080,]
matrix = [ [ 1398.0, 0.0, 961.0,], [ 0.0, 1399.5, 541.0,], [ 0.0, 0.0, 1.0,],]
distortions = [ -0.2, 0.07, -0.0002, 0.0003, -0.01,]
rotation = [ 0.1, -1.2, 0.05,]
translation = [ 1200.5, -30.25, 450.0,]
fisheye = false

[metadata]
adjusted = false
error = 0.0
"""

# As Pose2Sim writes it: tables named after the intrinsics folders, size as
# floats, 4 distortion coefficients.
POSE2SIM_TEXT = """\
[int_cam01_img]
name = "int_cam01_img"
size = [ 1088.0, 1920.0]
matrix = [ [ 1677.4, 0.0, 543.6], [ 0.0, 1675.9, 962.1], [ 0.0, 0.0, 1.0]]
distortions = [ -0.0481, 0.1103, -0.0003, 0.0002]
rotation = [ 1.6617, 0.7122, -0.5963]
translation = [ 0.3512, 0.8315, 3.0614]
fisheye = false

[int_cam02_img]
name = "int_cam02_img"
size = [ 1088.0, 1920.0]
matrix = [ [ 1663.0, 0.0, 541.8], [ 0.0, 1662.2, 958.7], [ 0.0, 0.0, 1.0]]
distortions = [ -0.0359, 0.0711, 0.0004, -0.0001]
rotation = [ 1.2346, -1.3397, 1.0211]
translation = [ -0.9004, 0.6231, 3.4412]
fisheye = false

[metadata]
adjusted = false
error = 0.0
"""


def write(tmp_path, text, name="calibration.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def replace_in_cam_1(old, new):
    """ANIPOSE_TEXT with ``old`` replaced by ``new`` in table [cam_1] only."""
    head, tail = ANIPOSE_TEXT.split("[cam_1]")
    assert old in tail
    return head + "[cam_1]" + tail.replace(old, new, 1)


def random_rig(seed=0, dist_lengths=(5, 0, 4, 8, 12), world="cam0"):
    rng = np.random.default_rng(seed)
    cams = []
    for i, n in enumerate(dist_lengths):
        fx = rng.uniform(500, 2000)
        K = np.array([[fx, 0, rng.uniform(300, 340)], [0, fx * rng.uniform(0.9, 1.1),
                                                       rng.uniform(220, 260)], [0, 0, 1]])
        dist = rng.normal(scale=0.1, size=n)
        rvec = rng.normal(size=3)
        t = rng.normal(scale=2000, size=3)
        cams.append(Camera.from_rvec(f"cam{i}", K, dist, rvec, t,
                                     size=(int(rng.integers(100, 4000)),
                                           int(rng.integers(100, 3000)))))
    return CameraRig(tuple(cams), world=world)


def written_dist(dist):
    """What the writer stores: at least 5 coefficients (zeros appended)."""
    d = np.asarray(dist, dtype=float)
    return np.concatenate([d, np.zeros(5 - d.size)]) if d.size < 5 else d


def assert_same_camera(a, b, *, rtol_R=0.0, atol_R=0.0):
    assert a.name == b.name
    assert a.size == b.size
    np.testing.assert_array_equal(a.K, b.K)
    np.testing.assert_array_equal(written_dist(a.dist), written_dist(b.dist))
    np.testing.assert_allclose(a.R, b.R, rtol=rtol_R, atol=atol_R)
    np.testing.assert_array_equal(a.t, b.t)


# -- other programs' files -----------------------------------------------------
def test_anipose_file_loads(tmp_path):
    rig = read_calibration(write(tmp_path, ANIPOSE_TEXT))
    assert rig.names == ["A", "B"]
    assert rig.world == ""
    a, b = rig.cameras
    assert a.size == (1920, 1080)
    np.testing.assert_array_equal(a.K, [[1404.5, 0, 959.25], [0, 1402.75, 539.5], [0, 0, 1]])
    np.testing.assert_array_equal(a.dist, [-0.215, 0.087, 0.0011, -0.0004, 0.0])
    np.testing.assert_array_equal(a.R, np.eye(3))
    np.testing.assert_array_equal(a.t, [0, 0, 0])
    np.testing.assert_array_equal(b.rvec, [0.1, -1.2, 0.05])
    np.testing.assert_allclose(b.R, rodrigues_to_matrix(np.array([0.1, -1.2, 0.05])), atol=0)
    np.testing.assert_array_equal(b.t, [1200.5, -30.25, 450.0])
    np.testing.assert_array_equal(b.dist, [-0.2, 0.07, -0.0002, 0.0003, -0.01])


def test_pose2sim_file_loads(tmp_path):
    rig = read_calibration(write(tmp_path, POSE2SIM_TEXT))
    assert rig.names == ["int_cam01_img", "int_cam02_img"]
    c1, c2 = rig.cameras
    assert c1.size == (1088, 1920)
    assert all(isinstance(s, int) for s in c1.size)
    assert c1.dist.shape == (4,)
    np.testing.assert_array_equal(c2.dist, [-0.0359, 0.0711, 0.0004, -0.0001])
    np.testing.assert_array_equal(c1.K[0], [1677.4, 0.0, 543.6])
    np.testing.assert_array_equal(c2.rvec, [1.2346, -1.3397, 1.0211])
    np.testing.assert_array_equal(c2.t, [-0.9004, 0.6231, 3.4412])


def test_file_order_is_camera_order_and_name_defaults_to_table(tmp_path):
    text = ANIPOSE_TEXT.replace('name = "A"\n', "").replace("[cam_0]", "[zeta]")
    text = text.replace("[cam_1]", "[alpha]")
    rig = read_calibration(write(tmp_path, text))
    # file order, not sorted: the table without a name is called after it
    assert rig.names == ["zeta", "B"]


def test_missing_distortions_means_none(tmp_path):
    text = ANIPOSE_TEXT.replace("distortions = [ -0.215, 0.087, 0.0011, -0.0004, 0.0,]\n", "")
    rig = read_calibration(write(tmp_path, text))
    assert rig.cameras[0].dist.shape == (0,)


def test_rotation_as_matrix_is_accepted(tmp_path):
    R = rodrigues_to_matrix(np.array([0.3, 0.2, -0.4]))
    text = ANIPOSE_TEXT.replace("rotation = [ 0.1, -1.2, 0.05,]",
                                f"rotation = {format_value(R.tolist())}")
    rig = read_calibration(write(tmp_path, text))
    np.testing.assert_array_equal(rig.camera("B").R, R)
    np.testing.assert_allclose(rig.camera("B").rvec, [0.3, 0.2, -0.4], atol=1e-14)


# -- our writer -------------------------------------------------------------------
def test_write_read_round_trip(tmp_path):
    rig = random_rig(1)
    path = tmp_path / "out" / "calibration.toml"
    write_calibration(path, rig)
    back = read_calibration(path)
    assert back.names == rig.names
    assert back.world == rig.world
    for a, b in zip(rig.cameras, back.cameras):
        assert_same_camera(a, b, atol_R=1e-15)
        assert a.rvec.tobytes() == b.rvec.tobytes()


def test_round_trip_of_matrix_cameras(tmp_path):
    # cameras made from R (not rvec): written as a Rodrigues vector, R comes
    # back to rounding
    rng = np.random.default_rng(2)
    cams = []
    for i in range(4):
        R = rodrigues_to_matrix(rng.normal(size=3))
        cams.append(Camera(f"c{i}", [[800.0, 0, 320], [0, 810.0, 240], [0, 0, 1]],
                           rng.normal(scale=0.1, size=5), R, rng.normal(scale=100, size=3)))
    rig = CameraRig(tuple(cams), world="floor:000012.png")
    back = loads_calibration(dumps_calibration(rig))
    for a, b in zip(rig.cameras, back.cameras):
        assert_same_camera(a, b, atol_R=2e-15)
    assert back.world == "floor:000012.png"


def test_dumps_is_a_fixed_point(tmp_path):
    rig = random_rig(3)
    text = dumps_calibration(rig)
    assert dumps_calibration(loads_calibration(text)) == text
    path = tmp_path / "calibration.toml"
    write_calibration(path, rig)
    assert path.read_text(encoding="utf-8") == text
    write_calibration(path, read_calibration(path))
    assert path.read_text(encoding="utf-8") == text
    # another program's file, once written by us, is stable too
    ours = dumps_calibration(loads_calibration(POSE2SIM_TEXT))
    assert dumps_calibration(loads_calibration(ours)) == ours


def test_written_layout_matches_formats_md():
    rig = random_rig(4)
    text = dumps_calibration(rig)
    doc = tomllib.loads(text)
    assert list(doc) == [f"cam_{i}" for i in range(len(rig))] + ["metadata"]
    for i in range(len(rig)):
        table = doc[f"cam_{i}"]
        assert set(table) == CAMERA_KEYS
        assert table["fisheye"] is False
    assert doc["metadata"] == {"units": "mm", "world": "cam0"}
    # key order inside a table, as in FORMATS.md
    first = text.split("[cam_1]")[0].splitlines()
    keys = [line.split(" = ")[0] for line in first if " = " in line]
    assert keys == ["name", "size", "matrix", "distortions", "rotation", "translation",
                    "fisheye"]


def test_written_values_read_back_with_tomllib():
    # independent of our reader: the standard parser sees what we passed
    rig = random_rig(5)
    doc = tomllib.loads(dumps_calibration(rig))
    for i, cam in enumerate(rig.cameras):
        table = doc[f"cam_{i}"]
        assert table["name"] == cam.name
        assert table["size"] == list(cam.size)
        assert all(isinstance(s, int) for s in table["size"])
        assert table["matrix"] == cam.K.tolist()
        assert table["distortions"] == written_dist(cam.dist).tolist()
        assert table["rotation"] == cam.rvec.tolist()
        assert table["translation"] == cam.t.tolist()
        assert all(isinstance(v, float) for row in table["matrix"] for v in row)


@pytest.mark.parametrize(
    "value",
    [1e-05, 1e-300, 5e-324, -2.5e-17, -0.0, 1e16, 1.7976931348623157e308, -123456.789,
     0.1 + 0.2, 3.0, -1.0, 2.0**-40],
)
def test_awkward_floats_round_trip(value):
    rig = CameraRig((Camera.from_rvec("c", [[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]],
                                      [value, 0.0, 0.0, 0.0],
                                      [0.1, 0.2, 0.3], [value, 1.0, -1.0]),))
    text = dumps_calibration(rig)
    doc = tomllib.loads(text)
    got = doc["cam_0"]["distortions"][0]
    assert isinstance(got, float)
    assert got == value and math.copysign(1.0, got) == math.copysign(1.0, value)
    back = loads_calibration(text).cameras[0]
    assert back.dist[0].tobytes() == np.float64(value).tobytes()
    assert back.t[0].tobytes() == np.float64(value).tobytes()


@pytest.mark.parametrize(
    "value, text",
    [(True, "true"), (False, "false"), (np.bool_(True), "true"), (3, "3"), (np.int64(-7), "-7"),
     (2.0, "2.0"), (1e-05, "1e-05"), (float("inf"), "inf"), (float("-inf"), "-inf"),
     (float("nan"), "nan"), ("a\"b\\c", '"a\\"b\\\\c"'), ([1, [2.5, "x"]], '[1, [2.5, "x"]]'),
     ("ctl\x01\r", '"ctl\\u0001\\u000d"'), (np.array([1.0, 2.0]), "[1.0, 2.0]"), ((), "[]")],
)
def test_format_value(value, text):
    assert format_value(value) == text
    # and it is valid TOML that reads back as the value
    parsed = tomllib.loads(f"v = {text}")["v"]
    if isinstance(value, float) and value != value:
        assert parsed != parsed
    elif isinstance(value, np.ndarray):
        assert parsed == value.tolist()
    elif isinstance(value, tuple):
        assert parsed == list(value)
    else:
        assert parsed == value


def test_format_value_rejects_other_types():
    with pytest.raises(TypeError):
        format_value({"a": 1})
    with pytest.raises(TypeError):
        format_value(None)


@pytest.mark.parametrize("name", ['cam "front"', "back\\slash", "café ✓", "tab\there",
                                  "line\nbreak", "bell\x07", "cr\rhere", "del\x7f"])
def test_camera_names_with_special_characters_round_trip(name):
    rig = CameraRig((Camera.from_rvec(name, [[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]], [],
                                      [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),), world=name)
    text = dumps_calibration(rig)
    assert tomllib.loads(text)["cam_0"]["name"] == name
    back = loads_calibration(text)
    assert back.names == [name]
    assert back.world == name


# -- errors -------------------------------------------------------------------------
@pytest.mark.parametrize("key", ["size", "rotation", "translation"])
def test_missing_key_names_table_and_key(tmp_path, key):
    lines = [line for line in ANIPOSE_TEXT.split("[cam_1]")[1].splitlines()
             if not line.startswith(f"{key} =")]
    text = ANIPOSE_TEXT.split("[cam_1]")[0] + "[cam_1]" + "\n".join(lines) + "\n"
    path = write(tmp_path, text)
    with pytest.raises(HiatrackError) as info:
        read_calibration(path)
    msg = str(info.value)
    assert "[cam_1]" in msg and f"'{key}'" in msg and str(path) in msg


@pytest.mark.parametrize(
    "old, new, key",
    [
        ("matrix = [ [ 1398.0, 0.0, 961.0,], [ 0.0, 1399.5, 541.0,], [ 0.0, 0.0, 1.0,],]",
         "matrix = [ [ 1398.0, 0.0, 961.0,], [ 0.0, 1399.5, 541.0,],]", "matrix"),
        ("translation = [ 1200.5, -30.25, 450.0,]", "translation = [ 1200.5, -30.25,]",
         "translation"),
        ("rotation = [ 0.1, -1.2, 0.05,]", "rotation = [ 0.1, -1.2, 0.05, 0.0]", "rotation"),
        ("rotation = [ 0.1, -1.2, 0.05,]", "rotation = [[ 0.1, -1.2], [0.05, 0.0]]", "rotation"),
        ("size = [ 1920, 1080,]", "size = [ 1920,]", "size"),
        ("size = [ 1920, 1080,]", "size = [ 1920.5, 1080,]", "size"),
        ("size = [ 1920, 1080,]", "size = [ 0, 1080,]", "size"),
        ("rotation = [ 0.1, -1.2, 0.05,]", 'rotation = [ "a", "b", "c",]', "rotation"),
        ("translation = [ 1200.5, -30.25, 450.0,]", 'translation = "far away"', "translation"),
        ("matrix = [ [ 1398.0, 0.0, 961.0,], [ 0.0, 1399.5, 541.0,], [ 0.0, 0.0, 1.0,],]",
         "matrix = [ [ 1398.0, 0.0, 961.0,], [ 0.0, 1399.5,], [ 0.0, 0.0, 1.0,],]", "matrix"),
        ("translation = [ 1200.5, -30.25, 450.0,]", "translation = [ 1200.5, nan, 450.0,]",
         "translation"),
        ('name = "B"', "name = 7", "name"),
        ('name = "B"', 'name = ""', "name"),
    ],
)
def test_malformed_values_name_table_and_key(tmp_path, old, new, key):
    path = write(tmp_path, replace_in_cam_1(old, new))
    with pytest.raises(HiatrackError) as info:
        read_calibration(path)
    msg = str(info.value)
    assert "[cam_1]" in msg and f"'{key}'" in msg and str(path) in msg


@pytest.mark.parametrize(
    "old, new",
    [
        ("matrix = [ [ 1398.0, 0.0, 961.0,], [ 0.0, 1399.5, 541.0,], [ 0.0, 0.0, 1.0,],]",
         "matrix = [ [ 1398.0, 5.0, 961.0,], [ 0.0, 1399.5, 541.0,], [ 0.0, 0.0, 1.0,],]"),
        ("distortions = [ -0.2, 0.07, -0.0002, 0.0003, -0.01,]",
         "distortions = [ -0.2, 0.07, -0.0002,]"),
        ("rotation = [ 0.1, -1.2, 0.05,]",
         "rotation = [[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]"),
    ],
)
def test_invalid_camera_names_the_table(tmp_path, old, new):
    path = write(tmp_path, replace_in_cam_1(old, new))
    with pytest.raises(HiatrackError) as info:
        read_calibration(path)
    assert "[cam_1]" in str(info.value) and str(path) in str(info.value)


def test_fisheye_is_rejected(tmp_path):
    text = ANIPOSE_TEXT.replace("fisheye = false", "fisheye = true")
    with pytest.raises(HiatrackError, match="fisheye") as info:
        read_calibration(write(tmp_path, text))
    assert "[cam_0]" in str(info.value)


@pytest.mark.parametrize("units", ['"m"', '"cm"', "1000"])
def test_units_other_than_mm_are_rejected(tmp_path, units):
    text = ANIPOSE_TEXT + f"units = {units}\n"
    with pytest.raises(HiatrackError, match="units"):
        read_calibration(write(tmp_path, text))
    assert read_calibration(write(tmp_path, ANIPOSE_TEXT + 'units = "mm"\n')).names == ["A", "B"]


def test_world_must_be_a_string(tmp_path):
    with pytest.raises(HiatrackError, match="world"):
        read_calibration(write(tmp_path, ANIPOSE_TEXT + "world = 3\n"))


def test_no_camera_tables(tmp_path):
    path = write(tmp_path, '[metadata]\nunits = "mm"\n\n[notes]\nwho = "me"\n')
    with pytest.raises(HiatrackError, match="no camera") as info:
        read_calibration(path)
    assert str(path) in str(info.value)
    with pytest.raises(HiatrackError, match="no camera"):
        loads_calibration("")


def test_malformed_toml_names_the_file(tmp_path):
    path = write(tmp_path, ANIPOSE_TEXT.replace("name = \"B\"", "name = \"B"))
    with pytest.raises(HiatrackError, match="malformed TOML") as info:
        read_calibration(path)
    assert str(path) in str(info.value)
    with pytest.raises(HiatrackError, match="<track file>"):
        loads_calibration("[cam_0\n", source="<track file>")


def test_missing_and_unreadable_file(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(HiatrackError, match="not found") as info:
        read_calibration(missing)
    assert str(missing) in str(info.value)
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'[cam_0]\nname = "caf\xe9"\n')
    with pytest.raises(HiatrackError) as info:
        read_calibration(bad)
    assert str(bad) in str(info.value)


def test_duplicate_camera_names_are_rejected(tmp_path):
    path = write(tmp_path, ANIPOSE_TEXT.replace('name = "B"', 'name = "A"'))
    with pytest.raises(HiatrackError, match="unique") as info:
        read_calibration(path)
    assert "'A'" in str(info.value) or " A" in str(info.value)
    assert str(path) in str(info.value)


def test_duplicate_tables_are_malformed_toml(tmp_path):
    text = ANIPOSE_TEXT.replace("[cam_1]", "[cam_0]")
    with pytest.raises(HiatrackError, match="malformed TOML"):
        read_calibration(write(tmp_path, text))


def test_load_toml_and_loads_toml():
    doc = loads_toml('a = 1\n[t]\nb = "x"\n', "src")
    assert doc == {"a": 1, "t": {"b": "x"}}
    with pytest.raises(HiatrackError, match="^src: malformed TOML"):
        loads_toml("a = = 1", "src")
    with pytest.raises(HiatrackError, match="board file not found"):
        load_toml("/nonexistent/dir/board.toml", "board file")
