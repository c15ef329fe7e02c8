"""Synthesis of model views (dissertation §3.4–3.5, the synthesis component).

* :mod:`~hiatrack.render.reference` — a slow, exact ray caster of the
  super-quadric parts (lens distortion handled through ``Camera.rays``), the
  ground truth the fast path is tested against.
* :mod:`~hiatrack.render.synthesis` — the fast path of the tracker's inner
  loop: per-part convex-hull silhouettes painted far to near, and the
  occluding contours of each body unit, for many pose hypotheses at once.

Nothing heavy is imported here.
"""
