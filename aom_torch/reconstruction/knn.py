"""Exact K-nearest-neighbour distances with a voxel-cell spatial index, in tensor ops.

The index is a tensor, not a tree. Stages of :func:`knn_grid`:

1. **Cell size.** On a subsample, the occupancy of grids of edge ``e * 2**l`` (one sort gives
   every level) and the local dimension it implies pick a level-0 cell edge ``c`` at which
   about 95% of the points find their K nearest in the first pass (per cloud of a batch).
2. **Index.** Points are sorted by the Morton code of their level-0 cell. A cell of level
   ``l`` (edge ``c * 2**l``) is a code prefix, hence a contiguous range of the sorted points,
   found by two binary searches: an implicit octree.
3. **First pass.** The points of each level-0 cell search the 27 cells around it (candidates
   shared by the cell, padded rows with lengths, chunks of bounded size, sorted by candidate
   count so little is padded). Those 27 cells hold every point within ``c + m`` of a query,
   ``m`` its distance to the nearest face of its own cell; a K-th distance within that reach
   is exact.
4. **The rest.** A point that found K candidates but not within reach knows a bound on its
   K-th distance (the one found): an octree descent from the level whose cells are that large
   splits the cells of its window level by level, drops those farther than the bound and
   tightens the bound as cells shrink, then searches what survives. A point with fewer than K
   candidates climbs levels until its 27-cell window holds K points, searches it (exact if the
   K-th distance lies within reach, else a bound for the next level), and a window with very
   many points (a sparse point beside a dense cluster) goes to the descent.
5. Clouds of at most ``_BRUTE_MAX`` points skip the index: every point against its cloud.

Everything runs on the device of the points (CPU or CUDA). :func:`knn_candidates` — brute
force over a fixed padded candidate set, the computation inside stages 3-5 — is the
ONNX-exportable piece (:class:`CandidateKNN`); the index itself (sorting, binary searches,
data-dependent sizes) is not exported.

Neighbour counting follows Open3D's ``KDTreeFlann.SearchKNN`` when ``include_self=True``:
the query point itself is one of its ``k`` neighbours (distance 0). ``include_self=False``
follows PCL: the ``k`` neighbours other than the point (found as ``k + 1`` and the first,
distance-0, one dropped). A cloud of ``n < k`` points gives every point its ``n``
neighbours, padded with ``inf`` distances and index ``-1``.

Example:
    >>> import torch
    >>> pts = torch.tensor([[0., 0, 0], [1, 0, 0], [3, 0, 0]])
    >>> r = knn_grid(pts, 2)
    >>> r.dists
    tensor([[0., 1.],
            [0., 1.],
            [0., 2.]])
    >>> r.idx
    tensor([[0, 1],
            [1, 0],
            [2, 1]])
    >>> mean_knn_distance(pts, 2, include_self=False)
    tensor([2.0000, 1.5000, 2.5000])
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

import torch
from torch import Tensor, nn

from aom_torch.core.errors import InputError

__all__ = ["KnnResult", "knn_grid", "knn_candidates", "mean_knn_distance", "choose_cell_size",
           "CandidateKNN", "KnnMeanDistance", "float_dtype"]

_MARGIN = 1e-6            # relative slack on the exactness tests (rounding of distances)
_TARGET = (0.56, 0.685)   # aimed cell occupancy: k * a * b ** (dimension - 1)
_LEAF = 32                # octree cells with at most this many points are not split
_HEAVY = 64               # a window with more than this many times k points goes to the descent
_BRUTE_MAX = 1024          # clouds of at most this many points are searched by brute force
_CHUNK_ELEMENTS = 1 << 18  # candidate distances computed at once (queries x candidates)


class KnnResult(NamedTuple):
    """K nearest neighbours of every point.

    Attributes:
        dists: ``(N, K)`` or ``(B, P, K)`` Euclidean distances, ascending; ``inf`` where the
            cloud has fewer than ``K`` neighbours to give.
        idx: same shape, int64 index of the neighbour in its cloud; ``-1`` where ``dists``
            is ``inf``.
        counts: ``(N,)`` or ``(B, P)`` number of valid neighbours, ``min(K, n)``.
    """

    dists: Tensor
    idx: Tensor
    counts: Tensor


def float_dtype(t: Tensor) -> torch.dtype:
    """The dtype policy of this package: float32 and float64 stay, anything else -> float32."""
    return t.dtype if t.dtype in (torch.float32, torch.float64) else torch.float32


def _offsets(device: torch.device) -> Tensor:
    r = torch.tensor([-1, 0, 1], device=device)
    return torch.cartesian_prod(r, r, r)  # (27, 3)


# ----------------------------------------------------------------------------- exportable part
def knn_candidates(queries: Tensor, candidates: Tensor, lengths: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """Brute-force K nearest of each query among its own padded candidate set.

    Args:
        queries: ``(Q, 3)``.
        candidates: ``(Q, C, 3)``; row ``q`` holds the candidates of query ``q``, the first
            ``lengths[q]`` of them valid.
        lengths: ``(Q,)`` int64, number of valid candidates per query.
        k: neighbours to return (``k >= 1``; ``C < k`` is padded with ``inf``).
    Returns:
        dists ``(Q, k)`` Euclidean, ascending, ``inf`` for missing; local candidate index
        ``(Q, k)`` into ``C`` (meaningless where ``dists`` is ``inf``).
    """
    return _masked_topk(((candidates - queries.unsqueeze(1)) ** 2).sum(-1), lengths, k)


class CandidateKNN(nn.Module):
    """Module form of :func:`knn_candidates` (the part exported to ONNX)."""

    def __init__(self, k: int):
        super().__init__()
        if k < 1:
            raise InputError(f"k must be >= 1, got {k}")
        self.k = int(k)

    def forward(self, queries: Tensor, candidates: Tensor, lengths: Tensor) -> tuple[Tensor, Tensor]:
        return knn_candidates(queries, candidates, lengths, self.k)


# ----------------------------------------------------------------------------- grid index
class _Flat(NamedTuple):
    pts: Tensor      # (Nv, 3) compute dtype
    p64: Tensor      # (Nv, 3) float64, for cell indices and bounds
    batch: Tensor    # (Nv,) cloud of each point
    n: Tensor        # (B,) points per cloud
    offset: Tensor   # (B,) flat index of the first point of each cloud
    lo: Tensor       # (B, 3) float64 minimum of each cloud
    ext: Tensor      # (B,) float64 largest extent of each cloud


def _flatten(points: Tensor, lengths: Optional[Tensor]) -> tuple[_Flat, bool, Tensor]:
    if not isinstance(points, Tensor):
        raise InputError(f"points must be a torch.Tensor, got {type(points).__name__}")
    unbatched = points.dim() == 2
    if unbatched:
        points = points.unsqueeze(0)
    if points.dim() != 3 or points.shape[-1] != 3:
        raise InputError(f"points must be (N, 3) or (B, P, 3), got {tuple(points.shape)}")
    B, P, _ = points.shape
    dev = points.device
    if lengths is None:
        lengths = torch.full((B,), P, dtype=torch.int64, device=dev)
    else:
        if unbatched:
            raise InputError("lengths only go with batched (B, P, 3) points")
        lengths = torch.as_tensor(lengths, device=dev).to(torch.int64).reshape(-1)
        if lengths.shape[0] != B or bool((lengths < 0).any()) or bool((lengths > P).any()):
            raise InputError(f"lengths must be ({B},) integers in [0, {P}], got {lengths.tolist()}")
    valid = torch.arange(P, device=dev).unsqueeze(0) < lengths.unsqueeze(1)  # (B, P)
    pts = points.to(float_dtype(points))[valid] if B * P else points.to(float_dtype(points)).reshape(0, 3)
    if pts.numel() and not bool(torch.isfinite(pts).all()):
        raise InputError("points must be finite (drop NaN/inf points first)")
    batch = torch.arange(B, device=dev).unsqueeze(1).expand(B, P)[valid]
    offset = torch.cumsum(lengths, 0) - lengths
    p64 = pts.to(torch.float64)
    big = torch.full((B, 3), float("inf"), dtype=torch.float64, device=dev)
    idx3 = batch.unsqueeze(1).expand(-1, 3)
    lo = big.scatter_reduce(0, idx3, p64, "amin")
    hi = (-big).scatter_reduce(0, idx3, p64, "amax")
    has = lengths.unsqueeze(1) > 0
    lo = torch.where(has, lo, torch.zeros_like(lo))
    hi = torch.where(has, hi, torch.zeros_like(hi))
    return _Flat(pts, p64, batch, lengths, offset, lo, (hi - lo).amax(1)), unbatched, valid


def _part1by2(x: Tensor) -> Tensor:
    """Spread the low 21 bits of ``x`` to every third bit (for Morton codes)."""
    x = x & 0x1FFFFF
    x = (x | (x << 32)) & 0x1F00000000FFFF
    x = (x | (x << 16)) & 0x1F0000FF0000FF
    x = (x | (x << 8)) & 0x100F00F00F00F00F
    x = (x | (x << 4)) & 0x10C30C30C30C30C3
    x = (x | (x << 2)) & 0x1249249249249249
    return x


def _morton(ijk: Tensor) -> Tensor:
    return (_part1by2(ijk[..., 0]) << 2) | (_part1by2(ijk[..., 1]) << 1) | _part1by2(ijk[..., 2])


def _bits_for(num_clouds: int) -> int:
    """Bits per axis so that cloud id and a 3-axis Morton code share an int64."""
    return max(1, min(20, (62 - max(1, math.ceil(math.log2(num_clouds + 1)))) // 3))


class _Index(NamedTuple):
    """Points sorted by the Morton code of their level-0 cell: an implicit octree.

    The cells of level ``l`` (edge ``cell * 2**l``) are code prefixes, so each is a contiguous
    range of the sorted points, found by two binary searches. Everything below works on
    sorted positions; ``order`` maps them back to the caller's points.
    """

    cell: Tensor    # (B,) float64 level-0 cell edge per cloud
    bits: int       # top level: at level ``bits`` each cloud is one cell
    order: Tensor   # (Nv,) flat id of each sorted position
    codes: Tensor   # (Nv,) sorted codes
    base: Tensor    # (B,) int64 code offset of each cloud
    ijk: Tensor     # (Nv, 3) int64 level-0 cell, sorted order
    cloud: Tensor   # (Nv,) cloud, sorted order
    p64: Tensor     # (Nv, 3) float64 points, sorted order
    xyz: tuple[Tensor, Tensor, Tensor]  # sorted coordinates (compute dtype) + a sentinel at inf
    n: Tensor       # (B,) points per cloud
    lo: Tensor      # (B, 3) float64 grid origin per cloud


def _build_index(flat: _Flat, cell: Tensor) -> _Index:
    B = flat.n.shape[0]
    bits = _bits_for(B)
    cell = torch.maximum(cell, flat.ext / float(2 ** bits - 2))
    cell = torch.maximum(cell, torch.clamp(flat.ext, min=1.0) * 1e-12)
    ijk = torch.floor((flat.p64 - flat.lo[flat.batch]) / cell[flat.batch].unsqueeze(1)).to(torch.int64)
    ijk = ijk.clamp(0, 2 ** bits - 1)
    base = torch.arange(B, device=ijk.device, dtype=torch.int64) << (3 * bits)
    codes, order = torch.sort(base[flat.batch] + _morton(ijk))
    sp = torch.cat([flat.pts[order], flat.pts.new_full((1, 3), float("inf"))])  # + a sentinel at infinity
    xyz = (sp[:, 0].contiguous(), sp[:, 1].contiguous(), sp[:, 2].contiguous())
    return _Index(cell, bits, order, codes, base, ijk[order], flat.batch[order], flat.p64[order], xyz,
                  flat.n, flat.lo)


def _cell_ranges(ix: _Index, cloud: Tensor, ijk: Tensor, level: Tensor) -> tuple[Tensor, Tensor]:
    """Sorted-array ``start`` and ``count`` of cells ``ijk`` ``(M, 3)`` at ``level`` ``(M,)``."""
    lim = (1 << (ix.bits - level)).unsqueeze(1)
    inside = ((ijk >= 0) & (ijk < lim)).all(1)
    m = _morton(torch.minimum(ijk.clamp(min=0), lim - 1))
    shift = 3 * level
    b = ix.base[cloud]
    s = torch.searchsorted(ix.codes, b + (m << shift))
    e = torch.searchsorted(ix.codes, b + ((m + 1) << shift))
    return torch.where(inside, s, 0), torch.where(inside, e - s, 0)


def _box_dist(ix: _Index, q: Tensor, cloud: Tensor, ijk: Tensor, level: Tensor) -> tuple[Tensor, Tensor]:
    """Smallest and largest distance from points ``q`` ``(E, 3)`` to the boxes of their cells."""
    size = (ix.cell[cloud] * torch.pow(2.0, level.to(torch.float64))).unsqueeze(1)
    blo = ix.lo[cloud] + ijk.to(torch.float64) * size
    dlo = blo - q
    dhi = q - (blo + size)
    near = torch.maximum(dlo, dhi).clamp(min=0).norm(dim=1)
    far = torch.maximum(dlo.abs(), dhi.abs()).norm(dim=1)
    return near, far


def _kth_bound(owner: Tensor, far: Tensor, cnt: Tensor, need: Tensor, nq: int) -> Tensor:
    """Per query: smallest R such that the cells lying wholly within R hold ``need`` points."""
    out = torch.full((nq,), float("inf"), dtype=torch.float64, device=far.device)
    if far.numel() == 0:
        return out
    span = float(far.max()) * 2 + 1.0
    o = torch.argsort(owner.to(torch.float64) * span + far)
    slack = nq * span * 1e-15          # what the combined sort key may misorder
    ow = owner[o]
    cs = torch.cumsum(cnt[o], 0)
    seg = torch.bincount(ow, minlength=nq)
    first = torch.cumsum(seg, 0) - seg
    cs_before = torch.where(first > 0, cs[(first - 1).clamp(min=0)], 0)
    hit = (cs - cs_before[ow]) >= need[ow]
    return out.scatter_reduce(0, ow[hit], far[o][hit] + slack, "amin")


def _masked_topk(d2: Tensor, lengths: Tensor, k: int, ordered: bool = True) -> tuple[Tensor, Tensor]:
    """The ``k`` smallest squared distances per row past which ``lengths`` masks; their roots."""
    pad = torch.arange(d2.shape[1], device=d2.device).unsqueeze(0) >= lengths.unsqueeze(1)
    d2 = d2.masked_fill(pad, float("inf"))
    if d2.shape[1] < k:
        d2 = torch.cat([d2, d2.new_full((d2.shape[0], k - d2.shape[1]), float("inf"))], dim=1)
    vals, j = torch.topk(d2, k, dim=1, largest=False, sorted=ordered)
    return vals.sqrt(), j


def _search(ix: _Index, qlist: Tensor, q_start: Tensor, q_cnt: Tensor, g_start: Tensor, g_cnt: Tensor,
            kk: int, ids: bool = True) -> tuple[Tensor, Tensor, Tensor]:
    """K nearest of grouped queries among the points of their group's segments.

    Group ``g`` has the queries ``qlist[q_start[g] : q_start[g] + q_cnt[g]]`` (sorted
    positions) and owns the candidate ranges ``g_start[g, s] .. g_start[g, s] + g_cnt[g, s]``
    (the cells of its window), shared by all its queries. Groups run in chunks sorted by
    candidate count, so the padded candidate tensors stay near their true size and below
    ``_CHUNK_ELEMENTS``; padding points at a sentinel point at infinity.
    Returns, for each entry of ``qlist``: distances ``(Q, kk)`` (unordered), neighbours as
    sorted positions ``(Q, kk)`` (``-1`` where the distance is ``inf``; all ``-1`` unless
    ``ids``), and the number of
    candidates each query saw ``(Q,)``.
    """
    dev = qlist.device
    nq, S = qlist.shape[0], g_cnt.shape[1]
    x, y, z = ix.xyz
    sentinel = x.shape[0] - 1
    dists = x.new_full((nq, kk), float("inf"))
    nbr = torch.full((nq, kk), -1, dtype=torch.int64, device=dev)
    seen = torch.zeros(nq, dtype=torch.int64, device=dev)
    total = g_cnt.sum(1)
    gord = torch.argsort(total)
    tot_s = total[gord].cpu()
    cq = torch.cumsum(q_cnt[gord], 0).cpu()
    G = gord.shape[0]
    a = 0
    while a < G:
        before = int(cq[a - 1]) if a else 0
        w = max(int(tot_s[a]), 1)
        b = int(torch.searchsorted(cq, before + max(1, _CHUNK_ELEMENTS // w), right=True))
        b = max(a + 1, min(G, b))
        while b > a + 1 and (int(cq[b - 1]) - before) * max(int(tot_s[b - 1]), 1) > _CHUNK_ELEMENTS:
            w = max(int(tot_s[b - 1]), 1)
            b = max(a + 1, int(torch.searchsorted(cq, before + max(1, _CHUNK_ELEMENTS // w), right=True)))
        gs = gord[a:b]
        gc = gs.shape[0]
        width = max(int(tot_s[b - 1]), 1)
        # candidate rows (Gc, width): a row is its segments laid end to end. Slot p of
        # segment s holds start_s + (p - first_s); build it as a cumulative sum of the jumps
        # between consecutive segments' offsets, placed at their first slots.
        cnt = g_cnt[gs]
        first = torch.cumsum(cnt, 1) - cnt
        off = g_start[gs] - first
        jump = torch.diff(off, dim=1, prepend=torch.zeros((gc, 1), dtype=off.dtype, device=dev))
        rows = torch.zeros((gc, width + 1), dtype=torch.int64, device=dev)
        rows.scatter_add_(1, first.clamp(max=width), jump)
        rows = torch.cumsum(rows[:, :width], 1) + torch.arange(width, device=dev)
        tg = total[gs]
        rows.masked_fill_(torch.arange(width, device=dev).unsqueeze(0) >= tg.unsqueeze(1), sentinel)
        # the chunk's queries
        qn = q_cnt[gs]
        lg = torch.repeat_interleave(torch.arange(gc, device=dev), qn)
        qsel = q_start[gs][lg] + torch.arange(lg.shape[0], device=dev) - (torch.cumsum(qn, 0) - qn)[lg]
        qp = qlist[qsel]
        flat_rows = rows.view(-1)

        def coord(c: Tensor) -> Tensor:   # (Qc, width): the group's row, once per query
            return c.index_select(0, flat_rows).view(gc, width).index_select(0, lg).sub_(c[qp].unsqueeze(1))

        d2 = coord(x).square_()
        t = coord(y)
        d2.addcmul_(t, t)
        t = coord(z)
        d2.addcmul_(t, t)
        if width < kk:
            d2 = torch.cat([d2, d2.new_full((d2.shape[0], kk - width), float("inf"))], dim=1)
        vals, jj = torch.topk(d2, kk, dim=1, largest=False, sorted=False)
        if ids:
            nbr[qsel] = rows[lg.unsqueeze(1), jj.clamp(max=width - 1)].masked_fill_(torch.isinf(vals), -1)
        dists[qsel] = vals.sqrt_()
        seen[qsel] = tg[lg]
        a = b
    return dists, nbr, seen


def _window(ix: _Index, cloud: Tensor, ijk0: Tensor, level: Tensor) -> tuple[Tensor, ...]:
    """The 27 cells around each query's cell at ``level``: owner, ijk, level, start, count."""
    off = _offsets(ijk0.device)
    owner = torch.arange(ijk0.shape[0], device=ijk0.device).repeat_interleave(27)
    lv = level.repeat_interleave(27)
    cells = ((ijk0 >> level.unsqueeze(1)).unsqueeze(1) + off.unsqueeze(0)).reshape(-1, 3)
    st, ct = _cell_ranges(ix, cloud[owner], cells, lv)
    return owner, cells, lv, st, ct


