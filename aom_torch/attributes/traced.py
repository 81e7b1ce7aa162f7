"""The attribute box stage as a TorchScript trace, for eager PyTorch's frame loop on the CPU.

:class:`BoxStageGraph` is :func:`~aom_torch.attributes.pooling.box_stage` written as one graph
(what ``aom export attributes`` writes to ONNX for the torch-free scorer). :class:`TracedBoxStage`
traces it with ``torch.jit.trace`` once per image size and runs the trace in place of the eager
``box_stage`` (``attributes.trace_box_stage``). The trace computes the same values (the codes
are the same; features and probabilities agree to float32 rounding) and runs in TorchScript's
interpreter, which holds Python's GIL for none of its ~1,400 ops: in ``aom map`` the box stage
runs in a worker thread beside the Python- and numpy-heavy segmentation, and eager PyTorch,
which takes the GIL between every two ops, waits for it there (one 640x480 frame with 5 boxes,
1 intra-op thread: 164 ms eager and 179 ms traced alone, 312 ms eager and 205 ms traced beside a
busy Python thread).
"""

from __future__ import annotations

import warnings
from typing import Optional

import numpy as np
import torch
from torch import nn

from aom_torch.attributes.model import AttributeModel

MIN_TRACE_SIZE = 16
"""Smallest image side the graph takes (one HOG block)."""


def trace_example(h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The example a graph is traced on (here and by the ONNX export): a seeded random uint8
    ``(h, w, 3)`` image and two overlapping boxes."""
    g = torch.Generator().manual_seed(0)
    rgb = torch.randint(0, 256, (h, w, 3), dtype=torch.uint8, generator=g)
    boxes = torch.tensor([[0.0, 0.0, float(w // 2), float(h // 2)], [w / 4, h / 4, float(w), float(h)]]).floor()
    return rgb, boxes


class BoxStageGraph(nn.Module):
    """The box stage (:func:`aom_torch.attributes.pooling.box_stage`) as a graph, for the onnxruntime
    scorer (:class:`aom_torch.attributes.onnx_scorer.OnnxAttributeScorer`).

    uint8 ``(H, W, 3)`` image + ``(D, 4)`` clamped boxes ->

    * ``box_features (D, F)`` float32: the 7-region histograms (§4.2.1);
    * ``box_probabilities (D, K)`` float32: the box model's ``sigmoid(X W^T + b)`` (eq. 4.7);
    * ``colour_codes (N,)``, ``texton_codes (N,)``, ``hog_codes (M,)`` int64: the samples' codewords;
    * ``pixel_xy (N, 2)``, ``hog_xy (M, 2)`` float32: the centres of the pixel and HOG samples,

    everything :func:`~aom_torch.attributes.pooling.mask_stage` needs besides the masks.
    """

    def __init__(self, model: AttributeModel) -> None:
        super().__init__()
        self.model = model.eval()

    def forward(self, rgb: torch.Tensor, boxes: torch.Tensor):
        from aom_torch.attributes.model import attribute_probabilities
        from aom_torch.features.extractor import frame_samples
        from aom_torch.features.histograms import region_histograms
        from aom_torch.features.quantize import nearest_centre

        f = self.model.features
        x = rgb.permute(2, 0, 1)[None].to(torch.float32) / 255.0
        s = frame_samples(x, boxes, f.settings)
        codes = (nearest_centre(s.lab.float(), f.colour_centres, None),
                 nearest_centre(s.texton.float(), f.texton_centres, None),
                 nearest_centre(s.hog.float(), f.hog_centres, None))
        kc, kt, kh = f.sizes
        d = boxes.shape[0]
        box = torch.cat([region_histograms(codes[0], s.pixel_xy, boxes, kc).reshape(d, -1),
                         region_histograms(codes[1], s.pixel_xy, boxes, kt).reshape(d, -1),
                         region_histograms(codes[2], s.hog_xy, boxes, kh).reshape(d, -1)], 1)
        probs = attribute_probabilities(box, self.model.weight, self.model.bias)
        return box, probs, codes[0], codes[1], codes[2], s.pixel_xy, s.hog_xy


class TracedBoxStage:
    """:func:`~aom_torch.attributes.pooling.box_stage` by a trace of :class:`BoxStageGraph`, one
    trace per image size (made on the first frame of that size: 0.7 s at 640x480, 0.3 s at 320x240, 1 thread).

    :meth:`__call__` returns None where the trace does not apply (a non-uint8 or non-RGB image, a
    side below :data:`MIN_TRACE_SIZE`), or after a trace failed once (a warning says so): the
    caller runs the eager stage then.
    """

    def __init__(self, model: AttributeModel) -> None:
        self._graph = BoxStageGraph(model)
        self._traces: dict[tuple[int, int], torch.jit.ScriptModule] = {}
        self.failed = False

    def _trace(self, h: int, w: int):
        t = self._traces.get((h, w))
        if t is None:
            with warnings.catch_warnings(), torch.no_grad():
                warnings.simplefilter("ignore")     # tracer warnings about shape-dependent Python ints
                t = torch.jit.trace(self._graph, trace_example(h, w), check_trace=False)
            self._traces[(h, w)] = t
        return t

    def __call__(self, image, boxes):
        """The :class:`~aom_torch.attributes.pooling.BoxStage` of ``image`` (``(H, W, 3)`` uint8) and
        ``boxes``, or None (see the class)."""
        from aom_torch.attributes.pooling import BoxStage
        from aom_torch.features._checks import as_boxes, as_image
        from aom_torch.features.extractor import FrameSamples

        if self.failed or not isinstance(image, np.ndarray) or image.dtype != np.uint8:
            return None
        if image.ndim != 3 or image.shape[2] != 3 or min(image.shape[:2]) < MIN_TRACE_SIZE:
            return None
        h, w = int(image.shape[0]), int(image.shape[1])
        b = as_boxes(boxes, w, h)
        if b.shape[0] == 0:
            return None
        try:
            trace = self._trace(h, w)
            with torch.no_grad():
                box, _, c0, c1, c2, pixel_xy, hog_xy = trace(torch.from_numpy(np.ascontiguousarray(image)), b)
        except Exception as e:  # noqa: BLE001 - any trace or run failure: the eager stage instead
            self.failed = True
            warnings.warn(f"attributes.trace_box_stage: the traced box stage failed ({type(e).__name__}: {e}); "
                          "running the eager one")
            return None
        samples = FrameSamples(lab=None, texton=None, pixel_xy=pixel_xy, hog=None, hog_xy=hog_xy)
        return BoxStage(as_image(image), b, samples, (c0, c1, c2), box.float())


def traced_box_stage(model: AttributeModel) -> Optional[TracedBoxStage]:
    """A :class:`TracedBoxStage` of ``model`` when it lies on the CPU, else None (CUDA keeps the eager stage)."""
    return TracedBoxStage(model) if model.features.colour_centres.device.type == "cpu" else None
