"""FISTA with soft-thresholding, and the batched ROC-AUC against scikit-learn."""

import numpy as np
import pytest
import torch

from training.metrics import roc_auc
from training.prox import ProximalFISTA, soft_threshold


def test_soft_threshold_is_the_prox_of_the_l1_norm():
    x = torch.linspace(-3, 3, 61, dtype=torch.float64)
    grid = torch.linspace(-4, 4, 8001, dtype=torch.float64)
    brute = grid[((grid[None] - x[:, None]) ** 2 / 2 + 0.7 * grid.abs()[None]).argmin(1)]
    assert torch.allclose(soft_threshold(x, 0.7), brute, atol=1e-3)


def test_fista_solves_a_lasso_per_row_to_its_kkt_conditions():
    g = torch.Generator().manual_seed(0)
    a = torch.randn(40, 10, generator=g, dtype=torch.float64)
    b = torch.randn(3, 40, generator=g, dtype=torch.float64)
    lam = torch.tensor([[0.5], [2.0], [8.0]], dtype=torch.float64)
    w = torch.nn.Parameter(torch.zeros(3, 10, dtype=torch.float64), requires_grad=False)
    step = 1.0 / float(torch.linalg.matrix_norm(a, 2) ** 2)
    opt = ProximalFISTA([{"params": [w], "lr": step, "l1": lam}])
    for _ in range(3000):
        w.grad = (w @ a.t() - b) @ a
        opt.step()
    opt.finalize()
    grad = (w @ a.t() - b) @ a
    nz = w != 0
    assert torch.allclose(grad[nz], -(lam.expand_as(w) * torch.sign(w))[nz], atol=1e-6)
    assert bool((grad[~nz].abs() <= lam.expand_as(w)[~nz] + 1e-6).all())
    assert int(nz[2].sum()) < int(nz[0].sum())          # stronger penalty, sparser row


@pytest.mark.parametrize("seed", range(4))
def test_auc_equals_scikit_learn_with_ties_and_masks(seed):
    from sklearn.metrics import roc_auc_score

    g = torch.Generator().manual_seed(seed)
    s = torch.randint(0, 6, (200, 3), generator=g).double()           # many ties
    y = (torch.rand(200, 3, generator=g) < 0.4).long()
    known = torch.rand(200, 3, generator=g) < 0.8
    got = roc_auc(s, y, known)
    for k in range(3):
        m = known[:, k].numpy()
        assert abs(float(got[k]) - roc_auc_score(y[m, k].numpy(), s[m, k].numpy())) < 1e-12


def test_auc_is_nan_without_both_classes():
    assert np.isnan(roc_auc(torch.rand(5, 1), torch.ones(5, 1))[0])