def _level_for(ix: _Index, cloud: Tensor, r: Tensor) -> Tensor:
    """Smallest level whose cell edge is at least ``r`` (clamped to the top level)."""
    ratio = (r / ix.cell[cloud]).clamp(min=1.0)
    lv = torch.ceil(torch.log2(ratio) + 1e-12)
    lv = torch.where(torch.isfinite(lv), lv, float(ix.bits))
    return lv.clamp(0, ix.bits).to(torch.int64)


def _coverage(ix: _Index, q: Tensor, level: Tensor) -> Tensor:
    """Radius around each query ``q`` (sorted positions) that its 27-cell window at ``level`` holds.

    The window reaches one cell beyond the query's own cell on every side, so the radius is
    the cell edge plus the query's distance to the nearest face of its own cell.
    """
    cl = ix.cloud[q]
    size = ix.cell[cl] * torch.pow(2.0, level.to(torch.float64))
    blo = ix.lo[cl] + (ix.ijk[q] >> level.unsqueeze(1)).to(torch.float64) * size.unsqueeze(1)
    rel = ix.p64[q] - blo
    margin = torch.minimum(rel, size.unsqueeze(1) - rel).amin(1).clamp(min=0.0)
    return (size + margin) * (1 - _MARGIN)


def _cube(reach: int, device: torch.device) -> Tensor:
    r = torch.arange(-reach, reach + 1, device=device)
    return torch.cartesian_prod(r, r, r)


