"""A map against a scene's ground truth: one-to-one matching, misses, duplicates.

Each ground-truth object may be matched by at most one modeled object of its class and each
modeled object to at most one ground-truth object (Hungarian assignment on centre distance); a
pair is eligible only when the two boxes intersect (the box test of Alg. 5.1/5.2, world frame,
yawed boxes by their axis-aligned hulls). Unmatched ground truth is *missed*; unmatched modeled
objects are *extra* (a duplicate of a matched object, or a false positive).

A map can only hold what the detector reported often enough: a model is fitted after
``mapping.modeling_period`` (k) observations, and every observation is one detection. When the
ground truth lists its frames' true detections (the simulator's ``groundtruth.json``: each
detection names its ``object``), a ground-truth object with fewer than k true detections is
*not observable*: it is listed, but not counted among the objects the map is expected to hold.
Stairways are found from depth edges, not by the detector; their count is the number of frames
in which they are visible. Ground truth without frames (an annotated real scene) expects every
object.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Optional

import numpy as np

from aom_torch.core.classes import PARAMETRIC_CLASSES
from aom_torch.mapping.objects import Box3D, ObjectModel

__all__ = ["GroundTruthRow", "MapEvaluation", "detections_per_object", "evaluate_map"]


@dataclass
class GroundTruthRow:
    """One ground-truth object and what the map made of it."""

    gt_id: int
    class_name: str
    detections: Optional[int]
    """True detections of it in the sequence (stairways: frames showing it); None = unknown."""
    observable: bool
    """At least ``min_detections`` detections (or unknown): the map is expected to hold it."""
    map_id: Optional[int] = None
    centre_error: Optional[float] = None


@dataclass
class MapEvaluation:
    rows: list[GroundTruthRow]
    extra: list[int] = field(default_factory=list)
    """Ids of modeled objects matched to no ground-truth object (duplicates, false positives)."""
    num_modeled: int = 0
    min_detections: int = 10

    @property
    def expected(self) -> list[GroundTruthRow]:
        """Ground-truth objects the map should hold: observable ones, and any that were matched."""
        return [r for r in self.rows if r.observable or r.map_id is not None]

    @property
    def missed(self) -> list[GroundTruthRow]:
        return [r for r in self.expected if r.map_id is None]

    @property
    def unobservable(self) -> list[GroundTruthRow]:
        return [r for r in self.rows if not r.observable and r.map_id is None]

    @property
    def complete(self) -> bool:
        """Every expected object modeled once, nothing else in the map."""
        return not self.missed and not self.extra

    def format(self) -> str:
        lines = ["ground truth       detections  matched  centre error (m)"]
        for r in self.rows:
            det = "-" if r.detections is None else str(r.detections)
            if r.map_id is None:
                note = "" if r.observable else f"  (fewer than {self.min_detections} detections: not observable)"
                lines.append(f"{r.class_name:<12} #{r.gt_id:<4} {det:<11} -        -{note}")
            else:
                lines.append(f"{r.class_name:<12} #{r.gt_id:<4} {det:<11} id {r.map_id:<4} {r.centre_error:.3f}")
        n_gt, n_exp = len(self.rows), len(self.expected)
        summary = f"{self.num_modeled} modeled objects for {n_exp} ground-truth objects"
        if n_exp != n_gt:
            names = ", ".join(f"{r.class_name} #{r.gt_id}" for r in self.unobservable)
            summary += (f" detected at least {self.min_detections} times ({n_gt} in the scene; "
                        f"not observable: {names})")
        summary += f"; matched {n_exp - len(self.missed)}, missed {len(self.missed)}, extra {len(self.extra)}"
        lines.append(summary)
        if self.missed:
            lines.append("missed: " + ", ".join(f"{r.class_name} #{r.gt_id}" for r in self.missed))
        if self.extra:
            lines.append("extra (duplicates or false positives): " + ", ".join(f"id {i}" for i in self.extra))
        return "\n".join(lines)


def detections_per_object(gt: dict[str, Any]) -> Optional[dict[int, int]]:
    """True detections per ground-truth object id over the frames of ``gt`` (None without frames).

    Stairways (parametric classes, found from depth rather than by the detector) count the
    frames in which they are visible.
    """
    frames = gt.get("frames")
    if not frames:
        return None
    counts = {int(g["id"]): 0 for g in gt.get("objects", [])}
    parametric = {int(g["id"]) for g in gt.get("objects", []) if g.get("class") in PARAMETRIC_CLASSES}
    for f in frames:
        seen = {int(d["object"]) for d in f.get("detections", []) if d.get("object") is not None}
        seen -= parametric
        seen |= {int(v["id"]) for v in f.get("objects", [])
                 if int(v.get("id", -1)) in parametric and int(v.get("pixels", 0)) > 0}
        for i in seen:
            if i in counts:
                counts[i] += 1
    return counts


def evaluate_map(objects: Iterable[ObjectModel], gt: dict[str, Any], min_detections: int = 10) -> MapEvaluation:
    """Match the modeled objects of a map with ``gt["objects"]`` (see the module docstring).

    Args:
        objects: the map's object models (``AttributedObjectMap.objects``); only modeled ones
            with a box take part.
        gt: ground truth with ``objects`` (``id``, ``class``, ``box``) and optionally ``frames``.
        min_detections: detections an object needs to be expected in the map
            (``mapping.modeling_period``).
    """
    from scipy.optimize import linear_sum_assignment

    modeled = [(o, o.current_box()) for o in objects if o.modeled]
    modeled = [(o, b) for o, b in modeled if b is not None]
    counts = detections_per_object(gt)
    rows = []
    for g in gt.get("objects", []):
        n = None if counts is None else counts.get(int(g["id"]), 0)
        rows.append(GroundTruthRow(int(g["id"]), str(g["class"]), n, n is None or n >= min_detections))
    gt_boxes = [Box3D.from_json(g["box"]) for g in gt.get("objects", [])]
    matched: set[int] = set()
    for cls in sorted({r.class_name for r in rows}):
        gi = [i for i, r in enumerate(rows) if r.class_name == cls]
        mi = [j for j, (o, _) in enumerate(modeled) if o.class_name == cls]
        if not gi or not mi:
            continue
        dist = np.array([[float(np.linalg.norm(modeled[j][1].center - gt_boxes[i].center)) for j in mi] for i in gi])
        ok = np.array([[modeled[j][1].intersects(gt_boxes[i]) for j in mi] for i in gi])
        big = 1e6 + float(dist.max())
        cost = np.where(ok, dist, big)
        for a, b in zip(*linear_sum_assignment(cost)):
            if ok[a, b]:
                r = rows[gi[a]]
                r.map_id, r.centre_error = modeled[mi[b]][0].id, float(dist[a, b])
                matched.add(mi[b])
    extra = [o.id for j, (o, _) in enumerate(modeled) if j not in matched]
    return MapEvaluation(rows, extra, len(modeled), min_detections)
