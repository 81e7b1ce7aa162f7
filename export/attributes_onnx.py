"""ONNX export of the attribute stage: one graph from (RGB image, boxes) to attribute probabilities.

Graph (opset 17, exported with the TorchScript tracer; dynamic image size and box count):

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
    equal-valued operations: the nearest centre's top two scores by group maxima rather than
    ArgMax + ScatterElements + ReduceMax, the strongest HOG channel by 0/1 weights rather than
    Where. The numbers agree with eager PyTorch to float32 rounding. The image must be at least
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
from aom_torch.core.errors import InputError, ModelFileError, PathLike

OPSET = 17
INPUT_NAMES = ("rgb", "boxes")
OUTPUT_NAMES = ("probabilities",)


class AttributeGraph(nn.Module):
    """What is exported: uint8 ``(H, W, 3)`` image + ``(D, 4)`` boxes -> ``(D, K)`` probabilities."""

    def __init__(self, model: AttributeModel) -> None:
        super().__init__()
        self.model = model.eval()

    def forward(self, rgb: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        x = rgb.permute(2, 0, 1)[None].to(torch.float32) / 255.0
        return self.model(x, boxes)


def export_attributes_onnx(model: AttributeModel, path: PathLike, example_size: tuple[int, int] = (480, 640),
                           opset: int = OPSET) -> Path:
    """Trace ``model`` on an example frame and write the ONNX graph to ``path`` (atomically).

    Args:
        model: a CPU :class:`AttributeModel`.
        path: output ``.onnx`` file.
        example_size: ``(H, W)`` of the tracing example; HOG pyramid levels are kept when the
            example has room for one block in them, so export at the camera's size.
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    h, w = example_size
    if h < 16 or w < 16:
        raise InputError(f"example_size must be at least 16x16, got {h}x{w}")
    graph = AttributeGraph(model.cpu())
    g = torch.Generator().manual_seed(0)
    rgb = torch.randint(0, 256, (h, w, 3), dtype=torch.uint8, generator=g)
    boxes = torch.tensor([[0.0, 0.0, float(w // 2), float(h // 2)], [w / 4, h / 4, float(w), float(h)]]).floor()
    tmp = out.with_name(out.name + ".tmp")
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")     # tracer warnings about shape-dependent Python ints
        torch.onnx.export(graph, (rgb, boxes), str(tmp), dynamo=False, opset_version=opset,
                          input_names=list(INPUT_NAMES), output_names=list(OUTPUT_NAMES),
                          dynamic_axes={"rgb": {0: "height", 1: "width"}, "boxes": {0: "boxes"},
                                        "probabilities": {0: "boxes"}})
    import onnx

    m = onnx.load(str(tmp))
    meta = {"aom_torch.attributes": ",".join(model.names),
            "aom_torch.min_size": "16", "aom_torch.export_size": f"{h}x{w}"}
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
        try:
            self.session = ort.InferenceSession(str(p), opts, providers=list(providers or ["CPUExecutionProvider"]))
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelFileError(f"onnxruntime cannot load the graph ({str(exc).splitlines()[0]})", p) from None
        meta = self.session.get_modelmeta().custom_metadata_map
        names = meta.get("aom_torch.attributes")
        if names is None:
            raise ModelFileError("not an aom_torch attribute graph (no aom_torch.attributes metadata)", p)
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


def _as_uint8_hwc(image) -> np.ndarray:
    if isinstance(image, torch.Tensor):
        raise InputError("image: the ONNX runner takes a numpy (H, W, 3) uint8 array")
    a = np.asarray(image)
    if a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 1):
        raise InputError("image: expected an RGB image (H, W, 3), got a grayscale image; replicate the channel "
                         "to RGB if that is what you mean")
    if a.ndim == 3 and a.shape[2] == 4:
        raise InputError("image: expected an RGB image (H, W, 3), got an RGBA image; drop the alpha channel "
                         "(image[..., :3])")
    if a.ndim != 3 or a.shape[2] != 3:
        raise InputError(f"image: expected an RGB array of shape (H, W, 3), got {a.shape}")
    if a.dtype == np.uint8:
        return np.ascontiguousarray(a)
    if a.dtype in (np.float32, np.float64):
        if a.size and (a.min() < 0 or a.max() > 1):
            raise InputError(f"image: float pixels must lie in [0, 1], got [{a.min():g}, {a.max():g}]")
        return np.ascontiguousarray(np.round(a * 255.0).astype(np.uint8))
    raise InputError(f"image: expected uint8 or float pixels, got dtype {a.dtype}")


def _clamp_boxes(boxes, width: int, height: int) -> np.ndarray:
    try:
        b = np.asarray(boxes, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("boxes: expected numbers [[x0, y0, x1, y1], ...]") from None
    if b.size == 0:
        return np.zeros((0, 4), np.float32)
    if b.ndim == 1 and b.shape[0] == 4:
        b = b[None]
    if b.ndim != 2 or b.shape[1] != 4:
        raise InputError(f"boxes: expected shape (D, 4) [x0, y0, x1, y1], got {b.shape}")
    if not np.isfinite(b).all():
        i = int(np.flatnonzero(~np.isfinite(b).all(1))[0])
        raise InputError(f"boxes[{i}]: box values must be finite, got {b[i].tolist()}")
    lo = np.stack([np.clip(np.floor(b[:, 0]), 0, width), np.clip(np.floor(b[:, 1]), 0, height)], 1)
    hi = np.stack([np.clip(np.ceil(b[:, 2]), 0, width), np.clip(np.ceil(b[:, 3]), 0, height)], 1)
    empty = (hi <= lo).any(1)
    if empty.any():
        i = int(np.flatnonzero(empty)[0])
        raise InputError(f"boxes[{i}]: box {b[i].tolist()} is empty after clamping to the {width}x{height} image")
    return np.concatenate([lo, hi], 1).astype(np.float32)