def _window_dist(ix: _Index, q: Tensor, level: Tensor, reach: int) -> tuple[Tensor, Tensor]:
    """:func:`_box_dist` for all the cells within ``reach`` of each query's own, ``(Q * M,)``.

    Per axis, the gap to the cell ``d`` steps away is ``d c - f`` (``d > 0``), ``(|d| - 1) c + f``
    (``d < 0``) or 0, with ``f`` the query's offset in its own cell; the far corner is one
    cell further. Broadcast over the three axes in the order of :func:`_cube`.
    """
    cl = ix.cloud[q]
    size = (ix.cell[cl] * torch.pow(2.0, level.to(torch.float64))).unsqueeze(1)           # (Q, 1)
    f = ix.p64[q] - (ix.lo[cl] + (ix.ijk[q] >> level.unsqueeze(1)).to(torch.float64) * size)  # (Q, 3)
    dd = torch.arange(-reach, reach + 1, device=q.device, dtype=torch.float64)               # (D,)
    c = size.unsqueeze(2)                                                                   # (Q, 1, 1)
    fe = f.unsqueeze(2)                                                                     # (Q, 3, 1)
    gap = torch.where(dd > 0, dd * c - fe, torch.where(dd < 0, (-dd - 1) * c + fe, torch.zeros_like(fe)))
    gap = gap.clamp(min=0)
    reachf = torch.where(dd > 0, (dd + 1) * c - fe, torch.where(dd < 0, -dd * c + fe, torch.maximum(fe, c - fe)))
    g2, r2 = gap ** 2, reachf ** 2                                                          # (Q, 3, D)
    near2 = g2[:, 0, :, None, None] + g2[:, 1, None, :, None] + g2[:, 2, None, None, :]
    far2 = r2[:, 0, :, None, None] + r2[:, 1, None, :, None] + r2[:, 2, None, None, :]
    return near2.reshape(-1).sqrt(), far2.reshape(-1).sqrt()


