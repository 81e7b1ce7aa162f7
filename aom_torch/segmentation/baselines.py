"""Baseline segmenters that share the interface of the chapter-2 MRF.

A segmenter maps a frame and its detections to one boolean ``(H, W)`` mask per detection.

- :class:`BoxSegmenter`: every pixel of the box with valid depth (the "DetOnly" baseline of
  Table 2.2: it keeps the background and occluders inside the box).
- :class:`LabelSegmenter`: the pixels of the instance the box was made for, read from a
  ground-truth label image (the simulator's masks); an upper bound for the real segmenter.
"""

from __future__ import annotations

from typing import Callable, Optional, Protocol, Sequence

import numpy as np

from aom_torch.core.types import Detection, Frame


class Segmenter(Protocol):
    def segment(self, frame: Frame, detections: Sequence[Detection]) -> list[np.ndarray]: ...


class BoxSegmenter:
    """Whole box, valid depth only."""

    def segment(self, frame: Frame, detections: Sequence[Detection]) -> list[np.ndarray]:
        out = []
        for d in detections:
            m = np.zeros(frame.depth.shape, dtype=bool)
            x0, y0, x1, y1 = d.box
            m[y0:y1, x0:x1] = frame.depth[y0:y1, x0:x1] > 0
            out.append(m)
        return out


class LabelSegmenter:
    """Ground-truth instance masks: the most frequent label inside each box.

    Args:
        labels_for: callable giving the ``(H, W)`` integer label image of a frame (0 = none).
    """

    def __init__(self, labels_for: Callable[[Frame], Optional[np.ndarray]]):
        self.labels_for = labels_for

    def segment(self, frame: Frame, detections: Sequence[Detection]) -> list[np.ndarray]:
        labels = self.labels_for(frame)
        out = []
        for d in detections:
            m = np.zeros(frame.depth.shape, dtype=bool)
            if labels is not None:
                x0, y0, x1, y1 = d.box
                crop = labels[y0:y1, x0:x1]
                ids, counts = np.unique(crop[crop > 0], return_counts=True)
                if len(ids):
                    lab = ids[np.argmax(counts)]
                    m[y0:y1, x0:x1] = (crop == lab) & (frame.depth[y0:y1, x0:x1] > 0)
            out.append(m)
        return out
