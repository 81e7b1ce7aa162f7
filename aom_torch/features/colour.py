"""CIE LAB colour features (Alg. 4.1, line 2), through :mod:`kornia.color`.

Every pixel's raw ``(L, a, b)`` is a point in R^3 that the colour codebook quantises. LAB uses
the D65 white point and the 2 degree observer, as ``skimage.color.rgb2lab`` (L in [0, 100]).
"""

from __future__ import annotations

import torch
from kornia.color import rgb_to_lab
from torch import nn

from aom_torch.features._checks import check_shape, float_dtype


def lab_pixels(rgb: torch.Tensor) -> torch.Tensor:
    """LAB of RGB pixels given as rows.

    Args:
        rgb: ``(N, 3)`` sRGB in [0, 1].
    Returns:
        ``(N, 3)`` ``(L, a, b)``, L in [0, 100].

    >>> lab_pixels(torch.tensor([[1.0, 1.0, 1.0]])).round().tolist()
    [[100.0, -0.0, 0.0]]
    """
    check_shape(rgb, "N,3", "rgb")
    x = rgb.to(float_dtype(rgb.dtype))
    return rgb_to_lab(x.t().reshape(3, -1, 1)).reshape(3, -1).t()


def lab_image(rgb: torch.Tensor) -> torch.Tensor:
    """LAB of an image batch: ``(B, 3, H, W)`` sRGB in [0, 1] -> ``(B, 3, H, W)`` LAB."""
    check_shape(rgb, "B,3,H,W", "rgb")
    return rgb_to_lab(rgb.to(float_dtype(rgb.dtype)))


class LabPixels(nn.Module):
    """Module form of :func:`lab_pixels`: ``(N, 3)`` RGB rows -> ``(N, 3)`` LAB rows."""

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        return lab_pixels(rgb)
