"""Point-cloud steps of the stairway modeller (Alg. 3.2, lines 5-11), vectorised.

Each filter returns the indices it kept (as Open3D's ``remove_statistical_outlier`` and
``segment_plane`` do), so callers can carry weights and labels along.

* :func:`voxel_grid` — weighted centroid per occupied voxel (PCL ``VoxelGrid``; Open3D
  ``voxel_down_sample`` with unit weights and its grid origin);
* :func:`statistical_outliers` — Rusu et al.'s filter: mean distance to the ``k`` nearest
  neighbours against the global mean plus ``std_ratio`` standard deviations (Open3D's
  ``remove_statistical_outlier``, or its statistics on the compiled grid k-NN where numba is
  available; with a scipy version);
* :func:`ransac_plane` — RANSAC plane with all hypotheses scored in one batch, then a
  least-squares refit on the inliers (Open3D ``segment_plane`` plus the refit);
* :func:`euclidean_clusters` — connected components of the ``tolerance``-neighbour graph
  (PCL ``EuclideanClusterExtraction``; Open3D ``cluster_dbscan`` with ``min_points=1``).
"""

from __future__ import annotations

import sys
from typing import NamedTuple, Optional

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.reconstruction.voxel import voxel_downsample_weighted
from aom_torch.stairs import _fast

__all__ = ["voxel_grid", "statistical_outliers", "ransac_plane", "PlaneFit", "euclidean_clusters"]


def _points(points: np.ndarray, dim: Optional[int] = 3) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or (dim is not None and p.shape[1] != dim):
        raise InputError(f"points must be (N, {dim}), got {p.shape}")
    return p


