"""Per-view depth smoothing (aom_torch.reconstruction.depth_smoothing) against a per-pixel
reference loop and on analytic surfaces with sensor-like noise."""

import numpy as np
import pytest

from aom_torch.reconstruction.depth_smoothing import scaled_radius, smooth_view_depth


def _reference(depth, mask, r, rel):
    """The definition, pixel by pixel."""
    h, w = depth.shape
    out = depth.astype(np.float64).copy()
    valid = mask & np.isfinite(depth) & (depth > 0)
    for y in range(h):
        for x in range(w):
            if not valid[y, x]:
                continue
            vals = [depth[j, i] for j in range(max(0, y - r), min(h, y + r + 1))
                    for i in range(max(0, x - r), min(w, x + r + 1))
                    if valid[j, i] and abs(depth[j, i] - depth[y, x]) <= rel * depth[y, x]]
            out[y, x] = np.mean(vals)
    return out


@pytest.mark.parametrize("r,rel", [(1, 0.03), (2, 0.05), (3, 0.5)])
def test_equals_the_per_pixel_definition(r, rel):
    rng = np.random.default_rng(r)
    depth = rng.uniform(1.0, 1.3, (23, 31))
    depth[rng.random(depth.shape) < 0.1] = 0.0                  # holes
    depth[3, 4] = np.nan
    mask = rng.random(depth.shape) < 0.7
    got = smooth_view_depth(depth, mask, r, rel)
    want = _reference(np.nan_to_num(depth, nan=0.0), mask, r, rel)
    ok = ~np.isnan(depth)
    np.testing.assert_allclose(got[ok], want[ok], rtol=0, atol=1e-12)
    assert np.isnan(got[3, 4])                                   # no depth stays no depth
    assert np.array_equal(got[~mask & ok], depth[~mask & ok])    # outside the view: untouched
    assert np.array_equal(got[depth == 0], depth[depth == 0])


def test_a_noisy_slanted_plane_comes_back_close_to_the_plane():
    # a plane receding from 2 m to 3 m across the image, noise sigma 1 cm and 2 cm disparity-like steps
    rng = np.random.default_rng(0)
    h, w = 120, 160
    true = 2.0 + np.linspace(0, 1, w)[None, :] * np.ones((h, 1))
    noisy = np.round((true + rng.normal(0, 0.01, true.shape)) / 0.02) * 0.02
    mask = np.ones((h, w), bool)
    smooth = smooth_view_depth(noisy, mask, 2, 0.03)
    inner = (slice(2, -2), slice(2, -2))                         # the plane's border sees half a window
    rms_raw = np.sqrt(np.mean((noisy - true)[inner] ** 2))
    rms = np.sqrt(np.mean((smooth - true)[inner] ** 2))
    assert rms < 0.45 * rms_raw, (rms, rms_raw)


def test_an_edge_inside_the_view_stays_sharp():
    # a chair's back at 1.5 m in front of its seat at 1.8 m, both in the mask: no point in between
    depth = np.full((40, 40), 1.8)
    depth[:, :17] = 1.5
    depth += np.random.default_rng(1).normal(0, 0.003, depth.shape)
    out = smooth_view_depth(depth, np.ones(depth.shape, bool), 2, 0.03)
    assert np.all((np.abs(out - 1.5) < 0.02) | (np.abs(out - 1.8) < 0.02))
    assert np.abs(out[:, :17] - 1.5).max() < 0.02 and np.abs(out[:, 17:] - 1.8).max() < 0.02


def test_off_and_bad_input():
    d = np.ones((5, 6), np.float32)
    m = np.ones((5, 6), bool)
    out = smooth_view_depth(d, m, 0)
    assert out is not d and np.array_equal(out, d) and out.dtype == np.float32
    assert np.array_equal(smooth_view_depth(d, np.zeros_like(m), 2), d)
    with pytest.raises(ValueError, match="one"):
        smooth_view_depth(d, m[:, :5], 1)
    assert scaled_radius(2, 640) == 2 and scaled_radius(2, 320) == 1 and scaled_radius(2, 1280) == 4
    assert scaled_radius(0, 640) == 0


def test_lift_observation_lifts_the_smoothed_depth():
    from aom_torch.config import Config, config_from_dict
    from aom_torch.core.types import CameraIntrinsics, Detection, Frame
    from aom_torch.mapping.pipeline import lift_observation

    h, w, f = 240, 320, 262.5
    rng = np.random.default_rng(2)
    # a wall 2.5 m ahead, seen by a camera whose optical axis is the world's x axis
    depth = (2.5 + rng.normal(0, 0.012, (h, w))).astype(np.float32)
    T = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 1.5], [0, 0, 0, 1]], dtype=float)
    frame = Frame(np.zeros((h, w, 3), np.uint8), depth, CameraIntrinsics(f, f, 159.5, 119.5, w, h), T, 0.0)
    box = (100, 60, 220, 180)
    mask = np.zeros((h, w), bool)
    mask[60:180, 100:220] = True
    raw_cfg = config_from_dict({"mapping": {"view_voxel": 0}})
    smooth_cfg = config_from_dict({"mapping": {"view_depth_smoothing": 2, "view_voxel": 0}})
    assert Config().mapping.view_depth_smoothing == 0          # off by default: maps as before
    raw = lift_observation(frame, Detection("tvmonitor", box), mask, 10, cfg=raw_cfg)
    smooth = lift_observation(frame, Detection("tvmonitor", box), mask, 10, cfg=smooth_cfg)
    spread_raw = np.std(raw.points[:, 0] - 2.5)
    spread = np.std(smooth.points[:, 0] - 2.5)
    assert spread < 0.5 * spread_raw, (spread, spread_raw)
    assert len(smooth.points) == len(raw.points)
