"""The compiled CPU kernels (``features/_fast.py``, numba) against the torch code they replace:
the same HOG blocks, resampled windows, MR8 responses and nearest-centre codes; the torch
path still runs where numba is off. The frozen-reference test (test_reference.py) checks the
whole feature vector of real frames on top of this."""

import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from aom_torch.attributes.testing import random_image
from aom_torch.core.jit import both_paths
from aom_torch.features import _fast
from aom_torch.features._checks import as_boxes, as_image

pytestmark = pytest.mark.skipif(not _fast.AVAILABLE, reason="numba not installed (pip install aom-torch[fast])")

BOXES = [[40, 180, 190, 410], [300, 250, 630, 420], [200, 300, 420, 440], [380, 60, 540, 160], [250, 120, 275, 190]]


def _frame(h=480, w=640, seed=3):
    return as_image(random_image(h, w, seed))


@pytest.mark.parametrize("gray", [False, True])
def test_hog_pyramid_in_boxes_equals_the_torch_path(gray):
    from aom_torch.features.hog import hog_pyramid

    rgb = _frame()
    img = rgb[:, :1].contiguous() if gray else rgb
    b = as_boxes(BOXES, 640, 480)
    fast, slow = both_paths(lambda: hog_pyramid(img, 8, 4, [1.0, 2 ** -0.5], 9, b), _fast)
    assert len(fast) == len(slow) == 2
    for f, s in zip(fast, slow):
        assert f.descriptors.shape == s.descriptors.shape and f.descriptors.shape[0] > 1000
        assert torch.equal(f.centres, s.centres) and torch.equal(f.index, s.index)
        # the block norms' float32 sums and square roots may round differently in the last bit
        assert (f.descriptors - s.descriptors).abs().max() < 1e-6


@pytest.mark.parametrize("orientations", [5, 7, 11])
def test_hog_pyramid_with_other_orientation_counts(orientations):
    from aom_torch.features.hog import hog_pyramid

    img = _frame(120, 160, 3)
    b = as_boxes([[5, 5, 100, 90], [60, 30, 159, 119]], 160, 120)
    fast, slow = both_paths(lambda: hog_pyramid(img, 8, 4, [1.0, 2 ** -0.5], orientations, b), _fast)
    for f, s in zip(fast, slow):
        assert f.descriptors.shape == s.descriptors.shape and f.descriptors.shape[1] == 4 * orientations
        assert (f.descriptors - s.descriptors).abs().max() < 1e-6


def test_hog_window_at_the_image_border_and_tiny_windows(monkeypatch):
    from aom_torch.features.hog import hog_pyramid

    img = _frame(61, 83, 5)
    for boxes in ([[0, 0, 83, 61]], [[0, 0, 9, 9]], [[70, 50, 83, 61]], [[0, 30, 83, 31]]):
        b = as_boxes(boxes, 83, 61)
        fast, slow = both_paths(lambda: hog_pyramid(img, 8, 4, [1.0, 2 ** -0.5], 9, b), _fast)
        assert [tuple(f.descriptors.shape) for f in fast] == [tuple(s.descriptors.shape) for s in slow]
        for f, s in zip(fast, slow):
            if f.descriptors.numel():
                assert (f.descriptors - s.descriptors).abs().max() < 1e-6


def test_resampled_window_is_bit_identical():
    from aom_torch.features.hog import _resize_window

    img = _frame(120, 160, 7)
    for bounds in ((0, 84, 0, 113), (10, 50, 30, 90), (70, 84, 100, 113)):
        fast, slow = both_paths(lambda: _resize_window(img, 2 ** -0.5, *bounds), _fast)
        assert fast.shape == slow.shape and torch.equal(fast, slow)


