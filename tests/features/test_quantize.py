"""Nearest-centre quantisation against a brute-force loop."""

import pytest
import torch

from aom_torch.core.errors import InputError, ModelFileError
from aom_torch.features import Codebook, nearest_centre


def _loop(x, c):
    return torch.tensor([min(range(len(c)), key=lambda k: float(((xi - c[k]) ** 2).sum())) for xi in x])


@pytest.mark.parametrize("n,d,k", [(1, 1, 1), (17, 3, 5), (300, 8, 64), (257, 36, 100)])
def test_nearest_centre_equals_brute_force_loop(n, d, k):
    g = torch.Generator().manual_seed(n + d + k)
    x = torch.randn(n, d, generator=g, dtype=torch.float64)
    c = torch.randn(k, d, generator=g, dtype=torch.float64)
    assert torch.equal(nearest_centre(x, c), _loop(x, c))
    assert torch.equal(nearest_centre(x, c, chunk=7), _loop(x, c))
    assert torch.equal(nearest_centre(x, c, chunk=None), _loop(x, c))


def test_centres_are_their_own_codes_and_module_equals_function():
    c = torch.randn(50, 4)
    cb = Codebook(c)
    assert torch.equal(cb(c), torch.arange(50))
    x = torch.randn(99, 4)
    assert torch.equal(cb(x), nearest_centre(x, c))
    assert (cb.size, cb.dim) == (50, 4)


def test_empty_input_gives_no_codes():
    assert nearest_centre(torch.zeros(0, 3), torch.rand(4, 3)).shape == (0,)


def test_dimension_mismatch_is_a_model_file_error():
    with pytest.raises(ModelFileError, match="3-d centres but the features are 8-d"):
        nearest_centre(torch.rand(5, 8), torch.rand(4, 3))
    with pytest.raises(InputError, match=r"expected shape \(N, D\)"):
        nearest_centre(torch.rand(5), torch.rand(4, 3))
