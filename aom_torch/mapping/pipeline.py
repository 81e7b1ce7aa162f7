"""Frame loop of ``aom map`` / ``aom demo``: detections -> masks -> world points -> mapper.

Stages that later issues replace are passed in: the segmenter (chapter 2 MRF, or a baseline of
:mod:`aom_torch.segmentation.baselines`) and an optional attribute scorer (chapter 4).
"""

from __future__ import annotations

import contextlib
import logging
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator, Optional, Sequence

import numpy as np

from aom_torch.config import Config
from aom_torch.core.geometry import backproject, invert_rigid, transform_points
from aom_torch.core.memory import release_free_memory, rss_mb
from aom_torch.core.types import Detection, Frame
from aom_torch.mapping.mapper import Mapper
from aom_torch.mapping.objects import Observation, ViewCrop, ViewDepth, ViewGeometry
from aom_torch.reconstruction.clusters import SegmentCache, main_component, view_pixels
from aom_torch.reconstruction.depth_smoothing import scaled_radius, smooth_view_depth
from aom_torch.reconstruction.voxel import voxel_downsample_weighted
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
    stair_observations: int = 0
    bad_frames: int = 0
    """Frames that could not be read (truncated or corrupt image) and were skipped."""
    pose_jumps: int = 0
    """Frames skipped because their pose jumped (mapping.max_camera_speed / max_camera_turn_deg)."""
    out_of_order: int = 0
    """Frames skipped because their timestamp did not increase."""
    no_depth: int = 0
    """Frames whose detections were skipped: too little valid depth (mapping.min_valid_depth)."""
    bad_rgb: int = 0
    """Frames whose detections were skipped: black, saturated or uniform RGB (mapping.min_rgb_std)."""
    by_class: dict[str, int] = field(default_factory=dict)

    def faults(self) -> str:
        """One line of the sensor faults met, or '' when there was none."""
        names = {"bad_frames": "unreadable", "pose_jumps": "pose jumps", "out_of_order": "timestamps not increasing",
                 "no_depth": "no valid depth", "bad_rgb": "black/saturated RGB",
                 "frames_without_pose": "without pose"}
        parts = [f"{getattr(self, k)} {v}" for k, v in names.items() if getattr(self, k)]
        return f"skipped frames: {', '.join(parts)}" if parts else ""


def iter_readable(frames: Iterable[Frame], stats: RunStats, strict: bool = False) -> Iterator[Frame]:
    """The frames of a sequence, skipping (and counting in ``stats.bad_frames``) those whose images
    cannot be read — a truncated PNG in the middle of a recording — with a warning each; with
    ``strict`` the first such error is raised. Sources without random access are iterated as they are."""
    from aom_torch.core.errors import InputError

    if not (hasattr(frames, "__len__") and hasattr(frames, "__getitem__")):
        yield from frames
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    n = len(frames)  # type: ignore[arg-type]
    # read (PNG decoding releases the GIL) the next READ_AHEAD frames in a worker thread while
    # the frame loop works on this one; results and errors come back in order
    reader = ThreadPoolExecutor(1, thread_name_prefix="aom-reader")
    queue: deque = deque()
    try:
        nxt = 0
        for i in range(n):
            while nxt < n and nxt <= i + READ_AHEAD:
                queue.append(reader.submit(frames.__getitem__, nxt))  # type: ignore[attr-defined]
                nxt += 1
            fut = queue.popleft()
            try:
                frame = fut.result()
            except InputError as exc:
                if strict:
                    raise
                stats.bad_frames += 1
                log.warning("skipping frame %d: %s", i, exc)
                continue
            yield frame
    finally:
        for fut in queue:
            fut.cancel()
        reader.shutdown(wait=True, cancel_futures=True)


READ_AHEAD = 2
"""Frames that :func:`iter_readable` reads ahead in its reader thread."""


class FrameLog:
    """CSV rows ``index,timestamp,latency_ms,rss_mb,objects,model_points``, one per frame; a frame's
    latency runs from the start of its iteration (after reading it) to the next frame's start (which
    includes reading the next one)."""

    def __init__(self, path, mapper: Mapper) -> None:
        from pathlib import Path

        self.path = Path(path)
        self.mapper = mapper
        self._fh = open(self.path, "w", encoding="utf-8", buffering=1)
        self._fh.write("index,timestamp,latency_ms,rss_mb,objects,model_points\n")
        self._prev: Optional[tuple[int, float, float]] = None

    def tick(self, frame: Optional[Frame]) -> None:
        now = time.perf_counter()
        if self._prev is not None:
            i, ts, t0 = self._prev
            objs = self.mapper.amap.objects
            pts = sum(len(o.model.points) for o in objs)
            self._fh.write(f"{i},{ts:.6f},{1000 * (now - t0):.3f},{rss_mb():.1f},{len(objs)},{pts}\n")
        self._prev = None if frame is None else (frame.index, frame.timestamp, now)

    def close(self) -> None:
        self.tick(None)
        self._fh.close()


