"""Stairways in the online mapper: assignment (§3.2.3) and the fitter of Alg. 3.2.

:class:`StairwayFitter` and :class:`StairwayMatcher` plug into
:class:`~aom_torch.mapping.mapper.Mapper` (``fitters`` / ``matchers`` for class
``stairway``); :func:`install_stairways` does both, :class:`StairwayObserver` turns frames
into stairway observations, and :class:`StairwayHook` does all of it per frame for any frame
loop (``aom stairs``; ``aom map`` calls ``hook(frame)`` once per frame).

Notes:
    * The model keeps the 1 cm voxel grid of all edge points seen so far, with weights (how
      many observed points each voxel holds), in ``ObjectData.points`` / ``weights``; outlier
      removal and the plane's outliers are applied to a copy at each fit. Alg. 3.2 removes
      them from the aggregate itself, which loses true edge points for good when an early fit
      (from a few views) is wrong.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from aom_torch.config import Config
from aom_torch.core.types import Frame
from aom_torch.mapping.mapper import Mapper
from aom_torch.mapping.objects import ObjectModel, Observation
from aom_torch.stairs.cloud import voxel_grid
from aom_torch.stairs.detector import StairDetection, StairDetector
from aom_torch.stairs.model import StairwayFit, fit_stairway, flight_implausibility
from aom_torch.stairs.traversability import assess_traversability

__all__ = ["StairwayFitter", "StairwayMatcher", "StairwayObserver", "StairwayHook", "install_stairways",
           "model_centroid", "STAIRWAY"]

STAIRWAY = "stairway"


def model_centroid(obj: ObjectModel) -> Optional[np.ndarray]:
    """Weighted centroid of a stairway model's edge points (its queued observations included);
    the box centre when it has no points (a model read back from map.json)."""
    parts, wts = [], []
    if len(obj.model.points):
        w = obj.model.weights if len(obj.model.weights) == len(obj.model.points) else np.ones(len(obj.model.points))
        parts.append((w[:, None] * obj.model.points).sum(0))
        wts.append(float(w.sum()))
    for o in obj.observations:
        if len(o.points):
            parts.append(o.points.sum(0))
            wts.append(float(len(o.points)))
    if wts and sum(wts) > 0:
        return np.sum(parts, axis=0) / sum(wts)
    if obj.model.box is not None:
        return obj.model.box.center.copy()
    return None


class StairwayMatcher:
    """An observation joins a stairway model when its centroid is within ``distance`` of the
    model's centroid (§3.2.3; 2 m in the dissertation, ``mapping.stair_join_distance``)."""

    def __init__(self, distance: float = 2.0) -> None:
        self.distance = float(distance)

    def __call__(self, obj: ObjectModel, obs: Observation) -> bool:
        if len(obs.points) == 0:
            return False
        c = model_centroid(obj)
        return c is not None and float(np.linalg.norm(obs.points.mean(0) - c)) <= self.distance


class StairwayFitter:
    """Refits a stairway model from its edge cloud and queued observations (Alg. 3.2).

    After :meth:`fit`, ``obj.model`` holds the voxelised edge cloud (points, weights), the box,
    the parameters, their standard deviations (``uncertainty``, with ``steps`` and
    ``observations``), and the traversability verdict for ``cfg.robot``. ``last_fit`` keeps
    the full :class:`~aom_torch.stairs.model.StairwayFit` of each model id (for figures).

    :meth:`confirms` tells the mapper whether the last fit is a plausible flight
    (:func:`~aom_torch.stairs.model.flight_implausibility`): until one is, the model stays
    tentative (not exported, dropped after ``mapping.tentative_timeout`` without observations),
    and its ``traversable_reason`` says what is missing.
    """

    def __init__(self) -> None:
        self.last_fit: dict[int, StairwayFit] = {}
        self.unconfirmed: dict[int, str] = {}
        """Model id -> why its last fit is not a plausible flight (ids whose last fit is one are absent)."""

    def fit(self, obj: ObjectModel, cfg: Config) -> None:
        new = [o.points for o in obj.observations if len(o.points)]
        w_model = obj.model.weights if len(obj.model.weights) == len(obj.model.points) else np.ones(len(obj.model.points))
        pts = np.concatenate([obj.model.points.reshape(-1, 3)] + new)
        w = np.concatenate([w_model] + [np.ones(len(p)) for p in new])
        if len(pts):
            pts, w, _ = voxel_grid(pts, cfg.stairs.voxel_size, w)
        obj.model.points, obj.model.weights = pts, w
        limit = cfg.stairs.max_pitch_deg if cfg.stairs.max_pitch_deg is not None else cfg.robot.max_pitch_deg
        max_pitch = min(limit + 10.0, 85.0)  # the aggregate may be a little steeper than each view
        result = fit_stairway(pts, w, cfg.stairs, cfg.general.up_axis, cfg.general.floor_height,
                              obj.number_of_observations, max_pitch_deg=max_pitch, voxelized=True)
        self.last_fit[obj.id] = result
        if not result.ok:
            self.unconfirmed[obj.id] = result.reason
            obj.model.parameters = {}
            obj.model.uncertainty = {"observations": float(obj.number_of_observations)}
            obj.model.traversable = False
            obj.model.traversable_reason = f"no stairway model yet: {result.reason}"
            if len(pts):
                from aom_torch.mapping.objects import Box3D

                obj.model.box = Box3D.from_points(pts)
            return
        obj.model.box = result.box
        obj.model.parameters = dict(result.parameters)
        obj.model.uncertainty = {k: v for k, v in result.uncertainty.items() if np.isfinite(v)}
        verdict = assess_traversability(result.parameters, cfg.robot, result.uncertainty)
        obj.model.traversable = verdict.traversable
        obj.model.traversable_reason = verdict.reason
        if not result.complete:
            obj.model.traversable_reason = f"{verdict.reason}: {result.reason}"
        why = flight_implausibility(result, cfg.stairs.min_lines, cfg.stairs.riser_tolerance)
        if why:
            self.unconfirmed[obj.id] = why
            if result.complete:
                obj.model.traversable = False
                obj.model.traversable_reason = f"no plausible flight yet: {why}"
        else:
            self.unconfirmed.pop(obj.id, None)

    def confirms(self, obj: ObjectModel) -> bool:
        """The last fit of ``obj`` is a plausible flight (the mapper marks it modeled only then)."""
        return obj.id in self.last_fit and obj.id not in self.unconfirmed


