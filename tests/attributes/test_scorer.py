"""Mask-pooled features and the scorer's mask head, against plain-numpy, scikit-image and
analytic references."""

import numpy as np
import pytest
import torch

from aom_torch.attributes import pooling as P
from aom_torch.attributes.testing import random_image, random_model
from aom_torch.core.errors import InputError, ModelFileError
from aom_torch.core.types import CameraIntrinsics, Detection, Frame


def test_membership_and_histograms_match_a_loop():
    rng = np.random.default_rng(0)
    masks = rng.random((3, 20, 30)) < 0.4
    pts = rng.uniform(-1, 31, (200, 2)).astype(np.float32)
    pts[:, 1] = rng.uniform(-1, 21, 200)
    codes = rng.integers(0, 7, 200)
    member = P.mask_membership(torch.from_numpy(pts), torch.from_numpy(masks)).numpy()
    hist = P.mask_histograms(torch.from_numpy(codes), torch.from_numpy(member), 7).numpy()
    for d in range(3):
        for n, (x, y) in enumerate(pts):
            xi, yi = min(max(int(np.floor(x)), 0), 29), min(max(int(np.floor(y)), 0), 19)
            assert member[d, n] == masks[d, yi, xi]
        ref = np.bincount(codes[member[d]], minlength=7) / max(member[d].sum(), 1)
        np.testing.assert_allclose(hist[d], ref, atol=1e-6)
    empty = P.mask_histograms(torch.from_numpy(codes), torch.zeros(1, 200, dtype=torch.bool), 7)
    assert float(empty.abs().sum()) == 0.0


def test_box_part_equals_the_extractor_and_a_full_box_mask_equals_region_one():
    m = random_model()
    img = random_image(96, 128, seed=3)
    boxes = [[10, 12, 70, 80], [40.5, 20.2, 120, 90]]
    box, pooled = P.pooled_features(m.features, img, boxes)          # no masks: pooled over the boxes
    np.testing.assert_array_equal(box.numpy(), m.features.extract(img, boxes).numpy())
    kc, kt, kh = m.features.sizes
    assert pooled.shape == (2, P.mask_feature_size(m.features))
    # region 1 of each feature type is the whole box: the same samples as a mask filling the box
    for off_box, off_mask, k in ((0, 0, kc), (7 * kc, kc, kt), (7 * (kc + kt), kc + kt, kh)):
        np.testing.assert_allclose(pooled[:, off_mask:off_mask + k].numpy(), box[:, off_box:off_box + k].numpy(),
                                   atol=1e-6)


def test_a_mask_pools_only_its_pixels():
    m = random_model()
    img = random_image(96, 128, seed=4)
    img[30:60, 40:80] = (220, 30, 30)
    mask = np.zeros((96, 128), bool)
    mask[30:60, 40:80] = True
    _, pooled = P.pooled_features(m.features, img, [[20, 20, 100, 80]], [mask])
    kc = m.features.sizes[0]
    hist = pooled[0, :kc].numpy()
    # one colour inside the mask: (nearly) a single colour code
    assert hist.max() > 0.9
    app = pooled[0, sum(m.features.sizes):sum(m.features.sizes) + P.APPEARANCE_SIZE].numpy()
    assert app[0] > 0.99                                     # red fraction of the mask's pixels
    np.testing.assert_allclose(app[P.APPEARANCE_SIZE - 9], 30 * 40 / (80 * 60))     # fill of the box


def test_value_and_saturation_histograms_match_skimage_hsv():
    from skimage.color import rgb2hsv

    img = random_image(50, 60, seed=5)
    mask = np.random.default_rng(1).random((50, 60)) < 0.5
    app = P.appearance_statistics(img, [mask], [[0, 0, 60, 50]])[0]
    hsv = rgb2hsv(img)[mask]
    vref = np.bincount(np.clip((hsv[:, 2] * P.VALUE_BINS).astype(int), 0, P.VALUE_BINS - 1),
                       minlength=P.VALUE_BINS) / mask.sum()
    sref = np.bincount(np.clip((hsv[:, 1] * P.SATURATION_BINS).astype(int), 0, P.SATURATION_BINS - 1),
                       minlength=P.SATURATION_BINS) / mask.sum()
    np.testing.assert_allclose(app[10:10 + P.VALUE_BINS], vref, atol=2.5 / mask.sum())
    np.testing.assert_allclose(app[10 + P.VALUE_BINS:10 + P.VALUE_BINS + P.SATURATION_BINS], sref,
                               atol=2.5 / mask.sum())


