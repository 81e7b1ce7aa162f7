"""Rendered masks, depth and poses, and mask-pooled features, against the simulator's ground truth."""

import json

import cv2
import numpy as np
import pytest
import torch

from aom_torch.attributes.colour import COLOUR_NAMES, colour_fractions
from aom_torch.attributes.pooling import APPEARANCE_SIZE, MATERIAL_SIZE, SHAPE_SIZE, mask_feature_size
from aom_torch.attributes.testing import random_model
from aom_torch.core.errors import InputError
from aom_torch.io.images import read_depth
from training.mask_attributes import (cached_features, choose_per_attribute, class_one_hot, feature_set,
                                      sequence_classes, sequence_features)
from training.sim_attributes import RenderSettings, render_sequence

TINY = RenderSettings(frames=3, width=160, height=120, min_side=8, save_masks=True)
NAMES = ("red", "yellow", "green", "blue", "bright", "round")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    root = tmp_path_factory.mktemp("simmask")
    return render_sequence(root, "office", 5, TINY)


def test_masks_depth_and_poses_are_the_simulators(rendered):
    from aom_torch.sim.sequence import Simulator

    meta = json.loads((rendered / "annotations.json").read_text())
    assert meta["frames"] and len(meta["intrinsics"]) == 4
    sim = Simulator("office", seed=5, width=160, height=120, num_frames=3)
    for fr in meta["frames"]:
        ref = sim.frame(int(fr["file"][:4]))
        np.testing.assert_array_equal(cv2.imread(str(rendered / fr["mask"]), cv2.IMREAD_UNCHANGED), ref.mask)
        np.testing.assert_allclose(read_depth(rendered / fr["depth"]), ref.depth, atol=1e-4)
        np.testing.assert_allclose(np.array(fr["T_world_cam"]), ref.T_world_cam, atol=1e-5)
        inst = ref.instance
        for box, oid in zip(fr["boxes"], fr["objects"]):      # jittered boxes lie around the object's mask
            ys, xs = np.nonzero(inst == oid)
            w, h = xs.max() + 1 - xs.min(), ys.max() + 1 - ys.min()
            assert abs(box[0] - xs.min()) < 0.25 * w + 2 and abs(box[3] - (ys.max() + 1)) < 0.25 * h + 2


def test_sequence_features_pool_the_true_masks(rendered, tmp_path):
    model = random_model(names=NAMES)
    t = sequence_features(rendered, model.features, NAMES)
    n = len(t["box"])
    assert n >= 1 and t["mask"].shape == (n, mask_feature_size(model.features))
    assert t["box"].shape == (n, model.features.feature_size) and t["labels"].shape == (n, len(NAMES))
    # the HSV fractions in the mask features are those of the mask's pixels (appendix A's rule)
    meta = json.loads((rendered / "annotations.json").read_text())
    from aom_torch.io.images import read_rgb

    fr = meta["frames"][0]
    img = read_rgb(rendered / fr["file"])
    inst = cv2.imread(str(rendered / fr["mask"]), cv2.IMREAD_UNCHANGED)
    off = sum(model.features.sizes)
    for i, (box, oid) in enumerate(zip(fr["boxes"], fr["objects"])):
        x0, y0, x1, y1 = int(np.floor(box[0])), int(np.floor(box[1])), int(np.ceil(box[2])), int(np.ceil(box[3]))
        m = np.zeros(inst.shape, bool)
        m[y0:y1, x0:x1] = inst[y0:y1, x0:x1] == oid + 1
        np.testing.assert_allclose(t["mask"][i, off:off + 10].numpy(), colour_fractions(img[m] / 255.0), atol=1e-5)
    assert t["mask"][:, off + APPEARANCE_SIZE].max() == 1.0        # depth was there: the has-depth flag
    assert t["mask"].shape[1] == off + APPEARANCE_SIZE + SHAPE_SIZE + MATERIAL_SIZE
    again = cached_features(rendered, model.features, NAMES, tmp_path)
    assert torch.equal(cached_features(rendered, model.features, NAMES, tmp_path)["mask"], again["mask"])
    assert torch.equal(again["box"], t["box"])
    # a cache file of the version-1 pooling (no material statistics) is recomputed, not reused
    from safetensors.torch import save_file

    old = {k: v.to(torch.uint8) if k == "known" else v.contiguous() for k, v in again.items()}
    old["mask"] = old["mask"][:, :-MATERIAL_SIZE].contiguous()
    save_file(old, str(tmp_path / f"{rendered.name}.safetensors"))
    assert torch.equal(cached_features(rendered, model.features, NAMES, tmp_path)["mask"], t["mask"])
    classes = sequence_classes(rendered)
    assert len(classes) == n
    oh = class_one_hot(classes, ("chair", "tvmonitor", "bottle", "diningtable", "sofa"))
    assert oh.shape == (n, 5) and bool((oh.sum(1) <= 1).all())
    fs = feature_set([t, t], NAMES, "both")
    assert fs.features.shape == (2 * n, t["box"].shape[1] + t["mask"].shape[1])


def test_folders_without_masks_are_refused(tmp_path):
    folder = render_sequence(tmp_path, "office", 5, RenderSettings(frames=1, width=160, height=120, min_side=8))
    meta = json.loads((folder / "annotations.json").read_text())
    if not meta["frames"]:
        pytest.skip("no object visible in the one frame")
    with pytest.raises(InputError, match="save_masks"):
        sequence_features(folder, random_model(names=NAMES).features, NAMES)


def test_choice_per_attribute_takes_the_best_validation_auc():
    val = {("box", 1e-3): torch.tensor([0.7, float("nan"), 0.9]), ("mask", 1e-3): torch.tensor([0.8, 0.6, 0.9])}
    assert choose_per_attribute(val, ("a", "b", "c")) == [("mask", 1e-3), ("mask", 1e-3), ("box", 1e-3)]
