"""Per-view depth smoothing before lifting: a robust mean over the view's own pixels.

A depth camera's axial noise and its disparity quantisation (Kinect-like: sigma about 1.4 cm and a
2.6 cm step at 3 m) spread the points of a surface into a shell several centimetres thick; the
multi-view voxel grid does not average it away (the noise runs along the rays, so the points of
one surface fall into different voxels), and a k-NN outlier statistic cannot tell a dense shell
from the surface. KinectFusion (Newcombe et al. 2011) filters every depth image bilaterally before
fusing it for the same reason. Here each pixel of a view's mask takes the mean depth of the mask
pixels in its ``(2r + 1)^2`` window whose depth lies within ``rel`` times its own (so a chair's
back does not bleed into the seat behind it, nor the object into what the mask left out): an
edge-preserving mean of the object's own surface, computed on the mask's bounding window only.
"""

from __future__ import annotations

import numpy as np

__all__ = ["smooth_view_depth", "scaled_radius"]


def scaled_radius(radius_640: float, width: int) -> int:
    """The window radius for an image ``width`` pixels wide, from the radius at 640 pixels
    (at least 1 where smoothing is on, 0 where it is off).

    >>> scaled_radius(2, 640), scaled_radius(2, 320), scaled_radius(0, 640)
    (2, 1, 0)
    """
    if radius_640 <= 0:
        return 0
    return max(1, int(round(radius_640 * width / 640.0)))


def smooth_view_depth(depth: np.ndarray, mask: np.ndarray, radius: int, rel: float = 0.03) -> np.ndarray:
    """``depth`` with every pixel of ``mask`` (that has depth) replaced by the mean of the mask
    pixels with depth in its ``(2 radius + 1)^2`` window that lie within ``rel * depth`` of it.

    Args:
        depth: ``(H, W)`` metres; 0 or non-finite = no depth (left as it is).
        mask: ``(H, W)`` bool, the view's pixels.
        radius: window radius in pixels (0: a copy of ``depth``).
        rel: the largest relative depth difference of a neighbour that takes part.
    Returns:
        a new ``(H, W)`` array, float32 (float64 for float64 depth); pixels outside the mask unchanged.

    The 3.0 m pixel (a far point seen through a gap) keeps its depth and takes no part in its
    neighbours' means:

    >>> d = np.array([[1.0, 1.2, 1.0], [1.0, 3.0, 1.2], [1.0, 1.0, 1.0]])
    >>> smooth_view_depth(d, np.ones((3, 3), bool), 1, 0.25).round(3).tolist()
    [[1.067, 1.08, 1.133], [1.04, 3.0, 1.08], [1.0, 1.04, 1.067]]
    """
    depth = np.asarray(depth)
    mask = np.asarray(mask, dtype=bool)
    if depth.shape != mask.shape or depth.ndim != 2:
        raise ValueError(f"depth {depth.shape} and mask {mask.shape} must be one (H, W) shape")
    out = np.array(depth, dtype=np.float64 if depth.dtype == np.float64 else np.float32)
    valid = mask & np.isfinite(out) & (out > 0)
    if radius <= 0 or not valid.any():
        return out
    rows = np.flatnonzero(valid.any(1))
    cols = np.flatnonzero(valid.any(0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    r = int(radius)
    # the window with a border of r pixels; no depth is NaN there, so it fails both comparisons
    # below and every shift is a plain slice
    d = np.full((r1 - r0 + 2 * r, c1 - c0 + 2 * r), np.nan, dtype=out.dtype)
    inside = valid[r0:r1, c0:c1]
    d[r:-r, r:-r] = np.where(inside, out[r0:r1, c0:c1], np.nan)
    centre = d[r:-r, r:-r]
    lo, hi = centre - rel * centre, centre + rel * centre
    acc = np.zeros_like(centre)
    cnt = np.zeros(centre.shape, dtype=np.int32)
    ok = np.empty(centre.shape, dtype=bool)
    tmp = np.empty(centre.shape, dtype=bool)
    h, w = centre.shape
    for dy in range(2 * r + 1):
        for dx in range(2 * r + 1):
            dn = d[dy:dy + h, dx:dx + w]
            np.greater_equal(dn, lo, out=ok)
            ok &= np.less_equal(dn, hi, out=tmp)
            np.add(acc, dn, out=acc, where=ok)
            cnt += ok
    win = out[r0:r1, c0:c1]
    win[inside] = acc[inside] / cnt[inside]
    return out
