"""Statistical outlier removal: the mean method (Rusu et al.) and the mode method (§2.2.4).

Both compute, for every point, the mean distance ``d_i`` to its ``k`` nearest neighbours
(:func:`~aom_torch.reconstruction.knn.mean_knn_distance`), then keep the points whose
``d_i`` lies below a threshold built from the distribution of the ``d_i``:

* **mean** (Rusu et al. [30]; PCL ``StatisticalOutlierRemoval``; Open3D
  ``remove_statistical_outlier``): ``threshold = mean + s * std``;
* **mode** (§2.2.4, Fig. 2.4): the assembled multi-view clouds have a sharp peak of small
  ``d_i`` and a heavy right tail of sparse background points, so the centre is the *mode*
  ``m`` of the histogram of the ``d_i`` instead of their mean: ``threshold = m + s * std``.

Per-point weights make the statistics those of a weighted histogram (Alg. 5.3, line 8):
observation points count once, model points count their voxel's population ``m_i``. A
point of weight ``w`` counts exactly as ``w`` copies of its ``d_i`` would (the k-NN itself is
not weighted: Alg. 5.3, line 7).

Conventions (``convention=``):

``"open3d"`` (default; Open3D ``PointCloud::RemoveStatisticalOutliers``)
    the point itself is one of its ``k`` neighbours (distance 0), a cloud of ``n < k``
    points averages over ``n``; the mean divides the sum of the ``d_i`` by the number of
    points; the squared deviations sum over the points with ``d_i > 0`` only, over
    ``n - 1`` (Bessel); a point is kept iff ``0 < d_i < threshold`` (so a point whose ``k``
    neighbours all coincide with it is dropped, as Open3D does). Fewer than two points
    (total weight <= 1): nothing is kept (Open3D's standard deviation is NaN there).
``"pcl"`` (PCL ``StatisticalOutlierRemoval::applyFilterIndices``)
    the ``k`` neighbours exclude the point; mean and variance over all points, variance
    over ``n - 1``; a point is kept iff ``d_i <= threshold``.

The mode method reuses the convention's mean distances, standard deviation and comparison;
only the centre changes. ``two_sided=True`` also drops points below ``centre - s * std``,
the literal "±s" of Fig. 2.4; the default keeps them, as every implementation of the mean
method does (they are the densest points).

Histogram of the mode (the bin rule): Freedman–Diaconis width ``2 IQR / W^(1/3)`` with the
weighted inter-quartile range and ``W`` the total weight, over ``[min, min(max, Q3 + 3 IQR)]``
(Tukey's far fence: the sparse tail beyond it cannot hold the peak), at most 4096 bins; with
``IQR = 0`` Sturges' ``ceil(log2 W) + 1`` bins; ``bins=N`` fixes the count. The mode is the
centre of the heaviest bin (the first one on ties).

Example:
    >>> import torch
    >>> g = torch.Generator().manual_seed(0)
    >>> pts = torch.cat([torch.rand(500, 3, generator=g) * 0.1, torch.tensor([[1.0, 1, 1]])])
    >>> keep = statistical_outlier_removal(pts, k=10, std_ratio=1.0, method="mean")
    >>> bool((keep == 500).any())
    False
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple, Optional

import torch
from torch import Tensor, nn

from aom_torch.core.errors import InputError
from aom_torch.reconstruction.knn import _flatten, _mean_flat
from aom_torch.reconstruction.outliers_numpy import _check, _mean_std, histogram_bins

__all__ = ["OutlierStats", "HistogramMode", "weighted_quantile", "weighted_mean_std", "histogram_mode",
           "outlier_stats", "select_inliers", "statistical_outlier_removal", "StatisticalOutlierRemoval"]

Method = Literal["mean", "mode"]
Convention = Literal["open3d", "pcl"]


class OutlierStats(NamedTuple):
    """Statistics of the mean k-NN distances behind one outlier removal.

    Attributes:
        centre: mean (mean method) or histogram mode (mode method).
        mean: weighted mean of the distances.
        std: weighted standard deviation (Bessel-corrected by total weight - 1).
        low: lower threshold (``-inf`` unless two-sided).
        high: upper threshold.
    """

    centre: float
    mean: float
    std: float
    low: float
    high: float


class HistogramMode(NamedTuple):
    """A weighted histogram and its peak: ``mode``, ``edges`` ``(B + 1,)``, ``counts`` ``(B,)``."""

    mode: float
    edges: Tensor
    counts: Tensor


def _weights(values: Tensor, weights: Optional[Tensor]) -> Tensor:
    if weights is None:
        return torch.ones_like(values, dtype=torch.float64)
    w = torch.as_tensor(weights, device=values.device).to(torch.float64).reshape(-1)
    if w.shape[0] != values.shape[0]:
        raise InputError(f"weights must be ({values.shape[0]},) like the points, got {tuple(w.shape)}")
    if w.numel() and (not bool(torch.isfinite(w).all()) or bool((w < 0).any())):
        raise InputError("weights must be finite and >= 0")
    return w


def weighted_quantile(values: Tensor, weights: Optional[Tensor], q: float | Tensor) -> Tensor:
    """Inverted-CDF quantile(s): the smallest value whose cumulative weight reaches ``q * W``.

    Equal to ``numpy.quantile(repeated values, q, method="inverted_cdf")`` for integer weights.

    >>> weighted_quantile(torch.tensor([3.0, 1.0, 2.0]), torch.tensor([1.0, 1.0, 2.0]), 0.5)
    tensor(2., dtype=torch.float64)
    """
    v = values.to(torch.float64).reshape(-1)
    w = _weights(v, weights)
    if v.numel() == 0:
        raise InputError("quantile of an empty set")
    order = torch.argsort(v)
    cw = torch.cumsum(w[order], 0)
    qq = torch.as_tensor(q, dtype=torch.float64, device=v.device)
    pos = torch.searchsorted(cw, qq * cw[-1] * (1 - 1e-12)).clamp(max=v.numel() - 1)
    return v[order][pos]


def weighted_mean_std(values: Tensor, weights: Optional[Tensor] = None, convention: Convention = "pcl") -> tuple[float, float]:
    """Weighted mean and standard deviation (frequency weights, Bessel: over ``W - 1``).

    ``convention="open3d"`` leaves the zero values out of the sum of squares (they still
    count in the number of points), as Open3D does; ``"pcl"`` is the plain definition.
    """
    v = values.to(torch.float64).reshape(-1)
    w = _weights(v, weights)
    return _mean_std(v.cpu().numpy(), w.cpu().numpy(), convention)   # two sums: the numpy statistics' code


def histogram_mode(values: Tensor, weights: Optional[Tensor] = None, bins: Optional[int] = None) -> HistogramMode:
    """Peak of the weighted histogram of ``values`` (the module docstring gives the bin rule).

    >>> h = histogram_mode(torch.tensor([0.1, 0.11, 0.12, 0.5, 2.0]), bins=4)
    >>> round(h.mode, 4), h.counts.tolist()
    (0.2963, [3.0, 1.0, 0.0, 0.0])
    """
    v = values.to(torch.float64).reshape(-1)
    w = _weights(v, weights)
    pos = w > 0
    v, w = v[pos], w[pos]
    if v.numel() == 0:
        raise InputError("mode of an empty set")
    W = float(w.sum())
    q1, q3 = weighted_quantile(v, w, torch.tensor([0.25, 0.75], dtype=torch.float64)).tolist()
    iqr = q3 - q1
    lo = float(v.min())
    hi = min(float(v.max()), q3 + 3 * iqr) if iqr > 0 else float(v.max())
    if hi <= lo:
        return HistogramMode(lo, torch.tensor([lo, lo], dtype=torch.float64), torch.tensor([W], dtype=torch.float64))
    nb = histogram_bins(lo, hi, iqr, W, bins)
    edges = torch.linspace(lo, hi, nb + 1, dtype=torch.float64, device=v.device)
    inside = v <= hi
    idx = torch.clamp(((v[inside] - lo) / (hi - lo) * nb).floor().to(torch.int64), 0, nb - 1)
    counts = torch.zeros(nb, dtype=torch.float64, device=v.device).index_add_(0, idx, w[inside])
    top = int(torch.argmax(counts))   # first maximum
    return HistogramMode(float(edges[top] + edges[top + 1]) / 2, edges, counts)


def outlier_stats(mean_dist: Tensor, std_ratio: float, weights: Optional[Tensor] = None, *,
                  method: Method = "mean", convention: Convention = "open3d", two_sided: bool = False,
                  bins: Optional[int] = None) -> OutlierStats:
    """Centre, spread and thresholds of the mean distances ``(N,)`` (weighted, Alg. 5.3 line 8)."""
    _check(std_ratio, method, convention)
    d = mean_dist.to(torch.float64).reshape(-1)
    w = _weights(d, weights)
    mean, std = weighted_mean_std(d, w, convention)
    if method == "mean":
        centre = mean
    else:
        hist_w = torch.where(d > 0, w, torch.zeros_like(w)) if convention == "open3d" else w
        centre = histogram_mode(d, hist_w, bins).mode if bool((hist_w > 0).any()) else mean
    high = centre + std_ratio * std
    low = centre - std_ratio * std if two_sided else float("-inf")
    return OutlierStats(centre, mean, std, low, high)


def select_inliers(mean_dist: Tensor, std_ratio: float, weights: Optional[Tensor] = None, *,
                   method: Method = "mean", convention: Convention = "open3d", two_sided: bool = False,
                   bins: Optional[int] = None) -> Tensor:
    """Indices ``(M,)`` int64, ascending, of the points whose mean distance passes the thresholds.

    Args:
        mean_dist: ``(N,)`` mean k-NN distance of each point (with ``convention``'s counting).
        std_ratio: ``s``, the number of standard deviations.
        weights: ``(N,)`` non-negative weights (default 1): a point counts as that many copies.
        method: ``"mean"`` or ``"mode"``.
        convention: ``"open3d"`` or ``"pcl"`` (module docstring).
        two_sided: also drop points below ``centre - s * std``.
        bins: histogram bins of the mode method (default: the Freedman–Diaconis rule).
    """
    d = mean_dist.to(torch.float64).reshape(-1)
    st = outlier_stats(d, std_ratio, weights, method=method, convention=convention, two_sided=two_sided, bins=bins)
    if not math.isfinite(st.high):
        return torch.zeros(0, dtype=torch.int64, device=d.device)
    if convention == "open3d":
        keep = (d > 0) & (d < st.high) & (d > st.low)
    else:
        keep = (d <= st.high) & (d >= st.low)
    return torch.nonzero(keep).reshape(-1)


def statistical_outlier_removal(points: Tensor, k: int = 30, std_ratio: float = 1.0,
                                weights: Optional[Tensor] = None, *, method: Method = "mean",
                                convention: Convention = "open3d", two_sided: bool = False,
                                bins: Optional[int] = None, cell_size: Optional[float] = None,
                                backend: str = "auto") -> Tensor:
    """Indices ``(M,)`` of the inliers of ``points`` ``(N, 3)``, ascending (like Open3D).

    With the defaults (``method="mean"``, ``convention="open3d"``) this keeps exactly what
    ``open3d.geometry.PointCloud.remove_statistical_outlier(k, std_ratio)`` keeps, up to
    ties of distances at the threshold.

    Args:
        points: ``(N, 3)`` float32 or float64, CPU or CUDA.
        k: neighbours (Open3D's ``nb_neighbors``; with ``"open3d"`` it counts the point).
        std_ratio: ``s``.
        weights: ``(N,)`` per-point weights of the statistics (Alg. 5.3).
        method, convention, two_sided, bins: see :func:`select_inliers`.
        cell_size: first grid cell of the k-NN (speed only).
        backend: ``"auto"`` (the default: ``"grid"`` for CPU points where numba is available and
            the call is not traced for export and needs no gradient, else ``"torch"``),
            ``"torch"`` (the tensor k-NN of :mod:`.knn`, CPU or CUDA; the traced / ONNX form), ``"open3d"``
            (Open3D's ``core.nns`` k-NN search for the distances, CPU) or ``"scipy"`` (SciPy's
            ``cKDTree``, CPU; unlike Open3D's search it releases the GIL, so it overlaps with
            other Python threads) or ``"grid"`` (:mod:`.knn_grid`, numba: SciPy's distances,
            faster); the statistics and the selection stay the same. All give the same mean
            distances up to rounding.
    """
    _check(std_ratio, method, convention)
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise InputError(f"k must be an integer >= 1, got {k!r}")
    if not isinstance(points, Tensor) or points.dim() != 2 or points.shape[-1] != 3:
        shape = tuple(points.shape) if isinstance(points, Tensor) else type(points).__name__
        raise InputError(f"points must be an (N, 3) tensor, got {shape}")
    if points.shape[0] == 0:
        return torch.zeros(0, dtype=torch.int64, device=points.device)
    if weights is not None:
        _weights(points[:, 0], weights)
    if backend == "auto":
        backend = _auto_backend(points)
    if backend == "open3d" and points.device.type == "cpu":
        m = _mean_open3d(points, k, convention == "open3d")
    elif backend in ("scipy", "grid") and points.device.type == "cpu":
        m = _mean_cpu(points, k, convention == "open3d", backend)
    elif backend not in ("torch", "open3d", "scipy", "grid"):
        raise InputError(f"k-NN backend must be 'auto', 'torch', 'open3d', 'scipy' or 'grid', got {backend!r}")
    else:
        flat, _, _ = _flatten(points, None)
        cell = None if cell_size is None else torch.tensor(float(cell_size), dtype=torch.float64)
        m = _mean_flat(flat, k, convention == "open3d", cell)
    return select_inliers(m, std_ratio, weights, method=method, convention=convention,
                          two_sided=two_sided, bins=bins)


def _auto_backend(points: Tensor) -> str:
    """``"grid"`` (the compiled grid k-NN: SciPy's distances, 4x faster than Open3D's search on
    100k points, docs/reconstruction/README.md) for CPU points outside tracing and autograd where
    numba is available, else ``"torch"``."""
    from aom_torch.reconstruction import knn_grid

    if (points.device.type == "cpu" and knn_grid.AVAILABLE and not points.requires_grad
            and not torch.jit.is_tracing() and not torch.jit.is_scripting()):
        return "grid"
    return "torch"


def _mean_open3d(points: Tensor, k: int, include_self: bool) -> Tensor:
    """Mean k-NN distance by Open3D's ``core.nns.NearestNeighborSearch`` (CPU, float64)."""
    from aom_torch.reconstruction.outliers_numpy import mean_knn_distance_cpu

    m = mean_knn_distance_cpu(points.detach().cpu().numpy(), k, include_self, "open3d")
    return torch.from_numpy(m).to(points.device)


def _mean_cpu(points: Tensor, k: int, include_self: bool, backend: str) -> Tensor:
    """Mean k-NN distance by SciPy's ``cKDTree`` or the compiled grid search (``backend`` ``scipy`` /
    ``grid``; CPU, float64, the same distances; both release the GIL)."""
    from aom_torch.reconstruction.outliers_numpy import mean_knn_distance_cpu

    m = mean_knn_distance_cpu(points.detach().cpu().numpy(), k, include_self, backend)
    return torch.from_numpy(m).to(points.device)


class StatisticalOutlierRemoval(nn.Module):
    """Module form of :func:`statistical_outlier_removal`: holds ``k``, ``std_ratio`` and options."""

    def __init__(self, k: int = 30, std_ratio: float = 1.0, method: Method = "mean",
                 convention: Convention = "open3d", two_sided: bool = False, bins: Optional[int] = None):
        super().__init__()
        _check(std_ratio, method, convention)
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise InputError(f"k must be an integer >= 1, got {k!r}")
        self.k, self.std_ratio, self.method = k, float(std_ratio), method
        self.convention, self.two_sided, self.bins = convention, two_sided, bins

    def forward(self, points: Tensor, weights: Optional[Tensor] = None) -> Tensor:
        return statistical_outlier_removal(points, self.k, self.std_ratio, weights, method=self.method,
                                           convention=self.convention, two_sided=self.two_sided, bins=self.bins)