class PoseGate:
    """Rejects frames whose camera pose jumped (a tracking failure of the pose source).

    The motion from the last accepted pose is compared with ``max_speed`` (m/s) and
    ``max_turn_deg`` (degrees/s) over the time between the two frames (at least 1/30 s); after
    ``reset`` consecutive rejections the new pose is accepted as a relocalisation.
    """

    def __init__(self, max_speed: float, max_turn_deg: float, reset: int) -> None:
        self.max_speed, self.max_turn = float(max_speed), float(np.deg2rad(max_turn_deg))
        self.reset = int(reset)
        self._last: Optional[tuple[float, np.ndarray]] = None
        self._rejected = 0

    def accept(self, t: float, pose: np.ndarray) -> bool:
        if self._last is None or (self.max_speed <= 0 and self.max_turn <= 0):
            self._last = (t, pose)
            return True
        t0, p0 = self._last
        dt = max(abs(t - t0), 1.0 / 30.0)
        move = float(np.linalg.norm(pose[:3, 3] - p0[:3, 3]))
        cos = (np.trace(p0[:3, :3].T @ pose[:3, :3]) - 1.0) / 2.0
        turn = float(np.arccos(np.clip(cos, -1.0, 1.0)))
        jumped = (self.max_speed > 0 and move > self.max_speed * dt) or (self.max_turn > 0 and turn > self.max_turn * dt)
        if jumped and self._rejected + 1 < self.reset:
            self._rejected += 1
            return False
        self._rejected = 0
        self._last = (t, pose)
        return True


REFERENCE_PIXELS = 640 * 480
"""Image size at which ``mapping.min_points`` holds as it is (:func:`scaled_min_points`)."""


def scaled_min_points(min_points: int, width: int, height: int) -> int:
    """``mapping.min_points`` for a ``width`` x ``height`` frame: the same object covers a number
    of pixels proportional to the image's, so the bound is per 640x480 pixels (50 there, 12 at
    320x240: a glass bottle 2.5 m away keeps a few dozen pixels with depth at 320x240). At least 1.

    >>> scaled_min_points(50, 640, 480), scaled_min_points(50, 320, 240), scaled_min_points(50, 1280, 960)
    (50, 12, 200)
    """
    return max(1, int(round(min_points * width * height / REFERENCE_PIXELS)))


