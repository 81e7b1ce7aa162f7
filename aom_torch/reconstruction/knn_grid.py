"""Exact k nearest neighbour distances of a 3-D point cloud on a uniform grid (numba, CPU).

The outlier removal of every refit (§2.2.4, Alg. 5.3) needs each point's mean distance to its k
nearest neighbours; SciPy's ``cKDTree`` and Open3D's search took about a quarter of ``aom map``'s
CPU time. Here the points are binned into cubic cells 1.3 times as wide as a typical k-th
neighbour distance (estimated from a few exact queries on a coarser grid) and queried cell by
cell: the points of a cell's 3 x 3 x 3 block are gathered once, and each query of the cell keeps
the k smallest of its distances to them, found by a threshold from the previous query and a short
insertion sort. Where the k-th is farther than the block's faces (or the block holds fewer than k
points) the query instead visits the rings of cells around its own until the k-th best distance
is no larger than the distance to the unvisited cells; a query that four rings do not settle (a
sparse point far from the surfaces that set the cell size) is answered afterwards by the same
ring search on a grid of 8x coarser cells, built only when there is one. The result is exact:
the same sorted distances as ``cKDTree.query`` (squared distances summed x, y, z in float64, then
``sqrt``; a test compares them bit for bit), so the mean distances, and the inliers kept, are the
same. Large clouds are queried by two threads (the kernels release the GIL). No torch: part of
the robot runtime.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from typing import Optional

import numpy as np

from aom_torch.core import jit
from aom_torch.core.errors import InputError
from aom_torch.core.kernels import pairwise_leaf

AVAILABLE = jit.AVAILABLE
"""Whether :func:`knn_distances` can run (numba installed, ``AOM_NUMBA`` not 0)."""

PARALLEL_MIN_POINTS = 20000
"""Clouds at least this large are queried by two threads."""
_SAMPLE_QUERIES = 64
_CELL_OVER_KTH = 1.3
_MAX_RINGS = 4
"""Rings of cells a query of :func:`_query_cells` searches before it is left to a coarser grid."""
_FAR_CELLS = 8.0
"""How much coarser that grid's cells are."""
_MAX_CELLS_PER_POINT = 32
"""Memory cap of the grid: at most this many cells a point (the cell index, int64: 256 bytes a
point). A surface inside a large box of sparse points needs many empty cells: the 30 cm sphere
with 5 % sparse points in a 2 m cube of the reconstruction benchmark needs 28 a point at k = 30
(8 sent it to cKDTree, 1.2x Open3D's time; 32: 0.44x)."""

_KERNELS = ("_cell_of", "_build", "_query_one", "pairwise_leaf", "_emit", "_query_cells", "_query_rows",
            "_sample_kth")


def _compile() -> None:
    jit.compile_kernels(globals(), _KERNELS)


def _cell_of(v, lo, h, n):
    c = int((v - lo) / h)
    return min(max(c, 0), n - 1)


def _build(p, lo, h, dims, cells, start, sp, order):
    """Bin ``p (N, 3)`` into the grid: per point its cell ``(N, 3)``; points sorted by cell into
    ``sp`` (``order``: their indices in ``p``); ``start (ncell + 1,)`` the first sorted point of every cell."""
    n = p.shape[0]
    nx, ny, nz = dims[0], dims[1], dims[2]
    key = np.empty(n, np.int64)
    for i in range(n):
        a = _cell_of(p[i, 0], lo[0], h, nx)
        b = _cell_of(p[i, 1], lo[1], h, ny)
        c = _cell_of(p[i, 2], lo[2], h, nz)
        cells[i, 0] = a
        cells[i, 1] = b
        cells[i, 2] = c
        key[i] = (a * ny + b) * nz + c
    start[:] = 0
    for i in range(n):
        start[key[i] + 1] += 1
    for c in range(start.shape[0] - 1):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    for i in range(n):
        j = fill[key[i]]
        fill[key[i]] += 1
        sp[j, 0] = p[i, 0]
        sp[j, 1] = p[i, 1]
        sp[j, 2] = p[i, 2]
        order[j] = i


