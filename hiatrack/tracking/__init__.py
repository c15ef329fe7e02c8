"""3-D whole-body pose tracking (dissertation §3.2, §3.4, §3.5).

* :mod:`~hiatrack.tracking.config` — the typed, TOML-loadable configuration:
  search steps and bounds (eq. 3.11), the decomposition (eq. 3.12–3.14),
  prediction, lost-track test.
* :mod:`~hiatrack.tracking.search` — best-first search on the lattice.
* :mod:`~hiatrack.tracking.evaluate` — scoring states by synthesis and
  robust chamfer matching.
* :mod:`~hiatrack.tracking.predict` — constant / constant-acceleration.
* :mod:`~hiatrack.tracking.bootstrap` — initialization from the images.
* :mod:`~hiatrack.tracking.tracker` — the tracking cycle of Figure 3.1.

Nothing heavy is imported here.
"""
