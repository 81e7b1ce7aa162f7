"""Compiled kernels (numba) of the mask statistics of :mod:`aom_torch.attributes.mask_features`: the
appearance and material statistics of a uint8 image's masked pixels in one kernel call per mask,
the shape statistics' point gathering, centring and outlier filter (the 3x3 products, ``eigh``,
``cov`` and the circle fit stay numpy's BLAS / LAPACK calls, whose summation order a kernel cannot
reproduce), and the sample membership with the three code histograms of a detection.

They compute what the numpy code computes, in the same float32 / float64 operations and order, so
the statistics are the same bit for bit: uint8 pixels take only 256 float32 values (``k / 255``),
so the value percentiles and medians come from 256-bin counts (the values of the sorted array
without sorting it); the float32 means and standard deviations add the same gathered values in
numpy's pairwise order (:func:`_pairwise32`, numpy's ``add.reduce`` of a contiguous float32
array); comparisons with Python floats are float32 comparisons, as numpy's weak scalars make them.
The opponent-plane octant of a pixel (``floor((arctan2(y, x) + pi) / (pi / 4))`` in numpy) is
read from the signs of ``y`` and ``x`` and which of the two is larger; where ``|y|`` and ``|x|``
agree to a relative 1e-9 (or one is 0, except ``y == 0`` where ``arctan2`` is exactly 0 or pi) the
last bits of numpy's ``arctan2`` decide, so the kernel returns those pixels and the caller bins
them with numpy. Elsewhere the angle is far more than numpy's rounding error from a boundary.

No torch (the onnxruntime scorer uses them). Without numba, or with ``AOM_NUMBA=0``,
:data:`AVAILABLE` is False and the numpy code runs.
"""

from __future__ import annotations

import math

import numpy as np

from aom_torch.core import jit
from aom_torch.core.kernels import pairwise_leaf

AVAILABLE = jit.AVAILABLE
"""Whether the compiled kernels are used (numba installed and not disabled by ``AOM_NUMBA=0``)."""

_KERNELS = ("pairwise_leaf", "_pairwise32", "_mean_where", "_mean32", "_std32", "_byte_at_rank", "_median_of_counts",
            "_value_median_u8", "_pixel_row", "_cell_index", "_count_codes", "_mask_code_histograms", "_shape_points",
            "_shape_centre", "_percentile_95_5")

_SQRT3 = float(np.sqrt(3.0))
_INT64_MIN = np.iinfo(np.int64).min
_BOUNDARY = 1e-9
"""Opponent coordinates with ``||y| - |x|| <= _BOUNDARY (|y| + |x|)`` are binned by numpy's ``arctan2``."""
_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95, 0.99)
"""``np.true_divide([5, 25, 50, 75, 95, 99], 100)``, as ``np.percentile`` computes them."""
LUT = np.arange(256, dtype=np.float32) / np.float32(255.0)
"""float32 value of each uint8 level: ``uint8.astype(float32) / 255``."""


def _compile() -> None:
    """Replace the kernels below by their jitted dispatchers (:func:`aom_torch.core.jit.compile_kernels`)."""
    jit.compile_kernels(globals(), _KERNELS)


def _pairwise32(a, lo, n):
    """numpy's pairwise float32 sum of ``a[lo:lo + n]`` (``pairwise_sum`` of its ``add`` loop): blocks
    of up to 128 values by :func:`~aom_torch.core.kernels.pairwise_leaf`, larger ones as the sum of
    their two halves (split at a multiple of 8). The recursion runs on an explicit stack (numba's
    disk cache does not load recursive functions)."""
    if n <= 128:
        return pairwise_leaf(a, lo, n, np.float32(-0.0))
    slo = np.empty(64, np.int64)
    sn = np.empty(64, np.int64)
    left_done = np.zeros(64, np.bool_)
    left = np.empty(64, np.float32)
    top = 0
    slo[0], sn[0] = lo, n
    while True:
        m = sn[top]
        if m > 128:                       # descend into the left half
            h = m // 2
            h -= h % 8
            left_done[top] = False
            top += 1
            slo[top], sn[top] = slo[top - 1], h
            continue
        v = pairwise_leaf(a, slo[top], m, np.float32(-0.0))
        while True:                       # hand the sum up until a right half is still to do
            if top == 0:
                return v
            top -= 1
            if left_done[top]:
                v = left[top] + v
                continue
            left[top] = v
            left_done[top] = True
            h = sn[top] // 2
            h -= h % 8
            top += 1
            slo[top], sn[top] = slo[top - 1] + h, sn[top - 1] - h
            break


