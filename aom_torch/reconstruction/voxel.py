"""Voxel-grid downsampling that keeps per-voxel weights (Alg. 5.3, line 10)."""

from __future__ import annotations

from typing import Optional

import numpy as np

from aom_torch.core.errors import InputError


def voxel_downsample_weighted(points: np.ndarray, voxel: float, weights: Optional[np.ndarray] = None,
                              origin: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Weighted centroid of the points of each occupied voxel.

    Args:
        points: ``(N, 3)``.
        voxel: edge length, metres (> 0).
        weights: ``(N,)`` non-negative, default 1 (observation points count once, model
            points by the population of their voxel).
        origin: grid origin ``(3,)``; default the minimum of the points (as Open3D).
    Returns:
        centroids ``(M, 3)``, their summed weights ``(M,)``, and for each input point the index
        of its voxel ``(N,)``.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not voxel > 0:
        raise InputError(f"voxel size must be > 0, got {voxel}")
    w = np.ones(len(pts)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(w) != len(pts):
        raise InputError(f"{len(pts)} points but {len(w)} weights")
    if len(pts) == 0:
        return np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=np.int64)
    o = pts.min(axis=0) if origin is None else np.asarray(origin, dtype=np.float64)
    cells = np.floor((pts - o) / voxel).astype(np.int64)
    lo = cells.min(axis=0)
    span = cells.max(axis=0) - lo + 1
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0 ** 62:
        # one int64 key per cell, ordered as the rows (i, j, k) of np.unique(axis=0): same output, 1-D sort
        c = cells - lo
        key = (c[:, 0] * span[1] + c[:, 1]) * span[2] + c[:, 2]
        _, inverse = np.unique(key, return_inverse=True)
    else:
        _, inverse = np.unique(cells, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    m = int(inverse.max()) + 1
    wsum = np.bincount(inverse, weights=w, minlength=m)
    cen = np.stack([np.bincount(inverse, weights=w * pts[:, i], minlength=m) for i in range(3)], axis=1)
    zero = wsum <= 0
    cen /= np.where(zero, 1.0, wsum)[:, None]
    if zero.any():  # voxels of zero weight: the plain centroid of their points
        cnt = np.bincount(inverse, minlength=m)
        plain = np.stack([np.bincount(inverse, weights=pts[:, i], minlength=m) for i in range(3)], axis=1)
        cen[zero] = plain[zero] / cnt[zero, None]
    return cen, wsum, inverse