def _descend(ix: _Index, q: Tensor, r: Tensor, level: Tensor, kk: int, reach: int = 1,
             ids: bool = True) -> tuple[Tensor, Tensor]:
    """Exact K nearest of queries ``q`` (sorted positions) given a bound ``r`` on the K-th distance.

    The cells at ``level`` within ``reach`` cells of a query's own (``(2 reach + 1)**3`` of
    them) hold its ball of radius ``r`` (``reach`` cell edges are at least ``r``). Cells are
    dropped once their box lies farther than the bound (before their ranges are looked up),
    split into their 8 children level by level, and the bound tightens as the cells shrink
    (the smallest radius whose wholly-inside cells hold K points). The survivors are searched.
    """
    dev = q.device
    nq = q.shape[0]
    cloud_q = ix.cloud[q]
    qp = ix.p64[q]
    need = torch.clamp(ix.n[cloud_q], max=kk)
    r = r.clone()
    off = _cube(reach, dev)
    owner = torch.arange(nq, device=dev).repeat_interleave(off.shape[0])
    lv = level[owner]
    cells = ((ix.ijk[q] >> level.unsqueeze(1)).unsqueeze(1) + off.unsqueeze(0)).reshape(-1, 3)
    child = torch.cartesian_prod(*(torch.tensor([0, 1], device=dev),) * 3)
    done: list[Tensor] = []
    ent = None
    near, far = _window_dist(ix, q, level, reach)
    while True:
        # candidate cells (owner, cells, lv): prune by distance, then look their ranges up
        if ent is not None:
            near, far = _box_dist(ix, qp[owner], cloud_q[owner], cells, lv)
        lim = (1 << (ix.bits - lv)).unsqueeze(1)
        close = ((cells >= 0) & (cells < lim)).all(1) & (near <= r[owner] * (1 + _MARGIN))
        owner, cells, lv, near, far = owner[close], cells[close], lv[close], near[close], far[close]
        st, ct = _cell_ranges(ix, cloud_q[owner], cells, lv)
        nz = ct > 0
        new = torch.cat([owner.unsqueeze(1), cells, lv.unsqueeze(1), st.unsqueeze(1), ct.unsqueeze(1)], 1)[nz]
        newd = torch.stack([near, far], 1)[nz]
        if ent is None:
            ent, dist = new, newd
        else:
            ent, dist = torch.cat([ent, new]), torch.cat([dist, newd])
        owner, lv, ct = ent[:, 0], ent[:, 4], ent[:, 6]
        far = dist[:, 1]
        sub = far <= r[owner]                       # only these can tighten the bound
        r = torch.minimum(r, _kth_bound(owner[sub], far[sub], ct[sub], need, nq))
        keep = dist[:, 0] <= r[owner] * (1 + _MARGIN)
        split = keep & (ct > _LEAF) & (lv > 0)
        active = torch.zeros(nq, dtype=torch.bool, device=dev)
        active[owner[split]] = True
        act = active[owner]
        done.append(ent[keep & ~act][:, [0, 5, 6]])
        sp = ent[split]
        if sp.shape[0] == 0:
            break
        stay = keep & act & ~split
        ent, dist = ent[stay], dist[stay]
        cells = ((sp[:, 1:4] * 2).unsqueeze(1) + child.unsqueeze(0)).reshape(-1, 3)
        owner = sp[:, 0].repeat_interleave(8)
        lv = (sp[:, 4] - 1).repeat_interleave(8)
    fin = torch.cat(done)
    fin = fin[torch.argsort(fin[:, 0], stable=True)]
    owner, st, ct = fin[:, 0], fin[:, 1], fin[:, 2]
    per_q = torch.bincount(owner, minlength=nq)
    smax = max(1, int(per_q.max()))
    pos = torch.arange(owner.shape[0], device=dev) - (torch.cumsum(per_q, 0) - per_q)[owner]
    g_start = torch.zeros((nq, smax), dtype=torch.int64, device=dev)
    g_cnt = torch.zeros_like(g_start)
    g_start[owner, pos] = st
    g_cnt[owner, pos] = ct
    ar = torch.arange(nq, device=dev)
    d, nbr, _ = _search(ix, q, ar, torch.ones_like(ar), g_start, g_cnt, kk, ids)
    return d, nbr