def voxel_grid(points: np.ndarray, voxel: float, weights: Optional[np.ndarray] = None,
               origin: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted centroid of the points in each occupied voxel.

    Args:
        points: ``(N, 3)``.
        voxel: edge length, metres.
        weights: ``(N,)`` non-negative, default 1.
        origin: ``(3,)`` grid origin; default the minimum of the points minus half a voxel
            (Open3D's choice).
    Returns:
        centroids ``(M, 3)``, summed weights ``(M,)``, voxel of each input point ``(N,)``;
        voxels in the order of their linear cell index.

    >>> c, w, _ = voxel_grid(np.array([[0.0, 0, 0], [0.004, 0, 0], [0.5, 0, 0]]), 0.01)
    >>> c[:, 0].round(3).tolist(), w.tolist()
    ([0.002, 0.5], [2.0, 1.0])
    """
    pts = _points(points)
    if not voxel > 0:
        raise InputError(f"voxel size must be > 0, got {voxel}")
    if len(pts) == 0:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
    o = pts.min(0) - voxel / 2 if origin is None else np.asarray(origin, dtype=np.float64)
    return voxel_downsample_weighted(pts, voxel, weights, origin=o)


def statistical_outliers(points: np.ndarray, k: int = 30, std_ratio: float = 1.0,
                         backend: str = "open3d") -> np.ndarray:
    """Indices of the points kept by statistical outlier removal (Rusu et al. 2008).

    A point's score is its mean distance to its ``k`` nearest neighbours; points scoring
    above ``mean + std_ratio * std`` of all scores are outliers. With fewer than ``k + 1``
    points nothing is removed.

    Args:
        points: ``(N, 3)`` (``(N, D)`` with the scipy backend).
        backend: ``"open3d"`` (Open3D's ``remove_statistical_outlier``: the neighbours include
            the point itself, scores of 0 are outliers; where numba is available and Open3D
            has not been imported yet, its statistics run on the compiled grid k-NN of
            :mod:`aom_torch.reconstruction.knn_grid` instead, which keeps the same points and
            saves Open3D's import, about 1 s, and takes 0.9-1.0x Open3D's time a call on
            stair-edge clouds of 1-6k points; the cKDTree below when neither is available) or ``"scipy"`` (a
            cKDTree on the ``k`` nearest other points; on the clouds of the tests the two keep
            the same points).
    Returns:
        ``(M,)`` sorted indices of the inliers.
    """
    pts = _points(points, None)
    n = len(pts)
    if n <= k or k <= 0:
        return np.arange(n)
    if (backend == "open3d" and pts.shape[1] == 3 and _fast.AVAILABLE and "open3d" not in sys.modules
            and np.isfinite(pts).all()):
        from aom_torch.reconstruction.knn_grid import knn_distances

        return _fast.open3d_inliers(knn_distances(pts, int(k), threads=1), std_ratio)
    o3d = None
    if backend == "open3d" and pts.shape[1] == 3:
        try:
            import open3d as o3d
        except ImportError:  # the robot runtime without Open3D (docs/robot.md): the cKDTree below
            o3d = None
    if o3d is not None:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        _, idx = pcd.remove_statistical_outlier(nb_neighbors=int(k), std_ratio=float(std_ratio))
        return np.sort(np.asarray(idx, dtype=np.int64))
    from scipy.spatial import cKDTree

    dist, _ = cKDTree(pts).query(pts, k=k + 1)
    score = dist[:, 1:].mean(1)
    thr = score.mean() + std_ratio * score.std(ddof=1)
    return np.flatnonzero(score <= thr)


class PlaneFit(NamedTuple):
    """A plane ``normal . x = offset`` (unit normal) and the indices of its inliers."""

    normal: np.ndarray
    offset: float
    inliers: np.ndarray


def _lsq_plane(pts: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, float]:
    c = (w[:, None] * pts).sum(0) / w.sum()
    q = (pts - c) * np.sqrt(w)[:, None]
    _, _, vt = np.linalg.svd(q.T @ q)
    n = vt[-1]
    return n, float(n @ c)


def ransac_plane(points: np.ndarray, distance: float, iterations: int = 400,
                 rng: Optional[np.random.Generator] = None, weights: Optional[np.ndarray] = None,
                 up: Optional[np.ndarray] = None, pitch_range_deg: Optional[tuple[float, float]] = None,
                 refine: bool = True, chunk: int = 64, subsample: int = 2048, rescore: int = 8) -> PlaneFit:
    """RANSAC plane: the hypothesis (through 3 sampled points) with the most inlier weight.

    Args:
        points: ``(N, 3)``, N >= 3.
        distance: inlier distance to the plane, metres.
        iterations: number of hypotheses (scored in batches of ``chunk``).
        rng: sampler; default seeded with 0.
        weights: ``(N,)`` inlier weights (voxel populations); default 1.
        up, pitch_range_deg: when given, only hypotheses whose inclination from the plane
            normal to ``up`` lies in the range (degrees) are scored.
        refine: refit the winning plane by weighted least squares on its inliers and take
            the inliers of the refit (as PCL's ``optimizeModelCoefficients``).
        subsample, rescore: with more than ``subsample`` points, every hypothesis is scored on
            a random subset of that many points and only the ``rescore`` best are scored on all
            points (preemptive scoring; the inlier fraction of a subset of 2048 points is within
            about 1 % of the whole cloud's).
    Returns:
        :class:`PlaneFit`; the normal points along ``up`` when given, else ``normal[2] >= 0``.
    Raises:
        InputError: fewer than 3 points, or no hypothesis within the pitch range.
    """
    pts = _points(points)
    n = len(pts)
    if n < 3:
        raise InputError(f"a plane needs at least 3 points, got {n}")
    rng = np.random.default_rng(0) if rng is None else rng
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    idx = rng.integers(0, n, size=(iterations, 3))
    a, b, c = pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]]
    nrm = np.cross(b - a, c - a)
    norm = np.linalg.norm(nrm, axis=1)
    ok = norm > 1e-12
    nrm = nrm[ok] / norm[ok, None]
    off = np.einsum("ij,ij->i", nrm, a[ok])
    if up is not None and pitch_range_deg is not None:
        u = np.asarray(up, dtype=np.float64)
        pitch = np.degrees(np.arccos(np.clip(np.abs(nrm @ u), 0.0, 1.0)))
        keep = (pitch >= pitch_range_deg[0]) & (pitch <= pitch_range_deg[1])
        nrm, off = nrm[keep], off[keep]
    if len(nrm) == 0:
        raise InputError("no plane hypothesis within the pitch range")
    def scores(p: np.ndarray, pw: np.ndarray, nn: np.ndarray, oo: np.ndarray) -> np.ndarray:
        out = np.empty(len(nn))
        for s in range(0, len(nn), chunk):
            dist = np.abs(p @ nn[s:s + chunk].T - oo[s:s + chunk])  # (N, C)
            out[s:s + chunk] = pw @ (dist <= distance)
        return out

    if n > subsample and len(nrm) > rescore:
        sub = rng.choice(n, subsample, replace=False)
        top = np.argsort(-scores(pts[sub], w[sub], nrm, off), kind="stable")[:rescore]
        nrm, off = nrm[top], off[top]
    best = int(np.argmax(scores(pts, w, nrm, off)))
    normal, offset = nrm[best], float(off[best])
    inl = np.flatnonzero(np.abs(pts @ normal - offset) <= distance)
    if refine and len(inl) >= 3:
        normal, offset = _lsq_plane(pts[inl], w[inl])
        inl = np.flatnonzero(np.abs(pts @ normal - offset) <= distance)
    ref = np.asarray(up, dtype=np.float64) if up is not None else np.array([0.0, 0.0, 1.0])
    if normal @ ref < 0:
        normal, offset = -normal, -offset
    return PlaneFit(normal, offset, inl)


def euclidean_clusters(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Cluster label of each point: connected components of the graph of pairs closer than
    ``tolerance`` (single linkage, as PCL's Euclidean cluster extraction).

    Args:
        points: ``(N, D)``.
    Returns:
        ``(N,)`` int labels ``0 .. C-1``, numbered by first appearance.

    >>> euclidean_clusters(np.array([[0.0, 0], [0.01, 0], [1, 0], [0.02, 0]]), 0.015).tolist()
    [0, 0, 1, 0]
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pts = _points(points, None)
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(pts).query_pairs(tolerance, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    _, first, inv = np.unique(lab, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))
    return order[inv.reshape(-1)].astype(np.int64)
