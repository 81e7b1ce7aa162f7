"""The attribute stage on onnxruntime + numpy: :class:`OnnxAttributeScorer`, the same scorer as
:class:`~aom_torch.attributes.scorer.AttributeScorer` (same interface, same probabilities) without torch.

Stages (chapter 4, as the torch scorer):

1. box stage, one ONNX graph (``aom export attributes`` writes it from a model folder; made by
   ``export/attributes_onnx.py::BoxStageGraph``): LAB, MR8 textons and the HOG pyramid on the
   boxes' window, nearest-centre codes, the 7-region box histograms ``X`` (§4.2.1) and the box
   model's ``sigmoid(X W^T + b)`` (eqs. 4.6-4.7); it also returns the codes and centres of the
   samples;
2. mask stage, numpy (:mod:`aom_torch.attributes.mask_features`): which samples lie in each
   detection's mask, their code histograms, the mask's appearance and 3D shape statistics;
3. the mask head's sparse logistic regressions on ``[X, mask features, class one-hot]`` for the
   attributes it decides, and appendix A's HSV thresholds for the six hues
   (:mod:`aom_torch.attributes.colour`).

:meth:`~OnnxAttributeScorer.prepare` is stage 1 (no masks: the frame loop runs it in a worker
thread; onnxruntime releases the GIL), :meth:`~OnnxAttributeScorer.finish` stages 2-3. Imports
are numpy, onnxruntime, PyYAML and ``safetensors`` (its numpy API): a test checks that scoring a
frame loads no torch.

Notes:
    The graph is tied to the model it was exported from: its metadata hold a fingerprint of the
    codebooks and box weights (:func:`model_fingerprint`), checked against the model folder when
    the scorer is made, so a graph of another model is an error, not wrong probabilities. The
    head's weights are read from the model folder (they are not in the graph): retraining only
    the head needs no new export. The image must be uint8 (as :class:`~aom_torch.core.types.Frame`
    holds it): the graph takes uint8 pixels.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import NamedTuple, Optional, Sequence

import numpy as np

from aom_torch.attributes.colour import COLOUR_NAMES, hue_probabilities
from aom_torch.attributes.files import META_FILE, ONNX_FILE, default_model_dir
from aom_torch.attributes.mask_features import (APPEARANCE_SIZE, MATERIAL_SIZE, SHAPE_SIZE, HeadArrays, check_masks,
                                                mask_code_histograms, pixel_statistics, read_mask_head,
                                                shape_statistics)
from aom_torch.core.errors import ConfigError, InputError, ModelFileError, PathLike

BOX_STAGE_GRAPH = "box_stage"
"""``aom_torch.graph`` metadata value of the box-stage graph."""
BOX_STAGE_OUTPUTS = ("box_features", "box_probabilities", "colour_codes", "texton_codes", "hog_codes", "pixel_xy",
                     "hog_xy")
NUM_REGIONS = 7
"""Regions of the box histograms (:data:`aom_torch.features.histograms.NUM_REGIONS`)."""
EXPORT_HINT = "write it with `aom export attributes --model MODEL_DIR --out FILE` and set attributes.onnx"


def model_fingerprint(colour_centres: np.ndarray, texton_centres: np.ndarray, hog_centres: np.ndarray,
                      weight: np.ndarray, bias: np.ndarray) -> str:
    """SHA-256 (hex) of a box model's codebooks, dense ``(K, F)`` weights and biases as float32.

    The export writes it into the graph; the scorer computes it from the model folder's
    safetensors. ``-0.0`` counts as ``0.0`` (the files store only the non-zero weights).
    """
    h = hashlib.sha256()
    for a in (colour_centres, texton_centres, hog_centres, weight, bias):
        x = np.ascontiguousarray(np.asarray(a, dtype=np.float32) + np.float32(0.0))
        h.update(repr(x.shape).encode())
        h.update(x.astype("<f4", copy=False).tobytes())
    return h.hexdigest()


class BoxModelInfo(NamedTuple):
    """What the scorer needs to know of a model folder's box model (read with numpy)."""

    names: tuple
    sizes: tuple
    feature_size: int
    fingerprint: str


