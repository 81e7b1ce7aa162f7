"""The parametric stairway model and its fit to aggregated edge points (Alg. 3.2, §3.2.2-3.2.3).

Model (§3.2.2): an inclined plane ``a x + b y + c z + d = 0`` through the step edges, inside a
ground-aligned box yawed to the plane (centroid ``B``, dimensions ``H, W, D``), the pitch ``P``
of the plane, and step height and depth ``h, d`` from the well-supported edge clusters.

Stages of :func:`fit_stairway` (Alg. 3.2 lines 5-14), in a frame whose z is the up axis:
    1. 1 cm voxel grid of the edge points (weighted: a voxel keeps how many points it holds);
    2. statistical outlier removal (Rusu et al.);
    3. RANSAC plane and removal of its outliers; pitch of the plane;
    4. yaw from the plane's horizontal normal; the ascent direction ``r``, the width
       direction ``t = z x r``;
    5. projection onto the cross-section (the vertical plane through the box centre along
       ``r``), Euclidean clusters there, clusters with more than ``cluster_support`` points;
    6. clusters sorted by height; height and depth differences of adjacent centres, averaged
       into ``h`` and ``d``;
    7. the box: from the first riser to the back of the top step (``num_steps * step_depth``,
       as DESIGN.md's example and :mod:`aom_torch.sim`) along ``r``, from the floor to the top
       nosing in height, across the step width.

Notes:
    * Missing steps (§3.2.1: the nosings below the sensor often give no depth edge): a gap
      between adjacent clusters that spans ``m`` steps counts as ``m`` steps (``m`` is the
      gap over the median gap, rounded), instead of as one tall step; clusters closer than
      half a step to the one below are dropped. Below the lowest cluster the box goes down by
      whole steps to ``floor_height`` when that is a whole number of steps away (within
      35 %), else by one step.
    * Clustering (line 11) runs on the 1 cm cells of the cross-section (weighted centroids),
      not on every point: a cluster is then a chain of cells closer than the tolerance, which
      differs from point-level single linkage by at most a cell diagonal.
    * Width: from the supported clusters' extents along ``t`` (each from the 1 % and 99 %
      quantiles of its points, voxel weights capped at their median, corrected for an even
      spread), the most extreme end on each side (:func:`_flight_width`): a step's extent
      can only fall short of the flight's sides (image border, occlusion, fewer views of the
      ends), and all steps of a straight flight share them. The extent is taken before
      statistical outlier removal, which shortens every line (its end points have neighbours
      on one side only): each plane point that lies on a cluster's cross-section counts. The
      dissertation takes the box of all points.
    * Uncertainty: the sample standard deviation of the per-step values (step heights and
      depths of adjacent clusters, the three most extreme step ends on each side for the
      width, and the pitch of each pair of adjacent clusters), i.e. the spread of the steps
      around the estimate; with the number of steps and of observations behind it.
    * Pitch: the plane's inclination (Alg. 3.2 line 7); ``pitch_source="steps"`` uses the
      line through the cluster centres instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Optional

import numpy as np

from aom_torch.config import StairsConfig
from aom_torch.core.errors import InputError
from aom_torch.mapping.objects import Box3D
from aom_torch.stairs.cloud import euclidean_clusters, ransac_plane, statistical_outliers, voxel_grid
from aom_torch.stairs.frames import to_z_up

__all__ = ["StairwayFit", "StepEdge", "fit_stairway", "flight_implausibility", "PARAMETER_NAMES"]

PARAMETER_NAMES = ("step_height", "step_depth", "width", "height", "depth", "pitch_deg", "num_steps")


@dataclass
class StepEdge:
    """One well-supported edge cluster: centre (world), end points (world), support."""

    centre: np.ndarray
    ends: np.ndarray
    support: float
    width: float


@dataclass
class StairwayFit:
    """Result of Alg. 3.2 on one aggregated edge cloud.

    Attributes:
        ok: a plane was found (box and pitch are meaningful).
        reason: what is missing when the step dimensions could not be estimated.
        parameters: the map.json parameters that could be estimated (see DESIGN.md).
        uncertainty: standard deviations of the parameters, plus ``steps`` and
            ``observations`` counts.
        box: the ground-aligned yawed box (world frame), or None.
        normal, offset: the plane ``normal . x = offset`` (world frame, normal up).
        steps: supported step edges, bottom first.
        inliers: ``(M, 3)`` world points kept after outlier removal and the plane fit.
        inlier_weights: ``(M,)``.
        rises: rise of each pair of adjacent step edges per step it spans (``dz / m``, bottom
            first; empty with fewer than 2 step edges).
        runs: the same for the horizontal run (``ds / m``).
    """

    ok: bool
    reason: str = ""
    parameters: dict[str, float] = field(default_factory=dict)
    uncertainty: dict[str, float] = field(default_factory=dict)
    box: Optional[Box3D] = None
    normal: np.ndarray = field(default_factory=lambda: np.zeros(3))
    offset: float = 0.0
    steps: list[StepEdge] = field(default_factory=list)
    inliers: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    inlier_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rises: np.ndarray = field(default_factory=lambda: np.zeros(0))
    runs: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def complete(self) -> bool:
        """Step height and depth were estimated."""
        return "step_height" in self.parameters


def _wquantile(x: np.ndarray, w: np.ndarray, q: np.ndarray) -> np.ndarray:
    order = np.argsort(x)
    xs, ws = x[order], w[order]
    cw = np.cumsum(ws)
    cw = (cw - 0.5 * ws) / cw[-1]
    return np.interp(q, cw, xs)


def _extent(x: np.ndarray, w: np.ndarray, q: float = 0.01) -> tuple[float, float]:
    """Ends of a segment from points spread evenly along it: the ``q`` and ``1 - q`` weighted
    quantiles, widened by ``q / (1 - 2 q)`` of their distance on each side (exact for an even
    spread, and robust to a few stray points beyond the ends)."""
    lo, hi = _wquantile(x, w, np.array([q, 1.0 - q]))
    pad = (hi - lo) * q / (1.0 - 2.0 * q)
    return float(lo - pad), float(hi + pad)


def _std(x: np.ndarray, w: Optional[np.ndarray] = None) -> float:
    x = np.asarray(x, dtype=np.float64)
    if len(x) < 2:
        return float("nan")
    if w is None:
        return float(np.std(x, ddof=1))
    w = np.asarray(w, dtype=np.float64)
    m = (w * x).sum() / w.sum()
    v = (w * (x - m) ** 2).sum() / w.sum() * len(x) / (len(x) - 1)
    return float(math.sqrt(v))


def fit_stairway(points: np.ndarray, weights: Optional[np.ndarray], cfg: StairsConfig,
                 up_axis: str = "z", floor_height: float = 0.0, observations: int = 0,
                 max_pitch_deg: float = 89.0, pitch_source: Literal["plane", "steps"] = "plane",
                 rng: Optional[np.random.Generator] = None, voxelized: bool = False) -> StairwayFit:
    """Alg. 3.2 lines 5-14 on an aggregated cloud of stair-edge points.

    Args:
        points: ``(N, 3)`` world edge points (all observations so far, or their voxel grid).
        weights: ``(N,)`` how many observed points each stands for (None: 1 each).
        cfg: the ``stairs`` section (voxel size, outlier removal, RANSAC, clustering).
        up_axis: world up axis (``general.up_axis``).
        floor_height: floor height along the up axis.
        observations: number of observations behind the points (reported only).
        max_pitch_deg: RANSAC scores only planes with a pitch in
            ``[cfg.min_pitch_deg, max_pitch_deg]``.
        pitch_source: ``"plane"`` (the dissertation) or ``"steps"``.
        rng: RANSAC sampler; default seeded with ``cfg.seed``.
        voxelized: ``points`` already are a voxel grid of ``cfg.voxel_size`` (skip line 5).
    Returns:
        a :class:`StairwayFit`; with ``ok`` False (and a reason) when there is no plane.

    Example:
        >>> from aom_torch.config import StairsConfig
        >>> x = np.linspace(-0.5, 0.5, 200)
        >>> pts = np.concatenate([np.stack([np.full_like(x, 0.25 * i), x, np.full_like(x, 0.18 * (i + 1))], 1)
        ...                       for i in range(5)])
        >>> fit = fit_stairway(pts, np.full(len(pts), 3.0), StairsConfig(cluster_support=100))
        >>> {k: round(fit.parameters[k], 3) for k in ("step_height", "step_depth", "num_steps")}
        {'step_height': 0.18, 'step_depth': 0.25, 'num_steps': 5}
        >>> abs(fit.parameters["width"] - 1.0) < 0.01
        True
    """
    pts_w = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    w = np.ones(len(pts_w)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if len(w) != len(pts_w):
        raise InputError(f"{len(pts_w)} points but {len(w)} weights")
    rng = np.random.default_rng(cfg.seed) if rng is None else rng
    R = to_z_up(up_axis)
    pts = pts_w @ R.T
    counts = {"observations": float(observations)}
    if len(pts) < 3:
        return StairwayFit(False, f"too few edge points ({len(pts)})", uncertainty=counts)
    # 1. voxel grid
    if not (voxelized and up_axis == "z"):
        pts, w, _ = voxel_grid(pts, cfg.voxel_size, w)
    all_pts, all_w = pts, w
    # 2. statistical outlier removal
    keep = statistical_outliers(pts, cfg.outlier_k, cfg.outlier_std)
    pts, w = pts[keep], w[keep]
    if len(pts) < 3:
        return StairwayFit(False, f"too few edge points after outlier removal ({len(pts)})", uncertainty=counts)
    # 3. RANSAC plane, its outliers removed
    up = np.array([0.0, 0.0, 1.0])
    try:
        plane = ransac_plane(pts, cfg.ransac_distance, cfg.ransac_iterations, rng, w, up,
                             (cfg.min_pitch_deg, max_pitch_deg))
    except InputError as exc:
        return StairwayFit(False, str(exc), uncertainty=counts)
    pts, w = pts[plane.inliers], w[plane.inliers]
    n = plane.normal
    horiz = math.hypot(n[0], n[1])
    if len(pts) < 3 or horiz < 1e-6:
        return StairwayFit(False, "no inclined edge plane", uncertainty=counts)
    plane_pitch = math.degrees(math.acos(min(1.0, abs(n[2]))))
    # 4. yaw: the plane rises along -(a, b)
    r = -np.array([n[0], n[1], 0.0]) / horiz
    t_dir = np.cross(up, r)
    yaw = math.atan2(r[1], r[0])
    s = pts @ r
    t = pts @ t_dir
    z = pts[:, 2]
    # 5. cross-section (s, z) and its Euclidean clusters (on its cells of the voxel size: the
    #    points of one edge project onto a blob a few cm wide, millions of pairs otherwise)
    lab = _cross_section_clusters(s, z, w, cfg.voxel_size, cfg.cluster_tolerance)
    nlab = int(lab.max()) + 1
    support = np.bincount(lab, weights=w, minlength=nlab)
    good = np.flatnonzero(support > cfg.cluster_support)
    cs = np.bincount(lab, weights=w * s, minlength=nlab) / np.maximum(support, 1e-12)
    cz = np.bincount(lab, weights=w * z, minlength=nlab) / np.maximum(support, 1e-12)
    good = good[np.argsort(cz[good])]
    # 6. adjacent clusters -> steps (gaps of several steps counted as such)
    if len(good) >= 2:
        dz_all = np.diff(cz[good])
        base = float(np.median(dz_all[dz_all > 0])) if np.any(dz_all > 0) else 0.0
        kept = [good[0]]
        for g in good[1:]:
            if base > 0 and cz[g] - cz[kept[-1]] < 0.5 * base:
                if support[g] > support[kept[-1]]:
                    kept[-1] = g
                continue
            kept.append(g)
        good = np.asarray(kept)
    # extents along the edges: the plane's points before outlier removal (which eats the ends
    # of every line: they have neighbours on one side only) that lie on a cluster's cross-section
    on_plane = np.abs(all_pts @ n - plane.offset) <= cfg.ransac_distance
    ext_pts, ext_w = all_pts[on_plane], all_w[on_plane]
    ext_lab = _nearest_label(np.stack([s, z], 1), lab, np.stack([ext_pts @ r, ext_pts[:, 2]], 1),
                             cfg.cluster_tolerance)
    ext_t = ext_pts @ t_dir
    widths, t_mid, ends_t = [], [], []
    for g in good:
        m = ext_lab == g
        # voxel weights capped at their median: the middle of a flight is seen in many more
        # views than its ends, and the ends of a line must not vanish into a weighted quantile
        lo, hi = _extent(ext_t[m], np.minimum(ext_w[m], np.median(ext_w[m])))
        widths.append(hi - lo)
        t_mid.append((lo + hi) / 2)
        ends_t.append((lo, hi))
    params: dict[str, float] = {"pitch_deg": plane_pitch}
    unc: dict[str, float] = {}
    reason = ""
    s_lo, s_hi = float(s.min()), float(s.max())
    z_lo, z_hi = float(z.min()), float(z.max())
    t_lo, t_hi = _extent(t, w)
    per_h = per_d = np.zeros(0)
    if len(good) >= 2:
        dz = np.diff(cz[good])
        ds = np.diff(cs[good])
        k = np.maximum(1, np.rint(dz / float(np.median(dz)))).astype(np.float64)
        h = float(dz.sum() / k.sum())
        d = float(ds.sum() / k.sum())
        per_h, per_d = dz / k, ds / k
        width, width_sd, t_c = _flight_width(np.asarray(ends_t))
        params.update(step_height=h, step_depth=d, width=width)
        unc.update(step_height=_std(per_h, k), step_depth=_std(per_d, k), width=width_sd)
        unc["pitch_deg"] = _std(np.degrees(np.arctan2(per_h, per_d)), k)
        if pitch_source == "steps" or not math.isfinite(plane_pitch):
            params["pitch_deg"] = math.degrees(math.atan2(h, d))
        # 7. box: first riser .. last nosing, floor .. top nosing
        z_top, s_top = float(cz[good[-1]]), float(cs[good[-1]])
        z_low, s_low = float(cz[good[0]]), float(cs[good[0]])
        below = (z_low - floor_height) / h
        n_below = int(round(below))
        if n_below >= 1 and abs(below - n_below) <= 0.35:
            steps_below = n_below
        else:
            steps_below = 1
        z_lo, z_hi = z_low - steps_below * h, z_top
        s_lo, s_hi = s_low - (steps_below - 1) * d, s_top + d
        t_lo, t_hi = t_c - width / 2, t_c + width / 2
        params["num_steps"] = int(round((z_hi - z_lo) / h))
        unc["height"] = unc["step_height"] * math.sqrt(params["num_steps"])
        unc["depth"] = unc["step_depth"] * math.sqrt(params["num_steps"])
    else:
        reason = f"fewer than 2 step edges with more than {cfg.cluster_support} points (got {len(good)})"
        params["width"] = t_hi - t_lo
    params["height"] = z_hi - z_lo
    params["depth"] = s_hi - s_lo
    centre_local = r * (s_lo + s_hi) / 2 + t_dir * (t_lo + t_hi) / 2 + up * (z_lo + z_hi) / 2
    size = np.array([max(s_hi - s_lo, 0.0), max(t_hi - t_lo, 0.0), max(z_hi - z_lo, 0.0)])
    # back to the world frame (R is a rotation taking up to +z)
    centre = R.T @ centre_local
    box = Box3D(centre, size, yaw if up_axis == "z" else _world_yaw(R, r))
    steps = []
    for g, wd, (lo, hi) in zip(good, widths, ends_t):
        c_local = r * cs[g] + t_dir * (t_lo + t_hi) / 2 + up * cz[g]
        e_local = np.stack([r * cs[g] + t_dir * lo + up * cz[g], r * cs[g] + t_dir * hi + up * cz[g]])
        steps.append(StepEdge(R.T @ c_local, e_local @ R, float(support[g]), float(wd)))
    unc["steps"] = float(len(good))
    unc.update(counts)
    return StairwayFit(True, reason, params, unc, box, R.T @ n, float(plane.offset), steps, pts @ R, w,
                       np.asarray(per_h, dtype=np.float64), np.asarray(per_d, dtype=np.float64))


def flight_implausibility(fit: StairwayFit, min_steps: int = 3, riser_tolerance: float = 0.25) -> str:
    """Why a fit is not (yet) a physically plausible flight of stairs; ``""`` when it is.

    A stairway model is confirmed (``modeled``, exported) only when the aggregate of its
    detections shows what Alg. 3.1 demands of each single detection, and what a flight is:

    * the step dimensions were estimated (at least two well-supported edge clusters, §3.2.3);
    * at least ``min_steps`` well-supported step edges (Alg. 3.1 l. 9 rejects a frame with
      fewer than 3 lines, "enforce multiple steps"; ``stairs.min_lines``). Each detection of a
      real flight adds its nosings to the same clusters, so they pile up into as many clusters
      as there are steps in view; the lines of false detections on furniture (a desk edge, what
      stands on it) fall at different places from view to view and leave one or two clusters;
    * even risers: every pair of adjacent edges rises by the mean step height ``h`` per step
      it spans, within ``riser_tolerance * h`` (building codes hold the risers of a flight to
      about 1 cm of each other; the tolerance leaves room for drift and cluster centroids:
      the per-step spread in the Table 3.1 replicas is 0.1-0.6 cm).

    >>> from aom_torch.config import StairsConfig
    >>> x = np.linspace(-0.5, 0.5, 200)
    >>> def flight(heights):
    ...     pts = np.concatenate([np.stack([np.full_like(x, 0.25 * i), x, np.full_like(x, z)], 1)
    ...                           for i, z in enumerate(heights)])
    ...     return fit_stairway(pts, np.full(len(pts), 3.0), StairsConfig(cluster_support=100))
    >>> flight_implausibility(flight([0.18, 0.36, 0.54, 0.72]))
    ''
    >>> flight_implausibility(flight([0.18, 0.36]))
    '2 supported step edges, a flight needs 3'
    >>> flight_implausibility(flight([0.18, 0.36, 0.46, 0.64]))
    'uneven risers: 0.10 m against a mean step height of 0.153 m'
    """
    if not fit.ok or not fit.complete:
        return fit.reason or "no step dimensions"
    if len(fit.steps) < min_steps:
        return f"{len(fit.steps)} supported step edges, a flight needs {min_steps}"
    h = float(fit.parameters["step_height"])
    if h <= 0 or len(fit.rises) == 0:
        return "no rise between the step edges"
    worst = int(np.argmax(np.abs(fit.rises - h)))
    if abs(fit.rises[worst] - h) > riser_tolerance * h:
        return f"uneven risers: {fit.rises[worst]:.2f} m against a mean step height of {h:.3f} m"
    return ""


def _flight_width(ends: np.ndarray, spread: int = 3) -> tuple[float, float, float]:
    """Width of a straight flight from the extents ``(K, 2)`` of its step edges along ``t``.

    All steps of a straight flight end at the same two side planes, while each step's extent
    can only fall short of them (the ends leave the image, are occluded by the steps or a
    railing, or are seen in fewer views): each side is the most extreme end over the steps.
    The standard deviation is that of the ``spread`` most extreme ends on each side, summed
    in quadrature (how well the steps that define the width agree).

    Returns:
        width, its standard deviation (NaN with one step) and the centre along ``t``.

    >>> w, sd, c = _flight_width(np.array([[-0.5, 0.3], [-0.45, 0.5], [-0.2, 0.49]]))
    >>> round(w, 3), round(c, 3)
    (1.0, 0.0)
    """
    lo, hi = float(ends[:, 0].min()), float(ends[:, 1].max())
    k = min(spread, len(ends))
    s_lo = _std(np.sort(ends[:, 0])[:k])
    s_hi = _std(np.sort(ends[:, 1])[-k:])
    return hi - lo, float(math.hypot(s_lo, s_hi)) if k >= 2 else float("nan"), (lo + hi) / 2


def _cross_section_clusters(s: np.ndarray, z: np.ndarray, w: np.ndarray, cell: float, tol: float) -> np.ndarray:
    """Euclidean clusters of the cross-section points, computed on the weighted centroids of
    their ``cell``-sized grid cells (each point takes its cell's label)."""
    sz = np.stack([s, z], 1)
    cells = np.floor((sz - sz.min(0)) / cell).astype(np.int64)
    key = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
    _, inv = np.unique(key, return_inverse=True)
    inv = inv.reshape(-1)
    m = int(inv.max()) + 1
    ww = np.bincount(inv, weights=w, minlength=m)
    ww = np.where(ww > 0, ww, 1.0)
    cen = np.stack([np.bincount(inv, weights=w * sz[:, i], minlength=m) / ww for i in range(2)], 1)
    return euclidean_clusters(cen, tol)[inv]


def _nearest_label(ref: np.ndarray, ref_lab: np.ndarray, query: np.ndarray, tol: float) -> np.ndarray:
    """Label of the nearest reference point within ``tol`` (-1 if none)."""
    from scipy.spatial import cKDTree

    d, i = cKDTree(ref).query(query, k=1, distance_upper_bound=tol)
    out = np.full(len(query), -1, dtype=np.int64)
    ok = np.isfinite(d)
    out[ok] = ref_lab[i[ok]]
    return out


def _world_yaw(R: np.ndarray, r_local: np.ndarray) -> float:
    """Yaw of the ascent direction for a non-z up axis: angle in the world's horizontal plane,
    measured as in the z-up frame (the box is stored in that convention)."""
    return math.atan2(r_local[1], r_local[0])
