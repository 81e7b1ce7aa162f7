"""Nearest-centre quantisation (Alg. 4.1, lines 2-4) as a tensor op.

``argmin_k ||x - c_k||^2 = argmax_k (2 x . c_k - ||c_k||^2)``: one ``addmm`` per chunk of rows
and a max over the centres, so the ``(N, K)`` score matrix is never held for all rows at once.
Rows whose best two centres are too close to call in float32 are decided again in float64.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import nn

from aom_torch.core.errors import ModelFileError
from aom_torch.features._checks import check_shape

DEFAULT_CHUNK = 2048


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
    c = centres.to(x.dtype)
    c2t = (2.0 * c).t()
    cnorm = (c * c).sum(1)
    bias = -cnorm
    refine = refine_ties and x.dtype != torch.float64
    cmax = cnorm.max() if refine and cnorm.numel() else None

    def codes(rows: torch.Tensor) -> torch.Tensor:
        scores = torch.addmm(bias, rows, c2t)
        best = scores.max(1)
        if not refine:
            return best.indices
        # |float32 error| of a score <= ~D eps (|x|^2 + |c|^2): flag rows whose runner-up is that close
        tol = TIE_TOLERANCE * ((rows * rows).sum(1) + cmax)
        runner_up = scores.scatter_(1, best.indices[:, None], float("-inf")).amax(1)
        amb = (best.values - runner_up <= tol).nonzero()[:, 0]
        out = best.indices
        if torch.jit.is_tracing() or amb.numel():
            xd = rows[amb].to(torch.float64)
            cd = centres.to(torch.float64)
            d = ((xd[:, None, :] - cd[None]) ** 2).sum(-1)
            out = out.index_put((amb,), d.min(1).indices)
        return out

    n = x.shape[0]
    if chunk is None or n <= chunk:
        return codes(x)
    out = torch.empty(n, dtype=torch.int64, device=x.device)
    for i in range(0, n, chunk):
        out[i:i + chunk] = codes(x[i:i + chunk])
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
