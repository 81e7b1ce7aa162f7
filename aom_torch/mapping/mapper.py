"""Online mapper: assignment of observations (Alg. 5.1), merging of models (Alg. 5.2), refits.

Every observation joins the first model of its class whose box it intersects (the fitted box
once modeled, else any queued observation's box), or starts a new model. When a model has
queued ``k`` observations (the modeling period) its fitter refits it, the observations are
purged, and intersecting models of the same class are merged. Parametric classes (stairways)
plug in their own :class:`Fitter` and assignment rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Protocol

import numpy as np

from aom_torch.attributes.oad import ObjectAttributeDescriptor
from aom_torch.config import Config
from aom_torch.mapping.objects import AttributedObjectMap, Box3D, ObjectModel, Observation, box_consistency
from aom_torch.reconstruction.voxel import voxel_downsample_weighted


class Fitter(Protocol):
    """Refits one model from its previous model and its queued observations."""

    def fit(self, obj: ObjectModel, cfg: Config) -> None: ...


class VoxelFitter:
    """Non-parametric fit: model points plus new points, weighted voxel grid, box of the result.

    Notes:
        This is the reconstruction of Alg. 5.3 without its outlier-removal steps (7-9), which
        belong to the reconstruction stage; the weights of lines 8-10 are kept.
    """

    def fit(self, obj: ObjectModel, cfg: Config) -> None:
        new = [o.points for o in obj.observations if len(o.points)]
        pts = np.concatenate([obj.model.points] + new) if new else obj.model.points
        w_model = obj.model.weights if len(obj.model.weights) == len(obj.model.points) else np.ones(len(obj.model.points))
        w = np.concatenate([w_model] + [np.ones(len(n)) for n in new])
        if len(pts):
            cen, wsum, _ = voxel_downsample_weighted(pts, cfg.reconstruction.voxel_size, w)
            obj.model.points, obj.model.weights = cen, wsum
            obj.model.box = Box3D.from_points(cen)


class ReconstructionFitter:
    """Non-parametric fit of Alg. 5.3: model + queued views, weighted outlier removal, voxel grid.

    With ``mapping.refit_voxel_first`` (default) the model and the queued views are pooled in
    the voxel grid before the outlier removal instead of after it (lines 6-10 of Alg. 5.3 in
    the order 6, 10, 7-9, 10): the weighted statistics see every voxel once with its
    population, and the k-NN runs on the model's size instead of ten views' worth of points.
    With ``mapping.view_consistency`` > 0 a model point must also project inside the object's
    detection box in that fraction of the views that see it (multi-view box consistency, not
    in the text): background caught in one view's mask (the floor behind a chair, the wall
    seen between its slats) falls outside the boxes of views from other directions.
    With ``mapping.floor_clearance`` > 0, points that close to the floor plane are dropped.
    The model's voxel centroids keep their populations ``m_i``; queued views count with their
    point weights (a view voxel-downsampled on arrival carries how many raw points each voxel
    stands for). The k-NN statistics, the mean or mode outlier removal and the voxel size
    come from ``cfg.reconstruction``. The box is the axis-aligned box of the new model.
    """

    def __init__(self, device: str = "cpu") -> None:
        self.device = device

    def fit(self, obj: ObjectModel, cfg: Config) -> None:
        from aom_torch.reconstruction.multiview import reconstruct_online

        views = [o for o in obj.observations if len(o.points)]
        mp = obj.model.points
        mw = obj.model.weights if len(obj.model.weights) == len(mp) else np.ones(len(mp))
        if not views and not len(mp):
            return
        if cfg.mapping.refit_voxel_first:
            # pool model and views in the voxel grid first: overlapping views collapse into the
            # model's voxels, so the k-NN of the outlier removal sees ~one point per voxel
            allp = np.concatenate([mp] + [o.points for o in views])
            allw = np.concatenate([mw] + [o.weights if o.weights is not None else np.ones(len(o.points))
                                          for o in views])
            mp, mw, _ = voxel_downsample_weighted(allp, cfg.reconstruction.voxel_size, allw, origin=np.zeros(3))
            views = []
        pts, w = reconstruct_online(mp, mw, [o.points for o in views], cfg.reconstruction, self.device,
                                    observation_weights=[o.weights for o in views])
        m = cfg.mapping
        if m.view_consistency > 0 and len(pts) and len(obj.views) >= m.view_consistency_min_views:
            seen, inside = box_consistency(pts, obj.views[-m.view_consistency_max_views:], m.view_consistency_margin)
            ok = (seen < m.view_consistency_min_views) | (inside >= m.view_consistency * seen)
            if ok.any():
                pts, w = pts[ok], w[ok]
        # only the latest views ever vote: older ones would only pile up over a long run
        del obj.views[:-max(m.view_consistency_max_views, 1)]
        if m.floor_clearance > 0 and len(pts) and not obj.parametric:
            axis = "xyz".index(cfg.general.up_axis[-1])
            sign = -1.0 if cfg.general.up_axis.startswith("-") else 1.0
            ok = sign * pts[:, axis] > m.floor_clearance
            if ok.any():
                pts, w = pts[ok], w[ok]
        if len(pts):
            obj.model.points, obj.model.weights = pts, w
            obj.model.box = Box3D.from_points(pts)


@dataclass
class MergeRecord:
    """One merge of the audit log: ``absorbed`` was merged into ``kept`` at ``time``."""

    kept: int
    absorbed: int
    time: float


@dataclass
class Mapper:
    """Holds the map and applies Alg. 5.1 / 5.2 as observations arrive."""

    cfg: Config
    amap: AttributedObjectMap = field(default_factory=AttributedObjectMap)
    fitters: dict[str, Fitter] = field(default_factory=dict)
    matchers: dict[str, Callable[[ObjectModel, Observation], bool]] = field(default_factory=dict)
    """Per-class assignment rule replacing the box test of Alg. 5.1 (stairways: centroid distance)."""
    merges: list[MergeRecord] = field(default_factory=list)
    on_refit: Optional[Callable[[ObjectModel], None]] = None
    expired: int = 0
    """Tentative models dropped because they were not observed again in time."""

    def __post_init__(self) -> None:
        if not self.amap.attribute_names:
            self.amap.attribute_names = tuple(self.cfg.general.attributes)

    def fitter_for(self, class_name: str) -> Fitter:
        f = self.fitters.get(class_name)
        if f is None:
            f = VoxelFitter() if self.cfg.mapping.fitter == "voxel" else ReconstructionFitter()
            self.fitters[class_name] = f
        return f

    def _intersects(self, obj: ObjectModel, obs: Observation) -> bool:
        match = self.matchers.get(obs.class_name)
        if match is not None:
            return match(obj, obs)
        if obs.box is None:
            return False
        if obj.modeled and obj.model.box is not None:
            return obj.model.box.intersects(obs.box)
        return any(o.box is not None and o.box.intersects(obs.box) for o in obj.observations)

    def add(self, obs: Observation) -> ObjectModel:
        """Assign an observation (Alg. 5.1), refit when the period is reached; returns its model."""
        target = None
        for obj in self.amap.objects:
            if obj.class_name == obs.class_name and self._intersects(obj, obs):
                target = obj
                break
        if target is None:
            target = self.amap.new_object(obs.class_name)
        target.add_observation(obs)
        self.expire_tentative(obs.timestamp)
        if obs.attributes is not None and target.model.oad is not None:
            target.model.oad.update(obs.attributes)
        if len(target.observations) >= self.cfg.mapping.modeling_period:
            self.refit(target, obs.timestamp)
        return target

    def expire_tentative(self, now: float) -> int:
        """Drop tentative models (never modeled) not observed for ``mapping.tentative_timeout`` s.

        A false-positive detection starts a model that never reaches the k observations of a
        first fit; without expiry it would hold its queued points for the whole run. Returns
        how many were dropped (counted in :attr:`expired`).
        """
        timeout = self.cfg.mapping.tentative_timeout
        if timeout <= 0 or now != now:
            return 0
        keep = [o for o in self.amap.objects
                if o.modeled or not (o.last_observation == o.last_observation and now - o.last_observation > timeout)]
        gone = len(self.amap.objects) - len(keep)
        if gone:
            self.amap.objects[:] = keep
            self.expired += gone
        return gone

    def refit(self, obj: ObjectModel, time: float = float("nan")) -> None:
        """Refit one model, purge its queue, then merge intersecting models (Alg. 5.2)."""
        self.fitter_for(obj.class_name).fit(obj, self.cfg)
        obj.observations = []
        obj.modeled = True
        self.merge_intersecting(time)
        if self.on_refit is not None:
            self.on_refit(obj)

    def finish(self) -> None:
        """Refit every model that has queued observations and has been (or can be) modeled."""
        for obj in list(self.amap.objects):
            if obj in self.amap.objects and obj.observations and (
                    obj.modeled or len(obj.observations) >= self.cfg.mapping.modeling_period):
                self.refit(obj)

    def merge_intersecting(self, time: float = float("nan")) -> None:
        """Alg. 5.2: merge every pair of modeled same-class models whose boxes intersect."""
        objs = self.amap.objects
        j = 0
        while j < len(objs):
            a = objs[j]
            k = j + 1
            while k < len(objs):
                b = objs[k]
                if (a.modeled and b.modeled and a.class_name == b.class_name and a.model.box is not None
                        and b.model.box is not None and a.model.box.intersects(b.model.box)):
                    merge_models(a, b)
                    self.merges.append(MergeRecord(a.id, b.id, time))
                    del objs[k]
                    self.fitter_for(a.class_name).fit(a, self.cfg)
                    a.observations = []
                    k = j + 1
                else:
                    k += 1
            j += 1


def merge_models(a: ObjectModel, b: ObjectModel) -> None:
    """Fold model ``b`` into ``a`` (Alg. 5.2 lines 5-14): points, queue, counts, times, OAD."""
    a.model.points = np.concatenate([a.model.points, b.model.points])
    wa = a.model.weights if len(a.model.weights) == len(a.model.points) - len(b.model.points) else np.ones(len(a.model.points) - len(b.model.points))
    wb = b.model.weights if len(b.model.weights) == len(b.model.points) else np.ones(len(b.model.points))
    a.model.weights = np.concatenate([wa, wb])
    a.observations.extend(b.observations)
    a.views.extend(b.views)
    a.number_of_observations += b.number_of_observations
    for t in (b.initial_observation, b.last_observation):
        if t == t:
            a.initial_observation = t if a.initial_observation != a.initial_observation else min(a.initial_observation, t)
            a.last_observation = t if a.last_observation != a.last_observation else max(a.last_observation, t)
    if a.model.oad is not None and b.model.oad is not None:
        a.model.oad.merge(b.model.oad)
    elif b.model.oad is not None:
        a.model.oad = ObjectAttributeDescriptor(b.model.oad.names, b.model.oad.values.copy(), b.model.oad.count)
