"""Connected components of a point cloud on a voxel grid: the cheap per-view cleaning.

One view of an object, segmented in its detection box, still carries points that are not
the object: mixed pixels at depth edges ("flying pixels" between the object and what lies
behind it), background seen through glass, and stray segmentation errors. They are few, but
an axis-aligned box of the view is set by its extreme points, and Alg. 5.1 assigns views to
models by box intersection: one flying pixel a metre behind a chair makes its box reach the
next chair. :func:`main_component` keeps the points of the largest 26-connected set of
occupied voxels (and of any other component at least ``keep_fraction`` of its size); a
voxel counts as occupied only with ``min_points`` points, so isolated stray points never
bridge two surfaces. It is a label pass over a dense grid of the view's extent
(``scipy.ndimage.label``), milliseconds for a view, far cheaper than a k-NN outlier removal,
which Alg. 5.3 still runs on the model at every refit.

With numba (:mod:`aom_torch.core.jit`) the labelling of :func:`main_component` and
:func:`depth_segments` and the per-segment sums of :func:`view_pixels` run in compiled kernels
(union-find in raster order): the same components, numbered as SciPy numbers them, and the same
kept pixels and points; the SciPy / numpy code runs where numba is off.
"""

from __future__ import annotations

import math
import sys
from typing import Callable, Optional, Sequence

import numpy as np
from scipy import ndimage

from aom_torch.core import jit
from aom_torch.reconstruction.voxel import bounds

__all__ = ["SegmentCache", "depth_segments", "main_component", "view_pixels"]

AVAILABLE = jit.AVAILABLE
"""Whether the compiled kernels label the segments and components (numba installed, ``AOM_NUMBA``
not 0); the SciPy code runs otherwise (the same labels)."""

_MAX_CELLS = 2_000_000

_KERNELS = ("_mask_window", "_segment_sums", "_segment_extents", "_root", "_union", "_steps", "_valid_at", "_slope_steps",
            "_depth_labels", "_main_voxels")


def _compile() -> None:
    jit.compile_kernels(globals(), _KERNELS)


def _mask_window(words, per):
    """Rows ``y0:y1`` and columns ``x0:x1`` holding the True pixels of a bool image seen as
    ``(H, W / per)`` unsigned words of ``per`` pixels each (little-endian: pixel ``per * i + j`` is
    byte ``j`` of word ``i``); ``y0 == y1`` when there are none."""
    h, nw = words.shape
    colany = np.zeros(nw, words.dtype)
    y0 = h
    y1 = 0
    for y in range(h):
        row = words[y]
        r = words.dtype.type(0)
        for i in range(nw):
            v = row[i]
            colany[i] |= v
            r |= v
        if r:
            y0 = min(y0, y)
            y1 = y + 1
    if y0 >= y1:
        return 0, 0, 0, 0
    i0 = 0
    while not colany[i0]:
        i0 += 1
    i1 = nw - 1
    while not colany[i1]:
        i1 -= 1
    j0 = 0
    while not (colany[i0] >> (8 * j0)) & 0xFF:
        j0 += 1
    j1 = per - 1
    while not (colany[i1] >> (8 * j1)) & 0xFF:
        j1 -= 1
    return y0, y1, per * i0 + j0, per * i1 + j1 + 1


