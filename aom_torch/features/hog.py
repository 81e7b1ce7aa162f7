"""Dalal-Triggs HOG (Alg. 4.1, line 4): 8x8-pixel cells on a 4-pixel grid, 2 scales per octave.

Stages (Dalal & Triggs 2005, as ``skimage.feature.hog``):
    1. gradients by centred differences ``[-1, 0, 1]`` (zero on the image border); for colour
       images the channel of largest gradient magnitude at each pixel;
    2. unsigned orientation in [0, 180) degrees, hard-binned into 9 bins of 20 degrees; each
       pixel votes its magnitude;
    3. cell histograms: the mean vote over 8x8 pixels, for cells every 4 pixels (``step``), so
       the cells of skimage's grid are every other cell here;
    4. blocks of 2x2 cells (16x16 pixels, 36 values), L2-Hys normalised, one block every
       4 pixels;
    5. the pyramid: the same on the image resized by ``2^(-i / scales_per_octave)``, with a
       Gaussian pre-blur against aliasing; every block keeps its centre in input pixels.

Notes:
    The dissertation's HOG block is a 576-d vector ([108] via Farhadi et al.'s code); here a
    block is the standard 36-d Dalal-Triggs R-HOG block. Quantising 19,200 blocks of 576-d to
    1000 centres costs about 110 ms on 2 CPU cores; 36-d blocks cost 16x less, and they are
    the descriptor whose cells the tests compare with scikit-image. Like skimage (and unlike
    Dalal-Triggs' trilinear voting) votes are hard-binned and there is no Gaussian window in a
    block. Orientation bins are decided without ``atan2`` (onnxruntime has no float64 Atan):
    ``angle >= theta`` holds exactly when ``g_row >= tan(theta) g_col`` for the gradient folded
    into the first quadrant, tested in float64 so that the bins agree with skimage's float64
    ``atan2`` also for float32 images; channel magnitudes are computed as ``hypotf`` does, so
    8-bit images' many exact ties between channels resolve as in skimage. The pyramid resamples
    with an explicit bilinear map (gathers), so eager PyTorch and the ONNX graph agree bit for
    bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from aom_torch.features._checks import check_shape, float_dtype

HOG_ORIENTATIONS = 9
HOG_BLOCK_CELLS = 2


def hog_gradients(image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Centred-difference gradients of the strongest channel per pixel (skimage's convention).

    Args:
        image: ``(B, C, H, W)``, C = 1 or 3.
    Returns:
        ``g_row, g_col, magnitude``: ``(B, 1, H, W)`` each; the gradients are zero on the
        first/last row (column); the channel is the first of largest ``hypot(g_row, g_col)``.
    """
    check_shape(image, "B,C,H,W", "image")
    x = image.to(float_dtype(image.dtype))
    g_row = F.pad(x[:, :, 2:, :] - x[:, :, :-2, :], (0, 0, 1, 1))
    g_col = F.pad(x[:, :, :, 2:] - x[:, :, :, :-2], (1, 1, 0, 0))
    mag = _hypot(g_row, g_col)
    if x.shape[1] == 1:
        return g_row, g_col, mag
    if x.shape[1] != 3:
        raise ValueError(f"image: expected 1 or 3 channels, got {x.shape[1]}")
    one = mag[:, 1:2] > mag[:, 0:1]
    two = mag[:, 2:3] > torch.maximum(mag[:, 0:1], mag[:, 1:2])
    index = one.to(torch.int64) * (~two).to(torch.int64) + 2 * two.to(torch.int64)
    return g_row.gather(1, index), g_col.gather(1, index), mag.gather(1, index)


