"""The numpy terms of the CPU fast path (``cpu_terms.BoxTerms``) against eqs. 2.3-2.6 written out
as loops (Python's ``colorsys`` for HSV), against the tensor path, and the masks they give."""

from __future__ import annotations

import colorsys
import math
import warnings

import numpy as np
import pytest
import torch

from aom_torch.config import SegmentationConfig
from aom_torch.core.errors import InputError
from aom_torch.core.types import CameraIntrinsics, Detection, Frame
from aom_torch.segmentation.cpu_terms import BoxTerms
from aom_torch.segmentation.graphcut import grid_cut, lattice_cut
from aom_torch.segmentation.mrf import MRFSegmenter
from aom_torch.segmentation.potentials import mrf_potentials

K = (525.0, 530.0, 319.5, 239.5)
IMAGE = (640, 480)
WEIGHTS = dict(alpha=500.0, beta=0.5, gamma=2000.0, kappa=250.0, hsv_scale=255.0, xyz_floor=1e-3,
               colour_floor=1.0, empty_bin_probability=1e-6)


def _tables(rng, ncls=2, bins=9):
    t3 = (rng.random((ncls, 2, bins ** 3)) * 12).astype(np.float32)
    t2 = (rng.random((ncls, 2, bins ** 2)) * 12).astype(np.float32)
    return t3, t2


def _box(rng, h, w, holes=0.2):
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    rgb[0, 1:] = rgb[0, 0]  # equal colours: the colour floor
    rgb[-1, -1] = (128, 128, 128)  # grey: hue 0
    depth = rng.uniform(0.5, 4.0, (h, w)).astype(np.float32)
    depth[rng.random((h, w)) < holes] = 0
    return rgb, depth


def _loop_terms(rgb, depth, box, ci, t3, t2, bins, scale_max, w8, k=K, image=IMAGE):
    """Eqs. 2.1 and 2.3-2.6, one pixel / edge at a time in float64: t-links ``cost(bg) - cost(fg)``
    and the right / lower edge weights in the order of ``lattice_edges``."""
    h, w = depth.shape
    fx, fy, cx, cy = k
    diag = math.hypot(w, h) / math.hypot(*image)
    tl = np.zeros((h, w))
    for r in range(h):
        for c in range(w):
            iu = min(int(math.floor((c + 0.5) / w * bins)), bins - 1)
            iv = min(int(math.floor((r + 0.5) / h * bins)), bins - 1)
            if depth[r, c] > 0:
                idd = min(int(math.floor(depth[r, c] * diag / scale_max * bins)), bins - 1)
                fg, bg = (t3[ci, lab, (iu * bins + iv) * bins + idd] for lab in (0, 1))
            else:
                fg, bg = (t2[ci, lab, iu * bins + iv] for lab in (0, 1))
            tl[r, c] = w8["alpha"] * (float(bg) - float(fg))

    def hsv(r, c):
        hh, s, v = colorsys.rgb_to_hsv(*(rgb[r, c] / 255.0))
        return 2 * math.pi * hh, s * 255.0, v * 255.0

    def point(r, c):
        z = float(depth[r, c])
        return np.array([(box[0] + c - cx) * z / fx, (box[1] + r - cy) * z / fy, z])

    def weight(a, b):
        (ha, sa, va), (hb, sb, vb) = hsv(*a), hsv(*b)
        dc = math.sqrt(max(sa * sa + sb * sb - 2 * sa * sb * math.cos(ha - hb) + (va - vb) ** 2, 0.0))
        e = w8["kappa"] + w8["gamma"] / max(dc, w8["colour_floor"])
        if depth[a] > 0 and depth[b] > 0:
            e += w8["beta"] / max(float(np.linalg.norm(point(*a) - point(*b))), w8["xyz_floor"])
        return e

    right = [weight((r, c), (r, c + 1)) for r in range(h) for c in range(w - 1)]
    down = [weight((r, c), (r + 1, c)) for r in range(h - 1) for c in range(w)]
    return tl, np.array(right + down)


