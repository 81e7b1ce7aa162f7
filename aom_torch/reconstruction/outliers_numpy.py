"""Statistical outlier removal in numpy: the CPU k-NN backends (SciPy, Open3D) and the statistics
of :mod:`.outliers`, without torch.

The same mean and mode methods, conventions and bin rule as :mod:`.outliers` (its docstring
describes them), on float64 arrays: :func:`remove_statistical_outliers` is
:func:`~.outliers.statistical_outlier_removal` for the ``"scipy"`` and ``"open3d"`` k-NN
backends. The mapper's refits use it whenever the k-NN runs on the CPU
(``reconstruction.knn_backend`` ``scipy``, ``open3d``, or ``auto`` on the CPU), so the robot
runtime (docs/robot.md) needs neither torch nor Open3D: without Open3D, ``auto`` takes SciPy.

Notes:
    Every element-wise step is the same IEEE float64 operation as the tensor version; the sums
    (mean, variance, cumulative weights of non-integer weights) and the histogram edges
    (``numpy.linspace`` vs ``torch.linspace``) may round differently in the last bit, which moves
    a threshold by about 1e-16 of its value (tests/reconstruction/test_outliers_numpy.py compares
    the kept indices of both on random clouds).

Example:
    >>> rng = np.random.default_rng(0)
    >>> pts = np.concatenate([rng.random((500, 3)) * 0.1, [[1.0, 1, 1]]])
    >>> keep = remove_statistical_outliers(pts, k=10, std_ratio=1.0, method="mean", backend="scipy")
    >>> bool((keep == 500).any()), len(keep) > 400
    (False, True)
"""

from __future__ import annotations

import math
from typing import Literal, Optional

import numpy as np

from aom_torch.core.errors import InputError

__all__ = ["cpu_knn_backend", "mean_knn_distance_cpu", "outlier_thresholds", "remove_statistical_outliers",
           "select_inliers_numpy", "weighted_quantile_numpy"]

Method = Literal["mean", "mode"]
Convention = Literal["open3d", "pcl"]
_MAX_BINS = 4096


def cpu_knn_backend(backend: str) -> str:
    """``reconstruction.knn_backend`` on the CPU: ``auto`` is the compiled grid search when numba is
    installed (:mod:`.knn_grid`), else Open3D when it is installed, else SciPy (the robot runtime);
    the others as they are."""
    if backend != "auto":
        return backend
    from aom_torch.reconstruction import knn_grid

    if knn_grid.AVAILABLE:
        return "grid"
    try:
        import open3d  # noqa: F401
    except ImportError:
        return "scipy"
    return "open3d"


