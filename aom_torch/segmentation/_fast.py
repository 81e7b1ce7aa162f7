"""Compiled CPU kernels (numba) for the per-pixel terms of the chapter-2 segmenter on the CPU.

What :class:`~.cpu_terms.BoxTerms`, :mod:`.refine` and ``MRFSegmenter`` compute with a few dozen
small numpy operations per box, here in one pass per stage: the HSV cone of the colour term, the
n-links (``D_XYZ + D_color + kappa``), the OSH t-links, the refinement's appearance codes and
their label histograms (the ring outside the box counted in place, without gathering it); the
cut itself is :mod:`.bk`'s, the object's camera-frame points come from
:func:`aom_torch.core.geometry.backproject`'s kernel. Each does the float32 / float64
operations of the numpy code in the same order (no fast-math), so the results are bit for bit
those of the numpy code, which stays the reference and runs where :data:`AVAILABLE` is False;
``cos`` / ``sin`` of the hue stay numpy's (their float32 kernels differ from libm's in the last
bit). Integer counts are exact whatever the order. No torch: part of the robot runtime.
"""

from __future__ import annotations

import numpy as np

from aom_torch.core import jit

AVAILABLE = jit.AVAILABLE
"""Whether the compiled kernels are used (numba installed and not disabled by ``AOM_NUMBA=0``)."""

_KERNELS = ("_max", "_min", "_needs_sanitising", "_planes", "_hue_cone", "_cone", "_xyz", "_colour_w", "_xyz_w",
            "_edges", "_nlinks", "_osh_tlinks", "_depth_range", "_codes", "_code_of", "_label_counts",
            "_ring_counts", "_ring_part")


def _compile() -> None:
    """Replace the kernels below by their jitted dispatchers (:func:`aom_torch.core.jit.compile_kernels`)."""
    jit.compile_kernels(globals(), _KERNELS)


# The kernels are written so that LLVM vectorises their inner loops: contiguous rows indexed
# from 0, selects instead of short-circuit logic, np.maximum / np.minimum against a constant as
# ``a if not a <= b else b`` (NaN in ``a`` passes through, as there), and np.divide for a
# division by a variable (``/`` checks for zero, to raise ZeroDivisionError as Python does).


def _max(a, b):
    """``np.maximum(a, b)`` for ``b`` not NaN."""
    return a if not a <= b else b


def _min(a, b):
    """``np.minimum(a, b)`` for ``b`` not NaN."""
    return a if not a >= b else b


def _needs_sanitising(depth):
    """Whether ``depth`` (C-contiguous) has a value that is not ``>= 0`` and ``< inf`` (NaN, inf,
    negative): the negation of ``depth.min() >= 0 and depth.max() < inf``."""
    flat = depth.reshape(-1)
    bad = 0
    for i in range(flat.size):
        v = flat[i]
        bad |= ~((v >= 0) & (v < np.inf))
    return bool(bad)


def _planes(rgb, r, g, b):
    """The channels of ``(h, w, 3)`` uint8 into three ``(h, w)`` planes."""
    h, w = r.shape
    for y in range(h):
        for x in range(w):
            r[y, x] = rgb[y, x, 0]
            g[y, x] = rgb[y, x, 1]
            b[y, x] = rgb[y, x, 2]


# ------------------------------------------------------------------ n-links


