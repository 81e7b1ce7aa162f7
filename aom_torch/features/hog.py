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
    bit. Given boxes, :func:`hog_pyramid` computes each level only on the window of blocks whose
    centres can lie in the boxes' bounding rectangle, plus the one pixel the centred differences
    read and the pixels that the pre-blur and resampling of the window read: every value is the
    one the whole level gives, elementwise the same operations (cell sums and block norms may
    differ in the last bit, as their reductions run over other sizes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from aom_torch.features import _fast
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
    if x.shape[1] not in (1, 3):
        raise ValueError(f"image: expected 1 or 3 channels, got {x.shape[1]}")
    if torch.jit.is_tracing():
        g_row = F.pad(x[:, :, 2:, :] - x[:, :, :-2, :], (0, 0, 1, 1))
        g_col = F.pad(x[:, :, :, 2:] - x[:, :, :, :-2], (1, 1, 0, 0))
        mag = _hypot(g_row, g_col)
    else:
        # the same values with fewer passes: differences written into zeroed buffers, the
        # magnitude's float64 sum of squares in place (see _hypot)
        # contiguous like F.pad's output: torch.hypot's last bit depends on the memory layout
        # (vectorised or not), and that bit decides ties between channels
        g_row, g_col = x.new_zeros(x.shape), x.new_zeros(x.shape)
        torch.sub(x[:, :, 2:, :], x[:, :, :-2, :], out=g_row[:, :, 1:-1, :])
        torch.sub(x[:, :, :, 2:], x[:, :, :, :-2], out=g_col[:, :, :, 1:-1])
        if x.dtype == torch.float64 and x.device.type == "cpu":
            # numpy's hypot, the one skimage calls: torch.hypot's vectorised loop (contiguous
            # tensors) can differ in the last bit, which flips ties between channels
            mag = torch.from_numpy(np.hypot(g_row.numpy(), g_col.numpy()))
        elif x.dtype == torch.float64:
            mag = torch.hypot(g_row, g_col)
        else:
            a = g_row.to(torch.float64)
            sq = a.mul_(a)
            b = g_col.to(torch.float64)
            mag = sq.addcmul_(b, b).sqrt_().to(x.dtype)
    if x.shape[1] == 1:
        return g_row, g_col, mag
    # the first channel of largest magnitude (numpy's argmax), by two selections
    one = mag[:, 1:2] > mag[:, 0:1]
    m01 = torch.maximum(mag[:, 0:1], mag[:, 1:2])
    two = mag[:, 2:3] > m01
    if torch.jit.is_tracing():
        # onnxruntime's Where is slow: select by 0/1 weights instead (x * 1 + 0 + 0 is x exactly;
        # only the sign of a zero gradient may change, which no later step looks at)
        w2 = two.to(x.dtype)
        w1 = (one & ~two).to(x.dtype)
        w0 = 1.0 - w1 - w2

        def pick_graph(g: torch.Tensor) -> torch.Tensor:
            return g[:, 0:1] * w0 + g[:, 1:2] * w1 + g[:, 2:3] * w2

        return pick_graph(g_row), pick_graph(g_col), mag.amax(1, keepdim=True)

    # eager: the channel index once, then gathers (half the time of nested wheres)
    channel = torch.where(two, 2, one.to(torch.int64))
    return g_row.gather(1, channel), g_col.gather(1, channel), torch.maximum(m01, mag[:, 2:3])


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
    half = orientations // 2
    if not torch.jit.is_tracing():
        # eager: |c| is |g_col|, and c > 0 exactly when g_col has g_row's sign (or g_row = 0 and
        # g_col != 0); the same comparisons counted in one byte per pixel
        v64, c64 = g_row.abs().to(torch.float64), g_col.abs().to(torch.float64)
        ge = torch.zeros_like(g_row, dtype=torch.uint8)
        edge = torch.empty_like(c64)
        for k in range(1, half + 1):
            torch.mul(c64, math.tan(k * math.pi / orientations), out=edge)
            ge.add_(v64 >= edge)
        right = (g_col * torch.sign(g_row) > 0) | ((g_row == 0) & (g_col != 0))
        return torch.where(right, ge, (orientations - 1) - ge).to(torch.int64)
    v = g_row.abs()
    c = g_col * torch.sign(g_row) + (g_row == 0).to(g_col.dtype) * g_col.abs()   # column gradient after the fold
    v64, c64 = v.to(torch.float64), c.abs().to(torch.float64)
    ge = torch.zeros_like(v, dtype=torch.int64)
    for k in range(1, half + 1):       # one image-sized pass per edge, no (edges, ...) temporaries
        ge = ge + (v64 >= math.tan(k * math.pi / orientations) * c64).to(torch.int64)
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
    h, w = image.shape[-2:]
    if h < cell or w < cell:
        raise ValueError(f"image: HOG needs at least {cell}x{cell} pixels, got {h}x{w}")
    return _cells(*hog_gradients(image), cell, step, orientations)


def _cells(g_row: torch.Tensor, g_col: torch.Tensor, magnitude: torch.Tensor, cell: int, step: int,
           orientations: int) -> torch.Tensor:
    """:func:`hog_cells` from the gradients of the strongest channel (``(B, 1, H, W)`` each)."""
    bsz, _, h, w = magnitude.shape
    device = magnitude.device
    bins = orientation_bins(g_row, g_col, orientations)
    th, tw = h // step, w // step
    if torch.jit.is_tracing() and bsz == 1:
        # the eager scatter-add below with symbolic sizes (one ScatterElements-add node, not a
        # one-hot (O, H, W) vote image): the tile grid's shape comes from a pooled image
        grid = F.avg_pool2d(magnitude, step, step)                                   # (1, 1, th, tw)
        th_, tw_ = (torch.ones_like(grid[0, 0, :, 0], dtype=torch.int64).sum(),
                    torch.ones_like(grid[0, 0, 0, :], dtype=torch.int64).sum())
        rows = torch.arange(th_ * step, device=device)
        cols = torch.arange(tw_ * step, device=device)
        tile = (torch.div(rows, step, rounding_mode="floor")[:, None] * tw_
                + torch.div(cols, step, rounding_mode="floor")[None, :])
        zero = torch.zeros_like(th_)
        b = _crop(_crop(bins[0, 0], 0, zero, th_ * step), 1, zero, tw_ * step)
        m = _crop(_crop(magnitude[0, 0], 0, zero, th_ * step), 1, zero, tw_ * step)
        index = (b * (th_ * tw_) + tile).reshape(-1)
        sums = torch.zeros_like(grid.reshape(-1)).repeat(orientations).scatter_add(0, index, m.reshape(-1))
        tiles = sums.reshape(1, orientations, -1, 1).reshape_as(grid.expand(-1, orientations, -1, -1))
    elif torch.jit.is_tracing():
        # graph-friendly: one-hot votes, mean over step x step tiles (sizes stay symbolic)
        votes = torch.zeros_like(magnitude).repeat(1, orientations, 1, 1).scatter(1, bins, magnitude)
        tiles = F.avg_pool2d(votes, step, step) * float(step * step)
    else:
        # eager: the tile sums by one scatter-add, without a (B, O, H, W) vote image
        rows = torch.arange(th * step, device=device) // step
        cols = torch.arange(tw * step, device=device) // step
        tile = (rows[:, None] * tw + cols[None, :]).reshape(-1)
        index = torch.arange(bsz, device=device)[:, None] * orientations + bins[:, 0, :th * step, :tw * step].reshape(bsz, -1)
        index = index * (th * tw) + tile[None]
        sums = torch.zeros(bsz * orientations * th * tw, dtype=magnitude.dtype, device=device)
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
    r = _blur_radius(sigma)
    g = _blur_weights(sigma)
    x = F.pad(image, (r, r, r, r), mode="reflect" if min(image.shape[-2:]) > r else "replicate")
    n = 2 * r
    y = sum(g[k] * x[:, :, k:(k - n) or None, :] for k in range(n + 1))      # negative ends: sizes stay symbolic
    return sum(g[k] * y[:, :, :, k:(k - n) or None] for k in range(n + 1))


def _blur_weights(sigma: float) -> list[float]:
    """The ``2 ceil(2 sigma) + 1`` normalised Gaussian weights of :func:`_blur` (Python floats)."""
    r = _blur_radius(sigma)
    g = [math.exp(-0.5 * (t / sigma) ** 2) for t in range(-r, r + 1)]
    return [v / sum(g) for v in g]


def bilinear_resize(image: torch.Tensor, scale: float) -> torch.Tensor:
    """Bilinear resampling by ``scale`` without corner alignment (``F.interpolate(...,
    align_corners=False)`` semantics, output ``floor(H s) x floor(W s)``), written with gathers.

    The same elementwise float32 operations run in eager PyTorch and in the exported ONNX graph,
    so both give the same bits (onnxruntime's ``Resize`` rounds source coordinates differently,
    about 1e-5 on 640x480, which moves some HOG blocks across codebook boundaries).
    """
    rows = torch.ones_like(image[0, 0, :, 0], dtype=torch.float32).sum()
    cols = torch.ones_like(image[0, 0, 0, :], dtype=torch.float32).sum()
    return _bilinear_gather(image, _bilinear_axis(rows, scale, image), _bilinear_axis(cols, scale, image))


def _bilinear_axis(n_in: torch.Tensor, scale: float,
                   like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Source indices ``i0, i1`` and weights of ``i1`` of every output row (column) of :func:`bilinear_resize`."""
    n_out = torch.floor(n_in * scale).to(torch.int64)
    src = ((torch.arange(n_out, device=like.device).to(torch.float32) + 0.5) / scale - 0.5).clamp(min=0.0)
    i0 = torch.floor(src)
    frac = (src - i0).to(like.dtype)
    i0 = i0.to(torch.int64)
    i1 = torch.minimum(i0 + 1, n_in.to(torch.int64) - 1)
    return i0, i1, frac


def _bilinear_axis_numpy(n_in: int, scale: float, start: int, end: int) -> list[np.ndarray]:
    """Entries ``[start, end)`` of :func:`_bilinear_axis`'s maps ``[i0, i1, frac]``, computed with the
    same float32 operations in numpy."""
    n_out = int(np.floor(np.float32(n_in) * np.float32(scale)))
    k = np.arange(start, min(end, n_out), dtype=np.float32)
    src = np.maximum((k + np.float32(0.5)) / np.float32(scale) - np.float32(0.5), np.float32(0.0))
    i0 = np.floor(src)
    frac = src - i0
    i0 = i0.astype(np.int64)
    return [i0, np.minimum(i0 + 1, n_in - 1), frac]


def _bilinear_gather(image: torch.Tensor, rows: tuple, cols: tuple) -> torch.Tensor:
    """Interpolate ``image`` at the ``(i0, i1, frac)`` row and column maps of :func:`_bilinear_axis`."""
    r0, r1, fr = rows
    c0, c1, fc = cols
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
    return bilinear_resize(_blur(image, _pre_blur(scale)), scale)


def _pre_blur(scale: float) -> float:
    return 0.5 * math.sqrt(1.0 / (scale * scale) - 1.0)


def _blur_radius(sigma: float) -> int:
    return max(1, int(math.ceil(2 * sigma)))


def _resize_window(image: torch.Tensor, scale: float, r0: int, r1: int, c0: int, c1: int) -> torch.Tensor:
    """Rows ``[r0, r1)`` and columns ``[c0, c1)`` of :func:`resize_level`, with the same values,
    blurring and resampling only the input pixels they depend on."""
    if scale == 1.0:
        return image[..., r0:r1, c0:c1]
    h, w = image.shape[-2:]
    sigma = _pre_blur(scale)
    rad = _blur_radius(sigma)
    fast = _fast.usable(image)
    if fast:        # the maps' float32 operations in numpy, only for the rows / columns asked for
        rows, cols = _bilinear_axis_numpy(h, scale, r0, r1), _bilinear_axis_numpy(w, scale, c0, c1)
    else:
        rows = [t[r0:r1] for t in _bilinear_axis(torch.tensor(float(h), device=image.device), scale, image)]
        cols = [t[c0:c1] for t in _bilinear_axis(torch.tensor(float(w), device=image.device), scale, image)]
    # blurred pixels needed, then the input pixels the blur reads (its padding stays outside them)
    a0, a1 = max(0, int(rows[0].min()) - rad), min(h, int(rows[1].max()) + 1 + rad)
    b0, b1 = max(0, int(cols[0].min()) - rad), min(w, int(cols[1].max()) + 1 + rad)
    if min(a1 - a0, b1 - b0) <= rad:                       # too small for reflect padding: whole level
        return resize_level(image, scale)[..., r0:r1, c0:c1]
    rows[0], rows[1] = rows[0] - a0, rows[1] - a0
    cols[0], cols[1] = cols[0] - b0, cols[1] - b0
    if fast:
        return _fast.blur_gather(image, a0, a1, b0, b1, _blur_weights(sigma), rows, cols)
    blurred = _blur(image[..., a0:a1, b0:b1], sigma)
    return _bilinear_gather(blurred, tuple(rows), tuple(cols))


@dataclass
class HogLevel:
    """Blocks of one pyramid level: ``descriptors (N, 36)``, ``centres (N, 2)`` as ``(x, y)`` input pixels."""

    descriptors: torch.Tensor
    centres: torch.Tensor
    scale: float
    index: Optional[torch.Tensor] = None
    """``(N,)`` int64 row-major index of each block on the whole level's block grid (windowed levels)."""


def block_centres(blocks: torch.Tensor, step: int, block_pixels: int, scale: float) -> torch.Tensor:
    """``(Hb * Wb, 2)`` float32 centres ``(x, y)``, in input pixels, of the blocks ``(1, D, Hb, Wb)``, row-major."""
    ys = (torch.ones_like(blocks[0, 0, :, 0], dtype=torch.float32).cumsum(0) - 1.0) * step + block_pixels / 2
    xs = (torch.ones_like(blocks[0, 0, 0, :], dtype=torch.float32).cumsum(0) - 1.0) * step + block_pixels / 2
    grid_x = xs[None, :].expand(ys.shape[0], -1) / scale
    grid_y = ys[:, None].expand(-1, xs.shape[0]) / scale
    return torch.stack([grid_x, grid_y], -1).reshape(-1, 2)


def hog_pyramid(image: torch.Tensor, cell: int = 8, step: int = 4, scales: Sequence[float] = (1.0, 2 ** -0.5),
                orientations: int = HOG_ORIENTATIONS, boxes: Optional[torch.Tensor] = None) -> list[HogLevel]:
    """HOG blocks of every pyramid level of one image; levels too small for a block are skipped.

    Args:
        image: ``(1, C, H, W)`` in [0, 1], C = 3 or 1.
        boxes: optional ``(D, 4)`` pixel boxes ``[x0, y0, x1, y1]``: then each level is computed
            only on the rectangle of the blocks whose centre lies in the boxes' bounding
            rectangle (the same values as on the whole level), and only those blocks are returned.
    Returns:
        one :class:`HogLevel` per kept scale.

    >>> [tuple(l.descriptors.shape) for l in hog_pyramid(torch.rand(1, 3, 32, 40))]
    [(35, 36), (8, 36)]
    """
    check_shape(image, "1,C,H,W", "image")
    if boxes is not None:
        check_shape(boxes, "D,4", "boxes")
    levels = []
    block_pixels = HOG_BLOCK_CELLS * cell
    for s in scales:
        h, w = int(math.floor(image.shape[-2] * s)), int(math.floor(image.shape[-1] * s))
        if h < block_pixels or w < block_pixels:
            continue
        if boxes is not None:
            if torch.jit.is_tracing():
                levels.append(_level_in_boxes_graph(image, s, cell, step, orientations, boxes, h, w))
            else:
                levels.append(_level_in_box_groups(image, s, cell, step, orientations, boxes, h, w))
            continue
        blocks = hog_blocks(hog_cells(resize_level(image, s), cell, step, orientations), cell // step)
        centres = block_centres(blocks, step, block_pixels, s)
        levels.append(HogLevel(blocks[0].reshape(blocks.shape[1], -1).t(), centres, s))
    return levels


WINDOW_OVERHEAD_PIXELS = 64 * 64
"""A separate window per group of boxes costs about this many pixels' work in fixed overhead."""


def box_groups(boxes: Sequence[Sequence[float]], margin: float = 0.0,
               overhead: float = WINDOW_OVERHEAD_PIXELS) -> list[list[int]]:
    """Groups of boxes that share one computing window: the rectangles (grown by ``margin``)
    of two groups are merged while one rectangle around both costs no more than the two
    (areas plus ``overhead`` per window). Far-apart boxes then get their own small windows
    instead of one window spanning the whole frame; overlapping or nearby ones share one.

    >>> box_groups([[0, 0, 10, 10], [2, 2, 12, 12], [300, 300, 400, 400]], overhead=0)
    [[0, 1], [2]]
    """
    rects = [[float(b[0]) - margin, float(b[1]) - margin, float(b[2]) + margin, float(b[3]) + margin]
             for b in boxes]
    groups = [[i] for i in range(len(rects))]

    def area(r: list[float]) -> float:
        return max(0.0, r[2] - r[0]) * max(0.0, r[3] - r[1])

    merged = True
    while merged and len(groups) > 1:
        merged = False
        for a in range(len(groups)):
            for b in range(a + 1, len(groups)):
                ra, rb = rects[a], rects[b]
                joint = [min(ra[0], rb[0]), min(ra[1], rb[1]), max(ra[2], rb[2]), max(ra[3], rb[3])]
                if area(joint) <= area(ra) + area(rb) + overhead:
                    rects[a], groups[a] = joint, sorted(groups[a] + groups[b])
                    del rects[b], groups[b]
                    merged = True
                    break
            if merged:
                break
    return sorted(groups)


def _level_in_box_groups(image: torch.Tensor, s: float, cell: int, step: int, orientations: int,
                         boxes: torch.Tensor, h: int, w: int) -> HogLevel:
    """:func:`_level_in_boxes` on one window per group of boxes (:func:`box_groups`): the blocks
    of all windows, each once, in the order of the whole level's grid."""
    groups = box_groups(boxes.tolist(), margin=HOG_BLOCK_CELLS * cell / 2 / s)
    if len(groups) == 1:
        return _level_in_boxes(image, s, cell, step, orientations, boxes, h, w)
    parts = [_level_in_boxes(image, s, cell, step, orientations, boxes[g], h, w) for g in groups]
    parts = [p for p in parts if p.descriptors.shape[0]]
    if not parts:
        return _level_in_boxes(image, s, cell, step, orientations, boxes[:0], h, w)
    index = torch.cat([p.index for p in parts])
    # a block in two windows is taken from the first; then the whole level's row-major order
    order = torch.argsort(index, stable=True)
    sorted_index = index[order]
    first = torch.ones_like(sorted_index, dtype=torch.bool)
    first[1:] = sorted_index[1:] != sorted_index[:-1]
    pick = order[first]
    return HogLevel(torch.cat([p.descriptors for p in parts])[pick], torch.cat([p.centres for p in parts])[pick], s,
                    index[pick])


def _level_in_boxes(image: torch.Tensor, s: float, cell: int, step: int, orientations: int, boxes: torch.Tensor,
                    h: int, w: int) -> HogLevel:
    """The blocks of level ``s`` (``h x w`` pixels) in the rows and columns of blocks whose
    centres can lie in a box, computed on that window of the level plus one pixel for the gradients."""
    block_pixels = HOG_BLOCK_CELLS * cell
    r = cell // step
    if s != 1.0:
        # the level's size as resize_level makes it (float32 product, see _bilinear_axis)
        h = int(torch.floor(torch.tensor(float(image.shape[-2])) * s))
        w = int(torch.floor(torch.tensor(float(image.shape[-1])) * s))
        if h < block_pixels or w < block_pixels:
            return HogLevel(image.new_zeros(0, HOG_BLOCK_CELLS * HOG_BLOCK_CELLS * orientations),
                            image.new_zeros(0, 2, dtype=torch.float32), s,
                            torch.zeros(0, dtype=torch.int64, device=image.device))
    nby, nbx = (h - cell) // step + 1 - r, (w - cell) // step + 1 - r        # blocks per column / row
    # centres as block_centres computes them (float32, input pixels), by the same float32
    # operations in numpy: a few small arrays, microseconds each instead of a tensor op's overhead
    ys, xs = (_block_coords(n, step, block_pixels, s) for n in (nby, nbx))
    b = boxes.detach().to(torch.float32).cpu().numpy()
    in_y = np.flatnonzero(((ys[None] >= b[:, 1:2]) & (ys[None] < b[:, 3:4])).any(0))
    in_x = np.flatnonzero(((xs[None] >= b[:, 0:1]) & (xs[None] < b[:, 2:3])).any(0))
    dim = HOG_BLOCK_CELLS * HOG_BLOCK_CELLS * orientations
    if len(in_y) == 0 or len(in_x) == 0:
        return HogLevel(image.new_zeros(0, dim), image.new_zeros(0, 2, dtype=torch.float32), s,
                        torch.zeros(0, dtype=torch.int64, device=image.device))
    i0, i1 = int(in_y[0]), int(in_y[-1]) + 1
    j0, j1 = int(in_x[0]), int(in_x[-1]) + 1
    # level pixels of these blocks, plus the neighbours their centred differences read
    y0, y1 = i0 * step, (i1 - 1) * step + block_pixels
    x0, x1 = j0 * step, (j1 - 1) * step + block_pixels
    wy0, wy1, wx0, wx1 = max(0, y0 - 1), min(h, y1 + 1), max(0, x0 - 1), min(w, x1 + 1)
    window = _resize_window(image, s, wy0, wy1, wx0, wx1)
    if _fast.usable(window) and window.shape[1] in (1, 3):
        desc = _fast.hog_window_blocks(window, y0 - wy0, x0 - wx0, y1 - y0, x1 - x0, cell, step, orientations)
    else:
        grads = [g[..., y0 - wy0:y1 - wy0, x0 - wx0:x1 - wx0] for g in hog_gradients(window)]
        blocks = hog_blocks(_cells(*grads, cell, step, orientations), r)
        desc = blocks[0].reshape(blocks.shape[1], -1).t()
    gxx, gyy = np.meshgrid(xs[j0:j1], ys[i0:i1])
    centres = torch.from_numpy(np.stack([gxx, gyy], -1).reshape(-1, 2)).to(image.device)
    index = torch.from_numpy((np.arange(i0, i1)[:, None] * nbx + np.arange(j0, j1)[None, :]).reshape(-1))
    return HogLevel(desc, centres, s, index.to(image.device))


def _block_coords(n: int, step: int, block_pixels: int, s: float) -> np.ndarray:
    """``(n,)`` float32 block-centre coordinates ``(i step + block_pixels / 2) / s`` in input pixels,
    the float32 operations of :func:`block_centres` in numpy."""
    return (np.arange(n, dtype=np.float32) * np.float32(step) + np.float32(block_pixels / 2)) / np.float32(s)


def _first_last(mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """First index and one past the last of the True entries of a 1-D mask, as tensors (the
    whole range when there is none); traceable with symbolic sizes."""
    n = torch.ones_like(mask, dtype=torch.int64).sum()
    m = mask.to(torch.int64)
    first = m.argmax()
    end = n - m.flip(0).argmax()
    none = m.max() == 0
    return torch.where(none, torch.zeros_like(first), first), torch.where(none, n, end)


def _span(start: torch.Tensor, end: torch.Tensor) -> torch.Tensor:
    return torch.arange(start, end, device=start.device)


class _Crop(torch.autograd.Function):
    """``x`` narrowed to ``[start, end)`` along ``dim``; exported as one ONNX ``Slice`` with tensor
    bounds (the tracer would freeze them as constants): a copy of contiguous runs, where
    ``index_select`` over a span is a ``Gather`` of every element (several times slower in
    onnxruntime, above all along the last axis)."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, start: torch.Tensor, end: torch.Tensor, dim: int) -> torch.Tensor:
        return x.narrow(dim, int(start), int(end) - int(start)).contiguous()

    @staticmethod
    def symbolic(g, x, start, end, dim: int):
        zero = g.op("Constant", value_t=torch.tensor([0], dtype=torch.int64))
        as_1d = [g.op("Unsqueeze", g.op("Cast", t, to_i=7), zero) for t in (start, end)]    # 7: int64
        return g.op("Slice", x, *as_1d, g.op("Constant", value_t=torch.tensor([dim], dtype=torch.int64)))


def _crop(x: torch.Tensor, dim: int, start: torch.Tensor, end: torch.Tensor) -> torch.Tensor:
    """``x.index_select(dim, _span(start, end))`` (the same values) for the traced graph: a ``Slice``."""
    return _Crop.apply(x, start, end, dim % x.dim())


def _level_in_boxes_graph(image: torch.Tensor, s: float, cell: int, step: int, orientations: int, boxes: torch.Tensor,
                          h: int, w: int) -> HogLevel:
    """:func:`_level_in_boxes` with every window bound a tensor, for the traced (ONNX) graph:
    the sizes stay symbolic, so the graph computes each level only on the boxes' window."""
    block_pixels = HOG_BLOCK_CELLS * cell
    r = cell // step
    ones_r = torch.ones_like(image[0, 0, :, 0], dtype=torch.float32)
    ones_c = torch.ones_like(image[0, 0, 0, :], dtype=torch.float32)
    hs = torch.floor(ones_r.sum() * s).to(torch.int64)                 # level size, symbolic
    ws = torch.floor(ones_c.sum() * s).to(torch.int64)
    nby = torch.div(hs - cell, step, rounding_mode="floor") + 1 - r
    nbx = torch.div(ws - cell, step, rounding_mode="floor") + 1 - r
    ys = (torch.arange(nby, device=image.device).to(torch.float32) * step + block_pixels / 2) / s
    xs = ((torch.arange(nbx, device=image.device).to(torch.float32)) * step + block_pixels / 2) / s
    b = boxes.to(torch.float32)
    i0, i1 = _first_last(((ys[None] >= b[:, 1:2]) & (ys[None] < b[:, 3:4])).any(0))
    j0, j1 = _first_last(((xs[None] >= b[:, 0:1]) & (xs[None] < b[:, 2:3])).any(0))
    y0, y1 = i0 * step, (i1 - 1) * step + block_pixels
    x0, x1 = j0 * step, (j1 - 1) * step + block_pixels
    zero = torch.zeros_like(y0)
    wy0, wy1 = torch.maximum(y0 - 1, zero), torch.minimum(y1 + 1, hs)
    wx0, wx1 = torch.maximum(x0 - 1, zero), torch.minimum(x1 + 1, ws)
    if s == 1.0:
        window = _crop(_crop(image, 2, wy0, wy1), 3, wx0, wx1)
    else:
        sigma = _pre_blur(s)
        rad = _blur_radius(sigma)
        rr0, rr1, fr = (t.index_select(0, _span(wy0, wy1)) for t in _bilinear_axis(ones_r.sum(), s, image))
        cc0, cc1, fc = (t.index_select(0, _span(wx0, wx1)) for t in _bilinear_axis(ones_c.sum(), s, image))
        hin, win = ones_r.sum().to(torch.int64), ones_c.sum().to(torch.int64)
        a0, a1 = torch.clamp(rr0.min() - rad, min=0), torch.minimum(rr1.max() + 1 + rad, hin)
        b0, b1 = torch.clamp(cc0.min() - rad, min=0), torch.minimum(cc1.max() + 1 + rad, win)
        blurred = _blur(_crop(_crop(image, 2, a0, a1), 3, b0, b1), sigma)
        window = _bilinear_gather(blurred, (rr0 - a0, rr1 - a0, fr), (cc0 - b0, cc1 - b0, fc))
    grads = [_crop(_crop(g, 2, y0 - wy0, y1 - wy0), 3, x0 - wx0, x1 - wx0) for g in hog_gradients(window)]
    blocks = hog_blocks(_cells(*grads, cell, step, orientations), r)
    gy, gx = ys.index_select(0, _span(i0, i1)), xs.index_select(0, _span(j0, j1))
    centres = torch.stack([gx[None, :] + torch.zeros_like(gy)[:, None], gy[:, None] + torch.zeros_like(gx)[None, :]],
                          -1).reshape(-1, 2)
    return HogLevel(blocks[0].reshape(blocks.shape[1], -1).t(), centres, s)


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
