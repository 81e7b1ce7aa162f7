"""MR8 texton filterbank: steerable/separable implementation against a brute-force 2-D bank."""

import math

import pytest
import torch
import torch.nn.functional as F

from aom_torch.features.texton import MR8FilterBank, gaussian_derivative_kernels, mr8_responses


def _oriented_bank(sigma, angles, dtype):
    """Explicit 2-D edge and bar filters at each angle (products of the 1-D kernels, rotated by
    steering the basis explicitly per filter): the obviously correct, slow version."""
    k = gaussian_derivative_kernels(sigma, dtype)
    g, g1, g2 = k
    # basis 2-D kernels (rows = y, cols = x) for cross-correlation
    gx = g[:, None] * g1[None, :]
    gy = g1[:, None] * g[None, :]
    gxx = g[:, None] * g2[None, :]
    gyy = g2[:, None] * g[None, :]
    gxy = g1[:, None] * g1[None, :]
    edge = [math.cos(a) * gx + math.sin(a) * gy for a in angles]
    bar = [math.cos(a) ** 2 * gxx + 2 * math.sin(a) * math.cos(a) * gxy + math.sin(a) ** 2 * gyy for a in angles]
    return torch.stack(edge)[:, None], torch.stack(bar)[:, None]


def test_steered_maxima_equal_the_maximum_over_many_explicit_orientations():
    torch.manual_seed(0)
    img = torch.rand(1, 1, 40, 44, dtype=torch.float64)
    sig = (1.0, 2.0)
    got = mr8_responses(img, sig, 3.0)
    angles = [2 * math.pi * i / 720 for i in range(720)]
    for i, s in enumerate(sig):
        edge, bar = _oriented_bank(s, angles, torch.float64)
        r = edge.shape[-1] // 2
        xp = F.pad(img, (r, r, r, r), mode="reflect")
        e = F.conv2d(xp, edge).amax(1)[0] * s
        b = F.conv2d(xp, bar).amax(1)[0] * s * s
        assert torch.allclose(got[0, i], e, atol=1e-4 * float(e.abs().max()))
        assert torch.allclose(got[0, len(sig) + i], b, atol=1e-4 * float(b.abs().max()) + 1e-9)


def test_kernels_are_exact_on_polynomials():
    for s in (0.5, 1.0, 4.0):
        g, g1, g2 = gaussian_derivative_kernels(s, torch.float64)
        t = torch.arange(g.numel(), dtype=torch.float64) - g.numel() // 2
        assert abs(float(g.sum()) - 1) < 1e-12
        assert abs(float((g1 * t).sum()) - 1) < 1e-12 and abs(float(g1.sum())) < 1e-12
        assert abs(float((g2 * t * t / 2).sum()) - 1) < 1e-12 and abs(float(g2.sum())) < 1e-12


def test_responses_of_a_linear_ramp_are_its_slope_and_no_curvature():
    ramp = (torch.arange(64, dtype=torch.float64) * 0.01).repeat(64, 1)[None, None]
    r = mr8_responses(ramp, (1.0, 2.0), 3.0)[0, :, 20:44, 20:44]
    assert torch.allclose(r[0], torch.full_like(r[0], 0.01), atol=1e-9)       # sigma * |grad|, sigma = 1
    assert torch.allclose(r[1], torch.full_like(r[1], 0.02), atol=1e-9)       # sigma = 2
    assert r[2:4].abs().max() < 1e-9                                          # bars
    assert r[5].abs().max() < 1e-9                                            # LoG


def test_responses_are_rotation_invariant_for_90_degree_turns():
    img = torch.rand(1, 1, 33, 33, dtype=torch.float64)
    a = mr8_responses(img)[..., 12:21, 12:21]
    b = torch.rot90(mr8_responses(torch.rot90(img, 1, (2, 3))), -1, (2, 3))[..., 12:21, 12:21]
    assert torch.allclose(a, b, atol=1e-10)


@pytest.mark.parametrize("shape", [(1, 1, 20, 30), (3, 1, 9, 12)])
def test_shapes_batched_and_unbatched_and_module_equals_function(shape):
    x = torch.rand(*shape)
    m = MR8FilterBank()
    assert m.dim == 8
    out = m(x)
    assert out.shape == (shape[0], 8) + shape[2:]
    assert torch.equal(out, mr8_responses(x))
    assert out.dtype == torch.float32


def test_bad_input_raises_with_the_expected_shape_in_the_message():
    from aom_torch.core.errors import InputError

    with pytest.raises(InputError, match=r"expected shape \(B, 1, H, W\)"):
        mr8_responses(torch.rand(1, 3, 10, 10))


@pytest.mark.parametrize("dtype,shape", [(torch.float32, (2, 1, 70, 90)), (torch.float64, (1, 1, 40, 50))])
def test_joint_basis_gives_the_per_scale_responses(dtype, shape, monkeypatch):
    # one vertical and one depthwise horizontal convolution for all scales (zero-padded kernels)
    # must give the values of two convolutions per scale: bit for bit where torch's CPU conv2d
    # accumulates in tap order (AVX-512 hosts), within a few ulp where it does not (AVX2 hosts)
    import aom_torch.features.texton as texton

    x = torch.rand(*shape, generator=torch.Generator().manual_seed(3), dtype=dtype)
    joint = texton.mr8_responses(x, (0.5, 1.0, 2.0), 5.0)
    monkeypatch.setattr(texton, "_joint_basis", lambda *a, **k: None)
    per_scale = texton.mr8_responses(x, (0.5, 1.0, 2.0), 5.0)
    assert joint.shape == per_scale.shape
    assert (joint - per_scale).abs().max() <= 8 * torch.finfo(dtype).eps * per_scale.abs().max()


def test_joint_basis_declines_images_too_small_for_reflect_padding():
    from aom_torch.features.texton import _joint_basis

    assert _joint_basis(torch.rand(1, 1, 12, 40), [(1.0, [(0, 1)]), (5.0, [(0, 0)])]) is None   # radius 15
    assert len(_joint_basis(torch.rand(1, 1, 20, 40), [(1.0, [(0, 1)]), (5.0, [(0, 0)])])) == 2
