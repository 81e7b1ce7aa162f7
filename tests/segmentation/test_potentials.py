"""MRF potentials (eqs. 2.1-2.6, Lai et al.'s normal term): references, loops, export."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch
from skimage.color import rgb2hsv

from aom_torch.core.errors import InputError
from aom_torch.segmentation.osh import osh_bins_numpy
from aom_torch.segmentation.potentials import (
    MRFPotentials, convexity_weights, crop_xyz, export_potentials_onnx, gaussian_unary, hsv_distance,
    hsv_cone, mrf_potentials, osh_bin_index, osh_coordinates, osh_unary, pairwise_weights, rgb_to_hsv,
    surface_normals)

K = torch.tensor([525.0, 525.0, 319.5, 239.5])
IMAGE = torch.tensor([640.0, 480.0])


def _colours(rng, n=500):
    c = rng.random((n, 3)).astype(np.float32)
    special = np.array([[0, 0, 0], [1, 1, 1], [0.5, 0.5, 0.5], [1, 0, 0], [0, 1, 0], [0, 0, 1],
                        [1, 1, 0], [0, 1, 1], [1, 0, 1], [1, 0, 0.0001], [0.2, 0.2, 0.3]], np.float32)
    return np.concatenate([c, special])


def _hue_diff(a, b):
    d = np.abs(a - b) % (2 * np.pi)
    return np.minimum(d, 2 * np.pi - d)


# --------------------------------------------------------------------------- HSV


def test_hsv_matches_opencv_float_conversion():
    c = _colours(np.random.default_rng(0))
    ours = rgb_to_hsv(torch.from_numpy(c.T.reshape(3, -1, 1))).numpy().reshape(3, -1).T
    ref = cv2.cvtColor(c.reshape(-1, 1, 3), cv2.COLOR_RGB2HSV).reshape(-1, 3)  # H in degrees
    np.testing.assert_allclose(ours[:, 1:], ref[:, 1:], atol=1e-5)
    coloured = ref[:, 1] > 1e-3
    assert _hue_diff(ours[coloured, 0], np.deg2rad(ref[coloured, 0])).max() < 1e-4


def test_hsv_matches_scikit_image():
    c = _colours(np.random.default_rng(1))
    ours = rgb_to_hsv(torch.from_numpy(c.T.reshape(3, -1, 1)).double()).numpy().reshape(3, -1).T
    ref = rgb2hsv(c.reshape(-1, 1, 3).astype(np.float64)).reshape(-1, 3)  # H in [0, 1)
    np.testing.assert_allclose(ours[:, 1:], ref[:, 1:], atol=1e-9)
    coloured = ref[:, 1] > 1e-6
    assert _hue_diff(ours[coloured, 0], 2 * np.pi * ref[coloured, 0]).max() < 1e-9


def test_hsv_batched_equals_unbatched_and_keeps_float64():
    x = torch.rand(4, 3, 5, 6, dtype=torch.float64)
    out = rgb_to_hsv(x)
    assert out.dtype == torch.float64 and out.shape == (4, 3, 5, 6)
    torch.testing.assert_close(out[2], rgb_to_hsv(x[2]))
    assert rgb_to_hsv(torch.rand(3, 2, 2).half()).dtype == torch.float32


def test_hsv_rejects_a_tensor_without_three_channels():
    with pytest.raises(InputError, match=r"rgb must have shape \(\.\.\., 3, H, W\), got \(1, 4, 2, 2\)"):
        rgb_to_hsv(torch.zeros(1, 4, 2, 2))


def test_cylindrical_hsv_distance_is_the_euclidean_distance_in_the_cone_coordinates():
    rng = np.random.default_rng(2)
    a, b = torch.from_numpy(_colours(rng).T.reshape(3, -1, 1)), torch.from_numpy(_colours(rng).T.reshape(3, -1, 1))
    ha, hb = rgb_to_hsv(a.double()), rgb_to_hsv(b.double())
    d = hsv_distance(ha, hb, 255.0).numpy().ravel()

    def cart(h):
        hh, s, v = h.numpy().reshape(3, -1) * np.array([[1.0], [255.0], [255.0]])
        return np.stack([s * np.cos(hh), s * np.sin(hh), v], 1)
    np.testing.assert_allclose(d, np.linalg.norm(cart(ha) - cart(hb), axis=1), rtol=1e-9, atol=1e-6)


def test_hsv_cone_distances_equal_the_cylindrical_hsv_distance_of_opencv_hsv():
    rng = np.random.default_rng(5)
    a, b = _colours(rng), _colours(rng)
    ca = hsv_cone(torch.from_numpy(a.T.reshape(1, 3, -1, 1)).double(), 255.0).numpy().reshape(3, -1).T
    cb = hsv_cone(torch.from_numpy(b.T.reshape(1, 3, -1, 1)).double(), 255.0).numpy().reshape(3, -1).T

    def cv_hsv(c):  # OpenCV float HSV: hue in degrees, s and v in [0, 1]
        h = cv2.cvtColor(c.reshape(-1, 1, 3).astype(np.float32), cv2.COLOR_RGB2HSV).reshape(-1, 3).astype(np.float64)
        return np.radians(h[:, 0]), 255.0 * h[:, 1], 255.0 * h[:, 2]
    (ha, sa, va), (hb, sb, vb) = cv_hsv(a), cv_hsv(b)
    ref = np.sqrt(np.maximum(sa ** 2 + sb ** 2 - 2 * sa * sb * np.cos(ha - hb) + (va - vb) ** 2, 0))
    np.testing.assert_allclose(np.linalg.norm(ca - cb, axis=1), ref, atol=0.05)


def test_opposite_hues_of_equal_saturation_are_two_saturations_apart():
    red = rgb_to_hsv(torch.tensor([1.0, 0.0, 0.0]).view(3, 1, 1))
    cyan = rgb_to_hsv(torch.tensor([0.0, 1.0, 1.0]).view(3, 1, 1))
    assert float(hsv_distance(red, cyan, 1.0)) == pytest.approx(2.0, abs=1e-6)
    assert float(hsv_distance(red, red, 255.0)) == 0.0


# --------------------------------------------------------------------------- pairwise


def _slow_pairwise(xyz, hsv, valid, sizes, beta, gamma, kappa, floor_x, floor_c, scale):
    """Loop over every lattice edge: eq. 2.4 with eqs. 2.5 and 2.6 written out."""
    n, _, hm, wm = xyz.shape
    wr = np.zeros((n, hm, wm))
    wd = np.zeros((n, hm, wm))
    for b in range(n):
        w, h = int(sizes[b, 0]), int(sizes[b, 1])
        for r in range(h):
            for c in range(w):
                for (rr, cc, out) in ((r, c + 1, wr), (r + 1, c, wd)):
                    if rr >= h or cc >= w:
                        continue
                    e = kappa
                    hi, si, vi = hsv[b, :, r, c] * np.array([1, scale, scale])
                    hj, sj, vj = hsv[b, :, rr, cc] * np.array([1, scale, scale])
                    dc = math.sqrt(max(si ** 2 + sj ** 2 - 2 * si * sj * math.cos(hi - hj) + (vi - vj) ** 2, 0))
                    e += gamma / max(dc, floor_c)
                    if valid[b, r, c] and valid[b, rr, cc]:
                        e += beta / max(np.linalg.norm(xyz[b, :, r, c] - xyz[b, :, rr, cc]), floor_x)
                    out[b, r, c] = e
    return wr, wd


@pytest.mark.parametrize("seed", range(6))
def test_pairwise_weights_equal_a_loop_over_lattice_edges(seed):
    rng = np.random.default_rng(seed)
    n, hm, wm = int(rng.integers(1, 4)), int(rng.integers(1, 7)), int(rng.integers(1, 7))
    sizes = np.stack([rng.integers(1, wm + 1, n), rng.integers(1, hm + 1, n)], 1)
    sizes[0] = (wm, hm)
    xyz = rng.normal(size=(n, 3, hm, wm)) * 0.01
    xyz[:, :, 0, 0] = xyz[:, :, 0, min(1, wm - 1)]  # equal points: no inf
    hsv = rgb_to_hsv(torch.from_numpy(rng.random((n, 3, hm, wm)))).numpy()
    valid = rng.random((n, hm, wm)) > 0.2
    wr, wd = pairwise_weights(torch.from_numpy(xyz), torch.from_numpy(hsv), torch.from_numpy(valid),
                              torch.from_numpy(sizes), beta=0.5, gamma=2000.0, kappa=250.0)
    rr, rd = _slow_pairwise(xyz, hsv, valid, sizes, 0.5, 2000.0, 250.0, 1e-3, 1.0, 255.0)
    np.testing.assert_allclose(wr.numpy(), rr, rtol=1e-9)
    np.testing.assert_allclose(wd.numpy(), rd, rtol=1e-9)


def test_equal_points_and_colours_and_missing_depth_give_finite_weights():
    xyz = torch.zeros(1, 3, 4, 4)
    hsv = torch.zeros(1, 3, 4, 4)
    valid = torch.zeros(1, 4, 4, dtype=torch.bool)
    valid[0, :2] = True
    wr, wd = pairwise_weights(xyz, hsv, valid, torch.tensor([[4, 4]]), beta=0.5, gamma=2000.0, kappa=250.0,
                              normal=True)
    assert torch.isfinite(wr).all() and torch.isfinite(wd).all()
    assert float(wr[0, 0, 0]) == pytest.approx(250 + 2000 / 1.0 + 0.5 / 1e-3)  # both floors
    assert float(wr[0, 3, 0]) == pytest.approx(250 + 2000.0)  # no depth: no D_XYZ
    assert float(wr[0, 0, 3]) == 0.0 and float(wd[0, 3, 0]) == 0.0  # no neighbour


def test_variants_use_their_terms_only():
    rng = np.random.default_rng(3)
    rgb, depth = torch.rand(1, 3, 6, 7), torch.rand(1, 1, 6, 7) + 1.0
    box = torch.tensor([[100.0, 50.0, 107.0, 56.0]])
    out = {m: mrf_potentials(rgb, depth, box, torch.tensor([-1]), K, IMAGE, method=m)[1] for m in
           ("hs", "hc", "hcs", "gcs", "hcsn")}
    inner = out["hs"][0, :, :-1]
    assert torch.all(inner == 250.0)
    assert torch.all(out["hc"][0, :, :-1] > 250.0)
    assert torch.all(out["hcs"] >= out["hc"]) and torch.all(out["hcs"] == out["gcs"])
    assert torch.all(out["hcsn"] >= out["hcs"])
    del rng


# --------------------------------------------------------------------------- normals


def test_normals_of_a_tilted_plane_are_its_normal_facing_the_camera():
    hm, wm = 8, 9
    u = torch.arange(wm).view(1, -1).expand(hm, -1).double()
    v = torch.arange(hm).view(-1, 1).expand(-1, wm).double()
    # plane z = 2 + 0.3 x: intersect the rays (u - cx)/f, (v - cy)/f
    f, cx, cy = 100.0, 4.0, 3.5
    a, b = (u - cx) / f, (v - cy) / f
    z = 2.0 / (1 - 0.3 * a)
    xyz = torch.stack([a * z, b * z, z])[None]
    n, ok = surface_normals(xyz, torch.ones(1, hm, wm, dtype=torch.bool))
    expect = torch.tensor([0.3, 0.0, -1.0], dtype=torch.float64) / math.sqrt(1.09)
    assert ok[0, 1:-1, 1:-1].all() and not ok[0, 0].any()  # the border ring has no normal
    torch.testing.assert_close(n[0, :, 4, 4], expect, atol=1e-9, rtol=0)


def _crease(convex: bool):
    """Two planes meeting at a vertical crease at column 4: a ridge towards the camera (convex,
    nearest at the crease) or a valley (concave, farthest at the crease)."""
    hm, wm = 6, 9
    x = (torch.arange(wm).double() - 4) * 0.01
    z = 1.0 + (1 if convex else -1) * torch.abs(x)
    xyz = torch.stack([x.view(1, -1).expand(hm, -1), (torch.arange(hm).double() * 0.01).view(-1, 1).expand(-1, wm),
                       z.view(1, -1).expand(hm, -1)])[None]
    return xyz


def test_convexity_term_is_cheap_to_cut_at_a_concave_crease_and_dear_at_a_convex_one():
    out = {}
    for convex in (True, False):
        xyz = _crease(convex)
        n, ok = surface_normals(xyz, torch.ones(1, 6, 9, dtype=torch.bool))
        wr, _ = convexity_weights(xyz, n, ok, lam=1.0, eps=0.1)
        out[convex] = wr[0, 2]
    # flat parts: lam / eps
    assert float(out[True][1]) == pytest.approx(10.0) and float(out[False][1]) == pytest.approx(10.0)
    assert float(out[True][3]) == pytest.approx(10.0)  # ridge: convex, no discount
    assert float(out[False][3]) < 5.0  # valley: concave, cheap


# --------------------------------------------------------------------------- unary


def test_osh_bin_index_equals_the_numpy_training_binning():
    rng = np.random.default_rng(4)
    for _ in range(20):
        h, w = int(rng.integers(1, 30)), int(rng.integers(1, 30))
        d = (rng.random((h, w)) * 6).astype(np.float32)
        ref = osh_bins_numpy(d, (5, 7, 5 + w, 7 + h), (640, 480), 17, 3.0)
        c = osh_coordinates(torch.from_numpy(d)[None, None], torch.tensor([[w, h]]), IMAGE)
        i3, _ = osh_bin_index(c, 17, 3.0)
        np.testing.assert_array_equal(i3[0].numpy(), ref)


def test_osh_coordinates_follow_eq_2_1():
    d = torch.full((1, 1, 3, 4), 2.0)
    c = osh_coordinates(d, torch.tensor([[4, 3]]), torch.tensor([40.0, 30.0]))
    assert float(c[0, 0, 1, 2]) == pytest.approx(2.5 / 4) and float(c[0, 1, 1, 2]) == pytest.approx(1.5 / 3)
    assert float(c[0, 2, 0, 0]) == pytest.approx(2.0 * 5 / 50)


def _slow_osh_unary(depth, sizes, classes, t3, t2, bins, smax, alpha, image=(640, 480)):
    n, _, hm, wm = depth.shape
    out = np.zeros((n, 2, hm, wm))
    diag = math.hypot(*image)
    for b in range(n):
        w, h = sizes[b]
        for r in range(hm):
            for c in range(wm):
                un, vn = (c + 0.5) / w, (r + 0.5) / h
                dn = depth[b, 0, r, c] * math.hypot(w, h) / diag
                iu = min(max(math.floor(un * bins), 0), bins - 1)
                iv = min(max(math.floor(vn * bins), 0), bins - 1)
                idd = min(max(math.floor(dn / smax * bins), 0), bins - 1)
                for lab in range(2):
                    if depth[b, 0, r, c] > 0:
                        out[b, lab, r, c] = alpha * t3[classes[b], lab, (iu * bins + iv) * bins + idd]
                    else:
                        out[b, lab, r, c] = alpha * t2[classes[b], lab, iu * bins + iv]
    return out


@pytest.mark.parametrize("seed", range(4))
def test_osh_backprojection_equals_a_loop_lookup(seed):
    rng = np.random.default_rng(seed)
    bins, ncls = 7, 3
    t3 = rng.random((ncls, 2, bins ** 3)).astype(np.float32)
    t2 = rng.random((ncls, 2, bins ** 2)).astype(np.float32)
    n, hm, wm = 3, int(rng.integers(2, 9)), int(rng.integers(2, 9))
    depth = (rng.random((n, 1, hm, wm)) * 5).astype(np.float32)
    depth[rng.random(depth.shape) < 0.2] = 0
    sizes = np.stack([rng.integers(1, wm + 1, n), rng.integers(1, hm + 1, n)], 1)
    classes = rng.integers(0, ncls, n)
    ours = osh_unary(torch.from_numpy(depth), torch.from_numpy(sizes), IMAGE, torch.from_numpy(classes),
                     torch.from_numpy(t3), torch.from_numpy(t2), 3.0, 500.0)
    ref = _slow_osh_unary(depth, sizes, classes, t3, t2, bins, 3.0, 500.0)
    np.testing.assert_allclose(ours.numpy(), ref, rtol=1e-5)


def test_gaussian_prior_is_centred_and_floored():
    u = gaussian_unary(torch.tensor([[30, 30]]), 30, 30, alpha=500.0, floor=1e-6)
    fg, bg = u[0, 0], u[0, 1]
    assert float(fg[15, 15]) == pytest.approx(500 * (0.5 * (0.5 / 10) ** 2 * 2), rel=1e-4)
    assert float(bg[14:16, 14:16].max()) < 500 * 14  # 1 - p_f near 0 but floored
    assert torch.isfinite(u).all()
    assert float(fg[0, 0]) > float(bg[0, 0])  # corners prefer background


# --------------------------------------------------------------------------- all terms


def _tables(rng, ncls=2, bins=10):
    return torch.from_numpy(rng.random((ncls, 2, bins ** 3)).astype(np.float32) * 10), \
        torch.from_numpy(rng.random((ncls, 2, bins ** 2)).astype(np.float32) * 10)


def test_module_equals_function():
    rng = np.random.default_rng(5)
    t3, t2 = _tables(rng)
    m = MRFPotentials("hcsn", t3, t2, 3.0, alpha=400.0, kappa=100.0)
    args = (torch.rand(2, 3, 6, 8), torch.rand(2, 1, 6, 8) + 0.5, torch.tensor([[0.0, 0, 8, 6], [10, 10, 15, 14]]),
            torch.tensor([1, -1]), K, IMAGE)
    for a, b in zip(m(*args), mrf_potentials(*args, method="hcsn", neglog3=t3, neglog2=t2, scale_max=3.0,
                                             alpha=400.0, kappa=100.0)):
        torch.testing.assert_close(a, b)


def test_a_batch_of_boxes_equals_each_box_alone():
    rng = np.random.default_rng(6)
    t3, t2 = _tables(rng)
    sizes = [(8, 6), (3, 5), (7, 2)]
    boxes = torch.tensor([[x, y, x + w, y + h] for (w, h), (x, y) in zip(sizes, [(0, 0), (20, 30), (50, 5)])],
                         dtype=torch.float32)
    rgb, depth = torch.rand(3, 3, 6, 8), torch.rand(3, 1, 6, 8) + 0.5
    ci = torch.tensor([0, 1, 0])
    u, wr, wd = mrf_potentials(rgb, depth, boxes, ci, K, IMAGE, method="hcsn", neglog3=t3, neglog2=t2)
    for i, (w, h) in enumerate(sizes):
        u1, wr1, wd1 = mrf_potentials(rgb[i:i + 1, :, :h, :w], depth[i:i + 1, :, :h, :w], boxes[i:i + 1], ci[i:i + 1],
                                      K, IMAGE, method="hcsn", neglog3=t3, neglog2=t2)
        torch.testing.assert_close(u[i:i + 1, :, :h, :w], u1)
        torch.testing.assert_close(wr[i:i + 1, :h, :w], wr1)
        torch.testing.assert_close(wd[i:i + 1, :h, :w], wd1)
        assert float(u[i, :, h:].abs().sum() + u[i, :, :, w:].abs().sum()) == 0.0  # padding is inert


def test_crop_points_follow_the_pinhole_model():
    d = torch.full((1, 1, 2, 3), 2.0)
    xyz = crop_xyz(d, torch.tensor([[319.5, 239.5, 322.5, 241.5]]), K)
    torch.testing.assert_close(xyz[0, :, 1, 2], torch.tensor([2 * 2 / 525.0, 1 * 2 / 525.0, 2.0]))


def test_mismatched_batch_shapes_are_rejected():
    with pytest.raises(InputError, match=r"must agree on N, Hm, Wm"):
        mrf_potentials(torch.rand(2, 3, 4, 4), torch.rand(1, 1, 4, 4), torch.zeros(1, 4), torch.zeros(1), K, IMAGE)
    with pytest.raises(InputError, match=r"depth must have shape \(N,1,H,W\)"):
        mrf_potentials(torch.rand(1, 3, 4, 4), torch.rand(1, 4, 4), torch.zeros(1, 4), torch.zeros(1), K, IMAGE)
    with pytest.raises(InputError, match=r"method must be one of"):
        MRFPotentials("grabcut")  # type: ignore[arg-type]


def test_float64_inputs_give_float64_terms():
    u, wr, wd = mrf_potentials(torch.rand(1, 3, 4, 4).double(), torch.rand(1, 1, 4, 4).double() + 1,
                               torch.tensor([[0.0, 0, 4, 4]]), torch.tensor([-1]), K, IMAGE)
    assert u.dtype == wr.dtype == wd.dtype == torch.float64


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_equals_cpu():
    rng = np.random.default_rng(7)
    t3, t2 = _tables(rng)
    m = MRFPotentials("hcsn", t3, t2)
    args = (torch.rand(2, 3, 30, 40), torch.rand(2, 1, 30, 40) + 0.5, torch.tensor([[0.0, 0, 40, 30], [5, 5, 30, 25]]),
            torch.tensor([0, 1]), K, IMAGE)
    cpu = m(*args)
    gpu = m.cuda()(*(a.cuda() for a in args))
    for a, b in zip(cpu, gpu):
        torch.testing.assert_close(a, b.cpu(), rtol=1e-4, atol=1e-2)


def test_onnx_export_runs_in_onnxruntime_like_torch_at_two_sizes(tmp_path):
    ort = pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    rng = np.random.default_rng(8)
    t3, t2 = _tables(rng)
    m = MRFPotentials("hcsn", t3, t2, 3.0, beta=0.5)
    path = tmp_path / "pot.onnx"
    export_potentials_onnx(m, str(path))
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    for n, hm, wm in ((1, 12, 10), (3, 40, 57)):
        rgb = torch.rand(n, 3, hm, wm)
        depth = torch.rand(n, 1, hm, wm) + 0.5
        depth[:, :, :2] = 0
        boxes = torch.tensor([[30.0, 20.0, 30 + wm - i, 20 + hm - i] for i in range(n)])
        ci = torch.tensor([i % 2 for i in range(n)])
        feeds = {"rgb": rgb.numpy(), "depth": depth.numpy(), "boxes": boxes.numpy(), "class_index": ci.numpy(),
                 "intrinsics": K.numpy(), "image_size": IMAGE.numpy()}
        got = sess.run(None, feeds)
        with torch.no_grad():
            ref = m(rgb, depth, boxes, ci, K, IMAGE)
        np.testing.assert_allclose(got[0], ref[0].numpy(), rtol=1e-4, atol=1e-2)  # unary
        for g, r in zip(got[1:], ref[1:]):
            # the normal term switches between lam / eps and lam / (|dn|^2 + eps) on the sign of
            # (n_i - n_j) . (p_i - p_j): on random surfaces a rounding difference flips a few edges
            bad = ~np.isclose(g, r.numpy(), rtol=1e-4, atol=1e-2)
            assert bad.mean() < 1e-3
            assert np.abs(g - r.numpy())[bad].max(initial=0.0) <= 1.0 / 0.1 + 1e-3
