"""Online mapper: assignment of observations (Alg. 5.1), merging of models (Alg. 5.2), refits.

Every observation joins the first model of its class whose box it intersects (the fitted box
once modeled, else any queued observation's box), or starts a new model. When a model has
queued ``k`` observations (the modeling period) its fitter refits it, the observations are
purged, and intersecting models of the same class are merged. Parametric classes (stairways)
plug in their own :class:`Fitter` and assignment rule.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Optional, Protocol

import numpy as np

from aom_torch.attributes.oad import ObjectAttributeDescriptor
from aom_torch.config import Config
from aom_torch.core.classes import size_implausibility
from aom_torch.mapping.objects import (AttributedObjectMap, Box3D, ObjectModel, Observation, ViewGeometry, box_consistency,
                                       box_coverage, mask_votes)
from aom_torch.reconstruction.voxel import voxel_downsample_weighted

COVERAGE_EXEMPT = ("bottle",)
"""Classes without the view-coverage test (mapping.view_coverage): a clear bottle's model holds
only the pixels with depth, so it covers little of its boxes (0.2-0.25 measured)."""


class Fitter(Protocol):
    """Refits one model from its previous model and its queued observations.

    A fitter may also have ``confirms(obj) -> bool``: then a refit marks the model ``modeled``
    only when it returns True (the stairway fitter: a plausible flight); once modeled, a model
    stays so.
    """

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
    With ``mapping.view_mask_vote`` > 0 a model point seen by enough of those views (it projects
    onto a pixel of the view's box whose sensor depth is its own) must lie in the cleaned masks of
    that fraction of them (:func:`~aom_torch.mapping.objects.mask_votes`, the views' ``crop``): a
    wall, floor or neighbour that the per-view cleaning gave the object in a minority of views.
    With ``mapping.floor_clearance`` > 0, points that close to the floor plane are dropped.
    The model's voxel centroids keep their populations ``m_i``; queued views count with their
    point weights (a view voxel-downsampled on arrival carries how many raw points each voxel
    stands for). The k-NN statistics, the mean or mode outlier removal and the voxel size
    come from ``cfg.reconstruction``. The box is the axis-aligned box of the new model.
    With ``mapping.refit_stats_voxel`` larger than the voxel size, the outlier statistics and
    the box vote judge the cells of that coarser grid (their centroids, weighted by the
    populations they hold) and each cell's verdict holds for the model voxels inside it.

    A refit is :meth:`snapshot` (copies what it reads; main thread), :meth:`compute` (pure; it
    may run in a worker thread, see :attr:`Mapper.background`) and :meth:`apply`.
    """

    def __init__(self, device: str = "cpu") -> None:
        self.device = device

    def fit(self, obj: ObjectModel, cfg: Config) -> None:
        self.apply(obj, self.compute(self.snapshot(obj, cfg), cfg))

    def snapshot(self, obj: ObjectModel, cfg: Config) -> "RefitInput":
        """What a refit reads, copied out of ``obj`` (the refit can then run in another thread)."""
        m = cfg.mapping
        snap = RefitInput(obj.model.points, obj.model.weights,
                          [(o.points, o.weights) for o in obj.observations if len(o.points)],
                          list(obj.views[-m.view_consistency_max_views:]), len(obj.views), obj.parametric)
        # only the latest views ever vote: older ones would only pile up over a long run
        del obj.views[:-max(m.view_consistency_max_views, 1)]
        return snap

    @staticmethod
    def apply(obj: ObjectModel, result: Optional[tuple[np.ndarray, np.ndarray]]) -> None:
        """Install the result of :meth:`compute` (None: the model stays as it was)."""
        if result is not None:
            obj.model.points, obj.model.weights = result
            obj.model.box = Box3D.from_points(result[0])

    def compute(self, snap: "RefitInput", cfg: Config,
                backend: Optional[str] = None) -> Optional[tuple[np.ndarray, np.ndarray]]:
        """The new model ``(points (M, 3), weights (M,))`` of one refit, or None; reads only ``snap``."""
        import dataclasses

        from aom_torch.reconstruction.multiview import reconstruct_online, remove_outliers_weighted

        rcfg = cfg.reconstruction if backend is None else dataclasses.replace(cfg.reconstruction, knn_backend=backend)
        views = snap.observations
        mp = snap.points
        mw = snap.weights if len(snap.weights) == len(mp) else np.ones(len(mp))
        if not views and not len(mp):
            return None
        m = cfg.mapping
        coarse = m.refit_stats_voxel if m.refit_voxel_first and m.refit_stats_voxel > rcfg.voxel_size else 0.0
        if m.refit_voxel_first:
            # pool model and views in the voxel grid first: overlapping views collapse into the
            # model's voxels, so the k-NN of the outlier removal sees ~one point per voxel
            allp = np.concatenate([mp] + [p for p, _ in views])
            allw = np.concatenate([mw] + [w if w is not None else np.ones(len(p)) for p, w in views])
            mp, mw, _ = voxel_downsample_weighted(allp, rcfg.voxel_size, allw, origin=np.zeros(3))
            views = []
        cells = None
        if coarse:
            # judge whole cells of the coarser grid: the weighted k-NN statistics run on the
            # cells' centroids (weights: the populations they hold) and a cell's verdict holds
            # for every model voxel inside it
            cen, cw, parent = voxel_downsample_weighted(mp, coarse, mw, origin=np.zeros(3))
            keep = np.zeros(len(cen), dtype=bool)
            keep[remove_outliers_weighted(cen, cw, rcfg, self.device)] = True
            ok = keep[parent]
            pts, w = mp[ok], mw[ok]
            # cells are kept whole, so they keep their centroids: the box vote below reuses them
            renum = np.cumsum(keep) - 1
            cells = (cen[keep], renum[parent[ok]])
        else:
            pts, w = reconstruct_online(mp, mw, [p for p, _ in views], rcfg, self.device,
                                        observation_weights=[w for _, w in views])
        if m.view_consistency > 0 and len(pts) and snap.num_views >= m.view_consistency_min_views:
            judged, owner = (pts, None) if cells is None else cells
            seen, inside = box_consistency(judged, snap.views, m.view_consistency_margin,
                                           occlusion=m.view_consistency_occlusion,
                                           occlusion_z2=m.view_consistency_occlusion_z2)
            ok = (seen < m.view_consistency_min_views) | (inside >= m.view_consistency * seen)
            if owner is not None:
                ok = ok[owner]
            if ok.any():
                pts, w = pts[ok], w[ok]
        if (m.view_mask_vote > 0 and len(pts) and snap.num_views >= m.view_mask_vote_min_views
                and any(v.crop is not None for v in snap.views)):
            # the multi-view mask vote: of the views that see a point, enough hold it in their masks
            # (each model voxel on its own: the box vote may have thinned the cells already)
            seen, inside = mask_votes(pts, snap.views, None, m.view_mask_vote_tol, m.view_mask_vote_tol_z2)
            ok = (seen < m.view_mask_vote_min_views) | (inside >= m.view_mask_vote * seen)
            if ok.any():
                pts, w = pts[ok], w[ok]
        if m.floor_clearance > 0 and len(pts) and not snap.parametric:
            axis = "xyz".index(cfg.general.up_axis[-1])
            sign = -1.0 if cfg.general.up_axis.startswith("-") else 1.0
            ok = sign * pts[:, axis] > m.floor_clearance
            if ok.any():
                pts, w = pts[ok], w[ok]
        return (pts, w) if len(pts) else None


