"""Kinect depth model: axial noise statistics, dropouts at edges and on glass, projector shadow."""

import numpy as np
import pytest

from aom_torch.sim.noise import DepthNoiseConfig, axial_sigma, kinect_depth, quantisation_step
from aom_torch.sim.render import projector_shadow


def _wall(z, shape=(240, 320)):
    return np.full(shape, z, np.float32), np.ones(shape, np.float32)


@pytest.mark.parametrize("z", [1.0, 3.0])
def test_axial_noise_on_a_flat_wall_matches_nguyen_sigma(z):
    d, c = _wall(z)
    out = kinect_depth(d, c, np.random.default_rng(0))
    v = out[out > 0]
    assert len(v) > 0.95 * d.size
    # sigma(z) = 0.0012 + 0.0019 (z - 0.4)^2 (Nguyen et al. 2012); total std incl. quantisation
    assert v.std() == pytest.approx(axial_sigma(z), rel=0.15)
    assert abs(v.mean() - z) < 0.2 * axial_sigma(z) + quantisation_step(z)


def test_sigma_formula_and_quantisation_step_have_their_published_values():
    assert float(axial_sigma(1.0)) == pytest.approx(0.0012 + 0.0019 * 0.36)
    assert float(axial_sigma(3.0)) == pytest.approx(0.0012 + 0.0019 * 6.76)
    assert float(axial_sigma(2.0, np.radians(60))) > float(axial_sigma(2.0))
    assert float(quantisation_step(1.0)) == pytest.approx(1 / (8 * 580 * 0.075))


def test_depth_values_are_quantised_in_disparity():
    d, c = _wall(2.0, (60, 80))
    out = kinect_depth(d, c, np.random.default_rng(1), DepthNoiseConfig(lateral=False))
    disp = 580 * 0.075 / out[out > 0] / 0.125
    assert np.abs(disp - np.rint(disp)).max() < 1e-3


def test_range_limits_drop_near_and_far_depth():
    d = np.concatenate([np.full((20, 40), 0.3), np.full((20, 40), 2.0), np.full((20, 40), 6.0)]).astype(np.float32)
    out = kinect_depth(d, np.ones_like(d), np.random.default_rng(2))
    assert (out[:20] == 0).all() and (out[40:] == 0).all() and (out[20:40] > 0).mean() > 0.9
    cfg = DepthNoiseConfig(z_max=8.0)
    assert (kinect_depth(d, np.ones_like(d), np.random.default_rng(2), cfg)[40:] > 0).mean() > 0.9


def test_dropouts_concentrate_at_depth_edges():
    h, w = 240, 320
    d = np.full((h, w), 3.0, np.float32)
    d[:, 160:] = 1.2
    out = kinect_depth(d, np.ones_like(d), np.random.default_rng(3), DepthNoiseConfig(shadow=False))
    band = (out[:, 158:162] == 0).mean()
    far = (out[:, :120] == 0).mean()
    assert band > 0.2 and far < 0.01


def test_glass_is_seen_through_or_missing():
    h, w = 120, 160
    d = np.full((h, w), 1.0, np.float32)
    behind = np.full((h, w), 2.5, np.float32)
    clear = np.zeros((h, w), bool)
    clear[30:90, 40:120] = True
    out = kinect_depth(d, np.full((h, w), 0.7, np.float32), np.random.default_rng(4), clear=clear,
                       depth_behind=np.where(clear, behind, 0))
    g = out[clear]
    through = np.abs(g - 2.5) < 0.2
    missing = g == 0
    assert (through | missing).mean() > 0.99
    assert 0.2 < through.mean() < 0.8 and missing.mean() > 0.2
    assert (out[~clear] > 0).mean() > 0.9


def test_grazing_surfaces_lose_depth():
    d = np.full((100, 100), 2.0, np.float32)
    cos = np.full_like(d, np.cos(np.radians(89.5)))
    assert (kinect_depth(d, cos, np.random.default_rng(5)) == 0).mean() > 0.95


def test_projector_shadow_is_a_band_left_of_a_foreground_object_of_the_disparity_width():
    z = np.full((10, 200), 3.0, np.float32)
    z[:, 100:140] = 1.0
    fb = 525 * 0.075
    sh = projector_shadow(z, fb)
    width = fb * (1 / 1.0 - 1 / 3.0)
    cols = np.flatnonzero(sh[5])
    assert cols.max() == 99 and abs(len(cols) - width) <= 1.5
    assert not sh[:, 100:].any()


def test_noise_off_returns_the_clean_depth_inside_the_range():
    d = np.random.default_rng(0).uniform(0.2, 6.0, (50, 50)).astype(np.float32)
    out = kinect_depth(d, np.ones_like(d), np.random.default_rng(0), DepthNoiseConfig(enabled=False))
    keep = (d >= 0.5) & (d <= 4.5)
    assert np.array_equal(out[keep], d[keep]) and (out[~keep] == 0).all()