def lift_observation(frame: Frame, det: Detection, mask: np.ndarray, min_points: int,
                     attributes: Optional[np.ndarray] = None, cfg: Optional[Config] = None,
                     others: Sequence[np.ndarray] = (), segments: Optional[SegmentCache] = None,
                     seen_depth: Optional[ViewDepth] = None) -> Optional[Observation]:
    """World points of the masked pixels as an :class:`Observation`; None if too few points.

    With ``cfg``, the view is cleaned and thinned as ``cfg.mapping`` says. First in the image
    (:func:`~aom_torch.reconstruction.clusters.view_pixels`): pixels on the floor
    (``view_floor_clearance``, when the floor is known) are dropped and the mask is cut where
    neighbouring depths jump by more than ``view_depth_jump + view_depth_jump_z2 * z^2``;
    segments that another detection of the frame (``others``: their masks) segments larger are
    left to it (``view_claim``); the nearest large segment is the object, other large ones are
    kept within ``view_depth_spread`` box sizes of its depth, and background behind it that runs
    on beyond the box is dropped (``view_box_margin``, ``view_box_spill``), and so is a main segment
    that runs on far beyond the box and lies far behind a smaller segment that does not: the wall
    seen through a glass bottle (``view_through_spill``). An occluder, the wall
    behind or the floor between two chairs would otherwise stretch the view's box into the
    neighbour's model (Alg. 5.1). Then only the main 3D connected component is kept
    (``view_component_voxel``), and the points are voxel-downsampled with weights (``view_voxel``).
    With ``view_depth_smoothing`` > 0 the cleaned view is lifted from its depth smoothed over the
    view's own pixels (:func:`view_depth`): an edge-preserving mean against the sensor's noise and
    disparity steps.
    ``segments``: :func:`frame_segments` of the frame's masks, shared by the lifts of its detections
    (computed here when None). A box that is a thin strip along the image border
    (:func:`border_strip`, ``view_border_strip``) is not lifted at all. With ``view_mask_vote`` > 0
    the observation's view keeps the box's sensor depth and cleaned mask (a
    :class:`~aom_torch.mapping.objects.ViewCrop`, every ``view_mask_vote_step``-th pixel) for the
    refits' mask vote. With ``view_consistency_occlusion`` > 0 it keeps the frame's sampled depth
    for the box vote's occlusion test: ``seen_depth``, :func:`frame_view_depth` of the frame, shared by
    the lifts of its detections (computed here when None).
    """
    if cfg is not None:
        if border_strip(det.box, frame.intrinsics.width, frame.intrinsics.height, cfg.mapping.view_border_strip):
            return None
        mask = clean_view_mask(frame, det, mask, others, cfg, segments)
    depth = frame.depth if cfg is None else view_depth(frame, mask, cfg)
    pts_cam, _ = backproject(depth, frame.intrinsics.K, mask)
    if len(pts_cam) < max(1, min_points) or frame.T_world_cam is None:
        return None
    pts = transform_points(frame.T_world_cam, pts_cam)
    weights = None
    if cfg is not None:
        m = cfg.mapping
        if m.view_component_voxel > 0:
            pts = pts[main_component(pts, m.view_component_voxel, m.view_component_min_points)]
            if len(pts) < max(1, min_points):
                return None
        if m.view_voxel > 0:
            pts, weights, _ = voxel_downsample_weighted(pts, m.view_voxel, np.ones(len(pts)), origin=np.zeros(3))
    K = frame.intrinsics
    # the box's depth and cleaned mask for the refits' mask vote (mapping.view_mask_vote)
    crop = (ViewCrop.from_view(frame.depth, mask, det.box, cfg.mapping.view_mask_vote_step)
            if cfg is not None and cfg.mapping.view_mask_vote > 0 else None)
    # the frame's depth for the box vote's occlusion test (mapping.view_consistency_occlusion)
    if seen_depth is None and cfg is not None:
        seen_depth = frame_view_depth(frame, cfg)
    view = ViewGeometry(invert_rigid(frame.T_world_cam), K.K, K.width, K.height, tuple(det.box), crop, seen_depth)
    return Observation(det.class_name, frame.timestamp, frame.index, det.box, pts,
                       attributes=attributes, score=det.score, weights=weights, view=view)


def view_depth(frame: Frame, mask: np.ndarray, cfg: Config) -> np.ndarray:
    """The depth a view is lifted from: ``frame.depth`` smoothed over the view's ``mask``
    (``mapping.view_depth_smoothing``, :mod:`aom_torch.reconstruction.depth_smoothing`), or as it is."""
    m = cfg.mapping
    radius = scaled_radius(m.view_depth_smoothing, frame.depth.shape[1])
    if radius == 0:
        return frame.depth
    return smooth_view_depth(frame.depth, mask, radius, m.view_depth_smoothing_rel)


def border_strip(box, width: int, height: int, fraction: float) -> bool:
    """The box touches the image border and, across that border, is narrower than ``fraction`` of
    its other side: the object lies mostly outside the image (``mapping.view_border_strip``).

    Such a view shows a slice of the object (a chair's leg, the edge of its back) next to what
    stands beside it, and the cleaning has nothing to tell them apart with: the box is not tight
    on the object across the border, so neither its size (rule 4 of
    :func:`~aom_torch.reconstruction.clusters.view_pixels`) nor the band around it (rule 3) says
    anything about the object. Lifted, the slice or the wall beside it starts a model of its own
    (a "chair" of a few centimetres, see docs/apps/diff.md).

    >>> border_strip((307, 103, 320, 209), 320, 240, 0.25)      # 13 x 106 px at the right border
    True
    >>> border_strip((150, 103, 163, 209), 320, 240, 0.25)      # the same box inside the image
    False
    >>> border_strip((0, 138, 39, 218), 320, 240, 0.25)         # 39 x 80 px: a part, not a strip
    False
    >>> border_strip((40, 0, 200, 30), 320, 240, 0.25)          # 160 x 30 px at the top border
    True
    """
    if fraction <= 0:
        return False
    x0, y0, x1, y1 = (float(v) for v in box)
    w, h = x1 - x0, y1 - y0
    at_side = x0 <= 0.5 or x1 >= width - 0.5
    at_top_or_bottom = y0 <= 0.5 or y1 >= height - 0.5
    return (at_side and w < fraction * h) or (at_top_or_bottom and h < fraction * w)


