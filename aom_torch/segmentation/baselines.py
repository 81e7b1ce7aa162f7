"""Baseline segmenters that share the interface of the chapter-2 MRF.

A segmenter maps a frame and its detections to one boolean ``(H, W)`` mask per detection.

- :class:`BoxSegmenter`: every pixel of the box with valid depth (the "DetOnly" baseline of
  Table 2.2: it keeps the background and occluders inside the box).
- :class:`LabelSegmenter`: the pixels of the instance the box was made for, read from a
  ground-truth label image (the simulator's masks); an upper bound for the real segmenter.
- :class:`WholeBoxSegmenter`: every pixel of the box, depth or not (the "whole box" baseline
  of the segmentation benchmark, scored on image masks).
- :class:`GrabCutSegmenter`: OpenCV's GrabCut initialised with the box (Rother et al. 2004).
"""

from __future__ import annotations

from typing import Callable, Optional, Protocol, Sequence

import cv2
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


class WholeBoxSegmenter:
    """Every pixel of the (clamped) box."""

    def segment(self, frame: Frame, detections: Sequence[Detection]) -> list[np.ndarray]:
        out = []
        for d in detections:
            m = np.zeros(frame.depth.shape, dtype=bool)
            x0, y0, x1, y1 = _clamped(d.box, frame.width, frame.height)
            m[y0:y1, x0:x1] = True
            out.append(m)
        return out


class GrabCutSegmenter:
    """OpenCV's GrabCut initialised with the box, on a crop around it.

    The crop is the box grown by ``margin`` (a fraction of its larger side, at least
    ``min_margin`` px) and clamped to the image, so GrabCut has background outside the rectangle
    to learn from. A box that fills the image side to side keeps a 1-px band of "background".
    Boxes under 3x3 px (GrabCut's lower limit) and GrabCut failures give the whole box.

    Args:
        iterations: GrabCut iterations (5, as the benchmark of the issue).
    """

    def __init__(self, iterations: int = 5, margin: float = 0.1, min_margin: int = 8):
        self.iterations, self.margin, self.min_margin = int(iterations), float(margin), int(min_margin)

    def segment_box(self, rgb: np.ndarray, box: Sequence[int]) -> np.ndarray:
        """``(h, w)`` bool mask of one clamped box of an ``(H, W, 3)`` uint8 RGB image."""
        img_h, img_w = rgb.shape[:2]
        x0, y0, x1, y1 = (int(v) for v in box)
        w, h = x1 - x0, y1 - y0
        if w < 3 or h < 3:
            return np.ones((h, w), dtype=bool)
        m = max(self.min_margin, int(round(self.margin * max(w, h))))
        cx0, cy0 = max(0, x0 - m), max(0, y0 - m)
        cx1, cy1 = min(img_w, x1 + m), min(img_h, y1 + m)
        crop = np.ascontiguousarray(rgb[cy0:cy1, cx0:cx1, ::-1])  # BGR, as OpenCV expects
        rx0, ry0, rx1, ry1 = x0 - cx0, y0 - cy0, x1 - cx0, y1 - cy0
        ch, cw = crop.shape[:2]
        if rx0 == 0 and rx1 == cw:
            rx0, rx1 = 1, cw - 1
        if ry0 == 0 and ry1 == ch:
            ry0, ry1 = 1, ch - 1
        mask = np.zeros((ch, cw), dtype=np.uint8)
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        try:
            cv2.grabCut(crop, mask, (rx0, ry0, rx1 - rx0, ry1 - ry0), bgd, fgd, self.iterations,
                        cv2.GC_INIT_WITH_RECT)
        except cv2.error:
            return np.ones((h, w), dtype=bool)
        fg = (mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)
        return fg[y0 - cy0: y1 - cy0, x0 - cx0: x1 - cx0]

    def segment(self, frame: Frame, detections: Sequence[Detection]) -> list[np.ndarray]:
        out = []
        for d in detections:
            m = np.zeros(frame.depth.shape, dtype=bool)
            x0, y0, x1, y1 = _clamped(d.box, frame.width, frame.height)
            if x1 > x0 and y1 > y0:
                m[y0:y1, x0:x1] = self.segment_box(frame.rgb, (x0, y0, x1, y1))
            out.append(m)
        return out


def _clamped(box: Sequence[float], width: int, height: int) -> tuple[int, int, int, int]:
    """The box clamped to the image; an empty box gives an empty (zero-size) box, not an error."""
    from aom_torch.core.errors import InputError
    from aom_torch.core.types import clamp_box

    try:
        return clamp_box(box, width, height)
    except InputError:
        return (0, 0, 0, 0)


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
