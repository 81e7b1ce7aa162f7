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


def test_material_statistics_see_a_specular_highlight_and_no_texture_on_a_flat_patch():
    img = np.full((40, 50, 3), 100, np.uint8)
    mask = np.zeros((40, 50), bool)
    mask[5:35, 5:45] = True
    flat = M.material_statistics(img, [mask], [[0, 0, 50, 40]])
    assert flat.shape == (1, M.MATERIAL_SIZE) and flat.min() >= 0 and flat.max() <= 1
    np.testing.assert_allclose(flat[0, :6], 100 / 255, rtol=1e-6)       # value percentiles
    assert flat[0, 8:11].sum() == 0 and flat[0, 14:19].sum() == 0        # no highlight, no texture
    img[15:19, 20:24] = 250                                              # a white highlight (16 px)
    spot = M.material_statistics(img, [mask], [[0, 0, 50, 40]])[0]
    np.testing.assert_allclose(spot[10], 16 / (30 * 40))                 # brighter than 2x the median
    assert spot[5] > spot[2] and spot[18] > 0                            # p99 above p50; sharp edge


def test_material_statistics_are_the_same_for_uint8_and_float_images_and_for_masks_cut_to_their_box():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    masks = [rng.random((30, 40)) < 0.6, None]
    boxes = [[3, 2, 30, 25], [0, 0, 40, 30]]
    a = M.material_statistics(img, masks, boxes)
    cut = np.zeros((30, 40), bool)
    cut[2:25, 3:30] = masks[0][2:25, 3:30]
    b = M.material_statistics(img.astype(np.float32) / 255.0, [cut, None], boxes)
    np.testing.assert_array_equal(a, b)


def test_a_version_1_head_without_material_statistics_is_refused_in_one_line(tmp_path):
    import pytest
    import yaml

    from aom_torch.core.errors import ModelFileError

    model = random_model(names=("metal", "wood"))
    model.save(tmp_path)
    fb, fm = model.features.feature_size, P.mask_feature_size(model.features)
    P.MaskAttributeHead(torch.zeros(2, fb + fm), torch.zeros(2), model.names, ["wood"], fb, fm).save(tmp_path)
    meta = yaml.safe_load((tmp_path / "attributes.yaml").read_text())
    meta["mask_head"].update(version=1, mask_feature_size=fm - M.MATERIAL_SIZE)
    del meta["mask_head"]["material_size"]
    (tmp_path / "attributes.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(ModelFileError, match="version-1 head") as e:
        M.read_mask_head(tmp_path, fb, fm)
    assert "\n" not in str(e.value)