def _depth_of(surface: str, w=160, h=120, f=100.0):
    """Depth of an analytic surface seen by a camera at the origin looking along +z."""
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    rx, ry = (u - w / 2) / f, (v - h / 2) / f
    if surface == "plane":                           # fronto-parallel wall at z = 2, 1.0 m x 0.6 m
        z = np.full((h, w), 2.0)
        x, y = rx * z, ry * z
        mask = (np.abs(x) < 0.5) & (np.abs(y) < 0.3)
    else:                                             # vertical cylinder, radius 0.3, axis x = 0, z = 2
        a = rx ** 2 + 1
        b = -4.0
        c = 4.0 - 0.09
        disc = b * b - 4 * a * c
        mask = disc > 0
        z = np.where(mask, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0)
        mask &= np.abs(ry * z) < 0.4
    return np.where(mask, z, 0.0).astype(np.float32), mask, (f, f, w / 2, h / 2)


def test_shape_statistics_of_a_plane_and_a_cylinder():
    T = np.eye(4)                                    # camera axes: y down, so "up" is -y
    T[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]   # camera -> world with world z up
    d, m, k = _depth_of("plane")
    s = P.shape_statistics(d, [m], [[0, 0, 160, 120]], k, T)[0]
    # principal extents (2 sigma) of a uniform 1.0 x 0.6 rectangle: 2 / sqrt(12) x side
    np.testing.assert_allclose(s[1:4] * P.EXTENT_SCALE, [1.0 / np.sqrt(3), 0.6 / np.sqrt(3), 0.0], atol=0.02)
    assert s[12] < 0.05                              # its footprint is a line
    assert s[7] < 0.05 and s[8] < 0.05              # the first axis (the width) and the normal are horizontal
    assert s[9] * P.EXTENT_SCALE == pytest.approx(0.9 * 0.6, abs=0.02)   # 5-95 % height of a 0.6 m wall
    d, m, k = _depth_of("cylinder")
    c = P.shape_statistics(d, [m], [[0, 0, 160, 120]], k, T)[0]
    assert c[13] < 0.05 and c[12] > 0.2              # footprint: a circle arc, not a line
    assert c[0] == 1.0 and s[14] == pytest.approx(1.0)
    none = P.shape_statistics(None, [m], [[0, 0, 160, 120]])
    assert not none.any()


def _head_for(model, use, seed=0):
    g = torch.Generator().manual_seed(seed)
    fb, fm = model.features.feature_size, P.mask_feature_size(model.features)
    w = torch.randn(len(model.names), fb + fm, generator=g) * (torch.rand(len(model.names), fb + fm, generator=g) < 0.1)
    return P.MaskAttributeHead(w, torch.randn(len(model.names), generator=g), model.names, use, fb, fm)


def test_class_one_hot_columns_of_the_head():
    g = torch.Generator().manual_seed(1)
    w, b = torch.randn(2, 3 + 2 + 2, generator=g), torch.randn(2, generator=g)
    head = P.MaskAttributeHead(w, b, ("a", "b"), ("a",), 3, 2, classes=("chair", "bottle"))
    xb, xm = torch.rand(3, 3, generator=g), torch.rand(3, 2, generator=g)
    got = head.probabilities(xb, xm, ["bottle", "sofa", "chair"])
    onehot = torch.tensor([[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])          # an unknown class: no column
    want = 1 / (1 + np.exp(-(np.c_[xb.numpy(), xm.numpy(), onehot.numpy()] @ w.numpy().T + b.numpy())))
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-5)
    with pytest.raises(ModelFileError, match="expected weight"):
        P.MaskAttributeHead(w[:, :5], b, ("a", "b"), ("a",), 3, 2, classes=("chair", "bottle"))


def _frame(img):
    h, w = img.shape[:2]
    return Frame(img, np.full((h, w), 1.5, np.float32), CameraIntrinsics.kinect_default(w, h), np.eye(4), 0.0)


