"""Recursive motion and structure from monocular feature tracks (§5.2):
the EKF of Azarbayejani & Pentland (:mod:`~hiatrack.sfm.model`,
:mod:`~hiatrack.sfm.ekf`), a batch bundle adjustment reference
(:mod:`~hiatrack.sfm.bundle`) and the batch smoothing of a filtered track
(:mod:`~hiatrack.sfm.smooth`). See ``docs/head_ekf.md``."""