class StairwayObserver:
    """Frames in, stairway observations out (Alg. 3.1 per frame); counts what it saw."""

    def __init__(self, cfg: Config, keep_images: bool = False) -> None:
        self.detector = StairDetector(cfg, keep_images=keep_images)
        self.min_points = cfg.mapping.min_points
        self.frames = 0
        self.without_pose = 0
        self.detections = 0
        self.rejections: dict[str, int] = {}
        self.last: Optional[StairDetection] = None

    def __call__(self, frame: Frame) -> Optional[Observation]:
        return self.observe(frame, None if frame.T_world_cam is None else self.detector(frame))

    def observe(self, frame: Frame, det: Optional[StairDetection]) -> Optional[Observation]:
        """Count and turn into an observation what ``self.detector(frame)`` found (``det``; None for
        a frame without pose). The detector is pure, so a frame loop may run it in a worker thread."""
        self.frames += 1
        if frame.T_world_cam is None:
            self.without_pose += 1
            self.last = None
            return None
        self.last = det
        if not det.accepted or len(det.points) < self.min_points:
            key = det.reason.split(" (")[0] if not det.accepted else "too few edge points"
            key = key.split(" deg")[0].rsplit(" ", 1)[0] if "pitch" in key else key
            self.rejections[key] = self.rejections.get(key, 0) + 1
            return None
        self.detections += 1
        return det.observation(frame.timestamp, frame.index)


def install_stairways(mapper: Mapper) -> StairwayFitter:
    """Give ``mapper`` the stairway fitter and the 2 m centroid rule; returns the fitter."""
    fitter = StairwayFitter()
    mapper.fitters[STAIRWAY] = fitter
    mapper.matchers[STAIRWAY] = StairwayMatcher(mapper.cfg.mapping.stair_join_distance)
    return fitter


class StairwayHook:
    """Per-frame stairway modelling for a frame loop such as ``aom map``'s.

    ``hook = StairwayHook(mapper)`` installs the fitter and matcher; ``hook(frame)`` detects
    (Alg. 3.1) and adds the observation to the mapper, returning its model or None.

    >>> from aom_torch.config import Config
    >>> from aom_torch.mapping.mapper import Mapper
    >>> hook = StairwayHook(Mapper(Config()))
    >>> sorted(hook.mapper.fitters), sorted(hook.mapper.matchers)
    (['stairway'], ['stairway'])
    """

    def __init__(self, mapper: Mapper) -> None:
        self.mapper = mapper
        self.fitter = install_stairways(mapper)
        self.observer = StairwayObserver(mapper.cfg)

    def __call__(self, frame: Frame) -> Optional[ObjectModel]:
        return self.add(frame, None if frame.T_world_cam is None else self.detect(frame))

    def detect(self, frame: Frame) -> StairDetection:
        """Alg. 3.1 on one frame with a pose (pure: it may run in a worker thread)."""
        return self.observer.detector(frame)

    def add(self, frame: Frame, det: Optional[StairDetection]) -> Optional[ObjectModel]:
        """Add what :meth:`detect` found in ``frame`` to the map; its model or None."""
        obs = self.observer.observe(frame, det)
        return None if obs is None else self.mapper.add(obs)
