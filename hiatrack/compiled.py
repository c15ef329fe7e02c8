"""Optional compiled (numba) kernels, imported on first use.

Each ``_kernels`` module imports numba at its top; the packages reach them
only through :func:`load_kernels`, so that importing hiatrack (and
``hiatrack --help``) never loads numba, and a machine where numba cannot
be imported runs the numpy paths instead.
"""

from __future__ import annotations

import functools
import importlib


@functools.cache
def load_kernels(module: str):
    """The kernel module ``module`` (e.g. ``"hiatrack.render._kernels"``),
    or None when it cannot be imported (numba not installed, or its LLVM
    library fails to load)."""
    try:
        return importlib.import_module(module)
    except (ImportError, OSError):
        return None