def _mean_where(values, keys, threshold, above, n, tmp):
    """:func:`_mean32` of ``values[:n]`` where ``keys >= threshold`` (``above``) or ``<= threshold``,
    in order (as numpy's mean of the boolean-indexed array); ``tmp`` holds the selection."""
    m = 0
    for i in range(n):
        if (keys[i] >= threshold) if above else (keys[i] <= threshold):
            tmp[m] = values[i]
            m += 1
    return _mean32(tmp, m)


def _mean32(a, n):
    """``float(a[:n].mean())`` of a float32 array (n > 0): the reduction from 0.0, divided in float64
    and rounded to float32 as numpy's ``_mean`` does."""
    s = np.float32(0.0) + _pairwise32(a, 0, n)
    return np.float64(np.float32(np.float64(s) / n))


def _std32(a, n, tmp):
    """``float(a[:n].std())`` of a float32 array (n > 0), numpy's ``_var`` step by step (``tmp``: n
    float32 scratch)."""
    s = np.float32(0.0) + _pairwise32(a, 0, n)
    mean = np.float32(np.float64(s) / n)
    for i in range(n):
        x = np.float32(a[i] - mean)
        tmp[i] = np.float32(x * x)
    v = np.float32(0.0) + _pairwise32(tmp, 0, n)
    var = np.float32(np.float64(v) / n)
    return np.float64(np.float32(math.sqrt(np.float64(var))))


def _byte_at_rank(counts, rank):
    """The level at position ``rank`` of the ascending values counted in ``counts`` (256)."""
    c = 0
    for b in range(256):
        c += counts[b]
        if c > rank:
            return b
    return 255


def _median_of_counts(counts, n, lut):
    """``float(np.median(v))`` of ``n > 0`` float32 values ``lut[level]`` counted in ``counts``: the
    middle value, or the float32 mean of the two middle ones."""
    h = n // 2
    if n % 2 == 1:
        return np.float64(lut[_byte_at_rank(counts, h)])
    a = lut[_byte_at_rank(counts, h - 1)]
    b = lut[_byte_at_rank(counts, h)]
    s = np.float32(0.0) + np.float32(np.float32(np.float32(-0.0) + a) + b)
    return np.float64(np.float32(np.float64(s) / 2))


def _value_median_u8(img, lut):
    """The median of ``max(r, g, b)`` (float32 ``/ 255``) over ``img[::4, ::4]`` (a uint8 image)."""
    counts = np.zeros(256, np.int64)
    n = 0
    for y in range(0, img.shape[0], 4):
        for x in range(0, img.shape[1], 4):
            counts[max(max(img[y, x, 0], img[y, x, 1]), img[y, x, 2])] += 1
            n += 1
    return _median_of_counts(counts, n, lut)


