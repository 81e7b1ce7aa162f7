"""Stairways (chapter 3): detection from depth edges, parametric modelling, traversability.

* :mod:`~aom_torch.stairs.detector` — Alg. 3.1 on one depth image (:func:`detect_stair_edges`,
  :class:`StairDetector`);
* :mod:`~aom_torch.stairs.lines` — the line-set steps of Alg. 3.1 (merging, slope histogram,
  vertical overlap);
* :mod:`~aom_torch.stairs.cloud` — the point-cloud steps of Alg. 3.2 (voxel grid, statistical
  outliers, RANSAC plane, Euclidean clusters);
* :mod:`~aom_torch.stairs.model` — Alg. 3.2 on an aggregated edge cloud (:func:`fit_stairway`);
* :mod:`~aom_torch.stairs.traversability` — the robot profile's verdict;
* :mod:`~aom_torch.stairs.mapping` — the mapper's stairway fitter, the 2 m assignment rule and
  a per-frame hook;
* :mod:`~aom_torch.stairs.scenes` — synthetic stair and negative scenes for tests and benchmarks.
"""

from aom_torch.stairs.detector import StairDetection, StairDetector, detect_stair_edges
from aom_torch.stairs.mapping import (StairwayFitter, StairwayHook, StairwayMatcher, StairwayObserver,
                                      install_stairways)
from aom_torch.stairs.model import StairwayFit, fit_stairway
from aom_torch.stairs.traversability import Traversability, assess_traversability

__all__ = ["StairDetection", "StairDetector", "StairwayFit", "StairwayFitter", "StairwayHook", "StairwayMatcher",
           "StairwayObserver", "Traversability", "assess_traversability", "detect_stair_edges", "fit_stairway",
           "install_stairways"]