def test_head_round_trip_and_scorer_uses_it_only_with_masks(tmp_path):
    from aom_torch.attributes.scorer import AttributeScorer

    model = random_model(names=("metal", "wood", "red"))
    model.save(tmp_path)
    head = _head_for(model, ["wood"])
    head.save(tmp_path)
    back = P.MaskAttributeHead.load(tmp_path, model.features)
    np.testing.assert_array_equal(back.weight.numpy(), head.weight.numpy())
    assert back.use == ("wood",)
    img = random_image(96, 128, seed=6)
    dets = [Detection("chair", (10, 10, 80, 70)), Detection("chair", (50, 30, 120, 90))]
    mask = np.zeros((96, 128), bool)
    mask[20:60, 20:70] = True
    s = AttributeScorer(tmp_path, hue_attributes="learned")
    plain = AttributeScorer(tmp_path, hue_attributes="learned", mask_head=None)
    out, ref = s(_frame(img), dets, [mask, None]), plain(_frame(img), dets, [mask, None])
    xb, xm = P.pooled_features(model.features, img, [d.box for d in dets], [mask, None], np.full((96, 128), 1.5),
                               (525 * 128 / 640, 525 * 96 / 480, 63.75, 47.75), np.eye(4))
    want = torch.sigmoid(torch.cat([xb, xm], 1) @ head.weight.t() + head.bias).numpy()
    np.testing.assert_allclose(out[0, 1], want[0, 1], rtol=1e-4, atol=1e-6)      # head for wood, masked row
    np.testing.assert_allclose(out[:, [0, 2]], ref[:, [0, 2]], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(out[1], ref[1], rtol=1e-5, atol=1e-7)              # no mask: the box model
    np.testing.assert_allclose(s(_frame(img), dets), ref, rtol=1e-5, atol=1e-7)  # no masks at all


def test_bad_head_files_and_masks_are_one_line_errors(tmp_path):
    import yaml

    from aom_torch.attributes.model import META_FILE, TENSORS_FILE, AttributeModel
    from aom_torch.attributes.scorer import AttributeScorer

    model = random_model(names=("metal", "wood", "red"))
    with pytest.raises(ModelFileError, match="box model first"):
        _head_for(model, ["wood"]).save(tmp_path / "nothing")
    model.save(tmp_path)
    _head_for(model, ["wood"]).save(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [TENSORS_FILE, META_FILE]
    AttributeModel.load(tmp_path)                              # the box model's loader ignores the head
    other = random_model(sizes=(4, 16, 32), names=("metal", "wood", "red"))
    with pytest.raises(ModelFileError, match="feature sizes") as e:
        P.MaskAttributeHead.load(tmp_path, other.features)
    assert "\n" not in str(e.value)
    meta = yaml.safe_load((tmp_path / META_FILE).read_text())
    for bad in ({"format": "x"}, {**meta[P.HEAD_KEY], "box_feature_size": "many"}, [1, 2]):
        (tmp_path / META_FILE).write_text(yaml.safe_dump({**meta, P.HEAD_KEY: bad}), encoding="utf-8")
        with pytest.raises(ModelFileError) as e:
            AttributeScorer(tmp_path)
        assert "\n" not in str(e.value)
    (tmp_path / META_FILE).write_text(yaml.safe_dump(meta), encoding="utf-8")
    model.save(tmp_path)                                       # the box model alone again: no head tensors
    (tmp_path / META_FILE).write_text(yaml.safe_dump({**yaml.safe_load((tmp_path / META_FILE).read_text()),
                                                      P.HEAD_KEY: meta[P.HEAD_KEY]}), encoding="utf-8")
    with pytest.raises(ModelFileError, match="missing"):
        AttributeScorer(tmp_path)
    with pytest.raises(ModelFileError, match="no weights"):
        _head_for(model, ["furry"])
    model.save(tmp_path)
    assert AttributeScorer(tmp_path).head is None
    _head_for(model, ["wood"]).save(tmp_path)
    s = AttributeScorer(tmp_path)
    img = random_image(96, 128, seed=7)
    with pytest.raises(InputError, match=r"masks\[0\]"):
        s(_frame(img), [Detection("chair", (10, 10, 80, 70))], [np.ones((10, 10), bool)])


def test_the_shipped_model_has_a_mask_head_for_its_configured_attributes():
    from aom_torch.attributes.scorer import AttributeScorer
    from aom_torch.config import Config
    from aom_torch.core.classes import CLASSES

    s = AttributeScorer.from_config(Config())
    assert s.head is not None and set(s.head.use) <= set(s.names) and len(s.head.use) >= 10
    assert s.head.classes == CLASSES
    metrics = s.head.meta["metrics"]
    assert metrics["held_out_mean_auc_scorer"] >= 0.90            # docs/attributes/RESULTS.md, true masks
    img = random_image(120, 160, seed=8)
    img[30:90, 40:120] = (200, 40, 40)
    mask = np.zeros((120, 160), bool)
    mask[30:90, 40:120] = True
    dets = [Detection("chair", (30, 20, 130, 100))]
    a = s(_frame(img), dets, [mask])
    b = AttributeScorer(mask_head=None)(_frame(img), dets, [mask])
    assert bool(((a >= 0) & (a <= 1)).all())
    names = list(s.names)
    others = [i for i, n in enumerate(names) if n not in s.head.use]
    np.testing.assert_allclose(a[:, others], b[:, others], rtol=1e-5, atol=1e-7)
    assert not np.allclose(a[:, [names.index(n) for n in s.head.use]], b[:, [names.index(n) for n in s.head.use]])


def test_config_mask_head_off_gives_the_box_model_and_bad_values_are_one_line_errors(tmp_path):
    from aom_torch.attributes.scorer import AttributeScorer
    from aom_torch.config import Config, config_from_dict, load_config
    from aom_torch.core.errors import ConfigError

    model = random_model(names=("metal", "wood", "red"))
    model.save(tmp_path)
    head = _head_for(model, ["wood"])
    head.save(tmp_path)
    img = random_image(96, 128, seed=9)
    dets = [Detection("chair", (10, 10, 80, 70))]
    mask = np.zeros((96, 128), bool)
    mask[20:60, 20:70] = True
    xb, xm = P.pooled_features(model.features, img, [dets[0].box], [mask], np.full((96, 128), 1.5),
                               (525 * 128 / 640, 525 * 96 / 480, 63.75, 47.75), np.eye(4))
    with_head = torch.sigmoid(torch.cat([xb, xm], 1) @ head.weight.t() + head.bias).numpy()[0, 1]
    box_only = torch.sigmoid(xb @ model.weight.t() + model.bias).numpy()[0, 1]
    assert abs(with_head - box_only) > 1e-3                      # the two paths are distinguishable
    base = {"general": {"attributes": ["metal", "wood", "red"]},
            "attributes": {"model": str(tmp_path), "hue_attributes": "learned"}}
    for value, want in (("auto", with_head), ("off", box_only)):
        cfg = config_from_dict({**base, "attributes": {**base["attributes"], "mask_head": value}})
        s = AttributeScorer.from_config(cfg)
        assert (s.head is None) == (value == "off")
        np.testing.assert_allclose(s(_frame(img), dets, [mask])[0, 1], want, rtol=1e-4, atol=1e-6)
    assert Config().attributes.mask_head == "auto"
    p = tmp_path / "c.yaml"
    for text, match in (("attributes:\n  mask_head: on_if_you_can\n", "attributes.mask_head"),
                        ("attributes:\n  mask_head: off\n", "attributes.mask_head"),     # YAML reads false
                        ("attributes:\n  mask_head: 1\n", "attributes.mask_head")):
        p.write_text(text, encoding="utf-8")
        with pytest.raises(ConfigError, match=match) as e:
            load_config(p)
        assert "\n" not in str(e.value)
    p.write_text("attributes:\n  mask_head: 'off'\n", encoding="utf-8")
    assert load_config(p).attributes.mask_head == "off"
    cfg = Config()
    cfg.attributes.mask_head = False                           # set in code, not read from YAML
    with pytest.raises(ConfigError, match="quotes") as e:
        AttributeScorer.from_config(cfg)
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="mask_head"):
        AttributeScorer(tmp_path, mask_head="sometimes")


def test_prepare_in_a_worker_thread_then_finish_equals_one_call(tmp_path):
    """The frame loop runs ``prepare`` (descriptors, codes, box features) in a worker thread while
    the frame is segmented: ``finish`` of that must be what one call gives, bit for bit."""
    from concurrent.futures import ThreadPoolExecutor

    from aom_torch.attributes.scorer import AttributeScorer

    model = random_model(names=("metal", "wood", "red"))
    model.save(tmp_path)
    _head_for(model, ["wood", "metal"]).save(tmp_path)
    img = random_image(96, 128, seed=8)
    dets = [Detection("chair", (5, 8, 70, 66)), Detection("sofa", (40, 30, 126, 95))]
    mask = np.zeros((96, 128), bool)
    mask[15:60, 10:60] = True
    for s in (AttributeScorer(tmp_path), AttributeScorer(tmp_path, mask_head="off")):
        frame = _frame(img)
        with ThreadPoolExecutor(1) as pool:
            prepared = pool.submit(s.prepare, frame, dets).result()
        for masks in ([mask, None], None):
            np.testing.assert_array_equal(s.finish(prepared, frame, dets, masks), s(frame, dets, masks))
        assert s.prepare(frame, []) is None and s.finish(None, frame, [], None) is None
