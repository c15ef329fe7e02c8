"""``hiatrack model default`` and ``hiatrack model export``."""

from __future__ import annotations

import numpy as np
import pytest

from cli.main import main
from hiatrack.body import default_model, rest_pose
from hiatrack.io.model_json import dumps_model, read_model


def test_default_writes_the_default_model(tmp_path):
    out = tmp_path / "model.json"
    assert main(["-q", "model", "default", str(out)]) == 0
    assert out.read_text() == dumps_model(default_model())
    assert read_model(out) == default_model()


@pytest.mark.parametrize("suffix", [".glb", ".ply", ".obj"])
def test_export_writes_the_posed_mesh(tmp_path, suffix):
    import trimesh

    out = tmp_path / f"body{suffix}"
    pose = "l_shoulder_elevation=90,l_elbow_flexion=45"
    assert main(["-q", "model", "export", "default", str(out), "--pose", pose,
                 "--resolution", "9x12"]) == 0
    mesh = trimesh.load(out, process=False, force="mesh")
    model = default_model()
    expected = rest_pose((0, 0, model.standing_root_z()))
    expected[6], expected[9] = 90, 45
    vertices, faces, _ = model.mesh_arrays(expected, 9, 12)
    assert mesh.vertices.shape == vertices.shape and mesh.faces.shape == faces.shape
    np.testing.assert_allclose(mesh.vertices, vertices, atol=1e-3)  # float32 in glb/ply
    # The raised left arm reaches out to +y; the forearm bends forward by 45°.
    wrist_y = 200 + 300 + 270 * np.cos(np.radians(45))
    assert wrist_y < mesh.vertices[:, 1].max() < wrist_y + 60


def test_export_model_file_and_errors(tmp_path, capsys):
    model_json = tmp_path / "model.json"
    assert main(["-q", "model", "default", str(model_json)]) == 0
    assert main(["-q", "model", "export", str(model_json), str(tmp_path / "a.ply")]) == 0
    capsys.readouterr()
    assert main(["model", "export", str(tmp_path / "missing.json"), str(tmp_path / "a.ply")]) == 2
    assert "missing.json" in capsys.readouterr().err
    assert main(["model", "export", "default", str(tmp_path / "a.stl")]) == 2
    assert "a.stl" in capsys.readouterr().err
    assert main(["model", "export", "default", str(tmp_path / "a.ply"),
                 "--pose", "l_elbow_flexion=170"]) == 2
    err = capsys.readouterr().err
    assert "l_elbow_flexion" in err and err.count("\n") == 1
    assert main(["-q", "model", "export", "default", str(tmp_path / "b.ply"),
                 "--pose", "l_elbow_flexion=170", "--no-limits"]) == 0
    assert main(["model", "export", "default", str(tmp_path / "a.ply"),
                 "--pose", "elbow=3"]) == 2
    assert "elbow" in capsys.readouterr().err
