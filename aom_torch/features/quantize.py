"""Nearest-centre quantisation (Alg. 4.1, lines 2-4) as a tensor op.

``argmin_k ||x - c_k||^2 = argmax_k (2 x . c_k - ||c_k||^2)``: one ``addmm`` per chunk of rows
and a max over the centres, so the ``(N, K)`` score matrix is never held for all rows at once.
Rows whose best two centres are too close to call in float32 are decided again in float64.

A traced (ONNX) graph runs :func:`_nearest_centre_traced`: the chunks of rows become an ONNX
``Loop`` (a scripted function), so each ``(rows, K)`` score block stays in the CPU cache, and the
best centre and the tie check come from ReduceMax / ArgMax over groups of :data:`GROUP` centres
(onnxruntime's TopK and a full-width ArgMax are several times slower than ReduceMax).
"""

from __future__ import annotations

import threading
from functools import lru_cache
from typing import Optional

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from aom_torch.core.errors import ModelFileError
from aom_torch.features import _fast
from aom_torch.features._checks import check_shape

DEFAULT_CHUNK = 2048
GROUP = 32
"""Centres per group in the traced graph's search for the best centre."""
GRAPH_BLOCK = 2 ** 19
"""Scores (rows x centres) per iteration of the traced graph's loop: 2 MB of float32, in cache."""


TIE_TOLERANCE = 1e-5
"""Relative score gap under which the float32 winner is re-checked in float64."""


def nearest_centre(x: torch.Tensor, centres: torch.Tensor, chunk: Optional[int] = DEFAULT_CHUNK,
                   refine_ties: bool = True, coherent: bool = False) -> torch.Tensor:
    """Index of the nearest centre (squared Euclidean distance) of every row.

    Args:
        x: ``(N, D)`` points.
        centres: ``(K, D)`` codebook.
        chunk: rows per matrix product (bounded memory); None = all rows at once (ONNX export).
        refine_ties: re-decide, in float64, the rows whose best two scores are closer than the
            float32 product can tell apart (:data:`TIE_TOLERANCE`). Then the codes no longer
            depend on how a BLAS library orders its sums: CPU, CUDA and onnxruntime agree.
        coherent: the rows come in image order (neighbouring rows are neighbouring pixels with
            near descriptors): where the compiled kernels are available and the codebook is one
            the neighbour search wins on (:func:`_pruned_pays`), each row's search starts from the
            previous row's centre and skips, by the triangle inequality, the centres that cannot
            be nearest (:func:`aom_torch.features._fast.nearest_pruned`). The same codes.
    Returns:
        ``(N,)`` int64 in ``[0, K)``; exact ties go to the lowest index.

    >>> nearest_centre(torch.tensor([[0.1, 0.0], [0.9, 1.2]]), torch.tensor([[0.0, 0.0], [1.0, 1.0]]))
    tensor([0, 1])
    """
    check_shape(x, "N,D", "x")
    check_shape(centres, "K,D", "centres")
    if x.shape[1] != centres.shape[1]:
        raise ModelFileError(f"codebook has {centres.shape[1]}-d centres but the features are "
                             f"{x.shape[1]}-d; the model was made with other feature settings")
    refine = refine_ties and x.dtype != torch.float64
    if torch.jit.is_tracing():
        return _nearest_centre_traced(x, centres, refine)
    if chunk is not None and _fast.usable(x, centres) and centres.shape[0] > 1:
        if coherent and refine and _pruned_pays(int(centres.shape[0]), int(centres.shape[1])):
            return _nearest_centre_pruned(x, centres)
        return _nearest_centre_fast(x, centres, chunk, refine)
    if x.device.type == "cpu" and not x.requires_grad and chunk is not None:
        return _nearest_centre_cpu(x, centres, chunk, refine)
    c = centres.to(x.dtype)
    cnorm = (c * c).sum(1)
    cmax = cnorm.max() if refine and cnorm.numel() else None
    # the bias as one more row of the product ([x, 1] @ [2 c^T; -|c|^2]): one matrix product
    # instead of addmm's copy of the bias into every row and its second pass (about half the
    # product's time for small D); the float32 error stays far below TIE_TOLERANCE
    c_aug = torch.cat([(2.0 * c).t(), -cnorm[None]], 0)

    def codes(rows: torch.Tensor) -> torch.Tensor:
        scores = torch.cat([rows, rows.new_ones(rows.shape[0], 1)], 1) @ c_aug
        best = scores.max(1)
        if not refine:
            return best.indices
        best_values, best_indices = best.values, best.indices
        runner_up = scores.scatter_(1, best_indices[:, None], float("-inf")).amax(1)
        # |float32 error| of a score <= ~D eps (|x|^2 + |c|^2): flag rows whose runner-up is that close
        tol = TIE_TOLERANCE * ((rows * rows).sum(1) + cmax)
        amb = (best_values - runner_up <= tol).nonzero()[:, 0]
        out = best_indices
        if amb.numel():
            diff = rows[amb].to(torch.float64)[:, None, :] - centres.to(torch.float64)[None]
            out = out.index_put((amb,), (diff * diff).sum(-1).min(1).indices)
        return out

    n = x.shape[0]
    if chunk is None or n <= chunk:
        return codes(x)
    out = torch.empty(n, dtype=torch.int64, device=x.device)
    for i in range(0, n, chunk):
        out[i:i + chunk] = codes(x[i:i + chunk])
    return out