def _hue_cone(rp, gp, bp, hsv_scale, hue, sat, val):
    """``hue`` (radians), ``s * hsv_scale`` and ``v * hsv_scale`` of uint8 planes, as
    ``BoxTerms._cone`` computes them before its ``cos`` / ``sin`` (float32, same order; the
    formula picked by one-hot products, as :func:`~aom_torch.attributes.colour.hue_numerator`)."""
    n = hue.size
    rf, gf, bf = rp.reshape(-1), gp.reshape(-1), bp.reshape(-1)
    ho, so, vo = hue.reshape(-1), sat.reshape(-1), val.reshape(-1)
    one, zero, tiny, f255 = np.float32(1.0), np.float32(0.0), np.float32(1e-12), np.float32(255.0)
    two, four, six, third = np.float32(2.0), np.float32(4.0), np.float32(6.0), np.float32(np.pi / 3.0)
    for i in range(n):
        r = np.float32(rf[i]) / f255
        g = np.float32(gf[i]) / f255
        b = np.float32(bf[i]) / f255
        maxc = _max(_max(r, g), b)
        delta = maxc - _min(_min(r, g), b)
        inv = np.divide(one, _max(delta, tiny))
        s = np.divide(delta, _max(maxc, tiny))
        is_r = one if maxc == r else zero          # one-hot: red first, then green, else blue
        is_g = one if (maxc == g) & (maxc != r) else zero
        is_b = one if (maxc != r) & (maxc != g) else zero
        q = (g - b) * is_r
        q = q + (b - r) * is_g
        q = q + (r - g) * is_b
        q = q * inv
        q = q + (is_g * two + is_b * four)
        q = q + (one if q < zero else zero) * six   # remainder(hue, 6)
        ho[i] = q * third
        so[i] = s * hsv_scale
        vo[i] = maxc * hsv_scale


def _cone(cos_h, sin_h, sat):
    """``cos_h *= sat`` and ``sin_h = sat * sin_h``: the cone's first two coordinates, in place."""
    c, s, t = cos_h.reshape(-1), sin_h.reshape(-1), sat.reshape(-1)
    for i in range(c.size):
        c[i] = c[i] * t[i]
        s[i] = t[i] * s[i]


def _xyz(depth, x0, y0, fx, fy, cx, cy, px, py):
    """Camera-frame ``x`` and ``y`` (float32) of a box's pixels: ``u * d / fx`` with
    ``u = (x0 + column) - cx``, and the same for ``y``."""
    h, w = depth.shape
    u = np.empty(w, np.float32)
    for x in range(w):
        u[x] = (np.float32(x0) + np.float32(x)) - cx
    for y in range(h):
        v = (np.float32(y0) + np.float32(y)) - cy
        for x in range(w):
            px[y, x] = np.divide(u[x] * depth[y, x], fx)
            py[y, x] = np.divide(v * depth[y, x], fy)


def _colour_w(a0, b0, a1, b1, a2, b2, floor, gamma):
    """``gamma * (1 / max(|a - b|, floor))`` of three coordinates, float32."""
    d = a0 - b0
    acc = d * d
    d = a1 - b1
    acc = acc + d * d
    d = a2 - b2
    acc = acc + d * d
    return np.divide(np.float32(1.0), _max(np.sqrt(acc), floor)) * gamma


def _xyz_w(a0, b0, a1, b1, a2, b2, floor, beta):
    """``beta * (1 / max(|a - b|, floor))`` where both ends have depth (``a2``, ``b2`` > 0), else 0."""
    both = np.float32(1.0) if (a2 > 0) & (b2 > 0) else np.float32(0.0)
    return _colour_w(a0, b0, a1, b1, a2, b2, floor, beta) * both


def _edges(out, tmp, c0, c1, c2, px, py, pz, dy, dx, colour, spatial, gamma, beta, kappa, colour_floor, xyz_floor):
    """The weights of the edges from pixel ``(y, x)`` to ``(y + dy, x + dx)`` into ``out``
    (``(ny, nx)`` float64, computed in float32). With both terms the colour term goes through
    ``tmp`` (float32, exact): one loop reading all six planes would need more overlap checks
    than LLVM makes to vectorise it."""
    ny, nx = out.shape
    if colour and spatial:
        for y in range(ny):
            for x in range(nx):
                tmp[y, x] = _colour_w(c0[y + dy, x + dx], c0[y, x], c1[y + dy, x + dx], c1[y, x],
                                      c2[y + dy, x + dx], c2[y, x], colour_floor, gamma)
        for y in range(ny):
            for x in range(nx):
                out[y, x] = (tmp[y, x] + _xyz_w(px[y + dy, x + dx], px[y, x], py[y + dy, x + dx], py[y, x],
                                                pz[y + dy, x + dx], pz[y, x], xyz_floor, beta)) + kappa
    elif colour:
        for y in range(ny):
            for x in range(nx):
                out[y, x] = _colour_w(c0[y + dy, x + dx], c0[y, x], c1[y + dy, x + dx], c1[y, x],
                                      c2[y + dy, x + dx], c2[y, x], colour_floor, gamma) + kappa
    elif spatial:
        for y in range(ny):
            for x in range(nx):
                out[y, x] = _xyz_w(px[y + dy, x + dx], px[y, x], py[y + dy, x + dx], py[y, x],
                                   pz[y + dy, x + dx], pz[y, x], xyz_floor, beta) + kappa
    else:
        for y in range(ny):
            for x in range(nx):
                out[y, x] = kappa