@dataclass
class RefitInput:
    """A copy of what one refit of :class:`ReconstructionFitter` reads from its model."""

    points: np.ndarray
    weights: np.ndarray
    observations: list[tuple[np.ndarray, Optional[np.ndarray]]]
    """The queued views: points ``(N, 3)`` and weights ``(N,)`` or None."""
    views: list[ViewGeometry]
    """The cameras that vote in the box consistency (the latest ``view_consistency_max_views``)."""
    num_views: int
    parametric: bool


@dataclass
class _Pending:
    """A refit running in the worker thread, applied at the mapper's next :meth:`Mapper.apply_pending`."""

    obj: ObjectModel
    fitter: ReconstructionFitter
    future: "Future"
    time: float
    boxes: list[Box3D]
    """The boxes of the observations it consumed (Alg. 5.1 still matches them while it runs)."""
    due: int = 0
    """The :meth:`Mapper.apply_due` tick at which the frame loop installs it."""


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
    background: bool = False
    """Run the refits of :class:`ReconstructionFitter` models in a worker thread (Alg. 5.3 overlaps
    the next frame's segmentation); their results are installed, in the order they were started,
    by the next :meth:`apply_pending` — at points of the input, not of timing, so the map stays
    deterministic. Until then the model keeps its previous fit (and, before its first fit, the
    boxes of the observations it consumed for Alg. 5.1)."""
    install_delay: int = 0
    """Frames a background refit may run before the frame loop waits for it: a refit started while
    frame t is mapped is installed by :meth:`apply_due` before frame t + 1 + ``install_delay``'s
    observations (``mapping.refit_install_delay``). Fixed by the input, so the map stays deterministic."""
    _pending: list[_Pending] = field(default_factory=list, init=False, repr=False)
    _executor: Optional[ThreadPoolExecutor] = field(default=None, init=False, repr=False)
    _tick: int = field(default=0, init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.amap.attribute_names:
            self.amap.attribute_names = tuple(self.cfg.general.attributes)

    def fitter_for(self, class_name: str) -> Fitter:
        f = self.fitters.get(class_name)
        if f is None:
            f = VoxelFitter() if self.cfg.mapping.fitter == "voxel" else ReconstructionFitter()
            self.fitters[class_name] = f
        return f

    def _job(self, obj: ObjectModel) -> Optional[_Pending]:
        for job in self._pending:
            if job.obj is obj:
                return job
        return None

    def _intersects(self, obj: ObjectModel, obs: Observation) -> bool:
        match = self.matchers.get(obs.class_name)
        if match is not None:
            return match(obj, obs)
        if obs.box is None:
            return False
        if obj.modeled and obj.model.box is not None:
            return obj.model.box.intersects(obs.box)
        if obj.model.box is not None and obj.model.box.intersects(obs.box):
            return True     # fitted, not confirmed yet (mapping.plausible_size)
        if any(o.box is not None and o.box.intersects(obs.box) for o in obj.observations):
            return True
        job = self._job(obj) if self._pending else None
        return job is not None and any(b.intersects(obs.box) for b in job.boxes)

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
        if len(target.observations) >= self.refit_period(target):
            self.refit(target, obs.timestamp)
        return target

    def refit_period(self, obj: ObjectModel) -> int:
        """Queued observations that start ``obj``'s next refit: ``mapping.modeling_period`` (k), or
        with ``mapping.refit_growth`` g > 0, once the model is fitted, ``max(k, ceil(g * fused))``
        capped at ``mapping.refit_max_period`` (``fused``: observations already in the model).
        Parametric models (stairways) keep k."""
        m = self.cfg.mapping
        k = m.modeling_period
        if m.refit_growth <= 0 or not obj.modeled or obj.parametric:
            return k
        fused = obj.number_of_observations - len(obj.observations)
        return max(k, min(m.refit_max_period, int(np.ceil(m.refit_growth * fused))))

    def expire_tentative(self, now: float) -> int:
        """Drop tentative models (never modeled) not observed for ``mapping.tentative_timeout`` s.

        A false-positive detection starts a model that never reaches the k observations of a
        first fit; without expiry it would hold its queued points for the whole run. Returns
        how many were dropped (counted in :attr:`expired`). A model whose first fit is running
        in the worker thread is not tentative.
        """
        timeout = self.cfg.mapping.tentative_timeout
        if timeout <= 0 or now != now:
            return 0
        busy = {id(j.obj) for j in self._pending}
        keep = [o for o in self.amap.objects
                if o.modeled or id(o) in busy
                or not (o.last_observation == o.last_observation and now - o.last_observation > timeout)]
        gone = len(self.amap.objects) - len(keep)
        if gone:
            self.amap.objects[:] = keep
            self.expired += gone
        return gone

    def refit(self, obj: ObjectModel, time: float = float("nan")) -> None:
        """Refit one model, purge its queue, then merge intersecting models (Alg. 5.2).

        With :attr:`background` a :class:`ReconstructionFitter` refit is started in the worker
        thread and finished by :meth:`apply_pending`.
        """
        fitter = self.fitter_for(obj.class_name)
        if self.background and isinstance(fitter, ReconstructionFitter) and not obj.parametric:
            if self._job(obj) is not None:   # a second period within one frame: finish the first
                self.apply_pending()
            if self._executor is None:
                self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="aom-refit")
            backend = self.cfg.reconstruction.knn_backend
            if backend == "auto" and fitter.device == "cpu":
                from aom_torch.reconstruction.outliers_numpy import cpu_knn_backend

                # Open3D's k-NN holds the GIL; the grid search's and SciPy's let the next frame run
                backend = "grid" if cpu_knn_backend("auto") == "grid" else "scipy"
            snap = fitter.snapshot(obj, self.cfg)
            boxes = [o.box for o in obj.observations if o.box is not None]
            obj.observations = []
            self._pending.append(_Pending(obj, fitter, self._executor.submit(fitter.compute, snap, self.cfg, backend),
                                          time, boxes, self._tick + 1 + max(0, int(self.install_delay))))
            return
        fitter.fit(obj, self.cfg)
        obj.observations = []
        self._finish_refit(obj, time)

    def _finish_refit(self, obj: ObjectModel, time: float) -> None:
        if not obj.modeled:
            confirms = getattr(self.fitters.get(obj.class_name), "confirms", None)
            if confirms is not None:
                obj.modeled = bool(confirms(obj))
            else:
                obj.modeled = not self.implausibility(obj)
        self.merge_intersecting(time)
        if self.on_refit is not None:
            self.on_refit(obj)

    def implausibility(self, obj: ObjectModel) -> str:
        """Why ``obj``'s model is not (yet) an object of its class, ``""`` if it is: its box is too
        small (``mapping.plausible_size``) or it covers too little of its views' detection boxes
        (``mapping.view_coverage``)."""
        if obj.model.box is None or obj.parametric:
            return ""
        m = self.cfg.mapping
        why = size_implausibility(obj.class_name, obj.model.box.size, m.plausible_size,
                                  "xyz".index(self.cfg.general.up_axis[-1]))
        if why or m.view_coverage <= 0 or obj.class_name in COVERAGE_EXEMPT:
            return why
        views = obj.views[-max(m.view_consistency_max_views, 1):]
        if len(views) < 3 or not len(obj.model.points):
            return ""
        cover = float(np.median(box_coverage(obj.model.points, views)))
        return f"covers {cover:.2f} of its views' boxes (median) < {m.view_coverage:g}" if cover < m.view_coverage else ""

    def apply_due(self) -> int:
        """One frame of the frame loop: install, in the order they were started, the background
        refits that are due (:attr:`install_delay`), waiting for them; returns how many."""
        self._tick += 1
        return self.apply_pending(until=self._tick)

    def apply_pending(self, until: Optional[int] = None) -> int:
        """Install the refits running in the worker thread (waiting for them), in the order they
        were started, each followed by its merges (Alg. 5.2); returns how many. With ``until``
        only those due by that tick (and none after the first that is not)."""
        n = 0
        while self._pending:
            job = self._pending[0]
            if until is not None and job.due > until:
                break
            try:
                result = job.future.result()
            finally:
                del self._pending[0]
            job.fitter.apply(job.obj, result)
            n += 1
            if any(o is job.obj for o in self.amap.objects):
                self._finish_refit(job.obj, job.time)
        return n

    def close(self, apply: bool = True) -> None:
        """Finish the pending refits (``apply`` False: drop them) and stop the worker thread."""
        try:
            if apply:
                self.apply_pending()
            else:
                self._pending.clear()
        finally:
            if self._executor is not None:
                self._executor.shutdown(wait=True)
                self._executor = None

    def finish(self) -> None:
        """Refit every model that has queued observations and has been (or can be) modeled, or has
        been fitted without being confirmed yet (a stairway short of a plausible flight)."""
        self.apply_pending()
        background, self.background = self.background, False
        try:
            for obj in list(self.amap.objects):
                if obj in self.amap.objects and obj.observations and (
                        obj.modeled or len(obj.observations) >= self.cfg.mapping.modeling_period
                        or (obj.parametric and len(obj.model.points) > 0)):
                    self.refit(obj)
        finally:
            self.background = background
            self.close()

    def merge_intersecting(self, time: float = float("nan")) -> None:
        """Alg. 5.2: merge every pair of modeled same-class models whose boxes intersect.

        Models whose refit is still running in the worker thread wait for it (their merges run
        when it is installed).
        """
        objs = self.amap.objects
        busy = {id(j.obj) for j in self._pending}
        j = 0
        while j < len(objs):
            a = objs[j]
            k = j + 1
            while k < len(objs):
                b = objs[k]
                if (a.modeled and b.modeled and a.class_name == b.class_name and a.model.box is not None
                        and b.model.box is not None and id(a) not in busy and id(b) not in busy
                        and a.model.box.intersects(b.model.box)):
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
