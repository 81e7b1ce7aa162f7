"""Compiled CPU kernels (numba) for the costliest eager stages of a frame's attribute features:
the HOG blocks of a window (gradients, orientation bins, cell sums, L2-Hys blocks), the pre-blur
and bilinear resampling of a HOG pyramid window, the MR8 basis convolutions and steering at the
sampled pixels, the best / runner-up search of nearest-centre quantisation and the region
histograms (exact counts, so bit for bit).

They compute what the torch code computes, operation for operation in the same float32 /
float64 arithmetic and order (no fast-math: no reassociation; fused multiply-adds only where
the CPU convolution uses them), so they give the torch path's values: bit for bit for the
resampling and the codes, within the last bit where torch's float32 ``sqrt`` and its vectorised
sums round differently (HOG block norms, MR8 edge and bar maxima). The MR8 convolutions match
torch bit for bit where its CPU ``conv2d`` accumulates in tap order (AVX-512 hosts) and within a
few ulp where its kernels sum in another order (AVX2 hosts).
The ONNX graph, CUDA, float64 and any machine without numba keep running the torch code. What
they save is the per-operation overhead and the memory passes of a few hundred small tensor
ops per HOG window, the zero-padded taps of the joint MR8 convolution and the filtering of
pixels no box samples, and the score matrix's extra reads in quantisation.

numba is optional (``pip install aom-torch[fast]``; the README's set-up installs it). Without it,
or with ``AOM_NUMBA=0`` in the environment, :data:`AVAILABLE` is False and nothing here is used.
Kernels compile on their first call (about 6 s for these; cached on disk where the package folder
or numba's user cache is writable, then about 0.5 s to load); the set-up script compiles them
ahead (``python -m aom_torch.core.jit``).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import torch

from aom_torch.core import jit

AVAILABLE = jit.AVAILABLE
"""Whether the compiled kernels are used (numba installed and not disabled by ``AOM_NUMBA=0``).
numba itself is imported on the first kernel call (it takes about 0.4 s to import)."""

_KERNELS = ("_reflect", "_sum_squares", "_top2_columns", "_nearest_in_chunk", "_nearest_pruned", "_hog_window", "_blur_gather",
            "_mr8_at", "_sample_cells", "_region_counts", "_pool2", "_u8_planes")


def _compile() -> None:
    """Replace the kernels below by their jitted dispatchers (:func:`aom_torch.core.jit.compile_kernels`)."""
    jit.compile_kernels(globals(), _KERNELS, fma_name="_fma32")


def _fma32(a, b, c):        # bound to a float32 fused multiply-add intrinsic by _compile
    return np.float32(a * b + c)


def usable(*tensors: torch.Tensor) -> bool:
    """True where the compiled path applies: numba available, eager mode (not a TorchScript trace,
    not torch.compile / torch.export), and every tensor a float32 CPU tensor without autograd."""
    if not AVAILABLE or torch.jit.is_tracing() or torch.compiler.is_compiling():
        return False
    return all(t.device.type == "cpu" and t.dtype == torch.float32 and not t.requires_grad for t in tensors)


def _top2_columns(s, best_v, second_v, best_i):
    """Per column of ``s (K, m)``: the best value, its index (the first of equal values) and the
    largest value of the others (equal to the best on an exact tie). Rows are taken four at a
    time, so each column's running best, runner-up and index are read and written once per four
    rows (the same comparisons in the same order as one row at a time)."""
    k, m = s.shape
    for j in range(m):
        best_v[j] = s[0, j]
        second_v[j] = -np.inf
        best_i[j] = 0
    r = 1
    while r + 4 <= k:
        s0, s1, s2, s3 = s[r], s[r + 1], s[r + 2], s[r + 3]
        for j in range(m):
            b = best_v[j]
            c = second_v[j]
            i = best_i[j]
            v = s0[j]
            c = max(c, min(b, v))
            i = r if v > b else i
            b = max(b, v)
            v = s1[j]
            c = max(c, min(b, v))
            i = r + 1 if v > b else i
            b = max(b, v)
            v = s2[j]
            c = max(c, min(b, v))
            i = r + 2 if v > b else i
            b = max(b, v)
            v = s3[j]
            c = max(c, min(b, v))
            i = r + 3 if v > b else i
            b = max(b, v)
            best_v[j] = b
            second_v[j] = c
            best_i[j] = i
        r += 4
    while r < k:
        row = s[r]
        for j in range(m):
            v = row[j]
            b = best_v[j]
            second_v[j] = max(second_v[j], min(b, v))
            best_i[j] = r if v > b else best_i[j]
            best_v[j] = max(b, v)
        r += 1


def _nearest_in_chunk(s, x_rows, i0, c64, cmax, tol_rel, best_v, second_v, best_i, codes):
    """Codes of the points ``i0 .. i0 + m`` from their scores ``s (K, m)``: the best score's centre,
    or, where the runner-up lies within the float32 error bound ``tol_rel (|x|^2 + max |c|^2)``
    of the best, the float64 nearest of the centres whose score is that close (as
    ``quantize._redecide_ties``, from the same scores instead of a second matrix product).
    ``tol_rel < 0``: no re-decision."""
    _top2_columns(s, best_v, second_v, best_i)
    k, m = s.shape
    d = c64.shape[1]
    for j in range(m):
        if tol_rel < 0:
            codes[i0 + j] = best_i[j]
            continue
        xn = np.float32(0.0)           # |x|^2, terms in coordinate order
        for q in range(d):
            xn += x_rows[i0 + j, q] * x_rows[i0 + j, q]
        tol = tol_rel * (xn + cmax)
        if best_v[j] - second_v[j] > tol:
            codes[i0 + j] = best_i[j]
            continue
        thr = best_v[j] - tol
        best_d = np.inf
        pick = best_i[j]
        for r in range(k):
            if s[r, j] >= thr:
                dist = 0.0
                for q in range(d):
                    diff = np.float64(x_rows[i0 + j, q]) - c64[r, q]
                    dist += diff * diff
                if dist < best_d:
                    best_d = dist
                    pick = r
        codes[i0 + j] = pick


PRUNE_MARGIN = 1e-9
"""Relative widening of the triangle-inequality bound of :func:`_nearest_pruned`: float64
distances are within ``(D + 3) eps ~ 1e-14`` (relative) of the exact ones for ``D`` up to ~100,
so a centre beyond the widened bound is farther than the best one by far more than rounding."""


def _nearest_pruned(x, c64, order, cdist, margin, codes):
    """Float64 nearest centre of each row of ``x (N, D)`` float32 (the first of equal distances),
    searching only near the previous row's code: ``order[c]`` lists all centres by increasing
    distance ``cdist[c]`` from centre ``c`` (float64). A centre ``c`` can be as near to ``x`` as the
    best ``b`` found so far only if ``|c - c0| <= |x - c0| + |x - b|`` (triangle inequality,
    ``c0`` the start); the scan of ``order[c0]`` stops at the first centre beyond that bound
    widened by ``margin`` (relative), which covers the rounding of every float64 distance, so
    every centre whose float64 distance could equal or beat the best is visited. Distances as
    :func:`_nearest_in_chunk` computes them (float64 differences squared, summed in coordinate
    order); the codes are the float64 nearest centres with exact ties to the lowest index,
    whatever the start (the pruning skips only centres strictly farther)."""
    n, d = x.shape
    k = c64.shape[0]
    grow = 1.0 + margin
    prev = 0
    for i in range(n):
        c0 = prev
        d0 = 0.0
        for q in range(d):
            diff = np.float64(x[i, q]) - c64[c0, q]
            d0 += diff * diff
        best = c0
        best_d = d0
        r0 = math.sqrt(d0)
        lim = (r0 + r0) * grow
        nb = order[c0]
        dist_row = cdist[c0]
        for t in range(k):
            if dist_row[t] > lim:
                break
            c = nb[t]
            if c == c0:
                continue
            dist = 0.0
            for q in range(d):
                diff = np.float64(x[i, q]) - c64[c, q]
                dist += diff * diff
            if dist < best_d or (dist == best_d and c < best):
                best = c
                best_d = dist
                lim = (r0 + math.sqrt(best_d)) * grow
        codes[i] = best
        prev = best


def nearest_pruned(x: torch.Tensor, table: tuple, codes: np.ndarray) -> None:
    """:func:`_nearest_pruned` of ``x (N, D)`` float32 CPU into ``codes (N,)`` int64; ``table``:
    ``(centres64 (K, D), order (K, K) int32, cdist (K, K) float64)`` from :func:`centre_table`."""
    _compile()
    c64, order, cdist = table
    _nearest_pruned(x.contiguous().numpy(), c64, order, cdist, PRUNE_MARGIN, codes)


def centre_table(centres: torch.Tensor) -> tuple:
    """``(centres64 (K, D), order (K, K) int32, cdist (K, K) float64)``: the centres in float64 and,
    per centre, all centres sorted by their float64 distance from it (``cdist``, increasing; ties
    by index) -- the table :func:`_nearest_pruned` scans (read-only arrays)."""
    c64 = np.ascontiguousarray(centres.detach().cpu().to(torch.float64).numpy())
    dist = np.sqrt(((c64[:, None, :] - c64[None, :, :]) ** 2).sum(-1))
    order = np.argsort(dist, axis=1, kind="stable").astype(np.int32)
    cdist = np.ascontiguousarray(np.take_along_axis(dist, order.astype(np.int64), 1))
    for a in (c64, order, cdist):
        a.flags.writeable = False
    return c64, np.ascontiguousarray(order), cdist


def nearest_in_chunk(scores: torch.Tensor, x_rows: torch.Tensor, i0: int, centres64: np.ndarray, cmax: float,
                     tol_rel: float, work: tuple, codes: np.ndarray) -> None:
    """:func:`_nearest_in_chunk` on torch/numpy operands: ``scores (K, m)`` float32, ``x_rows (N, D + 1)``
    (the points with a 1 appended), ``centres64 (K, D)`` float64, ``work`` three ``(>= m,)`` scratch arrays
    (float32, float32, int32), ``codes (N,)`` int64 (written at ``i0 .. i0 + m``)."""
    _compile()
    m = int(scores.shape[1])
    bv, sv, bi = (w[:m] for w in work)
    _nearest_in_chunk(scores.numpy(), x_rows.numpy(), i0, centres64, np.float32(cmax), np.float32(tol_rel),
                      bv, sv, bi, codes)


def _sum_squares(v):
    """Sum of squares in the order of torch's vectorised CPU sum over a channel axis: running
    sums of 16 terms added into a second accumulator, the rest summed apart and added last."""
    n = v.shape[0]
    outer = np.float32(0.0)
    i = 0
    while i + 16 <= n:
        part = np.float32(0.0)
        for q in range(i, i + 16):
            part += v[q] * v[q]
        outer += part
        i += 16
    tail = np.float32(0.0)
    for q in range(i, n):
        tail += v[q] * v[q]
    return tail + outer


def _hog_window(win, oy, ox, hh, ww, cell, step, norient, tans, eps2, clip, out):
    """HOG blocks of the ``hh x ww`` area at ``(oy, ox)`` of ``win (C, H, W)``; gradients read
    ``win`` one pixel around the area and are zero on ``win``'s own first/last row and column.

    The operations of :func:`aom_torch.features.hog.hog_gradients`, ``orientation_bins``,
    ``_cells`` (eager scatter-add order: tile sums in row-major pixel order) and ``hog_blocks``
    (L2-Hys), in the same arithmetic. ``out``: ``(nby * nbx, 4 norient)`` float32, blocks row-major.
    """
    nch, h, w = win.shape
    th, tw = hh // step, ww // step
    nr, nc = th * step, tw * step
    tiles = np.zeros((norient, th, tw), np.float32)
    half = tans.shape[0]
    t0 = tans[0] if half > 0 else 0.0
    t1 = tans[1] if half > 1 else 0.0
    t2 = tans[2] if half > 2 else 0.0
    t3 = tans[3] if half > 3 else 0.0
    ga = np.zeros((3, nc), np.float32)         # row / column gradients per channel
    gb = np.zeros((3, nc), np.float32)
    gm = np.zeros((3, nc), np.float32)         # magnitudes (float32 of the float64 hypot)
    gr = np.empty(nc, np.float32)
    gc = np.empty(nc, np.float32)
    mag = np.empty(nc, np.float32)
    obin = np.empty(nc, np.int32)
    # columns whose column gradient is zero (first / last column of the window)
    jlo = 1 - ox if ox < 1 else 0
    jhi = min(nc, w - 1 - ox)
    for i in range(nr):
        wi = oy + i
        ti = i // step
        interior = 0 < wi < h - 1
        for c in range(nch):
            mid = win[c, wi]
            a = ga[c]
            b = gb[c]
            m = gm[c]
            b[:] = 0.0
            bb = b[jlo:jhi]
            right_ = mid[ox + jlo + 1:ox + jhi + 1]
            left_ = mid[ox + jlo - 1:ox + jhi - 1]
            for j in range(bb.shape[0]):
                bb[j] = right_[j] - left_[j]
            if interior:
                up = win[c, wi + 1, ox:ox + nc]     # slices indexed from 0: no wraparound checks
                dn = win[c, wi - 1, ox:ox + nc]
                for j in range(nc):                 # row gradient and magnitude in one pass
                    av = up[j] - dn[j]
                    a[j] = av
                    a64 = np.float64(av)
                    b64 = np.float64(b[j])
                    m[j] = np.float32(math.sqrt(a64 * a64 + b64 * b64))
            else:
                a[:] = 0.0
                for j in range(nc):
                    b64 = np.float64(b[j])
                    m[j] = np.float32(math.sqrt(b64 * b64))
        if nch == 1:
            for j in range(nc):
                gr[j] = ga[0, j]
                gc[j] = gb[0, j]
                mag[j] = gm[0, j]
        else:
            # the first channel of largest magnitude
            ga0, ga1, ga2, gb0, gb1, gb2 = ga[0], ga[1], ga[2], gb[0], gb[1], gb[2]
            gm0, gm1, gm2 = gm[0], gm[1], gm[2]
            for j in range(nc):
                m0, m1, m2 = gm0[j], gm1[j], gm2[j]
                one = m1 > m0
                m01 = max(m0, m1)
                two = m2 > m01
                a0, a1, a2 = ga0[j], ga1[j], ga2[j]          # unconditional loads: the selects vectorise
                b0, b1, b2 = gb0[j], gb1[j], gb2[j]
                gr[j] = a2 if two else (a1 if one else a0)
                gc[j] = b2 if two else (b1 if one else b0)
                mag[j] = max(m01, m2)
        if half == 4:                          # 9 orientations: the four edge tests unrolled
            for j in range(nc):
                rv = gr[j]
                cv = gc[j]
                v64 = abs(np.float64(rv))
                c64 = abs(np.float64(cv))
                ge = (np.int32(v64 >= c64 * t0) + np.int32(v64 >= c64 * t1)
                      + np.int32(v64 >= c64 * t2) + np.int32(v64 >= c64 * t3))
                right = ((rv > 0) & (cv > 0)) | ((rv < 0) & (cv < 0)) | ((rv == 0) & (cv != 0))
                obin[j] = ge if right else np.int32(norient - 1) - ge
        else:
            for j in range(nc):
                rv = gr[j]
                cv = gc[j]
                v64 = abs(np.float64(rv))
                c64 = abs(np.float64(cv))
                ge = np.int32(0)
                for q in range(half):
                    ge += np.int32(v64 >= c64 * tans[q])
                right = ((rv > 0) & (cv > 0)) | ((rv < 0) & (cv < 0)) | ((rv == 0) & (cv != 0))
                obin[j] = ge if right else np.int32(norient - 1) - ge
        j = 0
        for tj in range(tw):
            for q in range(step):
                tiles[obin[j], ti, tj] += mag[j]
                j += 1
    r = cell // step
    nhc, nwc = th - r + 1, tw - r + 1
    area = np.float32(cell * cell)
    cells = np.empty((norient, nhc, nwc), np.float32)
    for o in range(norient):
        for y in range(nhc):
            for x in range(nwc):
                acc = tiles[o, y, x]
                for dy in range(r):
                    for dx in range(r):
                        if dy or dx:
                            acc = acc + tiles[o, y + dy, x + dx]
                cells[o, y, x] = acc / area
    nby, nbx = nhc - r, nwc - r
    blk = np.empty(4 * norient, np.float32)
    for by in range(nby):
        for bx in range(nbx):
            for o in range(norient):
                blk[o] = cells[o, by, bx]
                blk[norient + o] = cells[o, by, bx + r]
                blk[2 * norient + o] = cells[o, by + r, bx]
                blk[3 * norient + o] = cells[o, by + r, bx + r]
            nrm = np.float32(math.sqrt(_sum_squares(blk) + eps2))
            for q in range(4 * norient):
                blk[q] = min(blk[q] / nrm, clip)
            nrm = np.float32(math.sqrt(_sum_squares(blk) + eps2))
            row = by * nbx + bx
            for q in range(4 * norient):
                out[row, q] = blk[q] / nrm


def hog_window_blocks(window: torch.Tensor, oy: int, ox: int, hh: int, ww: int, cell: int, step: int,
                      orientations: int, eps: float = 1e-5) -> torch.Tensor:
    """L2-Hys HOG blocks ``(nby * nbx, 4 orientations)`` of the ``hh x ww`` area at ``(oy, ox)`` of
    ``window (1, C, H, W)`` float32, as ``hog_blocks(_cells(*gradients cropped to the area))``."""
    _compile()
    win = window[0].contiguous().numpy()
    r = cell // step
    nby, nbx = hh // step - 2 * r + 1, ww // step - 2 * r + 1
    out = np.empty((max(nby, 0) * max(nbx, 0), 4 * orientations), np.float32)
    if nby <= 0 or nbx <= 0:
        return torch.from_numpy(out)
    tans = np.array([math.tan(k * math.pi / orientations) for k in range(1, orientations // 2 + 1)])
    _hog_window(win, oy, ox, hh, ww, cell, step, orientations, tans, np.float32(eps * eps), np.float32(0.2), out)
    return torch.from_numpy(out)


def _reflect(p, n):
    if p < 0:
        return -p
    if p >= n:
        return 2 * (n - 1) - p
    return p


def _blur_gather(img, a0, a1, b0, b1, g, r0, r1, fr, c0, c1, fc, out):
    """Separable Gaussian blur (weights ``g``, reflect padding) of ``img[:, a0:a1, b0:b1]``, then
    bilinear sampling at the row maps ``(r0, r1, fr)`` and column maps ``(c0, c1, fc)`` (relative
    to the window), as ``hog._blur`` followed by ``hog._bilinear_gather``: rows blurred first,
    terms summed from the first weight on, float32 throughout."""
    nch = img.shape[0]
    hh, ww = a1 - a0, b1 - b0
    taps = g.shape[0]
    rad = (taps - 1) // 2
    vb = np.empty((hh, ww), np.float32)
    hb = np.empty((hh, ww), np.float32)
    yrow = np.empty(ww, np.float32)
    one = np.float32(1.0)
    jlo, jhi = min(rad, ww), max(ww - rad, min(rad, ww))
    for c in range(nch):
        for i in range(hh):
            v = vb[i]
            v[:] = 0.0
            for k in range(taps):
                src = img[c, a0 + _reflect(i + k - rad, hh), b0:b1]
                gk = g[k]
                for j in range(ww):                # slices indexed from 0: no wraparound checks
                    v[j] = v[j] + gk * src[j]
        for i in range(hh):
            v = vb[i]
            out_row = hb[i]
            out_row[:] = 0.0
            dst = out_row[jlo:jhi]
            for k in range(taps):                  # interior: no reflection
                gk = g[k]
                sv = v[jlo + k - rad:jhi + k - rad]
                for j in range(dst.shape[0]):
                    dst[j] = dst[j] + gk * sv[j]
            for j in range(ww):
                if jlo <= j < jhi:
                    continue
                acc = np.float32(0.0)
                for k in range(taps):
                    acc = acc + g[k] * v[_reflect(j + k - rad, ww)]
                out_row[j] = acc
        for i in range(r0.shape[0]):
            wa = one - fr[i]
            wb = fr[i]
            for j in range(ww):
                yrow[j] = hb[r0[i], j] * wa + hb[r1[i], j] * wb
            for j in range(c0.shape[0]):
                out[c, i, j] = yrow[c0[j]] * (one - fc[j]) + yrow[c1[j]] * fc[j]


def blur_gather(image: torch.Tensor, a0: int, a1: int, b0: int, b1: int, weights, rows, cols) -> torch.Tensor:
    """``_bilinear_gather(_blur(image[..., a0:a1, b0:b1]), rows, cols)`` for ``image (1, C, H, W)``
    float32; ``weights`` the blur's (Python floats, used as float32 as torch does), ``rows`` /
    ``cols`` the ``(i0, i1, frac)`` maps relative to the window. Needs ``min(a1 - a0, b1 - b0)``
    above the blur radius (reflect padding)."""
    _compile()
    img = image[0].contiguous().numpy()
    r0, r1, fr = (np.ascontiguousarray(t) for t in rows)        # numpy arrays or CPU tensors
    c0, c1, fc = (np.ascontiguousarray(t) for t in cols)
    out = np.empty((img.shape[0], r0.shape[0], c0.shape[0]), np.float32)
    _blur_gather(img, a0, a1, b0, b1, np.asarray(weights, np.float32), r0, r1, fr, c0, c1, fc, out)
    return torch.from_numpy(out)[None]


def _mr8_at(x, r0, r1, c0, c1, kernels, taps, scales, iso2, rows, cols, out):
    """MR8 responses (``texton.mr8_responses``) of the grey image ``x (H, W)`` at the pixels
    ``(rows, cols)``, all inside ``[r0, r1) x [c0, c1)``; ``out (N, 2 S + 2)``.

    ``kernels (S + 1, 3, T)``: each scale's ``g, g', g''`` (first ``taps[s]`` entries), the last the
    isotropic scale; ``scales (S,)`` the sigmas. Reflect padding, a vertical then a horizontal
    1-D pass per basis response, terms accumulated by fused multiply-adds in tap order: what
    ``F.conv2d`` computes on AVX-512 CPUs, bit for bit (a few ulp off on AVX2, where torch's
    kernels sum in another order); then the steering formulas in float32.
    """
    h, w = x.shape
    ns = scales.shape[0]
    nr, nc = r1 - r0, c1 - c0
    # basis orders (a = rows, b = columns): oriented ix, ixx, iy, ixy, iyy; isotropic g, ixx, iyy
    basis = np.zeros((ns + 1, 5, nr, nc), np.float32)
    reach = (taps.max() - 1) // 2
    v0, v1 = max(0, c0 - reach), min(w, c1 + reach)      # columns the horizontal passes read
    vert = np.empty((3, v1 - v0), np.float32)
    for s in range(ns + 1):
        t = taps[s]
        r = (t - 1) // 2
        for i in range(nr):
            for a in range(3):
                if s == ns and a == 1:
                    continue
                v = vert[a]
                v[:] = 0.0
                for q in range(t):
                    kq = kernels[s, a, q]
                    src = x[_reflect(r0 + i + q - r, h), v0:v1]
                    for j in range(v1 - v0):
                        v[j] = _fma32(kq, src[j], v[j])
            # (row order, column order, output) of the basis responses; the isotropic scale uses
            # the first three entries of its tuple (the tuples have one type for numba)
            if s < ns:
                combos = ((0, 1, 0), (0, 2, 1), (1, 0, 2), (1, 1, 3), (2, 0, 4))
            else:
                combos = ((0, 0, 0), (0, 2, 1), (2, 0, 2), (2, 0, 2), (2, 0, 2))
            for ci in range(5 if s < ns else 3):
                a, b, o = combos[ci]
                dst = basis[s, o, i]
                src = vert[a]
                # interior columns without reflection, indexed from 0 (no wraparound checks)
                lo = max(0, r - c0)
                hi = max(lo, min(nc, w - r - c0))
                for q in range(t):
                    kq = kernels[s, b, q]
                    d = dst[lo:hi]
                    sv = src[c0 + lo + q - r - v0:c0 + hi + q - r - v0]
                    for j in range(hi - lo):
                        d[j] = _fma32(kq, sv[j], d[j])
                for j in range(nc):
                    if lo <= j < hi:
                        continue
                    acc = np.float32(0.0)
                    for q in range(t):
                        acc = _fma32(kernels[s, b, q], src[_reflect(c0 + j + q - r, w) - v0], acc)
                    dst[j] = acc
    half = np.float32(0.5)
    for n in range(rows.shape[0]):
        i, j = rows[n] - r0, cols[n] - c0
        for s in range(ns):
            sig = np.float32(scales[s])
            sig2 = np.float32(scales[s] * scales[s])
            ix, ixx, iy = basis[s, 0, i, j], basis[s, 1, i, j], basis[s, 2, i, j]
            ixy, iyy = basis[s, 3, i, j], basis[s, 4, i, j]
            e = ix * ix + iy * iy
            out[n, s] = sig * np.float32(math.sqrt(np.float64(e)))
            hd = half * (ixx - iyy)
            q2 = hd * hd + ixy * ixy
            out[n, ns + s] = sig2 * (half * (ixx + iyy) + np.float32(math.sqrt(np.float64(q2))))
        out[n, 2 * ns] = basis[ns, 0, i, j]
        out[n, 2 * ns + 1] = iso2 * (basis[ns, 1, i, j] + basis[ns, 2, i, j])


@lru_cache(maxsize=8)
def _mr8_kernels(sigmas: tuple, iso_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """``(S + 1, 3, T)`` float32 ``g, g', g''`` of each scale (zero-padded to the longest) and their
    tap counts, once per set of scales (read-only)."""
    from aom_torch.features.texton import gaussian_derivative_kernels

    ks = [gaussian_derivative_kernels(s) for s in (*sigmas, iso_sigma)]
    taps = np.array([k.shape[1] for k in ks], np.int64)
    kernels = np.zeros((len(ks), 3, int(taps.max())), np.float32)
    for i, k in enumerate(ks):
        kernels[i, :, :k.shape[1]] = k.numpy()
    kernels.flags.writeable = False
    taps.flags.writeable = False
    return kernels, taps


def mr8_at(gray: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor, sigmas, iso_sigma: float):
    """``mr8_responses(gray)[0][:, rows, cols].t()`` for ``gray (1, 1, H, W)`` float32, filtering only
    the rectangle of the pixels asked for (reflect padding at the image's borders); None where the
    image is too small for the torch path's joint reflect padding (then the caller runs torch)."""
    _compile()
    x = gray[0, 0].contiguous().numpy()
    kernels, taps = _mr8_kernels(tuple(float(s) for s in sigmas), float(iso_sigma))
    if min(x.shape) <= (int(taps.max()) - 1) // 2:
        return None
    rr = rows.contiguous().numpy().astype(np.int64)
    cc = cols.contiguous().numpy().astype(np.int64)
    out = np.empty((rr.shape[0], 2 * len(sigmas) + 2), np.float32)
    if rr.shape[0]:
        _mr8_at(x, int(rr.min()), int(rr.max()) + 1, int(cc.min()), int(cc.max()) + 1, kernels, taps,
                np.asarray(sigmas, np.float64), np.float32(iso_sigma * iso_sigma), rr, cc, out)
    return torch.from_numpy(out)


def _sample_cells(xs, ys, boxes, cols, rows, out):
    """``out[d, n]``: the cell ``row * cols + col`` of box ``d``'s sub-grid holding sample ``n``, or -1
    outside the box; float32 arithmetic of ``histograms._sample_cells``."""
    nb, n = out.shape
    fc = np.float32(cols)
    fr = np.float32(rows)
    for d in range(nb):
        x0, y0, x1, y1 = boxes[d, 0], boxes[d, 1], boxes[d, 2], boxes[d, 3]
        w = x1 - x0
        h = y1 - y0
        for i in range(n):
            x = xs[i]
            y = ys[i]
            if x >= x0 and x < x1 and y >= y0 and y < y1:
                col = min(max(math.floor((x - x0) * fc / w), 0), cols - 1)
                row = min(max(math.floor((y - y0) * fr / h), 0), rows - 1)
                out[d, i] = row * cols + col
            else:
                out[d, i] = -1


def _region_counts(codes, cells, ncells, out):
    """Normalised histograms ``out (D, 1 + ncells, K)`` of ``codes`` over each box (region 0) and its
    cells: counts, then each region divided by its total (at least 1), in float32."""
    nb, n = cells.shape
    k = out.shape[2]
    out[:] = 0.0
    for d in range(nb):
        for i in range(n):
            c = cells[d, i]
            if c >= 0:
                out[d, 1 + c, codes[i]] += 1.0
        for q in range(k):
            acc = np.float32(0.0)
            for c in range(ncells):
                acc += out[d, 1 + c, q]
            out[d, 0, q] = acc
        for r in range(1 + ncells):
            tot = np.float32(0.0)
            for q in range(k):
                tot += out[d, r, q]
            tot = max(tot, np.float32(1.0))
            for q in range(k):
                out[d, r, q] = out[d, r, q] / tot


def region_histograms(codes, points: torch.Tensor, boxes: torch.Tensor, num_codes, cols: int, rows: int):
    """``histograms.region_histograms`` (or ``_shared`` for a tuple of code arrays of the same samples):
    the samples' cells found once, then one counting pass per code array; the same float32 values
    (the counts are exact integers). Returns one ``(D, 1 + rows cols, K)`` tensor per code array."""
    _compile()
    pts = points.contiguous().numpy()
    b = boxes.to(torch.float32).contiguous().numpy()
    cells = np.empty((b.shape[0], pts.shape[0]), np.int8)
    _sample_cells(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]), b, cols, rows, cells)
    out = []
    for c, k in zip(codes, num_codes):
        h = np.empty((b.shape[0], 1 + rows * cols, k), np.float32)
        _region_counts(c.contiguous().numpy(), cells, rows * cols, h)
        out.append(torch.from_numpy(h))
    return out


