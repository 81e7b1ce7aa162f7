"""The attribute stage of the mapping pipeline: a scorer for :func:`aom_torch.mapping.pipeline.build_map`.

``AttributeScorer(frame, detections, masks) -> (D, K)`` probabilities in the order of the
configuration's attribute list (``general.attributes``), ready for the OAD (eq. 4.8).
Features come from the full boxes, as in the dissertation (§4.2.1): HOG needs the background at
object boundaries. The six hue attributes are, by default, appendix A's HSV histogram thresholds
on each detection's segmentation mask instead (:mod:`aom_torch.attributes.colour`): on held-out
simulated scenes their ROC-AUC is 0.96-1.00 against 0.53-0.99 for the box classifiers, whose
boxes mix the object's colour with the background's; black / gray / light / bright stay learned
(rendered brightness depends on shading, which the classifiers learned and thresholds do not).

When the model folder also holds a mask head (:class:`aom_torch.attributes.pooling.MaskAttributeHead`,
stored in the same two files; the shipped model has one), detections with a mask get the
attributes the head lists in ``use`` from logistic regressions on the box features *and*
features pooled over the mask (its colour / texton / HOG histograms, colour statistics and, with
depth and pose, 3D shape statistics; the shipped head also takes the detection's class as a
one-hot); the other attributes, and detections without a mask, keep the box model's. The
features of both come from one pass of the descriptors and one quantisation
(``mask_head="off"``, config ``attributes.mask_head: 'off'``, keeps the box model for all).
Held-out figures: ``docs/attributes/RESULTS.md``.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
import torch

from aom_torch.attributes.model import AttributeModel, load_attribute_model
from aom_torch.core.errors import ConfigError, ModelFileError, PathLike
from aom_torch.core.types import Detection, Frame


class AttributeScorer:
    """Loads an attribute model once and scores every frame's detections in one batch.

    Args:
        model: a loaded :class:`AttributeModel`, a model folder, or None for the shipped one.
        names: attribute order of the output (default: the model's); every name must be in
            the model.
        device: torch device of the stage.
        hue_attributes: ``hsv`` (the six hues from the mask's HSV histogram) or ``learned``.
        mask_head: ``"auto"`` (the head in the model folder, if any), ``"off"`` or None (box model
            only) or a :class:`~aom_torch.attributes.pooling.MaskAttributeHead`.
        trace_box_stage: on the CPU, :meth:`prepare` runs the box stage as a TorchScript trace
            (:mod:`aom_torch.attributes.traced`; ``attributes.trace_box_stage``, on in ``aom map``),
            unless the compiled kernels (:mod:`aom_torch.features._fast`, numba) are available:
            the eager stage with them is faster (``aom map`` on the demo: 162 against 196 ms a frame).
    """

    def __init__(self, model: AttributeModel | PathLike | None = None, names: Optional[Sequence[str]] = None,
                 device: str | torch.device = "cpu", hue_attributes: str = "hsv", mask_head="auto",
                 trace_box_stage: bool = False) -> None:
        from aom_torch.attributes.model import default_model_dir
        from aom_torch.attributes.pooling import MaskAttributeHead

        self.model = model.to(device) if isinstance(model, AttributeModel) else load_attribute_model(model, device)
        self.model.eval()
        self.names = tuple(names) if names is not None else self.model.names
        missing = [n for n in self.names if n not in self.model.names]
        if missing:
            raise ModelFileError(f"the attribute model has no classifier for {missing}; it knows "
                                 f"{list(self.model.names)}")
        self._order = torch.tensor([self.model.names.index(n) for n in self.names], dtype=torch.long)
        from aom_torch.attributes.colour import COLOUR_NAMES

        self.hue_attributes = hue_attributes
        # (output column, column of hsv_colour_probabilities) of the hue attributes in the output
        self._hue_cols = [(i, COLOUR_NAMES.index(n)) for i, n in enumerate(self.names) if n in COLOUR_NAMES[:6]]
        if isinstance(mask_head, str) and mask_head not in ("auto", "off"):
            raise ConfigError(f"mask_head: must be 'auto' or 'off', got {mask_head!r}")
        if isinstance(mask_head, str) and mask_head == "off":
            mask_head = None
        if isinstance(mask_head, str) and mask_head == "auto":
            # the head beside a model folder (none for a model object given in memory)
            folder = None if isinstance(model, AttributeModel) else (default_model_dir() if model is None else model)
            mask_head = None if folder is None else MaskAttributeHead.load(folder, self.model.features)
        if mask_head is not None and not isinstance(mask_head, MaskAttributeHead):
            raise ModelFileError(f"mask_head must be 'auto', 'off', None or a MaskAttributeHead, "
                                 f"got {type(mask_head).__name__}")
        self.head = mask_head
        self._traced = None
        from aom_torch.features import _fast

        # the compiled kernels make the eager stage faster than the trace (which cannot call them)
        if trace_box_stage and not _fast.AVAILABLE:
            from aom_torch.attributes.traced import traced_box_stage

            self._traced = traced_box_stage(self.model)
        # (output column, column of the head's output) of the attributes the head decides
        self._head_cols = [] if mask_head is None else [
            (i, mask_head.names.index(n)) for i, n in enumerate(self.names) if n in mask_head.use]

    @classmethod
    def from_config(cls, cfg) -> "AttributeScorer":
        """From a :class:`~aom_torch.config.Config` (``attributes.model``, ``attributes.device``,
        ``attributes.hue_attributes``, ``attributes.mask_head``)."""
        cfg.attributes.validate("attributes")
        return cls(cfg.attributes.model, cfg.general.attributes, cfg.attributes.device,
                   cfg.attributes.hue_attributes, mask_head=cfg.attributes.mask_head,
                   trace_box_stage=cfg.attributes.trace_box_stage)

    def __call__(self, frame: Frame, detections: Sequence[Detection],
                 masks: Optional[Sequence[np.ndarray]] = None) -> Optional[np.ndarray]:
        return self.finish(self.prepare(frame, detections), frame, detections, masks)

    def prepare(self, frame: Frame, detections: Sequence[Detection]):
        """The part of a frame's scoring that needs no masks (descriptors, codes and box features;
        with no mask head, the box model's probabilities). It reads only ``frame.rgb`` and the
        boxes, so the frame loop can run it in a worker thread while the frame is segmented;
        :meth:`finish` completes it. ``scorer(frame, dets, masks)`` is ``finish(prepare(...))``."""
        if not detections:
            return None
        boxes = [d.box for d in detections]
        if self._head_cols:
            from aom_torch.attributes.pooling import box_stage

            st = self._traced(frame.rgb, boxes) if self._traced is not None else None
            return st if st is not None else box_stage(self.model.features, frame.rgb, boxes)
        p = self.model.predict(frame.rgb, boxes)
        return p[:, self._order.to(p.device)].double().cpu().numpy()

    def finish(self, prepared, frame: Frame, detections: Sequence[Detection],
               masks: Optional[Sequence[np.ndarray]] = None) -> Optional[np.ndarray]:
        """``(D, K)`` probabilities from :meth:`prepare`'s result and the detections' masks."""
        if not detections or prepared is None:
            return None
        boxes = [d.box for d in detections]
        rows = [i for i, m in enumerate(masks or ()) if m is not None]
        fractions = None
        if not self._head_cols:
            out = prepared.copy()
        elif rows:
            out, fractions = self._with_head(prepared, frame, detections, boxes, masks, rows)
        else:
            from aom_torch.attributes.model import attribute_probabilities

            dev = self.model.weight.device
            with torch.no_grad():
                p = attribute_probabilities(prepared.box.to(dev), self.model.weight, self.model.bias)
            out = p[:, self._order.to(p.device)].double().cpu().numpy()
        if self.hue_attributes == "hsv" and rows and self._hue_cols:  # detections without a mask keep the model's
            from aom_torch.attributes.colour import hsv_colour_probabilities, hue_probabilities

            sub = [masks[i] for i in rows]
            if fractions is None:
                hsv = hsv_colour_probabilities(frame.rgb, sub, [boxes[i] for i in rows])
            else:   # the head's appearance statistics already hold the HSV fractions of the masks
                hsv = hue_probabilities(frame.rgb, sub, prepared.boxes[rows].cpu().tolist(), fractions)
            cols, src = zip(*self._hue_cols)
            out[np.ix_(rows, list(cols))] = hsv[:, list(src)]
        return out

    def _with_head(self, st, frame: Frame, detections, boxes, masks, rows) -> tuple[np.ndarray, np.ndarray]:
        """Probabilities with the head's columns for the masked ``rows``, and those rows' HSV
        fractions (the first columns of the appearance statistics)."""
        from aom_torch.attributes.model import attribute_probabilities
        from aom_torch.attributes.pooling import mask_stage

        masks = list(masks)[:len(boxes)] + [None] * max(0, len(boxes) - len(masks))
        k = frame.intrinsics
        rgb = frame.rgb if isinstance(frame.rgb, np.ndarray) and frame.rgb.dtype == np.uint8 else None
        xb, xm, fractions = mask_stage(self.model.features, st, masks, frame.depth, (k.fx, k.fy, k.cx, k.cy),
                                       frame.T_world_cam, fractions=True, pixels=rgb)
        dev = self.model.weight.device
        with torch.no_grad():
            p = attribute_probabilities(xb.to(dev), self.model.weight, self.model.bias)
        out = p[:, self._order.to(p.device)].double().cpu().numpy()
        labels = [detections[i].class_name for i in rows]
        ph = self.head.probabilities(xb[rows], xm[rows], labels).double().numpy()
        cols, src = zip(*self._head_cols)
        out[np.ix_(rows, list(cols))] = ph[:, list(src)]
        return out, fractions[rows]
