"""Shared fixtures of the acquisition tests."""

from __future__ import annotations

import pytest

#: Image size of the shared scene.
SIZE = (320, 240)


@pytest.fixture(scope="module")
def scene():
    """The default adult in the acquisition stance: model, pose, the FRONT
    and SIDE cameras and their ray-cast labels at 320 x 240."""
    from hiatrack.body import default_model
    from hiatrack.synth.acquisition import acquisition_pose, acquisition_rig, label_views

    model = default_model()
    pose = acquisition_pose(model)
    rig = acquisition_rig(model, pose, SIZE)
    cams = {c.name: c for c in rig}
    return model, pose, cams, label_views(model, pose, rig.cameras)
