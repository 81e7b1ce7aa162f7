"""Connected components of a point cloud on a voxel grid: the cheap per-view cleaning.

One view of an object, segmented in its detection box, still carries points that are not
the object: mixed pixels at depth edges ("flying pixels" between the object and what lies
behind it), background seen through glass, and stray segmentation errors. They are few, but
an axis-aligned box of the view is set by its extreme points, and Alg. 5.1 assigns views to
models by box intersection: one flying pixel a metre behind a chair makes its box reach the
next chair. :func:`main_component` keeps the points of the largest 26-connected set of
occupied voxels (and of any other component at least ``keep_fraction`` of its size); a
voxel counts as occupied only with ``min_points`` points, so isolated stray points never
bridge two surfaces. It is a label pass over a dense grid of the view's extent
(``scipy.ndimage.label``), milliseconds for a view, far cheaper than a k-NN outlier removal,
which Alg. 5.3 still runs on the model at every refit.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

__all__ = ["main_component"]

_MAX_CELLS = 2_000_000


def main_component(points: np.ndarray, voxel: float = 0.04, min_points: int = 2,
                   keep_fraction: float = 0.25) -> np.ndarray:
    """Boolean mask of the points in the main connected component(s) of ``points``.

    Args:
        points: ``(N, 3)`` points (metres).
        voxel: grid edge; two points are connected when their voxels touch (26-neighbourhood).
            The edge grows when the extent would need more than two million cells.
        min_points: points a voxel needs to count as occupied (the points of a sparser voxel
            are kept when it touches a kept voxel).
        keep_fraction: other components are kept when they have at least this fraction of
            the largest one's points (an object seen in two parts, e.g. past an occluder).
    Returns:
        ``(N,)`` bool; all True when the cloud has no component (too sparse to judge).

    >>> rng = np.random.default_rng(0)
    >>> body = rng.uniform(0, 0.3, size=(3000, 3))
    >>> stray = np.array([[1.5, 0.0, 0.0], [1.5, 0.01, 0.0], [3.0, 3.0, 3.0]])
    >>> keep = main_component(np.concatenate([body, stray]))
    >>> int(keep.sum()), bool(keep[-3:].any())
    (3000, False)
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(pts)
    if n == 0:
        return np.zeros(0, dtype=bool)
    lo = pts.min(0)
    ext = pts.max(0) - lo
    edge = float(voxel)
    cells = np.floor(ext / edge).astype(np.int64) + 1
    while int(np.prod(cells)) > _MAX_CELLS:
        edge *= 1.5
        cells = np.floor(ext / edge).astype(np.int64) + 1
    ijk = np.minimum(np.floor((pts - lo) / edge).astype(np.int64), cells - 1)
    flat = np.ravel_multi_index(ijk.T, cells)
    counts = np.bincount(flat, minlength=int(np.prod(cells)))
    occupied = (counts >= min_points).reshape(cells)
    labels, num = ndimage.label(occupied, structure=np.ones((3, 3, 3), dtype=bool))
    if num == 0:
        return np.ones(n, dtype=bool)
    lab = labels.reshape(-1)[flat]
    sizes = np.bincount(labels.reshape(-1)[flat], minlength=num + 1)
    sizes[0] = 0
    keep_labels = sizes >= max(1, keep_fraction * sizes.max())
    keep_labels[0] = False
    kept = keep_labels[labels]
    # points of sparse voxels (fewer than min_points) are kept when they touch a kept voxel
    near = ndimage.binary_dilation(kept, structure=np.ones((3, 3, 3), dtype=bool)).reshape(-1)[flat]
    return keep_labels[lab] | ((lab == 0) & near)
