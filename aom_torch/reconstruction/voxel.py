"""Voxel-grid downsampling that keeps per-voxel weights (Alg. 5.3, line 10).

With numba (:mod:`aom_torch.core.jit`) the grid keys, the voxel numbering and the weighted sums run
in compiled kernels around one ``np.sort`` (the voxel key and the point's index packed in one int64
where they fit): the same centroids, weights and indices, bit for bit, as the numpy code (voxels
in key order as ``np.unique`` gives them, sums accumulated in input order as ``np.bincount``), which
runs where numba is off.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from aom_torch.core import jit
from aom_torch.core.errors import InputError

AVAILABLE = jit.AVAILABLE
"""Whether the compiled kernels run (numba installed, ``AOM_NUMBA`` not 0)."""

_KERNELS = ("_bounds", "_grid", "_keys", "_count", "_voxels")


def _compile() -> None:
    jit.compile_kernels(globals(), _KERNELS)


def voxel_downsample_weighted(points: np.ndarray, voxel: float, weights: Optional[np.ndarray] = None,
                              origin: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted centroid of the points of each occupied voxel.

    Args:
        points: ``(N, 3)``.
        voxel: edge length, metres (> 0).
        weights: ``(N,)`` non-negative, default 1 (observation points count once, model
            points by the population of their voxel).
        origin: grid origin ``(3,)``; default the minimum of the points (as Open3D).
    Returns:
        centroids ``(M, 3)``, their summed weights ``(M,)``, and for each input point the index
        of its voxel ``(N,)``.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not voxel > 0:
        raise InputError(f"voxel size must be > 0, got {voxel}")
    w = np.ones(len(pts)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(w) != len(pts):
        raise InputError(f"{len(pts)} points but {len(w)} weights")
    if len(pts) == 0:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
    box = bounds(pts)
    if origin is None:
        o = pts.min(axis=0) if box is None else box[0]
    else:
        o = np.asarray(origin, dtype=np.float64)
    if box is not None and o.shape == (3,):
        out = _downsample_compiled(pts, float(voxel), w, o, box)
        if out is not None:
            return out
    cells = np.floor((pts - o) / voxel).astype(np.int64)
    lo = cells.min(axis=0)
    span = cells.max(axis=0) - lo + 1
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0 ** 62:
        # one int64 key per cell, ordered as the rows (i, j, k) of np.unique(axis=0): same output, 1-D sort
        c = cells - lo
        key = (c[:, 0] * span[1] + c[:, 1]) * span[2] + c[:, 2]
        _, inverse = np.unique(key, return_inverse=True)
    else:
        _, inverse = np.unique(cells, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    m = int(inverse.max()) + 1
    wsum = np.bincount(inverse, weights=w, minlength=m)
    cen = np.stack([np.bincount(inverse, weights=w * pts[:, i], minlength=m) for i in range(3)], axis=1)
    zero = wsum <= 0
    cen /= np.where(zero, 1.0, wsum)[:, None]
    if zero.any():  # voxels of zero weight: the plain centroid of their points
        cnt = np.bincount(inverse, minlength=m)
        plain = np.stack([np.bincount(inverse, weights=pts[:, i], minlength=m) for i in range(3)], axis=1)
        cen[zero] = plain[zero] / cnt[zero, None]
    return cen, wsum, inverse


def _downsample_compiled(pts: np.ndarray, voxel: float, w: np.ndarray, o: np.ndarray, box):
    """:func:`voxel_downsample_weighted` by the kernels (``box``: the points' :func:`bounds`); None
    where they do not apply (a grid of 2^62 cells or more: the numpy code decides)."""
    lo, span = _grid(box[0], box[1], o, voxel)
    if span[0] < 0 or float(span[0]) * float(span[1]) * float(span[2]) >= 2.0 ** 62:
        return None
    n = len(pts)
    shift = max(1, int(n - 1).bit_length())
    packed = (int(span[0]) * int(span[1]) * int(span[2])) << shift < 2 ** 63
    key = _keys(pts, o, voxel, lo, span, shift if packed else 0)       # shift 0: the plain key
    if packed:          # key << shift | index: one plain sort orders the voxels, ties by index
        key.sort()
        order = np.zeros(0, dtype=np.int64)
    else:
        order = np.argsort(key, kind="stable")
        shift = 0
    m = _count(key, shift, order)
    inverse = np.empty(n, dtype=np.int64)
    cen, wsum = _voxels(pts, w, key, shift, order, m, inverse)
    return cen, wsum, inverse


def bounds(points: np.ndarray) -> Optional[tuple[np.ndarray, np.ndarray]]:
    """``points.min(axis=0), points.max(axis=0)`` of ``(N, 3)`` float64 points (N >= 1) by a kernel
    (numpy's strided reductions over the rows take longer than the grid itself); None without
    numba or where a coordinate is not finite."""
    if not AVAILABLE or points.dtype != np.float64 or points.ndim != 2 or points.shape[1] != 3 or not len(points):
        return None
    _compile()
    lo, hi, finite = _bounds(points)
    return (lo, hi) if finite else None


def _bounds(pts):
    """Per axis the smallest and largest coordinate ``(3,)`` each, and whether all are finite."""
    n = pts.shape[0]
    a0, a1, a2 = pts[0, 0], pts[0, 1], pts[0, 2]
    b0, b1, b2 = a0, a1, a2
    nan = 0.0
    for i in range(n):
        v0, v1, v2 = pts[i, 0], pts[i, 1], pts[i, 2]
        nan += (v0 - v0) + (v1 - v1) + (v2 - v2)      # NaN once a coordinate is NaN or infinite
        a0 = v0 if v0 < a0 else a0
        a1 = v1 if v1 < a1 else a1
        a2 = v2 if v2 < a2 else a2
        b0 = v0 if v0 > b0 else b0
        b1 = v1 if v1 > b1 else b1
        b2 = v2 if v2 > b2 else b2
    lo = np.empty(3)
    hi = np.empty(3)
    lo[0], lo[1], lo[2] = a0, a1, a2
    hi[0], hi[1], hi[2] = b0, b1, b2
    return lo, hi, nan == 0.0


def _grid(lo, hi, o, voxel):
    """The smallest cell ``floor((p - o) / voxel)`` per axis and the cells spanned, ``(3,)`` int64
    each, from the points' :func:`_bounds` (the subtraction, division and floor are monotonic: the
    cells of the extreme coordinates); span -1 when a cell is not finite or beyond 2^62."""
    lo_c = np.zeros(3, np.int64)
    span = np.full(3, -1, np.int64)
    for d in range(3):
        fa = math.floor((lo[d] - o[d]) / voxel)
        fb = math.floor((hi[d] - o[d]) / voxel)
        if not (abs(fa) < 2.0 ** 62 and abs(fb) < 2.0 ** 62):
            span[0] = -1
            return lo_c, span
        lo_c[d] = np.int64(fa)
    for d in range(3):
        span[d] = np.int64(math.floor((hi[d] - o[d]) / voxel)) - lo_c[d] + 1
    return lo_c, span


def _keys(pts, o, voxel, lo, span, shift):
    """Per point its cell's key ``(i * span_j + j) * span_k + k`` (cells from ``lo``), shifted left by
    ``shift`` bits and or-ed with the point's index."""
    n = pts.shape[0]
    key = np.empty(n, np.int64)
    o0, o1, o2 = o[0], o[1], o[2]
    l0, l1, l2 = lo[0], lo[1], lo[2]
    s1, s2 = span[1], span[2]
    for i in range(n):
        c0 = np.int64(math.floor((pts[i, 0] - o0) / voxel)) - l0
        c1 = np.int64(math.floor((pts[i, 1] - o1) / voxel)) - l1
        c2 = np.int64(math.floor((pts[i, 2] - o2) / voxel)) - l2
        key[i] = (((c0 * s1 + c1) * s2 + c2) << shift) | (i if shift else 0)
    return key


def _count(vals, shift, order):
    """Number of distinct keys in ``vals`` (sorted ``key << shift | index`` values, or with
    ``shift`` 0 the keys, sorted by ``order``)."""
    n = len(vals)
    m = 1
    if shift:
        for t in range(1, n):
            m += (vals[t] >> shift) != (vals[t - 1] >> shift)
    else:
        for t in range(1, n):
            m += vals[order[t]] != vals[order[t - 1]]
    return m


def _voxels(pts, w, vals, shift, order, m, inverse):
    """The ``m`` voxels in key order, from :func:`_count`'s ``vals``: into ``inverse`` each point's
    voxel; returns the centroids ``(m, 3)`` and summed weights ``(m,)``. The points of a voxel come
    in input order (ties of the key sorted by index), so its sums are ``np.bincount``'s (summed in
    registers from 0); a voxel of weight <= 0 gets its plain centroid."""
    n = len(vals)
    wsum = np.empty(m)
    cen = np.empty((m, 3))
    low = (np.int64(1) << shift) - 1
    j = -1
    prev = np.int64(-1)
    sw, s0, s1, s2 = 0.0, 0.0, 0.0, 0.0
    p0, p1, p2 = 0.0, 0.0, 0.0
    cnt = 0
    for t in range(n + 1):
        if t < n:
            if shift:
                v = vals[t]
                k = v >> shift
                i = v & low
            else:
                i = order[t]
                k = vals[i]
        if t == n or k != prev:
            if j >= 0:                  # the voxel ends: its centroid
                wsum[j] = sw
                if sw <= 0:
                    c = np.float64(cnt)
                    cen[j, 0], cen[j, 1], cen[j, 2] = p0 / c, p1 / c, p2 / c
                else:
                    cen[j, 0], cen[j, 1], cen[j, 2] = s0 / sw, s1 / sw, s2 / sw
            if t == n:
                break
            j += 1
            prev = k
            sw, s0, s1, s2 = 0.0, 0.0, 0.0, 0.0
            p0, p1, p2 = 0.0, 0.0, 0.0
            cnt = 0
        inverse[i] = j
        wi = w[i]
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        sw += wi
        s0 += wi * x
        s1 += wi * y
        s2 += wi * z
        p0 += x
        p1 += y
        p2 += z
        cnt += 1
    return cen, wsum
