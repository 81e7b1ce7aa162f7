"""The compiled backprojection of masked pixels (``core/geometry.py``, numba) against the numpy
code it replaces: the same points and pixel indices, bit for bit."""

import numpy as np
import pytest

from aom_torch.core import geometry
from aom_torch.core.geometry import backproject

pytestmark = pytest.mark.skipif(not geometry.AVAILABLE, reason="numba not installed (pip install aom-torch[fast])")

K = np.array([[525.0, 0, 319.5], [0, 523.0, 239.5], [0, 0, 1]])


def _same(monkeypatch, depth, k, mask):
    fast = backproject(depth, k, mask)
    monkeypatch.setattr(geometry, "AVAILABLE", False)
    slow = backproject(depth, k, mask)
    monkeypatch.setattr(geometry, "AVAILABLE", True)
    for f, s in zip(fast, slow):
        assert f.dtype == s.dtype and f.shape == s.shape
        np.testing.assert_array_equal(f, s)
    return fast


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.uint16])
@pytest.mark.parametrize("shape", [(48, 64), (37, 51), (1, 1), (480, 640)])
def test_masked_pixels_equal_the_numpy_points(monkeypatch, dtype, shape):
    rng = np.random.default_rng(shape[1])
    depth = rng.uniform(0.3, 6.0, shape)
    if dtype == np.uint16:
        depth *= 1000
    depth[rng.random(shape) < 0.1] = 0
    if dtype != np.uint16:
        depth[rng.random(shape) < 0.02] = np.nan
        depth[rng.random(shape) < 0.02] = -1
    depth = depth.astype(dtype)
    for fill in (0.0, 0.01, 0.5, 1.0):
        mask = rng.random(shape) < fill
        pts, idx = _same(monkeypatch, depth, K, mask)
        assert len(idx) == int((mask & (depth > 0)).sum())
    _same(monkeypatch, depth, K.astype(np.float32), mask)
    border = np.zeros(shape, bool)
    border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
    _same(monkeypatch, depth, K, border)


def test_views_and_masks_that_are_not_bool_take_numpys_path(monkeypatch):
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.5, 3, (60, 80)).astype(np.float32)
    mask = rng.random((120, 160)) < 0.5
    _same(monkeypatch, depth, K, mask[::2, ::2])
    _same(monkeypatch, depth[5:45, 3:70], K, mask[:40, :67])
    _same(monkeypatch, depth, K, None)
