"""Batched ROC-AUC for many attributes at once (rank statistic, ties averaged, masked labels)."""

from __future__ import annotations

import torch


def roc_auc(scores: torch.Tensor, labels: torch.Tensor, known: torch.Tensor | None = None) -> torch.Tensor:
    """ROC-AUC of every column.

    Args:
        scores: ``(N, K)`` classifier scores (any monotone transform of the probability).
        labels: ``(N, K)`` 0/1.
        known: ``(N, K)`` bool, which labels exist (default: all).
    Returns:
        ``(K,)`` float64 AUC; NaN where a column has no positive or no negative known label.

    >>> roc_auc(torch.tensor([[0.1], [0.4], [0.35], [0.8]]), torch.tensor([[0], [0], [1], [1]])).tolist()
    [0.75]
    """
    s = scores.double()
    y = labels.bool()
    m = torch.ones_like(y) if known is None else known.bool()
    out = torch.full((s.shape[1],), float("nan"), dtype=torch.float64)
    for k in range(s.shape[1]):
        sk, yk = s[m[:, k], k], y[m[:, k], k]
        npos, nneg = int(yk.sum()), int((~yk).sum())
        if npos == 0 or nneg == 0:
            continue
        order = torch.argsort(sk)
        ranks = torch.empty_like(sk)
        sorted_s = sk[order]
        # average ranks of ties
        uniq, inverse, counts = torch.unique_consecutive(sorted_s, return_inverse=True, return_counts=True)
        ends = counts.cumsum(0).double()
        avg = ends - (counts.double() - 1) / 2
        ranks[order] = avg[inverse]
        out[k] = (ranks[yk].sum() - npos * (npos + 1) / 2) / (npos * nneg)
    return out
