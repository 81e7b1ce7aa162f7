"""Pictures of segmentation masks over their image (for ``aom segment --overlay`` and docs)."""

from __future__ import annotations

from typing import Optional, Sequence

import cv2
import numpy as np

from aom_torch.core.errors import InputError

#: RGB colours cycled over the masks.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (0, 220, 0), (255, 60, 60), (60, 140, 255), (255, 200, 0), (220, 0, 220), (0, 220, 220))


def draw_overlay(rgb: np.ndarray, masks: Sequence[np.ndarray], boxes: Optional[Sequence[Sequence[int]]] = None,
                 labels: Optional[Sequence[str]] = None, alpha: float = 0.45, dim: float = 0.6) -> np.ndarray:
    """The image, dimmed outside the masks, each mask tinted and outlined, with its box and label.

    Args:
        rgb: ``(H, W, 3)`` uint8.
        masks: ``(H, W)`` bool each.
        boxes: ``[x0, y0, x1, y1]`` per mask (drawn as rectangles), or None.
        labels: text per mask, drawn at the box's top-left corner.
        alpha: tint strength inside a mask; dim: brightness kept outside all masks.
    Returns:
        ``(H, W, 3)`` uint8 RGB.

    >>> img = draw_overlay(np.zeros((8, 8, 3), np.uint8), [np.eye(8, dtype=bool)], [(0, 0, 8, 8)], ["x"])
    >>> img.shape, img.dtype.name
    ((8, 8, 3), 'uint8')
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise InputError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    out = rgb.astype(np.float32)
    any_mask = np.zeros(rgb.shape[:2], dtype=bool)
    for m in masks:
        if m.shape != rgb.shape[:2]:
            raise InputError(f"mask is {m.shape[1]}x{m.shape[0]} but the image is {rgb.shape[1]}x{rgb.shape[0]}")
        any_mask |= m
    out[~any_mask] *= dim
    for i, m in enumerate(masks):
        colour = np.array(PALETTE[i % len(PALETTE)], dtype=np.float32)
        out[m] = (1 - alpha) * out[m] + alpha * colour
    img = np.clip(out, 0, 255).astype(np.uint8)
    for i, m in enumerate(masks):
        colour = PALETTE[i % len(PALETTE)]
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img, contours, -1, colour, 1)
        if boxes is not None:
            x0, y0, x1, y1 = (int(v) for v in boxes[i])
            cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), colour, 1)
            if labels is not None:
                cv2.putText(img, str(labels[i]), (x0 + 2, max(10, y0 + 11)), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                            colour, 1, cv2.LINE_AA)
    return img
