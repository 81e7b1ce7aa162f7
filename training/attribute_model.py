"""All attribute classifiers as one batched L1-regularised logistic regression (eqs. 4.2-4.3).

For every attribute ``k`` with known labels on samples ``S_k``:

    min_{w_k, b_k}  1/|S_k| sum_{i in S_k} log(1 + exp(-y_i (w_k . x_i + b_k)))  +  alpha ||w_k||_1

(eq. 4.2 divided by ``|S_k|``; ``alpha = l1_strength``; the bias is not penalised). All K
problems are solved together: one ``(N, F') x (F', K)`` product gives every score, one
``(K, N) x (N, F')`` product every gradient (``F'`` the working-set columns, see below), and
:class:`~training.prox.ProximalFISTA` takes a proximal step per attribute. The step sizes come from a diagonal majoriser of each problem's
Hessian, ``D_kj = 1 / (4 |S_k|) sum_i |x_ij| ||x_i||_1`` (Gershgorin on ``X^T X / 4``), so every
step decreases the objective without a line search.

Relation to scikit-learn's liblinear (``penalty='l1'``): it minimises
``||w||_1 + C sum_i loss_i``, i.e. ``alpha = 1 / (C |S_k|)``, and it also penalises the bias.
"""

from __future__ import annotations

from typing import Optional, Sequence

import lightning.pytorch as pl
import torch
from torch import nn

from training.metrics import roc_auc
from training.prox import ProximalFISTA