def _nlinks(c0, c1, c2, px, py, depth, colour, spatial, gamma, beta, kappa, colour_floor, xyz_floor, caps):
    """``BoxTerms.nlinks`` into ``caps`` (float64, the right then the lower edges): per edge
    ``gamma * (1 / max(|cone_a - cone_b|, colour_floor))`` (``colour``) plus
    ``beta * (1 / max(|xyz_a - xyz_b|, xyz_floor))`` where both ends have depth (``spatial``),
    plus ``kappa``, in float32. ``c0, c1, c2`` the cone and ``px, py, depth`` the points of the
    pixels, ``(h, w)`` float32 C-contiguous (the unused ones not read); ``depth`` 0 = no depth."""
    h, w = depth.shape
    nr = h * (w - 1)
    tmp = np.empty((h, w), np.float32)
    _edges(caps[:nr].reshape(h, w - 1), tmp, c0, c1, c2, px, py, depth, 0, 1, colour, spatial, gamma, beta, kappa,
           colour_floor, xyz_floor)
    _edges(caps[nr:].reshape(h - 1, w), tmp, c0, c1, c2, px, py, depth, 1, 0, colour, spatial, gamma, beta, kappa,
           colour_floor, xyz_floor)


# ------------------------------------------------------------------ t-links


def _osh_tlinks(depth, iu, vrow, table, diag, inv_scale, fbins, top, bins, out):
    """``BoxTerms.osh_tlinks`` into ``out`` (``(h, w)`` float64): the table entry of each pixel's
    ``(u_n, v_n, d_n)`` bin, the no-depth entry (``d_n`` bin ``bins``) where ``depth`` (sanitised,
    C-contiguous) is 0; ``d_n = min(depth * diag / scale_max * bins, bins - 1)`` in float32,
    floored. The entry is ``vrow[y] + d_n * bins + iu[x]`` (``BoxTerms.tlink_table``)."""
    h, w = depth.shape
    for y in range(h):
        for x in range(w):
            d = depth[y, x]
            dz = _min(((d * diag) * inv_scale) * fbins, top)
            out[y, x] = table[vrow[y] + (np.intp(dz) + (0 if d > 0 else bins)) * bins + iu[x]]


# ------------------------------------------------------------------ refinement


def _depth_range(bits):
    """``(lo, hi)``: the bits (int32) of the smallest and the largest value > 0 of a float32 array
    given as its ``int32`` view; ``hi`` is 0 where none is > 0. Positive floats (inf included, NaN
    not) are the bit patterns in ``(0, 0x7f800000]``, ordered as their values. The largest value
    > 0 is ``np.fmax.reduce`` of an array that has one."""
    flat = bits.reshape(-1)
    lo = np.int32(0x7F800001)
    hi = np.int32(0)
    for i in range(flat.size):
        b = flat[i]
        pos = (b > 0) & (b <= 0x7F800000)
        lo = min(lo, b if pos else np.int32(0x7F800001))
        hi = max(hi, b if pos else np.int32(0))
    return lo, hi


def _code_of(r, g, b, d, levels, bins, lo, scale, top):
    """The appearance code of one pixel (``appearance_codes``: the Horner form of the colour
    levels, then the depth bin over ``[lo, lo + bins / scale)``, ``bins`` where ``d`` is not > 0)."""
    c = (np.int32(r) * levels) >> 8
    c = c * levels + ((np.int32(g) * levels) >> 8)
    c = c * levels + ((np.int32(b) * levels) >> 8)
    if bins > 0:
        t = (d - lo) * scale
        t = t if t >= 0 else np.float32(0.0)   # np.fmax(t, 0): NaN and < 0 give 0
        c = c * (bins + 1) + np.int32(_min(t, top)) + (0 if d > 0 else bins)
    return c