def read_box_model(folder: PathLike) -> BoxModelInfo:
    """Names, codebook sizes and fingerprint of the box model in ``folder`` (numpy only).

    Raises:
        ModelFileError: missing or malformed files, naming the file.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    from aom_torch.attributes.files import read_model_meta

    tfile, meta = read_model_meta(folder)
    mfile = tfile.parent / META_FILE
    try:
        try:
            t = load_file(str(tfile))
        except (SafetensorError, OSError, ValueError) as exc:
            raise ModelFileError(f"cannot read safetensors ({exc})", tfile) from None
        need = ("colour_centres", "texton_centres", "hog_centres", "weight_index", "weight_value", "bias")
        missing = [k for k in need if k not in t]
        if missing:
            raise ModelFileError(f"missing tensors {missing}", tfile)
        names = tuple(str(n) for n in meta["attributes"])
        sizes = tuple(int(t[k].shape[0]) for k in need[:3])
        k, f = len(names), NUM_REGIONS * sum(sizes)
        idx, val = t["weight_index"].astype(np.int64), t["weight_value"].astype(np.float32)
        if idx.shape != val.shape or idx.ndim != 1 or (idx.size and (int(idx.min()) < 0 or int(idx.max()) >= k * f)):
            raise ModelFileError(f"weight_index/weight_value do not fit a ({k}, {f}) weight matrix", tfile)
        if t["bias"].shape != (k,):
            raise ModelFileError(f"bias has shape {t['bias'].shape}, expected ({k},) for {k} attributes", tfile)
        w = np.zeros(k * f, np.float32)
        w[idx] = val
        fp = model_fingerprint(t["colour_centres"], t["texton_centres"], t["hog_centres"], w.reshape(k, f), t["bias"])
    except ModelFileError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError, IndexError) as exc:
        raise ModelFileError(f"malformed attribute model ({type(exc).__name__}: {exc})".replace("\n", " "),
                             mfile) from None
    return BoxModelInfo(names, sizes, f, fp)


class BoxStageArrays(NamedTuple):
    """:meth:`OnnxAttributeScorer.prepare`'s result: the graph's outputs for a frame's detections."""

    boxes: np.ndarray
    """``(D, 4)`` float32 clamped boxes."""
    box: np.ndarray
    """``(D, F)`` float32 box features."""
    probabilities: np.ndarray
    """``(D, K)`` float32 box-model probabilities, in the model's order."""
    codes: tuple
    """colour ``(N,)``, texton ``(N,)`` and HOG ``(M,)`` int64 codes."""
    pixel_xy: np.ndarray
    """``(N, 2)`` float32 centres of the pixel samples."""
    hog_xy: np.ndarray
    """``(M, 2)`` float32 centres of the HOG blocks."""