def test_mr8_at_pixels_equals_mr8_responses():
    from aom_torch.features.texton import mr8_responses

    gray = torch.rand(1, 1, 96, 130, generator=torch.Generator().manual_seed(0))
    rng = np.random.default_rng(1)
    rows = torch.from_numpy(rng.integers(0, 96, 3000))
    cols = torch.from_numpy(rng.integers(0, 130, 3000))
    sig, iso = (0.5, 1.0, 2.0), 5.0
    ref = mr8_responses(gray, sig, iso)[0][:, rows, cols].t()
    got = _fast.mr8_at(gray, rows, cols, sig, iso)
    assert got.shape == ref.shape == (3000, 8)
    # same convolutions (fused multiply-adds in tap order). On AVX-512 hosts torch's CPU conv2d
    # accumulates in tap order too and only the float32 sqrt differs by an ulp; on AVX2 hosts its
    # kernels sum in another order: a few ulp either way, never more.
    assert torch.allclose(got, ref, rtol=1e-6, atol=1e-7)
    assert (got - ref).abs().max() <= 8 * torch.finfo(torch.float32).eps * ref.abs().max()


def test_mr8_at_declines_images_smaller_than_the_filters():
    assert _fast.mr8_at(torch.rand(1, 1, 12, 40), torch.tensor([3]), torch.tensor([4]), (0.5, 1.0, 2.0), 5.0) is None


def test_texton_samples_equal_the_torch_path(monkeypatch):
    from aom_torch.features.extractor import FeatureSettings, frame_samples

    rgb = _frame()
    b = as_boxes(BOXES, 640, 480)
    fast, slow = both_paths(lambda: frame_samples(rgb, b, FeatureSettings()), _fast)
    assert torch.equal(fast.lab, slow.lab) and torch.equal(fast.pixel_xy, slow.pixel_xy)
    assert torch.allclose(fast.texton, slow.texton, rtol=1e-6, atol=1e-7)
    assert torch.equal(fast.hog_xy, slow.hog_xy)
    assert (fast.hog - slow.hog).abs().max() < 1e-6


@pytest.mark.parametrize("n,d,k", [(5000, 3, 128), (3000, 8, 256), (2500, 36, 1000), (7, 2, 2), (4097, 5, 3)])
def test_nearest_centre_codes_equal_float64_brute_force(n, d, k):
    from aom_torch.features.quantize import nearest_centre

    g = torch.Generator().manual_seed(n + d + k)
    c = torch.rand(k, d, generator=g)
    x = torch.cat([torch.rand(n - min(n, k), d, generator=g), c[:min(n, k)]])     # points on centres too
    fast, slow = both_paths(lambda: nearest_centre(x, c), _fast)
    brute = torch.cdist(x.double(), c.double()).argmin(1)
    assert torch.equal(fast, brute) and torch.equal(slow, brute)


def test_nearest_centre_exact_ties_go_to_the_lowest_index():
    from aom_torch.features.quantize import nearest_centre

    c = torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    x = torch.tensor([[0.5, 0.0], [0.9, 0.1], [0.1, 0.0], [2.0, 0.0]])
    assert nearest_centre(x, c).tolist() == [0, 1, 0, 1]


def test_top2_columns():
    # 9 rows: the four-rows-a-pass loop and the remainder rows
    s = torch.tensor([[1.0, 5.0, 2.0], [3.0, 5.0, -1.0], [2.0, 0.0, 2.0]] * 3)
    best, second, idx = np.empty(3, np.float32), np.empty(3, np.float32), np.empty(3, np.int32)
    _fast._compile()
    _fast._top2_columns(s.numpy(), best, second, idx)
    # the rows repeat, so every best has an equal runner-up (a tie: second == best, the first index)
    assert best.tolist() == [3.0, 5.0, 2.0] and idx.tolist() == [1, 0, 0] and second.tolist() == [3.0, 5.0, 2.0]
    s[4, 0], s[7, 0] = 2.5, 2.75                    # the other two 3.0 of column 0 lowered
    _fast._top2_columns(s.numpy(), best, second, idx)
    assert best[0] == 3.0 and idx[0] == 1 and second[0] == 2.75


