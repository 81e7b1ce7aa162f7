"""Tiny attribute models and images for tests, examples and smoke runs (no training needed)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from aom_torch.attributes.model import AttributeModel
from aom_torch.features.extractor import AttributeFeatures, FeatureSettings


def random_model(sizes: tuple[int, int, int] = (8, 16, 32), names: Sequence[str] = ("metal", "wood", "red"),
                 settings: FeatureSettings = FeatureSettings(), seed: int = 0, density: float = 0.2) -> AttributeModel:
    """An :class:`AttributeModel` with random codebooks of ``sizes`` and sparse random weights.

    >>> random_model().features.feature_size
    392
    """
    g = torch.Generator().manual_seed(seed)
    kc, kt, kh = sizes
    colour = torch.rand(kc, 3, generator=g) * torch.tensor([100.0, 160.0, 160.0]) - torch.tensor([0.0, 80.0, 80.0])
    texton = torch.randn(kt, settings.texton_dim, generator=g) * 0.05
    hog = torch.rand(kh, settings.hog_dim, generator=g) * 0.3
    feats = AttributeFeatures(colour, texton, hog, settings)
    f = feats.feature_size
    w = torch.randn(len(names), f, generator=g) * 5 * (torch.rand(len(names), f, generator=g) < density)
    b = torch.randn(len(names), generator=g)
    return AttributeModel(feats, w, b, names)


def random_image(height: int = 120, width: int = 160, seed: int = 0) -> np.ndarray:
    """A ``(H, W, 3)`` uint8 test image: smooth colour gradients, a few boxes and noise."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width]
    img = np.stack([xx / width, yy / height, 0.5 + 0.5 * np.sin(xx / 7.0) * np.cos(yy / 9.0)], -1)
    for _ in range(4):
        x0, y0 = rng.integers(0, width - 10), rng.integers(0, height - 10)
        img[y0:y0 + rng.integers(5, 40), x0:x0 + rng.integers(5, 40)] = rng.random(3)
    img = img + rng.normal(0, 0.03, img.shape)
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)