def _words(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """A bool image as :func:`_mask_window`'s words: 8 pixels a word where the rows allow."""
    mask = np.ascontiguousarray(mask)
    if mask.shape[1] % 8 == 0 and sys.byteorder == "little":
        return mask.view(np.uint64), 8
    return mask.view(np.uint8), 1


def _segment_sums(labels, depth, num):
    """Pixels and summed depth (float64, in raster order as ``np.bincount``) per label ``0..num-1``
    of ``labels`` (-1: none)."""
    sizes = np.zeros(num, np.int64)
    zsum = np.zeros(num)
    h, w = labels.shape
    for y in range(h):
        for x in range(w):
            lab = labels[y, x]
            if lab >= 0:
                sizes[lab] += 1
                zsum[lab] += np.float64(depth[y, x])
    return sizes, zsum


def _segment_extents(labels, num):
    """Area (rows x columns) of the bounding rectangle of each label ``0..num-1`` of ``labels``
    (-1: none; 0 for a label without pixels), float64."""
    y0 = np.full(num, 1 << 30, np.int64)
    y1 = np.full(num, -1, np.int64)
    x0 = np.full(num, 1 << 30, np.int64)
    x1 = np.full(num, -1, np.int64)
    h, w = labels.shape
    for y in range(h):
        for x in range(w):
            lab = labels[y, x]
            if lab >= 0:
                y0[lab] = min(y0[lab], y)
                y1[lab] = max(y1[lab], y)
                x0[lab] = min(x0[lab], x)
                x1[lab] = max(x1[lab], x)
    out = np.zeros(num)
    for i in range(num):
        if y1[i] >= 0:
            out[i] = np.float64(y1[i] - y0[i] + 1) * np.float64(x1[i] - x0[i] + 1)
    return out


def segment_extents(labels: np.ndarray, num: int) -> np.ndarray:
    """:func:`_segment_extents` (compiled where numba is available, else numpy; the same values)."""
    if AVAILABLE:
        _compile()
        return _segment_extents(np.ascontiguousarray(labels), int(num))
    ys, xs = np.nonzero(labels >= 0)
    ll = labels[ys, xs]
    y0 = np.full(num, 1 << 30, np.int64)
    y1 = np.full(num, -1, np.int64)
    x0 = np.full(num, 1 << 30, np.int64)
    x1 = np.full(num, -1, np.int64)
    np.minimum.at(y0, ll, ys)
    np.maximum.at(y1, ll, ys)
    np.minimum.at(x0, ll, xs)
    np.maximum.at(x1, ll, xs)
    return np.where(y1 >= 0, (y1 - y0 + 1).astype(np.float64) * (x1 - x0 + 1), 0.0)


def _root(parent, p):
    """Root of ``p`` in the union-find forest ``parent`` (path halving): the first node whose parent
    is itself or negative."""
    while True:
        q = parent[p]
        if q == p or q < 0:
            return p
        g = parent[q]
        if g < 0 or g == q:
            return q
        parent[p] = g
        p = g


def _union(parent, rp, q):
    """Join the tree of root ``rp`` and that of node ``q``; returns the joined tree's root, the
    smaller of the two."""
    rq = _root(parent, q)
    if rq < rp:
        parent[rp] = rq
        return rq
    if rp < rq:
        parent[rq] = rp
    return rp


def _steps(za, zb, va, vb, jump, jump_z2, code, bit):
    """``code |= bit`` where pixels ``a`` and ``b`` (depths ``za``, ``zb``; valid ``va``, ``vb``) are
    both valid and no depth step parts them (:func:`depth_segments`'s rule)."""
    for i in range(len(code)):
        a = np.float64(za[i])
        b = np.float64(zb[i])
        zm = min(a, b)
        ok = va[i] & vb[i] & (abs(a - b) <= jump + jump_z2 * zm * zm)
        code[i] |= np.uint8(bit) if ok else np.uint8(0)


def _valid_at(depth, mask, y, x):
    """Whether pixel ``(y, x)`` lies in the image and the mask and has depth."""
    h, w = depth.shape
    if y < 0 or y >= h or x < 0 or x >= w:
        return False
    return bool(mask[y, x]) and depth[y, x] > 0


def _slope_steps(depth, mask, y, x0, x1, jump, jump_z2, code):
    """The slope rule of :func:`depth_segments` for row ``y`` (``code``: its codes, columns
    ``x0:x1``): a pixel and a valid neighbour that the step rule leaves apart are joined when the
    inverse depth runs on linearly through them (second difference with the pixel beyond either
    end within the step threshold in inverse depth): a plane seen at a grazing angle."""
    for i in range(x1 - x0):
        k = code[i]
        if not (k & 16):
            continue
        x = x0 + i
        za = np.float64(depth[y, x])
        for t in range(4):
            bit = 1 << t
            if k & bit:
                continue
            dy = 0 if t == 0 else 1
            dx = 1 if t < 2 else (0 if t == 2 else -1)
            yb = y - dy
            xb = x - dx
            if not _valid_at(depth, mask, yb, xb):
                continue
            zb = np.float64(depth[yb, xb])
            zm = min(za, zb)
            tol = (jump + jump_z2 * zm * zm) / (zm * zm)
            ua = 1.0 / za
            ub = 1.0 / zb
            ok = False
            if _valid_at(depth, mask, y + dy, x + dx):
                uc = 1.0 / np.float64(depth[y + dy, x + dx])
                ok = abs(ub - 2.0 * ua + uc) <= tol
            if not ok and _valid_at(depth, mask, yb - dy, xb - dx):
                ud = 1.0 / np.float64(depth[yb - dy, xb - dx])
                ok = abs(ua - 2.0 * ub + ud) <= tol
            if ok:
                k |= bit
        code[i] = k


def _depth_labels(depth, mask, words, per, jump, jump_z2, labels, slope=False):
    """:func:`depth_segments` into ``labels`` (``(H, W)`` int32, all -1) over the window of ``mask``
    (``words``, ``per``: :func:`_mask_window`'s view of it). Per pixel a code (16: valid depth in the
    mask; 1, 2, 4, 8: joined to its left, upper left, upper and upper right neighbour), then
    union-find in raster order, every root the smallest pixel of its tree (a union is skipped where
    the neighbour is joined to one already joined: inside a surface only the left one is), then
    the roots numbered as met: the order of SciPy's ``connected_components`` (by smallest node).
    ``slope``: also :func:`_slope_steps`. Returns the number of segments and their pixel counts."""
    y0, y1, x0, x1 = _mask_window(words, per)
    if y0 >= y1:
        return 0, np.zeros(0, np.int64)
    ww = x1 - x0
    n = (y1 - y0) * ww
    code = np.empty(n, np.uint8)
    valid = np.empty(ww, np.bool_)
    prev = np.empty(ww, np.bool_)
    for y in range(y0, y1):
        c = code[(y - y0) * ww:(y - y0 + 1) * ww]
        d = depth[y, x0:x1]
        mk = mask[y, x0:x1]
        for i in range(ww):
            v = (d[i] > 0) & mk[i]
            valid[i] = v
            c[i] = np.uint8(16) if v else np.uint8(0)
        _steps(d[1:], d[:-1], valid[1:], valid[:-1], jump, jump_z2, c[1:], 1)
        if y > y0:
            u = depth[y - 1, x0:x1]
            _steps(d[1:], u[:-1], valid[1:], prev[:-1], jump, jump_z2, c[1:], 2)
            _steps(d, u, valid, prev, jump, jump_z2, c, 4)
            _steps(d[:-1], u[1:], valid[:-1], prev[1:], jump, jump_z2, c[:-1], 8)
        if slope:
            _slope_steps(depth, mask, y, x0, x1, jump, jump_z2, c)
        prev[:] = valid
    parent = np.empty(n, np.int32)
    rp = 0
    for p in range(n):
        k = code[p]
        if k == 0:
            parent[p] = -1
            continue
        if k & 1:                       # the left neighbour's root (nothing joined since)
            parent[p] = rp
        else:
            parent[p] = p
            rp = p
        if k & 2 and not (k & 1 and code[p - 1] & 4):
            rp = _union(parent, rp, p - ww - 1)
        if k & 4 and not (k & 2 and code[p - ww] & 1) and not (k & 1 and code[p - 1] & 8):
            rp = _union(parent, rp, p - ww)
        if k & 8 and not (k & 4 and code[p - ww + 1] & 1):
            rp = _union(parent, rp, p - ww + 1)
    # number the roots as met; a numbered pixel's parent becomes -2 - its label
    sizes = np.empty(n, np.int64)
    num = 0
    for p in range(n):
        r = parent[p]
        if r == -1:
            continue
        if r == p:
            lab = num
            num += 1
            sizes[lab] = 0
        else:
            r = _root(parent, r)
            lab = -2 - parent[r]
        parent[p] = -2 - lab
        sizes[lab] += 1
    for y in range(y0, y1):
        pr = parent[(y - y0) * ww:(y - y0 + 1) * ww]
        out = labels[y, x0:x1]
        for i in range(ww):
            if pr[i] != -1:
                out[i] = -2 - pr[i]
    return num, sizes[:num].copy()


def _main_voxels(pts, lo, edge, cells, min_points, keep_fraction):
    """:func:`main_component` on its grid (origin ``lo``, edge ``edge``, ``cells`` per axis):
    union-find over the occupied voxels in raster order, each joined to its 13 earlier
    26-neighbours; a component's size is its points; a point of a sparse voxel is kept when one
    of its voxel's 26 neighbours is a kept voxel (SciPy's ``binary_dilation``)."""
    n = pts.shape[0]
    c0, c1, c2 = cells[0], cells[1], cells[2]
    flat = np.empty(n, np.int64)
    count = np.zeros(c0 * c1 * c2, np.int32)
    for i in range(n):
        a = min(np.int64(math.floor((pts[i, 0] - lo[0]) / edge)), c0 - 1)
        b = min(np.int64(math.floor((pts[i, 1] - lo[1]) / edge)), c1 - 1)
        c = min(np.int64(math.floor((pts[i, 2] - lo[2]) / edge)), c2 - 1)
        f = (a * c1 + b) * c2 + c
        flat[i] = f
        count[f] += 1
    parent = np.full(c0 * c1 * c2, -1, np.int32)
    occupied = 0
    for a in range(c0):
        for b in range(c1):
            for c in range(c2):
                f = (a * c1 + b) * c2 + c
                if count[f] < min_points:
                    continue
                occupied += 1
                parent[f] = f
                rp = f
                for da in range(-1, 1):
                    aa = a + da
                    if aa < 0:
                        continue
                    for db in range(-1, 2):
                        bb = b + db
                        if bb < 0 or bb >= c1 or (da == 0 and db > 0):
                            continue
                        for dc in range(-1, 2):
                            cc = c + dc
                            if cc < 0 or cc >= c2 or (da == 0 and db == 0 and dc >= 0):
                                continue
                            g = (aa * c1 + bb) * c2 + cc
                            if parent[g] >= 0:
                                rp = _union(parent, rp, g)
    keep = np.ones(n, np.bool_)
    if occupied == 0:
        return keep
    size = np.zeros(c0 * c1 * c2, np.int64)       # points per component, at its root
    for f in range(c0 * c1 * c2):
        if parent[f] >= 0:
            r = _root(parent, f)
            parent[f] = r
            size[r] += count[f]
    big = 0
    for f in range(c0 * c1 * c2):
        big = max(big, size[f])
    thr = max(1.0, keep_fraction * big)
    kept = np.zeros(c0 * c1 * c2, np.bool_)
    for f in range(c0 * c1 * c2):
        if parent[f] >= 0:
            kept[f] = size[parent[f]] >= thr
    for i in range(n):
        f = flat[i]
        if parent[f] >= 0:
            keep[i] = kept[f]
            continue
        a = f // (c1 * c2)
        b = (f // c2) % c1
        c = f % c2
        near = False
        for aa in range(max(a - 1, 0), min(a + 2, c0)):
            for bb in range(max(b - 1, 0), min(b + 2, c1)):
                for cc in range(max(c - 1, 0), min(c + 2, c2)):
                    near |= kept[(aa * c1 + bb) * c2 + cc]
        keep[i] = near
    return keep


def main_component(points: np.ndarray, voxel: float = 0.04, min_points: int = 2,
                   keep_fraction: float = 0.25) -> np.ndarray:
    """Boolean mask of the points in the main connected component(s) of ``points``.

    Args:
        points: ``(N, 3)`` points (metres).
        voxel: grid edge; two points are connected when their voxels touch (26-neighbourhood).
            The edge grows when the extent would need more than two million cells.
        min_points: points a voxel needs to count as occupied (the points of a sparser voxel
            are kept when it touches a kept voxel).
        keep_fraction: other components are kept when they have at least this fraction of
            the largest one's points (an object seen in two parts, e.g. past an occluder).
    Returns:
        ``(N,)`` bool; all True when the cloud has no component (too sparse to judge).

    >>> rng = np.random.default_rng(0)
    >>> body = rng.uniform(0, 0.3, size=(3000, 3))
    >>> stray = np.array([[1.5, 0.0, 0.0], [1.5, 0.01, 0.0], [3.0, 3.0, 3.0]])
    >>> keep = main_component(np.concatenate([body, stray]))
    >>> int(keep.sum()), bool(keep[-3:].any())
    (3000, False)
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=bool)
    box = bounds(pts)                           # pts.min(0), pts.max(0) by a kernel
    lo, hi = (pts.min(0), pts.max(0)) if box is None else box
    ext = hi - lo
    edge = float(voxel)
    cells = np.floor(ext / edge).astype(np.int64) + 1
    while int(np.prod(cells)) > _MAX_CELLS:
        edge *= 1.5
        cells = np.floor(ext / edge).astype(np.int64) + 1
    if AVAILABLE and box is not None:
        _compile()
        return _main_voxels(pts, lo, edge, cells, int(min_points), float(keep_fraction))
    ijk = np.minimum(np.floor((pts - lo) / edge).astype(np.int64), cells - 1)
    flat = np.ravel_multi_index(ijk.T, cells)
    counts = np.bincount(flat, minlength=int(np.prod(cells)))
    occupied = (counts >= min_points).reshape(cells)
    labels, num = ndimage.label(occupied, structure=np.ones((3, 3, 3), dtype=bool))
    if num == 0:
        return np.ones(n, dtype=bool)
    lab = labels.reshape(-1)[flat]
    sizes = np.bincount(labels.reshape(-1)[flat], minlength=num + 1)
    sizes[0] = 0
    keep_labels = sizes >= max(1, keep_fraction * sizes.max())
    keep_labels[0] = False
    kept = keep_labels[labels]
    # points of sparse voxels (fewer than min_points) are kept when they touch a kept voxel
    near = ndimage.binary_dilation(kept, structure=np.ones((3, 3, 3), dtype=bool)).reshape(-1)[flat]
    return keep_labels[lab] | ((lab == 0) & near)


# ---------------------------------------------------------------------- image-space cleaning of a view

def depth_segments(depth: np.ndarray, mask: np.ndarray, jump: float = 0.01,
                   jump_z2: float = 0.01, slope: bool = False) -> tuple[np.ndarray, int]:
    """Connected components of a mask's valid-depth pixels that do not cross depth discontinuities.

    Two 8-neighbouring pixels of ``mask`` with valid depth ``z1``, ``z2`` are connected when
    ``|z1 - z2| <= jump + jump_z2 * min(z1, z2)^2``: the quadratic term follows the Kinect's
    depth noise and disparity quantisation (both grow with z^2: a 1/8-pixel disparity step is
    2.9 mm at 1 m and 2.6 cm at 3 m for f = 580 px, b = 7.5 cm), the constant term covers
    surfaces seen obliquely near the camera. An occluder in front of the object, the background
    behind it and the flying pixels between the two are then separate components even where
    they touch in 3D (a 26-connected voxel grid joins a chair to the table it stands at).

    With ``slope``, two neighbours that the step parts are still joined where the surface runs
    on through them as a plane: on a plane the inverse depth is linear in the pixel coordinates,
    so ``|1/z_b - 2/z_a + 1/z_c| <= (jump + jump_z2 * zm^2) / zm^2`` with ``c`` the pixel beyond
    ``a`` (or the same about ``b``), all three valid in the mask. A table top seen at a grazing
    angle steps by several centimetres from row to row far from the camera and would otherwise
    fall apart into slivers; an occluding edge breaks the linearity and stays cut.

    Args:
        depth: ``(H, W)`` metres, 0 = invalid (invalid pixels connect nothing).
        mask: ``(H, W)`` bool.
        jump: constant part of the largest depth step between neighbours, metres.
        jump_z2: quadratic part, 1/metres (times z^2).
        slope: also join along planes (above).
    Returns:
        ``(H, W)`` int32 labels (-1 outside the mask or without depth) and the number of components.
    """
    return _segments(depth, mask, jump, jump_z2, slope)[:2]


def _segments(depth: np.ndarray, mask: np.ndarray, jump: float, jump_z2: float,
              slope: bool = False) -> tuple[np.ndarray, int, Optional[np.ndarray]]:
    """:func:`depth_segments`, and from the compiled kernel the pixels per segment (else None)."""
    depth = np.asarray(depth)
    mask = np.asarray(mask, dtype=bool)
    labels = np.full(depth.shape, -1, dtype=np.int32)
    if AVAILABLE and depth.ndim == 2 and mask.shape == depth.shape and depth.dtype.kind in "fiu" and depth.dtype != np.float16:
        _compile()
        mask = np.ascontiguousarray(mask)
        num, sizes = _depth_labels(depth, mask, *_words(mask), float(jump), float(jump_z2), labels, bool(slope))
        return labels, int(num), sizes
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    valid = mask & (depth > 0)
    if not valid.any():
        return labels, 0, None
    rows = np.flatnonzero(valid.any(1))
    cols = np.flatnonzero(valid.any(0))
    y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    v = valid[y0:y1, x0:x1]
    z = np.where(v, depth[y0:y1, x0:x1], 0).astype(np.float64)
    h, w = v.shape
    n = int(v.sum())
    ids = np.full((h, w), -1, dtype=np.int32)
    ids[v] = np.arange(n, dtype=np.int32)
    # the graph in CSR form directly: 4 slots per pixel (its right, lower and two lower diagonal
    # neighbours), a slot without an edge a self-loop (which joins nothing): no COO -> CSR sort
    nbr = np.empty((n, 4), dtype=np.int32)
    nbr[:] = np.arange(n, dtype=np.int32)[:, None]
    for k, (dy, dx) in enumerate(((0, 1), (1, 0), (1, 1), (1, -1))):
        a = (slice(0, h - dy), slice(max(0, -dx), w - max(0, dx)))
        b = (slice(dy, h), slice(max(0, dx), w + min(0, dx)))
        za, zb = z[a], z[b]
        zm = np.minimum(za, zb)
        ok = v[a] & v[b] & (np.abs(za - zb) <= jump + jump_z2 * zm * zm)
        if slope:
            ok |= _slope_pairs(z, v, dy, dx, jump, jump_z2) & v[a] & v[b]
        nbr[ids[a][ok], k] = ids[b][ok]
    graph = csr_matrix((np.ones(4 * n), nbr.reshape(-1), np.arange(0, 4 * n + 1, 4, dtype=np.int32)), shape=(n, n))
    num, lab = connected_components(graph, directed=False)
    labels[y0:y1, x0:x1][v] = lab.astype(np.int32)
    return labels, int(num), None


def _slope_pairs(z: np.ndarray, v: np.ndarray, dy: int, dx: int, jump: float, jump_z2: float) -> np.ndarray:
    """The slope rule of :func:`depth_segments` (numpy; the kernel's arithmetic) for the pairs
    ``a = (y, x)``, ``b = (y + dy, x + dx)`` of the window ``z`` (float64, valid ``v``), shaped as
    the SciPy path's slices."""
    h, w = z.shape
    pad = 2
    zz = np.ones((h + 2 * pad, w + 2 * pad))
    ok = np.zeros(zz.shape, dtype=bool)
    zz[pad:pad + h, pad:pad + w] = np.where(v, z, 1.0)
    ok[pad:pad + h, pad:pad + w] = v

    def at(oy, ox):     # the window shifted by (oy, ox), over the pairs' a-part
        ys = slice(pad + oy, pad + oy + h - dy)
        xs = slice(pad + ox + max(0, -dx), pad + ox + w - max(0, dx))
        return zz[ys, xs], ok[ys, xs]

    za, _ = at(0, 0)
    zb, _ = at(dy, dx)
    zc, vc = at(-dy, -dx)
    zd, vd = at(2 * dy, 2 * dx)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        zm = np.minimum(za, zb)
        tol = (jump + jump_z2 * zm * zm) / (zm * zm)
        ua, ub, uc, ud = 1.0 / za, 1.0 / zb, 1.0 / zc, 1.0 / zd
        return (vc & (np.abs(ub - 2.0 * ua + uc) <= tol)) | (vd & (np.abs(ua - 2.0 * ub + ud) <= tol))


class SegmentCache:
    """:func:`depth_segments` of the masks of one frame, computed once each (masks are looked up
    by identity: the cache holds them, so their ids stay valid)."""

    def __init__(self, depth: np.ndarray, jump: float, jump_z2: float, exclude: Optional[np.ndarray] = None,
                 slope: bool = False):
        self.depth, self.jump, self.jump_z2, self.exclude, self.slope = depth, jump, jump_z2, exclude, slope
        self._items: list[tuple[np.ndarray, np.ndarray, int]] = []
        self._sizes: list[tuple[np.ndarray, np.ndarray]] = []
        self._boxes: list[tuple[np.ndarray, tuple]] = []
        self._kept: list[tuple[np.ndarray, np.ndarray]] = []

    def set_box(self, mask: np.ndarray, box: Sequence[int]) -> None:
        """Record the detection box of ``mask`` (rule 1's check of what the other detection keeps)."""
        self._boxes.append((mask, tuple(int(v) for v in box)))

    def box(self, mask: np.ndarray) -> Optional[tuple]:
        """The box recorded for ``mask`` by :meth:`set_box`, or None."""
        for m, b in self._boxes:
            if m is mask:
                return b
        return None

    def kept_labels(self, mask: np.ndarray, keep: Callable[[], np.ndarray]) -> np.ndarray:
        """Per segment of ``mask`` (:meth:`get`'s labels), whether ``keep()`` (the detection's own
        cleaning without rule 1, called once per mask) keeps it."""
        for m, kept in self._kept:
            if m is mask:
                return kept
        labels, num = self.get(mask)
        kept = np.zeros(num, dtype=bool)
        k = keep()
        kept[labels[k & (labels >= 0)]] = True
        self._kept.append((mask, kept))
        return kept

    def sizes(self, mask: np.ndarray) -> np.ndarray:
        """Pixels per segment of ``mask`` (:meth:`get`'s labels), counted once."""
        for m, sizes in self._sizes:
            if m is mask:
                return sizes
        labels, _ = self.get(mask)
        sizes = np.bincount(labels[labels >= 0])
        self._sizes.append((mask, sizes))
        return sizes

    def get(self, mask: np.ndarray) -> tuple[np.ndarray, int]:
        for m, labels, num in self._items:
            if m is mask:
                return labels, num
        m = np.asarray(mask, dtype=bool)
        if self.exclude is not None:
            m = m & ~self.exclude
        labels, num, sizes = _segments(self.depth, m, self.jump, self.jump_z2, self.slope)
        self._items.append((mask, labels, num))
        if sizes is not None:                       # the kernel counted them
            self._sizes.append((mask, sizes))
        return labels, num


def view_pixels(depth: np.ndarray, mask: np.ndarray, others=(), jump: float = 0.01, jump_z2: float = 0.01,
                keep_fraction: float = 0.25, claim: float = 0.5, exclude: Optional[np.ndarray] = None,
                box: Optional[Sequence[int]] = None, focal: float = 0.0, margin: float = 0.1,
                spill: float = 0.3, depth_spread: float = 1.0, cache: Optional[SegmentCache] = None,
                through: float = 1.0, extent: float = 0.0, claim_kept: bool = False, slope: bool = False,
                part_fraction: Optional[float] = None) -> np.ndarray:
    """The pixels of a detection's mask that belong to its object: its main depth segment(s).

    The mask (less ``exclude``, the floor) is split into :func:`depth_segments`, and segments that
    are not the object are dropped by four rules, each a fact about one view of a real sensor:

    1. *One surface, one object* (``claim``): a segment more than ``claim`` inside another
       detection's mask, where that mask's depth segment holding it is larger, is that
       detection's (the box of a chair half hidden behind another chair holds mostly the near
       chair, which its own detection segments whole). With ``claim_kept``, only when that
       detection's own cleaning (rules 2-5, its box from the ``cache``) keeps its segment: a
       chair's mask that also holds the table top behind it leaves the top to the table.
    2. *The object is in front of what is seen around and through it*: the main segment is the
       nearest (mean depth) of those with at least ``keep_fraction`` of the largest one's pixels
       (a table's box is half floor and wall seen between its legs, a chair's box half the wall
       behind it) and, with ``extent`` > 0, a bounding rectangle of at least ``extent`` x the
       largest of theirs (*the object spans its box*: a piece of an undetected occluder in front
       of a chair fills a corner of the chair's box, the chair its height).
    3. *Background runs on beyond the box* (``box``, ``margin``, ``spill``): a segment behind the
       main one whose surface runs on, without a depth step, into the band of ``margin`` x the
       box's longer side around the box, over more than ``spill`` x its own pixels, is background
       (the wall behind a chair), not a part of the object (those end at the box, up to the
       detector's jitter).
    4. *An object is about as deep as it is wide* (``focal``, ``depth_spread``): other segments
       with at least ``part_fraction`` of the main one's pixels are kept (an object seen in parts
       past an occluder) when their mean depth is within ``depth_spread`` x the box's metric
       size (longer side x depth / focal) of the main segment's (an undetected occluder cut by
       the box, the background seen through a table). With ``part_fraction`` 0 every segment
       within that depth is kept, however small: a table top seen at a grazing angle keeps only
       scattered valid pixels, each its own segment of a few pixels, and each covers much of it.
    5. *What is seen through or past the object is not the object* (``through``): where the
       object shows in few pixels of valid depth (a glass bottle: its label, and the wall seen
       through its glass), rule 2's main segment is the background. A main segment that runs on
       into the band (as in rule 3) over more than ``through`` x its own pixels and lies more than
       ``depth_spread`` box sizes behind a segment of at least 2 pixels that does not run on
       (``spill``) is dropped with every other such segment before rules 2-4 pick again; an
       occluder far in front of a large object (a chair before a sofa) leaves the object alone,
       since the object's own segment does not run on that far beyond its box.

    Args:
        depth: ``(H, W)`` metres, 0 = invalid.
        mask: ``(H, W)`` bool, this detection's segmentation.
        others: the masks of the frame's other detections (``(H, W)`` bool each).
        jump, jump_z2: the depth-step threshold of :func:`depth_segments`.
        keep_fraction: see rule 2 (and rule 4 without ``part_fraction``).
        claim: rule 1 (>= 1: off).
        exclude: ``(H, W)`` bool, pixels of no object (the floor), removed from every mask first:
            the floor joins the legs of a chair to the next chair's without any depth step.
        box: the detection box ``(x0, y0, x1, y1)``; None: rules 3 and 4 off.
        focal: focal length in pixels (rule 4; 0: off).
        margin, spill: rule 3 (``spill`` 0: off).
        depth_spread: rule 4 (and rule 5's depth gap).
        through: rule 5 (0: off).
        cache: a :class:`SegmentCache` of this frame (same depth, thresholds and ``exclude``), to
            segment each mask of a frame once when all its detections are cleaned.
        extent: rule 2's share of the largest bounding rectangle (0: off).
        claim_kept: rule 1 only for segments that the other detection keeps (needs its box in
            ``cache``, :meth:`SegmentCache.set_box`; without one, rule 1 as without the flag).
        slope: :func:`depth_segments`' slope rule (a ``cache`` given carries its own setting).
        part_fraction: rule 4's share of the main segment's pixels (None: ``keep_fraction``).
    Returns:
        ``(H, W)`` bool: kept pixels (a subset of ``mask`` with valid depth); all False when every
        segment is claimed.

    >>> depth = np.full((40, 60), 2.0); depth[:, 30:] = 3.0       # two surfaces 1 m apart
    >>> mask = np.ones((40, 60), bool); mask[:, 45:] = False      # 30 + 15 columns
    >>> keep = view_pixels(depth, mask, box=(0, 0, 45, 40), focal=525.0)   # the nearer one
    >>> int(keep.sum()), bool(keep[:, 30:].any())
    (1200, False)
    """
    if cache is None:
        cache = SegmentCache(depth, jump, jump_z2, exclude, slope)
    slope = cache.slope
    labels_full, num = cache.get(mask)
    mask_full = np.asarray(mask, dtype=bool)
    keep_full = np.zeros(labels_full.shape, dtype=bool)
    if num == 0:
        return keep_full
    # every labelled pixel lies in the mask, and rule 3's band lies around the box: the rules
    # run on the window holding both (the same values as on the whole frame, a fraction of the work)
    win = _window(mask_full, box if spill > 0 else None, margin)
    if win is None:
        return keep_full
    labels = labels_full[win]
    depth_w = np.asarray(depth)[win]
    mask = mask_full[win]
    exclude_w = None if exclude is None else np.asarray(exclude, dtype=bool)[win]
    if exclude_w is not None:
        mask = mask & ~exclude_w
    keep = keep_full[win]                                          # a view: writes go to keep_full
    inside = labels >= 0
    lab = labels[inside]
    if AVAILABLE and labels.shape == depth_w.shape and depth_w.dtype.kind in "fiu" and depth_w.dtype != np.float16:
        _compile()
        sizes, zsum = _segment_sums(labels, depth_w, num)  # the bincounts below, in one pass
    else:
        sizes, zsum = np.bincount(lab, minlength=num), None
    alive = sizes > 0
    for other in others:                                           # rule 1
        shared = inside & np.asarray(other, dtype=bool)[win]
        if not shared.any():
            continue
        held_by = labels[shared]
        overlap = np.bincount(held_by, minlength=num)
        contested = alive & (overlap > claim * sizes)
        if not contested.any():
            continue
        olabels_full, _ = cache.get(other)
        osizes = cache.sizes(other)
        okept = None
        obox = cache.box(other) if claim_kept else None
        if obox is not None:
            def own_cleaning(other=other, obox=obox):
                return view_pixels(depth, other, (), jump, jump_z2, keep_fraction, claim, exclude, obox, focal, margin,
                                   spill, depth_spread, cache, through, extent, False, slope, part_fraction)
            okept = cache.kept_labels(other, own_cleaning)
        alive &= ~_claimed(held_by, olabels_full[win][shared], contested, osizes, sizes, okept)
    if not alive.any():
        return keep_full
    if zsum is None:
        zsum = np.bincount(lab, weights=depth_w[inside], minlength=num)
    zmean = zsum / np.maximum(sizes, 1)

    ext = segment_extents(labels, num) if extent > 0 else None      # rule 2: the segments' rectangles

    def nearest_large(alive: np.ndarray) -> int:                   # rule 2
        big = alive & (sizes >= keep_fraction * sizes[alive].max())
        if ext is not None:
            big &= ext >= extent * ext[big].max()
        return int(np.flatnonzero(big)[np.argmin(zmean[big])])

    main = nearest_large(alive)
    spills = None
    if through > 0 and box is not None and spill > 0 and focal > 0:                   # rule 5
        side = max(box[2] - box[0], box[3] - box[1]) / focal      # metric size per metre of depth
        front = alive & (sizes >= 2) & (zmean[main] - zmean > depth_spread * side * zmean)
        if front.any():
            spills = _spill_of(depth_w, mask, labels, num, box, win, margin, jump, jump_z2, exclude_w, slope)
            front &= spills <= spill * sizes
        if front.any():
            nearest = float(zmean[front].min())
            seen_past = alive & (zmean - nearest > depth_spread * side * nearest) & (spills > through * sizes)
            if seen_past[main]:
                alive &= ~seen_past
                main = nearest_large(alive)
    ok = alive & (sizes >= (keep_fraction if part_fraction is None else part_fraction) * sizes[main])
    if box is not None and focal > 0:                              # rule 4
        extent = max(box[2] - box[0], box[3] - box[1]) * zmean[main] / focal
        ok &= np.abs(zmean - zmean[main]) <= depth_spread * extent
    ok[main] = True
    behind = ok & (zmean > zmean[main])
    if box is not None and spill > 0 and behind.any():            # rule 3
        # the band is grown only where a segment behind the main one can run on into it
        if spills is None and (slope or _near_band(labels, num, box, win)[behind].any()):
            spills = _spill_of(depth_w, mask, labels, num, box, win, margin, jump, jump_z2, exclude_w, slope)
        if spills is not None:
            ok &= ~(behind & (spills > spill * sizes))
    keep[inside] = ok[lab]
    return keep_full


def _claimed(labels: np.ndarray, olabels: np.ndarray, contested: np.ndarray, osizes: np.ndarray,
             sizes: np.ndarray, okept: Optional[np.ndarray] = None) -> np.ndarray:
    """Rule 1 of :func:`view_pixels` for one other mask: per segment, whether it is ``contested`` and
    the other mask's segment holding most of its shared pixels (the lowest label of those holding
    the most) has more pixels (``osizes``) than it (``sizes``). ``labels``, ``olabels``: the two
    labellings of the shared pixels (``olabels`` -1: none); ``okept``: per other segment, whether the
    other detection keeps it (None: all). One sort for all the contested segments
    instead of one pass over the window for each (``np.bincount(held).argmax()`` per segment)."""
    out = np.zeros(len(sizes), dtype=bool)
    sel = contested[labels] & (olabels >= 0)
    if not sel.any():
        return out
    c, o = labels[sel].astype(np.int64), olabels[sel].astype(np.int64)
    span = int(o.max()) + 1
    keys, counts = np.unique(c * span + o, return_counts=True)
    kc, ko = keys // span, keys % span
    order = np.lexsort((ko, -counts, kc))                 # per segment: most held first, then the lowest label
    kc, ko = kc[order], ko[order]
    first = np.ones(len(kc), dtype=bool)
    first[1:] = kc[1:] != kc[:-1]
    c, o = kc[first], ko[first]
    won = osizes[o] > sizes[c]
    if okept is not None:
        won &= okept[o]
    out[c[won]] = True
    return out


def _near_band(labels: np.ndarray, num: int, box, win) -> np.ndarray:
    """Per segment of the window ``win``'s ``labels``: whether it has a pixel outside ``box`` shrunk by
    one pixel, i.e. next to or in rule 3's band. Only such a segment can run on into the band
    (:func:`_spill`'s growing joins a segment to band pixels it touches; two segments of the mask
    it does not join, as they are cut by the same depth step, unless the slope rule looks past
    them), so where no segment behind the main one is, rule 3 needs no growing: a table top's
    scattered pixels in the middle of the box."""
    oy, ox = win[0].start, win[1].start
    x0, y0, x1, y1 = (int(v) for v in box)
    outer = labels >= 0
    outer[max(y0 + 1 - oy, 0):max(y1 - 1 - oy, 0), max(x0 + 1 - ox, 0):max(x1 - 1 - ox, 0)] = False
    near = np.zeros(num, dtype=bool)
    near[labels[outer]] = True
    return near


def _spill_of(depth_w, mask, labels, num, box, win, margin, jump, jump_z2, exclude_w, slope=False) -> np.ndarray:
    """:func:`_spill` of the window ``win`` of :func:`view_pixels` (``box`` in frame pixels)."""
    oy, ox = win[0].start, win[1].start
    wbox = (int(box[0]) - ox, int(box[1]) - oy, int(box[2]) - ox, int(box[3]) - oy)
    return _spill(depth_w, mask, labels, num, wbox, margin, jump, jump_z2, exclude_w, slope)


def _band(box, margin: float) -> int:
    """Width in pixels of rule 3's band around ``box``."""
    x0, y0, x1, y1 = (int(v) for v in box)
    return int(round(margin * max(x1 - x0, y1 - y0)))


def _window(mask: np.ndarray, box, margin: float) -> Optional[tuple[slice, slice]]:
    """Rows and columns holding ``mask`` and, with a ``box``, the band of :func:`_band` around it."""
    if AVAILABLE and mask.ndim == 2 and mask.dtype == bool:
        _compile()
        y0, y1, x0, x1 = (int(v) for v in _mask_window(*_words(mask)))
        if y0 >= y1:
            return None
    else:
        rows = np.flatnonzero(mask.any(1))
        cols = np.flatnonzero(mask.any(0))
        if not len(rows):
            return None
        y0, y1, x0, x1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    if box is not None:
        h, w = mask.shape
        bx0, by0, bx1, by1 = (int(v) for v in box)
        b = _band(box, margin)
        y0, y1 = min(y0, max(0, by0 - b)), max(y1, min(h, by1 + b))
        x0, x1 = min(x0, max(0, bx0 - b)), max(x1, min(w, bx1 + b))
    return slice(y0, y1), slice(x0, x1)


def _spill(depth: np.ndarray, mask: np.ndarray, labels: np.ndarray, num: int, box, margin: float,
           jump: float, jump_z2: float, exclude: Optional[np.ndarray], slope: bool = False) -> np.ndarray:
    """Per segment of ``labels``: pixels of the band around ``box`` that its surface runs on into."""
    h, w = depth.shape
    x0, y0, x1, y1 = (int(v) for v in box)
    b = _band(box, margin)
    band = np.zeros((h, w), dtype=bool)
    band[max(0, y0 - b):min(h, y1 + b), max(0, x0 - b):min(w, x1 + b)] = True
    band[y0:y1, x0:x1] = False
    if exclude is not None:
        band &= ~exclude
    grown, _ = depth_segments(depth, mask | band, jump, jump_z2, slope)
    out_count = np.bincount(grown[band & (grown >= 0)], minlength=int(grown.max()) + 1)
    inside = labels >= 0
    # each segment lies in one grown segment (growing only joins segments)
    pair = np.zeros(num, dtype=np.int64)
    pair[labels[inside]] = grown[inside]
    return out_count[pair]