def _hypot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``hypot`` as numpy computes it, also in the ONNX graph (which has no Hypot).

    float32: ``sqrt`` of the float64 sum of squares, rounded to float32 (how ``hypotf`` works),
    so that channels of equal magnitude tie exactly as in skimage (8-bit images have many such
    ties, e.g. gradients (3, 4) and (0, 5)). float64: ``torch.hypot`` (= C ``hypot``).
    """
    if a.dtype == torch.float64 and not torch.jit.is_tracing():
        return torch.hypot(a, b)
    a64, b64 = a.to(torch.float64), b.to(torch.float64)
    return torch.sqrt(a64 * a64 + b64 * b64).to(a.dtype)


def orientation_bins(g_row: torch.Tensor, g_col: torch.Tensor, orientations: int = HOG_ORIENTATIONS) -> torch.Tensor:
    """Unsigned orientation bin of each gradient, as skimage: with
    ``o = degrees(atan2(g_row, g_col)) mod 180``, bin ``i`` when ``180 i / n <= o < 180 (i + 1) / n``.

    Without ``atan2`` (onnxruntime has no float64 ``Atan``): the gradient is folded into the
    quadrant ``u = |g_col'| >= 0, v = |g_row| >= 0`` (``g_col'`` the column gradient after turning the
    vector into the upper half plane); its angle there is at least ``theta < 90`` degrees exactly
    when ``v >= tan(theta) u``, tested in float64 whatever the input dtype (skimage too bins
    float64 angles). Odd ``n`` only (the edges are then symmetric about 90 degrees).
    Returns int64 of the input's shape.

    >>> orientation_bins(torch.tensor([0.0, 1.0, 1.0, -1.0, 0.0]), torch.tensor([1.0, 1.0, 0.0, 0.0, -1.0]))
    tensor([0, 2, 4, 4, 0])
    """
    if orientations % 2 == 0:
        raise ValueError(f"orientations: must be odd (edges symmetric about 90 degrees), got {orientations}")
    v = g_row.abs()
    c = g_col * torch.sign(g_row) + (g_row == 0).to(g_col.dtype) * g_col.abs()   # column gradient after the fold
    half = orientations // 2
    tans = torch.tensor([math.tan(k * math.pi / orientations) for k in range(1, half + 1)],
                        dtype=torch.float64, device=g_row.device).view((-1,) + (1,) * g_row.dim())
    ge = (v.to(torch.float64)[None] >= tans * c.abs().to(torch.float64)[None]).sum(0)
    right = (c > 0).to(torch.int64)    # folded angle below 90 degrees
    return (orientations - 1 - ge) + right * (2 * ge - (orientations - 1))


def hog_cells(image: torch.Tensor, cell: int = 8, step: int = 4, orientations: int = HOG_ORIENTATIONS) -> torch.Tensor:
    """Orientation histograms of ``cell x cell`` pixels, one cell every ``step`` pixels.

    Args:
        image: ``(B, C, H, W)``; C = 3 (colour, strongest channel) or 1.
    Returns:
        ``(B, orientations, (H - cell) // step + 1, (W - cell) // step + 1)``: the mean
        magnitude per bin over each cell; cell ``(i, j)`` covers rows ``[i step, i step + cell)``.
        With ``step == cell`` this is ``skimage.feature.hog``'s orientation histogram.

    >>> hog_cells(torch.rand(1, 3, 32, 40)).shape
    torch.Size([1, 9, 7, 9])
    """
    check_shape(image, "B,C,H,W", "image")
    if cell % step:
        raise ValueError(f"step: must divide the cell size {cell}, got {step}")
    bsz, _, h, w = image.shape
    if h < cell or w < cell:
        raise ValueError(f"image: HOG needs at least {cell}x{cell} pixels, got {h}x{w}")
    g_row, g_col, magnitude = hog_gradients(image)
    bins = orientation_bins(g_row, g_col, orientations)
    th, tw = h // step, w // step
    if torch.jit.is_tracing():
        # graph-friendly: one-hot votes, mean over step x step tiles (sizes stay symbolic)
        votes = torch.zeros_like(magnitude).repeat(1, orientations, 1, 1).scatter(1, bins, magnitude)
        tiles = F.avg_pool2d(votes, step, step) * float(step * step)
    else:
        # eager: the tile sums by one scatter-add, without a (B, O, H, W) vote image
        rows = torch.arange(th * step, device=image.device) // step
        cols = torch.arange(tw * step, device=image.device) // step
        tile = (rows[:, None] * tw + cols[None, :]).reshape(-1)
        index = torch.arange(bsz, device=image.device)[:, None] * orientations + bins[:, 0, :th * step, :tw * step].reshape(bsz, -1)
        index = index * (th * tw) + tile[None]
        sums = torch.zeros(bsz * orientations * th * tw, dtype=magnitude.dtype, device=image.device)
        sums.scatter_add_(0, index.reshape(-1), magnitude[:, 0, :th * step, :tw * step].reshape(-1))
        tiles = sums.view(bsz, orientations, th, tw)
    r = cell // step
    if r == 1:
        return tiles / float(cell * cell)
    out = tiles[..., :1 - r, :1 - r]
    for dy in range(r):
        for dx in range(r):
            if dy or dx:
                out = out + tiles[..., dy:dy + 1 - r or None, dx:dx + 1 - r or None]
    return out / float(cell * cell)


def hog_blocks(cells: torch.Tensor, cell_stride: int = 2, block_norm: str = "L2-Hys", eps: float = 1e-5) -> torch.Tensor:
    """2x2-cell blocks, normalised, on the cells' grid.

    Args:
        cells: ``(B, O, Hc, Wc)`` from :func:`hog_cells`.
        cell_stride: grid steps from one cell of a block to the next (``cell // step``).
        block_norm: ``"L2-Hys"`` (Dalal-Triggs), ``"L2"`` or ``"L1"``, as skimage.
    Returns:
        ``(B, 4 O, Hc - cell_stride, Wc - cell_stride)``; the 4 O values of a block are ordered
        as skimage's ``(block_row, block_col, orientation)``.
    """
    check_shape(cells, "B,O,H,W", "cells")
    s = cell_stride
    if cells.shape[-2] <= s or cells.shape[-1] <= s:
        raise ValueError(f"cells: need more than {s} cells per side for a block, got {tuple(cells.shape[-2:])}")
    block = torch.cat([cells[..., :-s, :-s], cells[..., :-s, s:], cells[..., s:, :-s], cells[..., s:, s:]], 1)
    if block_norm == "L1":
        return block / (block.abs().sum(1, keepdim=True) + eps)
    norm = torch.sqrt((block * block).sum(1, keepdim=True) + eps * eps)
    block = block / norm
    if block_norm == "L2":
        return block
    if block_norm != "L2-Hys":
        raise ValueError(f"block_norm: must be 'L2-Hys', 'L2' or 'L1', got {block_norm!r}")
    block = block.clamp(max=0.2)
    return block / torch.sqrt((block * block).sum(1, keepdim=True) + eps * eps)


def pyramid_scales(scales_per_octave: int = 2, octaves: int = 1) -> list[float]:
    """``2^(-i / scales_per_octave)`` for ``i < scales_per_octave * octaves``.

    >>> [round(s, 4) for s in pyramid_scales(2, 1)]
    [1.0, 0.7071]
    """
    return [2.0 ** (-i / scales_per_octave) for i in range(scales_per_octave * octaves)]


def _blur(image: torch.Tensor, sigma: float) -> torch.Tensor:
    """Separable Gaussian blur (radius ``ceil(2 sigma)``, reflect) by shifted sums: tiny kernels
    are much faster this way than through ``conv2d`` on the CPU."""
    r = max(1, int(math.ceil(2 * sigma)))
    g = [math.exp(-0.5 * (t / sigma) ** 2) for t in range(-r, r + 1)]
    g = [v / sum(g) for v in g]
    x = F.pad(image, (r, r, r, r), mode="reflect" if min(image.shape[-2:]) > r else "replicate")
    n = 2 * r
    y = sum(g[k] * x[:, :, k:(k - n) or None, :] for k in range(n + 1))      # negative ends: sizes stay symbolic
    return sum(g[k] * y[:, :, :, k:(k - n) or None] for k in range(n + 1))


def bilinear_resize(image: torch.Tensor, scale: float) -> torch.Tensor:
    """Bilinear resampling by ``scale`` without corner alignment (``F.interpolate(...,
    align_corners=False)`` semantics, output ``floor(H s) x floor(W s)``), written with gathers.

    The same elementwise float32 operations run in eager PyTorch and in the exported ONNX graph,
    so both give the same bits (onnxruntime's ``Resize`` rounds source coordinates differently,
    about 1e-5 on 640x480, which moves some HOG blocks across codebook boundaries).
    """
    def axis(n_in: torch.Tensor, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        n_out = torch.floor(n_in * scale).to(torch.int64)
        src = ((torch.arange(n_out, device=like.device).to(torch.float32) + 0.5) / scale - 0.5).clamp(min=0.0)
        i0 = torch.floor(src)
        frac = (src - i0).to(like.dtype)
        i0 = i0.to(torch.int64)
        i1 = torch.minimum(i0 + 1, n_in.to(torch.int64) - 1)
        return i0, i1, frac

    rows = torch.ones_like(image[0, 0, :, 0], dtype=torch.float32).sum()
    cols = torch.ones_like(image[0, 0, 0, :], dtype=torch.float32).sum()
    r0, r1, fr = axis(rows, image)
    c0, c1, fc = axis(cols, image)
    fr = fr[:, None]
    y = image.index_select(2, r0) * (1 - fr) + image.index_select(2, r1) * fr
    yt = y.transpose(2, 3).contiguous()            # gathering rows is much faster than columns
    fc = fc[:, None]
    out = yt.index_select(2, c0) * (1 - fc) + yt.index_select(2, c1) * fc
    return out.transpose(2, 3).contiguous()


def resize_level(image: torch.Tensor, scale: float) -> torch.Tensor:
    """The image at ``scale`` (< 1): Gaussian pre-blur ``0.5 sqrt(1/s^2 - 1)``, then bilinear.

    Output size ``floor(H s) x floor(W s)``; a point at continuous pixel coordinate ``u`` of the
    level lies at ``u / s`` in the input (the bilinear map without corner alignment). The blur
    matches the resampled grid's spacing (a Gaussian of 0.5 pixel there).
    """
    if scale == 1.0:
        return image
    return bilinear_resize(_blur(image, 0.5 * math.sqrt(1.0 / (scale * scale) - 1.0)), scale)


@dataclass
class HogLevel:
    """Blocks of one pyramid level: ``descriptors (N, 36)``, ``centres (N, 2)`` as ``(x, y)`` input pixels."""

    descriptors: torch.Tensor
    centres: torch.Tensor
    scale: float


def block_centres(blocks: torch.Tensor, step: int, block_pixels: int, scale: float) -> torch.Tensor:
    """``(Hb * Wb, 2)`` float32 centres ``(x, y)``, in input pixels, of the blocks ``(1, D, Hb, Wb)``, row-major."""
    ys = (torch.ones_like(blocks[0, 0, :, 0], dtype=torch.float32).cumsum(0) - 1.0) * step + block_pixels / 2
    xs = (torch.ones_like(blocks[0, 0, 0, :], dtype=torch.float32).cumsum(0) - 1.0) * step + block_pixels / 2
    grid_x = xs[None, :].expand(ys.shape[0], -1) / scale
    grid_y = ys[:, None].expand(-1, xs.shape[0]) / scale
    return torch.stack([grid_x, grid_y], -1).reshape(-1, 2)


def hog_pyramid(image: torch.Tensor, cell: int = 8, step: int = 4, scales: Sequence[float] = (1.0, 2 ** -0.5),
                orientations: int = HOG_ORIENTATIONS) -> list[HogLevel]:
    """HOG blocks of every pyramid level of one image; levels too small for a block are skipped.

    Args:
        image: ``(1, C, H, W)`` in [0, 1], C = 3 or 1.
    Returns:
        one :class:`HogLevel` per kept scale.

    >>> [tuple(l.descriptors.shape) for l in hog_pyramid(torch.rand(1, 3, 32, 40))]
    [(35, 36), (8, 36)]
    """
    check_shape(image, "1,C,H,W", "image")
    levels = []
    block_pixels = HOG_BLOCK_CELLS * cell
    for s in scales:
        h, w = int(math.floor(image.shape[-2] * s)), int(math.floor(image.shape[-1] * s))
        if h < block_pixels or w < block_pixels:
            continue
        blocks = hog_blocks(hog_cells(resize_level(image, s), cell, step, orientations), cell // step)
        centres = block_centres(blocks, step, block_pixels, s)
        levels.append(HogLevel(blocks[0].reshape(blocks.shape[1], -1).t(), centres, s))
    return levels


class HOG(nn.Module):
    """Module form of :func:`hog_pyramid` with its settings."""

    def __init__(self, cell: int = 8, step: int = 4, scales_per_octave: int = 2, octaves: int = 1,
                 orientations: int = HOG_ORIENTATIONS) -> None:
        super().__init__()
        if cell % step:
            raise ValueError(f"step: must divide the cell size {cell}, got {step}")
        self.cell, self.step, self.orientations = int(cell), int(step), int(orientations)
        self.scales = pyramid_scales(scales_per_octave, octaves)

    @property
    def dim(self) -> int:
        """Length of one block descriptor (36 for 9 orientations)."""
        return HOG_BLOCK_CELLS * HOG_BLOCK_CELLS * self.orientations

    def forward(self, image: torch.Tensor) -> list[HogLevel]:
        return hog_pyramid(image, self.cell, self.step, self.scales, self.orientations)
