"""``make fixtures`` regenerates the bundled fixtures bit for bit."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from tests.conftest import FIXTURES

pytestmark = pytest.mark.slow


def _load_maker():
    spec = importlib.util.spec_from_file_location("make_fixtures", FIXTURES / "make_fixtures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


_MAKER = _load_maker()
ALL_FIXTURES = sorted({**_MAKER.CALIBRATION_FIXTURES, **_MAKER.RECORDING_FIXTURES,
                       **_MAKER.ACQUISITION_FIXTURES})


@pytest.mark.parametrize("name", ALL_FIXTURES)
def test_fixture_regenerates_bit_for_bit(tmp_path: Path, name: str):
    import cv2
    import numpy as np

    made_with = json.loads((FIXTURES / name / "ground_truth" / "scene.json").read_text())[
        "made_with"]
    here = {"numpy": np.__version__, "opencv": cv2.__version__}
    if made_with != here:  # make installs the pinned versions (constraints.txt)
        pytest.skip(f"fixture made with {made_with}, this environment has {here}")
    made = _MAKER.make(tmp_path, only=name)
    assert made == [tmp_path / name]
    committed = FIXTURES / name
    new_files = sorted(p.relative_to(made[0]) for p in made[0].rglob("*") if p.is_file())
    old_files = sorted(p.relative_to(committed) for p in committed.rglob("*") if p.is_file())
    assert new_files == old_files
    for rel in new_files:
        assert (made[0] / rel).read_bytes() == (committed / rel).read_bytes(), rel
