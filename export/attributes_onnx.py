"""ONNX export of the attribute stage: (RGB image, boxes) to attribute probabilities, or to the box stage.

Two graphs. :func:`export_attributes_onnx` (``aom export onnx``, run by :class:`OnnxAttributeRunner`)
gives the box model's probabilities. :func:`export_box_stage_onnx` (``aom export attributes``)
gives, besides them, the box features and the samples' codes and centres
(:class:`BoxStageGraph`): what the mask head needs, for the torch-free scorer
:class:`aom_torch.attributes.onnx_scorer.OnnxAttributeScorer`.

Probability graph (opset 17, exported with the TorchScript tracer; dynamic image size and box count):

    inputs   rgb    (H, W, 3) uint8          the camera image
             boxes  (D, 4)    float32        [x0, y0, x1, y1] pixels, integer-valued, half-open,
                                             clamped to the image, non-empty
    output   probabilities (D, K) float32    one row per box, columns in the model's order

Everything of Alg. 4.1 is inside: LAB, MR8 textons, the HOG pyramid, nearest-centre
quantisation to the three codebooks, the 7-region histograms (``ScatterElements`` with
``add``), and ``sigmoid(X W^T + b)``. The checks of the eager API (image layout, dtype, box
clamping) run in :class:`OnnxAttributeRunner` before the graph, in numpy.

Notes:
    The graph skips the same work as the eager path: texture is filtered and HOG computed only on
    the boxes' bounding rectangle (plus the filters' reach), with every window bound a tensor so
    that the sizes stay dynamic. Where onnxruntime has a slow kernel the graph uses other,
    equal-valued operations: the nearest centre in a ``Loop`` over blocks of rows (each block's
    scores stay in the cache) by group maxima rather than a full-width ArgMax or TopK, the
    strongest HOG channel by 0/1 weights rather than Where. The numbers agree with eager PyTorch to float32 rounding. The image must be at least
    16x16 (one HOG block); pyramid levels smaller than a block at export time are left out of
    the graph.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch
from torch import nn

from aom_torch.attributes.model import AttributeModel
from aom_torch.attributes.onnx_scorer import as_uint8_image as _as_uint8_hwc
from aom_torch.attributes.onnx_scorer import clamp_boxes as _clamp_boxes
from aom_torch.attributes.traced import MIN_TRACE_SIZE, BoxStageGraph, trace_example
from aom_torch.core.errors import InputError, ModelFileError, PathLike

OPSET = 17
INPUT_NAMES = ("rgb", "boxes")
OUTPUT_NAMES = ("probabilities",)
BOX_STAGE_OUTPUTS = ("box_features", "box_probabilities", "colour_codes", "texton_codes", "hog_codes", "pixel_xy",
                     "hog_xy")
"""Outputs of the box-stage graph (:class:`BoxStageGraph`); the names live in
:data:`aom_torch.attributes.onnx_scorer.BOX_STAGE_OUTPUTS` too (a test checks that they agree)."""


class AttributeGraph(nn.Module):
    """What is exported: uint8 ``(H, W, 3)`` image + ``(D, 4)`` boxes -> ``(D, K)`` probabilities."""

    def __init__(self, model: AttributeModel) -> None:
        super().__init__()
        self.model = model.eval()

    def forward(self, rgb: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        x = rgb.permute(2, 0, 1)[None].to(torch.float32) / 255.0
        return self.model(x, boxes)


def export_box_stage_onnx(model: AttributeModel, path: PathLike, example_size: tuple[int, int] = (480, 640),
                          opset: int = OPSET) -> Path:
    """Trace :class:`BoxStageGraph` of ``model`` on an example frame and write it to ``path`` (atomically).

    The graph's metadata name the attributes, the codebook sizes and the model's fingerprint
    (:func:`aom_torch.attributes.onnx_scorer.model_fingerprint`), so the onnxruntime scorer can tell a
    graph of another model from the one in its folder.

    Args:
        model: a CPU :class:`AttributeModel` (as saved: export the model loaded from its folder).
        path: output ``.onnx`` file.
        example_size: ``(H, W)`` of the tracing example (the camera's size; see :func:`export_attributes_onnx`).
    """
    from aom_torch.attributes.onnx_scorer import BOX_STAGE_GRAPH, model_fingerprint

    f = model.features
    fp = model_fingerprint(f.colour_centres.detach().cpu().numpy(), f.texton_centres.detach().cpu().numpy(),
                           f.hog_centres.detach().cpu().numpy(), model.weight.detach().cpu().numpy(),
                           model.bias.detach().cpu().numpy())
    dyn = {"rgb": {0: "height", 1: "width"}, "boxes": {0: "boxes"}, "box_features": {0: "boxes"},
           "box_probabilities": {0: "boxes"}, "colour_codes": {0: "pixels"}, "texton_codes": {0: "pixels"},
           "hog_codes": {0: "blocks"}, "pixel_xy": {0: "pixels"}, "hog_xy": {0: "blocks"}}
    meta = {"aom_torch.graph": BOX_STAGE_GRAPH, "aom_torch.codebook_sizes": ",".join(str(k) for k in f.sizes),
            "aom_torch.feature_size": str(f.feature_size), "aom_torch.model_fingerprint": fp}
    return _export(BoxStageGraph(model.cpu()), model, path, example_size, opset, BOX_STAGE_OUTPUTS, dyn, meta)


def export_attributes_onnx(model: AttributeModel, path: PathLike, example_size: tuple[int, int] = (480, 640),
                           opset: int = OPSET) -> Path:
    """Trace ``model`` on an example frame and write the ONNX graph to ``path`` (atomically).

    Args:
        model: a CPU :class:`AttributeModel`.
        path: output ``.onnx`` file.
        example_size: ``(H, W)`` of the tracing example; HOG pyramid levels are kept when the
            example has room for one block in them, so export at the camera's size.
    """
    return _export(AttributeGraph(model.cpu()), model, path, example_size, opset, OUTPUT_NAMES,
                   {"rgb": {0: "height", 1: "width"}, "boxes": {0: "boxes"}, "probabilities": {0: "boxes"}}, {})


def _export(graph: nn.Module, model: AttributeModel, path: PathLike, example_size: tuple[int, int], opset: int,
            outputs: Sequence[str], dynamic_axes: dict, meta: dict) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    h, w = example_size
    if h < MIN_TRACE_SIZE or w < MIN_TRACE_SIZE:
        raise InputError(f"example_size must be at least {MIN_TRACE_SIZE}x{MIN_TRACE_SIZE}, got {h}x{w}")
    rgb, boxes = trace_example(h, w)
    tmp = out.with_name(out.name + ".tmp")
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")     # tracer warnings about shape-dependent Python ints
        torch.onnx.export(graph, (rgb, boxes), str(tmp), dynamo=False, opset_version=opset,
                          input_names=list(INPUT_NAMES), output_names=list(outputs), dynamic_axes=dynamic_axes)
    import onnx

    m = onnx.load(str(tmp))
    meta = {"aom_torch.attributes": ",".join(model.names),
            "aom_torch.min_size": "16", "aom_torch.export_size": f"{h}x{w}", **meta}
    for k, v in meta.items():
        entry = m.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.save(m, str(tmp))
    tmp.replace(out)
    return out


class OnnxAttributeRunner:
    """Runs an exported attribute graph with onnxruntime on the CPU (or another provider).

    Args:
        path: the ``.onnx`` file.
        threads: intra-op threads (None: onnxruntime's default).
        providers: onnxruntime execution providers (default CPU).
    """

    def __init__(self, path: PathLike, threads: Optional[int] = None, providers: Optional[Sequence[str]] = None) -> None:
        import onnxruntime as ort

        p = Path(path)
        if not p.is_file():
            raise ModelFileError("ONNX attribute graph is missing (make one with `aom export onnx`)", p)
        opts = ort.SessionOptions()
        if threads is not None:
            opts.intra_op_num_threads = int(threads)
            opts.inter_op_num_threads = 1
        # pool threads spin while a run lasts (a graph of ~1400 mostly small nodes: waking sleeping
        # threads for each cost 2 threads ~20% of the run) and stop the moment it returns: a pool
        # left spinning takes the cores from whatever runs next on them, torch in the benchmark included
        opts.add_session_config_entry("session.intra_op.allow_spinning", "1")
        opts.add_session_config_entry("session.force_spinning_stop", "1")
        try:
            self.session = ort.InferenceSession(str(p), opts, providers=list(providers or ["CPUExecutionProvider"]))
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelFileError(f"onnxruntime cannot load the graph ({str(exc).splitlines()[0]})", p) from None
        meta = self.session.get_modelmeta().custom_metadata_map
        names = meta.get("aom_torch.attributes")
        if names is None:
            raise ModelFileError("not an aom_torch attribute graph (no aom_torch.attributes metadata)", p)
        if meta.get("aom_torch.graph") is not None:
            raise ModelFileError(f"a {meta['aom_torch.graph']} graph, not the probability graph of `aom export onnx` "
                                 "(run it with aom_torch.attributes.onnx_scorer.OnnxAttributeScorer)", p)
        self.names = tuple(names.split(","))
        self.min_size = int(meta.get("aom_torch.min_size", "16"))

    def __call__(self, image: np.ndarray, boxes) -> np.ndarray:
        """``(H, W, 3)`` uint8 image and pixel boxes -> ``(D, K)`` float32 probabilities."""
        img = _as_uint8_hwc(image)
        h, w = img.shape[:2]
        if h < self.min_size or w < self.min_size:
            raise InputError(f"image: the ONNX graph needs at least {self.min_size}x{self.min_size} pixels, got {w}x{h}")
        b = _clamp_boxes(boxes, w, h)
        if len(b) == 0:
            return np.zeros((0, len(self.names)), np.float32)
        return self.session.run(list(OUTPUT_NAMES), {"rgb": img, "boxes": b})[0]
