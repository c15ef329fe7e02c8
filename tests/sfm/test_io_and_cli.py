"""tracks.csv / outlines.csv / landmarks.csv and ekf.h5 round trips and
errors; `hiatrack synth head`, `hiatrack head-ekf` (filter, warp, attach)
on the command line."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from cli.main import main
from hiatrack.errors import HiatrackError
from hiatrack.io.ekf_h5 import read_ekf
from hiatrack.io.head_h5 import read_head_model, read_head_truth
from hiatrack.io.tracks_csv import (
    read_landmarks_csv,
    read_outlines_csv,
    read_tracks_csv,
    write_outlines_csv,
    write_tracks_csv,
)


def test_tracks_round_trip_and_missing(tmp_path):
    uv = np.arange(3 * 4 * 2, dtype=float).reshape(3, 4, 2) + 0.25
    uv[1, 2] = np.nan
    ids = ["2", "10", "a", "b"]
    write_tracks_csv(tmp_path / "t.csv", [5, 6, 7], ids, uv)
    tr = read_tracks_csv(tmp_path / "t.csv")
    assert tr.feature_ids == ("2", "10", "a", "b") and list(tr.frames) == [5, 6, 7]
    np.testing.assert_allclose(tr.uv, uv, equal_nan=True)
    assert tr.select_frames(6, None).frames.tolist() == [6, 7]
    with pytest.raises(HiatrackError, match="no feature 'zz'"):
        tr.index_of("zz")


@pytest.mark.parametrize("text, message", [
    ("frame,u,v\n0,1,2\n", "header must start with frame,feature,u,v"),
    ("frame,feature,u,v\n0,a,1,x\n", "line 2: v 'x' is not a number"),
    ("frame,feature,u,v\n0,a,1,2\n0,a,3,4\n", "line 3: feature 'a' appears twice"),
    ("frame,feature,u,v\n", "no tracks"),
    ("frame,feature,u,v\n1.5,a,1,2\n", "frame '1.5' is not an integer"),
])
def test_tracks_errors(tmp_path, text, message):
    p = tmp_path / "t.csv"
    p.write_text(text)
    with pytest.raises(HiatrackError, match=message):
        read_tracks_csv(p)
    with pytest.raises(HiatrackError, match="not found"):
        read_tracks_csv(tmp_path / "none.csv")


def test_outlines_round_trip(tmp_path):
    o = {3: np.array([[1.0, 2.0], [3.0, 4.5]]), 4: np.array([[5.0, 6.0]])}
    write_outlines_csv(tmp_path / "o.csv", o)
    back = read_outlines_csv(tmp_path / "o.csv")
    assert sorted(back) == [3, 4]
    np.testing.assert_allclose(back[3], o[3])


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    out = tmp_path_factory.mktemp("head") / "seq"
    rc = main(["-q", "synth", "head", str(out), "--frames", "21", "--yaw-start", "-30",
               "--yaw-end", "30", "--noise", "1"])
    assert rc == 0
    return out


def test_synth_head_layout(synthetic):
    for name in ("tracks.csv", "outlines.csv", "calibration.toml", "frontal.png",
                 "frontal_landmarks.csv", "ground_truth/truth.h5", "ground_truth/head.ply",
                 "ground_truth/features.csv"):
        assert (synthetic / name).is_file(), name
    truth = read_head_truth(synthetic / "ground_truth" / "truth.h5")
    tr = read_tracks_csv(synthetic / "tracks.csv")
    assert tr.uv.shape == (21, len(truth.feature_ids), 2)
    vis = np.all(np.isfinite(tr.uv), axis=2)
    np.testing.assert_array_equal(vis, truth.visible)
    err = np.abs(tr.uv[vis] - truth.uv_true[vis])
    assert err.max() <= 1.0 + 1e-3 and err.max() > 0.5  # uniform ±1 px noise
    assert truth.attrs["frontal_frame"] == 10
    assert set(read_landmarks_csv(synthetic / "frontal_landmarks.csv")) >= {"chin", "top"}
    assert len(read_outlines_csv(synthetic / "outlines.csv")) == 21
    assert main(["-q", "synth", "head", str(synthetic)]) == 2  # exists


def test_head_ekf_pipeline(synthetic, tmp_path, capsys):
    truth = read_head_truth(synthetic / "ground_truth" / "truth.h5")
    from hiatrack.geometry import quaternion_to_matrix

    depth0 = (quaternion_to_matrix(truth.rotation[0]) @ truth.points_head[0]
              + truth.translation[0])[2]
    out = tmp_path / "ekf.h5"
    rc = main(["head-ekf", str(synthetic / "tracks.csv"), "--calibration",
               str(synthetic / "calibration.toml"), "--fix-feature", "0", "--depth",
               f"{depth0:.3f}", "--init-depth", "1250", "--centre-depth", "1300", "-o",
               str(out), "--plot", str(tmp_path / "plots")])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "21 frames, 24 features filtered" in printed
    with h5py.File(out, "r") as h5:
        assert h5.attrs["format"] == "hiatrack-head-ekf"
        for name, shape in (("frames", (21,)), ("translation", (21, 3)), ("rotation", (21, 4)),
                            ("beta", (21,)), ("alpha", (21, 24)), ("feature_ids", (24,)),
                            ("residual_px", (21, 24)), ("state_std", (21, 31))):
            assert h5[name].shape == shape, name
        assert h5.attrs["command"].startswith("hiatrack head-ekf")
    ekf = read_ekf(out)
    np.testing.assert_allclose(np.linalg.norm(ekf.rotation, axis=1), 1.0)
    assert ekf.translation[0, 2] == pytest.approx(1300.0, abs=60)
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == [
        "residuals.png", "rotation.png", "structure.png", "translation.png"]
    # warp at the frontal frame (frame 10) and attach with an EKF started there
    ekf2 = tmp_path / "ekf_frontal.h5"
    assert main(["-q", "head-ekf", str(synthetic / "tracks.csv"), "--focal", "1700", "--size",
                 "760", "484", "--fix-feature", "0", "--depth", "1243", "--frames", "10:",
                 "--smooth", "-o", str(ekf2)]) == 0
    model = tmp_path / "model.h5"
    assert main(["head-ekf", "warp", str(synthetic / "frontal_landmarks.csv"), "--calibration",
                 str(synthetic / "calibration.toml"), "--depth", "1300", "--image",
                 str(synthetic / "frontal.png"), "--frame", "10", "-o", str(model),
                 "--mesh", str(tmp_path / "warped.ply")]) == 0
    m = read_head_model(model)
    assert m.vertex_colors is not None and m.attrs["frame"] == 10
    assert main(["head-ekf", "attach", str(ekf2), str(synthetic / "outlines.csv"), str(model),
                 "-o", str(tmp_path / "att.ply"), "--mesh", str(tmp_path / "att_mesh.ply")]) == 0
    assert (tmp_path / "att.ply").stat().st_size > 0
    assert (tmp_path / "att_mesh.ply").stat().st_size > 0
    assert main(["-q", "head-ekf", "attach", str(ekf2), str(synthetic / "outlines.csv"),
                 str(model), "--smoothed", "-o", str(tmp_path / "att_s.ply")]) == 0
    assert (tmp_path / "att_s.ply").stat().st_size > 0


def test_head_ekf_init_model(synthetic, tmp_path, capsys):
    import json

    model = tmp_path / "model.h5"
    assert main(["-q", "head-ekf", "warp", str(synthetic / "frontal_landmarks.csv"),
                 "--calibration", str(synthetic / "calibration.toml"), "--depth", "1300",
                 "--frame", "10", "-o", str(model)]) == 0
    truth = read_head_truth(synthetic / "ground_truth" / "truth.h5")
    from hiatrack.geometry import quaternion_to_matrix

    depth = (truth.points_head @ quaternion_to_matrix(truth.rotation[10]).T
             + truth.translation[10])[:, 2]
    base = ["head-ekf", str(synthetic / "tracks.csv"), "--calibration",
            str(synthetic / "calibration.toml"), "--fix-feature", "3", "--depth",
            f"{depth[3]:.2f}", "--init-model", str(model)]
    out = tmp_path / "ekf_m.h5"
    assert main([*base, "--frames", "10:", "--feature-depth", "5=1234", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    ekf = read_ekf(out)
    cfg = json.loads(ekf.attrs["config"])
    seen = int(np.sum(ekf.anchor_frame == 0))
    n_set = seen - 2  # the fixed feature and the one given explicitly keep theirs
    assert f"{n_set} feature(s) started at the depths of {model}" in printed
    assert cfg["init_model"] == str(model) and cfg["init_model_features"] == n_set
    given = dict((int(i), d) for i, d in cfg["feature_depths_mm"])
    stds = dict((int(i), d) for i, d in cfg["feature_depth_stds_mm"])
    five = list(ekf.feature_ids).index("5")
    assert given[five] == 1234.0 and five not in stds and set(stds.values()) == {20.0}
    truth_ids = list(truth.feature_ids)
    for i in stds:  # within a centimetre or two of the subject's depth
        assert abs(given[i] - depth[truth_ids.index(ekf.feature_ids[i])]) < 20.0
        # and the initial std of those features is the model's
        assert ekf.state_std[0, 7 + i] == pytest.approx(20.0)
    assert ekf.state_std[0, 7 + five] == pytest.approx(100.0)
    # without --depth the fixed feature's depth is the model's (§5.4), and
    # the model's depths are taken as they are
    from hiatrack.head.prior import model_feature_depths
    from hiatrack.io.tracks_csv import read_tracks_csv

    tracks = read_tracks_csv(synthetic / "tracks.csv").select_frames(10, None)
    m = read_head_model(model)
    pp = np.asarray(ekf.attrs["principal_point"], np.float64)
    raw = model_feature_depths(m.mesh.vertices, m.mesh.faces, tracks.uv[0] - pp,
                               float(ekf.attrs["focal_px"]))
    bare = [a for a in base if a not in ("--depth", f"{depth[3]:.2f}")]
    out2 = tmp_path / "ekf_m2.h5"
    assert main([*bare, "--frames", "10:", "-o", str(out2)]) == 0
    cfg2 = json.loads(read_ekf(out2).attrs["config"])
    fixed = tracks.index_of("3")
    assert cfg2["fixed_depth_mm"] == pytest.approx(raw[fixed])
    for i, d in cfg2["feature_depths_mm"]:
        assert d == pytest.approx(raw[int(i)])
    assert cfg2["centre_depth_mm"] == pytest.approx(m.attrs["depth_mm"])
    # with --depth the model is scaled about the camera to put the fixed
    # feature there: the depths and the rotation centre by one factor
    scale = depth[3] / raw[fixed]
    for i, d in given.items():
        if i in stds:
            assert d == pytest.approx(raw[i] * scale, rel=1e-4)
    assert cfg["centre_depth_mm"] == pytest.approx(m.attrs["depth_mm"] * scale, rel=1e-4)
    assert main([*bare[:-2], "--frames", "10:", "-o", str(tmp_path / "x.h5")]) == 2
    assert "give --depth" in capsys.readouterr().err
    # the model is fitted to frame 10: a filter started elsewhere is refused
    assert main([*base, "--frames", "5:", "-o", str(tmp_path / "x.h5")]) == 2
    err = capsys.readouterr().err
    assert "warped to frame 10 but the filter starts at frame 5" in err
    assert main([*base, "--frames", "5:15", "-o", str(tmp_path / "x.h5")]) == 2
    assert "(--frames 10:15)" in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()
    assert main([*base[:-1], str(tmp_path / "none.h5"), "--frames", "10:", "-o",
                 str(tmp_path / "x.h5")]) == 2
    assert "none.h5" in capsys.readouterr().err
    # --model-depth-std alone is refused; a model that does not record its
    # frame is used with a warning
    assert main([*bare[:-2], "--depth", "1240", "--model-depth-std", "5", "-o",
                 str(tmp_path / "x.h5")]) == 2
    assert "--model-depth-std needs --init-model" in capsys.readouterr().err
    unknown = tmp_path / "model_unknown.h5"
    assert main(["-q", "head-ekf", "warp", str(synthetic / "frontal_landmarks.csv"),
                 "--calibration", str(synthetic / "calibration.toml"), "--depth", "1300",
                 "-o", str(unknown)]) == 0
    assert main([*base[:-1], str(unknown), "--frames", "10:", "-o",
                 str(tmp_path / "u.h5")]) == 0
    assert "does not record the frame it was warped to" in capsys.readouterr().err


def test_head_ekf_errors_and_help(synthetic, tmp_path, capsys):
    base = ["head-ekf", str(synthetic / "tracks.csv"), "--focal", "1700", "--size", "760",
            "484", "--depth", "1240", "-o", str(tmp_path / "x.h5")]
    assert main([*base, "--fix-feature", "99"]) == 2
    assert "no feature '99'" in capsys.readouterr().err
    assert main(["head-ekf", str(synthetic / "tracks.csv"), "--fix-feature", "0", "--depth",
                 "1240", "-o", str(tmp_path / "x.h5")]) == 2
    assert "--calibration, or --focal and --size" in capsys.readouterr().err
    assert main(["head-ekf", "attach", str(tmp_path / "none.h5"), "a.csv", "b.h5", "-o",
                 str(tmp_path / "p.ply")]) == 2
    assert main(["head-ekf", "--help"]) == 0
    text = capsys.readouterr().out
    assert "warp" in text and "attach" in text and "--fix-feature" in text


def test_head_ekf_velocity_model_writes_velocities(synthetic, tmp_path):
    out = tmp_path / "ekf_v.h5"
    assert main(["-q", "head-ekf", str(synthetic / "tracks.csv"), "--focal", "1700", "--size",
                 "760", "484", "--fix-feature", "0", "--depth", "1240", "--motion", "velocity",
                 "-o", str(out)]) == 0
    ekf = read_ekf(out)
    assert ekf.velocity.shape == (21, 6) and np.all(np.isfinite(ekf.velocity[1:]))
    assert ekf.velocity_std.shape == (21, 6) and ekf.state_std.shape == (21, 31)
    import json

    cfg = json.loads(ekf.attrs["config"])
    assert cfg["motion_model"] == "velocity" and cfg["sigma_rotation_deg"] == 0.5


def test_head_ekf_ray_offsets_written(synthetic, tmp_path):
    out = tmp_path / "ekf_r.h5"
    assert main(["-q", "head-ekf", str(synthetic / "tracks.csv"), "--focal", "1700", "--size",
                 "760", "484", "--fix-feature", "0", "--depth", "1240", "--ray-offsets",
                 "-o", str(out)]) == 0
    ekf = read_ekf(out)
    assert ekf.ray_offset.shape == (21, 24, 2) and ekf.velocity is None
    seen = ekf.anchor_frame >= 0
    assert np.all(np.isfinite(ekf.ray_offset[-1][seen]))
    assert np.all(np.isnan(ekf.ray_offset[0][ekf.anchor_frame != 0]))
    assert ekf.state_std.shape == (21, 31)
    plain = tmp_path / "ekf.h5"
    assert main(["-q", "head-ekf", str(synthetic / "tracks.csv"), "--focal", "1700", "--size",
                 "760", "484", "--fix-feature", "0", "--depth", "1240", "-o", str(plain)]) == 0
    assert read_ekf(plain).ray_offset is None


def test_head_ekf_smooth_written(synthetic, tmp_path, capsys):
    truth = read_head_truth(synthetic / "ground_truth" / "truth.h5")
    from hiatrack.geometry import quaternion_to_matrix, rotation_angle_deg

    out = tmp_path / "ekf_s.h5"
    base = ["head-ekf", str(synthetic / "tracks.csv"), "--focal", "1700", "--size", "760",
            "484", "--fix-feature", "0", "--depth", "1240"]
    assert main([*base, "--smooth", "--smooth-sigma-rotation", "0.5", "-o", str(out),
                 "--plot", str(tmp_path / "plots")]) == 0
    printed = capsys.readouterr().out
    assert "smoothed (converged): 24 features refined" in printed
    ekf = read_ekf(out)
    assert ekf.smoothed_rotation.shape == (21, 4) and ekf.smoothed_translation.shape == (21, 3)
    assert ekf.smoothed_points_head.shape == (24, 3)
    assert ekf.attrs["smoothed_message"].startswith("smoothed (converged)")
    import json

    cfg = json.loads(ekf.attrs["config"])
    assert cfg["smooth"]["sigma_rotation_deg"] == 0.5 and cfg["smooth"]["sigma_px"] == 2.0
    # the filter's own estimates stay as they were; the smoothed track is
    # closer to the truth (±1 px noise, 3 degrees of yaw a frame)
    R_true = quaternion_to_matrix(truth.rotation) @ quaternion_to_matrix(truth.rotation[0]).T
    err_f = rotation_angle_deg(R_true, quaternion_to_matrix(ekf.rotation))
    err_s = rotation_angle_deg(R_true, quaternion_to_matrix(ekf.smoothed_rotation))
    assert err_s.max() < 2.0 and err_s.max() < err_f.max()
    R, t = ekf.pose(int(ekf.frames[5]), smoothed=True)
    np.testing.assert_allclose(t, ekf.smoothed_translation[5])
    plain = tmp_path / "ekf.h5"
    assert main(["-q", *base, "-o", str(plain)]) == 0
    with pytest.raises(HiatrackError, match="no smoothed track"):
        read_ekf(plain).pose(int(ekf.frames[5]), smoothed=True)
    assert main(["head-ekf", "attach", str(plain), str(synthetic / "outlines.csv"), "m.h5",
                 "--smoothed", "-o", str(tmp_path / "p.ply")]) == 2
    assert "no smoothed track (written without --smooth)" in capsys.readouterr().err


def test_head_ekf_lag_written(synthetic, tmp_path, capsys):
    """``--lag L``: the fixed-lag poses go to /lagged_* with the attribute
    ``lag_frames``, the filter's own datasets unchanged; ``pose(lagged=True)``
    and ``attach --lagged`` read them; a file without them is refused."""
    from hiatrack.geometry import quaternion_to_matrix, rotation_angle_deg

    truth = read_head_truth(synthetic / "ground_truth" / "truth.h5")
    base = ["head-ekf", str(synthetic / "tracks.csv"), "--focal", "1700", "--size", "760",
            "484", "--fix-feature", "0", "--depth", "1240"]
    out, plain = tmp_path / "ekf_l.h5", tmp_path / "ekf.h5"
    assert main(["-q", *base, "--lag", "4", "-o", str(out), "--plot",
                 str(tmp_path / "plots")]) == 0
    assert main(["-q", *base, "-o", str(plain)]) == 0
    ekf, ref = read_ekf(out), read_ekf(plain)
    assert ekf.attrs["lag_frames"] == 4 and "lag_frames" not in ref.attrs
    assert ref.lagged_rotation is None
    assert ekf.lagged_rotation.shape == (21, 4) and ekf.lagged_translation.shape == (21, 3)
    import json

    assert json.loads(ekf.attrs["config"])["lag_frames"] == 4
    np.testing.assert_allclose(ekf.rotation, ref.rotation, atol=1e-9)
    np.testing.assert_allclose(ekf.translation, ref.translation, atol=1e-9)
    np.testing.assert_allclose(ekf.lagged_rotation[-1], ekf.rotation[-1], atol=1e-12)
    R_true = quaternion_to_matrix(truth.rotation) @ quaternion_to_matrix(truth.rotation[0]).T
    err_f = rotation_angle_deg(R_true, quaternion_to_matrix(ekf.rotation))
    err_l = rotation_angle_deg(R_true, quaternion_to_matrix(ekf.lagged_rotation))
    assert np.sqrt(np.mean(err_l ** 2)) < np.sqrt(np.mean(err_f ** 2))
    R, t = ekf.pose(int(ekf.frames[5]), lagged=True)
    np.testing.assert_allclose(t, ekf.lagged_translation[5])
    np.testing.assert_allclose(R, quaternion_to_matrix(ekf.lagged_rotation[5]))
    with pytest.raises(HiatrackError, match="no fixed-lag track"):
        ref.pose(int(ekf.frames[5]), lagged=True)
    with pytest.raises(HiatrackError, match="not both"):
        ekf.pose(int(ekf.frames[5]), smoothed=True, lagged=True)
    assert (tmp_path / "plots" / "rotation.png").stat().st_size > 0
    model = tmp_path / "model.h5"
    assert main(["-q", "head-ekf", "warp", str(synthetic / "frontal_landmarks.csv"),
                 "--focal", "1700", "--size", "760", "484", "--depth", "1300",
                 "-o", str(model)]) == 0
    capsys.readouterr()
    for path, rc in ((out, 0), (plain, 2)):
        assert main(["-q", "head-ekf", "attach", str(path), str(synthetic / "outlines.csv"),
                     str(model), "--lagged", "-o", str(tmp_path / "p.ply")]) == rc
    assert "no fixed-lag track (written without --lag)" in capsys.readouterr().err
    assert main([*base, "--lag", "-1", "-o", str(tmp_path / "x.h5")]) == 2
