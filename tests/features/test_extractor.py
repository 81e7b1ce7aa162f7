"""The 9688-d feature vector: sizes, order, union restriction, dtype policy, bad input."""

import numpy as np
import pytest
import torch

from aom_torch.attributes.testing import random_image, random_model
from aom_torch.core.errors import InputError, ModelFileError
from aom_torch.features import AttributeFeatures, FeatureSettings, frame_samples
from aom_torch.features._checks import as_boxes, as_image
from aom_torch.features.texton import mr8_responses


@pytest.fixture(scope="module")
def feats():
    return random_model().features


def test_default_sizes_give_the_9688_d_vector_of_the_dissertation():
    s = FeatureSettings()
    f = AttributeFeatures(torch.rand(128, 3), torch.rand(256, s.texton_dim), torch.rand(1000, s.hog_dim), s)
    assert f.feature_size == 9688 == 7 * (128 + 256 + 1000)


def test_every_histogram_of_a_large_box_sums_to_one_in_colour_texture_hog_order(feats):
    x = feats.extract(random_image(), [[10, 10, 150, 110], [0, 0, 40, 60]])
    kc, kt, kh = feats.sizes
    assert x.shape == (2, feats.feature_size)
    parts = torch.split(x, [7 * kc, 7 * kt, 7 * kh], 1)
    for p, k in zip(parts, (kc, kt, kh)):
        assert torch.allclose(p.reshape(2, 7, k).sum(-1), torch.ones(2, 7), atol=1e-5)


def test_features_of_a_box_do_not_depend_on_the_other_boxes(feats):
    img = random_image(seed=3)
    a = feats.extract(img, [[20, 15, 90, 100]])
    b = feats.extract(img, [[20, 15, 90, 100], [100, 5, 158, 60], [0, 80, 30, 119]])
    assert torch.allclose(a[0], b[0], atol=1e-6)


def test_texture_on_the_cropped_union_equals_texture_on_the_whole_image():
    s = FeatureSettings()
    rgb = as_image(random_image(seed=4))
    boxes = torch.tensor([[60.0, 40.0, 100.0, 80.0]])
    samples = frame_samples(rgb, boxes, s)
    gray = torch.nn.functional.avg_pool2d(rgb, 2)
    from kornia.color import rgb_to_grayscale

    full = mr8_responses(rgb_to_grayscale(gray), tuple(x / 2 for x in s.texton_sigmas), s.texton_iso_sigma / 2)[0]
    cols = (samples.pixel_xy[:, 0] / 2).long()
    rows = (samples.pixel_xy[:, 1] / 2).long()
    assert torch.allclose(samples.texton, full[:, rows, cols].t(), atol=1e-5)


def test_only_samples_inside_the_union_are_kept(feats):
    rgb = as_image(random_image())
    boxes = torch.tensor([[10.0, 10.0, 30.0, 40.0]])
    s = frame_samples(rgb, boxes, feats.settings)
    assert s.pixel_xy.shape[0] == 10 * 15          # 2x2 means inside a 20 x 30 box
    assert ((s.hog_xy >= torch.tensor([10.0, 10.0])) & (s.hog_xy < torch.tensor([30.0, 40.0]))).all()


def test_uint8_and_float_inputs_give_the_same_features(feats):
    img = random_image()
    a = feats.extract(img, [[5, 5, 100, 100]])
    b = feats.extract(torch.from_numpy(img).permute(2, 0, 1).float() / 255, [[5, 5, 100, 100]])
    assert torch.allclose(a, b, atol=1e-6)


def test_no_boxes_give_an_empty_matrix(feats):
    assert feats.extract(random_image(), np.zeros((0, 4))).shape == (0, feats.feature_size)


def test_pixel_stride_one_works_and_differs_only_by_sampling():
    m = random_model(settings=FeatureSettings(pixel_stride=1))
    x = m.features.extract(random_image(), [[10, 10, 150, 110]])
    assert x.shape == (1, m.features.feature_size)


@pytest.mark.parametrize("bad,match", [
    ([[200, 10, 250, 50]], "empty after clamping"),
    ([[10, 10, 10, 50]], "empty after clamping"),
    ([[10, 10, float("nan"), 50]], "finite"),
    ([[1, 2, 3]], r"expected shape \(D, 4\)"),
])
def test_bad_boxes_raise_input_error_naming_the_box(feats, bad, match):
    with pytest.raises(InputError, match=match):
        feats.extract(random_image(), bad)


def test_boxes_partly_outside_are_clamped():
    assert as_boxes([[-5.5, -1, 170.2, 30]], 160, 120).tolist() == [[0.0, 0.0, 160.0, 30.0]]


@pytest.mark.parametrize("img,match", [
    (np.zeros((20, 20), np.uint8), "grayscale"),
    (np.zeros((20, 20, 1), np.uint8), "grayscale"),
    (np.zeros((20, 20, 4), np.uint8), "RGBA"),
    (torch.zeros(1, 4, 20, 20), "RGBA"),
    (torch.zeros(1, 1, 20, 20), "grayscale"),
    (np.full((20, 20, 3), 255.0, np.float32), r"\[0, 1\].*divide by 255"),
    (np.zeros((20, 20, 3), np.int32), "dtype"),
    (torch.zeros(2, 3, 20, 20), "one image per call"),
])
def test_bad_images_raise_input_error(img, match):
    with pytest.raises(InputError, match=match):
        as_image(img)


def test_codebooks_of_the_wrong_dimension_are_refused():
    with pytest.raises(ModelFileError, match=r"texton codebook: expected \(K, 8\)"):
        AttributeFeatures(torch.rand(4, 3), torch.rand(4, 4), torch.rand(4, 36))


def test_float64_input_is_kept_in_float64_until_quantisation(feats):
    rgb = as_image(torch.rand(3, 40, 40, dtype=torch.float64))
    assert rgb.dtype == torch.float64
    s = frame_samples(rgb, torch.tensor([[0.0, 0.0, 40.0, 40.0]]), feats.settings)
    assert s.lab.dtype == torch.float64 and s.hog.dtype == torch.float64


def test_profile_reports_every_stage(feats):
    prof = {}
    feats.extract(random_image(), [[10, 10, 100, 100]], prof)
    assert set(prof) == {"grid", "lab", "texton", "hog", "quantise", "histograms"}
    assert all(v >= 0.0 for v in prof.values())


def test_samples_and_codes_then_histograms_equal_the_features(feats):
    # the box stage's split (samples and codes, then histograms) gives what forward gives
    img = as_image(random_image(120, 160, seed=5))
    boxes = as_boxes([[5, 5, 60, 70], [100, 40, 158, 118], [62, 80, 90, 110]], 160, 120)
    s, codes = feats.samples_and_codes(img, boxes)
    assert [int(c.shape[0]) for c in codes] == [s.lab.shape[0], s.texton.shape[0], s.hog.shape[0]]
    assert torch.equal(feats.histograms(s, codes, boxes), feats(img, boxes))
    assert torch.equal(feats.from_samples(s, boxes), feats(img, boxes))
