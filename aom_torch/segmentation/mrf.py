"""Automatic foreground segmentation inside detection boxes (Alg. 2.1): RGB-D MRF + graph cut.

Stages, for all detections of a frame at once:

1. clamp every box to the image; boxes under ``min_box_size`` px a side are not segmented;
2. unary and pairwise terms: OSH backprojection (eq. 2.3) or the Gaussian prior (GCS),
   ``D_XYZ`` (eq. 2.5), ``D_color`` (eq. 2.6), ``kappa`` (eq. 2.4) and, for HCSN, the normal
   term of Lai et al. On the CPU (every variant but HCSN) with numpy (or its compiled kernels,
   :mod:`._fast`), box by box, straight in the form the cut takes (:mod:`.cpu_terms`: a box of
   100x100 px is too small for torch's per-op overhead); on CUDA (and for HCSN) in one tensor call for all boxes
   (:func:`~.potentials.mrf_potentials` on one padded batch ``(N, C, Hm, Wm)``). Both give the
   same terms (the t-links bitwise, the n-links to the last bit of ``cos`` / ``sin``);
3. one graph cut per box on the CPU (:func:`~.graphcut.lattice_cut`), then, with
   ``refine_iterations`` > 0 (the default, 1; beyond chapter 2), a GrabCut-like refinement:
   per-box colour + depth histograms learnt from the cut (:mod:`.refine`) are added to the
   unary term, the OSH term kept as the prior, and the graph is solved again with its search
   trees reused (:func:`~.graphcut.lattice_recut`);
4. image-sized masks, and the object's points in the camera and world frames.

Fallbacks (never a crash; each is reported in :attr:`Segmentation.status`; with
``strict=True`` the first two raise :class:`~aom_torch.core.errors.InputError` instead):

- ``"too_small"``: a box under ``min_box_size`` (default 2) px wide or high after clamping, or
  empty after clamping: an empty mask.
- ``"no_osh"``: the model has no histogram for the detection's class: the centred Gaussian prior
  of GCS is used (``segmentation.missing_osh: gaussian``, the default), or
  :class:`~aom_torch.core.errors.ModelFileError` is raised (``missing_osh: error``).
- ``"no_depth"``: no pixel of the box has depth: the ``(u_n, v_n)`` marginals of the OSH and the
  colour and smoothness terms decide; the mask is returned, with no 3D points.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Optional, Sequence, Union

import numpy as np

from aom_torch.config import SegmentationConfig
from aom_torch.core import geometry
from aom_torch.core.errors import InputError, ModelFileError, PathLike
from aom_torch.core.geometry import backproject, transform_points
from aom_torch.core.optional import require
from aom_torch.core.types import Detection, Frame, clamp_box
from aom_torch.segmentation.cpu_terms import BoxTerms
from aom_torch.segmentation.graphcut import grid_recut, lattice_cut, lattice_recut
from aom_torch.segmentation.methods import METHOD_TERMS, METHODS, Method
from aom_torch.segmentation.osh import ObjectScaleHistograms, load_osh
from aom_torch.segmentation.refine import (appearance_codes, appearance_tlinks, appearance_unary, ring_histogram,
                                           ring_pixels)

if TYPE_CHECKING:
    import torch

    from aom_torch.segmentation.potentials import MRFPotentials

Status = Literal["ok", "no_osh", "no_depth", "too_small"]


@dataclass
class Segmentation:
    """Result for one detection.

    Attributes:
        detection: the input detection.
        box: the box after clamping, ``(x0, y0, x1, y1)`` (None when it was empty).
        mask: ``(H, W)`` bool, the object's pixels (image size).
        points_cam: ``(M, 3)`` float64 camera-frame points of the mask pixels with depth.
        points_world: ``(M, 3)`` the same in the world frame, or None without a pose.
        pixel_indices: ``(M,)`` flat pixel index (``v * W + u``) of each point.
        method: MRF variant used.
        status: ``"ok"`` or the fallback taken (module docstring).
    """

    detection: Detection
    box: Optional[tuple[int, int, int, int]]
    mask: np.ndarray
    points_cam: np.ndarray
    points_world: Optional[np.ndarray]
    pixel_indices: np.ndarray
    method: str
    status: Status = "ok"


def crop_batch(frame: Frame, boxes: Sequence[tuple[int, int, int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """Padded crops of RGB and depth for a list of (clamped) boxes.

    Returns:
        rgb ``(N, Hm, Wm, 3)`` uint8 and depth ``(N, Hm, Wm)`` float32, zero-padded.
    """
    hm = max(b[3] - b[1] for b in boxes)
    wm = max(b[2] - b[0] for b in boxes)
    rgb = np.zeros((len(boxes), hm, wm, 3), dtype=np.uint8)
    depth = np.zeros((len(boxes), hm, wm), dtype=np.float32)
    for i, (x0, y0, x1, y1) in enumerate(boxes):  # one slice per box, not per pixel
        rgb[i, : y1 - y0, : x1 - x0] = frame.rgb[y0:y1, x0:x1]
        depth[i, : y1 - y0, : x1 - x0] = frame.depth[y0:y1, x0:x1]
    return rgb, depth


class MRFSegmenter:
    """The chapter-2 segmenter; implements the ``Segmenter`` protocol of :mod:`.baselines`.

    Args:
        osh: histograms, a path to an OSH model file, or None for ``config.osh_file`` (empty:
            the model shipped in ``aom_torch/models/osh.npz``). If that file is missing, every
            class falls back as configured by ``missing_osh``.
        config: weights and options (``segmentation`` section of the configuration).
        method: variant of Table 2.1; default ``config.method``.
        device: where the potentials are computed (``"cpu"``, ``"cuda"``); the cut runs on CPU.
        strict: raise on a box that is too small or empty after clamping instead of returning an
            empty mask.

    >>> seg = MRFSegmenter(ObjectScaleHistograms((), np.zeros((0, 2, 4, 4, 4))), method="gcs")
    >>> rgb = np.zeros((20, 20, 3), np.uint8); rgb[5:15, 5:15] = 200
    >>> from aom_torch.core.types import CameraIntrinsics
    >>> f = Frame(rgb, np.ones((20, 20), np.float32), CameraIntrinsics(20, 20, 10, 10, 20, 20), None, 0.0)
    >>> r = seg.segment_frame(f, [Detection("chair", (2, 2, 18, 18))])[0]
    >>> r.status, int(r.mask.sum()), r.points_cam.shape
    ('ok', 100, (100, 3))
    """

    def __init__(self, osh: Union[ObjectScaleHistograms, PathLike, None] = None,
                 config: Optional[SegmentationConfig] = None, method: Optional[Method] = None,
                 device: Union[str, "torch.device"] = "cpu", strict: bool = False):
        self.config = config if config is not None else SegmentationConfig()
        self.config.validate("segmentation")
        self.method: str = method or self.config.method
        if self.method not in METHODS:
            raise InputError(f"method must be one of {list(METHODS)}, got {self.method!r}")
        #: ``"cpu"`` or ``"cuda"``: the numpy terms run on the CPU for every variant but HCSN
        self.device_type = str(getattr(device, "type", device)).split(":")[0]
        self._device = device
        self.strict = strict
        if not isinstance(osh, ObjectScaleHistograms):
            path = osh if osh is not None else (self.config.osh_file or None)
            try:
                osh = load_osh(path)
            except ModelFileError as exc:
                if self.config.missing_osh == "error" or path is not None:
                    raise
                warnings.warn(f"{exc}; every class uses the Gaussian prior (GCS) instead", stacklevel=2)
                osh = ObjectScaleHistograms((), np.zeros((0, 2, 2, 2, 2)))
        self.osh = osh
        c = self.config
        tables: tuple[Optional[np.ndarray], Optional[np.ndarray]] = (None, None)
        if len(osh.classes) and self.method != "gcs":
            tables = osh.neg_log_tables(c.empty_bin_probability, c.osh_smoothing)
        self._tables = tables
        self._potentials = None
        #: the numpy terms of :mod:`.cpu_terms`, used on the CPU for every variant but HCSN
        #: (None: the tensor terms of :attr:`potentials`; setting it to None forces them).
        self.box_terms: Optional[BoxTerms] = None
        if self.device_type == "cpu" and not METHOD_TERMS[self.method][2]:
            self.box_terms = BoxTerms(
                self.method, tables[0], tables[1], osh.scale_max, alpha=c.alpha, beta=c.beta,
                gamma=c.gamma, kappa=c.kappa, hsv_scale=c.hsv_scale, xyz_floor=c.xyz_distance_floor,
                colour_floor=c.colour_distance_floor, empty_bin_probability=c.empty_bin_probability)
        else:  # the tensor terms: check now, before any data, that torch is there
            require("torch", f"segmentation method {self.method} on {self.device_type}"
                    if self.device_type != "cpu" else f"segmentation method {self.method} (its normal term)",
                    instead="segmentation.method: hcs (numpy on the CPU)")
        self._warned: set[str] = set()
        #: seconds spent in the last call: potentials (tensor part) and cuts (with calls in several
        #: threads, as the frame loop makes them, the call that finished last).
        self.last_timing: dict[str, float] = {}

    @property
    def device(self) -> "torch.device":
        """Where the tensor terms run (imports torch)."""
        import torch

        return torch.device(self._device)

    @property
    def potentials(self) -> "MRFPotentials":
        """The tensor terms (:class:`~.potentials.MRFPotentials` on :attr:`device`), made on first use:
        the numpy path (:attr:`box_terms`) needs no torch."""
        if self._potentials is None:
            import torch

            from aom_torch.segmentation.potentials import MRFPotentials

            c, (t3, t2) = self.config, self._tables
            self._potentials = MRFPotentials(
                self.method, None if t3 is None else torch.from_numpy(t3), None if t2 is None else torch.from_numpy(t2),
                self.osh.scale_max, alpha=c.alpha, beta=c.beta, gamma=c.gamma,
                kappa=c.kappa, hsv_scale=c.hsv_scale, xyz_floor=c.xyz_distance_floor,
                colour_floor=c.colour_distance_floor, lam=c.hcsn_lambda, eps=c.hcsn_epsilon,
                empty_bin_probability=c.empty_bin_probability).to(self.device)
        return self._potentials

    # ------------------------------------------------------------------ helpers

    def class_index(self, name: str) -> int:
        """Row of a class in the OSH tables; -1 for the Gaussian prior (GCS, or no histogram:
        warns once per class, or raises with ``missing_osh: error``)."""
        if self.method == "gcs":
            return -1
        i = self.osh.class_index(name)
        if i < 0 and self.config.missing_osh == "error":
            raise ModelFileError(f"the OSH model has no histograms for class {name!r} "
                                 f"(it has: {', '.join(self.osh.classes) or 'none'})")
        if i < 0 and name not in self._warned and len(self.osh.classes):
            self._warned.add(name)
            warnings.warn(f"no Object Scale Histogram for class {name!r}: using the centred "
                          "Gaussian prior (GCS) for it", stacklevel=3)
        return i

    _class_index = class_index

    def _clamp(self, frame: Frame, det: Detection) -> Optional[tuple[int, int, int, int]]:
        try:
            box = clamp_box(det.box, frame.width, frame.height)
        except InputError:
            if self.strict:
                raise
            return None
        w, h = box[2] - box[0], box[3] - box[1]
        k = self.config.min_box_size
        if w < k or h < k:
            if self.strict:
                raise InputError(f"box {list(det.box)} is {w}x{h} px after clamping to the "
                                 f"{frame.width}x{frame.height} image; need at least {k}x{k}")
            return None
        return box

    # ------------------------------------------------------------------ API

    def segment_frame(self, frame: Frame, detections: Sequence[Detection], points: bool = True) -> list[Segmentation]:
        """Segment every detection of a frame (on CUDA, one tensor call for the terms of all).

        ``points=False``: the segmentations hold only their masks (``points_cam``, ``points_world``
        and ``pixel_indices`` empty), for callers such as :meth:`segment` that back-project nothing."""
        boxes = [self._clamp(frame, d) for d in detections]
        todo = [i for i, b in enumerate(boxes) if b is not None]
        results: list[Optional[Segmentation]] = [None] * len(detections)
        for i, d in enumerate(detections):
            if boxes[i] is None:
                results[i] = self._empty(frame, d, None, "too_small", points)
        t_pot = t_cut = 0.0
        if todo:
            kept: list[tuple[int, int, int, int]] = [boxes[i] for i in todo]  # type: ignore[misc]
            cls = [self._class_index(detections[i].class_name) for i in todo]
            if self.box_terms is not None:  # CPU: numpy terms, one box at a time
                fgs = []
                for box, ci in zip(kept, cls):
                    t1 = time.perf_counter()
                    terms = self.box_terms_of(frame, box, ci)
                    t2 = time.perf_counter()
                    fgs.append(self.cut_box(frame, box, *terms))
                    t_pot += t2 - t1
                    t_cut += time.perf_counter() - t2
            else:
                t1 = time.perf_counter()
                fgs, t_cut = self._tensor_masks(frame, kept, cls)
                t_pot = time.perf_counter() - t1 - t_cut
            for j, i in enumerate(todo):
                x0, y0, x1, y1 = kept[j]
                mask = np.zeros((frame.height, frame.width), dtype=bool)
                mask[y0:y1, x0:x1] = fgs[j]
                status: Status = "ok"
                if cls[j] < 0 and self.method != "gcs":
                    status = "no_osh"
                elif not (frame.depth[y0:y1, x0:x1] > 0).any():
                    status = "no_depth"
                results[i] = self._finish(frame, detections[i], kept[j], mask, status, points)
        self.last_timing = {"potentials": t_pot, "cut": t_cut}
        return [r for r in results if r is not None]

    def box_terms_of(self, frame: Frame, box: tuple[int, int, int, int], class_index: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``rgb, depth`` crops (views of the frame) and the ``tlinks, nlinks`` of one clamped box
        with the numpy terms (:class:`~.cpu_terms.BoxTerms`; needs :attr:`box_terms`)."""
        assert self.box_terms is not None
        x0, y0, x1, y1 = box
        rgb, depth = frame.rgb[y0:y1, x0:x1], frame.depth[y0:y1, x0:x1]
        k = frame.intrinsics
        t, n = self.box_terms.terms(rgb, depth, box, class_index, (k.fx, k.fy, k.cx, k.cy),
                                    (frame.width, frame.height))
        return rgb, depth, t, n

    def box_mask(self, frame: Frame, box: tuple[int, int, int, int], class_index: int) -> np.ndarray:
        """``(h, w)`` bool foreground of one clamped box: prior + pairwise + cut (+ refinement).

        ``class_index``: the row of the detection's class (:meth:`class_index`). The numpy terms
        when :attr:`box_terms` is set, else the tensor terms for a batch of one.
        """
        if self.box_terms is not None:
            return self.cut_box(frame, box, *self.box_terms_of(frame, box, class_index))
        return self._tensor_masks(frame, [box], [class_index])[0][0]

    def _tensor_masks(self, frame: Frame, kept: list[tuple[int, int, int, int]], cls: list[int]
                      ) -> tuple[list[np.ndarray], float]:
        """Masks of clamped boxes from one tensor call of :attr:`potentials` (padded batch, any
        device), and the seconds spent in the cuts."""
        import torch

        rgb_np, depth_np = crop_batch(frame, kept)
        dev = self.device
        k = frame.intrinsics
        with torch.no_grad():
            rgb = torch.from_numpy(rgb_np).to(dev).permute(0, 3, 1, 2).float().div_(255.0)
            depth = torch.from_numpy(depth_np).to(dev)[:, None]
            unary, wr, wd = self.potentials(
                rgb, depth, torch.tensor(kept, dtype=torch.float32, device=dev),
                torch.tensor(cls, dtype=torch.int64, device=dev),
                torch.tensor([k.fx, k.fy, k.cx, k.cy], dtype=torch.float32, device=dev),
                torch.tensor([frame.width, frame.height], dtype=torch.float32, device=dev))
            unary, wr, wd = unary.cpu().numpy(), wr.cpu().numpy(), wd.cpu().numpy()
        t1 = time.perf_counter()
        out = []
        for j, (x0, y0, x1, y1) in enumerate(kept):
            h, w = y1 - y0, x1 - x0
            tl = unary[j, 1, :h, :w].astype(np.float64) - unary[j, 0, :h, :w]
            nl = np.concatenate([wr[j, :h, :w - 1].reshape(-1), wd[j, :h - 1, :w].reshape(-1)]).astype(np.float64)
            out.append(self.cut_box(frame, kept[j], rgb_np[j, :h, :w], depth_np[j, :h, :w], tl, nl))
        return out, time.perf_counter() - t1

    def cut_box(self, frame: Frame, box: tuple[int, int, int, int], rgb: np.ndarray, depth: np.ndarray,
                tlinks: np.ndarray, nlinks: np.ndarray) -> np.ndarray:
        """Graph cut of one box's terms, then ``refine_iterations`` appearance refinements.

        Args:
            rgb, depth: the box's ``(h, w, 3)`` uint8 and ``(h, w)`` crops; tlinks, nlinks: its
                terms in the form of :func:`~.graphcut.lattice_cut`.

        Refinement (:mod:`.refine`, GrabCut-like, beyond chapter 2): per-box colour + depth
        histograms learnt from the current cut (the background also from a ring outside the
        box) add ``refine_weight * -ln p`` to the unary term, with the OSH term kept, and the
        graph is solved again reusing its search trees (:func:`~.graphcut.grid_recut`).
        """
        c = self.config
        if c.refine_iterations <= 0 or depth.size < c.refine_min_pixels:
            return lattice_cut(tlinks, nlinks)
        fg, state = lattice_cut(tlinks, nlinks, keep_graph=True)
        codes, rng, n = appearance_codes(rgb, depth, c.refine_levels, c.refine_depth_bins)
        margin = int(round(c.refine_ring * max(box[2] - box[0], box[3] - box[1])))
        ring, ring_w, step = None, 1.0, 1
        if margin > 0:
            x0, y0, x1, y1 = box
            area = (min(x1 + margin, frame.width) - max(x0 - margin, 0)) * \
                (min(y1 + margin, frame.height) - max(y0 - margin, 0)) - depth.size
            step = max(1, int(np.ceil(np.sqrt(area / max(depth.size, 1)))))  # about as many ring samples as box pixels
            ring_w = float(step * step)
        if c.refine_iterations == 1:  # the default: t-link form, one gather (bitwise the loop below)
            counts = None if margin <= 0 else ring_histogram(frame.rgb, frame.depth, box, margin, step,
                                                             c.refine_levels, c.refine_depth_bins, rng)
            extra_t = appearance_tlinks(codes, n, fg, None, c.refine_weight, ring_w, ring_counts=counts)
            return fg if extra_t is None else lattice_recut(state, extra_t)
        if margin > 0:
            ring, _, _ = appearance_codes(ring_pixels(frame.rgb, box, margin, step),
                                          ring_pixels(frame.depth, box, margin, step),
                                          c.refine_levels, c.refine_depth_bins, rng)
        applied = None
        for _ in range(c.refine_iterations):
            extra = appearance_unary(codes, n, fg, ring, c.refine_weight, ring_w)
            if extra is None:
                break
            # the graph holds unary + the previous extra: add the change only
            fg = grid_recut(state, extra if applied is None else extra - applied)
            applied = extra
        return fg

    per_detection = True
    """Every detection is segmented on its own (no term depends on the frame's other boxes), so
    a frame's detections may be segmented in parts, in threads (:func:`aom_torch.mapping.pipeline.build_map`)."""

    def segment(self, frame: Frame, detections: Sequence[Detection]) -> list[np.ndarray]:
        """``Segmenter`` protocol: one ``(H, W)`` bool mask per detection."""
        return [r.mask for r in self.segment_frame(frame, detections, points=False)]

    # ------------------------------------------------------------------ results

    def _finish(self, frame: Frame, det: Detection, box: Optional[tuple[int, int, int, int]],
                mask: np.ndarray, status: Status, points: bool = True) -> Segmentation:
        if not points:
            none = np.zeros((0, 3))
            return Segmentation(det, box, mask, none, none if frame.T_world_cam is not None else None,
                                np.zeros(0, np.int64), self.method, status)
        if box is None or geometry.AVAILABLE:
            # compiled, backproject skips the mask's empty 8-pixel words: as cheap as the crop below
            pts, idx = backproject(frame.depth, frame.intrinsics.K, mask)
        else:  # only the box can hold mask pixels: back-project its crop (same points, less work)
            x0, y0, x1, y1 = box
            sub = frame.depth[y0:y1, x0:x1]
            local = np.flatnonzero((sub > 0) & mask[y0:y1, x0:x1])
            v, u = np.divmod(local, x1 - x0)
            v, u = v + y0, u + x0
            k = frame.intrinsics.K
            z = sub.reshape(-1)[local].astype(np.float64)
            pts = np.stack([(u - k[0, 2]) * z / k[0, 0], (v - k[1, 2]) * z / k[1, 1], z], axis=1)
            idx = v * frame.width + u
        world = transform_points(frame.T_world_cam, pts) if frame.T_world_cam is not None else None
        return Segmentation(det, box, mask, pts, world, idx, self.method, status)

    def _empty(self, frame: Frame, det: Detection, box: Optional[tuple[int, int, int, int]],
               status: Status, points: bool = True) -> Segmentation:
        return self._finish(frame, det, box, np.zeros((frame.height, frame.width), dtype=bool), status, points)


def segment_frame(frame: Frame, detections: Sequence[Detection], method: Optional[Method] = None,
                  osh: Union[ObjectScaleHistograms, PathLike, None] = None,
                  config: Optional[SegmentationConfig] = None) -> list[Segmentation]:
    """One-call form: build an :class:`MRFSegmenter` and segment every detection of a frame.

    Loading the histograms costs far more than segmenting a frame; keep an
    :class:`MRFSegmenter` for a stream of frames.
    """
    return MRFSegmenter(osh, config, method).segment_frame(frame, detections)
