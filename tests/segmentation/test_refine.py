"""Appearance refinement of a first cut (segmentation.refine_* settings): codes, histograms,
the tree-reusing re-cut, and the see-through case it is meant for."""

from __future__ import annotations

import numpy as np
import pytest

from aom_torch.config import SegmentationConfig
from aom_torch.core.errors import ConfigError
from aom_torch.core.types import CameraIntrinsics, Detection, Frame
from aom_torch.core.errors import InputError
from aom_torch.segmentation.graphcut import grid_cut, grid_recut, lattice_recut, mrf_energy
from aom_torch.segmentation.mrf import MRFSegmenter
from aom_torch.segmentation.osh import ObjectScaleHistograms
from aom_torch.segmentation.refine import (_min_positive, appearance_codes, appearance_tlinks, appearance_unary,
                                           ring_pixels)


def test_codes_are_the_joint_colour_and_relative_depth_bins():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    depth = rng.uniform(1.0, 3.0, (30, 40)).astype(np.float32)
    depth[::7, ::5] = 0
    codes, (lo, hi), n = appearance_codes(rgb, depth, 4, 6)
    assert n == 4 ** 3 * 7
    q = np.floor(rgb / 64).astype(int)  # 4 equal levels of 0..255
    valid = depth > 0
    assert (lo, hi) == (float(depth[valid].min()), float(depth[valid].max()))
    d = np.minimum(np.floor((depth - lo) / (hi - lo) * 6), 5).astype(int)
    d[~valid] = 6
    want = ((q[..., 0] * 4 + q[..., 1]) * 4 + q[..., 2]) * 7 + d
    assert np.array_equal(codes, want)


def test_appearance_unary_is_minus_log_of_the_smoothed_label_histograms():
    rng = np.random.default_rng(1)
    codes = rng.integers(0, 10, (12, 15))
    fg = rng.random((12, 15)) < 0.4
    ring = rng.integers(0, 10, 50)
    u = appearance_unary(codes, 10, fg, ring, weight=3.0, ring_weight=2.0, pseudo_count=0.5)
    hf = np.histogram(codes[fg], bins=10, range=(0, 10))[0] + 0.5
    hb = np.histogram(codes[~fg], bins=10, range=(0, 10))[0] + 2.0 * np.histogram(ring, bins=10, range=(0, 10))[0] + 0.5
    np.testing.assert_allclose(u[0], -3.0 * np.log(hf / hf.sum())[codes])
    np.testing.assert_allclose(u[1], -3.0 * np.log(hb / hb.sum())[codes])
    assert appearance_unary(codes, 10, np.zeros_like(fg), None) is None  # nothing to learn from


def test_ring_is_the_band_around_the_box_clipped_to_the_image():
    img = np.arange(20 * 30).reshape(20, 30)
    box = (2, 5, 12, 15)
    ring = ring_pixels(img, box, 4)
    band = np.zeros((20, 30), bool)
    band[1:19, 0:16] = True
    band[5:15, 2:12] = False
    assert sorted(ring.tolist()) == sorted(img[band].tolist())
    assert sorted(ring_pixels(img, box, 4, step=2).tolist()) == sorted(
        set(ring.tolist()) & set(img[1:19:2, 0:16:2].ravel().tolist()) | set(img[5:15:2, 0:2:2].ravel().tolist()))


@pytest.mark.parametrize("seed", range(4))
def test_recut_with_reused_trees_equals_a_fresh_cut_of_the_summed_terms(seed):
    rng = np.random.default_rng(seed)
    h, w = 30, 40
    unary = rng.normal(0, 40, (2, h, w)).cumsum(1).cumsum(2) / 10
    wr, wd = rng.uniform(0, 30, (h, w)), rng.uniform(0, 30, (h, w))
    extra = rng.normal(0, 60, (2, h, w))
    _, state = grid_cut(unary, wr, wd, keep_graph=True)
    got = grid_recut(state, extra)
    fresh = grid_cut(unary + extra, wr, wd)
    e_got, e_fresh = (mrf_energy(m, unary + extra, wr, wd) for m in (got, fresh))
    assert e_got == pytest.approx(e_fresh, rel=1e-9, abs=1e-6)  # both minimal (ties may differ)
    assert (got == fresh).mean() > 0.99


def test_the_tlink_form_of_the_refinement_is_bitwise_the_unary_form():
    rng = np.random.default_rng(8)
    h, w = 30, 40
    codes = rng.integers(0, 64, (h, w))
    fg = rng.random((h, w)) < 0.5
    ring = rng.integers(0, 64, 300)
    u = appearance_unary(codes, 64, fg, ring, weight=600.0, ring_weight=9.0)
    t = appearance_tlinks(codes, 64, fg, ring, weight=600.0, ring_weight=9.0)
    np.testing.assert_array_equal(t, u[1] - u[0])
    assert appearance_tlinks(codes, 64, np.ones_like(fg), None) is None
    unary = rng.normal(0, 40, (2, h, w))
    wr, wd = rng.uniform(0, 30, (h, w)), rng.uniform(0, 30, (h, w))
    _, s1 = grid_cut(unary, wr, wd, keep_graph=True)
    _, s2 = grid_cut(unary, wr, wd, keep_graph=True)
    np.testing.assert_array_equal(grid_recut(s1, u), lattice_recut(s2, t))
    with pytest.raises(InputError, match=r"extra_tlinks must have shape \(30, 40\)"):
        lattice_recut(s2, t[:, :3])


