"""Recursive motion and structure from monocular feature tracks (§5.2):
the EKF of Azarbayejani & Pentland (:mod:`~hiatrack.sfm.model`,
:mod:`~hiatrack.sfm.ekf`) and a batch bundle adjustment reference
(:mod:`~hiatrack.sfm.bundle`). See ``docs/head_ekf.md``."""