def _pilot_cell(flat: _Flat, kk: int, max_points: int = 16384) -> Tensor:
    """Level-0 cell edge per cloud ``(B,)`` from the occupancy of a subsample's octree.

    For a random point, the occupancy ``o(c)`` is the number of points in its cell. On a
    subsample, ``o`` is measured for cell edges ``c = e * 2**l`` (one sort gives all levels)
    and corrected for the sampling rate; the local dimension ``d = log2(o(2c) / o(c))``
    (clipped to [1, 3]) sets the target ``o = kk * a * b ** (d - 1)`` (``_TARGET``; measured so
    that about 5% of the points of uniform clouds miss the first pass), and the edge where
    ``o`` crosses it is interpolated in log space. Only speed depends on it, never the answer.
    """
    B = flat.n.shape[0]
    dev = flat.pts.device
    nv = flat.pts.shape[0]
    f = min(1.0, max_points / max(nv, 1))
    if f < 1.0:
        g = torch.Generator(device="cpu").manual_seed(0)
        pick = (torch.rand(nv, generator=g) < f).to(dev)
        batch, p64 = flat.batch[pick], flat.p64[pick]
    else:
        batch, p64 = flat.batch, flat.p64
    bits = 16
    e = torch.clamp(flat.ext, min=1e-9) / float(2 ** bits - 1)
    ijk = torch.floor((p64 - flat.lo[batch]) / e[batch].unsqueeze(1)).to(torch.int64).clamp(0, 2 ** bits - 1)
    codes, _ = torch.sort((batch.to(torch.int64) << (3 * bits)) + _morton(ijk))
    ns = torch.bincount(batch, minlength=B).to(torch.float64).clamp(min=1)
    occ = []
    for lv in range(bits + 1):
        _, cnt = torch.unique_consecutive(codes >> (3 * lv), return_counts=True)
        cb = codes[torch.cumsum(cnt, 0) - 1] >> (3 * bits)  # cloud of each cell
        s = torch.zeros(B, dtype=torch.float64, device=dev).index_add_(0, cb, cnt.to(torch.float64) ** 2)
        occ.append((s / ns - (1 - f)) / f)
    occ_t = torch.stack(occ, 1).clamp(min=1e-3)                       # (B, bits + 1)
    dim = torch.log2((occ_t[:, 1:] / occ_t[:, :-1]).clamp(min=1.0)).clamp(1.0, 3.0)
    target = kk * _TARGET[0] * torch.pow(torch.tensor(_TARGET[1], dtype=torch.float64, device=dev), dim - 1)
    above = occ_t[:, 1:] >= target
    first = torch.where(above.any(1), above.to(torch.int64).argmax(1), bits - 1)
    rows = torch.arange(B, device=dev)
    o0, o1 = occ_t[rows, first], occ_t[rows, first + 1]
    t = target[rows, first]
    frac = torch.where(o1 > o0, torch.log(t / o0) / torch.log(o1 / o0), 1.0).clamp(0.0, 1.0)
    return e * torch.pow(2.0, first.to(torch.float64) + frac)


