"""hiatrack: markerless multi-camera 3-D tracking of people.

The core package holds pure numerical code (arrays and frozen dataclasses in,
arrays and dataclasses out); file formats live in :mod:`hiatrack.io`, and the
load-call-save glue of each subcommand in :mod:`hiatrack.actions`. Heavy
libraries (OpenCV, SciPy) are imported by the modules that need them, never
here, so that ``import hiatrack`` and ``hiatrack --help`` stay instant.
"""

__version__ = "0.1.0"

from hiatrack.errors import HiatrackError  # noqa: E402

__all__ = ["HiatrackError", "__version__"]
