"""Head model acquisition (§5.3): the generic procedural head
(:mod:`~hiatrack.head.shape`), the frontal warp (:mod:`~hiatrack.head.warp`)
and attachment points from occluding contours (:mod:`~hiatrack.head.attach`).
See ``docs/head_ekf.md``."""