def clean_view_mask(frame: Frame, det: Detection, mask: np.ndarray, others: Sequence[np.ndarray],
                    cfg: Config, segments: Optional[SegmentCache] = None) -> np.ndarray:
    """The pixels of ``mask`` that :func:`lift_observation` lifts: the image part of its cleaning
    (:func:`~aom_torch.reconstruction.clusters.view_pixels` with ``cfg.mapping``'s view settings;
    ``others``: the masks of the frame's other detections; ``segments``: :func:`frame_segments` of
    all of them, or None to compute it). ``mask`` itself when it is off."""
    m = cfg.mapping
    if m.view_depth_jump <= 0 and m.view_depth_jump_z2 <= 0:
        return mask
    cache = segments if segments is not None else frame_segments(frame, [mask] + list(others), cfg)
    others = list(others) if m.view_claim < 1 else []
    return view_pixels(frame.depth, mask, others, m.view_depth_jump, m.view_depth_jump_z2,
                       claim=m.view_claim, exclude=cache.exclude, box=det.box,
                       focal=float(frame.intrinsics.K[0, 0]), margin=m.view_box_margin, spill=m.view_box_spill,
                       depth_spread=m.view_depth_spread, cache=cache, through=m.view_through_spill,
                       extent=m.view_main_extent, claim_kept=m.view_claim_kept, slope=m.view_depth_slope,
                       part_fraction=m.view_part_fraction)


def frame_view_depth(frame: Frame, cfg: Config) -> Optional[ViewDepth]:
    """The frame's sampled sensor depth for the box vote's occlusion test (one per frame, shared by
    the views of its detections); None when ``mapping.view_consistency_occlusion`` is off."""
    m = cfg.mapping
    return ViewDepth.from_frame(frame.depth, m.view_consistency_depth_step) if m.view_consistency_occlusion > 0 else None


def frame_segments(frame: Frame, masks: Sequence[np.ndarray], cfg: Config,
                   boxes: Optional[Sequence[Sequence[int]]] = None) -> Optional[SegmentCache]:
    """The depth segments of a frame and the floor pixels of its detections' ``masks`` (all of
    them), shared by the lifts of those detections; None when the view cleaning is off.
    ``boxes``: the detections' boxes, in the order of ``masks`` (``mapping.view_claim_kept`` needs
    them; without, rule 1 of the cleaning does not look at what the other detection keeps)."""
    m = cfg.mapping
    if m.view_depth_jump <= 0 and m.view_depth_jump_z2 <= 0:
        return None
    pairs = [(mk, None if boxes is None else boxes[i]) for i, mk in enumerate(masks) if mk is not None]
    masks = [mk for mk, _ in pairs]
    floor = _floor_pixels(frame, masks, cfg) if frame.T_world_cam is not None else None
    cache = SegmentCache(frame.depth, m.view_depth_jump, m.view_depth_jump_z2, floor, m.view_depth_slope)
    for mk, box in pairs:
        if box is not None:
            cache.set_box(mk, box)
    return cache


def _floor_pixels(frame: Frame, masks: Sequence[np.ndarray], cfg: Config) -> Optional[np.ndarray]:
    """``(H, W)`` bool: pixels of ``masks`` less than ``mapping.view_floor_clearance`` above the floor,
    or None when the floor is not known (``mapping.floor_clearance`` 0, e.g. odometry poses)."""
    m, g = cfg.mapping, cfg.general
    if m.floor_clearance <= 0 or m.view_floor_clearance <= 0 or not len(masks):
        return None
    union = np.logical_or.reduce([np.asarray(mk, dtype=bool) for mk in masks])
    pts, idx = backproject(frame.depth, frame.intrinsics.K, union)
    if not len(idx):
        return None
    axis = "xyz".index(g.up_axis[-1])
    sign = -1.0 if g.up_axis.startswith("-") else 1.0
    t = frame.T_world_cam
    height = sign * (pts @ t[axis, :3] + t[axis, 3]) - g.floor_height       # the up coordinate only
    floor = np.zeros(frame.depth.shape, dtype=bool)
    floor.reshape(-1)[idx[height < m.view_floor_clearance]] = True
    return floor