def test_the_depth_range_of_the_codes_skips_missing_negative_and_nan_depth():
    rng = np.random.default_rng(9)
    for _ in range(20):
        d = rng.uniform(0.2, 5.0, (int(rng.integers(1, 30)), int(rng.integers(1, 30)))).astype(np.float32)
        d[rng.random(d.shape) < 0.4] = 0.0
        d[rng.random(d.shape) < 0.05] = -0.0
        d[rng.random(d.shape) < 0.05] = -1.5
        d[rng.random(d.shape) < 0.05] = np.nan
        if not (d > 0).any():
            continue
        assert _min_positive(d) == float(d[d > 0].min())
        if (d[:, ::2] > 0).any():
            assert _min_positive(d[:, ::2]) == float(d[:, ::2][d[:, ::2] > 0].min())
        rgb = rng.integers(0, 256, d.shape + (3,), dtype=np.uint8)
        codes, rng_, n = appearance_codes(rgb, d, 4, 3)
        assert rng_ == (float(d[d > 0].min()), float(d[d > 0].max()))
        assert codes.min() >= 0 and codes.max() < n
        assert (codes[~(d > 0)] % 4 == 3).all()  # the no-depth bin


def see_through_scene():
    """A 'chair' seen from the front: two legs and a seat (red, 1.5 m) in front of a blue wall
    (3 m); the wall between the legs fills the lower middle of the box."""
    h, w = 120, 160
    rng = np.random.default_rng(3)
    rgb = np.empty((h, w, 3), np.uint8)
    rgb[:] = (40, 60, 200)
    rgb = np.clip(rgb + rng.normal(0, 6, rgb.shape), 0, 255).astype(np.uint8)
    depth = (3.0 + rng.normal(0, 0.003, (h, w))).astype(np.float32)
    obj = np.zeros((h, w), bool)
    obj[30:60, 50:110] = True      # seat and back
    obj[60:95, 50:70] = True       # left leg
    obj[60:95, 90:110] = True      # right leg
    rgb[obj] = (200, 40, 40)
    depth[obj] = 1.5
    frame = Frame(rgb, depth, CameraIntrinsics.kinect_default(w, h), np.eye(4), 0.0)
    return frame, obj, (48, 28, 112, 97)


def test_refinement_removes_the_background_seen_between_the_legs():
    frame, truth, box = see_through_scene()
    empty = ObjectScaleHistograms((), np.zeros((0, 2, 4, 4, 4)))
    det = [Detection("chair", box)]
    masks = {it: MRFSegmenter(empty, SegmentationConfig(refine_iterations=it, refine_min_pixels=0), method="gcs").segment(frame, det)[0]
             for it in (0, 1)}
    prec = {it: (m & truth).sum() / max(m.sum(), 1) for it, m in masks.items()}
    rec = {it: (m & truth).sum() / truth.sum() for it, m in masks.items()}
    assert prec[0] < 0.75 and rec[0] < 0.4  # the centred prior alone: a blob with wall, legs lost
    assert prec[1] > 0.9 and rec[1] > 0.98  # refined: legs back, most of the wall between them out
    gap = np.zeros_like(truth)
    gap[60:95, 70:90] = True
    assert (masks[1] & gap).sum() < 0.4 * gap.sum() < (masks[0] & gap).sum()


def test_refinement_settings_are_validated():
    for bad in ({"refine_iterations": -1}, {"refine_weight": -1.0}, {"refine_levels": 0},
                {"refine_depth_bins": 300}, {"refine_ring": -0.5}):
        with pytest.raises(ConfigError, match="segmentation.refine_"):
            MRFSegmenter(ObjectScaleHistograms((), np.zeros((0, 2, 4, 4, 4))), SegmentationConfig(**bad))


def test_boxes_under_refine_min_pixels_get_the_plain_cut():
    frame, truth, box = see_through_scene()
    empty = ObjectScaleHistograms((), np.zeros((0, 2, 4, 4, 4)))
    det = [Detection("chair", box)]
    area = (box[2] - box[0]) * (box[3] - box[1])
    plain = MRFSegmenter(empty, SegmentationConfig(refine_iterations=0), method="gcs").segment(frame, det)[0]
    skipped = MRFSegmenter(empty, SegmentationConfig(refine_iterations=1, refine_min_pixels=area + 1),
                           method="gcs").segment(frame, det)[0]
    refined = MRFSegmenter(empty, SegmentationConfig(refine_iterations=1, refine_min_pixels=area),
                           method="gcs").segment(frame, det)[0]
    assert np.array_equal(plain, skipped) and not np.array_equal(plain, refined)