def choose_cell_size(points: Tensor, k: int, lengths: Optional[Tensor] = None) -> Tensor:
    """The level-0 cell edge :func:`knn_grid` picks: ``(B,)`` per cloud, or 0-d for ``(N, 3)``."""
    flat, unbatched, _ = _flatten(points, lengths)
    c = _pilot_cell(flat, k)
    return c[0] if unbatched else c


def _knn_flat(flat: _Flat, kk: int, cell: Optional[Tensor], ordered: bool = True,
              ids: bool = True) -> tuple[Tensor, Tensor]:
    """K nearest (flat ids, unless not ``ids``) of every point of the flattened clouds;
    ascending if ``ordered``."""
    nv = flat.pts.shape[0]
    dev = flat.pts.device
    B = flat.n.shape[0]
    if nv == 0:
        return flat.pts.new_full((0, kk), float("inf")), torch.full((0, kk), -1, dtype=torch.int64, device=dev)
    small = flat.n <= _BRUTE_MAX
    out_d = flat.pts.new_full((nv, kk), float("inf"))
    out_i = torch.full((nv, kk), -1, dtype=torch.int64, device=dev)
    if bool(small.any()):
        # small clouds: every point against its whole cloud (flat order is cloud-major)
        sb = torch.nonzero(small & (flat.n > 0)).reshape(-1)
        sp = torch.cat([flat.pts, flat.pts.new_full((1, 3), float("inf"))])
        fake = _Index(cell=flat.ext, bits=0, order=flat.batch, codes=flat.batch, base=flat.batch,
                      ijk=flat.p64, cloud=flat.batch, p64=flat.p64,
                      xyz=(sp[:, 0].contiguous(), sp[:, 1].contiguous(), sp[:, 2].contiguous()),
                      n=flat.n, lo=flat.lo)   # only xyz is used by _search
        q = torch.nonzero(small[flat.batch]).reshape(-1)
        pos = torch.zeros(nv, dtype=torch.int64, device=dev)
        pos[q] = torch.arange(q.shape[0], device=dev)
        d, nbr, _ = _search(fake, q, pos[flat.offset[sb]], flat.n[sb], flat.offset[sb].unsqueeze(1),
                            flat.n[sb].unsqueeze(1), kk, ids)
        if ordered:
            d, o = torch.sort(d, dim=1)
            nbr = nbr.gather(1, o)
        out_d[q], out_i[q] = d, nbr
        if bool(small.all()):
            return out_d, out_i
    c0 = _pilot_cell(flat, kk) if cell is None else cell.to(dev, torch.float64).expand(B).clone()
    ix = _build_index(flat, c0)
    # pass 1: the points of each level-0 cell search the 27 cells around it
    ucodes, ucnt = torch.unique_consecutive(ix.codes, return_counts=True)
    ustart = torch.cumsum(ucnt, 0) - ucnt
    m = ucodes.shape[0]
    nb = (ix.ijk[ustart].unsqueeze(1) + _offsets(dev).unsqueeze(0)).reshape(-1, 3)
    lim = 2 ** ix.bits
    inside = ((nb >= 0) & (nb < lim)).all(1)
    nkeys = ix.base[ix.cloud[ustart]].repeat_interleave(27) + _morton(nb.clamp(0, lim - 1))
    pos = torch.searchsorted(ucodes, nkeys).clamp(max=m - 1)
    hit = (ucodes[pos] == nkeys) & inside
    g_start = torch.where(hit, ustart[pos], 0).reshape(m, 27)
    g_cnt = torch.where(hit, ucnt[pos], 0).reshape(m, 27)
    g_cnt[small[ix.cloud[ustart]]] = 0           # cells of small clouds: done above
    d, nbr, seen = _search(ix, torch.arange(nv, device=dev), ustart, ucnt, g_start, g_cnt, kk, ids)
    dk = d.amax(1).to(torch.float64)
    everyone = torch.arange(nv, device=dev)
    ok = (seen == ix.n[ix.cloud]) | ((seen >= kk) & (dk <= _coverage(ix, everyone, torch.zeros_like(everyone))))
    ok |= small[ix.cloud]
    # the rest, at coarser levels: a 27-cell window with enough points is searched (exact if
    # its K-th distance lies within the window's reach, else its K-th distance is a bound
    # and sets the next level); too few points: one level up; too many (a sparse point by a
    # dense cluster): the octree descent, which prunes with the bound.
    pend = torch.nonzero(~ok).reshape(-1)
    # a point with enough candidates knows a bound on its K-th distance (the one it found),
    # usually a tight one: straight to the descent
    near = seen[pend] >= kk
    if bool(near.any()):
        qa = pend[near]
        ra = dk[qa] * (1 + 4 * _MARGIN)
        # just past reach (most of them): the level-0 cells within two cells; else from a level
        # whose cells are as large as the bound
        two = ra <= 2 * ix.cell[ix.cloud[qa]] * (1 - _MARGIN)
        for sel, reach in ((two, 2), (~two, 1)):
            if bool(sel.any()):
                qs, rs = qa[sel], ra[sel]
                lv = torch.zeros_like(qs) if reach == 2 else _level_for(ix, ix.cloud[qs], rs).clamp(min=1)
                d[qs], nbr[qs] = _descend(ix, qs, rs, lv, kk, reach, ids)
        pend = pend[~near]
    r = torch.full((pend.shape[0],), float("inf"), dtype=torch.float64, device=dev)
    lvl = torch.ones(pend.shape[0], dtype=torch.int64, device=dev)
    while pend.numel():
        cl = ix.cloud[pend]
        lvl = lvl.clamp(max=ix.bits)
        owner, cells, lvv, st, ct = _window(ix, cl, ix.ijk[pend], lvl)
        tot = ct.view(-1, 27).sum(1)
        whole = tot == ix.n[cl]
        heavy = tot > _HEAVY * kk
        enough = ((tot >= torch.clamp(ix.n[cl], max=kk)) | whole) & ~heavy
        settled = torch.zeros(pend.shape[0], dtype=torch.bool, device=dev)
        if bool(enough.any()):
            e = torch.nonzero(enough).reshape(-1)
            qe = pend[e]
            ar = torch.arange(e.shape[0], device=dev)
            de, ne, se = _search(ix, qe, ar, torch.ones_like(ar), st.view(-1, 27)[e], ct.view(-1, 27)[e], kk, ids)
            dke = de.amax(1).to(torch.float64)
            oke = whole[e] | ((se >= kk) & (dke <= _coverage(ix, qe, lvl[e])))
            d[qe[oke]], nbr[qe[oke]] = de[oke], ne[oke]
            settled[e[oke]] = True
            f = e[~oke]
            r[f] = torch.minimum(r[f], dke[~oke] * (1 + 4 * _MARGIN))
            lvl[f] = torch.maximum(lvl[f] + 1, _level_for(ix, cl[f], r[f]))
        if bool(heavy.any()):
            h = torch.nonzero(heavy).reshape(-1)
            sel = heavy[owner]
            _, far = _box_dist(ix, ix.p64[pend[owner[sel]]], cl[owner[sel]], cells[sel], lvv[sel])
            hpos = torch.cumsum(heavy.to(torch.int64), 0) - 1
            rb = _kth_bound(hpos[owner[sel]], far, ct[sel], torch.clamp(ix.n[cl[h]], max=kk), h.shape[0])
            rh = torch.minimum(r[h], rb * (1 + 4 * _MARGIN))
            lh = torch.maximum(lvl[h], _level_for(ix, cl[h], rh))
            qh = pend[h]
            d[qh], nbr[qh] = _descend(ix, qh, rh, lh, kk, ids=ids)
            settled[h] = True
        lvl = torch.where(~enough & ~heavy, lvl + 1, lvl)
        keep = ~settled
        pend, r, lvl = pend[keep], r[keep], lvl[keep]
    if ordered:
        d, o = torch.sort(d, dim=1)
        nbr = nbr.gather(1, o)
    big = ~small[ix.cloud]
    rows = ix.order[big]
    out_d[rows] = d[big]
    out_i[rows] = torch.where(nbr[big] >= 0, ix.order[nbr[big].clamp(min=0)], -1)
    return out_d, out_i


