"""Image analysis and the robust chamfer similarity (dissertation §3.4–3.5).

* :mod:`~hiatrack.imaging.edges` — Canny edges with thresholds from the
  image, linking into ordered chains, constant-curvature pieces.
* :mod:`~hiatrack.imaging.foreground` — colour background subtraction with
  lighting compensation; background estimation (temporal median).
* :mod:`~hiatrack.imaging.distance` — distance maps: exact Euclidean (OpenCV)
  and the dissertation's 2-3 chamfer two-pass.
* :mod:`~hiatrack.imaging.chamfer` — directed, normalized and undirected
  chamfer distances with outlier rejection (eq. 3.8–3.10).
* :mod:`~hiatrack.imaging.assign` — model-guided segment filtering and edge
  assignment to body units.
* :mod:`~hiatrack.imaging.score` — scoring batches of hypotheses from their
  synthesized contours (the tracker's fast path).
* :mod:`~hiatrack.imaging.axis` — robust major axis by iterated PCA
  (eq. 3.15) and the 3-D axis from two views.
* :mod:`~hiatrack.imaging.analysis` — the per-view pipeline;
  :mod:`~hiatrack.imaging.debug` — its pictures (Figures 3.12–3.16);
  :mod:`~hiatrack.imaging.evaluation` — measures against ground truth.

Nothing heavy is imported here.
"""