def _best_in_blocks(x_aug: torch.Tensor, c_aug: torch.Tensor, tol: torch.Tensor, rows: int, size: int):
    """The traced graph's loop (scripted, so that it stays an ONNX ``Loop``): per block of ``rows``
    rows, the scores ``x_aug @ c_aug (rows, G * size)``, the best centre and whether a second score
    lies within ``tol`` of the best.

    The best of a row comes from the maxima of its ``G`` groups of ``size`` centres (one ReduceMax
    over all scores), then the best group's ArgMax and, inside it, the best centre's; a second score
    within ``tol`` exists iff three or more of the group maxima and the best group's scores reach
    ``best - tol`` (the best counts twice). Exact ties go to the lowest index (first group, first
    centre); such rows are flagged and re-decided anyway.

    Returns:
        ``(N,)`` int64 best centres and ``(N,)`` bool flags.
    """
    n = x_aug.shape[0]
    groups = c_aug.shape[1] // size
    best_idx = [torch.zeros(0, dtype=torch.int64, device=x_aug.device)]   # one item: n = 0 concatenates
    close = [torch.zeros(0, dtype=torch.bool, device=x_aug.device)]
    for i in range(0, n, rows):
        scores = torch.matmul(x_aug[i:i + rows], c_aug)
        gmax = scores.reshape(-1, groups, size).amax(2)
        g = gmax.argmax(1)
        row = torch.ones_like(g).cumsum(0) - 1
        inner = scores.reshape(-1, size).index_select(0, row * groups + g)
        best_idx.append(g * size + inner.argmax(1))
        thr = gmax.amax(1, keepdim=True) - tol[i:i + rows, None]
        count = (gmax >= thr).to(x_aug.dtype).sum(1) + (inner >= thr).to(x_aug.dtype).sum(1)
        close.append(count > 2.5)
    return torch.cat(best_idx), torch.cat(close)


@lru_cache(maxsize=1)
def _scripted_best_in_blocks():
    return torch.jit.script(_best_in_blocks)


