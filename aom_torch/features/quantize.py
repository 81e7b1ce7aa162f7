"""Nearest-centre quantisation (Alg. 4.1, lines 2-4) as a tensor op.

``argmin_k ||x - c_k||^2 = argmax_k (2 x . c_k - ||c_k||^2)``: one ``addmm`` per chunk of rows
and a max over the centres, so the ``(N, K)`` score matrix is never held for all rows at once.
Rows whose best two centres are too close to call in float32 are decided again in float64.
In a traced (ONNX) graph the best two scores come from TopK, for large codebooks from the
maxima of groups of :data:`GROUP` centres (onnxruntime's ArgMax + ScatterElements are slow).
"""

from __future__ import annotations

from typing import Optional

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from aom_torch.core.errors import ModelFileError
from aom_torch.features._checks import check_shape

DEFAULT_CHUNK = 2048
GROUP = 32
"""Centres per group in the traced graph's top-two search."""


TIE_TOLERANCE = 1e-5
"""Relative score gap under which the float32 winner is re-checked in float64."""


def nearest_centre(x: torch.Tensor, centres: torch.Tensor, chunk: Optional[int] = DEFAULT_CHUNK,
                   refine_ties: bool = True) -> torch.Tensor:
    """Index of the nearest centre (squared Euclidean distance) of every row.

    Args:
        x: ``(N, D)`` points.
        centres: ``(K, D)`` codebook.
        chunk: rows per matrix product (bounded memory); None = all rows at once (ONNX export).
        refine_ties: re-decide, in float64, the rows whose best two scores are closer than the
            float32 product can tell apart (:data:`TIE_TOLERANCE`). Then the codes no longer
            depend on how a BLAS library orders its sums: CPU, CUDA and onnxruntime agree.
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
    tracing = torch.jit.is_tracing()
    if not tracing and x.device.type == "cpu" and not x.requires_grad and chunk is not None:
        return _nearest_centre_cpu(x, centres, chunk, refine_ties and x.dtype != torch.float64)
    c = centres.to(x.dtype)
    c2t = (2.0 * c).t()
    cnorm = (c * c).sum(1)
    bias = -cnorm
    refine = refine_ties and x.dtype != torch.float64
    cmax = cnorm.max() if refine and cnorm.numel() else None

    groups = 0
    top2 = refine and tracing and int(c.shape[0]) > 1
    if top2 and int(c.shape[0]) >= 8 * GROUP:
        # the graph's top two: the maxima of groups of GROUP centres (one fast ReduceMax over all
        # scores), the best two groups, then the best two inside the best group (instead of
        # ArgMax + ScatterElements, a copy of all scores, + ReduceMax); padded centres score -1e30
        k = int(c.shape[0])                  # a constant of the graph: the codebook's size
        groups = -(-k // GROUP)
        pad = groups * GROUP - k
        c2t = F.pad(c2t, (0, pad))
        bias = F.pad(bias, (0, pad), value=-1e30)

    # eager: the bias as one more row of the product ([x, 1] @ [2 c^T; -|c|^2]): one matrix
    # product instead of addmm's copy of the bias into every row and its second pass (about
    # half the product's time for small D); the float32 error stays far below TIE_TOLERANCE
    augmented = not tracing and groups == 0 and not top2
    if augmented:
        c_aug = torch.cat([c2t, bias[None]], 0)

    def codes(rows: torch.Tensor) -> torch.Tensor:
        if augmented:
            scores = torch.cat([rows, rows.new_ones(rows.shape[0], 1)], 1) @ c_aug
        else:
            scores = torch.addmm(bias, rows, c2t)
        if groups:
            # which of two exactly tied scores comes first does not matter: such rows are re-decided
            grouped = scores.reshape(-1, groups, GROUP)
            top_groups = grouped.amax(2).topk(min(2, groups), 1)
            g = top_groups.indices[:, 0]
            row = torch.ones_like(g).cumsum(0) - 1
            inner = scores.reshape(-1, GROUP).index_select(0, row * groups + g).topk(2, 1)
            best_values, best_indices = inner.values[:, 0], g * GROUP + inner.indices[:, 0]
            runner_up = inner.values[:, 1]
            if groups > 1:
                runner_up = torch.maximum(runner_up, top_groups.values[:, 1])
        elif top2:
            # small codebooks: one TopK node (onnxruntime's ArgMax + ScatterElements is slower)
            top = scores.topk(2, 1)
            best_values, best_indices, runner_up = top.values[:, 0], top.indices[:, 0], top.values[:, 1]
        else:
            best = scores.max(1)
            if not refine:
                return best.indices
            best_values, best_indices = best.values, best.indices
            runner_up = scores.scatter_(1, best_indices[:, None], float("-inf")).amax(1)
        # |float32 error| of a score <= ~D eps (|x|^2 + |c|^2): flag rows whose runner-up is that close
        tol = TIE_TOLERANCE * ((rows * rows).sum(1) + cmax)
        amb = (best_values - runner_up <= tol).nonzero()[:, 0]
        out = best_indices
        if tracing or amb.numel():
            xd = rows[amb].to(torch.float64)
            cd = centres.to(torch.float64)
            if tracing:
                # one (rows, K) pass per dimension: onnxruntime broadcasts (R, 1, D) - (1, K, D) slowly
                d = xd[:, :1].new_zeros(1)
                for j in range(int(cd.shape[1])):
                    diff = xd[:, j:j + 1] - cd[:, j][None]
                    d = d + diff * diff
            else:
                diff = xd[:, None, :] - cd[None]
                d = (diff * diff).sum(-1)
            out = out.index_put((amb,), d.min(1).indices)
        return out

    n = x.shape[0]
    if chunk is None or n <= chunk:
        return codes(x)
    out = torch.empty(n, dtype=torch.int64, device=x.device)
    for i in range(0, n, chunk):
        out[i:i + chunk] = codes(x[i:i + chunk])
    return out


def _nearest_centre_cpu(x: torch.Tensor, centres: torch.Tensor, chunk: int, refine: bool) -> torch.Tensor:
    """:func:`nearest_centre` on the CPU, eagerly, with the fewest passes over the scores.

    Per chunk of rows: one matrix product ``[x, 1] @ [2 c^T; -|c|^2]`` into a reused buffer
    (the bias as one more row instead of addmm's copy and second pass), numpy's ``argmax``
    (vectorised; about 3x ``torch.max(dim)``), and for the tie check the runner-up as torch's
    ``amax`` with the best masked out. The tie check and the float64 re-decision then run once
    over all rows. Same codes as the general path (both are the float64 nearest centre wherever
    float32 cannot tell; elsewhere the float32 winner, which is the same one).
    """
    n = int(x.shape[0])
    c = centres.to(x.dtype)
    k = int(c.shape[0])
    if n == 0:
        return torch.zeros(0, dtype=torch.int64)
    cnorm = (c * c).sum(1)
    c_aug = torch.cat([(2.0 * c).t(), -cnorm[None]], 0).contiguous()          # (D + 1, K)
    x_aug = torch.cat([x, x.new_ones(n, 1)], 1)
    codes = np.empty(n, dtype=np.int64)
    step = min(chunk, n)
    buf = x.new_empty(step, k)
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
        # |float32 error| of a score <= ~D eps (|x|^2 + |c|^2): rows whose runner-up is that close
        tol = TIE_TOLERANCE * ((x * x).sum(1) + cnorm.max())
        amb = (best_t - second <= tol).nonzero()[:, 0]
        if amb.numel():
            # only the centres whose float32 score is within tol of the best can be the nearest
            # (each float32 score is within tol / 2 of its exact value): float64 distances of
            # those (row, centre) pairs, not of all K centres
            near = (x_aug[amb] @ c_aug) >= (best_t[amb] - tol[amb])[:, None]
            r, kk = near.nonzero().unbind(1)
            diff = x[amb][r].to(torch.float64) - centres.to(torch.float64)[kk]
            d = torch.full((int(amb.numel()), k), float("inf"), dtype=torch.float64)
            d[r, kk] = (diff * diff).sum(1)
            out[amb] = d.min(1).indices
    return out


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