@pytest.mark.parametrize("seed", range(5))
def test_terms_equal_the_equations_written_out_as_loops(seed):
    rng = np.random.default_rng(seed)
    bins = 9
    t3, t2 = _tables(rng, bins=bins)
    h, w = int(rng.integers(2, 13)), int(rng.integers(2, 13))
    rgb, depth = _box(rng, h, w)
    box = (int(rng.integers(0, 600)), int(rng.integers(0, 440)))
    box = box + (box[0] + w, box[1] + h)
    ci = int(rng.integers(0, 2))
    bt = BoxTerms("hcs", t3, t2, 3.0, **WEIGHTS)
    tl, nl = bt.terms(rgb, depth, box, ci, K, IMAGE)
    rtl, rnl = _loop_terms(rgb, depth, box, ci, t3, t2, bins, 3.0, WEIGHTS)
    assert tl.shape == (h, w) and nl.shape == (h * (w - 1) + (h - 1) * w,)
    assert tl.dtype == nl.dtype == np.float64
    # the t-links are float32 terms: 1e-6 of alpha * 12; the n-links float32 arithmetic
    np.testing.assert_allclose(tl, rtl, rtol=1e-6, atol=1e-2)
    np.testing.assert_allclose(nl, rnl, rtol=1e-5)


def test_the_gaussian_prior_and_the_terms_without_spatial_or_colour_term():
    rng = np.random.default_rng(7)
    t3, t2 = _tables(rng)
    rgb, depth = _box(rng, 6, 8)
    box = (100, 50, 108, 56)
    _, full = BoxTerms("hcs", t3, t2, 3.0, **WEIGHTS).terms(rgb, depth, box, 0, K, IMAGE)
    _, ref = _loop_terms(rgb, depth, box, 0, t3, t2, 9, 3.0, WEIGHTS)
    _, colour_only = BoxTerms("hc", t3, t2, 3.0, **WEIGHTS).terms(rgb, depth, box, 0, K, IMAGE)
    _, ref_colour = _loop_terms(rgb, depth, box, 0, t3, t2, 9, 3.0, dict(WEIGHTS, beta=0.0))
    np.testing.assert_allclose(colour_only, ref_colour, rtol=1e-5)
    assert (full >= colour_only).all() and (full > colour_only).any()
    _, smooth_only = BoxTerms("hs", t3, t2, 3.0, **WEIGHTS).terms(rgb, depth, box, 0, K, IMAGE)
    assert (smooth_only == 250.0).all()
    np.testing.assert_allclose(full, ref, rtol=1e-5)
    # GCS: p_f = exp(-((x - w/2)^2 / (2 sx^2) + (y - h/2)^2 / (2 sy^2))), sigma = box / 3
    tl, _ = BoxTerms("gcs", None, None, 3.0, **WEIGHTS).terms(rgb, depth, box, -1, K, IMAGE)
    yy, xx = np.mgrid[:6, :8] + 0.5
    pf = np.exp(-0.5 * (((xx - 4) / (8 / 3)) ** 2 + ((yy - 3) / 2) ** 2))
    want = 500.0 * (np.log(np.maximum(pf, 1e-6)) - np.log(np.maximum(1 - pf, 1e-6)))
    np.testing.assert_allclose(tl, want, rtol=1e-5, atol=1e-2)


