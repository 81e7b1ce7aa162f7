"""Per-attribute calibration of OAD values for the attribute search (``aom query --calibration``).

An OAD value ``q`` (the running mean of per-frame attribute probabilities) is not a calibrated
probability that the object has the attribute, and its reliability differs per attribute. A
:class:`Calibration` maps, per attribute ``a``, ``q`` to ``P(a | q)`` by Platt scaling on the logit::

    P(a | q) = sigmoid(alpha_a * logit(q) + beta_a),   alpha_a > 0 (strictly increasing in q)

``alpha = 1, beta = 0`` is the identity (the value is returned unchanged); an attribute absent
from the file is left as it is. :func:`fit_platt` fits ``(alpha, beta)`` by maximum a posteriori
logistic regression on ``(q, y)`` pairs (map objects with known 0/1 ground truth) with a Gaussian
prior of precision ``prior`` centred on the identity, so an attribute with few or one-sided
examples stays close to the uncalibrated value; ``alpha`` is held at or above ``min_alpha``.

File (YAML, no pickles)::

    format: aom-query-calibration/1
    method: platt-logit
    attributes:
      metal: {alpha: 0.61, beta: -0.42, n: 64, positives: 14}
      ...

>>> c = Calibration({"metal": (1.0, 0.0)})
>>> c("metal", 0.3), c("wood", 0.3)
(0.3, 0.3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from aom_torch.core.errors import InputError, PathLike

__all__ = ["Calibration", "fit_platt", "load_calibration", "FORMAT", "Q_CLIP"]

FORMAT = "aom-query-calibration/1"
#: OAD values are clipped to [Q_CLIP, 1 - Q_CLIP] before the logit (the map holds values down to 1e-4).
Q_CLIP = 1e-6


def _logit(q):
    q = np.clip(np.asarray(q, dtype=np.float64), Q_CLIP, 1.0 - Q_CLIP)
    return np.log(q) - np.log1p(-q)


def _sigmoid(z):
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(z, dtype=np.float64)))


@dataclass(frozen=True)
class Calibration:
    """``params``: attribute -> ``(alpha, beta)``; ``meta``: what the file says about its fit."""

    params: dict[str, tuple[float, float]]
    meta: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def __call__(self, attribute: str, q: float) -> float:
        ab = self.params.get(attribute)
        if ab is None or (ab[0] == 1.0 and ab[1] == 0.0):
            return float(q)
        alpha, beta = ab
        return float(_sigmoid(alpha * _logit(q) + beta))

    def to_yaml(self, path: PathLike, extra: Optional[dict[str, dict]] = None) -> None:
        """Write the file; ``extra``: per-attribute fields stored beside alpha and beta (n, positives...)."""
        import yaml

        attrs = {}
        for a, (alpha, beta) in self.params.items():
            row = {"alpha": round(float(alpha), 6), "beta": round(float(beta), 6)}
            row.update((extra or {}).get(a, {}))
            attrs[a] = row
        doc = {"format": FORMAT, "method": "platt-logit", **self.meta, "attributes": attrs}
        Path(path).write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=110))


def load_calibration(path: PathLike) -> Calibration:
    """Read a calibration file; any problem is an :class:`InputError` naming the file, on one line."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise InputError("calibration file is missing", p)
    try:
        doc = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise InputError(f"calibration file is not valid YAML ({type(e).__name__})", p) from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"not a query calibration file (expected 'format: {FORMAT}')", p)
    if doc.get("method", "platt-logit") != "platt-logit":
        raise InputError(f"unknown calibration method {doc.get('method')!r} (known: platt-logit)", p)
    attrs = doc.get("attributes")
    if not isinstance(attrs, dict):
        raise InputError("calibration file has no 'attributes' mapping", p)
    params: dict[str, tuple[float, float]] = {}
    for a, row in attrs.items():
        try:
            alpha, beta = float(row["alpha"]), float(row["beta"])
        except (TypeError, KeyError, ValueError):
            raise InputError(f"attribute {a!r}: needs numbers 'alpha' and 'beta'", p) from None
        if not (math.isfinite(alpha) and math.isfinite(beta)) or alpha <= 0:
            raise InputError(f"attribute {a!r}: alpha must be a finite number > 0 (monotone calibration), "
                             f"beta finite; got alpha={alpha}, beta={beta}", p)
        params[str(a)] = (alpha, beta)
    meta = {k: v for k, v in doc.items() if k not in ("format", "method", "attributes")}
    return Calibration(params, meta, str(p))


def fit_platt(q: Sequence[float], y: Sequence[float], prior: float = 1.0, min_alpha: float = 0.01,
              iters: int = 100) -> tuple[float, float]:
    """MAP ``(alpha, beta)`` of ``P(y=1 | q) = sigmoid(alpha logit(q) + beta)``.

    Prior: independent Gaussians of precision ``prior`` on ``alpha - 1`` and ``beta`` (the
    identity). The objective is convex; Newton steps with a backtracking line search. If the
    optimum has ``alpha < min_alpha`` (the attribute ranks objects the wrong way round),
    ``alpha`` is held at ``min_alpha`` and ``beta`` refitted (the constrained optimum).
    """
    x = _logit(q)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape:
        raise ValueError("q and y differ in length")
    if prior <= 0 and (len(y) == 0 or y.min() == y.max()):
        raise ValueError("a one-sided sample needs prior > 0")

    def loss(w):
        z = w[0] * x + w[1]
        nll = float(np.sum(np.logaddexp(0.0, z) - y * z))
        return nll + 0.5 * prior * ((w[0] - 1.0) ** 2 + w[1] ** 2)

    def newton(w, free):
        for _ in range(iters):
            p = _sigmoid(w[0] * x + w[1])
            g = np.array([np.sum((p - y) * x) + prior * (w[0] - 1.0), np.sum(p - y) + prior * w[1]])
            s = p * (1.0 - p)
            h = np.array([[np.sum(s * x * x) + prior, np.sum(s * x)], [np.sum(s * x), np.sum(s) + prior]])
            if free[0]:
                step = np.linalg.solve(h + 1e-12 * np.eye(2), g)
            else:
                step = np.array([0.0, g[1] / (h[1, 1] + 1e-12)])
            t, f0 = 1.0, loss(w)
            while loss(w - t * step) > f0 and t > 1e-8:
                t *= 0.5
            w = w - t * step
            if np.max(np.abs(t * step)) < 1e-10:
                break
        return w

    w = newton(np.array([1.0, 0.0]), (True, True))
    if w[0] < min_alpha:
        w = newton(np.array([min_alpha, w[1]]), (False, True))
        w[0] = min_alpha
    return float(w[0]), float(w[1])
