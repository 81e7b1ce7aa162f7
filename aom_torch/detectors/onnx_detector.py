"""Any ONNX object detector with a YOLO-style output, run through onnxruntime, as a source of detections.

``aom map SEQ --detector MODEL.onnx`` runs this on every frame instead of reading a
detections file. The model's class names (COCO-80 by default, or the ``names`` that
Ultralytics writes into the model's metadata, or ``--detector-classes FILE``) are mapped to
ours with :func:`~aom_torch.core.classes.canonical_class` (COCO ``bottle``, ``chair``,
``couch`` -> ``sofa``, ``dining table`` -> ``diningtable``, ``tv`` -> ``tvmonitor``); all other
classes (person, cup, ...) are dropped.

Stages (:meth:`OnnxDetector.detect`):
    1. letterbox the RGB image to the model's input size, read from the graph (``(1, 3, H, W)``;
       a dynamic size takes ``input_size``, default 640): scale to fit keeping the aspect
       ratio, pad with grey 114, RGB float in [0, 1], NCHW (as Ultralytics' exports expect);
    2. run the session and read the outputs, in one of the layouts below;
    3. for raw outputs: score threshold, then per-class non-maximum suppression in numpy;
    4. undo the letterbox, map the classes, clamp the boxes to the image
       (:func:`~aom_torch.core.types.make_detection`).

Output layouts (a leading batch dimension of 1 may be present everywhere):

* **end-to-end, three tensors** -- boxes ``(N, 4)`` ``x0 y0 x1 y1`` in input pixels, scores
  ``(N,)``, class ids ``(N,)``; matched by name (``box``; ``score``/``conf``; ``class``/``label``)
  or else taken in that order. A fourth tensor named ``num...`` (TensorRT-style ``num_dets``)
  gives how many rows are valid.
* **end-to-end, one tensor** ``(1, N, 6)``: ``x0 y0 x1 y1 score class`` per row (Ultralytics
  ``nms=True``, YOLOv10).
* **raw YOLOv5** ``(1, N, 5 + C)``: ``cx cy w h objectness`` and ``C`` class scores per row
  (score = objectness x class score).
* **raw YOLOv8/v11** ``(1, 4 + C, N)`` (or transposed ``(1, N, 4 + C)``): ``cx cy w h`` and ``C``
  class scores.

``C`` is the number of class names. A model whose tensors fit none of these is refused with
an :class:`~aom_torch.core.errors.InputError` naming the tensor, its shape and what was expected.

Example (a user's own detector)::

    yolo export model=yolov8n.pt format=onnx imgsz=640      # Ultralytics, raw (1, 84, 8400)
    aom map SEQ --out OUT --detector yolov8n.onnx --score-threshold 0.3
"""

from __future__ import annotations

import ast
import math
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from aom_torch.core.classes import CLASSES, canonical_class
from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.types import Detection, Frame, make_detection

__all__ = ["COCO80", "OnnxDetector", "letterbox", "nms", "read_class_names"]

#: The 80 COCO class names in the order of YOLO exports (ids 0..79).
COCO80: tuple[str, ...] = (
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat", "traffic light",
    "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse", "sheep", "cow",
    "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella", "handbag", "tie", "suitcase", "frisbee",
    "skis", "snowboard", "sports ball", "kite", "baseball bat", "baseball glove", "skateboard", "surfboard",
    "tennis racket", "bottle", "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple",
    "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch",
    "potted plant", "bed", "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard", "cell phone",
    "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors", "teddy bear",
    "hair drier", "toothbrush",
)

_PAD = 114