def test_aom_numba_0_switches_the_kernels_off():
    env = dict(os.environ, AOM_NUMBA="0")
    out = subprocess.run([sys.executable, "-c", "from aom_torch.features import _fast; print(_fast.AVAILABLE)"],
                         env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_not_used_for_float64_or_autograd():
    assert _fast.usable(torch.zeros(2, dtype=torch.float32))
    assert not _fast.usable(torch.zeros(2, dtype=torch.float64))
    assert not _fast.usable(torch.zeros(2, requires_grad=True))


def test_warm_up_compiles_the_kernels_of_both_modules():
    from aom_torch.core import jit
    from aom_torch.reconstruction import knn_grid

    assert jit.warm_up() > 0
    assert vars(_fast).get("_jit_compiled") and vars(knn_grid).get("_jit_compiled")
    assert hasattr(_fast._hog_window, "signatures") and _fast._hog_window.signatures     # compiled, not Python


def test_features_equal_the_torch_path_on_random_sizes_and_boxes():
    """Whole feature vectors (codes and histograms) on images of 16-140 x 16-180 pixels with 1-4 boxes,
    partly outside the image: the kernels give what the torch code gives."""
    from aom_torch.attributes.testing import random_model

    rng = np.random.default_rng(7)
    f = random_model((32, 64, 100), names=["a", "b", "c"], density=0.05).features
    for _ in range(30):
        h, w = int(rng.integers(16, 140)), int(rng.integers(16, 180))
        img = random_image(h, w, int(rng.integers(0, 1000)))
        boxes = []
        for _ in range(int(rng.integers(1, 5))):
            x0, y0 = rng.uniform(-10, w - 2), rng.uniform(-10, h - 2)
            boxes.append([x0, y0, x0 + rng.uniform(12, w), y0 + rng.uniform(12, h)])
        fast, slow = both_paths(lambda: f.extract(img, boxes), _fast)
        assert fast.shape == slow.shape
        assert (fast - slow).abs().max() <= 1e-6


def test_region_histograms_equal_the_torch_ones_bit_for_bit():
    from aom_torch.features.histograms import GRID_COLS, GRID_ROWS, region_histograms, region_histograms_shared

    g = torch.Generator().manual_seed(3)
    pts = torch.rand(5000, 2, generator=g) * torch.tensor([160.0, 120.0])
    pts[:40] = torch.tensor([[10.0, 20.0], [90.0, 20.0], [10.0, 80.0], [50.0, 50.0]]).repeat(10, 1)   # on edges
    boxes = torch.tensor([[10.0, 20.0, 90.0, 80.0], [0.0, 0.0, 160.0, 120.0], [33.3, 7.7, 34.9, 9.1],
                          [150.0, 100.0, 160.0, 120.0]])
    a, b = torch.randint(0, 50, (5000,), generator=g), torch.randint(0, 7, (5000,), generator=g)
    fast = _fast.region_histograms((a, b), pts, boxes, (50, 7), GRID_COLS, GRID_ROWS)
    ref = region_histograms_shared((a, b), pts, boxes, (50, 7))
    assert all(torch.equal(f, r) for f, r in zip(fast, ref))
    assert torch.equal(_fast.region_histograms((a,), pts, boxes, (50,), GRID_COLS, GRID_ROWS)[0],
                       region_histograms(a, pts, boxes, 50))


def _float64_nearest(x, c):
    """The float64 nearest centre, first index on ties, distances summed in coordinate order (as
    the kernels do)."""
    xd, cd = x.double().numpy(), c.double().numpy()
    acc = np.zeros((xd.shape[0], cd.shape[0]))
    for q in range(xd.shape[1]):
        acc = acc + (xd[:, None, q] - cd[None, :, q]) ** 2
    return acc.argmin(1)


def _adversarial(k, d, seed):
    """Points in image-like order (a random walk) and in random order, at centres, at exact and
    near midpoints of two centres, zero vectors; duplicated centres, centres on a small integer
    lattice (exact float64 ties), a zero centre and opposite pairs around it."""
    g = torch.Generator().manual_seed(seed)
    c = torch.randint(-3, 4, (k, d), generator=g).float()
    c[: k // 4] = torch.randn(k // 4, d, generator=g)
    if k >= 6:
        c[-1], c[-2] = c[0], c[3]                                # duplicates of lower-index centres
        c[1] = 0.0
        c[2] = -c[5]                                             # opposite pair: 0 is equidistant
    walk = torch.cumsum(0.05 * torch.randn(1500, d, generator=g), 0)
    i = torch.randint(0, k, (600,), generator=g)
    j = torch.randint(0, k, (600,), generator=g)
    mid = 0.5 * (c[i] + c[j])                                    # exact midpoints on the lattice
    near = mid + 1e-7 * torch.randn(600, d, generator=g)
    x = torch.cat([walk, torch.randn(800, d, generator=g) * 3, c, mid, near, torch.zeros(20, d),
                   torch.randint(-3, 4, (500, d), generator=g).float() * 0.5])
    return c, x, x[torch.randperm(x.shape[0], generator=g)]


@pytest.mark.parametrize("k,d", [(1, 3), (2, 2), (5, 1), (64, 3), (128, 3), (256, 8), (100, 16), (300, 36)])
def test_nearest_pruned_equals_float64_nearest_and_the_product_path(k, d):
    # the neighbour search (start at the previous row's centre, triangle-inequality pruning) against
    # the float64 nearest centre and the float32 product path, on exact ties, duplicates, midpoints,
    # zero vectors and rows in random order (a bad start for every row)
    from aom_torch.features.quantize import _nearest_centre_fast

    c, x, shuffled = _adversarial(k, d, k * 100 + d)
    table = _fast.centre_table(c)
    for pts in (x, shuffled):
        codes = np.empty(pts.shape[0], np.int64)
        _fast.nearest_pruned(pts, table, codes)
        ref = _float64_nearest(pts, c)
        assert np.array_equal(codes, ref)
        if k > 1:
            assert np.array_equal(_nearest_centre_fast(pts, c, 2048, True).numpy(), ref)


def test_nearest_centre_coherent_uses_the_pruned_search_only_where_it_pays(monkeypatch):
    from aom_torch.features import quantize

    calls = []
    real = quantize._nearest_centre_pruned
    monkeypatch.setattr(quantize, "_nearest_centre_pruned", lambda x, c: calls.append(c.shape) or real(x, c))
    for k, d in ((128, 3), (256, 8), (1000, 36)):
        c, x, _ = _adversarial(k, d, k + d)
        ref = quantize.nearest_centre(x, c)
        assert torch.equal(quantize.nearest_centre(x, c, coherent=True), ref)
        assert torch.equal(ref, torch.from_numpy(_float64_nearest(x, c)))
    assert calls == [(256, 8)]
    # float64 rows, no tie refinement: the other paths
    c, x, _ = _adversarial(256, 8, 1)
    assert torch.equal(quantize.nearest_centre(x.double(), c.double(), coherent=True), quantize.nearest_centre(x.double(), c.double()))
    quantize.nearest_centre(x, c, refine_ties=False, coherent=True)
    assert calls == [(256, 8)]


def test_centre_table_is_kept_per_codebook_by_value():
    from aom_torch.features import quantize

    c = torch.randn(64, 8)
    t = quantize._centre_table(c)
    assert quantize._centre_table(c.clone()) is t
    c2 = c.clone()
    c2[3, 2] += 1.0
    t2 = quantize._centre_table(c2)
    assert t2 is not t and np.array_equal(t2[0], c2.double().numpy())
    order, cdist = t2[1], t2[2]
    assert (order[:, 0] == np.arange(64)).all() and (np.diff(cdist, axis=1) >= 0).all()


@pytest.mark.parametrize("h,w", [(480, 640), (7, 9), (2, 2), (31, 64)])
def test_avg_pool2_is_bit_identical_to_torch(h, w):
    """The pixel grid's 2x2 pooling (odd sizes drop the last row / column, as avg_pool2d does)."""
    import torch.nn.functional as F

    g = torch.Generator().manual_seed(h * w)
    x = torch.rand(1, 3, h, w, generator=g)
    assert torch.equal(_fast.avg_pool2(x), F.avg_pool2d(x, 2))


def test_uint8_planes_are_torch_division_by_255():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    img[0, :3] = [[0, 255, 128], [1, 254, 127], [255, 0, 3]]
    ref = torch.from_numpy(img).permute(2, 0, 1)[None].to(torch.float32, memory_format=torch.contiguous_format) / 255.0
    got = _fast.image_from_uint8(img)
    assert got.is_contiguous() and torch.equal(got, ref)
    assert torch.equal(as_image(img), ref)                                 # as_image takes that path
    assert torch.equal(as_image(img[:, ::-1]), ref.flip(-1))               # a strided view too