def _pixel_row(img, mask, has_mask, y0, y1, x0, x1, lut, den, quantiles, do_app, do_mat, app, mat, octs,
               vb, vbuf, sbuf, gbuf, tmp, dbuf, fyb, fxb):
    """One row of the appearance (``app``, 40) and material (``mat``, 23) statistics of the uint8
    image ``img``'s pixels in box rows ``y0:y1``, columns ``x0:x1`` and in ``mask`` (the whole box
    where ``has_mask`` is False or the mask is empty there), before the final clip; ``den`` is
    the float32 ``max(frame median value, 1e-3)``. The octant counts (9) and the number of pixels
    go to ``octs`` (10).
    Scratch: ``vb`` (box area, uint8), ``vbuf``, ``sbuf``, ``gbuf``, ``tmp`` (area, float32),
    ``dbuf`` (2 x area, float32), ``fyb``, ``fxb`` (area, float64). Returns the number of
    near-boundary pixels whose opponent coordinates ``(y, x)`` it put in ``fyb``, ``fxb``
    (not counted in ``octs``)."""
    bh, bw = y1 - y0, x1 - x0
    count = 0
    for y in range(bh):
        for x in range(bw):
            vb[y * bw + x] = max(max(img[y0 + y, x0 + x, 0], img[y0 + y, x0 + x, 1]), img[y0 + y, x0 + x, 2])
            if has_mask:
                count += 1 if mask[y0 + y, x0 + x] else 0
    use_mask = has_mask and count > 0
    n = count if use_mask else bh * bw
    fill = count / max(bh * bw, 1) if has_mask else 1.0
    for k in range(9):
        octs[k] = 0
    octs[9] = n
    if n == 0:
        if do_app:
            app[31] = fill
        return 0
    hue = np.zeros(6, np.int64)
    val4 = np.zeros(4, np.int64)
    vh = np.zeros(8, np.int64)
    sh = np.zeros(4, np.int64)
    rel = np.zeros(8, np.int64)
    vcount = np.zeros(256, np.int64)
    highlight = 0
    nflag = 0
    k = 0
    for y in range(bh):
        for x in range(bw):
            if use_mask and not mask[y0 + y, x0 + x]:
                continue
            p0, p1, p2 = img[y0 + y, x0 + x, 0], img[y0 + y, x0 + x, 1], img[y0 + y, x0 + x, 2]
            r, g, b = lut[p0], lut[p1], lut[p2]
            mxb = vb[y * bw + x]
            mx = lut[mxb]
            mn = lut[min(min(p0, p1), p2)]
            sat = np.float32(np.float32(mx - mn) / max(mx, np.float32(1e-6))) if mx > 0 else np.float32(0.0)
            vbuf[k] = mx
            sbuf[k] = sat
            vcount[mxb] += 1
            if do_mat:
                gr = np.float32(0.0)
                if x > 0:
                    gr = max(gr, abs(np.float32(mx - lut[vb[y * bw + x - 1]])))
                if y > 0:
                    gr = max(gr, abs(np.float32(mx - lut[vb[(y - 1) * bw + x]])))
                gbuf[k] = gr
            k += 1
            if not do_app:
                continue
            if sat >= np.float32(0.08):
                oy = _SQRT3 * np.float64(np.float32(g - b))
                ox = np.float64(np.float32(np.float32(np.float32(2.0) * r - g) - b))
                ay, ax = abs(oy), abs(ox)
                if oy == 0.0 and ox != 0.0:     # arctan2(+0, x) is 0 or pi: octant 4 or 8 (= 0)
                    octs[4 if ox > 0 else 0] += 1
                elif ax == 0.0 or ay == 0.0 or abs(ay - ax) <= _BOUNDARY * (ay + ax):
                    fyb[nflag] = oy
                    fxb[nflag] = ox
                    nflag += 1
                elif oy > 0:                    # [0, pi): octants 4-7
                    octs[(4 if ay < ax else 5) if ox > 0 else (6 if ay > ax else 7)] += 1
                else:                           # [-pi, 0): octants 0-3
                    octs[(3 if ay < ax else 2) if ox > 0 else (1 if ay > ax else 0)] += 1
            if sat >= np.float32(0.25) and mx >= np.float32(0.15):
                d = max(np.float32(mx - mn), np.float32(1e-12))
                if mx == r:
                    q = np.float32(np.float32(g - b) / d)
                    off = np.float32(6.0) if q < 0 else np.float32(0.0)
                elif mx == g:
                    q = np.float32(np.float32(b - r) / d)
                    off = np.float32(2.0)
                else:
                    q = np.float32(np.float32(r - g) / d)
                    off = np.float32(4.0)
                q = np.float32(np.float32(q + off) * np.float32(60.0))
                if q >= np.float32(360.0):
                    q = np.float32(q - np.float32(360.0))
                q = np.float32(q + np.float32(30.0))
                if q >= np.float32(360.0):
                    q = np.float32(q - np.float32(360.0))
                s6 = int(np.float32(q / np.float32(60.0)))
                hue[0 if s6 >= 6 else s6] += 1
            sh[min(int(np.float32(sat * np.float32(4.0))), 3)] += 1
            if mx >= np.float32(0.9) and sat < np.float32(0.2):
                highlight += 1
    if do_app:          # the value histograms from the counts of the value levels
        for lv in range(256):
            c = vcount[lv]
            mx = lut[lv]
            val4[min(int(np.float32(mx * np.float32(4.0))), 3)] += c
            vh[min(int(np.float32(mx * np.float32(8.0))), 7)] += c
            rel[min(int(np.float32(np.float32(mx / den) * np.float32(4.0))), 7)] += c
        for j in range(6):
            app[j] = hue[j] / n
        for j in range(4):
            app[6 + j] = val4[j] / n
            app[18 + j] = sh[j] / n
        for j in range(8):
            app[10 + j] = vh[j] / n
            app[22 + j] = rel[j] / n
        app[30] = highlight / n
        app[31] = fill
        for j in range(8):
            app[32 + j] = (octs[j] + (octs[8] if j == 0 else 0)) / n
    if not do_mat or n < 4:
        return nflag
    # value percentiles (np.percentile's linear interpolation on the sorted values)
    for j in range(6):
        vi = (n - 1) * quantiles[j]
        prev = math.floor(vi)
        i0 = int(prev)
        i1 = i0 + 1
        if vi >= n - 1:
            i0 = n - 1
            i1 = n - 1
        gamma = vi - prev
        a = lut[_byte_at_rank(vcount, i0)]
        b = lut[_byte_at_rank(vcount, i1)]
        diff = np.float64(np.float32(b - a))
        res = np.float64(a) + diff * gamma
        if gamma >= 0.5:
            res = np.float64(b) - diff * (1.0 - gamma)
        mat[j] = res
    q0, q2, q4, q5 = mat[0], mat[2], mat[4], mat[5]
    med = max(q2, 1e-3)
    s_hi = _mean_where(sbuf, vbuf, q4, True, n, tmp)
    s_lo = _mean_where(sbuf, vbuf, q2, False, n, tmp)
    g_hi = _mean_where(gbuf, vbuf, q4, True, n, tmp)
    # neighbour differences inside the mask: the horizontal pairs, then the vertical ones (row-major)
    nd = 0
    for y in range(bh):
        for x in range(bw - 1):
            if not use_mask or (mask[y0 + y, x0 + x] and mask[y0 + y, x0 + x + 1]):
                dbuf[nd] = abs(np.float32(lut[vb[y * bw + x + 1]] - lut[vb[y * bw + x]]))
                nd += 1
    for y in range(bh - 1):
        for x in range(bw):
            if not use_mask or (mask[y0 + y, x0 + x] and mask[y0 + y + 1, x0 + x]):
                dbuf[nd] = abs(np.float32(lut[vb[(y + 1) * bw + x]] - lut[vb[y * bw + x]]))
                nd += 1
    d_mean = 0.0
    d03 = d10 = d25 = 0.0
    if nd:
        d_mean = _mean32(dbuf, nd)
        c03 = c10 = c25 = 0
        for i in range(nd):
            c03 += dbuf[i] > np.float32(0.03)
            c10 += dbuf[i] > np.float32(0.1)
            c25 += dbuf[i] > np.float32(0.25)
        d03, d10, d25 = c03 / nd, c10 / nd, c25 / nd
    # the box's pixels outside the mask
    s_med = med
    if use_mask and bh * bw - n >= 4:
        scount = np.zeros(256, np.int64)
        for y in range(bh):
            for x in range(bw):
                if not mask[y0 + y, x0 + x]:
                    scount[vb[y * bw + x]] += 1
        s_med = _median_of_counts(scount, bh * bw - n, lut)
    above = np.zeros(3, np.int64)
    thr = (np.float32(1.3 * med), np.float32(1.6 * med), np.float32(2.0 * med))
    for lv in range(256):
        for j in range(3):
            if lut[lv] > thr[j]:
                above[j] += vcount[lv]
    mat[6] = q5 - q2
    mat[7] = q2 - q0
    mat[8], mat[9], mat[10] = above[0] / n, above[1] / n, above[2] / n
    mat[11] = s_hi
    mat[12] = s_lo
    mat[13] = min(s_hi / max(s_lo, 0.05), 2.0) / 2.0
    mat[14] = min(4 * d_mean, 1.0)
    mat[15], mat[16], mat[17] = d03, d10, d25
    mat[18] = min(4 * g_hi, 1.0)
    mat[19] = 2 * _std32(vbuf, n, tmp)
    mat[20] = 2 * _std32(sbuf, n, tmp)
    mat[21] = s_med
    mat[22] = min(med / max(s_med, 1e-3), 2.0) / 2.0
    return nflag


