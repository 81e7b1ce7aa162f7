"""The compiled kernels of the segmenter's CPU path (``segmentation/_fast.py``, numba) against the
numpy code they replace, bit for bit: the t- and n-links of a box, the appearance codes, their
histograms and the ring's, the lattice's node pairs and the object's points; then whole frames.
The numpy code runs where numba is off (``AOM_NUMBA=0``) and is the reference here."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from aom_torch.config import SegmentationConfig
from aom_torch.core import geometry
from aom_torch.core.jit import both_paths
from aom_torch.core.types import CameraIntrinsics, Detection, Frame
from aom_torch.segmentation import _fast, refine
from aom_torch.segmentation.cpu_terms import BoxTerms
from aom_torch.segmentation.mrf import MRFSegmenter
from aom_torch.segmentation.osh import ObjectScaleHistograms

pytestmark = pytest.mark.skipif(not _fast.AVAILABLE, reason="numba not installed (pip install aom-torch[fast])")

K = (525.0, 530.0, 319.5, 239.5)
WEIGHTS = dict(alpha=500.0, beta=0.5, gamma=2000.0, kappa=250.0, hsv_scale=255.0, xyz_floor=1e-3,
               colour_floor=1.0, empty_bin_probability=1e-6)
#: colours with ties between the largest channels, greys (no chroma), black and white
PALETTE = np.array([[0, 0, 0], [255, 255, 255], [128, 128, 128], [200, 200, 10], [10, 200, 200], [200, 10, 200],
                    [255, 0, 0], [0, 255, 0], [0, 0, 255], [7, 7, 8], [250, 251, 250], [90, 30, 90]], np.uint8)


def _same(a, b):
    """Bitwise equality of arrays (or tuples of them), NaN included."""
    if isinstance(a, tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype
    if a.dtype.kind == "f":
        a, b = a.view(f"u{a.itemsize}"), b.view(f"u{b.itemsize}")
    np.testing.assert_array_equal(a, b)


def _image(rng, h=48, w=64, bad_depth=True):
    """rgb with random and palette pixels; depth with holes and, optionally, NaN, inf and < 0."""
    rgb = rng.integers(0, 256, (h, w, 3)).astype(np.uint8)
    pick = rng.random((h, w)) < 0.3
    rgb[pick] = PALETTE[rng.integers(0, len(PALETTE), int(pick.sum()))]
    depth = (0.3 + 5 * rng.random((h, w))).astype(np.float32)
    depth[rng.random((h, w)) < 0.15] = 0.0
    depth[:3, :5] = 2.0  # a flat patch: equal depth (and a zero xyz distance) across edges
    rgb[:3, :5] = rgb[0, 0]
    if bad_depth:
        depth[rng.random((h, w)) < 0.03] = np.nan
        depth[rng.random((h, w)) < 0.02] = np.inf
        depth[rng.random((h, w)) < 0.02] = -1.0
        depth[rng.random((h, w)) < 0.02] = -0.0
    return rgb, depth


def _tables(rng, ncls=2, bins=9):
    t3 = (rng.random((ncls, 2, bins ** 3)) * 12).astype(np.float32)
    t2 = (rng.random((ncls, 2, bins ** 2)) * 12).astype(np.float32)
    return t3, t2


BOXES = [(0, 0, 64, 48), (10, 5, 40, 30), (63, 47, 64, 48), (0, 20, 1, 30), (5, 47, 60, 48), (30, 0, 31, 1),
         (60, 40, 64, 48)]


@pytest.mark.parametrize("method", ["hcs", "hc", "hs", "gcs"])
@pytest.mark.parametrize("bad_depth", [False, True])
def test_box_terms_equal_the_numpy_terms(method, bad_depth):
    rng = np.random.default_rng(1)
    t3, t2 = _tables(rng)
    bt = BoxTerms(method, t3, t2, 3.0, **WEIGHTS)
    rgb, depth = _image(rng, bad_depth=bad_depth)
    for x0, y0, x1, y1 in BOXES:
        for ci in (-1, 0, 1):
            box = (x0, y0, x1, y1)
            fast, slow = both_paths(lambda: bt.terms(rgb[y0:y1, x0:x1], depth[y0:y1, x0:x1], box, ci, K,
                                                     (64, 48)), _fast)
            _same(fast, slow)


@pytest.mark.parametrize("weights", [dict(gamma=0.0), dict(beta=0.0), dict(gamma=0.0, beta=0.0),
                                     dict(colour_floor=0.0, xyz_floor=0.0), dict(hsv_scale=1.0, kappa=0.0)])
def test_terms_with_a_term_switched_off_or_no_floors(weights):
    rng = np.random.default_rng(2)
    t3, t2 = _tables(rng)
    bt = BoxTerms("hcs", t3, t2, 3.0, **{**WEIGHTS, **weights})
    rgb, depth = _image(rng)
    fast, slow = both_paths(lambda: bt.terms(rgb[4:40, 3:50], depth[4:40, 3:50], (3, 4, 50, 40), 1, K,
                                             (64, 48)), _fast)
    _same(fast, slow)


def test_terms_of_contiguous_and_float64_crops(monkeypatch):
    rng = np.random.default_rng(3)
    t3, t2 = _tables(rng)
    bt = BoxTerms("hcs", t3, t2, 3.0, **WEIGHTS)
    rgb, depth = _image(rng, 20, 30)
    for d in (depth, depth.astype(np.float64), np.asfortranarray(depth)):
        fast, slow = both_paths(lambda: bt.terms(np.ascontiguousarray(rgb), d, (0, 0, 30, 20), 0, K,
                                                 (640, 480)), _fast)
        _same(fast, slow)
    # the two pieces on their own, valid given or left to them
    dz = np.where(np.isfinite(depth) & (depth > 0), depth, np.float32(0.0))
    for valid in (None, dz > 0):
        _same(*both_paths(lambda: bt.osh_tlinks(dz, valid, 1, (640, 480)), _fast))
        _same(*both_paths(lambda: bt.nlinks(rgb, dz, valid, 7, 9, K), _fast))


@pytest.mark.parametrize("levels,depth_bins", [(8, 4), (1, 4), (256, 3), (8, 0), (5, 1)])
def test_appearance_codes_equal_the_numpy_codes(levels, depth_bins):
    rng = np.random.default_rng(4)
    rgb, depth = _image(rng)
    for x0, y0, x1, y1 in BOXES:
        crop, d = rgb[y0:y1, x0:x1], depth[y0:y1, x0:x1]
        for rng_ in (None, (1.0, 2.5), (0.0, 0.0), (3.0, 1.0)):
            _same(*both_paths(lambda: refine.appearance_codes(crop, d, levels, depth_bins, rng_)[0], _fast))
            f, s = both_paths(lambda: refine.appearance_codes(crop, d, levels, depth_bins, rng_)[1:], _fast)
            assert f == s
    for d in (np.zeros((5, 6), np.float32), np.full((5, 6), np.nan, np.float32), np.full((5, 6), -2, np.float32),
              np.full((5, 6), np.inf, np.float32)):
        f, s = both_paths(lambda: refine.appearance_codes(rgb[:5, :6], d, levels, depth_bins), _fast)
        _same(f[0], s[0])
        assert f[1:] == s[1:]


def test_ring_histogram_counts_the_codes_of_the_ring_pixels(monkeypatch):
    rng = np.random.default_rng(5)
    rgb, depth = _image(rng)
    for box in BOXES + [(20, 10, 30, 20)]:
        for margin in (0, 1, 3, 7, 100):
            for step in (1, 2, 3, 5):
                for levels, bins in ((8, 4), (4, 0)):
                    f, s = both_paths(lambda: refine.ring_histogram(rgb, depth, box, margin, step, levels,
                                                                    bins, (0.5, 4.0)), _fast)
                    _same(f, s)
                    codes, _, n = refine.appearance_codes(refine.ring_pixels(rgb, box, margin, step),
                                                          refine.ring_pixels(depth, box, margin, step), levels, bins,
                                                          (0.5, 4.0))
                    _same(f, np.bincount(codes.reshape(-1), minlength=n))


def test_refinement_tlinks_with_the_ring_histogram_equal_those_with_the_ring_codes():
    rng = np.random.default_rng(6)
    rgb, depth = _image(rng)
    box = (10, 8, 50, 40)
    codes, drange, n = refine.appearance_codes(rgb[8:40, 10:50], depth[8:40, 10:50], 8, 4)
    fg = rng.random(codes.shape) < 0.4
    ring, _, _ = refine.appearance_codes(refine.ring_pixels(rgb, box, 20, 2), refine.ring_pixels(depth, box, 20, 2),
                                         8, 4, drange)
    counts = refine.ring_histogram(rgb, depth, box, 20, 2, 8, 4, drange)
    for f in (fg, np.zeros_like(fg), np.ones_like(fg)):
        want = both_paths(lambda: refine.appearance_tlinks(codes, n, f, ring, 600.0, 4.0), _fast)
        got = both_paths(lambda: refine.appearance_tlinks(codes, n, f, None, 600.0, 4.0, ring_counts=counts), _fast)
        for x in want[1:] + got:
            if want[0] is None:
                assert x is None
            else:
                _same(x, want[0])
    assert refine.appearance_tlinks(codes, n, np.zeros_like(fg), None, 600.0, 4.0) is None  # no ring: no background
    _same(*both_paths(lambda: refine.appearance_unary(codes, n, fg, ring, 600.0, 4.0), _fast))


def test_object_points_equal_the_numpy_points(monkeypatch):
    rng = np.random.default_rng(7)
    _, depth = _image(rng, 48, 64)
    k = CameraIntrinsics(60.0, 61.0, 31.5, 23.5, 64, 48)
    pose = np.eye(4)
    pose[:3, 3] = (1.0, -2.0, 0.5)
    seg = MRFSegmenter(ObjectScaleHistograms((), np.zeros((0, 2, 2, 2, 2))), method="gcs")
    for T in (pose, None):
        frame = Frame(np.zeros((48, 64, 3), np.uint8), depth, k, T, 0.0)
        for box in BOXES:
            x0, y0, x1, y1 = box
            for p in (0.0, 0.5, 1.0):
                mask = np.zeros((48, 64), bool)
                mask[y0:y1, x0:x1] = rng.random((y1 - y0, x1 - x0)) < p
                det = Detection("chair", box)
                f = seg._finish(frame, det, box, mask, "ok")        # backproject's compiled kernel
                monkeypatch.setattr(geometry, "AVAILABLE", False)
                s = seg._finish(frame, det, box, mask, "ok")        # the crop in numpy
                monkeypatch.setattr(geometry, "AVAILABLE", True)
                _same((f.points_cam, f.pixel_indices), (s.points_cam, s.pixel_indices))
                if T is None:
                    assert f.points_world is None and s.points_world is None
                else:
                    _same(f.points_world, s.points_world)


@pytest.mark.parametrize("method", ["hcs", "hs", "gcs"])
@pytest.mark.parametrize("refine_iterations", [0, 1, 2])
def test_segmenter_gives_the_results_of_the_numpy_code(scene_maker, tiny_osh, method,
                                                       refine_iterations):
    rng = np.random.default_rng(8)
    seg = MRFSegmenter(tiny_osh, SegmentationConfig(refine_iterations=refine_iterations, refine_min_pixels=0),
                       method=method)
    for occluder in (False, True):
        s = scene_maker(rng, occluder=occluder)
        dets = [Detection("chair", s.box), Detection("chair", (5, 5, 40, 30)), Detection("sofa", (90, 50, 170, 130)),
                Detection("chair", (0, 0, 1, 1)), Detection("chair", (0, 0, 160, 120))]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # no OSH for sofas: the Gaussian prior, with a warning
            fast, slow = both_paths(lambda: seg.segment_frame(s.frame, dets), _fast)
        assert [r.status for r in fast] == [r.status for r in slow]
        for a, b in zip(fast, slow):
            assert a.box == b.box
            _same((a.mask, a.points_cam, a.pixel_indices, a.points_world),
                  (b.mask, b.points_cam, b.pixel_indices, b.points_world))


def test_the_depth_checks_of_the_kernels():
    _fast._compile()
    for values, bad in (([1.0, 2.0], False), ([1.0, 0.0, -0.0], False), ([1.0, np.nan], True), ([np.inf], True),
                        ([-1e-30, 1.0], True), ([np.float32(3e38)], False)):
        d = np.array([values], np.float32)
        assert _fast._needs_sanitising(d) == bad
    for values, want in (([0.0, 2.0, 0.5, np.nan, -3.0, np.inf], (0.5, np.inf)), ([0.0, -0.0, np.nan], None),
                         ([1e-45, 7.0, -np.inf], (1e-45, 7.0))):
        lo, hi = _fast._depth_range(np.array([values], np.float32).view(np.int32))
        if want is None:
            assert hi == 0
        else:
            got = (np.array(lo, np.int32).view(np.float32), np.array(hi, np.int32).view(np.float32))
            assert got == (np.float32(want[0]), np.float32(want[1]))


def test_warm_up_compiles_the_kernels_of_the_segmenters_path():
    _fast.warm_up()
    assert vars(_fast).get("_jit_compiled")
    for name in ("_hue_cone", "_nlinks", "_osh_tlinks", "_codes", "_label_counts", "_ring_counts"):
        assert getattr(_fast, name).signatures, name  # compiled, not Python
