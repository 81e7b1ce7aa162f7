"""Frame loop of ``aom map`` / ``aom demo``: detections -> masks -> world points -> mapper.

Stages that later issues replace are passed in: the segmenter (chapter 2 MRF, or a baseline of
:mod:`aom_torch.segmentation.baselines`) and an optional attribute scorer (chapter 4).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable, Iterable, Optional, Sequence

import numpy as np

from aom_torch.config import Config
from aom_torch.core.geometry import backproject, transform_points
from aom_torch.core.types import Detection, Frame
from aom_torch.mapping.mapper import Mapper
from aom_torch.mapping.objects import Observation
from aom_torch.segmentation.baselines import Segmenter

log = logging.getLogger(__name__)

AttributeScorer = Callable[[Frame, Sequence[Detection], Sequence[np.ndarray]], Optional[np.ndarray]]


@dataclass
class RunStats:
    """Counters of one mapping run, printed at its end."""

    frames: int = 0
    frames_without_pose: int = 0
    detections: int = 0
    observations: int = 0
    dropped_small: int = 0
    by_class: dict[str, int] = field(default_factory=dict)


def lift_observation(frame: Frame, det: Detection, mask: np.ndarray, min_points: int,
                     attributes: Optional[np.ndarray] = None) -> Optional[Observation]:
    """World points of the masked pixels as an :class:`Observation`; None if too few points."""
    pts_cam, _ = backproject(frame.depth, frame.intrinsics.K, mask)
    if len(pts_cam) < max(1, min_points) or frame.T_world_cam is None:
        return None
    pts = transform_points(frame.T_world_cam, pts_cam)
    return Observation(det.class_name, frame.timestamp, frame.index, det.box, pts,
                       attributes=attributes, score=det.score)


def build_map(frames: Iterable[Frame], detections_for: Callable[[Frame], list[Detection]],
              segmenter: Segmenter, cfg: Config, mapper: Optional[Mapper] = None,
              scorer: Optional[AttributeScorer] = None, progress: bool = True,
              total: Optional[int] = None) -> tuple[Mapper, RunStats]:
    """Run every frame through segmentation and the mapper; returns the mapper and counters."""
    from tqdm import tqdm

    mapper = mapper or Mapper(cfg)
    stats = RunStats()
    classes = set(cfg.general.classes)
    for frame in tqdm(frames, total=total, desc="mapping", unit="frame", disable=not progress, leave=False):
        stats.frames += 1
        if frame.T_world_cam is None:
            stats.frames_without_pose += 1
            continue
        dets = [d for d in detections_for(frame) if d.class_name in classes and d.class_name != "stairway"]
        if not dets:
            continue
        stats.detections += len(dets)
        masks = segmenter.segment(frame, dets)
        probs = scorer(frame, dets, masks) if scorer is not None else None
        for i, (det, mask) in enumerate(zip(dets, masks)):
            obs = lift_observation(frame, det, mask, cfg.mapping.min_points,
                                   None if probs is None else probs[i])
            if obs is None:
                stats.dropped_small += 1
                continue
            mapper.add(obs)
            stats.observations += 1
            stats.by_class[det.class_name] = stats.by_class.get(det.class_name, 0) + 1
    mapper.finish()
    if stats.frames_without_pose:
        log.warning("%d of %d frames had no pose and were skipped", stats.frames_without_pose, stats.frames)
    return mapper, stats


def format_map_table(mapper: Mapper, top: int = 3) -> str:
    """Plain-text table of the modeled objects: id, class, observations, box, top attributes."""
    rows = [("id", "class", "obs", "centre (m)", "size (m)", "top attributes")]
    for o in mapper.amap.objects:
        if not o.modeled:
            continue
        b = o.current_box()
        centre = "" if b is None else " ".join(f"{v:6.2f}" for v in b.center)
        size = "" if b is None else " ".join(f"{v:5.2f}" for v in b.size)
        attrs = ""
        if o.model.oad is not None and o.model.oad.count:
            attrs = ", ".join(f"{n} {v:.2f}" for n, v in o.model.oad.top(top))
        rows.append((str(o.id), o.class_name, str(o.number_of_observations), centre, size, attrs))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)