def letterbox(rgb: np.ndarray, width: int, height: int) -> tuple[np.ndarray, float, float, float]:
    """Fit ``rgb (H, W, 3)`` uint8 into ``height`` x ``width`` keeping its aspect ratio, padding with grey.

    Returns:
        ``(1, 3, height, width)`` float32 in [0, 1], the scale ``r`` and the left / top padding:
        an input pixel ``(u, v)`` is ``((u - left) / r, (v - top) / r)`` in the image.
    """
    import cv2

    h, w = rgb.shape[:2]
    r = min(width / w, height / h)
    nw, nh = max(1, int(round(w * r))), max(1, int(round(h * r)))
    left, top = (width - nw) // 2, (height - nh) // 2
    canvas = np.full((height, width, 3), _PAD, dtype=np.uint8)
    resized = rgb if (nw, nh) == (w, h) else cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_LINEAR)
    canvas[top:top + nh, left:left + nw] = resized
    x = canvas.astype(np.float32).transpose(2, 0, 1)[None] / 255.0
    return np.ascontiguousarray(x), float(r), float(left), float(top)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression: indices of the kept ``boxes (N, 4)`` xyxy, best score first."""
    order = np.argsort(-scores, kind="stable")
    x0, y0, x1, y1 = boxes.T
    area = np.maximum(x1 - x0, 0) * np.maximum(y1 - y0, 0)
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        iw = np.maximum(0.0, np.minimum(x1[i], x1[rest]) - np.maximum(x0[i], x0[rest]))
        ih = np.maximum(0.0, np.minimum(y1[i], y1[rest]) - np.maximum(y0[i], y0[rest]))
        inter = iw * ih
        iou = inter / np.maximum(area[i] + area[rest] - inter, 1e-12)
        order = rest[iou <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)


def read_class_names(path: PathLike) -> list[str]:
    """The model's class names in id order: a text file (one name a line, ``#`` comments) or a YAML
    file with ``names`` as a list or an ``{id: name}`` mapping (Ultralytics' data YAML)."""
    p = Path(path)
    if not p.is_file():
        raise InputError("detector class-name file is missing", p)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"detector class-name file is unreadable ({exc})", p) from None
    if p.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise InputError(f"not valid YAML ({str(exc).splitlines()[0]})", p) from None
        names = doc.get("names") if isinstance(doc, dict) else doc
        out = _names_from(names)
        if out is None:
            raise InputError("expected 'names' as a list or an {id: name} mapping", p)
        return out
    out = [s.strip() for s in text.splitlines() if s.strip() and not s.strip().startswith("#")]
    if not out:
        raise InputError("no class names (one name a line)", p)
    return out


def _names_from(names) -> Optional[list[str]]:
    if isinstance(names, (list, tuple)) and names and all(isinstance(n, str) for n in names):
        return list(names)
    if isinstance(names, dict) and names:
        try:
            ids = sorted(int(k) for k in names)
        except (TypeError, ValueError):
            return None
        if ids != list(range(len(ids))) or not all(isinstance(v, str) for v in names.values()):
            return None
        return [names[k] if k in names else names[str(k)] for k in ids]
    return None


def _our_class(name: str) -> Optional[str]:
    try:
        return canonical_class(name, CLASSES)
    except InputError:
        return None