class StageTimer:
    """Wall time per stage, summed over a run (``timer.add("segmentation", seconds)``)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def add(self, stage: str, seconds: float) -> None:
        self.seconds[stage] = self.seconds.get(stage, 0.0) + seconds

    def summary(self, frames: int) -> str:
        total = sum(self.seconds.values())
        parts = [f"{k} {1000 * v / max(frames, 1):.1f}" for k, v in self.seconds.items()]
        return f"ms per frame: {', '.join(parts)} (total {1000 * total / max(frames, 1):.1f})"


def build_map(frames: Iterable[Frame], detections_for: Callable[[Frame], list[Detection]],
              segmenter: Segmenter, cfg: Config, mapper: Optional[Mapper] = None,
              scorer: Optional[AttributeScorer] = None, progress: bool = True,
              total: Optional[int] = None, stairs: bool = False, store=None,
              timer: Optional[StageTimer] = None, strict: bool = False,
              frame_log=None) -> tuple[Mapper, RunStats]:
    """Run every frame through segmentation, attributes and the mapper; returns the mapper and counters.

    Args:
        frames: the sequence (lazy).
        detections_for: the detections of a frame.
        segmenter: masks of a frame's detections (chapter 2 MRF or a baseline).
        cfg: configuration.
        mapper: a mapper to extend (a resumed map); default a new one.
        scorer: attribute probabilities of a frame's detections (chapter 4), or None.
        progress: show a progress bar.
        total: number of frames, for the bar.
        stairs: also detect and model stairways from depth (chapter 3) in every frame.
        store: a :class:`~aom_torch.mapping.store.MapStore`: every refit is committed to it in
            one transaction (objects, merges, the observation history since the last commit).
        timer: collects the wall time of each stage.
        strict: an unreadable frame raises instead of being skipped and counted.
        frame_log: a path: one CSV row per frame (index, timestamp, latency in ms including reading
            the frame, resident memory in MB, objects, model points) for soak tests and profiling.

    Sensor faults (each skipped frame is counted in the returned stats and summed up in a warning):
    an unreadable frame (truncated PNG) is skipped; a frame whose timestamp does not increase is
    skipped; a pose that jumps (``mapping.max_camera_speed`` / ``max_camera_turn_deg``) is skipped
    until ``pose_jump_reset`` frames agree; a frame with almost no valid depth
    (``mapping.min_valid_depth``) or a black / saturated RGB image (``mapping.min_rgb_std``) still
    feeds stairway detection (depth) but maps no detections. NaN, inf and negative depth are
    invalid pixels (:class:`~aom_torch.core.types.Frame`).

    With ``mapping.refit_in_background`` the refits run in the mapper's worker thread while the
    next frame is segmented, scored and lifted, and go into the map before that frame's
    observations (:meth:`~aom_torch.mapping.mapper.Mapper.apply_pending`; the map is the same
    on every run). The ``refit wait`` stage is the time the frame loop waited for them.
    """
    check_backends(cfg)
    mapper = mapper or Mapper(cfg)
    stats = RunStats()
    timer = timer if timer is not None else StageTimer()
    classes = set(cfg.general.classes)
    hook = None
    if stairs and "stairway" in classes:
        from aom_torch.stairs.mapping import StairwayHook

        hook = StairwayHook(mapper)
    threads = cfg.general.threads
    workers = (int(cfg.mapping.refit_in_background) + int(_prefetches(cfg, scorer, hook is not None))
               + int(cfg.mapping.prefetch_segmentation))
    if threads == 0 and workers:
        # each worker thread keeps a core busy: torch's OpenMP team on every core would then wait
        # for a descheduled thread in each parallel region (measured on 2 cores: 453 -> 319 ms a frame)
        import os

        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        threads = max(1, cores - workers)
    # size torch's thread pool only where a tensor stage runs: the torch scorer or tensor MRF terms
    # (they have imported torch by now) or the refits' torch k-NN; with --backend onnxruntime
    # nothing here uses torch, and importing it only to size it would cost ~2.5 s of start-up
    if threads > 0 and ("torch" in sys.modules or cfg.reconstruction.knn_backend == "torch"):
        import torch

        torch.set_num_threads(threads)
    pending: list[tuple[Observation, object]] = []
    merges_seen = len(mapper.merges)
    refitted: list = []
    if store is not None:
        previous = mapper.on_refit

        def on_refit(obj) -> None:
            refitted.append(obj)
            if previous is not None:
                previous(obj)

        mapper.on_refit = on_refit

    def commit() -> None:
        nonlocal merges_seen
        if store is None or not refitted:
            return
        t = time.perf_counter()
        live = {o.id: o for o in mapper.amap.objects}
        objs = list({o.id: live[o.id] for o in refitted if o.id in live}.values())
        merges = mapper.merges[merges_seen:]
        with store.transaction():
            store.record_observations([(obj.id, ob) for ob, obj in pending])
            store.save_refit(objs, merges)
        pending.clear()
        refitted.clear()
        merges_seen = len(mapper.merges)
        timer.add("store", time.perf_counter() - t)

    m = cfg.mapping
    mapper.background = m.refit_in_background
    mapper.install_delay = m.refit_install_delay
    gate = PoseGate(m.max_camera_speed, m.max_camera_turn_deg, m.pose_jump_reset)
    flog = FrameLog(frame_log, mapper) if frame_log is not None else None
    try:
        with _blas_threads(threads if workers else 0):
            _frame_loop(frames, detections_for, segmenter, cfg, mapper, scorer, progress, total, stats, timer,
                        strict, flog, gate, hook, classes, store, pending, commit)
    except BaseException:
        mapper.close(apply=False)
        raise
    if flog is not None:
        flog.close()
    t = time.perf_counter()
    mapper.finish()
    timer.add("mapper", time.perf_counter() - t)
    commit()
    if store is not None:
        store.set_map_info(frame=mapper.amap.frame, attribute_names=mapper.amap.attribute_names)
    if stats.faults():
        log.warning("%s (of %d frames)", stats.faults(), stats.frames + stats.bad_frames)
    return mapper, stats


def _blas_threads(threads: int):
    """A context that holds numpy's BLAS library (OpenBLAS) to ``threads`` threads while the frame
    loop runs, where ``threads`` > 0 and threadpoolctl is installed (else it changes nothing).
    With the loop's worker threads on every core, OpenBLAS's own team only spins beside them:
    measured on the dining room on 2 cores, 99.5 -> 93 ms a frame and 190 -> 177 ms of CPU."""
    if threads <= 0:
        return contextlib.nullcontext()
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=int(threads), user_api="blas")


def _prefetches(cfg: Config, scorer, stairs: bool = False) -> bool:
    """Whether the frame loop runs a worker thread for the next frame's attribute descriptors and
    stairway detection (``mapping.prefetch_attributes``)."""
    scores = scorer is not None and hasattr(scorer, "prepare") and hasattr(scorer, "finish")
    return cfg.mapping.prefetch_attributes and (scores or stairs)


def _with_detections(frames: Iterable[Frame], detections_for, classes, scorer, hook, executor,
                     segmenter=None, seg_executor=None, mapping=None) -> Iterator[tuple]:
    """``(frame, detections, prepared, stairs, masks, unmappable)`` with one frame of look-ahead
    (``unmappable``: :func:`_unmappable` of a frame with detections, else None): when frame t is
    handed out, frame t+1 has been read and its attribute
    :meth:`~aom_torch.attributes.scorer.AttributeScorer.prepare` submitted to ``executor``, its
    segmentation and stairway detection (:meth:`~aom_torch.stairs.mapping.StairwayHook.detect`) to
    ``seg_executor`` (to ``executor`` without one), so the worker threads run them while frame t
    is mapped. A future is None where its executor is None (the frame loop computes that part
    itself), and the
    segmentation's also where the loop will not map the frame's detections (no pose, no detection,
    too little valid depth or a black image: the checks of the loop that depend on the frame
    only)."""
    waiting: Optional[tuple] = None
    for frame in frames:
        posed = frame.T_world_cam is not None
        dets = [] if not posed else [
            d for d in detections_for(frame) if d.class_name in classes and d.class_name != "stairway"]
        fut = executor.submit(scorer.prepare, frame, dets) if executor is not None and scorer is not None and dets else None
        masks = None
        reason = _unmappable(frame, mapping) if dets and mapping is not None else None
        if seg_executor is not None and dets and reason is None:
            parts = 2 if seg_executor is executor and getattr(segmenter, "per_detection", False) else 1
            masks = _submit_segmentation(seg_executor, segmenter, frame, dets, parts)
        # the stair detection goes to the segmentation executor where there is one (with both
        # prefetches on, the shared pool of two workers): the box stage alone keeps a worker as
        # busy (demo, 3 interleaved runs with a thread each: 79.7 -> 68.4 ms a frame, medians)
        stair_ex = seg_executor if seg_executor is not None else executor
        stairs = stair_ex.submit(hook.detect, frame) if stair_ex is not None and hook is not None and posed else None
        if waiting is not None:
            yield waiting
        waiting = (frame, dets, fut, stairs, masks, reason)
    if waiting is not None:
        yield waiting


class _JoinedMasks:
    """The masks of a frame's detections segmented in parts (:func:`_submit_segmentation`): a
    future's ``result()`` that puts the parts' masks back in the detections' order."""

    def __init__(self, futures: list, groups: list[list[int]], n: int) -> None:
        self.futures, self.groups, self.n = futures, groups, n

    def result(self) -> list:
        out: list = [None] * self.n
        for fut, group in zip(self.futures, self.groups):
            for i, mask in zip(group, fut.result()):
                out[i] = mask
        return out


