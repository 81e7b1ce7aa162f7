"""Line-set operations of the stair edge detector (Alg. 3.1, lines 5-8), vectorised in numpy.

Segments travel as ``(N, 4)`` float64 arrays ``[x1, y1, x2, y2]`` in pixels (what
``cv2.HoughLinesP`` gives, reshaped); angles are in degrees in ``[0, 180)`` measured in image
coordinates (x right, y down), so a horizontal segment has angle 0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["segment_angles", "merge_collinear", "dominant_slope", "vertical_overlap_set", "OverlapSet"]


def _as_segments(lines: np.ndarray) -> np.ndarray:
    seg = np.asarray(lines, dtype=np.float64).reshape(-1, 4)
    return seg


def segment_angles(lines: np.ndarray) -> np.ndarray:
    """Angle of each segment, degrees in ``[0, 180)``.

    Args:
        lines: ``(N, 4)`` segments.
    Returns:
        ``(N,)``.

    >>> segment_angles(np.array([[0, 0, 10, 0], [0, 0, 0, 10], [0, 0, 10, -10]])).tolist()
    [0.0, 90.0, 135.0]
    """
    seg = _as_segments(lines)
    a = np.degrees(np.arctan2(seg[:, 3] - seg[:, 1], seg[:, 2] - seg[:, 0]))
    return np.mod(a, 180.0)


def _circ_diff(a: np.ndarray, b: np.ndarray, period: float = 180.0) -> np.ndarray:
    d = np.mod(a - b + period / 2, period) - period / 2
    return np.abs(d)


def merge_collinear(lines: np.ndarray, max_angle_deg: float = 3.0, max_distance: float = 3.0,
                    max_gap: float = 20.0) -> np.ndarray:
    """Merge segments that lie on one line (Alg. 3.1, line 5).

    Two segments are joined when their directions differ by at most ``max_angle_deg``, both
    end points of each lie within ``max_distance`` pixels of the other's line, and the gap
    between them along the line is at most ``max_gap`` pixels; joining is transitive (union-
    find over the pairwise test). A merged segment runs along the length-weighted mean
    direction through the length-weighted centroid, between the extreme projections of its
    members' end points.

    Args:
        lines: ``(N, 4)``.
    Returns:
        ``(M, 4)`` with ``M <= N``, in order of the first member of each group.
    """
    seg = _as_segments(lines)
    n = len(seg)
    if n <= 1:
        return seg.copy()
    p, q = seg[:, :2], seg[:, 2:]
    d = q - p
    length = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    u = d / length[:, None]
    nrm = np.stack([-u[:, 1], u[:, 0]], 1)
    ang = segment_angles(seg)
    ok_angle = _circ_diff(ang[:, None], ang[None, :]) <= max_angle_deg
    # distance of j's end points to i's line, and their positions along it, (i, j)
    dpx = p[None, :, 0] - p[:, None, 0]
    dpy = p[None, :, 1] - p[:, None, 1]
    dqx = q[None, :, 0] - p[:, None, 0]
    dqy = q[None, :, 1] - p[:, None, 1]
    dp = np.abs(nrm[:, None, 0] * dpx + nrm[:, None, 1] * dpy)
    dq = np.abs(nrm[:, None, 0] * dqx + nrm[:, None, 1] * dqy)
    close = np.maximum(dp, dq) <= max_distance
    close &= close.T
    tp = u[:, None, 0] * dpx + u[:, None, 1] * dpy
    tq = u[:, None, 0] * dqx + u[:, None, 1] * dqy
    gap = np.maximum(np.minimum(tp, tq) - length[:, None], -np.maximum(tp, tq))
    near = gap <= max_gap
    near &= near.T
    labels = _components(ok_angle & close & near)
    return _merge_groups(seg, length, labels)


def _merge_groups(seg: np.ndarray, length: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """One segment per label: length-weighted mean direction (doubled angles) through the
    length-weighted centroid, between the extreme projections of the members' end points."""
    _, first, lab = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))  # number groups by their first member
    lab = order[lab.reshape(-1)]
    m = len(first)
    ang = np.radians(segment_angles(seg))
    c2 = np.bincount(lab, weights=length * np.cos(2 * ang), minlength=m)
    s2 = np.bincount(lab, weights=length * np.sin(2 * ang), minlength=m)
    theta = 0.5 * np.arctan2(s2, c2)
    ug = np.stack([np.cos(theta), np.sin(theta)], 1)
    mid = (seg[:, :2] + seg[:, 2:]) / 2
    lsum = np.bincount(lab, weights=length, minlength=m)
    c = np.stack([np.bincount(lab, weights=length * mid[:, k], minlength=m) for k in range(2)], 1) / lsum[:, None]
    tp = np.einsum("ij,ij->i", seg[:, :2] - c[lab], ug[lab])
    tq = np.einsum("ij,ij->i", seg[:, 2:] - c[lab], ug[lab])
    tmin = np.full(m, np.inf)
    tmax = np.full(m, -np.inf)
    np.minimum.at(tmin, lab, np.minimum(tp, tq))
    np.maximum.at(tmax, lab, np.maximum(tp, tq))
    out = np.concatenate([c + tmin[:, None] * ug, c + tmax[:, None] * ug], 1)
    single = np.bincount(lab, minlength=m) == 1  # a lone segment stays exactly as it was
    if single.any():
        lone = np.full(m, -1)
        lone[lab] = np.arange(len(seg))
        out[single] = seg[lone[single]]
    return out


