"""The 9688-d features against a frozen copy of the implementation's outputs of 2026-12-17
(``data/reference_features.npz``, written by ``data/make_reference.py`` before the speed work):
the shipped attribute model was trained on those features, so faster code must give the same
histograms (within 1e-4) on real and synthetic frames, at two image sizes and for one small box."""

from pathlib import Path

import numpy as np
import pytest
import torch

from aom_torch.features.extractor import AttributeFeatures, FeatureSettings

DATA = np.load(Path(__file__).with_name("data") / "reference_features.npz")
NAMES = [str(n) for n in DATA["names"]]


REAL = {"real_redwood_0": "real_redwood_0_frame.png", "real_nyu": "real_nyu_frame.png",
        "real_redwood_0_360x500": "real_redwood_0_frame.png", "real_nyu_one_small_box": "real_nyu_frame.png"}


def _frame(name):
    """The frames of data/make_reference.py."""
    from PIL import Image

    from aom_torch.attributes.testing import random_image

    if name.startswith("synthetic_"):
        return random_image(480, 640, int(name.split("_")[1]))
    root = Path(__file__).resolve().parents[2] / "docs" / "segmentation"
    img = np.asarray(Image.open(root / REAL[name]).convert("RGB"))
    return np.ascontiguousarray(img[60:420, 70:570]) if name.endswith("360x500") else img


@pytest.fixture(scope="module")
def features():
    return AttributeFeatures(torch.from_numpy(DATA["colour_centres"]), torch.from_numpy(DATA["texton_centres"]),
                             torch.from_numpy(DATA["hog_centres"]), FeatureSettings())


@pytest.mark.parametrize("name", NAMES)
def test_features_equal_the_frozen_reference_within_1e_4(features, name):
    img = _frame(name)
    assert tuple(img.shape[:2]) == tuple(DATA[f"{name}/shape"])
    boxes = DATA[f"{name}/boxes"]
    ref = np.zeros((len(boxes), features.feature_size), np.float32)
    ref[DATA[f"{name}/rows"].astype(int), DATA[f"{name}/cols"].astype(int)] = DATA[f"{name}/values"]
    ours = features.extract(img, boxes).numpy()
    assert ours.shape == ref.shape
    assert np.abs(ours - ref).max() < 1e-4
    # stricter: no codeword flipped either (one flip moves two bins of a box by >= 1 / 77k samples)
    assert np.abs(ours - ref).max() < 1e-6
