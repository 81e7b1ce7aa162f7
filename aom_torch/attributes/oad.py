"""Object Attribute Descriptor (OAD), §4.3: a running mean of per-frame attribute probabilities.

Update after one more observation (eq. 4.8)::

    c_{t+1} = (t c_t + o_{t+1}) / (t + 1)

Merge of two descriptors after g and h observations (eq. 4.9)::

    c_{g+h} = (g c_g + h c_h) / (g + h)

Notes:
    Algorithm 5.2, line 12 of the dissertation prints ``(count_j + value_j + count_k + value_k)``
    in the numerator; that is a typesetting slip for the products of eq. 4.9, which is what
    this code does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from aom_torch.core.errors import InputError


@dataclass
class ObjectAttributeDescriptor:
    """``values`` ``(K,)`` float64 in [0, 1], one per name of ``names``; ``count`` observations."""

    names: tuple[str, ...]
    values: np.ndarray = field(default=None)  # type: ignore[assignment]
    count: int = 0

    def __post_init__(self) -> None:
        self.names = tuple(self.names)
        if self.values is None:
            self.values = np.zeros(len(self.names))
        self.values = np.asarray(self.values, dtype=np.float64).reshape(-1)
        if self.values.shape[0] != len(self.names):
            raise InputError(f"OAD has {len(self.names)} names but {self.values.shape[0]} values")
        if self.count < 0:
            raise InputError(f"OAD count must be >= 0, got {self.count}")

    def update(self, probabilities: Sequence[float] | np.ndarray) -> None:
        """Fold in one observation's probabilities ``(K,)`` (eq. 4.8)."""
        p = np.asarray(probabilities, dtype=np.float64).reshape(-1)
        if p.shape[0] != len(self.names):
            raise InputError(f"observation has {p.shape[0]} attribute probabilities, the OAD {len(self.names)}")
        if not np.all(np.isfinite(p)) or p.min(initial=0) < 0 or p.max(initial=0) > 1:
            raise InputError("attribute probabilities must be finite and lie in [0, 1]")
        t = self.count
        self.values = (t * self.values + p) / (t + 1)
        self.count = t + 1

    def update_batch(self, probabilities: np.ndarray) -> None:
        """Fold in ``(N, K)`` observations at once; equal to N calls of :meth:`update`."""
        p = np.asarray(probabilities, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != len(self.names):
            raise InputError(f"expected (N, {len(self.names)}) probabilities, got {p.shape}")
        if len(p):
            self.merge(ObjectAttributeDescriptor(self.names, p.mean(axis=0), len(p)))

    def merge(self, other: "ObjectAttributeDescriptor") -> None:
        """Merge another descriptor of the same attributes into this one (eq. 4.9)."""
        if other.names != self.names:
            raise InputError("cannot merge OADs over different attribute lists")
        g, h = self.count, other.count
        if g + h == 0:
            return
        self.values = (g * self.values + h * other.values) / (g + h)
        self.count = g + h

    def as_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(self.names, self.values)}

    @classmethod
    def from_dict(cls, values: Mapping[str, float], count: int, names: Sequence[str] | None = None) -> "ObjectAttributeDescriptor":
        names = tuple(values) if names is None else tuple(names)
        missing = [n for n in names if n not in values]
        if missing:
            raise InputError(f"OAD lacks attributes {missing}")
        return cls(names, np.array([float(values[n]) for n in names]), int(count))

    def top(self, n: int = 3) -> list[tuple[str, float]]:
        """The ``n`` attributes of highest probability, best first."""
        order = np.argsort(-self.values, kind="stable")[:n]
        return [(self.names[i], float(self.values[i])) for i in order]