def _components(adj: np.ndarray) -> np.ndarray:
    """Connected components of a small symmetric adjacency matrix (min-label propagation)."""
    n = len(adj)
    a = adj | np.eye(n, dtype=bool)
    labels = np.arange(n)
    big = np.int64(n)
    while True:
        new = np.where(a, labels[None, :], big).min(1)
        new = new[new]  # pointer jumping
        if np.array_equal(new, labels):
            return labels
        labels = new


def dominant_slope(lines: np.ndarray, bin_deg: float = 10.0) -> tuple[np.ndarray, float]:
    """Lines of the most frequent slope (Alg. 3.1, line 6).

    The slope histogram has bins ``bin_deg`` wide on the circle of directions (180 degrees
    period); its placement is chosen, in 1-degree steps, where the fullest bin holds the most
    lines (ties: the most total length), so a set of lines near a bin edge is not split.

    Args:
        lines: ``(N, 4)``.
    Returns:
        ``(N,)`` bool mask of the lines in the dominant bin, and the bin centre in degrees.
    """
    seg = _as_segments(lines)
    if len(seg) == 0:
        return np.zeros(0, dtype=bool), float("nan")
    ang = segment_angles(seg)
    length = np.linalg.norm(seg[:, 2:] - seg[:, :2], axis=1)
    centres = np.arange(0.0, 180.0, 1.0)
    inside = _circ_diff(ang[None, :], centres[:, None]) < bin_deg / 2  # (180, N)
    count = inside.sum(1)
    total = (inside * length[None, :]).sum(1)
    best = np.lexsort((total, count))[-1]
    return inside[best], float(centres[best])


class OverlapSet(NamedTuple):
    """The maximal set of vertically overlapping lines and its boxes (Alg. 3.1, line 7)."""

    mask: np.ndarray
    """``(N,)`` bool: the lines of the set."""
    window: tuple[float, float]
    """``(x0, x1)``: the columns where all lines of the set overlap."""
    box: tuple[float, float, float, float]
    """``(x0, y0, x1, y1)``: bounding box of the set's full segments."""


def vertical_overlap_set(lines: np.ndarray) -> OverlapSet:
    """Largest set of lines stacked above one another, i.e. whose column ranges share a column.

    For intervals, pairwise overlap is the same as a common point, so the largest such set is
    the set of lines covering the column covered most often (a sweep over the sorted end
    points; ties: the most total length).

    Args:
        lines: ``(N, 4)``.

    >>> s = vertical_overlap_set(np.array([[0, 0, 100, 0], [20, 10, 120, 10], [150, 20, 200, 20]]))
    >>> s.mask.tolist(), s.window
    ([True, True, False], (20.0, 100.0))
    """
    seg = _as_segments(lines)
    if len(seg) == 0:
        return OverlapSet(np.zeros(0, dtype=bool), (0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
    lo = np.minimum(seg[:, 0], seg[:, 2])
    hi = np.maximum(seg[:, 0], seg[:, 2])
    length = np.linalg.norm(seg[:, 2:] - seg[:, :2], axis=1)
    cand = np.unique(lo)  # a deepest point can always be taken at some interval start
    cover = (lo[None, :] <= cand[:, None]) & (hi[None, :] >= cand[:, None])
    count = cover.sum(1)
    total = (cover * length[None, :]).sum(1)
    best = np.lexsort((total, count))[-1]
    mask = cover[best]
    window = (float(lo[mask].max()), float(hi[mask].min()))
    sel = seg[mask]
    box = (float(lo[mask].min()), float(np.minimum(sel[:, 1], sel[:, 3]).min()),
           float(hi[mask].max()), float(np.maximum(sel[:, 1], sel[:, 3]).max()))
    return OverlapSet(mask, window, box)