def _nearest_centre_traced(x: torch.Tensor, centres: torch.Tensor, refine: bool) -> torch.Tensor:
    """:func:`nearest_centre` for a traced (ONNX) graph: a loop over blocks of rows (each block's
    ``(rows, K)`` scores fit in the cache; :func:`_best_in_blocks`), then the float64 re-decision
    of the flagged rows over their near-best centres only, as :func:`_nearest_centre_cpu`.

    Codes as the eager paths. The codebook's size and the block's rows are constants of the graph;
    centres are padded to whole groups of :data:`GROUP` (padded centres score -1e30).
    """
    c = centres.to(x.dtype)
    k = int(c.shape[0])
    size = GROUP if k >= 2 * GROUP else k
    groups = -(-k // size)
    pad = groups * size - k
    cnorm = (c * c).sum(1)
    c_aug = torch.cat([F.pad((2.0 * c).t(), (0, pad)), F.pad(-cnorm, (0, pad), value=-1e30)[None]], 0)
    x_aug = torch.cat([x, torch.ones_like(x[:, :1])], 1)
    # |float32 error| of a score <= ~D eps (|x|^2 + |c|^2): rows whose runner-up is that close
    tol = TIE_TOLERANCE * ((x * x).sum(1) + cnorm.max())
    rows = max(64, GRAPH_BLOCK // (groups * size))
    out, close = _scripted_best_in_blocks()(x_aug, c_aug, tol, rows, size)
    if not refine:
        return out
    amb = close.nonzero()[:, 0]
    # only the centres whose float32 score is within tol of the best can be the nearest: float64
    # distances of those (row, centre) pairs, not of all K centres
    scores = x_aug[amb] @ c_aug[:, :k]
    near = scores >= (scores.amax(1) - tol[amb])[:, None]
    r, kk = near.nonzero().unbind(1)
    diff = x[amb][r].to(torch.float64) - centres.to(torch.float64)[kk]
    d = torch.full_like(scores, float("inf"), dtype=torch.float64).index_put((r, kk), (diff * diff).sum(1))
    return out.index_put((amb,), d.min(1).indices)


def _centres_and_norms(centres: torch.Tensor, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    """The centres in ``dtype`` and their squared norms ``(K,)``."""
    c = centres.to(dtype)
    return c, (c * c).sum(1)


def _nearest_centre_cpu(x: torch.Tensor, centres: torch.Tensor, chunk: int, refine: bool) -> torch.Tensor:
    """:func:`nearest_centre` on the CPU, eagerly, with the fewest passes over the scores.

    Per chunk of rows: one matrix product ``[x, 1] @ [2 c^T; -|c|^2]`` into a reused buffer
    (the bias as one more row instead of addmm's copy and second pass), numpy's ``argmax``
    (vectorised; about 3x ``torch.max(dim)``), and for the tie check the runner-up as torch's
    ``amax`` with the best masked out. The tie check and the float64 re-decision then run once
    over all rows. Same codes as the general path (both are the float64 nearest centre wherever
    float32 cannot tell; elsewhere the float32 winner, which is the same one).
    """
    n, k = int(x.shape[0]), int(centres.shape[0])
    if n == 0:
        return torch.zeros(0, dtype=torch.int64)
    c, cnorm = _centres_and_norms(centres, x.dtype)
    c_aug = torch.cat([(2.0 * c).t(), -cnorm[None]], 0).contiguous()          # (D + 1, K)
    x_aug = torch.cat([x, x.new_ones(n, 1)], 1)
    codes = np.empty(n, dtype=np.int64)
    step = min(chunk, n)
    buf = _score_buffer(step, k, x.dtype)
    refine = refine and k > 1
    if refine:
        second = torch.empty(n, dtype=x.dtype)
        best_t = torch.empty(n, dtype=x.dtype)
    for i in range(0, n, step):
        m = min(step, n - i)
        scores = torch.mm(x_aug[i:i + m], c_aug, out=buf[:m])
        a = scores.numpy()
        idx = np.argmax(a, 1)
        codes[i:i + m] = idx
        if refine:
            rows = np.arange(m)
            best_t[i:i + m] = torch.from_numpy(a[rows, idx])
            a[rows, idx] = -np.inf
            torch.amax(scores, 1, out=second[i:i + m])
    out = torch.from_numpy(codes)
    if refine:
        _redecide_ties(out, x, centres, x_aug, c_aug, cnorm, best_t, second)
    return out


def _redecide_ties(out: torch.Tensor, x: torch.Tensor, centres: torch.Tensor, x_aug: torch.Tensor,
                   c_aug: torch.Tensor, cnorm: torch.Tensor, best: torch.Tensor, second: torch.Tensor) -> None:
    """Re-decide in float64, in place in ``out``, the rows whose float32 best and runner-up scores
    (``best``, ``second``) are too close to call; ``x_aug (N, D + 1)``, ``c_aug (D + 1, K)`` the
    augmented operands of the scores."""
    # |float32 error| of a score <= ~D eps (|x|^2 + |c|^2): rows whose runner-up is that close
    tol = TIE_TOLERANCE * ((x * x).sum(1) + cnorm.max())
    amb = (best - second <= tol).nonzero()[:, 0]
    if not amb.numel():
        return
    # only the centres whose float32 score is within tol of the best can be the nearest (each
    # float32 score is within tol / 2 of its exact value): float64 distances of those (row,
    # centre) pairs, not of all K centres
    near = (x_aug[amb] @ c_aug) >= (best[amb] - tol[amb])[:, None]
    r, kk = near.nonzero().unbind(1)
    diff = x[amb][r].to(torch.float64) - centres.to(torch.float64)[kk]
    d = torch.full((int(amb.numel()), int(c_aug.shape[1])), float("inf"), dtype=torch.float64)
    d[r, kk] = (diff * diff).sum(1)
    out[amb] = d.min(1).indices


_buffers = threading.local()


def _score_buffer(rows: int, cols: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """A ``(rows, cols)`` CPU score buffer kept per thread between calls: a fresh 8 MB buffer per
    call costs its page faults and cold cache lines again (about a millisecond a frame)."""
    cache = getattr(_buffers, "scores", None)
    if cache is None:
        cache = _buffers.scores = {}
    key = (rows, cols, dtype)
    buf = cache.get(key)
    if buf is None:
        if len(cache) >= 6:
            cache.clear()
        buf = cache[key] = torch.empty(rows, cols, dtype=dtype)
    return buf


def _nearest_centre_fast(x: torch.Tensor, centres: torch.Tensor, chunk: int, refine: bool) -> torch.Tensor:
    """:func:`_nearest_centre_cpu` with the scores transposed, ``[2c, -|c|^2] @ [x, 1]^T`` per chunk of
    points (centres as rows), and the best score, its centre, the runner-up and the float64
    re-decision of near ties done by one compiled pass over each chunk's scores
    (:func:`aom_torch.features._fast.nearest_in_chunk`) instead of numpy's argmax, a masked torch
    max and a second matrix product for the ties. Float32 scores of the same product (their last
    bits may differ with the operands' layout, well inside the tie bound), the same bound and
    float64 decision: the same codes."""
    n, k = int(x.shape[0]), int(centres.shape[0])
    if n == 0:
        return torch.zeros(0, dtype=torch.int64)
    c, cnorm = _centres_and_norms(centres, x.dtype)
    c_rows = torch.cat([2.0 * c, -cnorm[:, None]], 1).contiguous()               # (K, D + 1)
    x_aug = torch.cat([x, x.new_ones(n, 1)], 1)                                  # (N, D + 1)
    step = min(chunk, n)
    work = (np.empty(step, np.float32), np.empty(step, np.float32), np.empty(step, np.int32))
    codes = np.empty(n, np.int64)
    c64 = centres.to(torch.float64).contiguous().numpy()
    cmax = float(cnorm.max())
    tol = TIE_TOLERANCE if refine else -1.0
    buf = _score_buffer(k, step)
    for i in range(0, n, step):
        m = min(step, n - i)
        xt = x_aug[i:i + m].t()                 # a transposed view: the product reads it as it is
        scores = torch.mm(c_rows, xt, out=buf[:, :m]) if m == step else c_rows @ xt
        _fast.nearest_in_chunk(scores, x_aug, i, c64, cmax, tol, work, codes)
    return torch.from_numpy(codes)


PRUNED_DIMS = (4, 16)
"""Dimensions (inclusive) where :func:`_nearest_centre_pruned` is used for coherent rows. Measured
on the dining-room frames' descriptors (ms per frame, one thread, against
:func:`_nearest_centre_fast`): MR8 textons (8-d, 256 centres) 3.7 against 7.3; LAB colour (3-d,
128 centres) 3.9 against 2.9 (the product is cheap there); HOG (36-d, 1000 centres) 240 against
16 (in 36 dimensions the triangle inequality prunes almost nothing)."""
PRUNED_MIN_CENTRES = 32


def _pruned_pays(k: int, d: int) -> bool:
    return PRUNED_DIMS[0] <= d <= PRUNED_DIMS[1] and k >= PRUNED_MIN_CENTRES


_tables: dict = {}
_tables_lock = threading.Lock()


def _centre_table(centres: torch.Tensor) -> tuple:
    """:func:`aom_torch.features._fast.centre_table` of ``centres``, kept per codebook (by value:
    the bytes are compared, so a changed or reallocated tensor never gets a stale table)."""
    raw = centres.detach().cpu().contiguous().numpy().tobytes()
    key = (tuple(centres.shape), hash(raw))
    hit = _tables.get(key)
    if hit is not None and hit[0] == raw:
        return hit[1]
    table = _fast.centre_table(centres)
    with _tables_lock:
        if len(_tables) >= 8:
            _tables.clear()
        _tables[key] = (raw, table)
    return table


def _nearest_centre_pruned(x: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """:func:`nearest_centre` of rows in image order by the compiled neighbour search
    (:func:`aom_torch.features._fast.nearest_pruned`): the float64 nearest centre of every row,
    exact ties to the lowest index -- what the float32 product with its float64 re-decision of
    near ties gives (:func:`_nearest_centre_fast`), without the ``(K, N)`` product."""
    n = int(x.shape[0])
    codes = np.empty(n, np.int64)
    if n:
        _fast.nearest_pruned(x, _centre_table(centres), codes)
    return torch.from_numpy(codes)


class Codebook(nn.Module):
    """A k-means codebook: ``centres (K, D)`` as a buffer; ``forward(x (N, D)) -> (N,)`` codes."""

    def __init__(self, centres: torch.Tensor, chunk: Optional[int] = DEFAULT_CHUNK) -> None:
        super().__init__()
        check_shape(centres, "K,D", "centres")
        self.register_buffer("centres", centres.detach().clone().float())
        self.chunk = chunk

    @property
    def size(self) -> int:
        return int(self.centres.shape[0])

    @property
    def dim(self) -> int:
        return int(self.centres.shape[1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return nearest_centre(x, self.centres, self.chunk)
