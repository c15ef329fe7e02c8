"""A calibrated rig: the cameras of a recording and what defines its world
frame (the content of ``calibration.toml``)."""

from __future__ import annotations

from dataclasses import dataclass

from hiatrack.camera import Camera
from hiatrack.errors import HiatrackError


@dataclass(frozen=True)
class CameraRig:
    """Cameras in their fixed order, and the world frame's definition.

    Attributes
    ----------
    cameras : tuple of Camera
        In file order; names are unique.
    world : str
        What defines the world frame: a camera name (that camera's frame is
        the world) or ``"floor:<frame file name>"`` (the calibration board on
        the floor in that frame, +Z up). Empty when unknown (e.g. a file
        written by another program).
    """

    cameras: tuple[Camera, ...]
    world: str = ""

    def __post_init__(self):
        object.__setattr__(self, "cameras", tuple(self.cameras))
        names = [c.name for c in self.cameras]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise HiatrackError(f"camera names must be unique; repeated: {', '.join(dupes)}")

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self):
        return iter(self.cameras)

    def camera(self, name: str) -> Camera:
        """The camera called ``name``; a :class:`HiatrackError` naming the known
        cameras if there is none."""
        for c in self.cameras:
            if c.name == name:
                return c
        raise HiatrackError(f"no camera named {name!r}; cameras are: {', '.join(self.names)}")