@pytest.mark.parametrize("method", ["hcs", "hc", "hs", "gcs"])
def test_terms_equal_the_tensor_path(method):
    rng = np.random.default_rng(3)
    t3, t2 = _tables(rng, bins=10)
    bt = BoxTerms(method, t3, t2, 3.0, **WEIGHTS)
    for ci, (h, w) in zip((0, 1, -1, 0), ((17, 23), (5, 2), (9, 9), (1, 6))):
        rgb, depth = _box(rng, h, w)
        box = (40, 30, 40 + w, 30 + h)
        tl, nl = bt.terms(rgb, depth, box, ci, K, IMAGE)
        u, wr, wd = mrf_potentials(torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255.0,
                                   torch.from_numpy(depth)[None, None], torch.tensor([box], dtype=torch.float32),
                                   torch.tensor([ci]), torch.tensor(K), torch.tensor(IMAGE, dtype=torch.float32),
                                   method=method, neglog3=torch.from_numpy(t3), neglog2=torch.from_numpy(t2),
                                   scale_max=3.0, **WEIGHTS)
        u, wr, wd = u[0].numpy(), wr[0].numpy(), wd[0].numpy()
        np.testing.assert_array_equal(tl, u[1].astype(np.float64) - u[0])  # the same float32 operations
        want = np.concatenate([wr[:, :-1].reshape(-1), wd[:-1].reshape(-1)])
        np.testing.assert_allclose(nl, want, rtol=1e-6)  # cos / sin may differ in the last bit
        np.testing.assert_array_equal(lattice_cut(tl, nl), grid_cut(u, wr, wd))


def test_masks_equal_a_cut_of_the_loop_terms(scene_maker, tiny_osh):
    seg = MRFSegmenter(tiny_osh, SegmentationConfig(refine_iterations=0))
    c = seg.config
    w8 = dict(alpha=c.alpha, beta=c.beta, gamma=c.gamma, kappa=c.kappa, xyz_floor=c.xyz_distance_floor,
              colour_floor=c.colour_distance_floor)
    t3, t2 = seg.box_terms.neglog3, seg.box_terms.neglog2
    rng = np.random.default_rng(21)
    for _ in range(2):
        s = scene_maker(rng, occluder=True)
        x0, y0, x1, y1 = s.box
        rgb, depth = s.frame.rgb[y0:y1, x0:x1], s.frame.depth[y0:y1, x0:x1]
        k, image = s.frame.intrinsics, (s.frame.width, s.frame.height)
        k = (k.fx, k.fy, k.cx, k.cy)
        tl, nl = seg.box_terms.terms(rgb, depth, s.box, 0, k, image)
        rtl, rnl = _loop_terms(rgb, depth, s.box, 0, t3, t2, tiny_osh.bins, tiny_osh.scale_max, w8, k, image)
        mask = lattice_cut(tl, nl)
        np.testing.assert_array_equal(mask, lattice_cut(rtl, rnl))
        assert 0 < mask.sum() < mask.size


@pytest.mark.parametrize("method", ["hcs", "hc", "hs", "gcs"])
@pytest.mark.parametrize("refine", [0, 1, 2])
def test_segmenter_fast_path_gives_the_masks_of_the_tensor_path(method, refine, scene_maker, tiny_osh):
    rng = np.random.default_rng(30)
    cfg = SegmentationConfig(refine_iterations=refine, refine_min_pixels=0)
    fast = MRFSegmenter(tiny_osh, cfg, method=method)
    slow = MRFSegmenter(tiny_osh, cfg, method=method)
    assert fast.box_terms is not None
    slow.box_terms = None  # the tensor terms, padded batch
    for occluder in (False, True):
        s = scene_maker(rng, occluder=occluder)
        dets = [Detection("chair", s.box), Detection("chair", (5, 5, 40, 30)), Detection("sofa", (90, 50, 170, 130)),
                Detection("chair", (0, 0, 1, 1))]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # no OSH for sofas: the Gaussian prior, with a warning
            a = fast.segment_frame(s.frame, dets)
            b = slow.segment_frame(s.frame, dets)
        assert [r.status for r in a] == [r.status for r in b]
        for ra, rb in zip(a, b):
            np.testing.assert_array_equal(ra.mask, rb.mask)
        box = a[0].box
        np.testing.assert_array_equal(fast.box_mask(s.frame, box, fast.class_index("chair")),
                                      a[0].mask[box[1]:box[3], box[0]:box[2]])