class L1LogisticRegression(pl.LightningModule):
    """K L1-logistic regressions over F features, trained full-batch with FISTA on a working set.

    The weights are very sparse (well under 1 % non-zero on the simulator's data), so each
    step works on the columns of a working set only: the optimiser holds the compact weights
    ``w_ws (K, F')``. When the restricted problem has converged, the full gradient checks the
    optimality (KKT) conditions of every weight outside it (``|grad_kj| <= alpha``) and adds
    the worst violators. Training ends when none is left: the result solves the full problem,
    at a fraction of the cost of full-gradient steps (the strategy of glmnet and of
    liblinear's shrinking).

    Args:
        num_features: F.
        attributes: the K attribute names.
        l1_strength: alpha of the objective above.
        tol: the restricted problem has converged when its largest optimality violation (see
            :meth:`_restricted_violation`) is below ``tol * alpha``.
        check_every: steps between two such checks.
        kkt_tol: outside the working set, a zero weight violates optimality when
            ``|grad| > alpha (1 + kkt_tol)``.
        initial_features: working-set columns per attribute at the start.
        added_features: most columns added per attribute at each check.
    """

    def __init__(self, num_features: int, attributes: Sequence[str], l1_strength: float = 1e-3,
                 tol: float = 0.02, check_every: int = 10, kkt_tol: float = 0.02, initial_features: int = 64,
                 added_features: int = 64) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.automatic_optimization = False
        k = len(attributes)
        self.weight = nn.Parameter(torch.zeros(k, num_features), requires_grad=False)
        self.bias = nn.Parameter(torch.zeros(k), requires_grad=False)
        self.w_ws = nn.Parameter(torch.zeros(k, 0), requires_grad=False)
        self.register_buffer("trained", torch.zeros(k, dtype=torch.bool))
        self.register_buffer("working_set", torch.zeros(num_features, dtype=torch.bool))
        self._since_check = 0
        self.last_violation = float("inf")
        self._columns: Optional[torch.Tensor] = None
        self._x_ws: Optional[torch.Tensor] = None
        self.kkt_checks = 0
        self.val_auc: Optional[torch.Tensor] = None

    # ---- model --------------------------------------------------------------------------
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, F)`` features -> ``(N, K)`` scores ``x W^T + b``."""
        w, b = self.current()
        return torch.addmm(b, x, w.t())

    def objective(self, x: torch.Tensor, y: torch.Tensor, known: torch.Tensor) -> torch.Tensor:
        """``(K,)`` objective of every attribute (mean log-loss over known labels + L1)."""
        z = self(x)
        loss = torch.nn.functional.binary_cross_entropy_with_logits(z, y, reduction="none") * known
        n = known.sum(0).clamp(min=1)
        return loss.sum(0) / n + self.hparams.l1_strength * self.current()[0].abs().sum(1)

    @torch.no_grad()
    def current(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The model now: full ``(K, F)`` weights and ``(K,)`` biases at the last proximal point
        (sparse; during training the parameters hold the momentum point)."""
        if self._columns is None or self.trainer is None or not self._has_optimizer():
            return self.weight, self.bias
        inner = self._inner()
        w_ws = inner.state[self.w_ws].get("x", self.w_ws) if self.w_ws in inner.state else self.w_ws
        b = inner.state[self.bias].get("x", self.bias) if self.bias in inner.state else self.bias
        w = torch.zeros_like(self.weight)
        w[:, self._columns] = w_ws
        return w, b

    # ---- training -----------------------------------------------------------------------
    def configure_optimizers(self):
        return ProximalFISTA([{"params": [self.w_ws], "l1": float(self.hparams.l1_strength)},
                              {"params": [self.bias], "l1": 0.0}])

    def _has_optimizer(self) -> bool:
        try:
            return bool(self.trainer.optimizers)
        except RuntimeError:
            return False

    def _inner(self) -> ProximalFISTA:
        opt = self.optimizers()
        return opt.optimizer if hasattr(opt, "optimizer") else opt

    @staticmethod
    def _residual(z: torch.Tensor, y: torch.Tensor, kn: torch.Tensor) -> torch.Tensor:
        return (torch.sigmoid(z) - y) * kn / kn.sum(0).clamp(min=1)

    @torch.no_grad()
    def _start(self, x: torch.Tensor, y: torch.Tensor, known: torch.Tensor) -> None:
        kn = known.to(x.dtype)
        n = kn.sum(0)
        pos = (y * kn).sum(0)
        self.trained.copy_((pos > 0) & (pos < n))
        prior = ((pos + 0.5) / (n + 1.0)).clamp(1e-4, 1 - 1e-4)
        self.bias.copy_(torch.log(prior / (1 - prior)))
        self._columns = torch.zeros(0, dtype=torch.long, device=x.device)
        self._grow(x, y, known, self.hparams.initial_features)

    @torch.no_grad()
    def _grow(self, x: torch.Tensor, y: torch.Tensor, known: torch.Tensor, per_attribute: int) -> int:
        """Full gradient at the current proximal point; add the worst KKT violators to the
        working set. Returns the number of columns added."""
        w, b = self.current()
        kn = known.to(x.dtype)
        cols = self._columns
        z = torch.addmm(b, x[:, cols], w[:, cols].t()) if len(cols) else b.expand(x.shape[0], -1)
        g = self._residual(z, y, kn).t() @ x                               # (K, F)
        lam = float(self.hparams.l1_strength)
        viol = (g.abs() - lam * (1.0 + self.hparams.kkt_tol)).clamp(min=0)
        viol[:, self.working_set] = 0
        viol[~self.trained] = 0
        self.kkt_checks += 1
        if not bool((viol > 0).any()):
            return 0
        top = viol.topk(min(per_attribute, viol.shape[1]), dim=1)
        new = torch.zeros_like(self.working_set)
        new[top.indices[top.values > 0]] = True
        added = int((new & ~self.working_set).sum())
        self.working_set |= new
        self._restrict(x, known, w)
        return added

    @torch.no_grad()
    def _restrict(self, x: torch.Tensor, known: torch.Tensor, w_full: torch.Tensor) -> None:
        """New compact weights for the working set (warm start from ``w_full``), their step
        sizes, and a momentum restart.

        The metric is Jacobi-scaled: ``M_k = c_k diag(h_k)`` with ``h_k`` the diagonal of
        attribute k's Hessian bound ``X^T diag(m_k / 4 n_k) X`` (bias column included) and
        ``c_k`` the largest eigenvalue of the scaled bound (power iteration), so ``M_k`` majorises
        the Hessian and every step is safe, while badly scaled columns (colour bins are far
        larger than HOG bins) get steps of their own size.
        """
        inner = self._inner()
        cols = self.working_set.nonzero()[:, 0]
        xs = x[:, cols].contiguous()
        kn = known.to(x.dtype)
        wts = kn / (4.0 * kn.sum(0).clamp(min=1))                          # (N, K)
        h_w = wts.t() @ (xs * xs)                                          # (K, F')
        h_b = wts.sum(0)                                                   # (K,)
        sw = torch.where(h_w > 0, h_w.rsqrt(), torch.zeros_like(h_w))
        sb = torch.where(h_b > 0, h_b.rsqrt(), torch.zeros_like(h_b))
        g = torch.Generator(device="cpu").manual_seed(0)
        v_w = torch.rand(h_w.shape, generator=g).to(x)
        v_b = torch.rand(h_b.shape, generator=g).to(x)
        c = torch.ones_like(h_b)
        for _ in range(30):
            u = (xs @ (v_w * sw).t() + (v_b * sb)[None]) * wts             # (N, K)
            v_w2 = (u.t() @ xs) * sw
            v_b2 = u.sum(0) * sb
            c = torch.sqrt((v_w2 * v_w2).sum(1) + v_b2 * v_b2).clamp(min=1e-30)
            v_w, v_b = v_w2 / c[:, None], v_b2 / c
        c = c * 1.05                                                       # margin for the iteration's error
        step_w = torch.where(h_w > 0, 1.0 / (c[:, None] * h_w).clamp(min=1e-30), torch.zeros_like(h_w))
        step_b = torch.where(h_b > 0, 1.0 / (c * h_b).clamp(min=1e-30), torch.zeros_like(h_b))
        step_w[~self.trained] = 0.0
        step_b[~self.trained] = 0.0
        # swap in the compact parameter; carry the proximal point over (momentum restarts)
        start = w_full[:, cols].clone()
        old = self.w_ws
        self.w_ws = nn.Parameter(start.clone(), requires_grad=False)
        inner.state.pop(old, None)
        inner.state[self.w_ws]["x"] = start
        inner.param_groups[0]["params"] = [self.w_ws]
        inner.param_groups[0]["lr"] = step_w
        inner.param_groups[1]["lr"] = step_b
        b_x = inner.state[self.bias].get("x")
        if b_x is not None:
            self.bias.copy_(b_x)
        inner.t = None
        self._columns, self._x_ws = cols, xs
        self._since_check = 0

    @torch.no_grad()
    def _restricted_violation(self, y: torch.Tensor, known: torch.Tensor) -> float:
        """Largest optimality violation on the working set at the proximal point, over
        ``alpha`` (0 = optimal): ``|g + alpha sign(w)|`` for non-zero, ``(|g| - alpha)+`` for zero
        weights, ``|g_b|`` for biases."""
        inner = self._inner()
        xs = self._x_ws
        w = inner.state[self.w_ws]["x"]
        b = inner.state[self.bias]["x"]
        kn = known.to(xs.dtype)
        r = self._residual(torch.addmm(b, xs, w.t()), y, kn)
        g = r.t() @ xs
        lam = float(self.hparams.l1_strength)
        v = torch.where(w != 0, (g + lam * torch.sign(w)).abs(), (g.abs() - lam).clamp(min=0))
        v = torch.maximum(v.amax(1) if v.numel() else torch.zeros_like(b), r.sum(0).abs())
        v = v[self.trained]
        return float(v.max()) / max(lam, 1e-12) if v.numel() else 0.0

    def training_step(self, batch, batch_idx):
        x, y, known = batch
        if self._x_ws is None:
            self._start(x, y, known)
            if self._x_ws is None:             # nothing violates optimality at w = 0
                self.trainer.should_stop = True
                return None
        opt = self.optimizers()
        with torch.no_grad():
            kn = known.to(x.dtype)
            xs = self._x_ws
            r = self._residual(torch.addmm(self.bias, xs, self.w_ws.t()), y, kn)
            self.w_ws.grad = r.t() @ xs
            self.bias.grad = r.sum(0)
        opt.step()
        self._since_check += 1
        if self._since_check >= self.hparams.check_every:
            self._since_check = 0
            self.last_violation = self._restricted_violation(y, known)
            if self.last_violation <= self.hparams.tol:
                if self._grow(x, y, known, self.hparams.added_features) == 0:
                    self.trainer.should_stop = True
        return None

    def on_train_end(self) -> None:
        with torch.no_grad():
            w, b = self.current()
            self.weight.copy_(w)
            self.bias.copy_(b)
        self._x_ws = None
        self._columns = None

    # ---- validation ---------------------------------------------------------------------
    def validation_step(self, batch, batch_idx):
        x, y, known = batch
        with torch.no_grad():
            w, b = self.current()
            auc = roc_auc(torch.addmm(b, x, w.t()).cpu(), y.cpu(), known.cpu())
        self.val_auc = auc
        ok = auc[~torch.isnan(auc)]
        if ok.numel():
            self.log("val_mean_auc", float(ok.mean()), prog_bar=True, batch_size=x.shape[0])
