"""Stair edge detection from one depth image (Alg. 3.1, §3.2.1).

Stages (one function each, composed by :func:`detect_stair_edges`):
    1. :func:`depth_edges` — Canny on the depth image. Depth is given to Canny as inverse
       depth ``1000 / z`` (units of 1e-3 per metre) through its Sobel gradients (OpenCV's
       ``Canny(dx, dy, ...)``), not as an 8-bit picture of depth: a plane is a linear ramp in
       inverse depth, so walls and floors have a constant gradient (``8000 / (f c)`` for a
       plane at distance ``c`` from the camera centre) while an occluding step edge makes a
       jump of ``1000 dz / (z (z + dz))`` (Sobel response 4x that); and the Kinect's noise,
       which is constant in disparity, is the same everywhere in the image, so one pair of
       thresholds serves near and far. Canny gets the gradient in excess of 1.5 times its
       local mean, which removes the plateau of planes seen at a grazing angle. Depth 0 and
       depth below ``min_depth`` is invalid; depth beyond ``max_depth`` is clamped to it (far,
       but not missing: a nosing in front of a far wall keeps its edge) and gives no points.
    2. removal of boundary edges: edges within ``boundary_margin`` pixels of invalid depth; small
       holes (up to ``fill_holes`` pixels from valid depth) are first filled from their far
       side (:func:`fill_small_holes`), so that the Kinect's dropouts along an edge do not make
       it a boundary edge;
    3. probabilistic Hough lines (``cv2.HoughLinesP``);
    4. the occlusion test (:func:`line_jumps`): a line must separate a near from a far
       surface; merging of collinear lines (:func:`~aom_torch.stairs.lines.merge_collinear`);
    5. the slope histogram and its dominant bin (:func:`~aom_torch.stairs.lines.dominant_slope`);
    6. the maximal set of vertically overlapping lines and its box
       (:func:`~aom_torch.stairs.lines.vertical_overlap_set`); fewer than ``min_lines`` lines
       is a rejection;
    7. the 3D edge points of those lines (:func:`line_edge_points`): Canny edge pixels within
       ``edge_band`` of a line, each with the nearest valid depth within ``near_radius``
       (the nosing, in front of the riser it occludes);
    8. optionally (``snap_to_lines``, default) each line's points projected onto the 3D line
       fitted to them (:func:`snap_to_lines`);
    9. a least-squares plane through the points; lines whose centroid lies farther than
       ``max_plane_residual`` from it are dropped, the farthest first, and the plane refitted,
       while more than ``min_lines`` remain; ``min_lines`` lines still off the plane are a
       rejection (the nosings of a flight are collinear in its cross-section; a few parallel
       edges of furniture at different depths are not); a pitch outside ``[min_pitch_deg,
       max_pitch_deg]`` is a rejection (line 12).

Notes:
    * Width (§3.3.1): the dissertation keeps edge points only in the column window where all
      lines of the set overlap, which shortens every line to the shortest one and
      underestimates the step width by 17 cm on average. ``extent="full"`` (the default)
      keeps every line's full length; ``extent="overlap"`` reproduces the dissertation.
    * Snapping the points to their 3D lines is an addition: the Kinect's depth noise grows
      with the square of the distance (about 1.4 cm at 3 m), and raw points make edge "tubes"
      several cm thick in the aggregate, which cost accuracy (cluster centres) and time (ten
      times more voxels in every refit). Along the edge the points keep their positions.
    * The excess-gradient step is an addition: a floor or wall seen at a grazing angle has a
      large gradient of inverse depth, and the Kinect's lateral noise on it makes a carpet of
      Canny edges (with false lines and most of the Hough time).
    * Filling small holes is an addition: the Kinect drops pixels along depth
      discontinuities, and without it the boundary-edge removal of line 3 also removes the
      nosings whose far side lost pixels.
    * The occlusion test is an addition. The dissertation relies on Canny firing only at
      depth discontinuities, which hold for the nosings above the sensor; the creases of the
      steps below it (riser meeting tread, no occlusion) also give Canny edges on inverse
      depth, and their points lie on the tread behind the nosing, which biases the plane.
    * The plane-residual test is an addition (Alg. 3.1 fits the plane and tests its angle only):
      a desk top, a chair seat and a chair base give three parallel, stacked lines whose plane
      may well have a stair's pitch. Lines off the plane are dropped one at a time, the
      farthest first, while more than ``min_lines`` remain (:func:`_coplanar_lines`); the
      frame is rejected only when ``min_lines`` lines are still not coplanar.
    * Alg. 3.1 line 12 rejects planes steeper than the robot can climb. That would hide the
      stairways that are not traversable because of their pitch, so the limit of the
      detector is ``stairs.max_pitch_deg`` when set, else ``robot.max_pitch_deg`` (the
      dissertation's choice and the default). Planes flatter than ``min_pitch_deg`` are also
      rejected (an addition: no stair flight is flatter than about 20 degrees).
    * The pitch test needs gravity, i.e. the camera pose; without a pose the camera is taken
      to be level (camera y along gravity).
    * Where numba is available, the per-pixel passes of :func:`depth_edges` (threshold, hole
      filling, inverse depth, excess gradient, boundary margin), :func:`line_jumps` and the
      near-side depths of :func:`line_edge_points` run as compiled kernels
      (:mod:`aom_torch.stairs._fast`) with the same results; Sobel, the gradient magnitude, the
      box filter, Canny and the Hough transform stay OpenCV's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import cv2
import numpy as np

from aom_torch.config import Config, StairsConfig
from aom_torch.core.errors import InputError
from aom_torch.core.geometry import transform_points
from aom_torch.core.types import CameraIntrinsics, Frame
from aom_torch.mapping.objects import Observation
from aom_torch.stairs import _fast
from aom_torch.stairs.frames import check_rigid, up_vector
from aom_torch.stairs.lines import dominant_slope, merge_collinear, vertical_overlap_set

__all__ = ["StairDetection", "StairDetector", "depth_edges", "detect_stair_edges", "line_edge_points",
           "fit_plane_lsq", "fill_small_holes", "line_jumps", "snap_to_lines",
           "INVERSE_DEPTH_SCALE"]

#: Canny sees inverse depth in units of 1e-3 per metre.
INVERSE_DEPTH_SCALE = 1000.0


@dataclass
class StairDetection:
    """What Alg. 3.1 found in one frame.

    Attributes:
        accepted: the frame holds a stairway (all tests of Alg. 3.1 passed).
        reason: why not, when rejected ("" when accepted).
        points: ``(N, 3)`` edge points in the world frame (camera frame without a pose).
        points_cam: ``(N, 3)`` the same in the camera frame.
        pixels: ``(N, 2)`` int ``(u, v)`` of the points.
        line_index: ``(N,)`` index of each point's line in ``selected``.
        lines: ``(M, 4)`` merged candidate lines (all slopes).
        selected: ``(L, 4)`` the lines of the stair set.
        box2d: ``(x0, y0, x1, y1)`` half-open pixel box of the points.
        window: ``(x0, x1)`` columns where all selected lines overlap.
        normal: ``(3,)`` unit normal of the edge plane (world frame, pointing up).
        pitch_deg: inclination of the edge plane from the horizontal.
        edges: ``(H, W)`` uint8 edge image after boundary removal (only with ``keep_images``).
        plane_residual: largest distance of a line's centroid from the edge plane, metres.
    """

    accepted: bool
    reason: str = ""
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    points_cam: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    pixels: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    line_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    lines: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    selected: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    box2d: tuple[int, int, int, int] = (0, 0, 0, 0)
    window: tuple[float, float] = (0.0, 0.0)
    normal: np.ndarray = field(default_factory=lambda: np.zeros(3))
    pitch_deg: float = float("nan")
    edges: Optional[np.ndarray] = None
    plane_residual: float = float("nan")

    def observation(self, timestamp: float, frame_index: int) -> Observation:
        """The accepted detection as a mapper :class:`Observation` of class ``stairway``."""
        if not self.accepted:
            raise InputError(f"a rejected stair detection has no observation ({self.reason})")
        return Observation("stairway", float(timestamp), int(frame_index), self.box2d, self.points)


def _valid_depth(depth: np.ndarray, min_depth: float, max_depth: float) -> np.ndarray:
    return (depth >= max(min_depth, 1e-6)) & (depth <= max_depth)


def fill_small_holes(depth: np.ndarray, valid: np.ndarray, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """Fill invalid pixels within ``radius`` pixels of valid ones with the farthest valid depth
    in that square (a maximum filter).

    The Kinect loses pixels along depth discontinuities (mostly on the far side) and in the
    projector's shadow; filled from the far side, such a gap joins the surface behind, so the
    edge stays where the near surface ends.

    Returns:
        the filled depth and its valid mask (``(H, W)`` float32 and bool).
    """
    if radius <= 0 or valid.all():
        return depth, valid
    grown = cv2.dilate(depth, np.ones((2 * radius + 1, 2 * radius + 1), np.uint8))
    filled = depth.copy()
    cv2.copyTo(grown, (~valid).view(np.uint8), filled)
    return filled, filled > 0


def depth_edges(depth: np.ndarray, cfg: StairsConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Canny edges of the inverse depth, with the boundary edges removed (Alg. 3.1 l. 2-3).

    Stages: invalid depth (0 or below ``min_depth``) marked, small holes filled from the far
    side (:func:`fill_small_holes`), depth clamped to ``max_depth``, inverse depth ``1000 / z``,
    3x3 Sobel gradients, the gradient in excess of ``gradient_excess`` times its mean over an
    ``excess_window`` square (a discontinuity is a thin ridge of gradient; a surface seen at a
    grazing angle is a broad plateau, noisy in the Kinect), OpenCV's Canny with these
    gradients (L2 norm), and the edges within ``boundary_margin`` of invalid depth cleared.

    Args:
        depth: ``(H, W)`` float32 metres, 0 = invalid (NaN too with the compiled kernels; the
            OpenCV path needs NaN replaced, as :func:`detect_stair_edges` does).
        cfg: thresholds (``canny_low``, ``canny_high`` in 1e-3 per metre per pixel of the
            3x3 Sobel response of inverse depth), depth range, hole filling, margin.
    Returns:
        edges ``(H, W)`` uint8 (255 = edge), the valid-depth mask ``(H, W)`` bool (depth at
        least ``min_depth``) and the inverse depth ``(H, W)`` float32 (``1000 / min(z,
        max_depth)`` after hole filling, 0 = invalid).
    """
    d0 = np.ascontiguousarray(depth, dtype=np.float32)
    # invalid: 0, and anything below min_depth (cv2.threshold keeps values above the threshold)
    thr = np.nextafter(np.float32(max(cfg.min_depth, 1e-6)), np.float32(0))
    fast = _fast.AVAILABLE and d0.ndim == 2
    if fast:  # the same masks and inverse depth, in one compiled kernel
        valid, ok, inv = _fast.prepare_depth(d0, thr, cfg.max_depth, cfg.fill_holes)
    else:
        d0 = cv2.threshold(d0, thr, 0, cv2.THRESH_TOZERO)[1]
        valid = d0 > 0
        filled, ok = fill_small_holes(d0, valid, cfg.fill_holes)
        inv = np.zeros(depth.shape, dtype=np.float32)
        np.divide(np.float32(INVERSE_DEPTH_SCALE), cv2.min(filled, float(cfg.max_depth)), out=inv, where=ok)
    fx = cv2.Sobel(inv, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    fy = cv2.Sobel(inv, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    # |Sobel| <= 8 * 1000 / min_depth, inside int16 for min_depth >= 0.25 m
    if cfg.gradient_excess > 0:
        g = cv2.magnitude(fx, fy)
        mean = cv2.blur(g, (cfg.excess_window, cfg.excess_window))
        if fast:
            ix, iy = _fast.excess_gradient(fx, fy, g, mean, cfg.gradient_excess)
        else:
            ratio = cv2.divide(mean, cv2.max(g, 1e-3), scale=float(cfg.gradient_excess))
            scale = cv2.max(cv2.subtract(1.0, ratio), 0.0)
            ix = cv2.multiply(fx, scale).astype(np.int16)
            iy = cv2.multiply(fy, scale).astype(np.int16)
    else:
        ix, iy = fx.astype(np.int16), fy.astype(np.int16)
    edges = cv2.Canny(ix, iy, cfg.canny_low, cfg.canny_high, L2gradient=True)
    m = int(cfg.boundary_margin)
    if fast:
        _fast.clear_margin(edges, ok, m)
        return edges, valid, inv
    invalid = (~ok).view(np.uint8)
    if m > 0:
        invalid = cv2.dilate(invalid, np.ones((2 * m + 1, 2 * m + 1), np.uint8))
    edges[invalid.view(bool)] = 0
    return edges, valid, inv


def _finite_median(a: np.ndarray) -> np.ndarray:
    """Row medians of the finite entries of ``(N, K)`` (inf where a row has none)."""
    srt = np.sort(a, axis=1)
    k = np.isfinite(srt).sum(1)
    lo = np.take_along_axis(srt, np.maximum((k - 1) // 2, 0)[:, None], 1)[:, 0]
    hi = np.take_along_axis(srt, np.maximum(k // 2, 0)[:, None], 1)[:, 0]
    return np.where(k > 0, (lo + hi) / 2, np.inf)


def line_edge_points(edges: np.ndarray, depth: np.ndarray, valid: np.ndarray, lines: np.ndarray,
                     band: int, near_radius: int, window: Optional[tuple[float, float]] = None,
                     near_tolerance: float = 0.02, max_depth: float = np.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edge pixels along each line and the depth of their near side (Alg. 3.1 l. 10).

    Every line is drawn ``2 band + 1`` pixels thick into a label image; the Canny edge pixels
    under it belong to it (a pixel under two lines goes to the one drawn last). Each pixel
    takes the depth of the near side of the edge: the median of the valid depths within
    ``near_radius`` rows and one column that lie within ``near_tolerance`` (relative) of the
    nearest one. At an occluding step edge that is the nosing and the riser under it, while
    the pixel itself may already lie on the riser behind; at a nosing a little below the
    sensor, where the tread behind it shows as a band a few pixels high that Canny marks in
    its middle, it is still the nosing. The median, not the minimum, keeps sensor noise from
    pulling the points towards the camera (by about two standard deviations for a minimum
    over 21 pixels, i.e. a bias that grows with distance). The point is the pixel's own ray
    at that depth, so its height is off by at most the pixels between it and the nosing.

    Args:
        edges: ``(H, W)`` uint8.
        depth: ``(H, W)`` float32 metres.
        valid: ``(H, W)`` bool.
        lines: ``(L, 4)`` segments.
        window: optional column range ``(x0, x1)``; pixels outside are dropped.
        near_tolerance: relative depth band of the near side.
        max_depth: pixels whose near side is farther are dropped.
    Returns:
        pixels ``(N, 2)`` int ``(u, v)``, their line index ``(N,)`` and depth ``(N,)`` metres.
    """
    h, w = edges.shape
    if len(lines) == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64), np.zeros(0)
    pad = band + near_radius + 1
    x0 = max(int(np.floor(min(lines[:, 0].min(), lines[:, 2].min()))) - pad, 0)
    x1 = min(int(np.ceil(max(lines[:, 0].max(), lines[:, 2].max()))) + pad + 1, w)
    y0 = max(int(np.floor(min(lines[:, 1].min(), lines[:, 3].min()))) - pad, 0)
    y1 = min(int(np.ceil(max(lines[:, 1].max(), lines[:, 3].max()))) + pad + 1, h)
    label = np.zeros((y1 - y0, x1 - x0), np.uint8)
    for i, (a, b, c, d) in enumerate(lines):
        cv2.line(label, (int(round(a)) - x0, int(round(b)) - y0), (int(round(c)) - x0, int(round(d)) - y0),
                 int(i + 1), thickness=2 * band + 1)
    label[edges[y0:y1, x0:x1] == 0] = 0
    vv, uu = np.nonzero(label)
    idx = label[vv, uu].astype(np.int64) - 1
    uu, vv = uu + x0, vv + y0
    if window is not None:
        keep = (uu >= window[0]) & (uu <= window[1])
        uu, vv, idx = uu[keep], vv[keep], idx[keep]
    r = int(near_radius)
    if r > 0 and len(uu) and _fast.AVAILABLE:
        z = _fast.near_depths(depth, valid, uu, vv, r, near_tolerance)
    elif r > 0 and len(uu):
        dv, du = np.meshgrid(np.arange(-r, r + 1), np.arange(-1, 2), indexing="ij")
        rows = np.clip(vv[:, None] + dv.reshape(1, -1), 0, h - 1)
        cols = np.clip(uu[:, None] + du.reshape(1, -1), 0, w - 1)
        win = np.where(valid[rows, cols], depth[rows, cols], np.inf).astype(np.float64)  # (N, K)
        zmin = win.min(1, keepdims=True)
        win[win > zmin * (1.0 + near_tolerance)] = np.inf
        z = _finite_median(win)
    else:
        z = np.where(valid[vv, uu], depth[vv, uu], np.inf)
    ok = np.isfinite(z) & (z <= max_depth)
    return np.stack([uu[ok], vv[ok]], 1).astype(np.int64), idx[ok], z[ok].astype(np.float64)


def line_jumps(inv: np.ndarray, lines: np.ndarray, samples: int = 32, near: int = 2) -> np.ndarray:
    """Relative depth discontinuity across each line: the occlusion test.

    At ``samples`` points along a line, inverse depth is extrapolated to the line from each
    side (linearly, from the pixels ``near`` and ``near + 1`` away along the line's normal;
    a plane is linear in inverse depth, so a crease between two planes extrapolates to the
    same value from both sides while an occluding edge does not). The jump ``(a - b) /
    max(a, b)`` is ``dz / (z + dz)`` in size for a depth step from ``z`` to ``z + dz``; a line
    gets the size of the median over its samples (samples touching invalid depth are skipped).
    The median is taken with sign: an occluding edge has its near side on the same side all
    along, while sensor noise on a smooth surface (a floor seen at a grazing angle, say) jumps
    either way and its signed median stays near zero.

    Args:
        inv: ``(H, W)`` float32 inverse depth, 0 = invalid.
        lines: ``(L, 4)`` segments.
    Returns:
        ``(L,)`` jumps in [0, 1] (0 where no sample was usable).
    """
    seg = np.asarray(lines, dtype=np.float64).reshape(-1, 4)
    if len(seg) == 0:
        return np.zeros(0)
    h, w = inv.shape
    t = np.linspace(0.05, 0.95, samples)
    offs = np.array([near, near + 1, -near, -(near + 1)], dtype=np.float64)
    if _fast.AVAILABLE and inv.ndim == 2:
        return _fast.line_jumps(inv, seg, t, offs)
    p = seg[:, None, :2] + t[None, :, None] * (seg[:, None, 2:] - seg[:, None, :2])  # (L, S, 2)
    d = seg[:, 2:] - seg[:, :2]
    nrm = np.stack([-d[:, 1], d[:, 0]], 1) / np.maximum(np.linalg.norm(d, axis=1), 1e-9)[:, None]
    q = p[:, :, None, :] + offs[None, None, :, None] * nrm[:, None, None, :]  # (L, S, 4, 2)
    u = np.clip(np.floor(q[..., 0] + 0.5).astype(np.int64), 0, w - 1)
    v = np.clip(np.floor(q[..., 1] + 0.5).astype(np.int64), 0, h - 1)
    z = inv[v, u].astype(np.float64)
    # signed distances of the sampled pixels from the line, for an exact linear extrapolation
    dist = (u - p[:, :, None, 0]) * nrm[:, None, None, 0] + (v - p[:, :, None, 1]) * nrm[:, None, None, 1]

    def extrapolate(i: int, j: int) -> np.ndarray:
        di, dj = dist[..., i], dist[..., j]
        den = np.where(np.abs(dj - di) > 0.25, dj - di, np.nan)
        return z[..., i] - di * (z[..., j] - z[..., i]) / den

    a, b = extrapolate(0, 1), extrapolate(2, 3)
    with np.errstate(invalid="ignore"):
        jump = (a - b) / np.maximum(np.maximum(a, b), 1e-9)
    jump[(z <= 0).any(-1) | ~np.isfinite(jump)] = np.inf
    med = _finite_median(jump)  # signed: noise on a smooth surface has no consistent side
    return np.where(np.isfinite(med), np.clip(np.abs(med), 0.0, 1.0), 0.0)


def _group_median(values: np.ndarray, groups: np.ndarray, mask: np.ndarray, n_groups: int) -> np.ndarray:
    """Median of ``values[mask]`` per group (NaN for a group without values)."""
    v, g = values[mask], groups[mask]
    out = np.full(n_groups, np.nan)
    if len(v) == 0:
        return out
    order = np.lexsort((v, g))
    v, g = v[order], g[order]
    cnt = np.bincount(g, minlength=n_groups)
    start = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    has = cnt > 0
    lo = start + (cnt - 1) // 2
    hi = start + cnt // 2
    out[has] = (v[lo[has]] + v[hi[has]]) / 2
    return out


def snap_to_lines(points: np.ndarray, line_index: np.ndarray, min_points: int = 10,
                  trim: float = 3.0, iterations: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Replace each line's points by their projection onto the 3D line fitted to them.

    Per line (all lines at once): a least-squares 3D line (centroid and principal direction),
    points farther than ``trim`` robust standard deviations (1.4826 MAD, at least 1 cm)
    dropped, the line refitted (``iterations`` fits in all) and the kept points projected onto
    it, which keeps their positions along the edge and removes the sensor's per-pixel depth
    noise across it. Lines with fewer than ``min_points`` points are dropped.

    Args:
        points: ``(N, 3)``.
        line_index: ``(N,)`` non-negative line of each point.
    Returns:
        snapped points ``(M, 3)`` and the sorted indices ``(M,)`` of the input points they come from.
    """
    pts = np.asarray(points, dtype=np.float64)
    grp = np.asarray(line_index, dtype=np.int64)
    if len(pts) == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    n_g = int(grp.max()) + 1
    keep = np.ones(len(pts), dtype=bool)
    for it in range(max(1, iterations)):
        w = keep.astype(np.float64)
        cnt = np.bincount(grp, weights=w, minlength=n_g)
        safe = np.maximum(cnt, 1.0)
        c = np.stack([np.bincount(grp, weights=w * pts[:, k], minlength=n_g) for k in range(3)], 1) / safe[:, None]
        q = (pts - c[grp]) * w[:, None]
        cov = np.empty((n_g, 3, 3))
        for i in range(3):
            for j in range(i, 3):
                cov[:, i, j] = cov[:, j, i] = np.bincount(grp, weights=q[:, i] * q[:, j], minlength=n_g)
        u = np.linalg.eigh(cov)[1][:, :, -1]  # principal direction of each line
        rel = pts - c[grp]
        along = np.einsum("ij,ij->i", rel, u[grp])
        dist = np.linalg.norm(rel - along[:, None] * u[grp], axis=1)
        if it == max(1, iterations) - 1:
            break
        mad = _group_median(dist, grp, keep, n_g)
        thr = np.maximum(trim * 1.4826 * np.nan_to_num(mad, nan=0.0), 0.01)
        keep = dist <= thr[grp]
    ok_group = np.bincount(grp, weights=keep.astype(np.float64), minlength=n_g) >= min_points
    sel = np.flatnonzero(keep & ok_group[grp])
    return c[grp[sel]] + along[sel, None] * u[grp[sel]], sel


def fit_plane_lsq(points: np.ndarray, weights: Optional[np.ndarray] = None) -> tuple[np.ndarray, float]:
    """Total least-squares plane ``n . x = d`` of ``(N, 3)`` points (N >= 3).

    Returns:
        unit normal ``(3,)`` and offset ``d``.
    """
    pts = np.asarray(points, dtype=np.float64)
    w = np.ones(len(pts)) if weights is None else np.asarray(weights, dtype=np.float64)
    c = (w[:, None] * pts).sum(0) / w.sum()
    q = (pts - c) * np.sqrt(w)[:, None]
    _, _, vt = np.linalg.svd(q.T @ q)
    n = vt[-1]
    return n, float(n @ c)


def _coplanar_lines(pts: np.ndarray, pix: np.ndarray, idx: np.ndarray, n_lines: int, min_lines: int,
                    max_residual: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float]:
    """The least-squares plane of the edge points, after dropping the lines off it.

    The distance of each line's centroid to the plane of all points is its residual; while the
    largest residual exceeds ``max_residual`` and more than ``min_lines`` lines remain, the
    line farthest off is dropped and the plane refitted (a short crease at the foot of the
    flight or a piece of railing that passed the earlier tests would otherwise reject a frame
    whose other lines are a good flight).

    Returns:
        the kept points, pixels and line indices, the plane ``n . x = off`` and the largest
        residual of the kept lines.
    """
    while True:
        n, off = fit_plane_lsq(pts)
        cnt = np.bincount(idx, minlength=n_lines).astype(np.float64)
        has = np.flatnonzero(cnt > 0)
        cen = np.stack([np.bincount(idx, weights=pts[:, k], minlength=n_lines) for k in range(3)], 1)[has]
        cen /= cnt[has, None]
        res = np.abs(cen @ n - off)
        worst = int(np.argmax(res))
        if res[worst] <= max_residual or len(has) <= min_lines:
            return pts, pix, idx, n, off, float(res[worst])
        keep = idx != has[worst]
        pts, pix, idx = pts[keep], pix[keep], idx[keep]


def detect_stair_edges(depth: np.ndarray, intrinsics: CameraIntrinsics, T_world_cam: Optional[np.ndarray],
                       cfg: StairsConfig, max_pitch_deg: float, up: np.ndarray = np.array([0.0, 0.0, 1.0]),
                       keep_images: bool = False, source: str = "depth") -> StairDetection:
    """Alg. 3.1 on one depth image.

    Args:
        depth: ``(H, W)`` float32 metres, 0 = invalid (NaN / negative are treated as invalid).
        intrinsics: the camera of ``depth``.
        T_world_cam: ``(4, 4)`` rigid camera-to-world pose, or None (level camera assumed
            for the pitch test; points stay in the camera frame).
        cfg: the ``stairs`` section.
        max_pitch_deg: steepest accepted edge plane, degrees.
        up: ``(3,)`` world up direction.
        keep_images: also return the edge image.
        source: name for error messages.
    Returns:
        a :class:`StairDetection`; rejections carry a reason instead of raising.
    Raises:
        InputError: depth of the wrong shape, or a pose that is not a rigid transform.

    Example:
        >>> from aom_torch.config import Config
        >>> det = detect_stair_edges(np.zeros((48, 64), np.float32),
        ...     CameraIntrinsics.kinect_default(64, 48), None, Config().stairs, 40.0)
        >>> det.accepted, det.reason
        (False, 'no valid depth')
    """
    d = np.asarray(depth)
    if d.ndim != 2 or d.shape != (intrinsics.height, intrinsics.width):
        raise InputError(f"depth must be ({intrinsics.height}, {intrinsics.width}) for these intrinsics, "
                         f"got {d.shape}", source)
    if d.dtype != np.float32 or not np.all(np.isfinite(d)):
        d = np.nan_to_num(d.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    if T_world_cam is not None:
        T_world_cam = check_rigid(T_world_cam, source)
    up = np.asarray(up, dtype=np.float64)
    up_cam = np.array([0.0, -1.0, 0.0]) if T_world_cam is None else T_world_cam[:3, :3].T @ up

    edges, valid, inv = depth_edges(d, cfg)
    if not valid.any():
        return StairDetection(False, "no valid depth", edges=edges if keep_images else None)
    keep = edges if keep_images else None
    raw = cv2.HoughLinesP(edges, 1, np.pi / 180, int(cfg.hough_threshold),
                          minLineLength=float(cfg.hough_min_length), maxLineGap=float(cfg.hough_max_gap))
    if raw is None:
        return StairDetection(False, "no lines", edges=keep)
    raw = raw.reshape(-1, 4).astype(np.float64)
    if cfg.min_jump > 0:  # the occlusion test, on the Hough segments (fewer lines to merge)
        raw = raw[line_jumps(inv, raw) >= cfg.min_jump]
    lines = merge_collinear(raw, cfg.merge_angle_deg, cfg.merge_distance, cfg.merge_gap)
    in_bin, _ = dominant_slope(lines, cfg.slope_bin_deg)
    cand = lines[in_bin]
    over = vertical_overlap_set(cand)
    selected = cand[over.mask]
    if len(selected) < cfg.min_lines:
        return StairDetection(False, f"fewer than {cfg.min_lines} vertically overlapping parallel lines "
                              f"(got {len(selected)})", lines=lines, selected=selected, edges=keep)
    window = over.window if cfg.extent == "overlap" else None
    pix, idx, z = line_edge_points(edges, d, valid, selected, cfg.edge_band, cfg.near_radius, window,
                                    cfg.min_jump / 2, cfg.max_depth)
    if len(np.unique(idx)) < cfg.min_lines:
        return StairDetection(False, f"fewer than {cfg.min_lines} lines with edge points",
                              lines=lines, selected=selected, edges=keep)
    k = intrinsics
    pts_cam = np.stack([(pix[:, 0] - k.cx) * z / k.fx, (pix[:, 1] - k.cy) * z / k.fy, z], 1)
    if cfg.snap_to_lines:
        pts_cam, kept = snap_to_lines(pts_cam, idx)
        pix, idx = pix[kept], idx[kept]
        if len(np.unique(idx)) < cfg.min_lines:
            return StairDetection(False, f"fewer than {cfg.min_lines} straight 3D edges",
                                  lines=lines, selected=selected, edges=keep)
    pts_cam, pix, idx, n, off, residual = _coplanar_lines(pts_cam, pix, idx, len(selected), cfg.min_lines,
                                                          cfg.max_plane_residual)
    cos_t = abs(float(n @ up_cam)) / max(float(np.linalg.norm(up_cam)), 1e-12)
    pitch = math.degrees(math.acos(min(1.0, cos_t)))
    pts = pts_cam if T_world_cam is None else transform_points(T_world_cam, pts_cam)
    n_world = n if T_world_cam is None else T_world_cam[:3, :3] @ n
    if n_world @ (up if T_world_cam is not None else up_cam) < 0:
        n_world = -n_world
    box = (int(pix[:, 0].min()), int(pix[:, 1].min()), int(pix[:, 0].max()) + 1, int(pix[:, 1].max()) + 1)
    det = StairDetection(True, "", pts, pts_cam, pix, idx, lines, selected, box, over.window, n_world, pitch, keep,
                         residual)
    if residual > cfg.max_plane_residual:
        det.accepted = False
        det.reason = f"edges not on one plane (a line {100 * residual:.1f} cm off > {100 * cfg.max_plane_residual:.1f} cm)"
    elif pitch > max_pitch_deg:
        det.accepted, det.reason = False, f"edge plane pitch {pitch:.1f} deg > {max_pitch_deg:.1f} deg"
    elif pitch < cfg.min_pitch_deg:
        det.accepted, det.reason = False, f"edge plane pitch {pitch:.1f} deg < {cfg.min_pitch_deg:.1f} deg"
    return det


class StairDetector:
    """Alg. 3.1 with the settings of a :class:`~aom_torch.config.Config` (a thin wrapper).

    Example:
        >>> from aom_torch.config import Config
        >>> det = StairDetector(Config())
        >>> det.max_pitch_deg
        40.0
    """

    def __init__(self, cfg: Config, keep_images: bool = False) -> None:
        self.cfg = cfg
        self.stairs = cfg.stairs
        self.max_pitch_deg = float(cfg.stairs.max_pitch_deg if cfg.stairs.max_pitch_deg is not None
                                   else cfg.robot.max_pitch_deg)
        self.up = up_vector(cfg.general.up_axis)
        self.keep_images = keep_images

    def __call__(self, frame: Frame) -> StairDetection:
        return detect_stair_edges(frame.depth, frame.intrinsics, frame.T_world_cam, self.stairs,
                                  self.max_pitch_deg, self.up, self.keep_images,
                                  source=frame.name or f"frame {frame.index}")

    def observe(self, frame: Frame) -> Optional[Observation]:
        """The frame's stairway observation (world edge points), or None.

        Frames without a pose give None: their points cannot be placed in the map.
        """
        if frame.T_world_cam is None:
            return None
        det = self(frame)
        return det.observation(frame.timestamp, frame.index) if det.accepted else None