def test_hcsn_and_cuda_keep_the_tensor_path(tiny_osh):
    assert MRFSegmenter(tiny_osh, method="hcsn").box_terms is None
    with pytest.raises(InputError, match="numpy terms support"):
        BoxTerms("hcsn", None, None, 3.0, **WEIGHTS)


def test_bad_depth_counts_as_no_depth_and_bad_crops_are_rejected():
    rng = np.random.default_rng(4)
    t3, t2 = _tables(rng)
    bt = BoxTerms("hcs", t3, t2, 3.0, **WEIGHTS)
    rgb, depth = _box(rng, 5, 6, holes=0.0)
    bad = depth.copy()
    bad[0, 0], bad[1, 1], bad[2, 2] = np.nan, np.inf, -1.0
    clean = bad.copy()
    clean[~np.isfinite(clean) | (clean < 0)] = 0
    for a, b in zip(bt.terms(rgb, bad, (0, 0, 6, 5), 1, K, IMAGE), bt.terms(rgb, clean, (0, 0, 6, 5), 1, K, IMAGE)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(InputError, match=r"rgb must be \(5, 6, 3\) uint8 and the box 6x5"):
        bt.terms(rgb.astype(np.float32), depth, (0, 0, 6, 5), 0, K, IMAGE)
    with pytest.raises(InputError, match="box 6x5"):
        bt.terms(rgb, depth, (0, 0, 7, 5), 0, K, IMAGE)
    with pytest.raises(InputError, match="class index 2 is outside"):
        bt.terms(rgb, depth, (0, 0, 6, 5), 2, K, IMAGE)


def test_a_frame_of_the_doc_example_is_segmented_on_the_fast_path():
    from aom_torch.segmentation.osh import ObjectScaleHistograms

    seg = MRFSegmenter(ObjectScaleHistograms((), np.zeros((0, 2, 4, 4, 4))), method="gcs")
    rgb = np.zeros((20, 20, 3), np.uint8)
    rgb[5:15, 5:15] = 200
    f = Frame(rgb, np.ones((20, 20), np.float32), CameraIntrinsics(20, 20, 10, 10, 20, 20), None, 0.0)
    assert seg.box_terms is not None
    assert int(seg.segment_frame(f, [Detection("chair", (2, 2, 18, 18))])[0].mask.sum()) == 100


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_the_cuda_batch_gives_the_masks_of_the_cpu_fast_path(scene_maker, tiny_osh):
    rng = np.random.default_rng(31)
    gpu = MRFSegmenter(tiny_osh, device="cuda")
    cpu = MRFSegmenter(tiny_osh)
    assert gpu.box_terms is None and cpu.box_terms is not None
    s = scene_maker(rng, occluder=True)
    dets = [Detection("chair", s.box), Detection("chair", (5, 5, 40, 30)), Detection("chair", (0, 0, 160, 120))]
    for a, b in zip(gpu.segment_frame(s.frame, dets), cpu.segment_frame(s.frame, dets)):
        assert (a.mask != b.mask).mean() < 1e-3  # CUDA's float32 maths may differ in the last bits
        assert a.status == b.status


def test_gaussian_prior_in_numpy_is_the_tensor_prior_up_to_rounding():
    """Without torch (the robot runtime) the GCS prior comes from numpy: the same float32 formula;
    ``exp`` / ``log`` and the cancellation in ``1 - p_f`` leave about 1e-4 of the largest value."""
    from aom_torch.segmentation.cpu_terms import gaussian_unary_numpy
    from aom_torch.segmentation.potentials import gaussian_unary

    for h, w in [(2, 2), (7, 30), (64, 48), (121, 97)]:
        ref = gaussian_unary(torch.tensor([[w, h]], dtype=torch.float32), h, w, 500.0, 1e-6, torch.float32)[0].numpy()
        got = gaussian_unary_numpy(h, w, 500.0, 1e-6)
        assert got.shape == ref.shape == (2, h, w) and got.dtype == np.float32
        np.testing.assert_allclose(got, ref, rtol=1e-4, atol=2e-4 * float(np.abs(ref).max()))