def _query_one(px, py, pz, a0, b0, c0, sp, start, dims, lo, h, k, best, rmax):
    """The ``k`` smallest squared distances from ``(px, py, pz)`` (in cell ``(a0, b0, c0)``) to the
    points ``sp``, ascending, into ``best``; returns how many were found (``< k`` only when the
    cloud has fewer points), or -1 when ``rmax`` rings of cells around the query did not settle them."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    cnt = 0
    r = 0
    while True:
        for a in range(max(a0 - r, 0), min(a0 + r, nx - 1) + 1):
            for b in range(max(b0 - r, 0), min(b0 + r, ny - 1) + 1):
                on_shell_ab = abs(a - a0) == r or abs(b - b0) == r
                c_hi = min(c0 + r, nz - 1)
                c = max(c0 - r, 0)
                while c <= c_hi:
                    if not on_shell_ab and abs(c - c0) != r:
                        c = c0 + r if c < c0 + r else c_hi + 1     # only the two caps of this column
                        continue
                    cc = (a * ny + b) * nz + c
                    if cnt >= k:
                        # skip a cell whose nearest point to the query is farther than the k-th best
                        ex = max(lo[0] + a * h - px, px - (lo[0] + (a + 1) * h), 0.0)
                        ey = max(lo[1] + b * h - py, py - (lo[1] + (b + 1) * h), 0.0)
                        ez = max(lo[2] + c * h - pz, pz - (lo[2] + (c + 1) * h), 0.0)
                        if (ex * ex + ey * ey + ez * ez) * (1.0 - 1e-9) > best[k - 1]:
                            c += 1
                            continue
                    for j in range(start[cc], start[cc + 1]):
                        dx = sp[j, 0] - px
                        dy = sp[j, 1] - py
                        dz = sp[j, 2] - pz
                        d2 = dx * dx + dy * dy + dz * dz
                        if cnt < k:
                            q = cnt
                            cnt += 1
                        elif d2 < best[k - 1]:
                            q = k - 1
                        else:
                            continue
                        while q > 0 and best[q - 1] > d2:       # insertion: best stays sorted
                            best[q] = best[q - 1]
                            q -= 1
                        best[q] = d2
                    c += 1
        # every point outside the visited (2r + 1)^3 cells is at least this far away
        bound = min(px - (lo[0] + (a0 - r) * h), lo[0] + (a0 + r + 1) * h - px,
                    py - (lo[1] + (b0 - r) * h), lo[1] + (b0 + r + 1) * h - py,
                    pz - (lo[2] + (c0 - r) * h), lo[2] + (c0 + r + 1) * h - pz)
        bound = max(bound * (1.0 - 1e-12), 0.0)
        covered = a0 - r <= 0 and b0 - r <= 0 and c0 - r <= 0 and a0 + r >= nx - 1 and b0 + r >= ny - 1 \
            and c0 + r >= nz - 1
        if covered or (cnt >= k and best[k - 1] <= bound * bound):
            return cnt
        if r >= rmax:
            return -1
        r += 1


def _emit(best, k, skip, means, i, out_mean, out):
    """Query ``i``'s result from its ``k`` squared distances ``best``: their square roots into the
    row ``out[i]``, or (``means``) the mean of those past the first ``skip`` into ``out_mean[i]``."""
    if means:
        for s in range(k):
            best[s] = math.sqrt(best[s])
        out_mean[i] = pairwise_leaf(best, skip, k - skip, 0.0) / (k - skip)
    else:
        for s in range(k):
            out[i, s] = math.sqrt(best[s])


def _query_cells(sp, order, start, dims, lo, h, k, skip, means, cc0, cc1, out_mean, out, deferred):
    """The queries of the cells ``cc0..cc1``, cell by cell: the points of the cell's 3 x 3 x 3 block
    are gathered once into contiguous rows, and each query of the cell takes its ``k`` smallest
    squared distances to them (those below 1.25 x the previous query's k-th, sorted; more if too
    few). They are its true nearest neighbours when the k-th is no farther than the block's faces
    (the same test as :func:`_query_one`'s); otherwise, or with fewer than ``k`` points in the
    block, the query runs :func:`_query_one`, and a query that its rings do not settle within
    :data:`_MAX_RINGS` (a sparse point far from the surfaces that set the cell size) is left to the
    caller (:func:`_far_rows`): its index goes into ``deferred``, and the count of those is returned. ``means`` False:
    the ``k`` distances into ``out (N, k)``; True: their mean over the columns ``skip:`` into
    ``out_mean (N,)`` (:func:`~aom_torch.core.kernels.pairwise_leaf`)."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    cap = 64
    bx = np.empty(cap, np.float64)
    by = np.empty(cap, np.float64)
    bz = np.empty(cap, np.float64)
    d2 = np.empty(cap, np.float64)
    sel = np.empty(cap, np.float64)
    best = np.empty(k, np.float64)
    tau = -1.0
    nd = 0
    for cc in range(cc0, cc1):
        q0, q1 = start[cc], start[cc + 1]
        if q0 == q1:
            continue
        c = cc % nz
        b = (cc // nz) % ny
        a = cc // (nz * ny)
        a_lo, a_hi = max(a - 1, 0), min(a + 1, nx - 1)
        b_lo, b_hi = max(b - 1, 0), min(b + 1, ny - 1)
        c_lo, c_hi = max(c - 1, 0), min(c + 1, nz - 1)
        m = 0
        for aa in range(a_lo, a_hi + 1):
            for bb in range(b_lo, b_hi + 1):
                base = (aa * ny + bb) * nz
                m += start[base + c_hi + 1] - start[base + c_lo]
        if m > cap:
            cap = 2 * m
            bx = np.empty(cap, np.float64)
            by = np.empty(cap, np.float64)
            bz = np.empty(cap, np.float64)
            d2 = np.empty(cap, np.float64)
            sel = np.empty(cap, np.float64)
        m = 0
        for aa in range(a_lo, a_hi + 1):
            for bb in range(b_lo, b_hi + 1):
                base = (aa * ny + bb) * nz
                for j in range(start[base + c_lo], start[base + c_hi + 1]):   # a column: contiguous
                    bx[m] = sp[j, 0]
                    by[m] = sp[j, 1]
                    bz[m] = sp[j, 2]
                    m += 1
        # the block's faces beyond which the cloud has points (none past the grid's border)
        fx0 = lo[0] + a_lo * h if a_lo > 0 else -np.inf
        fx1 = lo[0] + (a_hi + 1) * h if a_hi < nx - 1 else np.inf
        fy0 = lo[1] + b_lo * h if b_lo > 0 else -np.inf
        fy1 = lo[1] + (b_hi + 1) * h if b_hi < ny - 1 else np.inf
        fz0 = lo[2] + c_lo * h if c_lo > 0 else -np.inf
        fz1 = lo[2] + (c_hi + 1) * h if c_hi < nz - 1 else np.inf
        for q in range(q0, q1):
            px, py, pz = sp[q, 0], sp[q, 1], sp[q, 2]
            exact = m >= k
            if exact:
                for i in range(m):
                    dx = bx[i] - px
                    dy = by[i] - py
                    dz = bz[i] - pz
                    d2[i] = dx * dx + dy * dy + dz * dz
                t = tau if tau > 0 else np.inf
                while True:
                    cnt = 0
                    for i in range(m):          # keep those <= t, without a branch
                        v = d2[i]
                        sel[cnt] = v
                        cnt += v <= t
                    if cnt >= k:
                        break
                    t = t * 4.0 if cnt > 0 else np.inf
                for i in range(1, cnt):         # the k smallest of them, ascending, into sel[:k]
                    v = sel[i]
                    j = i if i < k else k
                    if j == k and v >= sel[k - 1]:
                        continue
                    while j > 0 and sel[j - 1] > v:
                        if j < k:
                            sel[j] = sel[j - 1]
                        j -= 1
                    sel[j] = v
                kth = sel[k - 1]
                tau = kth * 1.25
                bound = min(px - fx0, fx1 - px, py - fy0, fy1 - py, pz - fz0, fz1 - pz)
                bound = max(bound * (1.0 - 1e-12), 0.0)
                exact = kth <= bound * bound
            if exact:
                for s in range(k):
                    best[s] = sel[s]
            elif _query_one(px, py, pz, a, b, c, sp, start, dims, lo, h, k, best, _MAX_RINGS) < 0:
                deferred[nd] = order[q]         # far from the rest: a coarser grid answers it
                nd += 1
                continue
            _emit(best, k, skip, means, order[q], out_mean, out)
    return nd


def _query_rows(p, cells, sp, start, dims, lo, h, k, skip, means, rows, out_mean, out):
    """:func:`_query_one` (no ring limit) for the points ``rows`` of ``p``, on a grid of their own
    (``cells``: the cells of ``p``'s points in it), with :func:`_query_cells`'s outputs."""
    best = np.empty(k, np.float64)
    for j in range(rows.shape[0]):
        i = rows[j]
        _query_one(p[i, 0], p[i, 1], p[i, 2], cells[i, 0], cells[i, 1], cells[i, 2], sp, start, dims, lo, h, k,
                   best, 1 << 40)
        _emit(best, k, skip, means, i, out_mean, out)


def _sample_kth(p, cells, sp, start, dims, lo, h, k, stride, out):
    best = np.empty(k, np.float64)
    for s in range(out.shape[0]):
        i = s * stride
        _query_one(p[i, 0], p[i, 1], p[i, 2], cells[i, 0], cells[i, 1], cells[i, 2], sp, start, dims, lo, h, k,
                   best, 1 << 40)
        out[s] = math.sqrt(best[k - 1])


class _Grid:
    def __init__(self, p: np.ndarray, lo: np.ndarray, ext: np.ndarray, h: float) -> None:
        n = len(p)
        # at most _MAX_CELLS_PER_POINT cells a point (memory), at least one cell per axis
        asked = h
        while True:
            dims = np.maximum(1, np.floor(ext / h).astype(np.int64) + 1)
            if int(np.prod(dims)) <= max(_MAX_CELLS_PER_POINT * n, 64):
                break
            h *= 1.5
        self.inflation = h / asked          # how much coarser the memory cap made the cells
        self.h, self.lo, self.dims = float(h), lo.astype(np.float64), dims
        self.cells = np.empty((n, 3), np.int64)
        self.start = np.empty(int(np.prod(dims)) + 1, np.int64)
        self.sp = np.empty((n, 3), np.float64)
        self.order = np.empty(n, np.int64)
        _build(p, self.lo, self.h, self.dims, self.cells, self.start, self.sp, self.order)


def _plan(p: np.ndarray, kk: int) -> Optional[_Grid]:
    """The grid for ``kk``-NN queries of ``p`` (finite, at least two distinct points), or None for a
    cloud of a few tight clusters far apart (cells as fine as their k-th neighbour distance would
    not fit in memory and coarse cells hold whole clusters: a k-d tree suits them better)."""
    n = len(p)
    lo = p.min(0)
    ext = p.max(0) - lo
    span = float(ext.max())
    # cell size: 1.3 x the k-th neighbour distance (most queries then find their neighbours in the
    # 3 x 3 x 3 block around their cell, _query_cells), estimated by exact queries of a few points
    # on a grid sized for a cloud filling its box (too coarse for surfaces, which are sparser there)
    vol = float(np.prod(np.maximum(ext, span * 1e-3)))
    grid = _Grid(p, lo, ext, max((vol * kk / n) ** (1.0 / 3.0), span * 1e-6))
    if n > 4 * _SAMPLE_QUERIES:
        stride = n // _SAMPLE_QUERIES
        kth = np.empty(_SAMPLE_QUERIES, np.float64)
        _sample_kth(p, grid.cells, grid.sp, grid.start, grid.dims, grid.lo, grid.h, kk, stride, kth)
        h = _CELL_OVER_KTH * float(np.median(kth))
        if h > 0 and not 0.85 < h / grid.h < 1.15:
            grid = _Grid(p, lo, ext, h)
    return None if grid.inflation > 2.0 else grid


def _points(points: np.ndarray) -> tuple[np.ndarray, float]:
    p = np.ascontiguousarray(points, dtype=np.float64)
    if not len(p):
        return p, 0.0
    ext = p.max(0) - p.min(0)
    if not np.isfinite(ext).all():
        raise InputError("points: the k-NN needs finite coordinates (NaN or inf found)")
    return p, float(ext.max())


def _run_cells(grid: _Grid, kk: int, skip: int, means: bool, threads: Optional[int], out_mean: np.ndarray,
               out: np.ndarray) -> np.ndarray:
    """:func:`_query_cells` over every cell, the cells split between the threads by their points;
    returns the indices of the queries it left to :func:`_far_rows`."""
    n = len(grid.sp)
    ncell = len(grid.start) - 1
    nthreads = threads if threads is not None else (2 if n >= PARALLEL_MIN_POINTS else 1)
    args = (grid.sp, grid.order, grid.start, grid.dims, grid.lo, grid.h, kk, skip, means)
    if nthreads <= 1:
        deferred = np.empty(n, np.int64)
        return deferred[:_query_cells(*args, 0, ncell, out_mean, out, deferred)]
    cuts = [0] + [int(np.searchsorted(grid.start, n * t // nthreads)) for t in range(1, nthreads)] + [ncell]
    bufs = [np.empty(int(grid.start[cuts[t + 1]] - grid.start[cuts[t]]), np.int64) for t in range(nthreads)]
    with ThreadPoolExecutor(nthreads) as pool:
        counts = list(pool.map(lambda t: _query_cells(*args, cuts[t], cuts[t + 1], out_mean, out, bufs[t]),
                               range(nthreads)))
    return np.concatenate([b[:c] for b, c in zip(bufs, counts)])


def _far_rows(p: np.ndarray, grid: _Grid, rows: np.ndarray, kk: int, skip: int, means: bool,
              out_mean: np.ndarray, out: np.ndarray) -> None:
    """The queries :func:`_run_cells` left over, by ring search on a grid of :data:`_FAR_CELLS` x
    coarser cells (the same values: the ring search is exact on any grid)."""
    lo = p.min(0)
    coarse = _Grid(p, lo, p.max(0) - lo, grid.h * _FAR_CELLS)
    _query_rows(p, coarse.cells, coarse.sp, coarse.start, coarse.dims, coarse.lo, coarse.h, kk, skip, means,
                rows, out_mean, out)


def knn_distances(points: np.ndarray, k: int, threads: Optional[int] = None) -> np.ndarray:
    """``(N, min(N, k))`` float64 distances from each point of ``points`` ``(N, 3)`` to its nearest
    points, ascending, the point itself included (distance 0): ``cKDTree(points).query(points, k)[0]``.

    ``threads``: query threads (default 2 for clouds of :data:`PARALLEL_MIN_POINTS` or more, else 1).
    Clouds of a few tight clusters far apart (the cells would have to be coarser than their
    neighbourhoods) go to SciPy's ``cKDTree`` instead, with the same result.
    """
    _compile()
    p, span = _points(points)
    n = len(p)
    kk = min(n, int(k))
    out = np.empty((n, kk), np.float64)
    if n == 0 or kk == 0:
        return out
    if span == 0.0:
        out[:] = 0.0
        return out
    grid = _plan(p, kk)
    if grid is None:
        from scipy.spatial import cKDTree

        d, _ = cKDTree(p).query(p, kk, workers=threads if threads is not None else -1)
        return d.reshape(n, kk)
    far = _run_cells(grid, kk, 0, False, threads, np.empty(0), out)
    if len(far):
        _far_rows(p, grid, far, kk, 0, False, np.empty(0), out)
    return out


def knn_mean_distances(points: np.ndarray, k: int, skip: int = 0, threads: Optional[int] = None) -> np.ndarray:
    """``(N,)`` mean of :func:`knn_distances` ``(points, k)`` over its columns ``skip:`` (``skip`` 1
    leaves out the point itself): ``knn_distances(points, k)[:, skip:].mean(1)``, bit for bit (the
    sum is numpy's pairwise one), without the ``(N, k)`` matrix; zeros where no column is left.
    """
    _compile()
    p, span = _points(points)
    n = len(p)
    kk = min(n, int(k))
    skip = int(skip)
    if not 0 <= skip <= 1:
        raise InputError(f"skip must be 0 or 1, got {skip}")
    out = np.zeros(n, np.float64)
    if n == 0 or kk - skip <= 0 or span == 0.0:
        return out
    if kk - skip > 128:                    # numpy sums longer rows in blocks: keep its exact order
        return knn_distances(p, kk, threads)[:, skip:].mean(1)
    grid = _plan(p, kk)
    if grid is None:
        from scipy.spatial import cKDTree

        d, _ = cKDTree(p).query(p, kk, workers=threads if threads is not None else -1)
        return d.reshape(n, kk)[:, skip:].mean(1)
    far = _run_cells(grid, kk, skip, True, threads, out, np.empty((0, kk)))
    if len(far):
        _far_rows(p, grid, far, kk, skip, True, out, np.empty((0, kk)))
    return out