def pixel_statistics_u8(img: np.ndarray, masks, boxes, appearance: bool, material: bool,
                        app: np.ndarray, mat: np.ndarray) -> None:
    """:func:`~aom_torch.attributes.mask_features.pixel_statistics` of a uint8 ``(H, W, 3)`` image
    into ``app`` / ``mat`` (zeros, before the final clip): one kernel call per mask."""
    from aom_torch.attributes.mask_features import _box_slices

    _compile()
    img = np.ascontiguousarray(img)
    h, w = img.shape[:2]
    slices = [_box_slices(box, w, h) for box in boxes]
    area = max([(ys.stop - ys.start) * (xs.stop - xs.start) for ys, xs in slices] + [1])
    vb = np.empty(area, np.uint8)
    vbuf, sbuf, gbuf, tmp = (np.empty(area, np.float32) for _ in range(4))
    dbuf = np.empty(2 * area, np.float32)
    fyb, fxb = np.empty(area), np.empty(area)
    octs = np.zeros(10, np.int64)
    quantiles = np.array(_QUANTILES)
    vmed = _value_median_u8(img, LUT) if appearance and h and w else 0.0
    den = np.float32(max(vmed, 1e-3))
    none = np.zeros((1, 1), bool)
    for i, (ys, xs) in enumerate(slices):
        m = masks[i] if i < len(masks) else None
        if m is not None:
            m = np.asarray(m)
            if m.dtype != np.bool_:
                m = m.astype(bool)
        nflag = _pixel_row(img, none if m is None else m, m is not None, ys.start, ys.stop, xs.start, xs.stop,
                           LUT, den, quantiles, appearance, material, app[i], mat[i], octs, vb, vbuf, sbuf, gbuf,
                           tmp, dbuf, fyb, fxb)
        if nflag:     # near an octant boundary: numpy's arctan2 decides, as in the numpy code
            t = (np.arctan2(fyb[:nflag], fxb[:nflag]) + np.pi) / (np.pi / 4)
            c = np.bincount(t.astype(np.intp), minlength=9)
            c[:9] += octs[:9]
            c[0] += c[8:].sum()
            app[i, 32:40] = c[:8] / octs[9]