class OnnxDetector:
    """An ONNX object detector as a detections source (see the module docstring for the layouts).

    Args:
        model: the ``.onnx`` file.
        class_names: the model's class names in id order (default: the model's ``names``
            metadata, else :data:`COCO80`).
        score_threshold: detections below this score are dropped.
        iou_threshold: IoU above which raw boxes of one class are suppressed.
        input_size: ``(width, height)`` for a model whose input size is dynamic (default 640x640).
        max_detections: at most this many detections per image (best first).
        threads: onnxruntime intra-op threads (0 = its default).

    Raises:
        InputError: missing or unreadable model, an input that is not ``(1, 3, H, W)``, or
            declared output shapes that fit no layout (the message names the tensor).
    """

    def __init__(self, model: PathLike, class_names: Optional[Sequence[str]] = None, score_threshold: float = 0.25,
                 iou_threshold: float = 0.45, input_size: Optional[tuple[int, int]] = None,
                 max_detections: int = 100, threads: int = 0) -> None:
        self.path = Path(model)
        if not self.path.is_file():
            raise InputError("detector model is missing", self.path)
        if not (0.0 <= score_threshold <= 1.0) or not (0.0 < iou_threshold <= 1.0):
            raise InputError(f"score_threshold must lie in [0, 1] and iou_threshold in (0, 1], got "
                             f"{score_threshold!r}, {iou_threshold!r}", self.path)
        try:
            import onnxruntime as ort
        except ImportError:
            raise InputError("the ONNX detector needs onnxruntime: pip install 'aom-torch[onnx]'", self.path) from None
        opts = ort.SessionOptions()
        if threads > 0:
            opts.intra_op_num_threads = int(threads)
            opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(self.path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(f"not a usable ONNX model ({first})", self.path) from None
        self.score_threshold = float(score_threshold)
        self.iou_threshold = float(iou_threshold)
        self.max_detections = int(max_detections)

        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise InputError(f"expected one image input, the model has {len(inputs)}: "
                             f"{', '.join(repr(i.name) for i in inputs)}", self.path)
        inp = inputs[0]
        shape = list(inp.shape)
        if len(shape) != 4 or (isinstance(shape[1], int) and shape[1] != 3) or \
                (isinstance(shape[0], int) and shape[0] != 1):
            raise InputError(f"input {inp.name!r} has shape {_fmt(shape)}; expected (1, 3, H, W)", self.path)
        if inp.type not in ("tensor(float)", "tensor(float16)"):
            raise InputError(f"input {inp.name!r} is {inp.type}; expected tensor(float) or tensor(float16)", self.path)
        self.input_name = inp.name
        self._input_dtype = np.float16 if inp.type == "tensor(float16)" else np.float32
        h, w = shape[2], shape[3]
        dw, dh = input_size if input_size is not None else (640, 640)
        self.input_width = w if isinstance(w, int) and w > 0 else int(dw)
        self.input_height = h if isinstance(h, int) and h > 0 else int(dh)

        names = list(class_names) if class_names is not None else self._metadata_names()
        self.class_names: tuple[str, ...] = tuple(names if names else COCO80)
        self._map = [_our_class(n) for n in self.class_names]
        if not any(self._map):
            raise InputError(f"none of the model's {len(self.class_names)} classes is one of ours "
                             f"({', '.join(CLASSES)}); pass --detector-classes", self.path)
        self.output_names = [o.name for o in self.session.get_outputs()]
        self._check_declared_outputs()

    # ------------------------------------------------------------------ setup

    def _metadata_names(self) -> Optional[list[str]]:
        try:
            meta = self.session.get_modelmeta().custom_metadata_map
        except Exception:  # pragma: no cover - metadata is optional
            return None
        text = meta.get("names") if meta else None
        if not text:
            return None
        try:
            return _names_from(ast.literal_eval(text))  # literals only: no code runs
        except (ValueError, SyntaxError):
            return None

    def _check_declared_outputs(self) -> None:
        """Refuse, before any frame, a model whose static output shapes fit no layout."""
        outs = self.session.get_outputs()
        if len(outs) == 1:
            shape = outs[0].shape
            if len(shape) != 3:
                raise self._shape_error(outs[0].name, shape)
            dims = [d for d in shape if isinstance(d, int)]
            if len(dims) == 3:
                self._raw_layout(outs[0].name, tuple(dims))
        elif len(outs) in (3, 4):
            for o in outs:
                if len(o.shape) > 3:
                    raise InputError(f"output {o.name!r} has shape {_fmt(o.shape)}; expected boxes (N, 4), scores (N,), "
                                     "class ids (N,) (optionally with a leading 1)", self.path)
        else:
            raise InputError(f"expected 1 output (YOLO raw or (1, N, 6)) or 3 (boxes, scores, class ids), the model "
                             f"has {len(outs)}: {', '.join(repr(o.name) for o in outs)}", self.path)

    def _shape_error(self, name: str, shape) -> InputError:
        c = len(self.class_names)
        return InputError(f"output {name!r} has shape {_fmt(shape)}; with {c} classes expected (1, N, {5 + c}) "
                          f"(YOLOv5), (1, {4 + c}, N) or (1, N, {4 + c}) (YOLOv8) or (1, N, 6) (end-to-end)", self.path)

    def _raw_layout(self, name: str, shape: tuple) -> str:
        c = len(self.class_names)
        if len(shape) != 3 or shape[0] != 1:
            raise self._shape_error(name, shape)
        a, b = shape[1], shape[2]
        if a == 4 + c and not (b == 5 + c and a > b):
            return "v8t"  # (1, 4 + C, N)
        if b == 5 + c:
            return "v5"
        if b == 4 + c:
            return "v8"
        if b == 6:
            return "e2e6"
        raise self._shape_error(name, shape)

    # ------------------------------------------------------------------ running

    def __call__(self, frame: Frame) -> list[Detection]:
        """Detections of a frame (its RGB image and timestamp)."""
        return self.detect(frame.rgb, frame.timestamp)

    def detect(self, rgb: np.ndarray, timestamp: float = float("nan")) -> list[Detection]:
        """Detections of ``rgb (H, W, 3)`` uint8, in our classes, best score first.

        Raises:
            InputError: an output tensor of a shape that fits no layout (named in the message).
        """
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise InputError(f"detector: rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}", self.path)
        x, r, left, top = letterbox(rgb, self.input_width, self.input_height)
        outputs = self.session.run(None, {self.input_name: x.astype(self._input_dtype, copy=False)})
        boxes, scores, cls = self._parse(outputs)
        if boxes.shape[0] == 0:
            return []
        boxes = (boxes - np.array([left, top, left, top])) / r
        h, w = rgb.shape[:2]
        out: list[Detection] = []
        for i in np.argsort(-scores, kind="stable"):
            ours = self._map[int(cls[i])]
            if ours is None:
                continue
            try:
                out.append(make_detection(ours, boxes[i].tolist(), float(np.clip(scores[i], 0.0, 1.0)), w, h,
                                          timestamp=float(timestamp)))
            except InputError:
                continue  # a box outside the image (in the padding) or empty after clamping
            if len(out) >= self.max_detections:
                break
        return out

    def _parse(self, outputs: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        names = self.output_names
        if len(outputs) == 1:
            a = np.asarray(outputs[0])
            layout = self._raw_layout(names[0], a.shape)
            if layout == "e2e6":
                rows = a[0].astype(np.float64)
                return self._end_to_end(rows[:, :4], rows[:, 4], rows[:, 5], names[0], names[0], names[0])
            return self._raw(a, layout)
        return self._three(outputs)

    def _raw(self, a: np.ndarray, layout: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows = (a[0].T if layout == "v8t" else a[0]).astype(np.float64)
        if layout == "v5":
            cls_scores = rows[:, 5:] * rows[:, 4:5]
        else:
            cls_scores = rows[:, 4:]
        cls = np.argmax(cls_scores, axis=1)
        scores = cls_scores[np.arange(len(rows)), cls]
        keep = np.isfinite(scores) & (scores >= self.score_threshold) & np.all(np.isfinite(rows[:, :4]), axis=1)
        rows, scores, cls = rows[keep], scores[keep], cls[keep]
        cx, cy, bw, bh = rows[:, 0], rows[:, 1], rows[:, 2], rows[:, 3]
        boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
        if len(boxes):
            offset = cls[:, None] * (4.0 * max(self.input_width, self.input_height))  # per-class NMS in one call
            k = nms(boxes + offset, scores, self.iou_threshold)[: self.max_detections]
            boxes, scores, cls = boxes[k], scores[k], cls[k]
        return boxes, scores, cls

    def _three(self, outputs: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        names = list(self.output_names)
        arrays = dict(zip(names, (np.asarray(o) for o in outputs)))
        count = None
        num = [n for n in names if n.lower().startswith("num")]
        if len(names) == 4:
            if len(num) != 1:
                raise InputError(f"a model with 4 outputs needs one named 'num...' (valid rows), got "
                                 f"{', '.join(repr(n) for n in names)}", self.path)
            v = arrays[num[0]].reshape(-1)
            if v.size != 1:
                raise InputError(f"output {num[0]!r} has shape {_fmt(arrays[num[0]].shape)}; expected (1,) or (1, 1)",
                                 self.path)
            count = int(v[0])
            names.remove(num[0])

        def pick(keys: tuple[str, ...]) -> Optional[str]:
            hits = [n for n in names if any(k in n.lower() for k in keys)]
            return hits[0] if len(hits) == 1 else None

        nb, ns, nc = pick(("box",)), pick(("score", "conf")), pick(("class", "label", "cls"))
        if len({nb, ns, nc} - {None}) != 3:
            nb, ns, nc = names
        b, s, c = arrays[nb], arrays[ns], arrays[nc]
        if b.ndim == 3 and b.shape[0] == 1:
            b = b[0]
        if s.ndim == 2 and s.shape[0] == 1 and b.ndim == 2 and s.shape[1] == b.shape[0]:
            s = s[0]
        if c.ndim == 2 and c.shape[0] == 1 and b.ndim == 2 and c.shape[1] == b.shape[0]:
            c = c[0]
        if s.ndim == 2 and s.shape[1] == 1:
            s = s[:, 0]
        if c.ndim == 2 and c.shape[1] == 1:
            c = c[:, 0]
        if count is not None and b.ndim == 2:
            b, s, c = b[:count], s[:count], c[:count]
        return self._end_to_end(b, s, c, nb, ns, nc)

    def _end_to_end(self, b: np.ndarray, s: np.ndarray, c: np.ndarray, nb: str, ns: str,
                    nc: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if b.ndim != 2 or b.shape[1] != 4:
            raise InputError(f"output {nb!r} has shape {_fmt(b.shape)}; expected boxes (N, 4) x0 y0 x1 y1", self.path)
        n = b.shape[0]
        if s.shape != (n,):
            raise InputError(f"output {ns!r} has shape {_fmt(s.shape)}; expected scores ({n},) to match "
                             f"{nb!r} {_fmt(b.shape)}", self.path)
        if c.shape != (n,):
            raise InputError(f"output {nc!r} has shape {_fmt(c.shape)}; expected class ids ({n},) to match "
                             f"{nb!r} {_fmt(b.shape)}", self.path)
        b = b.astype(np.float64)
        s = s.astype(np.float64)
        cf = c.astype(np.float64)
        keep = np.isfinite(s) & (s >= self.score_threshold) & np.all(np.isfinite(b), axis=1) & np.isfinite(cf)
        b, s, cf = b[keep], s[keep], cf[keep]
        ci = np.rint(cf).astype(np.int64)
        bad = (ci < 0) | (ci >= len(self.class_names))
        if bad.any():
            raise InputError(f"output {nc!r} has class id {int(ci[bad][0])}, but the detector has "
                             f"{len(self.class_names)} class names (ids 0..{len(self.class_names) - 1}); "
                             "pass --detector-classes", self.path)
        return b, s, ci

    def describe(self) -> str:
        """One line for logs and ``run.json``."""
        kept = sorted({m for m in self._map if m})
        return (f"{self.path} ({self.input_width}x{self.input_height} input, {len(self.class_names)} classes -> "
                f"{', '.join(kept)}; score >= {self.score_threshold})")


def _fmt(shape) -> str:
    dims = ["?" if d is None or (isinstance(d, float) and math.isnan(d)) else str(d) for d in shape]
    return "(" + ", ".join(dims) + ("," if len(dims) == 1 else "") + ")"
