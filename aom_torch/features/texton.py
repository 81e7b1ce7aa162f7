"""Texton filterbank (Alg. 4.1, line 3): a steerable, separable MR8 bank.

Each pixel gets an 8-d texture vector, the responses of the Maximum Response 8 bank (MR8,
Varma & Zisserman 2005): at each of three scales sigma = 1, 2, 4 the largest response over
orientations of an edge filter (first Gaussian derivative) and of a bar filter (second Gaussian
derivative), plus an isotropic Gaussian and a Laplacian of Gaussian at sigma = 10.

Stages:
    1. pad the grey image (reflect), filter with the separable basis g, g', g'' per scale
       (one 1-D pass down the columns, one grouped 1-D pass along the rows);
    2. steer: the maximum over all orientations follows in closed form from the basis
       responses (``|grad I|`` for the edge filter, the largest eigenvalue of the Hessian for the
       bar filter), so no orientation is sampled;
    3. scale-normalise: first derivatives times sigma, second derivatives times sigma^2.

Notes:
    MR8 proper uses anisotropic filters (sigma_x : sigma_y = 1 : 3) at 6 orientations: 38
    non-separable 2-D filters. Those are not steerable with a small basis; a 13x13 version of the
    bank by plain ``conv2d`` costs about 90 ms on a 640x480 image with 2 CPU cores. This bank keeps
    MR8's structure (3 scales x {edge, bar} maxima + Gaussian + LoG, 8 responses, rotation
    invariant) with isotropic Gaussian derivatives, which are exactly steerable (Freeman &
    Adelson 1991) and separable: 5 basis responses per scale, each two 1-D convolutions. The
    dissertation's texture vector is 4-d ([107] of chapter 4); MR8's 8 responses describe more
    (edge and bar strength at 3 scales) for the same cost of quantisation per centre.
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
import torch.nn.functional as F
from kornia.color import rgb_to_grayscale
from torch import nn

from aom_torch.features._checks import check_shape, float_dtype

MR8_SIGMAS: tuple[float, ...] = (1.0, 2.0, 4.0)
"""Scales of the oriented (edge, bar) filters, pixels."""
MR8_ISO_SIGMA: float = 10.0
"""Scale of the isotropic Gaussian and Laplacian of Gaussian, pixels."""
MR8_NAMES: tuple[str, ...] = ("edge_1", "edge_2", "edge_4", "bar_1", "bar_2", "bar_4", "gauss_10", "log_10")


def gaussian_derivative_kernels(sigma: float, dtype: torch.dtype = torch.float32,
                                device: torch.device | str | None = None) -> torch.Tensor:
    """Sampled 1-D Gaussian and its first two derivatives, for cross-correlation.

    Radius ``ceil(3 sigma)``. Normalised so that on polynomials they are exact: ``g`` sums to 1,
    ``g'`` gives the slope of a line, ``g''`` (zero mean) the curvature of a parabola.

    Returns:
        ``(3, 2r + 1)``: rows ``g, g', g''``.

    >>> k = gaussian_derivative_kernels(1.0, torch.float64)
    >>> t = torch.arange(-3, 4, dtype=torch.float64)
    >>> [round(float(v), 6) for v in (k[0].sum(), (k[1] * t).sum(), (k[2] * t * t / 2).sum())]
    [1.0, 1.0, 1.0]
    """
    r = max(1, int(math.ceil(3.0 * sigma)))
    t = torch.arange(-r, r + 1, dtype=torch.float64)
    g = torch.exp(-0.5 * (t / sigma) ** 2)
    g = g / g.sum()
    g1 = t * g
    g1 = g1 / (t * g1).sum()
    g2 = (t * t - sigma * sigma) * g
    g2 = g2 - g * g2.sum()  # zero response to a constant (g sums to 1)
    g2 = g2 / (0.5 * t * t * g2).sum()
    return torch.stack([g, g1, g2]).to(device=device, dtype=dtype)


def _pad(x: torch.Tensor, r: int) -> torch.Tensor:
    mode = "reflect" if min(x.shape[-2:]) > r else "replicate"
    return F.pad(x, (r, r, r, r), mode=mode)


def _basis(gray: torch.Tensor, sigma: float, orders: Sequence[tuple[int, int]]) -> torch.Tensor:
    """Separable responses ``d^a/dy^a d^b/dx^b (G_sigma * I)`` for ``(a, b)`` in ``orders``."""
    k = gaussian_derivative_kernels(sigma, gray.dtype, gray.device)
    r = (k.shape[1] - 1) // 2
    rows = sorted({a for a, _ in orders})
    xp = _pad(gray, r)
    vert = F.conv2d(xp, k[rows][:, None, :, None])                      # (B, len(rows), H, W + 2r)
    groups = [[b for a, b in orders if a == ra] for ra in rows]
    width = max(len(g) for g in groups)
    weight = torch.zeros(len(rows) * width, 1, 1, k.shape[1], dtype=k.dtype, device=k.device)
    for i, g in enumerate(groups):
        for j, b in enumerate(g):
            weight[i * width + j, 0, 0] = k[b]
    horiz = F.conv2d(vert, weight, groups=len(rows))                     # (B, len(rows) * width, H, W)
    index = {(ra, b): i * width + j for i, (ra, g) in enumerate(zip(rows, groups)) for j, b in enumerate(g)}
    return horiz[:, [index[o] for o in orders]]


def _joint_basis(x: torch.Tensor, scales: Sequence[tuple[float, Sequence[tuple[int, int]]]]):
    """:func:`_basis` of several scales in two convolutions instead of two per scale: every
    kernel zero-padded to the largest one's length, one vertical pass for all of their rows and
    one depthwise horizontal pass for all outputs (about 1.7x faster on the CPU for MR8's four
    scales; the zero taps add exact zeros, so the values are the per-scale ones). None when the
    image is too small for reflect padding by the largest radius (then :func:`_basis` per scale).

    Returns:
        one ``(B, len(orders), H, W)`` tensor per scale.
    """
    kernels = [gaussian_derivative_kernels(s, x.dtype, x.device) for s, _ in scales]
    radius = max((k.shape[1] - 1) // 2 for k in kernels)
    if min(x.shape[-2:]) <= radius:
        return None

    def padded(k: torch.Tensor) -> torch.Tensor:
        r = (k.shape[-1] - 1) // 2
        return F.pad(k, (radius - r, radius - r))

    rows = [(i, a) for i, (_, orders) in enumerate(scales) for a in sorted({a for a, _ in orders})]
    vertical = torch.stack([padded(kernels[i][a]) for i, a in rows])[:, None, :, None]       # (V, 1, T, 1)
    channel, horizontal, sizes = [], [], []
    for i, (_, orders) in enumerate(scales):
        for a, b in orders:
            channel.append(rows.index((i, a)))
            horizontal.append(padded(kernels[i][b]))
        sizes.append(len(orders))
    xp = F.pad(x, (radius, radius, radius, radius), mode="reflect")
    vert = F.conv2d(xp, vertical)                                                       # (B, V, H, W + 2R)
    vert = vert.index_select(1, torch.tensor(channel, device=x.device))
    out = F.conv2d(vert, torch.stack(horizontal)[:, None, None, :], groups=len(horizontal))   # (B, sum, H, W)
    return list(torch.split(out, sizes, 1))


def mr8_responses(gray: torch.Tensor, sigmas: Sequence[float] = MR8_SIGMAS,
                  iso_sigma: float = MR8_ISO_SIGMA) -> torch.Tensor:
    """The 8 MR8 responses of a grey image (steerable, separable; see the module notes).

    Args:
        gray: ``(B, 1, H, W)`` intensities (e.g. in [0, 1]).
        sigmas: scales of the edge and bar filters, pixels.
        iso_sigma: scale of the Gaussian and the Laplacian of Gaussian, pixels.
    Returns:
        ``(B, 2 len(sigmas) + 2, H, W)``: edge maxima per scale, bar maxima per scale, Gaussian,
        LoG (order of :data:`MR8_NAMES`).

    >>> mr8_responses(torch.rand(2, 1, 32, 40)).shape
    torch.Size([2, 8, 32, 40])
    """
    check_shape(gray, "B,1,H,W", "gray")
    x = gray.to(float_dtype(gray.dtype))
    oriented = [(0, 1), (0, 2), (1, 0), (1, 1), (2, 0)]
    iso = [(0, 0), (0, 2), (2, 0)]
    joint = None if torch.jit.is_tracing() else _joint_basis(x, [(s, oriented) for s in sigmas] + [(iso_sigma, iso)])
    edges, bars = [], []
    for i, s in enumerate(sigmas):
        b = joint[i] if joint is not None else _basis(x, s, oriented)
        ix, ixx, iy, ixy, iyy = b.unbind(1)
        edges.append(s * torch.sqrt(ix * ix + iy * iy))
        half_diff = 0.5 * (ixx - iyy)
        bars.append(s * s * (0.5 * (ixx + iyy) + torch.sqrt(half_diff * half_diff + ixy * ixy)))
    g, ixx, iyy = (joint[-1] if joint is not None else _basis(x, iso_sigma, iso)).unbind(1)
    log = iso_sigma * iso_sigma * (ixx + iyy)
    return torch.stack(edges + bars + [g, log], 1)


def texton_responses(rgb: torch.Tensor, sigmas: Sequence[float] = MR8_SIGMAS,
                     iso_sigma: float = MR8_ISO_SIGMA) -> torch.Tensor:
    """MR8 responses of an RGB image's luminance: ``(B, 3, H, W)`` -> ``(B, 8, H, W)``."""
    check_shape(rgb, "B,3,H,W", "rgb")
    return mr8_responses(rgb_to_grayscale(rgb.to(float_dtype(rgb.dtype))), sigmas, iso_sigma)


class MR8FilterBank(nn.Module):
    """Module form of :func:`mr8_responses`: ``(B, 1, H, W)`` grey -> ``(B, 8, H, W)``."""

    def __init__(self, sigmas: Sequence[float] = MR8_SIGMAS, iso_sigma: float = MR8_ISO_SIGMA) -> None:
        super().__init__()
        self.sigmas = tuple(float(s) for s in sigmas)
        self.iso_sigma = float(iso_sigma)

    @property
    def dim(self) -> int:
        """Length of the texture vector of a pixel."""
        return 2 * len(self.sigmas) + 2

    def forward(self, gray: torch.Tensor) -> torch.Tensor:
        return mr8_responses(gray, self.sigmas, self.iso_sigma)
