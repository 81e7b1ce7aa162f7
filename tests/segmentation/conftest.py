"""Hand-made RGB-D scenes with a known object mask, and a tiny OSH trained on them."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pytest

from aom_torch.core.types import CameraIntrinsics, Frame
from aom_torch.segmentation.osh import OSHAccumulator, ObjectScaleHistograms


class Scene(NamedTuple):
    frame: Frame
    object_mask: np.ndarray  # (H, W) bool
    box: tuple[int, int, int, int]


def make_scene(rng: np.random.Generator, width: int = 160, height: int = 120, occluder: bool = False) -> Scene:
    """A wall at ~3 m, an elliptic object at ~1.5 m (its own colour), optionally a bar in front.

    The box is the object's tight box grown by 3 px; the occluder (at 0.8 m) crosses the box and
    is not part of the object mask.
    """
    k = CameraIntrinsics.kinect_default(width, height)
    depth = (3.0 + rng.normal(0, 0.003, (height, width))).astype(np.float32)
    rgb = np.empty((height, width, 3), np.uint8)
    rgb[:] = rng.integers(20, 235, 3)
    yy, xx = np.mgrid[:height, :width]
    cx, cy = rng.integers(width // 3, 2 * width // 3), rng.integers(height // 3, 2 * height // 3)
    r = int(rng.integers(height // 8, height // 5))
    obj = ((xx - cx) / r) ** 2 + ((yy - cy) / (1.3 * r)) ** 2 < 1
    depth[obj] = (1.5 + 0.05 * ((xx - cx) / r) ** 2)[obj]
    col = rng.integers(20, 235, 3)
    while np.abs(col - rgb[0, 0]).max() < 60:
        col = rng.integers(20, 235, 3)
    rgb[obj] = col
    ys, xs = np.nonzero(obj)
    box = (max(0, xs.min() - 3), max(0, ys.min() - 3), min(width, xs.max() + 4), min(height, ys.max() + 4))
    if occluder:
        bar = (np.abs(xx - cx) < max(2, r // 4)) & (yy > cy)
        depth[bar] = 0.8
        rgb[bar] = (255 - col) // 2
        obj = obj & ~bar
    frame = Frame(rgb, depth, k, np.eye(4), 0.0)
    return Scene(frame, obj, box)


@pytest.fixture(scope="session")
def scene_maker():
    return make_scene


@pytest.fixture(scope="session")
def tiny_osh() -> ObjectScaleHistograms:
    """Chair histograms (20 bins) from 30 scenes without occluders."""
    rng = np.random.default_rng(1)
    acc = OSHAccumulator(bins=20, scale_max=3.0, classes=["chair"])
    for _ in range(30):
        s = make_scene(rng)
        acc.add("chair", s.frame.depth, s.object_mask, s.box, (s.frame.width, s.frame.height))
    return acc.result({"source": "tests"})
