"""Alg. 2.2 (offline) and Alg. 5.3 (online, weighted) reconstruction."""

import numpy as np
import pytest

from aom_torch.config import ReconstructionConfig
from aom_torch.core.errors import InputError
from aom_torch.reconstruction.multiview import reconstruct_offline, reconstruct_online
from aom_torch.reconstruction.outliers import statistical_outlier_removal
from aom_torch.reconstruction.voxel import voxel_downsample_weighted


def _view(rng, centre, n=1500, outliers=30, half=False):
    """Points on a 10 cm sphere (one half of it if ``half``) plus sparse background points."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    if half:
        u[:, 0] = np.abs(u[:, 0])
    surf = centre + 0.1 * u + rng.normal(scale=0.001, size=(n, 3))
    return np.concatenate([surf, centre + rng.uniform(-0.6, 0.6, size=(outliers, 3))])


def _sphere_dist(p, centre):
    return np.abs(np.linalg.norm(p - centre, axis=1) - 0.1)


@pytest.mark.parametrize("method", ["mode", "mean"])
def test_offline_reconstruction_removes_the_background_and_voxelises(method):
    rng = np.random.default_rng(0)
    c = np.array([1.0, 2.0, 0.5])
    views = [_view(rng, c) for _ in range(4)]
    cfg = ReconstructionConfig(voxel_size=0.01, outlier_method=method, outlier_std=1.0)
    model = reconstruct_offline(views, cfg)
    assert model.points.shape[1] == 3 and len(model.weights) == len(model.points)
    assert np.percentile(_sphere_dist(model.points, c), 99) < 0.02   # background gone
    vox = np.floor(model.points / 0.01)
    assert len(np.unique(vox, axis=0)) == len(vox)                    # one point per voxel
    assert 0.9 * 4 * 1500 < model.weights.sum() <= 4 * 1530


def test_offline_equals_its_steps():
    rng = np.random.default_rng(1)
    views = [_view(rng, np.zeros(3), n=800) for _ in range(3)]
    cfg = ReconstructionConfig(voxel_size=0.02, outlier_method="mean", outlier_k=20, outlier_std=0.5)
    allp = np.concatenate(views)
    import torch
    keep = statistical_outlier_removal(torch.from_numpy(allp), 20, 0.5).numpy()
    cen, w, _ = voxel_downsample_weighted(allp[keep], 0.02, origin=np.zeros(3))
    model = reconstruct_offline(views, cfg)
    np.testing.assert_allclose(model.points, cen)
    np.testing.assert_allclose(model.weights, w)


def test_online_refits_accumulate_weight_and_keep_what_was_seen_before():
    rng = np.random.default_rng(2)
    c = np.zeros(3)
    cfg = ReconstructionConfig(voxel_size=0.01)
    # first refit: only one half of the object was seen
    pts, w = reconstruct_online(None, None, [_view(rng, c, half=True) for _ in range(3)], cfg)
    assert (pts[:, 0] > -0.01).mean() > 0.97
    first_half = pts[:, 0] > 0.02
    # later observations show the other half only; the first half persists thanks to its weights
    other = [_view(rng, c, half=True) * np.array([-1, 1, 1]) for _ in range(3)]
    pts2, w2 = reconstruct_online(pts, w, other, cfg)
    assert (pts2[:, 0] > 0.02).sum() >= 0.9 * first_half.sum()
    assert (pts2[:, 0] < -0.02).sum() > 0.5 * first_half.sum()
    assert w2.sum() > w.sum()
    assert np.percentile(_sphere_dist(pts2, c), 99) < 0.02


def test_online_first_fit_equals_offline_and_empty_inputs_give_an_empty_model():
    rng = np.random.default_rng(3)
    views = [_view(rng, np.ones(3), n=600) for _ in range(2)]
    cfg = ReconstructionConfig(voxel_size=0.01)
    off = reconstruct_offline(views, cfg)
    on = reconstruct_online(np.zeros((0, 3)), np.zeros(0), views, cfg)
    np.testing.assert_allclose(on[0], off.points)
    np.testing.assert_allclose(on[1], off.weights)
    p, w = reconstruct_online(None, None, [], cfg)
    assert p.shape == (0, 3) and w.shape == (0,)


def test_model_weights_act_as_repeated_points_in_the_statistics():
    rng = np.random.default_rng(4)
    model = rng.normal(scale=0.05, size=(300, 3))
    w = rng.integers(1, 20, size=300).astype(float)
    obs = [rng.normal(scale=0.05, size=(300, 3))]
    cfg = ReconstructionConfig(voxel_size=0.005, outlier_method="mean")
    p1, w1 = reconstruct_online(model, w, obs, cfg)
    p0, w0 = reconstruct_online(model, np.ones(300), obs, cfg)
    assert w1.sum() > w0.sum()  # heavier model points: more weight survives


def test_bad_inputs_raise():
    cfg = ReconstructionConfig()
    with pytest.raises(InputError, match="model weights"):
        reconstruct_online(np.zeros((3, 3)), np.ones(2), [], cfg)
    with pytest.raises(InputError, match="non-finite"):
        reconstruct_online(None, None, [np.array([[0.0, np.nan, 0]])], cfg)
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        reconstruct_offline([np.zeros((4, 2))], cfg)
