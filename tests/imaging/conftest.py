"""Shared data for the image-analysis tests: the bundled synthetic
recordings' frames, backgrounds and ground-truth synthesized views."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest

FIXTURES = Path(__file__).resolve().parent.parent.parent / "fixtures"
RECORDINGS = ("two-elbow-rotation", "turn-walk", "handshake")


@dataclasses.dataclass(frozen=True)
class RecordingData:
    """One bundled recording, loaded.

    Attributes
    ----------
    name : str
    rig : CameraRig
        The calibration (= the cameras that rendered: no camera error).
    model : BodyModel
    poses : (T, K, 22) float64
        True poses per frame and person.
    backgrounds : dict of str to (H, W, 3) uint8
    """

    name: str
    rig: object
    model: object
    poses: np.ndarray
    backgrounds: dict
    root: Path

    @property
    def n_frames(self) -> int:
        return len(self.poses)

    def frame(self, camera: str, t: int) -> np.ndarray:
        """(H, W, 3) uint8 BGR image of ``camera`` at frame ``t``."""
        from hiatrack.io.frames import read_image

        return read_image(self.root / camera / f"{t:06d}.jpg")

    @functools.cached_property
    def synthesizer(self):
        from hiatrack.render.synthesis import Synthesizer

        return Synthesizer(self.model, self.rig.cameras)

    def truth(self, t: int):
        """list of SynthView (one per camera) of the true poses at frame t."""
        return self.synthesizer.render(self.poses[t])


@functools.cache
def load_recording(name: str) -> RecordingData:
    from hiatrack.io.frames import read_image
    from hiatrack.io.model_json import loads_model
    from hiatrack.io.recording import open_recording
    from hiatrack.io.track_h5 import read_track

    root = FIXTURES / name
    rec = open_recording(root)
    track = read_track(root / "ground_truth" / "track.h5")
    model = loads_model(track.attrs["model"], "track model")
    poses = np.transpose(track.poses, (1, 0, 2))
    backgrounds = {c: read_image(p) for c, p in rec.backgrounds.items()}
    return RecordingData(name, rec.rig, model, poses, backgrounds, root)


@pytest.fixture(scope="session", params=RECORDINGS)
def recording(request) -> RecordingData:
    """Each bundled recording in turn."""
    return load_recording(request.param)
