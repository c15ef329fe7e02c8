"""Body model acquisition from a front and a side view (§3.3): the pure
numerical core of ``hiatrack acquire-model``.

* :mod:`~hiatrack.acquisition.measure`: 2-D part axes, end points, widths,
  reliable (non-occlusion) contour points;
* :mod:`~hiatrack.acquisition.geometry`: triangulated 3-D axes, the body
  frame, symmetric placement of far-side limbs, joint reconciliation, limb
  angles;
* :mod:`~hiatrack.acquisition.shape`: contour back-projection onto each
  part's plane, the chamfer score, the coarse-to-fine search;
* :mod:`~hiatrack.acquisition.region`: the region cost of a placed part
  in a view, the torso placement and the pose refinement by the labelled
  regions of both views;
* :mod:`~hiatrack.acquisition.fit`: :func:`acquire`, the whole procedure
  with the joint refinement by synthesis;
* :mod:`~hiatrack.acquisition.evaluation`: measures against a true model.

See ``docs/acquisition.md``.
"""

from hiatrack.acquisition.fit import Acquisition, acquire

__all__ = ["Acquisition", "acquire"]