def _shape_points(depth, mask, has_mask, y0, y1, x0, x1, fx, fy, cx, cy, max_points, out):
    """The camera-frame points of :func:`~aom_torch.attributes.mask_features.shape_statistics`: the
    box's pixels in ``mask`` (all where ``has_mask`` is False) with valid depth (``> 0``, finite),
    every ``max(1, count // max_points)``-th in row-major order, back-projected as the numpy code
    does, into ``out`` (``(box area, 3)`` float64). Returns (mask pixels, valid pixels, points);
    no points where the mask or the valid pixels are too few (0 mask pixels, under 10 valid)."""
    bh, bw = y1 - y0, x1 - x0
    nsel = 0
    nok = 0
    for y in range(bh):
        drow = depth[y0 + y, x0:x1]
        mrow = mask[y0 + y, x0:x1] if has_mask else mask[0, 0:1]
        for x in range(bw):
            z = drow[x]
            inside = mrow[x] if has_mask else True
            nsel += inside
            nok += inside & (z > 0) & (z - z == 0)        # z - z == 0: finite
    if nsel == 0 or nok < 10:
        return nsel, nok, 0
    stride = max(1, nok // max_points)
    k = 0
    n = 0
    for y in range(bh):
        drow = depth[y0 + y, x0:x1]
        mrow = mask[y0 + y, x0:x1] if has_mask else mask[0, 0:1]
        for x in range(bw):
            z32 = drow[x]
            if not ((mrow[x] if has_mask else True) and z32 > 0 and z32 - z32 == 0):
                continue
            if k % stride == 0:
                z = np.float64(z32)
                u = np.float64(x + x0) + 0.5
                v = np.float64(y + y0) + 0.5
                out[n, 0] = (u - cx) / fx * z
                out[n, 1] = (v - cy) / fy * z
                out[n, 2] = z
                n += 1
            k += 1
    return nsel, nok, n


def _shape_centre(p, out, buf):
    """``q = p - median(p, 0)``, the rows with ``|q| < 5 median(|q|) + 1e-6`` (flying pixels out),
    minus their mean, into ``out[:m]``; returns m. ``p`` ``(n, 3)`` finite float64, ``buf`` (n,)
    float64 scratch. As numpy computes them: medians (the middle value or the mean of the two
    middle ones), row norms ``sqrt((x^2 + y^2) + z^2)``, column means summed row after row."""
    n = p.shape[0]
    med = np.empty(3)
    for j in range(3):
        for i in range(n):
            buf[i] = p[i, j]
        med[j] = np.median(buf[:n])
    dist = np.empty(n)
    for i in range(n):
        a = p[i, 0] - med[0]
        b = p[i, 1] - med[1]
        c = p[i, 2] - med[2]
        dist[i] = math.sqrt((a * a + b * b) + c * c)
    thr = 5 * np.median(dist) + 1e-6
    m = 0
    s0 = s1 = s2 = 0.0
    for i in range(n):
        if dist[i] < thr:
            a = p[i, 0] - med[0]
            b = p[i, 1] - med[1]
            c = p[i, 2] - med[2]
            out[m, 0], out[m, 1], out[m, 2] = a, b, c
            s0 += a
            s1 += b
            s2 += c
            m += 1
    s0, s1, s2 = s0 / m, s1 / m, s2 / m
    for i in range(m):
        out[i, 0] -= s0
        out[i, 1] -= s1
        out[i, 2] -= s2
    return m


def _percentile_95_5(a):
    """``np.percentile(a, [95, 5])`` of a sorted finite float64 array (n > 0)."""
    n = len(a)
    res = np.empty(2)
    for j, q in enumerate((0.95, 0.05)):
        vi = (n - 1) * q
        prev = math.floor(vi)
        i0 = int(prev)
        i1 = min(i0 + 1, n - 1)
        gamma = vi - prev
        lo, hi = a[i0], a[i1]
        diff = hi - lo
        r = lo + diff * gamma
        if gamma >= 0.5:
            r = hi - diff * (1.0 - gamma)
        res[j] = r
    return res[0], res[1]


def shape_points(depth: np.ndarray, mask, box_slices, intrinsics, max_points: int):
    """:func:`_shape_points` of one detection: ``(mask pixels, valid pixels, points (n, 3))``."""
    _compile()
    ys, xs = box_slices
    area = (ys.stop - ys.start) * (xs.stop - xs.start)
    out = np.empty((area, 3))
    fx, fy, cx, cy = intrinsics
    nsel, nok, n = _shape_points(depth, np.zeros((1, 1), bool) if mask is None else mask, mask is not None,
                                 ys.start, ys.stop, xs.start, xs.stop, fx, fy, cx, cy, max_points, out)
    return nsel, nok, out[:n]


def shape_centre(p: np.ndarray) -> np.ndarray:
    """:func:`_shape_centre`: the centred inlier points ``(m, 3)``."""
    out = np.empty_like(p)
    m = _shape_centre(p, out, np.empty(len(p)))
    return out[:m]


def percentile_95_5(v: np.ndarray) -> tuple[float, float]:
    """``np.percentile(v, [95, 5])`` of a finite float64 array (numpy's sort is the faster one)."""
    _compile()
    return _percentile_95_5(np.sort(v))


def _cell_index(v, n):
    """``np.clip(np.floor(v).astype(np.int64), 0, n - 1)`` of one float32 coordinate (the cast of a
    non-finite or out-of-range value gives int64's minimum on x86, so 0)."""
    f = math.floor(np.float64(v))
    i = int(f) if -9.2e18 < f < 9.2e18 else _INT64_MIN
    return min(max(i, 0), n - 1)


def _count_codes(xy, codes, x0, y0, x1, y1, mask, has_mask, h, w, out, k0, k):
    """The normalised histogram (float32, into ``out[k0:k0 + k]``) of the ``codes`` of the samples
    whose centre pixel ``xy[i]`` lies in box ``[x0, x1) x [y0, y1)`` and in ``mask``."""
    counts = np.zeros(k, np.int64)
    for i in range(xy.shape[0]):
        xi = _cell_index(xy[i, 0], w)
        yi = _cell_index(xy[i, 1], h)
        if xi >= x0 and xi < x1 and yi >= y0 and yi < y1 and (not has_mask or mask[yi, xi]):
            c = codes[i]
            if 0 <= c < k:
                counts[c] += 1
    total = 0
    for j in range(k):
        total += counts[j]
    den = np.float32(max(np.float64(total), 1.0))
    for j in range(k):
        out[k0 + j] = np.float32(np.float32(counts[j]) / den)


def _mask_code_histograms(pxy, hxy, cc, ct, ch, x0, y0, x1, y1, mask, has_mask, h, w, kc, kt, kh, out):
    """One detection's colour, texton (pixel samples ``pxy``) and HOG (blocks ``hxy``) histograms."""
    _count_codes(pxy, cc, x0, y0, x1, y1, mask, has_mask, h, w, out, 0, kc)
    _count_codes(pxy, ct, x0, y0, x1, y1, mask, has_mask, h, w, out, kc, kt)
    _count_codes(hxy, ch, x0, y0, x1, y1, mask, has_mask, h, w, out, kc + kt, kh)


def mask_code_histograms(pixel_xy, hog_xy, codes, boxes, masks, sizes, height: int, width: int) -> np.ndarray:
    """:func:`~aom_torch.attributes.mask_features.box_mask_membership` and
    :func:`~aom_torch.attributes.mask_features.code_histograms` of the three codes in one kernel
    call per detection: ``(D, Kc + Kt + Kh)`` float32."""
    _compile()
    kc, kt, kh = (int(k) for k in sizes)
    out = np.zeros((len(boxes), kc + kt + kh), np.float32)
    pxy, hxy = np.ascontiguousarray(pixel_xy), np.ascontiguousarray(hog_xy)
    cc, ct, ch = (np.ascontiguousarray(c, np.int64) for c in codes)
    none = np.zeros((1, 1), bool)
    for i, (x0, y0, x1, y1) in enumerate(np.round(np.asarray(boxes, np.float64)).astype(np.int64).tolist()):
        m = None if masks[i] is None else np.asarray(masks[i])
        m = none if m is None else (m if m.dtype == np.bool_ else m != 0)
        _mask_code_histograms(pxy, hxy, cc, ct, ch, x0, y0, x1, y1, m, m is not none, height, width,
                              kc, kt, kh, out[i])
    return out


def warm_up() -> None:
    """Compile (or load from the disk cache) the mask-statistics kernels on a tiny frame, through
    the functions of :mod:`aom_torch.attributes.mask_features` that call them (no torch). Called by
    :func:`aom_torch.core.jit.warm_up`."""
    from aom_torch.attributes.mask_features import mask_code_histograms, pixel_statistics, shape_statistics

    rng = np.random.default_rng(0)
    img, mask = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8), rng.random((24, 32)) < 0.6
    boxes = [[2, 3, 30, 22]] * 2
    pixel_statistics(img, [mask, None], boxes)
    shape_statistics(np.full((24, 32), 1.5, np.float32), [mask, None], boxes, (30.0, 30.0, 16.0, 12.0), np.eye(4))
    xy = (rng.random((40, 2)) * 20).astype(np.float32)
    mask_code_histograms(xy, xy[:10], [np.zeros(40, np.int64)] * 2 + [np.zeros(10, np.int64)],
                         np.array(boxes, np.float32), [mask, None], (4, 4, 4), 24, 32)
