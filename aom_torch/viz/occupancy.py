"""A 2D occupancy grid from depth images and camera poses, and its ROS ``map_server`` files.

The dissertation's maps (Fig. 5.6) put the objects on the robot's occupancy grid; here the grid
is built from the same RGB-D stream that the objects come from:

    1. every ``pixel_stride``-th pixel of each ``frame_stride``-th frame is lifted to world
       points (its depth and camera-to-world pose);
    2. points are split by their height above the floor (along ``up_axis``): from
       ``min_height`` to ``max_height`` (the robot's height) they are obstacles, below
       ``min_height`` floor, above ``max_height`` ignored (the robot passes under them);
    3. rays: in ``mode="scan"`` (default) the points make a virtual laser scan (as ROS
       ``pointcloud_to_laserscan``): per direction on the map plane (bins of
       ``resolution / max_range`` radians) the nearest obstacle point, or the farthest floor
       point where there is no obstacle; in ``mode="rays"`` every point is a ray. A ray from
       the camera's cell to its end's cell (Bresenham's line, vectorised over all rays of a
       frame) counts a *miss* in every cell it crosses, and at its end a *hit* for an obstacle
       or a miss for the floor;
    4. a cell is occupied when it has at least ``min_hits`` hits and at least
       ``occupied_ratio`` of its rays end there, free when it was crossed otherwise, unknown
       when no ray reached it.

:func:`write_map_server` saves the grid as ROS ``map_server`` / ``map_saver`` files: an 8-bit
binary PGM (P5; 254 free, 0 occupied, 205 unknown; the first image row is the *top* of the map,
the largest y) and a YAML with ``image``, ``resolution``, ``origin`` (the lower-left pixel),
``negate``, ``occupied_thresh`` and ``free_thresh``.

Notes:
    The dissertation's robot built its grid from a laser scanner with gmapping; a depth camera
    with known poses and a virtual scan gives the same kind of picture without a SLAM stage.
    With ``mode="rays"`` a ray is not cut short by an obstacle cell it crosses (the wall seen
    over a sofa clears the sofa's cells on the 2D map, though the ray passed above it); the
    scan stops every direction at its nearest obstacle, as a laser does.

Example:
    >>> import numpy as np
    >>> g = OccupancyGrid(np.array([[3, 0], [0, 0]]), np.array([[1, 4], [0, 0]]), 0.05, (0.0, 0.0))
    >>> g.trinary().tolist()
    [[100, 0], [-1, -1]]
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, NamedTuple, Optional, Union

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.geometry import backproject, transform_points
from aom_torch.core.types import Frame

__all__ = ["OccupancyConfig", "OccupancyGrid", "bresenham", "occupancy_from_frames",
           "occupancy_from_sequence", "DepthView", "write_map_server", "read_map_server", "plane_axes", "grid_summary", "virtual_scan"]

FREE_PIXEL, OCCUPIED_PIXEL, UNKNOWN_PIXEL = 254, 0, 205
"""Pixel values of ROS ``map_saver`` (trinary)."""


@dataclass
class OccupancyConfig:
    """Settings of :func:`occupancy_from_frames`."""

    resolution: float = 0.05
    """Cell size, metres."""
    min_height: float = 0.08
    """Points lower than this above the floor are floor (free), metres (clears depth noise on the floor)."""
    max_height: float = 1.0
    """Points higher than this above the floor are ignored (the robot's height), metres."""
    max_range: float = 5.0
    """Points farther from the camera are ignored, metres (Kinect depth noise grows with range squared)."""
    pixel_stride: int = 4
    """Every n-th pixel along both image axes."""
    frame_stride: int = 1
    """Every n-th frame."""
    min_hits: int = 2
    """Rays that must end in a cell for it to be occupied."""
    occupied_ratio: float = 0.3
    """Fraction of a cell's rays that must end there for it to be occupied."""
    mode: str = "scan"
    """scan: one ray per direction, to the nearest obstacle (a virtual laser scan, as the laser grid of the dissertation's robot); rays: a ray to every point (a ray passing over a low obstacle clears it)."""
    up_axis: str = "z"
    """World axis that points up: x, y, z, -x, -y or -z (``general.up_axis``)."""
    floor_height: float = 0.0
    """Floor position along the up axis, metres (``general.floor_height``)."""

    def __post_init__(self) -> None:
        if not (self.resolution > 0 and math.isfinite(self.resolution)):
            raise InputError(f"occupancy resolution must be > 0, got {self.resolution!r}")
        if not self.max_height > self.min_height:
            raise InputError(f"occupancy max_height ({self.max_height}) must exceed min_height ({self.min_height})")
        if not self.max_range > 0:
            raise InputError(f"occupancy max_range must be > 0, got {self.max_range!r}")
        if int(self.pixel_stride) < 1 or int(self.frame_stride) < 1 or int(self.min_hits) < 1:
            raise InputError("occupancy pixel_stride, frame_stride and min_hits must be >= 1")
        if not 0 <= self.occupied_ratio <= 1:
            raise InputError(f"occupancy occupied_ratio must lie in [0, 1], got {self.occupied_ratio!r}")
        if self.mode not in ("scan", "rays"):
            raise InputError(f"occupancy mode must be 'scan' or 'rays', got {self.mode!r}")
        plane_axes(self.up_axis)


def plane_axes(up_axis: str) -> tuple[int, int, int, float]:
    """``(u, v, up, sign)``: the world axes of the map's x and y, the up axis and its sign.

    The map is seen from above, right-handed: for ``z`` it is (x, y), for ``y`` (z, x), for
    ``x`` (y, z); a negative up axis swaps the two.

    >>> plane_axes("z"), plane_axes("-y")
    ((0, 1, 2, 1.0), (0, 2, 1, -1.0))
    """
    name = str(up_axis).strip()
    sign = -1.0 if name.startswith("-") else 1.0
    axis = name.lstrip("+-")
    if axis not in ("x", "y", "z"):
        raise InputError(f"up axis must be one of x, y, z, -x, -y, -z, got {up_axis!r}")
    a = "xyz".index(axis)
    u, v = (a + 1) % 3, (a + 2) % 3
    if sign < 0:
        u, v = v, u
    return u, v, a, sign


@dataclass
class OccupancyGrid:
    """Ray counts of a 2D grid seen from above.

    Attributes:
        hits: ``(H, W)`` rays that ended on an obstacle in the cell; row ``i`` is the map's
            y = ``origin[1] + i * resolution`` (row 0 at the bottom, as ROS OccupancyGrid data).
        misses: ``(H, W)`` rays that crossed the cell (or ended on the floor in it).
        resolution: cell size, metres.
        origin: world (map x, map y) of the lower-left corner of cell (0, 0).
        min_hits, occupied_ratio: the occupied rule (see :class:`OccupancyConfig`).
        trajectory: ``(T, 2)`` map-plane camera positions, for drawing.
    """

    hits: np.ndarray
    misses: np.ndarray
    resolution: float
    origin: tuple[float, float]
    min_hits: int = 2
    occupied_ratio: float = 0.3
    trajectory: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        self.hits = np.asarray(self.hits, dtype=np.int64)
        self.misses = np.asarray(self.misses, dtype=np.int64)
        if self.hits.ndim != 2 or self.hits.shape != self.misses.shape:
            raise InputError(f"occupancy hits and misses must be equal (H, W) arrays, got {self.hits.shape} "
                             f"and {self.misses.shape}")
        self.origin = (float(self.origin[0]), float(self.origin[1]))

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.hits.shape[0]), int(self.hits.shape[1]))

    def occupied(self) -> np.ndarray:
        """``(H, W)`` bool: enough rays ended in the cell."""
        n = self.hits + self.misses
        return (self.hits >= self.min_hits) & (self.hits >= self.occupied_ratio * np.maximum(n, 1))

    def known(self) -> np.ndarray:
        """``(H, W)`` bool: some ray reached the cell."""
        return (self.hits + self.misses) > 0

    def trinary(self) -> np.ndarray:
        """``(H, W)`` int8 as ROS OccupancyGrid data: 100 occupied, 0 free, -1 unknown."""
        out = np.full(self.shape, -1, dtype=np.int8)
        out[self.known()] = 0
        out[self.occupied()] = 100
        return out

    def extent(self) -> tuple[float, float, float, float]:
        """``(x0, x1, y0, y1)`` of the grid in metres (matplotlib ``imshow(..., origin="lower")``)."""
        h, w = self.shape
        x0, y0 = self.origin
        return (x0, x0 + w * self.resolution, y0, y0 + h * self.resolution)

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """``(N, 2)`` integer (col, row) of map-plane points ``(N, 2)``."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.floor((p - np.asarray(self.origin)) / self.resolution).astype(np.int64)

    def cell_centers(self) -> tuple[np.ndarray, np.ndarray]:
        """``(H, W)`` map x and y of every cell centre."""
        h, w = self.shape
        xs = self.origin[0] + (np.arange(w) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(h) + 0.5) * self.resolution
        return np.meshgrid(xs, ys)

    def cropped(self, margin_cells: int = 4) -> "OccupancyGrid":
        """The grid cut to its known cells plus a margin."""
        known = self.known()
        if not known.any():
            return self
        rows, cols = np.flatnonzero(known.any(axis=1)), np.flatnonzero(known.any(axis=0))
        r0, r1 = max(rows[0] - margin_cells, 0), min(rows[-1] + 1 + margin_cells, self.shape[0])
        c0, c1 = max(cols[0] - margin_cells, 0), min(cols[-1] + 1 + margin_cells, self.shape[1])
        return OccupancyGrid(self.hits[r0:r1, c0:c1].copy(), self.misses[r0:r1, c0:c1].copy(), self.resolution,
                             (self.origin[0] + c0 * self.resolution, self.origin[1] + r0 * self.resolution),
                             self.min_hits, self.occupied_ratio, self.trajectory)


def bresenham(start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cells of Bresenham's lines from ``start`` to ``end``, for many lines at once.

    Along the major axis every cell is visited; the minor coordinate of step ``k`` of a line of
    ``n`` steps and minor extent ``m`` is ``round(k m / n)`` with halves rounded towards the
    start, which is what the integer-error form of Bresenham's algorithm draws (its error term
    only steps when it exceeds half a cell).

    Args:
        start: ``(N, 2)`` integer cells.
        end: ``(N, 2)`` integer cells.
    Returns:
        cells ``(M, 2)``, the line each belongs to ``(M,)`` and whether it is the line's last
        cell ``(M,)``; the cells of a line are in order from start to end, lines in input order.

    >>> c, i, last = bresenham(np.array([[0, 0]]), np.array([[4, 2]]))
    >>> c.tolist(), last.tolist()
    ([[0, 0], [1, 0], [2, 1], [3, 1], [4, 2]], [False, False, False, False, True])
    """
    s = np.asarray(start, dtype=np.int64).reshape(-1, 2)
    e = np.asarray(end, dtype=np.int64).reshape(-1, 2)
    if s.shape != e.shape:
        raise InputError(f"bresenham: start {s.shape} and end {e.shape} must have the same shape")
    if len(s) == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64), np.zeros(0, bool)
    d = e - s
    ad = np.abs(d)
    n = ad.max(axis=1)                                  # steps of each line
    major = (ad[:, 1] > ad[:, 0]).astype(np.int64)      # 0: x-major, 1: y-major
    idx = np.repeat(np.arange(len(s)), n + 1)
    first = np.cumsum(n + 1) - (n + 1)
    k = np.arange(len(idx)) - first[idx]                # step number within its line
    nn = np.maximum(n[idx], 1)
    rows = np.arange(len(idx))
    mj = major[idx]
    dm = d[idx, mj]                                     # signed major extent
    dn = d[idx, 1 - mj]                                 # signed minor extent
    off_major = np.sign(dm) * k
    off_minor = np.sign(dn) * ((2 * k * np.abs(dn) + nn - 1) // (2 * nn))
    cells = np.empty((len(idx), 2), dtype=np.int64)
    cells[rows, mj] = s[idx, mj] + off_major
    cells[rows, 1 - mj] = s[idx, 1 - mj] + off_minor
    return cells, idx, k == n[idx]


class _Accumulator:
    """Hit and miss counts on a dense grid that grows to fit every cell it is given."""

    def __init__(self, resolution: float) -> None:
        self.res = resolution
        self.lo = np.zeros(2, np.int64)   # absolute cell index of array element [0, 0] (col, row)
        self.hits = np.zeros((0, 0), np.int64)
        self.misses = np.zeros((0, 0), np.int64)

    def _fit(self, cells: np.ndarray) -> None:
        lo, hi = cells.min(axis=0), cells.max(axis=0) + 1
        if self.hits.size:
            cur_hi = self.lo + np.array([self.hits.shape[1], self.hits.shape[0]])
            if np.all(lo >= self.lo) and np.all(hi <= cur_hi):
                return
            new_lo, new_hi = np.minimum(lo - 16, self.lo), np.maximum(hi + 16, cur_hi)
        else:
            new_lo, new_hi = lo - 16, hi + 16
        w, h = new_hi - new_lo
        hits, misses = np.zeros((h, w), np.int64), np.zeros((h, w), np.int64)
        if self.hits.size:
            c0, r0 = self.lo - new_lo
            hh, ww = self.hits.shape
            hits[r0:r0 + hh, c0:c0 + ww] = self.hits
            misses[r0:r0 + hh, c0:c0 + ww] = self.misses
        self.lo, self.hits, self.misses = new_lo, hits, misses

    def add(self, cells: np.ndarray, hit: np.ndarray, count: np.ndarray) -> None:
        """Count ``count`` rays in each of ``cells`` ``(M, 2)``: hits where ``hit``, else misses."""
        if not len(cells):
            return
        self._fit(cells)
        rel = cells - self.lo
        flat = rel[:, 1] * self.hits.shape[1] + rel[:, 0]
        size = self.hits.size
        self.hits += np.bincount(flat[hit], count[hit], minlength=size).astype(np.int64).reshape(self.hits.shape)
        self.misses += np.bincount(flat[~hit], count[~hit], minlength=size).astype(np.int64).reshape(self.hits.shape)


class DepthView(NamedTuple):
    """What the grid needs of a frame: ``depth`` ``(H, W)`` metres, ``K`` ``(3, 3)``, ``T_world_cam`` ``(4, 4)``."""

    depth: np.ndarray
    K: np.ndarray
    T_world_cam: Optional[np.ndarray]


def _frame_rays(frame: Union[Frame, DepthView], cfg: OccupancyConfig) -> Optional[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Camera position ``(2,)``, ray end points ``(N, 2)`` on the map plane and obstacle flags ``(N,)``."""
    if frame.T_world_cam is None:
        return None
    u, v, a, sign = plane_axes(cfg.up_axis)
    stride = int(cfg.pixel_stride)
    mask = np.zeros(frame.depth.shape, dtype=bool)
    mask[::stride, ::stride] = True
    K = frame.K if isinstance(frame, DepthView) else frame.intrinsics.K
    pts_cam, _ = backproject(frame.depth, K, mask)
    cam = frame.T_world_cam[:3, 3]
    if len(pts_cam) == 0:
        return cam[[u, v]], np.zeros((0, 2)), np.zeros(0, bool)
    pts_cam = pts_cam[np.linalg.norm(pts_cam, axis=1) <= cfg.max_range]
    pts = transform_points(frame.T_world_cam, pts_cam)
    height = sign * pts[:, a] - cfg.floor_height
    keep = height <= cfg.max_height
    c2, ends, obstacle = cam[[u, v]], pts[keep][:, [u, v]], height[keep] >= cfg.min_height
    if cfg.mode == "scan":
        ends, obstacle = virtual_scan(c2, ends, obstacle, cfg.resolution / cfg.max_range)
    return c2, ends, obstacle


def virtual_scan(cam: np.ndarray, ends: np.ndarray, obstacle: np.ndarray, angle_step: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The rays of a laser scan made from one frame's points (as ``pointcloud_to_laserscan``).

    The map-plane directions from ``cam`` ``(2,)`` are binned by ``angle_step`` radians; in a
    bin with obstacle points the nearest one is its ray's end, in a bin with floor points only
    the farthest one. Returns the ends ``(M, 2)`` and their obstacle flags ``(M,)``.

    >>> e, o = virtual_scan(np.zeros(2), np.array([[2.0, 0], [1.0, 0], [3.0, 0], [0, 1.5]]),
    ...                     np.array([True, True, False, False]), 0.01)
    >>> e.tolist(), o.tolist()
    ([[1.0, 0.0], [0.0, 1.5]], [True, False])
    """
    if not len(ends):
        return ends, obstacle
    rel = ends - cam
    rng = np.hypot(rel[:, 0], rel[:, 1])
    b = np.floor((np.arctan2(rel[:, 1], rel[:, 0]) + math.pi) / angle_step).astype(np.int64)
    # obstacles: nearest first; floor: farthest first; obstacles before floor in every bin
    order = np.lexsort((np.where(obstacle, rng, -rng), ~obstacle, b))
    first = np.ones(len(order), dtype=bool)
    first[1:] = b[order][1:] != b[order][:-1]
    pick = order[first]
    return ends[pick], obstacle[pick]


def occupancy_from_frames(frames: Iterable[Union[Frame, DepthView]], cfg: Optional[OccupancyConfig] = None,
                          progress: bool = False, total: Optional[int] = None) -> OccupancyGrid:
    """Occupancy grid of a stream of posed depth frames (stages in the module docstring).

    Args:
        frames: :class:`~aom_torch.core.types.Frame` s or :class:`DepthView` s (frames without a
            pose are skipped).
        cfg: settings (default :class:`OccupancyConfig`).
        progress: show a progress bar.
        total: number of frames, for the bar.
    Returns:
        The grid, cropped to its known cells plus a margin.
    """
    from tqdm import tqdm

    cfg = cfg or OccupancyConfig()
    acc = _Accumulator(cfg.resolution)
    traj = []
    for i, frame in enumerate(tqdm(frames, total=total, desc="occupancy", unit="frame", disable=not progress,
                                   leave=False)):
        if i % int(cfg.frame_stride):
            continue
        rays = _frame_rays(frame, cfg)
        if rays is None:
            continue
        cam, ends, obstacle = rays
        traj.append(cam)
        c = np.floor(cam / cfg.resolution).astype(np.int64)
        acc.add(c[None], np.zeros(1, bool), np.zeros(1, np.int64))     # the grid covers the camera
        if not len(ends):
            continue
        e = np.floor(ends / cfg.resolution).astype(np.int64)
        # rays of one frame that end in the same cell (with the same kind of end) draw the
        # same line: trace each once and count it as many times
        lo = e.min(axis=0)
        span = e.max(axis=0) - lo + 1
        key = ((e[:, 0] - lo[0]) * span[1] + (e[:, 1] - lo[1])) * 2 + obstacle
        key, count = np.unique(key, return_counts=True)
        ends_u = np.column_stack([lo[0] + (key // 2) // span[1], lo[1] + (key // 2) % span[1]])
        cells, ray, last = bresenham(np.broadcast_to(c, ends_u.shape), ends_u)
        acc.add(cells, last & (key[ray] % 2 == 1), count[ray])
    if not traj:
        raise InputError("no frame with a camera pose: cannot build an occupancy grid")
    grid = OccupancyGrid(acc.hits, acc.misses, cfg.resolution,
                         (float(acc.lo[0] * cfg.resolution), float(acc.lo[1] * cfg.resolution)),
                         int(cfg.min_hits), float(cfg.occupied_ratio), np.asarray(traj).reshape(-1, 2))
    return grid.cropped()


def occupancy_from_sequence(seq_dir: PathLike, cfg: Optional[OccupancyConfig] = None, depth_scale: float = 5000.0,
                            max_dt: float = 0.02, progress: bool = False,
                            poses_file: Optional[PathLike] = None) -> OccupancyGrid:
    """:func:`occupancy_from_frames` of a TUM sequence folder: its ``groundtruth.txt`` poses, or
    those of ``poses_file`` (TUM trajectory, e.g. the odometry of ``aom map``; the pose nearest
    in time within ``max_dt``)."""
    from aom_torch.io.tum import TumSequence

    from aom_torch.core.geometry import pose_from_tum
    from aom_torch.io.images import read_depth

    seq = TumSequence(seq_dir, depth_scale=depth_scale, max_dt=max_dt)
    cfg = cfg or OccupancyConfig()
    stride = int(cfg.frame_stride)

    track = None
    if poses_file is not None:
        from aom_torch.io.tum import read_groundtruth

        track = read_groundtruth(poses_file)

    def pose(info) -> Optional[np.ndarray]:
        if track is None:
            return None if info.pose is None else pose_from_tum(info.pose)
        if not len(track.timestamps):
            return None
        j = int(np.argmin(np.abs(track.timestamps - info.timestamp)))
        return pose_from_tum(track.poses[j]) if abs(track.timestamps[j] - info.timestamp) <= max_dt else None

    def view(i: int) -> DepthView:          # the depth image only: the colour is not needed
        info = seq.frame_info(i)
        depth = read_depth(seq.path / info.depth.filename, depth_scale)
        K = seq.intrinsics_for(depth.shape[1], depth.shape[0]).K
        return DepthView(depth, K, pose(info))

    frames = (view(i) for i in range(0, len(seq), stride))
    one = OccupancyConfig(**{**cfg.__dict__, "frame_stride": 1})
    return occupancy_from_frames(frames, one, progress, total=(len(seq) + stride - 1) // stride)


# ---------------------------------------------------------------------- ROS map_server files

def write_map_server(grid: OccupancyGrid, out_stem: PathLike, occupied_thresh: float = 0.65,
                     free_thresh: float = 0.196) -> tuple[Path, Path]:
    """Write ``out_stem.pgm`` (P5) and ``out_stem.yaml`` as ROS ``map_saver`` does.

    Pixels: 254 free, 0 occupied, 205 unknown (read back by ``map_server`` in its default
    trinary mode with ``negate: 0``: ``p = (255 - value) / 255``, occupied when
    ``p > occupied_thresh``, free when ``p < free_thresh``). The top image row is the largest y;
    ``origin`` is the lower-left corner of the lower-left pixel. Both files are written to a
    temporary name first and renamed.

    Returns:
        The paths of the PGM and the YAML.
    """
    stem = Path(out_stem)
    if stem.suffix in (".pgm", ".yaml"):
        stem = stem.with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    pgm, yml = stem.with_name(stem.name + ".pgm"), stem.with_name(stem.name + ".yaml")
    tri = grid.trinary()
    img = np.full(tri.shape, UNKNOWN_PIXEL, dtype=np.uint8)
    img[tri == 0] = FREE_PIXEL
    img[tri == 100] = OCCUPIED_PIXEL
    img = img[::-1]                                  # image row 0 = top of the map
    h, w = img.shape
    header = f"P5\n# CREATOR: aom_torch {grid.resolution:.3f} m/pix\n{w} {h}\n255\n".encode("ascii")
    _atomic_write(pgm, header + np.ascontiguousarray(img).tobytes())
    text = (f"image: {pgm.name}\n"
            f"resolution: {grid.resolution:.6f}\n"
            f"origin: [{grid.origin[0]:.6f}, {grid.origin[1]:.6f}, 0.000000]\n"
            f"negate: 0\n"
            f"occupied_thresh: {occupied_thresh}\n"
            f"free_thresh: {free_thresh}\n"
            f"mode: trinary\n")
    _atomic_write(yml, text.encode("ascii"))
    return pgm, yml


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def read_map_server(yaml_path: PathLike) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """Read a ``map_server`` YAML and its P5 PGM as ``map_server`` does (trinary mode).

    Returns:
        ``(H, W)`` int8 OccupancyGrid data (100, 0, -1; row 0 at the bottom), the resolution and
        the origin ``(x, y, yaw)``.
    """
    import yaml

    yp = Path(yaml_path)
    try:
        doc = yaml.safe_load(yp.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read map YAML ({exc.__class__.__name__})", yp) from None
    required = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
    if not isinstance(doc, dict) or any(k not in doc for k in required):
        raise InputError(f"map YAML needs the keys {', '.join(required)}", yp)
    img = _read_pgm(yp.parent / str(doc["image"]))
    p = img.astype(np.float64) / 255.0 if int(doc["negate"]) else (255.0 - img) / 255.0
    out = np.full(img.shape, -1, dtype=np.int8)
    out[p > float(doc["occupied_thresh"])] = 100
    out[p < float(doc["free_thresh"])] = 0
    origin = tuple(float(v) for v in doc["origin"])
    if len(origin) != 3:
        raise InputError(f"map origin must be [x, y, yaw], got {doc['origin']!r}", yp)
    return out[::-1].copy(), float(doc["resolution"]), origin  # type: ignore[return-value]


def _read_pgm(path: Path) -> np.ndarray:
    """An 8-bit binary PGM (P5) as ``(H, W)`` uint8."""
    try:
        data = path.read_bytes()
    except OSError:
        raise InputError("PGM file is missing", path) from None
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace():
            pos += 1
        if start == pos:
            raise InputError("truncated PGM header", path)
        tokens.append(data[start:pos])
    pos += 1  # the single whitespace after maxval
    if tokens[0] != b"P5" or int(tokens[3]) != 255:
        raise InputError(f"not an 8-bit binary PGM (magic {tokens[0]!r}, maxval {tokens[3]!r})", path)
    w, h = int(tokens[1]), int(tokens[2])
    body = data[pos:pos + w * h]
    if len(body) != w * h:
        raise InputError(f"PGM holds {len(body)} bytes of pixels, {w}x{h} needs {w * h}", path)
    return np.frombuffer(body, dtype=np.uint8).reshape(h, w).copy()


def grid_summary(grid: OccupancyGrid) -> dict[str, float]:
    """Cell counts and size of the grid (for reports)."""
    tri = grid.trinary()
    h, w = grid.shape
    return {"width_cells": w, "height_cells": h, "resolution": grid.resolution,
            "occupied": int((tri == 100).sum()), "free": int((tri == 0).sum()), "unknown": int((tri == -1).sum())}