def mean_knn_distance_cpu(points: np.ndarray, k: int, include_self: bool, backend: str = "scipy") -> np.ndarray:
    """``(N,)`` float64 mean distance of each point of ``points`` ``(N, 3)`` to its ``k`` nearest
    neighbours, by SciPy's ``cKDTree`` (``backend="scipy"``; it releases the GIL and runs on every
    core), Open3D's ``core.nns`` (``"open3d"``) or the compiled grid search (``"grid"``,
    :mod:`.knn_grid`: the same distances as ``cKDTree``, bit for bit, 1.4-1.9x faster on object
    clouds of 25k-300k points; needs numba); ``include_self`` as in :mod:`.knn`."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    n = len(p)
    kk = min(n, k + (0 if include_self else 1))
    if backend == "open3d":
        from aom_torch.core.optional import require

        o3d = require("open3d", "reconstruction.knn_backend: open3d", "pip install open3d",
                      instead="reconstruction.knn_backend: scipy")
        t = o3d.core.Tensor(p)
        nns = o3d.core.nns.NearestNeighborSearch(t)
        nns.knn_index()
        _, d2 = nns.knn_search(t, kk)
        d = np.sqrt(np.maximum(d2.numpy(), 0.0))
    elif backend == "grid":
        from aom_torch.reconstruction import knn_grid

        if not knn_grid.AVAILABLE:
            raise InputError("reconstruction.knn_backend: grid needs numba (pip install aom-torch[fast]); "
                             "use scipy instead")
        # the means straight from the kernel: the same values as the (N, kk) matrix's mean below
        return knn_grid.knn_mean_distances(p, kk, skip=0 if include_self else 1)
    elif backend == "scipy":
        from scipy.spatial import cKDTree

        d, _ = cKDTree(p).query(p, kk, workers=-1)  # queries are independent: the same result on any number of threads
        d = d.reshape(n, kk)
    else:
        raise InputError(f"CPU k-NN backend must be 'open3d', 'scipy' or 'grid', got {backend!r}")
    if not include_self:
        d = d[:, 1:]
    return d.mean(1) if d.shape[1] else np.zeros(n)


def _weights(n: int, weights: Optional[np.ndarray]) -> np.ndarray:
    if weights is None:
        return np.ones(n, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape[0] != n:
        raise InputError(f"weights must be ({n},) like the points, got {tuple(w.shape)}")
    if w.size and (not np.isfinite(w).all() or (w < 0).any()):
        raise InputError("weights must be finite and >= 0")
    return w


def weighted_quantile_numpy(values: np.ndarray, weights: np.ndarray, q) -> np.ndarray:
    """:func:`~.outliers.weighted_quantile` on arrays: the smallest value whose cumulative weight reaches ``q * W``.

    >>> float(weighted_quantile_numpy(np.array([3.0, 1.0, 2.0]), np.array([1.0, 1.0, 2.0]), 0.5))
    2.0
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 0:
        raise InputError("quantile of an empty set")
    order = np.argsort(v, kind="stable")
    cw = np.cumsum(weights[order])
    pos = np.minimum(np.searchsorted(cw, np.asarray(q, dtype=np.float64) * cw[-1] * (1 - 1e-12)), v.size - 1)
    return v[order][pos]


def _mean_std(v: np.ndarray, w: np.ndarray, convention: str) -> tuple[float, float]:
    W = float(w.sum())
    if W <= 0:
        return float("nan"), float("nan")
    mean = float((w * v).sum()) / W
    dev2 = w * (v - mean) ** 2
    if convention == "open3d":
        dev2 = np.where(v > 0, dev2, 0.0)
    var = float(dev2.sum()) / (W - 1) if W > 1 else float("nan")
    return mean, math.sqrt(var) if var >= 0 else float("nan")


def histogram_bins(lo: float, hi: float, iqr: float, total: float, bins: Optional[int]) -> int:
    """Bins of the mode's histogram over ``[lo, hi]``: ``bins``, or with None the Freedman-Diaconis
    rule on the weighted ``iqr`` and ``total`` weight (Sturges' rule when the IQR is 0), at most
    4096. Shared by the numpy and the tensor histogram."""
    if bins is None:
        if iqr > 0:
            width = 2 * iqr / total ** (1 / 3)
            return int(min(_MAX_BINS, max(1, math.ceil((hi - lo) / width))))
        return int(math.ceil(math.log2(max(total, 1.0)))) + 1
    if isinstance(bins, bool) or not isinstance(bins, int) or bins < 1:
        raise InputError(f"bins must be a positive integer, got {bins!r}")
    return bins


def _histogram_mode(v: np.ndarray, w: np.ndarray, bins: Optional[int]) -> float:
    """:func:`~.outliers.histogram_mode` (its ``mode``) on arrays."""
    pos = w > 0
    v, w = v[pos], w[pos]
    if v.size == 0:
        raise InputError("mode of an empty set")
    W = float(w.sum())
    q1, q3 = weighted_quantile_numpy(v, w, np.array([0.25, 0.75])).tolist()
    iqr = q3 - q1
    lo = float(v.min())
    hi = min(float(v.max()), q3 + 3 * iqr) if iqr > 0 else float(v.max())
    if hi <= lo:
        return lo
    nb = histogram_bins(lo, hi, iqr, W, bins)
    edges = np.linspace(lo, hi, nb + 1)
    inside = v <= hi
    idx = np.clip(np.floor((v[inside] - lo) / (hi - lo) * nb).astype(np.int64), 0, nb - 1)
    counts = np.zeros(nb, dtype=np.float64)
    np.add.at(counts, idx, w[inside])   # in order, as index_add_
    top = int(np.argmax(counts))        # first maximum
    return float(edges[top] + edges[top + 1]) / 2