class OnnxAttributeScorer:
    """:class:`~aom_torch.attributes.scorer.AttributeScorer` on onnxruntime + numpy (no torch).

    Args:
        model: the model folder (None: the shipped one): its mask head and, to check the graph, its
            codebooks and box weights are read from it.
        onnx: the box-stage graph of that model (None: ``attributes_box_stage.onnx`` in the folder);
            ``aom export attributes`` writes it.
        names: attribute order of the output (default: the model's).
        hue_attributes: ``hsv`` or ``learned`` (as the torch scorer).
        mask_head: ``"auto"`` (the folder's head, if any) or ``"off"`` / None (box model only).
        threads: onnxruntime intra-op threads (None: its default).
        providers: onnxruntime execution providers (default CPU).
        spin: let idle intra-op threads spin between ops (onnxruntime's own default, like
            PyTorch's OpenMP threads): faster for a scorer that runs alone with 2+ threads; off by
            default, as ``aom map`` needs the cores for its other threads.

    Raises:
        ModelFileError: a missing graph (the message says how to make one), a graph that is not a
            box-stage graph or was exported from another model, a malformed model folder.
    """

    def __init__(self, model: Optional[PathLike] = None, onnx: Optional[PathLike] = None,
                 names: Optional[Sequence[str]] = None, hue_attributes: str = "hsv", mask_head="auto",
                 threads: Optional[int] = None, providers: Optional[Sequence[str]] = None,
                 spin: bool = False) -> None:
        if hue_attributes not in ("hsv", "learned"):
            raise ConfigError(f"hue_attributes: must be 'hsv' or 'learned', got {hue_attributes!r}")
        if mask_head is not None and mask_head not in ("auto", "off"):
            raise ConfigError(f"mask_head: must be 'auto', 'off' or None, got {mask_head!r}")
        folder = Path(default_model_dir() if model is None else model)
        info = read_box_model(folder)
        path = Path(onnx) if onnx is not None else folder / ONNX_FILE
        self.session = _session(path, threads, providers, spin)
        self.path = path
        meta = self.session.get_modelmeta().custom_metadata_map
        _check_graph(meta, info, path, folder)
        self.model_names = info.names
        self.sizes = info.sizes
        self.min_size = int(meta.get("aom_torch.min_size", "16"))
        self.names = tuple(names) if names is not None else info.names
        missing = [n for n in self.names if n not in info.names]
        if missing:
            raise ModelFileError(f"the attribute model has no classifier for {missing}; it knows {list(info.names)}")
        self._order = np.array([info.names.index(n) for n in self.names], np.int64)
        self.hue_attributes = hue_attributes
        self._hue_cols = [(i, COLOUR_NAMES.index(n)) for i, n in enumerate(self.names) if n in COLOUR_NAMES[:6]]
        mask_size = sum(info.sizes) + APPEARANCE_SIZE + SHAPE_SIZE + MATERIAL_SIZE
        self.head: Optional[HeadArrays] = read_mask_head(folder, info.feature_size, mask_size) \
            if mask_head == "auto" else None
        self._head_cols = [] if self.head is None else [
            (i, self.head.names.index(n)) for i, n in enumerate(self.names) if n in self.head.use]
        self._linear = None if not self._head_cols else _SparseLogistic(self.head, [s for _, s in self._head_cols])

    @classmethod
    def from_config(cls, cfg) -> "OnnxAttributeScorer":
        """From a :class:`~aom_torch.config.Config` (``attributes.model``, ``attributes.onnx``,
        ``attributes.hue_attributes``, ``attributes.mask_head``; ``general.threads`` as intra-op
        threads, 0 = one per core less one: the frame loop runs the graph in its worker thread
        beside the segmentation, as it gives torch one thread fewer)."""
        import os

        cfg.attributes.validate("attributes")
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        threads = int(cfg.general.threads) or max(1, cores - 1)
        return cls(cfg.attributes.model, cfg.attributes.onnx, cfg.general.attributes, cfg.attributes.hue_attributes,
                   cfg.attributes.mask_head, threads=threads)

    def __call__(self, frame, detections, masks: Optional[Sequence[Optional[np.ndarray]]] = None) -> Optional[np.ndarray]:
        return self.finish(self.prepare(frame, detections), frame, detections, masks)

    def prepare(self, frame, detections) -> Optional[BoxStageArrays]:
        """The box stage of a frame's detections (the graph; reads only ``frame.rgb`` and the boxes)."""
        if not detections:
            return None
        img = as_uint8_image(frame.rgb)
        h, w = img.shape[:2]
        if h < self.min_size or w < self.min_size:
            raise InputError(f"image: the ONNX graph needs at least {self.min_size}x{self.min_size} pixels, got {w}x{h}")
        boxes = clamp_boxes([d.box for d in detections], w, h)
        out = self.session.run(list(BOX_STAGE_OUTPUTS), {"rgb": img, "boxes": boxes})
        box, probs, cc, tc, hc, pxy, hxy = out
        return BoxStageArrays(boxes, box, probs, (cc, tc, hc), pxy, hxy)

    def finish(self, prepared: Optional[BoxStageArrays], frame, detections,
               masks: Optional[Sequence[Optional[np.ndarray]]] = None) -> Optional[np.ndarray]:
        """``(D, K)`` float64 probabilities from :meth:`prepare`'s result and the detections' masks."""
        if not detections or prepared is None:
            return None
        rows = [i for i, m in enumerate(masks or ()) if m is not None]
        out = prepared.probabilities[:, self._order].astype(np.float64)
        fractions = None
        if self._head_cols and rows:
            cols = [i for i, _ in self._head_cols]
            out[np.ix_(rows, cols)], fractions = self._head(prepared, frame, detections, masks, rows)
        if self.hue_attributes == "hsv" and rows and self._hue_cols:  # detections without a mask keep the model's
            hsv = hue_probabilities(frame.rgb, [masks[i] for i in rows], prepared.boxes[rows].tolist(), fractions)
            cols, src = zip(*self._hue_cols)
            out[np.ix_(rows, list(cols))] = hsv[:, list(src)]
        return out

    def _head(self, st: BoxStageArrays, frame, detections, masks, rows) -> tuple[np.ndarray, np.ndarray]:
        """The head's probabilities ``(len(rows), len(head columns))`` of the masked detections and
        their HSV fractions ``(len(rows), 10)`` (of the mask's pixels inside the box)."""
        d = len(st.boxes)
        h, w = frame.rgb.shape[:2]
        masks = list(masks)[:d] + [None] * max(0, d - len(masks))
        check_masks(masks, d, h, w)
        sub, boxes = [masks[i] for i in rows], st.boxes[rows]
        kc, kt, kh = self.sizes
        pooled = [mask_code_histograms(st.pixel_xy, st.hog_xy, st.codes, boxes, sub, (kc, kt, kh), h, w)]
        bl = boxes.tolist()
        k = frame.intrinsics
        # uint8 / 255 in float32 inside, the same values as the torch path's float image
        app, mat = pixel_statistics(frame.rgb, sub, bl)     # one pass over each box's pixels for both
        shp = shape_statistics(frame.depth, sub, bl, (k.fx, k.fy, k.cx, k.cy), frame.T_world_cam)
        parts = [st.box[rows], *pooled, np.concatenate([app, shp, mat], 1).astype(np.float32)]
        if self.head.classes:
            onehot = np.zeros((len(rows), len(self.head.classes)), np.float32)
            for j, i in enumerate(rows):
                c = detections[i].class_name
                if c in self.head.classes:
                    onehot[j, self.head.classes.index(c)] = 1.0
            parts.append(onehot)
        return self._linear(np.concatenate(parts, 1)), app[:, :len(COLOUR_NAMES)]


