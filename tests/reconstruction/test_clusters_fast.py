"""The compiled kernels of the view cleaning (``reconstruction/clusters.py``, numba) against the
SciPy / numpy code they replace: the same depth-segment labels, numbered in the same order, the
same pixels per segment, and the same kept pixels and points."""

import numpy as np
import pytest

from aom_torch.core.jit import both_paths
from aom_torch.reconstruction import clusters, voxel

pytestmark = pytest.mark.skipif(not clusters.AVAILABLE, reason="numba not installed (pip install aom-torch[fast])")


def _scene(h, w, seed, dtype=np.float32):
    """A depth image of a few planes with steps, noise, holes, NaN and far pixels."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    z = 1.0 + 0.01 * xx + 0.005 * yy
    for _ in range(4):                              # boxes in front and behind
        y0, x0 = rng.integers(0, h), rng.integers(0, w)
        z[y0:y0 + rng.integers(1, h + 1), x0:x0 + rng.integers(1, w + 1)] += rng.uniform(-0.6, 0.8)
    z += rng.normal(0, 0.004, (h, w))              # noise near the step threshold
    z[rng.random((h, w)) < 0.05] = 0.0              # holes
    z[rng.random((h, w)) < 0.01] = np.nan
    z[rng.random((h, w)) < 0.01] = -1.0
    return z.astype(dtype)


def _mask(h, w, seed, fill=0.6):
    rng = np.random.default_rng(seed + 100)
    m = np.zeros((h, w), bool)
    y0, x0 = rng.integers(0, max(1, h // 2)), rng.integers(0, max(1, w // 2))
    m[y0:y0 + rng.integers(1, h + 1), x0:x0 + rng.integers(1, w + 1)] = True
    return m & (rng.random((h, w)) < fill) | (rng.random((h, w)) < 0.02)


def _same_segments(monkeypatch, depth, mask, jump=0.01, jump_z2=0.01, slope=False):
    (fl, fn, fs), (sl, sn, ss) = both_paths(lambda: clusters._segments(depth, mask, jump, jump_z2, slope), clusters, voxel)
    assert fn == sn and fl.dtype == sl.dtype == np.int32 and np.array_equal(fl, sl)
    assert ss is None and np.array_equal(fs, np.bincount(sl[sl >= 0], minlength=sn))
    return fn


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("shape", [(48, 64), (37, 51), (1, 9), (9, 1), (120, 160)])
def test_depth_segments_equal_scipys_labels(monkeypatch, dtype, shape):
    h, w = shape
    nums = [_same_segments(monkeypatch, _scene(h, w, seed, dtype), _mask(h, w, seed, fill))
            for seed in range(6) for fill in (0.5, 0.95, 1.0)]
    assert max(nums) > 2 or h * w < 20


@pytest.mark.parametrize("shape", [(48, 64), (37, 51), (1, 9), (9, 1), (120, 160)])
def test_depth_segments_with_the_slope_rule_equal_the_numpy_code(monkeypatch, shape):
    h, w = shape
    fewer = 0
    for seed in range(6):
        for fill in (0.5, 0.95, 1.0):
            depth, mask = _scene(h, w, seed, np.float32), _mask(h, w, seed, fill)
            n = _same_segments(monkeypatch, depth, mask, slope=True)
            plain = clusters._segments(depth, mask, 0.01, 0.01)[1]
            assert n <= plain                      # the rule only joins
            fewer += n < plain
    assert fewer > 0 or h * w < 100


def test_depth_segments_edge_cases(monkeypatch):
    h, w = 24, 32
    depth = _scene(h, w, 1)
    assert _same_segments(monkeypatch, depth, np.zeros((h, w), bool)) == 0
    assert _same_segments(monkeypatch, np.zeros((h, w)), np.ones((h, w), bool)) == 0
    for y, x in ((0, 0), (h - 1, w - 1), (0, w - 1), (h - 1, 0), (7, 13)):
        one = np.zeros((h, w), bool)
        one[y, x] = True
        assert _same_segments(monkeypatch, np.ones((h, w)), one) == 1
    full = np.ones((h, w), bool)
    assert _same_segments(monkeypatch, np.ones((h, w), np.float32), full) == 1
    _same_segments(monkeypatch, depth, full)
    # a checkerboard: only diagonal neighbours; an inf pixel joins nothing
    check = (np.add.outer(np.arange(h), np.arange(w)) % 2 == 0)
    inf = np.ones((h, w))
    inf[5, 7] = np.inf
    assert _same_segments(monkeypatch, inf, check) == 2
    # views and non-bool masks (the kernel gets a contiguous copy)
    big_d, big_m = _scene(2 * h, 2 * w, 2), _mask(2 * h, 2 * w, 2)
    _same_segments(monkeypatch, big_d[::2, ::2], big_m[::2, ::2])
    _same_segments(monkeypatch, big_d[3:3 + h, 5:5 + w], big_m[3:3 + h, 5:5 + w].astype(np.uint8))
    # other thresholds
    _same_segments(monkeypatch, depth, full, 0.0, 0.05)
    _same_segments(monkeypatch, depth, full, 0.05, 0.0)


def test_segment_cache_sizes_match_the_labels():
    depth, mask = _scene(60, 80, 4), _mask(60, 80, 4)
    exclude = np.zeros((60, 80), bool)
    exclude[40:] = True

    def run():
        cache = clusters.SegmentCache(depth, 0.01, 0.01, exclude)
        labels, num = cache.get(mask)
        return labels, num, cache.sizes(mask)

    (fl, fn, fs), (sl, sn, ss) = both_paths(run, clusters, voxel)
    assert fn == sn and np.array_equal(fl, sl) and np.array_equal(fs, ss) and fs.dtype == ss.dtype


def _same_component(monkeypatch, pts, *args):
    fast, slow = both_paths(lambda: clusters.main_component(pts, *args), clusters, voxel)
    assert fast.dtype == slow.dtype == bool and np.array_equal(fast, slow)
    return fast


@pytest.mark.parametrize("seed", range(6))
def test_main_component_equals_scipys_labels(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    parts = [rng.uniform(0, rng.uniform(0.05, 0.5), (rng.integers(1, 3000), 3)) + rng.uniform(-1, 1, 3)
             for _ in range(rng.integers(1, 6))]
    stray = rng.uniform(-2, 2, (rng.integers(0, 40), 3))                    # sparse voxels
    pts = np.concatenate(parts + [stray])
    for voxel_edge, min_points, keep in ((0.04, 2, 0.25), (0.02, 3, 0.1), (0.1, 1, 0.5), (0.04, 2, 1.0)):
        _same_component(monkeypatch, pts, voxel_edge, min_points, keep)


def test_main_component_edge_cases(monkeypatch):
    g = np.stack(np.meshgrid(*[np.arange(10) * 0.01] * 3, indexing="ij"), -1).reshape(-1, 3)
    keep = _same_component(monkeypatch, np.concatenate([g, g + 0.1, g[:100] + [2.0, 0, 0]]), 0.04, 2)
    assert keep[:2000].all() and not keep[2000:].any()
    assert _same_component(monkeypatch, np.zeros((0, 3))).shape == (0,)
    assert _same_component(monkeypatch, np.array([[0.0, 0, 0]]), 0.04, 2).all()   # no component
    _same_component(monkeypatch, np.zeros((20, 3)), 0.04, 2)                       # one voxel
    _same_component(monkeypatch, np.array([[0.0, 0, 0], [0.05, 0, 0], [0.05, 0.0, 0.0]]), 0.04, 2)
    line = np.zeros((400, 3))
    line[:, 0] = np.repeat(np.arange(200) * 0.04, 2)                               # one long row of cells
    _same_component(monkeypatch, line, 0.04, 2)
    _same_component(monkeypatch, line[:, [1, 2, 0]], 0.04, 2)
    big = np.concatenate([g, [[300.0, 300.0, 300.0], [300.0, 300.0, 300.01]]])  # the edge grows
    _same_component(monkeypatch, big, 0.04, 2)
    bad = g.copy()
    bad[3, 1] = np.nan                                                               # SciPy's code decides
    with np.errstate(invalid="ignore"):
        fast, slow = both_paths(lambda: _try(clusters.main_component, bad), clusters, voxel)
    assert type(fast) is type(slow)


def _try(fn, *args):
    try:
        return fn(*args)
    except Exception as e:                  # noqa: BLE001 - the same outcome either way
        return e


@pytest.mark.parametrize("seed", range(8))
def test_view_pixels_keep_the_same_pixels(seed):
    h, w = 96, 128
    rng = np.random.default_rng(seed)
    depth = _scene(h, w, seed)
    masks = [_mask(h, w, seed + 10 * k, 0.9) for k in range(3)]
    exclude = np.zeros((h, w), bool)
    exclude[rng.integers(h // 2, h):] = True
    boxes = []
    for m in masks:
        ys, xs = np.nonzero(m)
        boxes.append((int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1) if len(ys) else (0, 0, 1, 1))

    def run():
        cache = clusters.SegmentCache(depth, 0.01, 0.01, exclude)
        out = []
        for i, m in enumerate(masks):
            others = [o for k, o in enumerate(masks) if k != i]
            out.append(clusters.view_pixels(depth, m, others, exclude=exclude, box=boxes[i], focal=100.0,
                                            cache=cache))
            out.append(clusters.view_pixels(depth, m, others, box=boxes[i], focal=100.0, through=0.0))
            out.append(clusters.view_pixels(depth, m))
        return out

    fast, slow = both_paths(run, clusters, voxel)
    assert all(f.dtype == s.dtype and np.array_equal(f, s) for f, s in zip(fast, slow))
    assert any(f.any() for f in fast)


def test_window_of_a_mask(monkeypatch):
    for shape in ((40, 64), (33, 47)):
        m = np.zeros(shape, bool)
        fast, slow = both_paths(lambda: clusters._window(m, None, 0.1), clusters, voxel)
        assert fast is None and slow is None
        for y0, y1, x0, x1 in ((0, 1, 0, 1), (3, 9, 7, 30), (shape[0] - 1, shape[0], shape[1] - 1, shape[1]), (0, shape[0], 0, shape[1])):
            m = np.zeros(shape, bool)
            m[y0:y1, x0:x1] = True
            m[y0, x1 - 1] = m[y1 - 1, x0] = True
            fast, slow = both_paths(lambda: clusters._window(m, (5, 5, 20, 20), 0.1), clusters, voxel)
            assert fast == slow
            fast, slow = both_paths(lambda: clusters._window(m, None, 0.1), clusters, voxel)
            assert fast == slow == (slice(y0, y1), slice(x0, x1))