def _submit_segmentation(executor, segmenter, frame: Frame, dets: list, parts: int):
    """``segmenter.segment(frame, dets)`` submitted to ``executor``, split into up to ``parts``
    tasks of about equal box area (largest boxes first, each to the lightest part) where the
    segmenter segments every detection on its own (``per_detection``): the same masks, and a
    pool of several workers shares a frame's cuts with the box stage and the stair detection."""
    if parts <= 1 or len(dets) < 2:
        return executor.submit(segmenter.segment, frame, dets)
    areas = [max(0.0, d.box[2] - d.box[0]) * max(0.0, d.box[3] - d.box[1]) for d in dets]
    groups: list[list[int]] = [[] for _ in range(min(parts, len(dets)))]
    load = [0.0] * len(groups)
    for i in sorted(range(len(dets)), key=lambda i: -areas[i]):
        j = load.index(min(load))
        groups[j].append(i)
        load[j] += areas[i]
    groups = [sorted(g) for g in groups]            # none is empty: there are no more parts than detections
    futures = [executor.submit(segmenter.segment, frame, [dets[i] for i in g]) for g in groups]
    return _JoinedMasks(futures, groups, len(dets))


def _frame_loop(frames, detections_for, segmenter, cfg: Config, mapper: Mapper, scorer, progress, total,
                stats: RunStats, timer: StageTimer, strict: bool, flog, gate: PoseGate, hook, classes, store,
                pending: list, commit: Callable[[], None]) -> None:
    """The per-frame part of :func:`build_map`."""
    from concurrent.futures import ThreadPoolExecutor

    prefetch, segment = _prefetches(cfg, scorer, hook is not None), cfg.mapping.prefetch_segmentation
    if prefetch and segment:
        # one pool of two workers for the next frame's box stage, cuts (in two parts) and stair
        # detection: whichever worker is free takes the next task, instead of a thread for the
        # box stage and one for the cuts that wait for each other
        executor = seg_executor = ThreadPoolExecutor(2, thread_name_prefix="aom-worker")
    else:
        executor = ThreadPoolExecutor(1, thread_name_prefix="aom-prefetch") if prefetch else None
        seg_executor = ThreadPoolExecutor(1, thread_name_prefix="aom-segment") if segment else None
    try:
        _frames(frames, detections_for, segmenter, cfg, mapper, scorer, progress, total, stats, timer, strict,
                flog, gate, hook, classes, store, pending, commit, executor, seg_executor)
    finally:
        for ex in {id(e): e for e in (executor, seg_executor) if e is not None}.values():
            ex.shutdown(wait=True, cancel_futures=True)


