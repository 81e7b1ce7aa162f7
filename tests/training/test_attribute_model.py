"""Batched L1-logistic regression (Lightning) against scikit-learn's liblinear on the same features."""

import numpy as np
import pytest
import torch

from training.attribute_data import AttributeFeatureSet, FeatureSetDataModule
from training.attributes import evaluate, fit_attributes


def _histogram_features(n=600, k=4, seed=0):
    """21 normalised histograms per sample whose bins depend on k latent attributes."""
    g = torch.Generator().manual_seed(seed)
    z = (torch.rand(n, k, generator=g) < 0.35).float()
    blocks = []
    for size in [12] * 7 + [20] * 7 + [30] * 7:
        topics = torch.rand(k + 1, size, generator=g) ** 6
        mix = torch.cat([z, torch.ones(n, 1)], 1) @ topics + 1e-3
        counts = torch.distributions.Multinomial(40, probs=mix / mix.sum(1, keepdim=True)).sample()
        blocks.append(counts / counts.sum(1, keepdim=True))
    x = torch.cat(blocks, 1)
    flip = torch.rand(n, k, generator=g) < 0.08
    y = torch.where(flip, 1 - z, z)
    return AttributeFeatureSet(x, y, torch.ones_like(y, dtype=torch.bool), torch.arange(n), tuple(f"a{i}" for i in range(k)))


def test_auc_matches_liblinear_within_0_01_and_weights_are_truly_sparse():
    from sklearn.linear_model import LogisticRegression
    from sklearn.metrics import roc_auc_score

    data = _histogram_features(500, 3)
    dm = FeatureSetDataModule(data, val_fraction=0.3, seed=1, steps_per_epoch=50)
    dm.setup("fit")
    c = 0.5
    lam = 1.0 / (c * len(dm.train_set))
    res = fit_attributes(dm, l1_strength=lam, max_steps=3000, tol=1e-7)
    ours = evaluate(res.module, dm.val_set).numpy()
    nz = (res.module.weight != 0).float().mean().item()
    assert 0 < nz < 0.5
    for k in range(data.labels.shape[1]):
        # liblinear penalises the intercept unless it is scaled up; ours leaves the bias unpenalised,
        # so a large intercept_scaling makes both solve the same problem (eq. 4.2).
        clf = LogisticRegression(C=c, l1_ratio=1.0, solver="liblinear", intercept_scaling=100.0, tol=1e-8,
                                 max_iter=10000)
        clf.fit(dm.train_set.features.double().numpy(), dm.train_set.labels[:, k].numpy())
        ref = roc_auc_score(dm.val_set.labels[:, k].numpy(), clf.decision_function(dm.val_set.features.double().numpy()))
        assert abs(ours[k] - ref) < 0.01


def test_masked_labels_and_attributes_without_support_are_left_untrained():
    data = _histogram_features(200, 3)
    data.known[:, 2] = False                 # no labels at all
    data.labels[:, 1] = 1.0                  # only positives
    dm = FeatureSetDataModule(data, val_fraction=0.0, steps_per_epoch=20)
    res = fit_attributes(dm, l1_strength=1e-3, max_steps=200)
    assert res.module.trained.tolist() == [True, False, False]
    assert bool((res.module.weight[1:] == 0).all())


def test_fast_dev_run_smoke():
    dm = FeatureSetDataModule(_histogram_features(100, 2), steps_per_epoch=5)
    res = fit_attributes(dm, fast_dev_run=True)
    assert res.module.weight.shape == (2, dm.train_set.features.shape[1])


def test_feature_sets_round_trip_through_safetensors(tmp_path):
    data = _histogram_features(50, 2)
    data.save(tmp_path / "f.safetensors")
    back = AttributeFeatureSet.load(tmp_path / "f.safetensors")
    assert back.names == data.names and torch.equal(back.features, data.features)
    assert torch.equal(back.known, data.known)