def _check_k(k: int, cell_size: Optional[float]) -> None:
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise InputError(f"k must be an integer >= 1, got {k!r}")
    if cell_size is not None and not cell_size > 0:
        raise InputError(f"cell_size must be > 0, got {cell_size}")


def _cell_arg(cell_size: Optional[float]) -> Optional[Tensor]:
    return None if cell_size is None else torch.tensor(float(cell_size), dtype=torch.float64)


def knn_grid(points: Tensor, k: int, lengths: Optional[Tensor] = None, *, include_self: bool = True,
             cell_size: Optional[float] = None) -> KnnResult:
    """Exact K nearest neighbours of every point within its own cloud.

    Args:
        points: ``(N, 3)`` or padded ``(B, P, 3)``; float32 stays float32, float64 stays
            float64, other dtypes compute in float32.
        k: neighbours per point (>= 1).
        lengths: ``(B,)`` valid points per cloud of a padded batch (default all ``P``).
        include_self: count the point itself among its ``k`` (Open3D) or not (PCL).
        cell_size: level-0 cell edge in metres; default chosen from occupancy
            (:func:`choose_cell_size`). Any value gives the same (exact) answer.
    Returns:
        :class:`KnnResult` with ``(N, k)`` / ``(B, P, k)`` tensors; padded slots of a batch
        hold ``inf`` / ``-1`` / 0.
    Notes:
        Ties at the K-th distance may pick a different neighbour than a k-d tree does; the
        distances are the same.
    """
    _check_k(k, cell_size)
    flat, unbatched, valid = _flatten(points, lengths)
    kk = k if include_self else k + 1
    d, nbr = _knn_flat(flat, kk, _cell_arg(cell_size))
    if not include_self:
        d, nbr = d[:, 1:], nbr[:, 1:]
    local = torch.where(nbr >= 0, nbr - flat.offset[flat.batch].unsqueeze(1), -1)
    counts = torch.clamp(flat.n[flat.batch] - (0 if include_self else 1), min=0).clamp(max=k)
    B, P = valid.shape
    out_d = d.new_full((B, P, k), float("inf"))
    out_i = torch.full((B, P, k), -1, dtype=torch.int64, device=d.device)
    out_c = torch.zeros((B, P), dtype=torch.int64, device=d.device)
    out_d[valid], out_i[valid], out_c[valid] = d, local, counts
    if unbatched:
        return KnnResult(out_d[0], out_i[0], out_c[0])
    return KnnResult(out_d, out_i, out_c)


