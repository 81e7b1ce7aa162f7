"""LAB colour features against scikit-image's rgb2lab."""

import numpy as np
import pytest
import torch
from skimage.color import rgb2lab

from aom_torch.features import LabPixels, lab_image, lab_pixels
from aom_torch.core.errors import InputError


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_lab_matches_skimage_rgb2lab_within_1e_3(dtype):
    rng = np.random.default_rng(1)
    img = rng.random((31, 47, 3))
    ref = rgb2lab(img)
    got = lab_image(torch.from_numpy(img).to(dtype).permute(2, 0, 1)[None])[0].permute(1, 2, 0).double().numpy()
    assert np.abs(got - ref).max() < 1e-3


def test_lab_of_pixel_rows_equals_lab_of_the_image():
    img = torch.rand(1, 3, 5, 6)
    rows = img.reshape(3, -1).t()
    assert torch.allclose(lab_pixels(rows), lab_image(img).reshape(3, -1).t(), atol=1e-5)


def test_lab_of_primaries_matches_known_values():
    # CIE LAB (D65) of sRGB white, black, red
    got = lab_pixels(torch.tensor([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], dtype=torch.float64))
    ref = torch.tensor([[100.0, 0.0, 0.0], [0.0, 0.0, 0.0], [53.24, 80.09, 67.20]], dtype=torch.float64)
    assert torch.allclose(got, ref, atol=0.02)


def test_module_equals_function():
    x = torch.rand(10, 3)
    assert torch.equal(LabPixels()(x), lab_pixels(x))


def test_lab_rejects_rows_without_three_channels():
    with pytest.raises(InputError, match=r"expected shape \(N, 3\)"):
        lab_pixels(torch.rand(4, 4))