def _unmappable(frame: Frame, m) -> Optional[str]:
    """Why the frame loop maps none of a frame's detections, from the frame's own data: ``"no_depth"``
    (less valid depth than ``mapping.min_valid_depth``), ``"bad_rgb"`` (a black or saturated image,
    ``mapping.min_rgb_std``), or None."""
    if m.min_valid_depth > 0 and np.count_nonzero(frame.depth) < m.min_valid_depth * frame.depth.size:
        return "no_depth"
    if m.min_rgb_std > 0 and float(frame.rgb[::4, ::4].std()) < m.min_rgb_std:
        return "bad_rgb"
    return None


def _frames(frames, detections_for, segmenter, cfg: Config, mapper: Mapper, scorer, progress, total,
            stats: RunStats, timer: StageTimer, strict: bool, flog, gate: PoseGate, hook, classes, store,
            pending: list, commit: Callable[[], None], executor, seg_executor=None) -> None:
    from tqdm import tqdm

    m = cfg.mapping
    last_t = -np.inf
    trim_every = cfg.general.release_memory_every
    if scorer is not None and not (hasattr(scorer, "prepare") and hasattr(scorer, "finish")):
        scorer_prefetch = None     # a plain callable scorer runs in the frame loop
    else:
        scorer_prefetch = scorer
    source = _with_detections(iter_readable(frames, stats, strict), detections_for, classes, scorer_prefetch, hook,
                              executor, segmenter, seg_executor, m)
    for frame, dets, prepared, stair_det, seg_masks, reason in tqdm(source, total=total, desc="mapping", unit="frame",
                                                 disable=not progress, leave=False):
        if flog is not None:
            flog.tick(frame)
        stats.frames += 1
        if trim_every and stats.frames % trim_every == 0:
            release_free_memory()
        if frame.T_world_cam is None:
            stats.frames_without_pose += 1
            continue
        if not frame.timestamp > last_t:
            stats.out_of_order += 1
            continue
        last_t = frame.timestamp
        if not gate.accept(frame.timestamp, frame.T_world_cam):
            stats.pose_jumps += 1
            continue
        if hook is not None:
            t = time.perf_counter()
            model = hook(frame) if stair_det is None else hook.add(frame, stair_det.result())
            timer.add("stairs", time.perf_counter() - t)
            if model is not None:
                stats.stair_observations += 1
                commit()
        if not dets:
            continue
        if reason is not None:
            setattr(stats, reason, getattr(stats, reason) + 1)
            continue
        stats.detections += len(dets)
        t = time.perf_counter()
        masks = segmenter.segment(frame, dets) if seg_masks is None else seg_masks.result()
        t1 = time.perf_counter()
        timer.add("segmentation", t1 - t)
        if prepared is not None:
            probs = scorer.finish(prepared.result(), frame, dets, masks)
        else:
            probs = scorer(frame, dets, masks) if scorer is not None else None
        t2 = time.perf_counter()
        if scorer is not None:
            timer.add("attributes", t2 - t1)
        t3 = time.perf_counter()
        segments = frame_segments(frame, masks, cfg, [d.box for d in dets])
        seen_depth = frame_view_depth(frame, cfg)
        min_points = scaled_min_points(cfg.mapping.min_points, frame.intrinsics.width, frame.intrinsics.height)
        lifted = [lift_observation(frame, det, mask, min_points, None if probs is None else probs[i], cfg,
                                   others=[mk for k, mk in enumerate(masks) if k != i], segments=segments,
                                   seen_depth=seen_depth)
                  for i, (det, mask) in enumerate(zip(dets, masks))]
        t4 = time.perf_counter()
        timer.add("lifting", t4 - t3)
        # the refits started mapping.refit_install_delay frames with detections ago ran in the worker
        # thread meanwhile: install them (in order) before this frame's observations go in
        mapper.apply_due()
        t5 = time.perf_counter()
        timer.add("refit wait", t5 - t4)
        for det, obs in zip(dets, lifted):
            if obs is None:
                stats.dropped_small += 1
                continue
            obj = mapper.add(obs)
            if store is not None:
                pending.append((obs, obj))
            stats.observations += 1
            stats.by_class[det.class_name] = stats.by_class.get(det.class_name, 0) + 1
        timer.add("mapper", time.perf_counter() - t5)
        commit()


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


