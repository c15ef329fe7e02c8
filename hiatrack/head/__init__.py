"""Head model acquisition (§5.3): the generic procedural head
(:mod:`~hiatrack.head.shape`), the frontal warp (:mod:`~hiatrack.head.warp`),
attachment points from occluding contours (:mod:`~hiatrack.head.attach`) and
the EKF's initial depths from the warped model (:mod:`~hiatrack.head.prior`).
See ``docs/head_ekf.md``."""
