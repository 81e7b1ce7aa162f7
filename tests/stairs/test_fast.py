"""The compiled stair kernels (aom_torch/stairs/_fast.py) against the OpenCV / numpy / Open3D code."""

import dataclasses
import sys

import numpy as np
import pytest

from aom_torch.config import Config
from aom_torch.core.jit import both_paths
from aom_torch.core.types import CameraIntrinsics, Frame
from aom_torch.stairs import _fast, cloud, detector

pytestmark = pytest.mark.skipif(not _fast.AVAILABLE, reason="numba not installed or AOM_NUMBA=0")


def _equal(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert np.array_equal(x, y, equal_nan=True)


def _depth(h, w, seed, holes=0.05, nan=False):
    """Piecewise planar depth with steps, dropouts, near and far pixels and negatives (and NaN)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    d = (1.0 + 0.004 * yy + 0.002 * xx + 0.5 * ((xx // max(w // 5, 1)) % 2)).astype(np.float32)
    d += rng.normal(0, 0.003, d.shape).astype(np.float32)
    d[rng.random(d.shape) < holes] = 0
    blob = rng.integers(0, h), rng.integers(0, w)
    d[blob[0]:blob[0] + h // 6, blob[1]:blob[1] + w // 7] = 0   # a large hole
    d[rng.random(d.shape) < 0.01] = 0.1                          # below min_depth
    d[rng.random(d.shape) < 0.01] = 9.0                          # beyond max_depth
    d[rng.random(d.shape) < 0.002] = -1.0
    d[(rng.random(d.shape) < 0.002) & nan] = np.nan
    return d


@pytest.mark.parametrize("shape,seed", [((480, 640), 0), ((120, 160), 1), ((7, 9), 2), ((2, 3), 3), ((3, 50), 4)])
@pytest.mark.parametrize("change", [{}, {"fill_holes": 0}, {"boundary_margin": 0}, {"fill_holes": 1, "boundary_margin": 4},
                                    {"gradient_excess": 0.0}, {"gradient_excess": 1.3, "excess_window": 5}])
def test_depth_edges_equal_the_opencv_path(shape, seed, change):
    cfg = dataclasses.replace(Config().stairs, **change)
    d = _depth(*shape, seed)
    _equal(*both_paths(lambda: detector.depth_edges(d, cfg), _fast))


@pytest.mark.parametrize("fill", [0.0, 1.0])
def test_depth_edges_without_valid_or_without_invalid_depth(fill):
    d = np.full((60, 80), fill, np.float32)
    fast, slow = both_paths(lambda: detector.depth_edges(d, Config().stairs), _fast)
    _equal(fast, slow)
    assert fast[1].all() == (fill > 0)


def test_depth_edges_take_nan_for_invalid_depth():
    # detect_stair_edges replaces NaN by 0 first; OpenCV's threshold keeps NaN and its dilation
    # spreads it unpredictably, so only the compiled path is compared, with NaN as 0
    d = _depth(120, 160, 7, nan=True)
    _equal(detector.depth_edges(d, Config().stairs), detector.depth_edges(np.nan_to_num(d, nan=0.0), Config().stairs))


def test_depth_edges_of_a_stair_frame(cfg, front_view):
    for depth in front_view[1:]:
        _equal(*both_paths(lambda: detector.depth_edges(depth, cfg.stairs), _fast))


def _lines(rng, n, w, h):
    a = rng.uniform(-5, [w + 5, h + 5], (n, 2))
    b = a + rng.normal(0, 40, (n, 2))
    seg = np.concatenate([a, b], 1)
    seg[0] = [10, 10, 10, 10]                 # a point
    seg[1] = [0, 0, w - 1, 0]                 # along the border
    return seg


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_line_jumps_equal_the_numpy_path(seed):
    rng = np.random.default_rng(seed)
    d = _depth(120, 160, seed, holes=0.02)
    _, _, inv = detector.depth_edges(d, Config().stairs)
    seg = _lines(rng, 60, 160, 120)
    fast, slow = both_paths(lambda: detector.line_jumps(inv, seg), _fast)
    assert fast.dtype == slow.dtype and np.array_equal(fast, slow)
    assert (fast > 0).any()
    for near, samples in ((1, 5), (3, 1)):
        f, s = both_paths(lambda: detector.line_jumps(inv, seg, samples, near), _fast)
        assert np.array_equal(f, s)
    assert both_paths(lambda: detector.line_jumps(inv, np.zeros((0, 4))), _fast)[0].shape == (0,)
    assert np.array_equal(*both_paths(lambda: detector.line_jumps(np.zeros_like(inv), seg), _fast))


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("radius,tol", [(3, 0.02), (1, 0.0), (0, 0.02), (6, 0.5)])
def test_line_edge_points_equal_the_numpy_path(seed, radius, tol):
    rng = np.random.default_rng(seed)
    d = _depth(120, 160, seed, holes=0.1)
    edges, valid, _ = detector.depth_edges(d, Config().stairs)
    edges[rng.random(edges.shape) < 0.05] = 255
    seg = _lines(rng, 12, 160, 120)
    for window in (None, (20.0, 90.0)):
        fast, slow = both_paths(lambda: detector.line_edge_points(edges, d, valid, seg, 1, radius, window, tol, 4.0), _fast)
        _equal(fast, slow)
        assert len(fast[0]) > 0


def test_detections_equal_the_numpy_path(monkeypatch, cfg, front_view):
    T, _, noisy = front_view
    frame = Frame(np.zeros(noisy.shape + (3,), np.uint8), noisy, CameraIntrinsics.kinect_default(), T, 0.0, 0)
    fast, slow = both_paths(lambda: detector.StairDetector(cfg)(frame), _fast)
    assert fast.accepted and slow.accepted
    for k in ("points", "pixels", "line_index", "lines", "selected", "normal"):
        assert np.array_equal(getattr(fast, k), getattr(slow, k)), k
    assert fast.box2d == slow.box2d and fast.pitch_deg == slow.pitch_deg


def _clouds():
    rng = np.random.default_rng(5)
    yield np.concatenate([rng.normal(size=(1500, 3)) * [1, 1, 0.01], rng.uniform(-3, 3, (150, 3))]), 30, 1.0
    x = np.arange(0, 1.2, 0.01)                              # voxel-grid edge lines, as the modeller's
    lines = [np.stack([x, np.full_like(x, 0.25 * i), np.full_like(x, 0.18 * i)], 1) for i in range(5)]
    yield np.concatenate(lines + [rng.uniform(0, 1.2, (40, 3))]), 30, 1.0
    yield np.round(rng.normal(size=(400, 3)), 1), 10, 2.0   # duplicates (scores of 0)
    yield rng.random((40, 3)), 5, 0.5
    yield np.zeros((40, 3)), 5, 1.0                          # every score 0: nothing kept
    yield rng.random((31, 3)), 30, 1.0                       # just above k


def test_statistical_outliers_keep_what_open3d_keeps(monkeypatch):
    o3d = pytest.importorskip("open3d")
    for p, k, std in _clouds():
        _, ref = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)).remove_statistical_outlier(k, std)
        ref = np.sort(np.asarray(ref, dtype=np.int64))
        with monkeypatch.context() as m:        # Open3D not imported: the grid k-NN
            m.delitem(sys.modules, "open3d")
            fast = cloud.statistical_outliers(p, k, std)
        assert fast.dtype == ref.dtype and np.array_equal(fast, ref)
        assert np.array_equal(cloud.statistical_outliers(p, k, std), ref)   # Open3D imported: Open3D
    p = np.random.default_rng(0).random((10, 3))
    assert np.array_equal(cloud.statistical_outliers(p, 30, 1.0), np.arange(10))


def test_statistical_outliers_with_non_finite_points_take_open3d(monkeypatch):
    pytest.importorskip("open3d")
    p = np.random.default_rng(1).random((60, 3))
    p[3] = np.nan
    fast, slow = both_paths(lambda: cloud.statistical_outliers(p, 5, 1.0), _fast)
    assert np.array_equal(fast, slow)