def _codes(rp, gp, bp, depth, levels, bins, lo, scale, top, out):
    """:func:`_code_of` of every pixel, from ``(h, w)`` uint8 planes and float32 depth (C-contiguous)
    into ``out`` (``(h, w)`` int32)."""
    rf, gf, bf, df, of = rp.reshape(-1), gp.reshape(-1), bp.reshape(-1), depth.reshape(-1), out.reshape(-1)
    for i in range(of.size):
        of[i] = _code_of(rf[i], gf[i], bf[i], df[i], levels, bins, lo, scale, top)


def _label_counts(codes, fg, cf, cb):
    """Histograms of the codes of ``fg`` into ``cf`` and of ``~fg`` into ``cb`` (int64, zeroed)."""
    c, f = codes.reshape(-1), fg.reshape(-1)
    for i in range(c.size):
        if f[i]:
            cf[c[i]] += 1
        else:
            cb[c[i]] += 1


def _ring_part(rgb, depth, r0, r1, c0, c1, step, levels, bins, lo, scale, top, counts):
    """Count the codes of rows ``r0:r1:step`` x columns ``c0:c1:step`` into ``counts``."""
    for y in range(r0, r1, step):
        for x in range(c0, c1, step):
            counts[_code_of(rgb[y, x, 0], rgb[y, x, 1], rgb[y, x, 2], depth[y, x], levels, bins, lo, scale,
                            top)] += 1


def _ring_counts(rgb, depth, x0, y0, x1, y1, margin, step, levels, bins, lo, scale, top, counts):
    """Histogram of the codes of :func:`~.refine.ring_pixels` of the frame (the four bands, each
    every ``step``-th row and column) into ``counts``."""
    hh, ww = depth.shape
    a0, a1 = max(x0 - margin, 0), min(x1 + margin, ww)
    _ring_part(rgb, depth, max(y0 - margin, 0), y0, a0, a1, step, levels, bins, lo, scale, top, counts)
    _ring_part(rgb, depth, y1, min(y1 + margin, hh), a0, a1, step, levels, bins, lo, scale, top, counts)
    _ring_part(rgb, depth, y0, y1, a0, x0, step, levels, bins, lo, scale, top, counts)
    _ring_part(rgb, depth, y0, y1, x1, a1, step, levels, bins, lo, scale, top, counts)


def warm_up() -> None:
    """Compile (or load from the disk cache) the kernels for the array layouts of the segmenter's
    own calls: HCS with the refinement on two boxes of a small synthetic frame. Called by
    :func:`aom_torch.core.jit.warm_up`."""
    import warnings

    from aom_torch.config import SegmentationConfig
    from aom_torch.core.types import CameraIntrinsics, Detection, Frame
    from aom_torch.segmentation.mrf import MRFSegmenter
    from aom_torch.segmentation.osh import ObjectScaleHistograms

    rng = np.random.default_rng(0)
    osh = ObjectScaleHistograms(("chair",), rng.random((1, 2, 4, 4, 4)).astype(np.float32) * 10)
    seg = MRFSegmenter(osh, SegmentationConfig(refine_min_pixels=0), method="hcs")
    depth = (1.0 + rng.random((64, 80))).astype(np.float32)
    depth[::7, ::5] = 0.0
    frame = Frame(rng.integers(0, 256, (64, 80, 3)).astype(np.uint8), depth,
                  CameraIntrinsics(70.0, 70.0, 39.5, 31.5, 80, 64), np.eye(4), 0.0)
    dets = [Detection("chair", (2, 3, 60, 50)), Detection("chair", (30, 10, 78, 62))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seg.segment_frame(frame, dets)   # the cut by segmentation.bk (numba is there): no PyMaxflow needed