def _mean_flat(flat: _Flat, k: int, include_self: bool, cell: Optional[Tensor]) -> Tensor:
    """Mean k-NN distance ``(Nv,)`` float64 of the flattened points (sums in float64)."""
    kk = k if include_self else k + 1
    d, _ = _knn_flat(flat, kk, cell, ordered=False, ids=False)
    fin = torch.isfinite(d)
    s = torch.where(fin, d, 0.0).sum(1, dtype=torch.float64)
    # without the point itself: its own distance, an exact 0, is among the kk found
    n = (fin.sum(1) - (0 if include_self else 1)).clamp(min=1)
    return s / n.to(torch.float64)


def mean_knn_distance(points: Tensor, k: int, lengths: Optional[Tensor] = None, *,
                      include_self: bool = True, cell_size: Optional[float] = None) -> Tensor:
    """Mean distance of every point to its ``k`` nearest neighbours, ``(N,)`` or ``(B, P)``.

    Open3D's definition with ``include_self=True`` (the 0 of the point itself is one of the
    ``k`` terms, and a cloud of ``n < k`` points averages over ``n``); PCL's with ``False``
    (the ``k`` others). A point with no neighbour to average (a one-point cloud and
    ``include_self=False``) gets 0; padded slots of a batch get 0. Sums run in float64; the
    result has the compute dtype of ``points``.
    """
    _check_k(k, cell_size)
    flat, unbatched, valid = _flatten(points, lengths)
    m = _mean_flat(flat, k, include_self, _cell_arg(cell_size))
    out = torch.zeros(valid.shape, dtype=flat.pts.dtype, device=flat.pts.device)
    out[valid] = m.to(flat.pts.dtype)
    return out[0] if unbatched else out


class KnnMeanDistance(nn.Module):
    """Module form of :func:`mean_knn_distance` holding ``k`` and ``include_self``."""

    def __init__(self, k: int, include_self: bool = True):
        super().__init__()
        if k < 1:
            raise InputError(f"k must be >= 1, got {k}")
        self.k, self.include_self = int(k), bool(include_self)

    def forward(self, points: Tensor, lengths: Optional[Tensor] = None) -> Tensor:
        return mean_knn_distance(points, self.k, lengths, include_self=self.include_self)
