"""Accelerated proximal gradient (FISTA) for L1-regularised problems, one problem per row.

Minimises ``f(w) + sum_k lambda_k ||w_k||_1`` where row ``k`` of every parameter belongs to
problem ``k`` (here: attribute ``k``'s weights and bias). Each step is

    x_t     = soft_threshold(y_t - s * grad f(y_t), s * lambda)        (proximal step)
    y_{t+1} = x_t + (t_k - 1) / t_{k+1} (x_t - x_{t-1})                (Nesterov momentum)

with per-element step sizes ``s`` (a diagonal majoriser of the Hessian makes every step safe
without a line search) and, per row, O'Donoghue & Candes' adaptive restart: the momentum of a
row is reset when it points against the last proximal step. The proximal points ``x_t`` are
truly sparse (exact zeros); :meth:`ProximalFISTA.finalize` writes them into the parameters.
"""

from __future__ import annotations

import math
from typing import Iterable

import torch


def soft_threshold(x: torch.Tensor, threshold: torch.Tensor | float) -> torch.Tensor:
    """``sign(x) max(|x| - threshold, 0)``, the proximal map of ``threshold * |x|``.

    >>> soft_threshold(torch.tensor([-2.0, 0.5, 3.0]), 1.0)
    tensor([-1.,  0.,  2.])
    """
    return torch.sign(x) * torch.clamp(x.abs() - threshold, min=0.0)


class ProximalFISTA(torch.optim.Optimizer):
    """FISTA with per-element steps, per-row L1 and per-row adaptive restart.

    Param groups take ``lr`` (a float or a tensor broadcastable to the parameter: the step
    sizes) and ``l1`` (a float or a ``(rows, 1...)`` tensor; 0 for unpenalised parameters such
    as biases). All parameters must share dim 0 (the rows = independent problems). Gradients
    are read from ``p.grad`` as usual.
    """

    def __init__(self, params: Iterable, lr: float | torch.Tensor = 1.0, l1: float | torch.Tensor = 0.0,
                 restart: bool = True) -> None:
        super().__init__(params, dict(lr=lr, l1=l1))
        self.restart = restart
        self.t: torch.Tensor | None = None
        self.iterations = 0
        self.last_change = math.inf

    @torch.no_grad()
    def step(self, closure=None):  # type: ignore[override]
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        rows = None
        new_points = []
        for group in self.param_groups:
            for p in group["params"]:
                if p.grad is None:
                    continue
                rows = p.shape[0]
                lr, l1 = group["lr"], group["l1"]
                x = p - lr * p.grad
                if not (isinstance(l1, float) and l1 == 0.0):
                    x = soft_threshold(x, lr * l1)
                state = self.state[p]
                prev = state.get("x", p.detach().clone())
                new_points.append((p, x, prev))
        if rows is None:
            return loss
        if self.t is None:
            self.t = torch.ones(rows, device=new_points[0][0].device, dtype=new_points[0][0].dtype)
        t = self.t
        if self.restart:
            # per row: momentum against the proximal step -> restart
            dot = torch.zeros_like(t)
            for p, x, prev in new_points:
                dot += ((p - x) * (x - prev)).reshape(rows, -1).sum(1)
            t = torch.where(dot > 0, torch.ones_like(t), t)
        t_next = 0.5 * (1.0 + torch.sqrt(1.0 + 4.0 * t * t))
        beta = (t - 1.0) / t_next
        change = 0.0
        for p, x, prev in new_points:
            b = beta.view((rows,) + (1,) * (p.dim() - 1))
            diff = x - prev
            change = max(change, float(diff.abs().max()) if diff.numel() else 0.0)
            p.copy_(x + b * diff)
            self.state[p]["x"] = x
        self.t = t_next
        self.iterations += 1
        self.last_change = change
        return loss

    @torch.no_grad()
    def finalize(self) -> None:
        """Put the last proximal points (sparse) into the parameters."""
        for group in self.param_groups:
            for p in group["params"]:
                x = self.state[p].get("x")
                if x is not None:
                    p.copy_(x)