SEGMENTERS = ("hcs", "hc", "hs", "gcs", "hcsn", "grabcut", "box", "wholebox")
"""Segmenters ``aom map``/``aom demo`` know: the Table 2.1 variants of the chapter-2 MRF and baselines."""


def make_segmenter(name: str, cfg: Config, device: str = "cpu") -> Segmenter:
    """A segmenter by name: an MRF variant (``hcs`` is the default of the text) or a baseline.

    ``box`` keeps the valid-depth pixels of the box (DetOnly), ``wholebox`` every pixel,
    ``grabcut`` OpenCV's GrabCut initialised with the box.
    """
    from aom_torch.core.errors import InputError

    name = name.lower()
    if name in ("hcs", "hc", "hs", "gcs", "hcsn"):
        from aom_torch.segmentation.mrf import MRFSegmenter

        return MRFSegmenter(config=cfg.segmentation, method=name, device=device)  # type: ignore[arg-type]
    if name == "box":
        from aom_torch.segmentation.baselines import BoxSegmenter

        return BoxSegmenter()
    if name == "wholebox":
        from aom_torch.segmentation.baselines import WholeBoxSegmenter

        return WholeBoxSegmenter()
    if name == "grabcut":
        from aom_torch.segmentation.baselines import GrabCutSegmenter

        return GrabCutSegmenter()
    raise InputError(f"unknown segmenter {name!r}; choose from {list(SEGMENTERS)}")


def check_backends(cfg: Config) -> None:
    """Raise :class:`~aom_torch.core.optional.MissingDependencyError` before any frame when the
    refits' k-NN (``reconstruction.knn_backend: torch``) needs torch and it is not installed (the
    robot runtime); the segmenter and the scorer check theirs when they are made."""
    if cfg.reconstruction.knn_backend == "torch":
        from aom_torch.core.optional import require

        require("torch", "reconstruction.knn_backend: torch", instead="reconstruction.knn_backend: scipy")


def load_scorer(cfg: Config, required: bool = False):
    """The attribute scorer of ``cfg.attributes`` (default: the shipped model), or None.

    Without a model file (and ``required`` False) the map is built without attributes and a
    warning says so; a model file that does not load is always an error.
    """
    from aom_torch.attributes.files import default_model_dir
    from aom_torch.core.errors import ModelFileError

    if not cfg.attributes.model and not default_model_dir().is_dir():
        if required:
            raise ModelFileError("no attribute model: train one with `aom train attributes` and set "
                                 "attributes.model", default_model_dir())
        log.warning("no attribute model shipped (%s): objects get no attributes", default_model_dir())
        return None
    if cfg.attributes.backend == "onnxruntime":         # attributes.onnx: the graph of `aom export attributes`
        from aom_torch.attributes.onnx_scorer import OnnxAttributeScorer

        return OnnxAttributeScorer.from_config(cfg)
    from aom_torch.core.optional import require

    require("torch", "attributes.backend: torch", instead="attributes.backend: onnxruntime (aom map --backend onnxruntime)")
    from aom_torch.attributes.scorer import AttributeScorer

    return AttributeScorer.from_config(cfg)
