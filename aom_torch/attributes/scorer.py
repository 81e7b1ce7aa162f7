"""The attribute stage of the mapping pipeline: a scorer for :func:`aom_torch.mapping.pipeline.build_map`.

``AttributeScorer(frame, detections, masks) -> (D, K)`` probabilities in the order of the
configuration's attribute list (``general.attributes``), ready for the OAD (eq. 4.8).
Features come from the full boxes, as in the dissertation (§4.2.1): HOG needs the background at
object boundaries. The six hue attributes are, by default, appendix A's HSV histogram thresholds
on each detection's segmentation mask instead (:mod:`aom_torch.attributes.colour`): on held-out
simulated scenes their ROC-AUC is 0.96-1.00 against 0.53-0.99 for the box classifiers, whose
boxes mix the object's colour with the background's; black / gray / light / bright stay learned
(rendered brightness depends on shading, which the classifiers learned and thresholds do not).
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
import torch

from aom_torch.attributes.model import AttributeModel, load_attribute_model
from aom_torch.core.errors import ModelFileError, PathLike
from aom_torch.core.types import Detection, Frame


class AttributeScorer:
    """Loads an attribute model once and scores every frame's detections in one batch.

    Args:
        model: a loaded :class:`AttributeModel`, a model folder, or None for the shipped one.
        names: attribute order of the output (default: the model's); every name must be in
            the model.
        device: torch device of the stage.
    """

    def __init__(self, model: AttributeModel | PathLike | None = None, names: Optional[Sequence[str]] = None,
                 device: str | torch.device = "cpu", hue_attributes: str = "hsv") -> None:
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

    @classmethod
    def from_config(cls, cfg) -> "AttributeScorer":
        """From a :class:`~aom_torch.config.Config` (``attributes.model``, ``attributes.device``)."""
        return cls(cfg.attributes.model, cfg.general.attributes, cfg.attributes.device,
                   cfg.attributes.hue_attributes)

    def __call__(self, frame: Frame, detections: Sequence[Detection],
                 masks: Optional[Sequence[np.ndarray]] = None) -> Optional[np.ndarray]:
        if not detections:
            return None
        boxes = [d.box for d in detections]
        p = self.model.predict(frame.rgb, boxes)
        out = p[:, self._order.to(p.device)].double().cpu().numpy()
        rows = [i for i, m in enumerate(masks or ()) if m is not None]
        if self.hue_attributes == "hsv" and rows and self._hue_cols:  # detections without a mask keep the model's
            from aom_torch.attributes.colour import hsv_colour_probabilities

            hsv = hsv_colour_probabilities(frame.rgb, [masks[i] for i in rows], [boxes[i] for i in rows])
            cols, src = zip(*self._hue_cols)
            out[np.ix_(rows, list(cols))] = hsv[:, list(src)]
        return out