class _SparseLogistic:
    """``sigmoid(x W^T + b)`` for a few rows of a sparse ``W`` (the mask head): only the non-zero
    weights of those rows are touched, summed in float64."""

    def __init__(self, head: HeadArrays, rows: Sequence[int]) -> None:
        nf = head.num_features
        r, c = head.index // nf, head.index % nf
        keep = np.isin(r, rows)
        pos = {row: j for j, row in enumerate(rows)}
        self.cols = c[keep]
        self.value = head.value[keep].astype(np.float64)
        self.scatter = np.zeros((int(keep.sum()), len(rows)))
        self.scatter[np.arange(len(self.cols)), [pos[int(v)] for v in r[keep]]] = 1.0
        self.bias = head.bias[list(rows)].astype(np.float64)
        self.num_features = nf

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if x.shape[1] != self.num_features:
            raise ModelFileError(f"mask head takes {self.num_features} features, got {x.shape[1]}")
        z = (x[:, self.cols].astype(np.float64) * self.value) @ self.scatter + self.bias
        return _sigmoid(z)


def _sigmoid(z: np.ndarray) -> np.ndarray:
    e = np.exp(-np.abs(z))
    return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def _session(path: Path, threads: Optional[int], providers: Optional[Sequence[str]], spin: bool = False):
    if not path.is_file():
        raise ModelFileError(f"ONNX graph of the attribute box stage is missing: {EXPORT_HINT}, or set "
                             "attributes.backend: torch", path)
    try:
        import onnxruntime as ort
    except ModuleNotFoundError:
        raise ModelFileError("attributes.backend onnxruntime needs the onnxruntime package: "
                             "pip install aom-torch[onnx]", path) from None
    opts = ort.SessionOptions()
    if threads is not None:
        opts.intra_op_num_threads = int(threads)
        opts.inter_op_num_threads = 1
    # by default idle pool threads sleep instead of spinning: the frame loop's other threads need the cores
    opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spin else "0")
    try:
        return ort.InferenceSession(str(path), opts, providers=list(providers or ["CPUExecutionProvider"]))
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own exception types
        raise ModelFileError(f"onnxruntime cannot load the graph ({str(exc).splitlines()[0]})", path) from None


def _check_graph(meta: dict, info: BoxModelInfo, path: Path, folder: Path) -> None:
    if meta.get("aom_torch.graph") != BOX_STAGE_GRAPH:
        what = "the probability graph of `aom export onnx`" if "aom_torch.attributes" in meta else \
            "not an aom_torch attribute graph"
        raise ModelFileError(f"not a box-stage graph ({what}): {EXPORT_HINT}", path)
    try:
        sizes = tuple(int(v) for v in meta["aom_torch.codebook_sizes"].split(","))
        size = int(meta["aom_torch.feature_size"])
        names = tuple(meta["aom_torch.attributes"].split(","))
    except (KeyError, ValueError):
        raise ModelFileError(f"box-stage graph without readable aom_torch metadata: {EXPORT_HINT}", path) from None
    if size != info.feature_size or sizes != info.sizes:
        raise ModelFileError(f"graph made from another attribute model: its feature size is {size} (codebooks "
                             f"{sizes}), the model in {folder} has {info.feature_size} ({info.sizes}); {EXPORT_HINT}",
                             path)
    if names != info.names or meta.get("aom_torch.model_fingerprint") != info.fingerprint:
        raise ModelFileError(f"graph made from another attribute model than the one in {folder} (its codebooks or "
                             f"weights differ); {EXPORT_HINT}", path)


def as_uint8_image(image) -> np.ndarray:
    """A contiguous ``(H, W, 3)`` uint8 array (float images in [0, 1] are rounded to uint8).

    Raises:
        InputError: tensors, grayscale or RGBA images, other layouts, float values outside [0, 1].
    """
    if type(image).__module__.split(".")[0] == "torch":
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


def clamp_boxes(boxes, width: int, height: int) -> np.ndarray:
    """Pixel boxes as ``(D, 4)`` float32, clamped as DESIGN.md (floor / ceil, half-open); numpy's
    :func:`aom_torch.features._checks.as_boxes`, with its messages.

    >>> clamp_boxes([[10.2, 5, 20.5, 30]], 640, 480).tolist()
    [[10.0, 5.0, 21.0, 30.0]]
    """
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