def _pool2(x, out):
    """``out[c, y, x]``: the mean of ``x``'s 2x2 block at ``(2y, 2x)`` as CPU ``avg_pool2d`` sums it:
    the four float32 values in row-major order, then divided by 4."""
    nc, ho, wo = out.shape
    for c in range(nc):
        for y in range(ho):
            a = x[c, 2 * y]
            b = x[c, 2 * y + 1]
            o = out[c, y]
            for i in range(wo):
                s = a[2 * i] + a[2 * i + 1]
                s = s + b[2 * i]
                s = s + b[2 * i + 1]
                o[i] = s / np.float32(4.0)


def avg_pool2(image: torch.Tensor) -> torch.Tensor:
    """``F.avg_pool2d(image, 2)`` of a ``(1, C, H, W)`` float32 image, bit for bit, in one pass
    (torch's generic pooling kernel takes about 2 ms on a 640x480 RGB image, this 0.1 ms)."""
    _compile()
    x = image[0].contiguous().numpy()
    out = np.empty((x.shape[0], x.shape[1] // 2, x.shape[2] // 2), np.float32)
    _pool2(x, out)
    return torch.from_numpy(out)[None]


def _u8_planes(img, lut, out):
    """``out[c, y, x] = lut[img[y, x, c]]``: an ``(H, W, 3)`` uint8 image as float32 planes."""
    h, w, nc = img.shape
    for c in range(nc):
        for y in range(h):
            for x in range(w):
                out[c, y, x] = lut[img[y, x, c]]


@lru_cache(maxsize=1)
def _u8_table() -> np.ndarray:
    """The 256 values of torch's ``uint8 -> float32 / 255`` (so the planes are its values exactly)."""
    return (torch.arange(256, dtype=torch.uint8).to(torch.float32) / 255.0).numpy()


def image_from_uint8(image: np.ndarray) -> torch.Tensor:
    """``(1, 3, H, W)`` float32 planes ``image / 255`` of an ``(H, W, 3)`` uint8 array: the values of
    ``torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255`` in one pass instead of two."""
    _compile()
    out = np.empty((image.shape[2], image.shape[0], image.shape[1]), np.float32)
    _u8_planes(np.ascontiguousarray(image), _u8_table(), out)
    return torch.from_numpy(out)[None]