def _check(std_ratio: float, method: str, convention: str) -> None:
    if not (isinstance(std_ratio, (int, float)) and std_ratio > 0 and math.isfinite(std_ratio)):
        raise InputError(f"std_ratio must be a finite number > 0, got {std_ratio!r}")
    if method not in ("mean", "mode"):
        raise InputError(f"method must be 'mean' or 'mode', got {method!r}")
    if convention not in ("open3d", "pcl"):
        raise InputError(f"convention must be 'open3d' or 'pcl', got {convention!r}")


def outlier_thresholds(d: np.ndarray, std_ratio: float, w: np.ndarray, *, method: Method = "mean",
                       convention: Convention = "open3d", two_sided: bool = False,
                       bins: Optional[int] = None) -> tuple[float, float]:
    """``(low, high)`` of :func:`~.outliers.outlier_stats` for mean distances ``d`` ``(N,)`` and weights ``w``."""
    mean, std = _mean_std(d, w, convention)
    if method == "mean":
        centre = mean
    else:
        hist_w = np.where(d > 0, w, 0.0) if convention == "open3d" else w
        centre = _histogram_mode(d, hist_w, bins) if bool((hist_w > 0).any()) else mean
    high = centre + std_ratio * std
    low = centre - std_ratio * std if two_sided else float("-inf")
    return low, high


def select_inliers_numpy(mean_dist: np.ndarray, std_ratio: float, weights: Optional[np.ndarray] = None, *,
                         method: Method = "mean", convention: Convention = "open3d", two_sided: bool = False,
                         bins: Optional[int] = None) -> np.ndarray:
    """:func:`~.outliers.select_inliers` on arrays: ``(M,)`` int64 indices, ascending."""
    _check(std_ratio, method, convention)
    d = np.asarray(mean_dist, dtype=np.float64).reshape(-1)
    w = _weights(len(d), weights)
    low, high = outlier_thresholds(d, std_ratio, w, method=method, convention=convention, two_sided=two_sided,
                                   bins=bins)
    if not math.isfinite(high):
        return np.zeros(0, dtype=np.int64)
    if convention == "open3d":
        keep = (d > 0) & (d < high) & (d > low)
    else:
        keep = (d <= high) & (d >= low)
    return np.flatnonzero(keep).astype(np.int64)


def remove_statistical_outliers(points: np.ndarray, k: int = 30, std_ratio: float = 1.0,
                                weights: Optional[np.ndarray] = None, *, method: Method = "mean",
                                convention: Convention = "open3d", two_sided: bool = False,
                                bins: Optional[int] = None, backend: str = "scipy") -> np.ndarray:
    """Indices ``(M,)`` int64 of the inliers of ``points`` ``(N, 3)``, ascending:
    :func:`~.outliers.statistical_outlier_removal` with a CPU k-NN ``backend`` (``"scipy"`` or
    ``"open3d"``), in numpy."""
    _check(std_ratio, method, convention)
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise InputError(f"k must be an integer >= 1, got {k!r}")
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[-1] != 3:
        raise InputError(f"points must be an (N, 3) array, got {tuple(p.shape)}")
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    w = _weights(len(p), weights)
    m = mean_knn_distance_cpu(p, k, convention == "open3d", backend)
    return select_inliers_numpy(m, std_ratio, w, method=method, convention=convention, two_sided=two_sided,
                                bins=bins)
