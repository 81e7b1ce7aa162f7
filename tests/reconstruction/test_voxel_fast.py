"""The compiled voxel grid (``reconstruction/voxel.py``, numba) against the numpy code it replaces:
the same centroids, weights and voxel indices, bit for bit."""

import numpy as np
import pytest

from aom_torch.reconstruction import voxel
from aom_torch.reconstruction.voxel import voxel_downsample_weighted

pytestmark = pytest.mark.skipif(not voxel.AVAILABLE, reason="numba not installed (pip install aom-torch[fast])")


def _same(monkeypatch, *args, **kwargs):
    fast = voxel_downsample_weighted(*args, **kwargs)
    monkeypatch.setattr(voxel, "AVAILABLE", False)
    slow = voxel_downsample_weighted(*args, **kwargs)
    monkeypatch.setattr(voxel, "AVAILABLE", True)
    for f, s in zip(fast, slow):
        assert f.dtype == s.dtype and f.shape == s.shape
        np.testing.assert_array_equal(f, s)
    return fast


@pytest.mark.parametrize("n", [1, 2, 17, 1000, 30000])
@pytest.mark.parametrize("origin", [None, np.zeros(3), np.array([-0.31, 0.2, 5.0])])
def test_random_clouds_equal_the_numpy_grid(monkeypatch, n, origin):
    rng = np.random.default_rng(n)
    pts = rng.normal(0, 0.5, (n, 3)) + [1.0, -2.0, 0.5]
    w = rng.integers(0, 4, n).astype(float) * rng.uniform(0.5, 2.0, n)     # some weights 0
    for v in (0.005, 0.04, 0.5, 10.0):
        _same(monkeypatch, pts, v, w, origin)
        _same(monkeypatch, pts, v, None, origin)


def test_structured_clouds_and_edge_cases(monkeypatch):
    g = np.stack(np.meshgrid(*[np.arange(20) * 0.01] * 3, indexing="ij"), -1).reshape(-1, 3)
    _same(monkeypatch, g, 0.02, origin=np.zeros(3))                 # points on the cell borders
    _same(monkeypatch, g[::-1], 0.02, origin=np.zeros(3))
    _same(monkeypatch, np.repeat(g[:5], 7, axis=0), 0.001)           # duplicates
    _same(monkeypatch, np.zeros((50, 3)), 0.1, np.zeros(50))         # one voxel of weight 0
    _same(monkeypatch, g, 0.05, np.zeros(len(g)))                    # every voxel of weight 0
    cen, w, inv = _same(monkeypatch, np.array([[0.01, 0, 0], [0.03, 0, 0], [0.5, 0, 0]]), 0.1,
                        [1, 3, 2], np.zeros(3))
    assert len(cen) == 2 and inv.tolist() == [0, 0, 1]
    _same(monkeypatch, np.zeros((0, 3)), 0.1)
    _same(monkeypatch, g.astype(np.float32), 0.03)


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")
def test_wide_grids_and_points_that_are_not_finite(monkeypatch):
    rng = np.random.default_rng(7)
    pts = rng.uniform(-1, 1, (3000, 3))
    pts[:3] = [[-500, 0, 0], [500, 0, 0], [0, 2000, 0]]                 # key and index do not fit one int64
    lo, span = voxel._grid(pts.min(0), pts.max(0), pts.min(0), 0.001)
    assert 2 ** 51 < np.prod(span.astype(float)) < 2 ** 62              # the stable argsort's path
    _same(monkeypatch, pts, 0.001)
    _same(monkeypatch, pts, 0.001, rng.uniform(0, 2, 3000))
    pts[:3] = [[-1e9, 0, 0], [0, 1e9, 0], [0, 0, 1e9]]                  # 2^62 cells or more: numpy's rows
    _same(monkeypatch, pts, 0.001)
    bad = rng.uniform(-1, 1, (100, 3))
    bad[5, 1] = np.nan
    bad[9, 2] = np.inf
    fast = voxel_downsample_weighted(bad, 0.1)                          # the numpy code decides
    monkeypatch.setattr(voxel, "AVAILABLE", False)
    slow = voxel_downsample_weighted(bad, 0.1)
    for f, s in zip(fast, slow):
        np.testing.assert_array_equal(f, s)


def test_bounds_are_numpys_min_and_max():
    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 1000):
        pts = rng.normal(0, 1, (n, 3))
        lo, hi = voxel.bounds(pts)
        np.testing.assert_array_equal(lo, pts.min(0))
        np.testing.assert_array_equal(hi, pts.max(0))
    pts[7, 2] = np.nan
    assert voxel.bounds(pts) is None
    pts[7, 2] = -np.inf
    assert voxel.bounds(pts) is None
    assert voxel.bounds(np.zeros((0, 3))) is None
