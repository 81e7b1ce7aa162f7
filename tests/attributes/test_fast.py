"""The compiled mask statistics (``attributes/_fast.py``, numba) against the numpy code they replace,
bit for bit: pixel (appearance and material) statistics of uint8 images, shape statistics, numpy's
pairwise float32 sum, and the torch scorer's mask stage reading the uint8 frame."""

import numpy as np
import pytest

from aom_torch.attributes import _fast
from aom_torch.attributes import mask_features as M
from aom_torch.core.jit import both_paths

pytestmark = pytest.mark.skipif(not _fast.AVAILABLE, reason="numba not installed (pip install aom-torch[fast])")


def _assert_same(fast, slow):
    for f, s in zip(fast, slow):
        np.testing.assert_array_equal(f, s)
        assert np.array_equal(np.signbit(f), np.signbit(s))


def _colour_image(rng, h, w):
    """Random pixels, flat patches, pure and mixed hues (``g == b``, ``2r == g + b``: octant
    boundaries), greys, black and white."""
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    k = rng.integers(0, 256, (h, w))
    kind = rng.integers(0, 7, (h, w))
    img[kind == 1] = np.stack([k, k // 3, k // 3], -1)[kind == 1]                   # g == b
    img[kind == 2] = np.stack([k // 2, k // 2 + 10, k // 2 - 10], -1).clip(0, 255)[kind == 2]
    img[kind == 3] = np.stack([k, k, k], -1)[kind == 3]                             # grey
    img[kind == 4] = rng.choice([0, 255], (h, w, 3))[kind == 4]                     # saturated corners
    img[: h // 4, : w // 4] = rng.integers(0, 256, 3)                               # a flat patch
    return img


def _masks_and_boxes(rng, h, w, d):
    masks, boxes = [], []
    for i in range(d):
        x0, y0 = int(rng.integers(0, w - 1)), int(rng.integers(0, h - 1))
        x1, y1 = int(rng.integers(x0 + 1, w + 1)), int(rng.integers(y0 + 1, h + 1))
        boxes.append([x0 - rng.random() * 0.9, y0 + rng.random() * 0.4, x1 - rng.random() * 0.4, y1 + rng.random()])
        kind = i % 6
        if kind == 0:
            masks.append(None)                                                      # the box
            continue
        m = rng.random((h, w)) < rng.uniform(0.05, 0.95)
        if kind == 2:
            m[:] = False                                                            # empty: the box's pixels
        elif kind == 3:
            m[:] = False
            m[y0, x0] = True                                                        # one pixel: no material row
        elif kind == 4:
            m = np.zeros((h, w), bool)
            m[max(y0 - 2, 0):y1 + 2, max(x0 - 2, 0):x1 + 2] = True                  # beyond the box
        masks.append(m.astype(np.uint8) * 3 if kind == 5 else m)                    # non-bool mask
    boxes.append([0, 0, w, h])                                                      # the whole image, at the borders
    masks.append(rng.random((h, w)) < 0.7)
    return masks, boxes


def test_pairwise_float32_sum_is_numpys_sum():
    rng = np.random.default_rng(0)
    for n in list(range(1, 300)) + [1000, 1023, 4097, 70001, 300000]:
        a = (rng.random(n) * rng.choice([1.0, 1000.0]) - rng.random() * 0.5).astype(np.float32)
        _fast._compile()
        assert np.float32(0.0) + _fast._pairwise32(a, 0, n) == a.sum()
        assert _fast._mean32(a, n) == float(a.mean())
        assert _fast._std32(a, n, np.empty(n, np.float32)) == float(a.std())


def test_arctan2_is_exact_where_the_kernel_bins_without_it():
    """``y == 0``: the kernel puts the pixel in octant 4 (x > 0) or 0 (x < 0, angle pi) itself."""
    x = np.array([1e-7, 0.3, 2.0, -1e-7, -0.3, -2.0])
    np.testing.assert_array_equal(np.arctan2(np.zeros(6), x), [0, 0, 0, np.pi, np.pi, np.pi])


@pytest.mark.parametrize("shape", [(48, 64), (7, 5), (120, 90)])
def test_pixel_statistics_of_uint8_images_equal_the_numpy_code(shape):
    rng = np.random.default_rng(shape[0])
    for trial in range(6):
        img = _colour_image(rng, *shape)
        masks, boxes = _masks_and_boxes(rng, *shape, 7)
        for kw in ({}, {"material": False}, {"appearance": False}):
            fast, slow = both_paths(lambda: M.pixel_statistics(img, masks, boxes, **kw), _fast)
            _assert_same(fast, slow)
            assert fast[0][:, :10].sum() > 0 or not kw.get("appearance", True)


def test_pixel_statistics_of_flat_black_and_white_images_and_a_strided_image(monkeypatch):
    rng = np.random.default_rng(5)
    for value in (0, 255, 128):
        img = np.full((20, 30, 3), value, np.uint8)
        masks, boxes = _masks_and_boxes(rng, 20, 30, 6)
        _assert_same(*both_paths(lambda: M.pixel_statistics(img, masks, boxes), _fast))
    big = _colour_image(rng, 40, 80)
    img = big[:, ::2]                                                              # not contiguous
    masks, boxes = _masks_and_boxes(rng, 40, 40, 6)
    _assert_same(*both_paths(lambda: M.pixel_statistics(img, masks, boxes), _fast))


def test_pixel_statistics_keep_the_numpy_code_for_float_images_and_misshapen_masks():
    rng = np.random.default_rng(6)
    img = _colour_image(rng, 30, 40)
    masks, boxes = _masks_and_boxes(rng, 30, 40, 4)
    fast = M.pixel_statistics(img.astype(np.float32) / np.float32(255.0), masks, boxes)
    _assert_same(fast, M.pixel_statistics(img, masks, boxes))                      # the same values
    with pytest.raises(IndexError):
        M.pixel_statistics(img, [np.ones((10, 10), bool)], [[0, 0, 40, 30]])        # as before: numpy's error


def _depth(rng, h, w):
    d = (1.0 + rng.random((h, w)) + np.linspace(0, 1, w)[None]).astype(np.float32)
    d[rng.random((h, w)) < 0.15] = 0.0                                              # holes
    d[rng.random((h, w)) < 0.02] = np.nan
    d[rng.random((h, w)) < 0.01] = np.inf
    d[rng.random((h, w)) < 0.02] = 8.0                                              # flying pixels
    return d


@pytest.mark.parametrize("pose", [None, "tilted"])
def test_shape_statistics_equal_the_numpy_code(pose):
    rng = np.random.default_rng(7)
    c, s = np.cos(0.4), np.sin(0.4)
    T = None if pose is None else np.array([[1, 0, 0, 0.3], [0, c, -s, 0.1], [0, s, c, 1.2], [0, 0, 0, 1.0]])
    for h, w in ((60, 80), (9, 7), (200, 150)):
        d = _depth(rng, h, w)
        masks, boxes = _masks_and_boxes(rng, h, w, 7)
        fast, slow = both_paths(lambda: M.shape_statistics(d, masks, boxes, (50.0, 52.0, w / 2, h / 2), T), _fast)
        _assert_same([fast], [slow])
        assert fast[:, 0].sum() > 0                                                 # some masks have depth
    d = np.zeros((20, 20), np.float32)
    d[3, 4:20] = 2.0                                                                # 16 points on a line
    masks = [np.ones((20, 20), bool), None]
    _assert_same(*both_paths(lambda: [M.shape_statistics(d, masks, [[0, 0, 20, 20], [4, 3, 13, 4]],
                                                         (50.0, 50.0, 10.0, 10.0), T)], _fast))


def test_shape_statistics_of_more_points_than_the_cap_and_of_a_non_contiguous_depth(monkeypatch):
    rng = np.random.default_rng(8)
    d = _depth(rng, 240, 320)
    masks = [rng.random((240, 320)) < 0.9, None]
    boxes = [[0, 0, 320, 240], [10, 20, 300, 200]]
    k = (300.0, 300.0, 160.0, 120.0)
    _assert_same(*both_paths(lambda: [M.shape_statistics(d, masks, boxes, k, np.eye(4))], _fast))
    dt = np.asfortranarray(d)
    _assert_same(*both_paths(lambda: [M.shape_statistics(dt, masks, boxes, k, np.eye(4))], _fast))


def test_mask_stage_reading_the_uint8_frame_equals_the_float_image_and_the_tensor_histograms():
    import torch

    from aom_torch.attributes import pooling as P
    from aom_torch.attributes.pooling import box_stage, mask_stage
    from aom_torch.attributes.testing import random_model

    model = random_model((8, 8, 16), density=0.2)
    rng = np.random.default_rng(9)
    img = _colour_image(rng, 48, 64)
    masks, boxes = _masks_and_boxes(rng, 48, 64, 4)
    boxes = [[max(b[0], 0), max(b[1], 0), min(b[2], 64), min(b[3], 48)] for b in boxes]
    masks = [None if m is None else np.asarray(m, bool) for m in masks]
    depth = _depth(rng, 48, 64)
    st = box_stage(model.features, img, boxes)
    args = (model.features, st, masks, depth, (40.0, 40.0, 32.0, 24.0), np.eye(4))
    a = mask_stage(*args, fractions=True)
    b = mask_stage(*args, fractions=True, pixels=img)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])
    # the code histograms (numpy's membership on the CPU) equal the tensor functions' on the (D, H, W) masks
    mt = P._mask_tensor(masks, st.boxes, 48, 64)
    px, hb = P.mask_membership(st.samples.pixel_xy, mt), P.mask_membership(st.samples.hog_xy, mt)
    kc, kt, kh = model.features.sizes
    ref = torch.cat([P.mask_histograms(st.codes[0], px, kc), P.mask_histograms(st.codes[1], px, kt),
                     P.mask_histograms(st.codes[2], hb, kh)], 1)
    assert torch.equal(a[1][:, :ref.shape[1]], ref) and ref.sum() > 0


def test_mask_code_histograms_equal_numpys_membership_and_histograms(monkeypatch):
    rng = np.random.default_rng(10)
    for trial in range(30):
        h, w, d, n, m = (int(rng.integers(5, 50)), int(rng.integers(5, 50)), int(rng.integers(1, 6)),
                         int(rng.integers(0, 400)), int(rng.integers(0, 100)))
        dtype = np.float32 if trial % 3 else np.float64
        pxy = np.stack([rng.uniform(-2, w + 2, n), rng.uniform(-2, h + 2, n)], 1).astype(dtype)
        hxy = np.stack([rng.uniform(-2, w + 2, m), rng.uniform(-2, h + 2, m)], 1).astype(dtype)
        if n > 3:
            pxy[:3] = [[np.nan, 1.0], [np.inf, 2.0], [1.0, -np.inf]]                # non-finite centres: cell 0
        x0, y0 = rng.integers(0, w - 1, d), rng.integers(0, h - 1, d)
        boxes = np.stack([x0, y0, x0 + rng.integers(1, w - x0 + 1), y0 + rng.integers(1, h - y0 + 1)], 1)
        boxes = np.minimum(boxes, [w, h, w, h]).astype(np.float32)
        masks = [None if rng.random() < 0.3 else (rng.random((h, w)) < 0.5).astype(rng.choice([np.uint8, bool]))
                 for _ in range(d)]
        sizes = (7, 9, 5)
        codes = [rng.integers(0, k, len(xy)) for k, xy in zip(sizes, (pxy, pxy, hxy))]
        with np.errstate(invalid="ignore"):
            fast, slow = both_paths(lambda: M.mask_code_histograms(pxy, hxy, codes, boxes, masks, sizes, h, w), _fast)
        assert fast.dtype == slow.dtype == np.float32
        np.testing.assert_array_equal(fast, slow)
