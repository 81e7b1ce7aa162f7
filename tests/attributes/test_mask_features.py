"""The numpy mask stage (mask_features) against the tensor one of pooling: membership, histograms, head file."""

import numpy as np
import torch

from aom_torch.attributes import mask_features as M
from aom_torch.attributes import pooling as P
from aom_torch.attributes.testing import random_model


def test_numpy_membership_and_histograms_equal_the_tensor_ones_over_random_sizes():
    rng = np.random.default_rng(0)
    for trial in range(20):
        h, w, d, n, k = rng.integers(5, 40), rng.integers(5, 40), rng.integers(1, 5), rng.integers(0, 300), 9
        pts = np.stack([rng.uniform(-1, w + 1, n), rng.uniform(-1, h + 1, n)], 1).astype(np.float32)
        x0, y0 = rng.integers(0, w - 1, d), rng.integers(0, h - 1, d)
        boxes = np.stack([x0, y0, x0 + rng.integers(1, w - x0 + 1), y0 + rng.integers(1, h - y0 + 1)], 1)
        boxes = np.minimum(boxes, [w, h, w, h]).astype(np.float32)
        masks = [None if rng.random() < 0.3 else (rng.random((h, w)) < 0.5).astype(np.uint8) * 255 for _ in range(d)]
        codes = rng.integers(0, k, n)
        ours = M.box_mask_membership(pts, boxes, masks, h, w)
        mt = P._mask_tensor(masks, torch.from_numpy(boxes), h, w)
        ref = P.mask_membership(torch.from_numpy(pts), mt).numpy()
        np.testing.assert_array_equal(ours, ref)
        np.testing.assert_array_equal(M.code_histograms(codes, ours, k),
                                      P.mask_histograms(torch.from_numpy(codes), torch.from_numpy(ref), k).numpy())


def test_head_arrays_read_with_numpy_equal_the_torch_head(tmp_path):
    model = random_model(names=("metal", "wood", "red"))
    model.save(tmp_path)
    g = torch.Generator().manual_seed(0)
    fb, fm = model.features.feature_size, P.mask_feature_size(model.features)
    w = torch.randn(3, fb + fm + 2, generator=g) * (torch.rand(3, fb + fm + 2, generator=g) < 0.1)
    P.MaskAttributeHead(w, torch.randn(3, generator=g), model.names, ["wood"], fb, fm, classes=("chair", "sofa")).save(tmp_path)
    arrays = M.read_mask_head(tmp_path, fb, fm)
    head = P.MaskAttributeHead.load(tmp_path, model.features)
    np.testing.assert_array_equal(arrays.dense(), head.weight.numpy())
    np.testing.assert_array_equal(arrays.bias, head.bias.numpy())
    assert arrays.use == head.use == ("wood",) and arrays.classes == head.classes == ("chair", "sofa")
    assert M.read_mask_head(tmp_path / "none", fb, fm) is None
