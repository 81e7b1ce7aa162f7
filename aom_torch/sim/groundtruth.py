"""Per-frame ground truth from a rendering: tight boxes from the instance mask, visibility, and
synthetic detections with configurable box jitter, misses and false positives.

Boxes follow DESIGN.md: pixel ``[x0, y0, x1, y1]``, half-open, inside the image.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from scipy import ndimage

from aom_torch.core.classes import NONPARAMETRIC_CLASSES
from aom_torch.core.errors import InputError
from aom_torch.sim.world import World

__all__ = ["DetectionConfig", "ObjectView", "boxes_from_mask", "frame_views", "synth_detections"]


@dataclass(frozen=True)
class DetectionConfig:
    """How the synthetic detector errs."""

    classes: tuple[str, ...] = NONPARAMETRIC_CLASSES
    """Classes the detector reports (stairways are found from depth edges, not by the detector)."""
    min_visible_fraction: float = 0.25
    """Objects less visible than this are never detected."""
    min_box_px: float = 12.0
    """Smallest detectable box side at 640 px width."""
    miss_rate: float = 0.1
    """Probability that a detectable object is missed."""
    box_jitter: float = 0.06
    """Standard deviation of each box side's error, as a fraction of the box size."""
    false_positive_rate: float = 0.2
    """Expected false detections per frame."""
    score_tp: tuple[float, float] = (0.82, 0.1)
    """Mean and spread of true detections' scores."""
    score_fp: tuple[float, float] = (0.45, 0.15)
    """Mean and spread of false detections' scores."""

    def __post_init__(self) -> None:
        for name in ("min_visible_fraction", "miss_rate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InputError(f"detections.{name} must lie in [0, 1], got {v}")
        if self.box_jitter < 0 or self.false_positive_rate < 0:
            raise InputError("detections.box_jitter and false_positive_rate must be >= 0")


@dataclass
class ObjectView:
    """How one object appears in one frame."""

    id: int
    category: str
    box: Optional[list[int]]
    pixels: int
    visible_fraction: float
    in_image_fraction: float

    def as_dict(self) -> dict:
        return {"id": self.id, "class": self.category, "box": self.box, "pixels": self.pixels,
                "visible_fraction": round(float(self.visible_fraction), 4),
                "in_image_fraction": round(float(self.in_image_fraction), 4),
                "occlusion": round(float(1.0 - self.visible_fraction), 4)}


def boxes_from_mask(instance: np.ndarray, ids: Optional[Sequence[int]] = None) -> dict[int, tuple[list[int], int]]:
    """Tight half-open boxes and pixel counts of the objects in an instance image.

    Args:
        instance: ``(H, W)`` int object id per pixel, -1 = none.
        ids: restrict to these ids.
    Returns:
        ``{id: ([x0, y0, x1, y1], pixels)}``.

    >>> m = -np.ones((4, 5), int); m[1:3, 2:4] = 7
    >>> boxes_from_mask(m)
    {7: ([2, 1, 4, 3], 4)}
    """
    lab = instance.astype(np.int64) + 1
    n = int(lab.max())
    out: dict[int, tuple[list[int], int]] = {}
    if n <= 0:
        return out
    counts = np.bincount(lab.ravel(), minlength=n + 1)
    sl = ndimage.find_objects(lab.astype(np.int32), max_label=n)
    want = None if ids is None else set(int(i) for i in ids)
    for k, s in enumerate(sl, start=1):
        if s is None:
            continue
        oid = k - 1
        if want is not None and oid not in want:
            continue
        out[oid] = ([int(s[1].start), int(s[0].start), int(s[1].stop), int(s[0].stop)], int(counts[k]))
    return out


def frame_views(world: World, instance: np.ndarray, visibility: dict) -> list[ObjectView]:
    """Views of the target objects present in a frame (by mask or by the visibility lattice)."""
    boxes = boxes_from_mask(instance, [o.id for o in world.targets])
    views = []
    for info in world.targets:
        b = boxes.get(info.id)
        vis = visibility.get(info.id)
        if b is None and vis is None:
            continue
        vf, inf = (vis[0], vis[1]) if vis is not None else (1.0, 1.0)
        if b is None:
            views.append(ObjectView(info.id, info.category, None, 0, 0.0, inf))
        else:
            views.append(ObjectView(info.id, info.category, b[0], b[1], vf, inf))
    return views


def synth_detections(views: list[ObjectView], width: int, height: int, rng: np.random.Generator,
                     cfg: DetectionConfig = DetectionConfig(), clutter_boxes: Optional[list[list[int]]] = None
                     ) -> list[dict]:
    """Detections of one frame: jittered true boxes (some missed) and false positives.

    False positives are either a clutter object's box with a wrong class (hard negatives) or a
    random box. Returns dicts with ``class``, ``box`` (floats), ``score``, ``object`` (id or None).
    """
    out = []
    min_px = cfg.min_box_px * width / 640.0
    for v in views:
        if v.box is None or v.category not in cfg.classes:
            continue
        x0, y0, x1, y1 = v.box
        bw, bh = x1 - x0, y1 - y0
        if v.visible_fraction < cfg.min_visible_fraction or min(bw, bh) < min_px:
            continue
        if rng.random() < cfg.miss_rate:
            continue
        j = rng.normal(0, cfg.box_jitter, 4) * np.array([bw, bh, bw, bh])
        b = np.array([x0, y0, x1, y1], float) + j
        b = np.clip(b, 0, [width, height, width, height])
        if b[2] - b[0] < 2 or b[3] - b[1] < 2:
            continue
        score = float(np.clip(rng.normal(*cfg.score_tp) * (0.7 + 0.3 * v.visible_fraction), 0.05, 0.999))
        out.append({"class": v.category, "box": [round(float(x), 2) for x in b], "score": round(score, 4),
                    "object": v.id})
    n_fp = int(rng.poisson(cfg.false_positive_rate)) if cfg.false_positive_rate > 0 else 0
    for _ in range(n_fp):
        cls = cfg.classes[int(rng.integers(0, len(cfg.classes)))]
        if clutter_boxes and rng.random() < 0.5:
            b = np.array(clutter_boxes[int(rng.integers(0, len(clutter_boxes)))], float)
        else:
            w = rng.uniform(0.05, 0.4) * width
            h = rng.uniform(0.05, 0.5) * height
            x = rng.uniform(0, width - w)
            y = rng.uniform(0, height - h)
            b = np.array([x, y, x + w, y + h])
        if b[2] - b[0] < 2 or b[3] - b[1] < 2:
            continue
        score = float(np.clip(rng.normal(*cfg.score_fp), 0.05, 0.95))
        out.append({"class": cls, "box": [round(float(x), 2) for x in b], "score": round(score, 4), "object": None})
    return out
