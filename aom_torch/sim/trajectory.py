"""Robot-like camera paths through a furnished room.

The camera rides at a fixed height (0.4-1.5 m, drawn per sequence), looks roughly horizontal or
slightly down, turns no faster than ``turn_rate_deg`` and moves at walking/robot speed. Paths are
planned on a 5 cm clearance grid of the room (floor footprints of all furniture, walls), so the
camera never enters geometry; every pose is finally checked against the meshes
(``RaycastingScene.compute_distance``).

Styles:
    ``tour``  for each target object a viewpoint with a clear line of sight (front side
              preferred), an arc around the object while looking at it, straight runs between
              viewpoints (shortest paths on the grid, shortcut), turning towards the next object;
    ``orbit`` several arcs at increasing radius around one focus (the stairway), joined by radial
              runs, the gaze wandering along the flight - many views for stair modelling;
    ``line``  along the long axis of the room and back (corridors), glancing at objects passed.

Drift: optional odometry-like error that grows with the distance travelled (random walk in yaw
and position, plus a yaw bias), returned as a second pose track.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Optional

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from aom_torch.core.errors import AomError, InputError
from aom_torch.core.geometry import look_at
from aom_torch.sim import mesh as M
from aom_torch.sim.world import World

__all__ = ["TrajectoryConfig", "DriftConfig", "Trajectory", "plan_trajectory", "TrajectoryError", "apply_drift"]


class TrajectoryError(AomError):
    """No collision-free path of the requested kind exists in this room (retry with another seed)."""


@dataclass(frozen=True)
class DriftConfig:
    """Odometry drift: errors grow with the distance travelled."""

    enabled: bool = False
    """Produce a drifted pose track."""
    yaw_deg_per_sqrt_m: float = 0.8
    """Random-walk yaw error, degrees per square root of metre."""
    yaw_bias_deg_per_m: float = 0.5
    """Systematic yaw drift, degrees per metre (sign drawn per sequence)."""
    trans_per_sqrt_m: float = 0.01
    """Random-walk position error, metres per square root of metre (x and y)."""
    z_per_sqrt_m: float = 0.002
    """Random-walk height error, metres per square root of metre."""


@dataclass(frozen=True)
class TrajectoryConfig:
    """How the camera moves."""

    style: Literal["tour", "orbit", "line"] = "tour"
    """Path style (see the module docstring)."""
    height: tuple[float, float] = (0.45, 1.3)
    """Range the camera height is drawn from, metres above the floor."""
    speed: float = 0.45
    """Nominal speed, m/s (scaled so the path fills the sequence, within [0.5, max_speed / speed])."""
    max_speed: float = 0.9
    """Fastest allowed speed, m/s; a longer path is cut."""
    turn_rate_deg: float = 70.0
    """Fastest yaw rate, degrees per second."""
    pitch_deg: tuple[float, float] = (-30.0, 3.0)
    """Allowed pitch (negative = looking down)."""
    clearance: float = 0.32
    """Planned distance from furniture footprints and walls, metres."""
    min_clearance: float = 0.2
    """Checked distance from any geometry for every pose, metres."""
    arc_deg: tuple[float, float] = (15.0, 35.0)
    """Half-span of the arc around each viewed object."""
    view_distance: tuple[float, float] = (0.9, 2.6)
    """Distance of viewpoints beyond the object's footprint radius, metres."""
    max_targets: int = 8
    """At most this many objects get a viewpoint in a tour."""
    drift: DriftConfig = field(default_factory=DriftConfig)
    """Odometry drift."""

    def __post_init__(self) -> None:
        if self.style not in ("tour", "orbit", "line"):
            raise InputError(f"trajectory style must be tour, orbit or line, got {self.style!r}")
        lo, hi = self.height
        if not (0.2 <= lo <= hi <= 2.0):
            raise InputError(f"camera height range must lie in [0.2, 2.0] m, got {self.height}")


@dataclass
class Trajectory:
    """Camera poses of a sequence.

    Attributes:
        poses: ``(N, 4, 4)`` ground-truth camera-to-world.
        poses_drifted: ``(N, 4, 4)`` with odometry drift, or None.
        timestamps: ``(N,)`` seconds.
        height: camera height, metres.
        length: distance travelled, metres.
        foci: object ids the path looks at.
    """

    poses: np.ndarray
    poses_drifted: Optional[np.ndarray]
    timestamps: np.ndarray
    height: float
    length: float
    style: str
    foci: list[int]


# --------------------------------------------------------------------------- grid


class _Grid:
    def __init__(self, world: World, res: float = 0.05) -> None:
        lay = world.room.layout
        self.res = res
        W, L = lay.W, lay.L
        self.nx, self.ny = int(np.ceil(W / res)), int(np.ceil(L / res))
        occ = cv2.resize(lay.floor.astype(np.float32), (self.nx, self.ny), interpolation=cv2.INTER_AREA) > 0
        occ[0, :] = occ[-1, :] = True
        occ[:, 0] = occ[:, -1] = True
        self.free = ~occ
        self.clear = cv2.distanceTransform(self.free.astype(np.uint8), cv2.DIST_L2, 5) * res

    def cell(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.atleast_2d(p)
        ix = np.clip((p[:, 0] / self.res).astype(int), 0, self.nx - 1)
        iy = np.clip((p[:, 1] / self.res).astype(int), 0, self.ny - 1)
        return ix, iy

    def clearance(self, p: np.ndarray) -> np.ndarray:
        ix, iy = self.cell(p)
        return self.clear[iy, ix]

    def centre(self, ix, iy) -> np.ndarray:
        return np.stack([(np.asarray(ix) + 0.5) * self.res, (np.asarray(iy) + 0.5) * self.res], -1)

    def segment_ok(self, a: np.ndarray, b: np.ndarray, c: float) -> bool:
        n = max(2, int(np.linalg.norm(b - a) / (self.res * 0.5)))
        pts = a[None, :] + (b - a)[None, :] * np.linspace(0, 1, n)[:, None]
        return bool((self.clearance(pts) >= c).all())

    def shortest_path(self, a: np.ndarray, b: np.ndarray, c: float) -> Optional[np.ndarray]:
        ok = self.clear >= c
        ia, ja = self.cell(a)
        ib, jb = self.cell(b)
        if not ok[ja[0], ia[0]]:
            ok = ok.copy()
            ok[ja[0], ia[0]] = True
        if not ok[jb[0], ib[0]]:
            ok = ok.copy()
            ok[jb[0], ib[0]] = True
        idx = -np.ones(ok.shape, np.int64)
        cells = np.flatnonzero(ok.ravel())
        idx.ravel()[cells] = np.arange(len(cells))
        rows, cols, w = [], [], []
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            y0 = slice(0, self.ny - dy)
            y1 = slice(dy, self.ny)
            x0 = slice(0, self.nx - dx) if dx >= 0 else slice(-dx, self.nx)
            x1 = slice(dx, self.nx) if dx >= 0 else slice(0, self.nx + dx)
            a_ = idx[y0, x0]
            b_ = idx[y1, x1]
            m = (a_ >= 0) & (b_ >= 0)
            cl = np.minimum(self.clear[y0, x0], self.clear[y1, x1])[m]
            cost = np.hypot(dx, dy) * self.res * (1.0 + 0.15 / np.maximum(cl, 0.05))
            rows.append(a_[m])
            cols.append(b_[m])
            w.append(cost)
        r, cc, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        g = coo_matrix((np.concatenate([ww, ww]), (np.concatenate([r, cc]), np.concatenate([cc, r]))),
                       shape=(len(cells), len(cells))).tocsr()
        s, t = idx[ja[0], ia[0]], idx[jb[0], ib[0]]
        dist, pred = dijkstra(g, indices=int(s), return_predecessors=True)
        if not np.isfinite(dist[t]):
            return None
        path = [int(t)]
        while path[-1] != s:
            path.append(int(pred[path[-1]]))
        flat = cells[np.array(path[::-1])]
        iy, ix = np.divmod(flat, self.nx)
        pts = self.centre(ix, iy)
        pts[0], pts[-1] = a, b
        # shortcut to straight runs
        out = [pts[0]]
        i = 0
        while i < len(pts) - 1:
            j = len(pts) - 1
            while j > i + 1 and not self.segment_ok(pts[i], pts[j], c * 0.9):
                j -= 1
            out.append(pts[j])
            i = j
        return np.asarray(out)


# --------------------------------------------------------------------------- helpers


def _densify(pts: np.ndarray, step: float = 0.01) -> np.ndarray:
    out = [pts[0]]
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        t = np.linspace(0, 1, n + 1)[1:]
        out.extend(a[None, :] + (b - a)[None, :] * t[:, None])
    return np.asarray(out)


def _los(world_scene, eye: np.ndarray, target: np.ndarray, world: World, oid: int) -> bool:
    """Whether the first surface from ``eye`` towards ``target`` belongs to object ``oid``."""
    import open3d as o3d
    d = (target - eye).astype(np.float32)
    r = world_scene.cast_rays(o3d.core.Tensor(np.concatenate([eye, d]).astype(np.float32)[None]))
    t = float(r["t_hit"].numpy()[0])
    if not np.isfinite(t):
        return False
    prim = int(r["primitive_ids"].numpy()[0])
    return int(world.part_object[world.tri_part[prim]]) == oid


def _front(info) -> Optional[np.ndarray]:
    if info.category in ("chair", "sofa", "tvmonitor"):
        T = info.obj.T_world_obj
        return T[:2, 0] / max(np.linalg.norm(T[:2, 0]), 1e-9)
    if info.category == "stairway":
        T = info.obj.T_world_obj
        return -T[:2, 0] / max(np.linalg.norm(T[:2, 0]), 1e-9)
    return None


def _viewpoint(grid: _Grid, world: World, scene, info, h: float, cfg: TrajectoryConfig,
               rng: np.random.Generator) -> Optional[tuple[np.ndarray, float]]:
    lo, hi = info.aabb
    c = (lo + hi) / 2
    rad = 0.5 * float(np.hypot(hi[0] - lo[0], hi[1] - lo[1]))
    front = _front(info)
    best, best_s = None, -np.inf
    for _ in range(60):
        r = rad + float(rng.uniform(*cfg.view_distance))
        a = float(rng.uniform(-np.pi, np.pi))
        p = c[:2] + r * np.array([np.cos(a), np.sin(a)])
        cl = float(grid.clearance(p)[0])
        if cl < cfg.clearance or not (0 < p[0] < grid.nx * grid.res and 0 < p[1] < grid.ny * grid.res):
            continue
        eye = np.array([p[0], p[1], h])
        aim = np.array([c[0], c[1], np.clip(c[2], lo[2] + 0.05, hi[2])])
        if not _los(scene, eye, aim, world, info.id):
            continue
        score = min(cl, 1.0) + float(rng.normal(0, 0.2))
        if front is not None:
            score += 1.2 * float(np.dot(front, (p - c[:2]) / r))
        if score > best_s:
            best, best_s = (p, a), score
    if best is None:
        return None
    return best[0], best[1]


def _arc(grid: _Grid, centre: np.ndarray, r: float, a0: float, half: float, c: float, step: float = 0.01,
         reverse: bool = False) -> np.ndarray:
    n = max(3, int(2 * half * r / step))
    ang = np.linspace(a0 - half, a0 + half, n)
    pts = centre[None, :] + r * np.stack([np.cos(ang), np.sin(ang)], 1)
    ok = grid.clearance(pts) >= c
    mid = n // 2
    if not ok[mid]:
        return pts[mid:mid + 1]
    i0 = mid
    while i0 > 0 and ok[i0 - 1]:
        i0 -= 1
    i1 = mid
    while i1 < n - 1 and ok[i1 + 1]:
        i1 += 1
    seg = pts[i0:i1 + 1]
    return seg[::-1] if reverse else seg


# --------------------------------------------------------------------------- planning


def _tour(grid, world, scene, h, cfg, rng):
    views = []
    # target objects first; with fewer than four viewpoints the tour also visits the largest clutter
    for pool in ([o for o in world.targets],
                 sorted(world.clutter, key=lambda o: -o.area)[: cfg.max_targets]):
        pool = list(pool)
        rng.shuffle(pool)
        for info in pool:
            if len(views) >= cfg.max_targets:
                break
            v = _viewpoint(grid, world, scene, info, h, cfg, rng)
            if v is not None:
                views.append((info, v[0], v[1]))
        if len(views) >= 4:
            break
    if not views:
        raise TrajectoryError("no viewpoint with a line of sight to any object")
    # greedy order from the viewpoint nearest the room centre
    centre = np.array([grid.nx, grid.ny]) * grid.res / 2
    order = [int(np.argmin([np.linalg.norm(v[1] - centre) for v in views]))]
    while len(order) < len(views):
        last = views[order[-1]][1]
        rest = [i for i in range(len(views)) if i not in order]
        order.append(min(rest, key=lambda i: np.linalg.norm(views[i][1] - last)))
    pos, gaze, foci = [], [], []
    prev_end, prev_gaze = None, None
    for k, i in enumerate(order):
        info, p, a = views[i]
        lo, hi = info.aabb
        c3 = (lo + hi) / 2
        c3[2] = np.clip(c3[2], lo[2] + 0.05, hi[2])
        r = float(np.linalg.norm(p - c3[:2]))
        half = np.radians(rng.uniform(*cfg.arc_deg))
        arc = _arc(grid, c3[:2], r, a, half, cfg.clearance, reverse=bool(rng.random() < 0.5))
        if prev_end is not None:
            run = grid.shortest_path(prev_end, arc[0], cfg.clearance)
            if run is None:
                continue
            run = _densify(run)[1:]
            n = len(run)
            tt = np.linspace(0, 1, n)[:, None]
            s = tt * tt * (3 - 2 * tt)
            g = prev_gaze[None, :] * (1 - s) + c3[None, :] * s
            pos.append(run)
            gaze.append(g)
        pos.append(arc)
        gaze.append(np.repeat(c3[None, :], len(arc), 0))
        foci.append(info.id)
        prev_end, prev_gaze = arc[-1], c3
    return np.concatenate(pos), np.concatenate(gaze), foci


def _orbit(grid, world, scene, h, cfg, rng):
    stairs = [o for o in world.targets if o.category == "stairway"]
    info = stairs[0] if stairs else max(world.targets, key=lambda o: o.area)
    lo, hi = info.aabb
    c3 = (lo + hi) / 2
    front = _front(info)
    base = float(np.arctan2(front[1], front[0])) if front is not None else float(rng.uniform(-np.pi, np.pi))
    rad = 0.5 * float(np.hypot(hi[0] - lo[0], hi[1] - lo[1]))
    axis = info.obj.T_world_obj[:3, 0] if info.category == "stairway" else np.array([1.0, 0, 0])
    ext = 0.5 * float(np.dot(hi - lo, np.abs(axis)))
    radii = rad + np.array([0.4, 1.1, 1.8, 2.5]) + rng.uniform(0, 0.3, 4)
    pos, gaze = [], []
    direction = 1.0
    prev = None
    for r in radii:
        arc = _arc(grid, c3[:2], r, base + float(rng.normal(0, 0.2)), np.radians(rng.uniform(50, 80)),
                   cfg.clearance, reverse=direction < 0)
        if len(arc) < 20:
            continue
        if prev is not None:
            run = grid.shortest_path(prev, arc[0], cfg.clearance)
            if run is None:
                continue
            run = _densify(run)[1:]
            pos.append(run)
        pos.append(arc)
        prev = arc[-1]
        direction = -direction
    if not pos:
        raise TrajectoryError("no free arc around the focus object")
    p = np.concatenate(pos)
    s = np.cumsum(np.r_[0, np.linalg.norm(np.diff(p, axis=0), axis=1)])
    wander = np.sin(s / 1.3 + rng.uniform(0, 2 * np.pi)) * ext * 0.7
    g = c3[None, :] + wander[:, None] * axis[None, :] + np.array([0, 0, 0.0])
    g[:, 2] = c3[2] + 0.5 * wander * (hi[2] - lo[2]) / max(ext * 2, 1e-3)
    return p, g, [info.id]


def _line(grid, world, scene, h, cfg, rng):
    W, L = grid.nx * grid.res, grid.ny * grid.res
    along_y = L >= W
    if along_y:
        xs = np.arange(grid.nx) * grid.res + grid.res / 2
        mid = np.array([xs[int(np.argmax(grid.clear[grid.ny // 2]))], L / 2])
        a, b = np.array([mid[0], 0.7]), np.array([mid[0], L - 0.7])
    else:
        ys = np.arange(grid.ny) * grid.res + grid.res / 2
        mid = np.array([W / 2, ys[int(np.argmax(grid.clear[:, grid.nx // 2]))]])
        a, b = np.array([0.7, mid[1]]), np.array([W - 0.7, mid[1]])
    if rng.random() < 0.5:
        a, b = b, a
    legs = []
    for s_, t_ in ((a, b), (b, a)):
        run = grid.shortest_path(s_, t_, cfg.clearance * 0.8)
        if run is None:
            raise TrajectoryError("the room has no free run along its length")
        legs.append(_densify(run))
    p = np.concatenate([legs[0], legs[1][1:]])
    s = np.cumsum(np.r_[0, np.linalg.norm(np.diff(p, axis=0), axis=1)])
    fwd = np.gradient(p, axis=0)
    fwd /= np.maximum(np.linalg.norm(fwd, axis=1, keepdims=True), 1e-9)
    fwd = gaussian_filter1d(fwd, 30, axis=0)
    side = np.stack([-fwd[:, 1], fwd[:, 0]], 1)
    sweep = np.sin(s / 0.9 + rng.uniform(0, 2 * np.pi)) * 0.9
    gxy = p + 2.0 * fwd + 2.0 * sweep[:, None] * side
    g = np.concatenate([gxy, np.full((len(p), 1), h - 0.35)], 1)
    for info in world.targets:
        c3 = (info.aabb[0] + info.aabb[1]) / 2
        d = np.linalg.norm(p - c3[None, :2], axis=1)
        near = d < 2.2
        w_ = np.clip(1.5 - d / 1.5, 0, 1)[:, None] * near[:, None]
        g = g * (1 - w_) + c3[None, :] * w_
    return p, g, [o.id for o in world.targets]


def plan_trajectory(world: World, scene, num_frames: int, fps: float, cfg: TrajectoryConfig,
                    rng: np.random.Generator, t0: float = 0.0) -> Trajectory:
    """Plan a collision-free path and its camera poses.

    Args:
        world: the scene.
        scene: an Open3D ``RaycastingScene`` of the world (line-of-sight and distance checks).
        num_frames, fps: sequence length and rate.
        cfg: path settings.
        rng: generator (path choices, drift).
        t0: first timestamp.
    Raises:
        TrajectoryError: no valid path (try another seed).
    """
    grid = _Grid(world)
    h = float(rng.uniform(*cfg.height))
    plan = {"tour": _tour, "orbit": _orbit, "line": _line}[cfg.style]
    pos, gaze, foci = plan(grid, world, scene, h, cfg, rng)
    if len(pos) < 2:
        raise TrajectoryError("the planned path is empty")
    # timing: speed along the path, limited yaw rate
    dp = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    yaw = np.unwrap(np.arctan2(gaze[:, 1] - pos[:, 1], gaze[:, 0] - pos[:, 0]))
    yaw = gaussian_filter1d(yaw, 8)
    dyaw = np.abs(np.diff(yaw))
    omega = np.radians(cfg.turn_rate_deg)
    dt = np.maximum(dp / cfg.speed, dyaw / omega)
    dt = np.maximum(dt, 1e-4)
    T = np.concatenate([[0.0], np.cumsum(dt)])
    duration = (num_frames - 1) / fps if num_frames > 1 else 0.0
    if T[-1] > 0 and duration > 0:
        k = T[-1] / duration
        k = float(np.clip(k, 0.5, cfg.max_speed / cfg.speed))
        T = T / k
    tk = np.arange(num_frames) / fps
    if T[-1] < tk[-1]:
        T = T * (tk[-1] / max(T[-1], 1e-9)) if T[-1] > 0 else np.linspace(0, tk[-1], len(T))
    px = np.interp(tk, T, pos[:, 0])
    py = np.interp(tk, T, pos[:, 1])
    gx = np.interp(tk, T, gaze[:, 0])
    gy = np.interp(tk, T, gaze[:, 1])
    gz = np.interp(tk, T, gaze[:, 2])
    sig_p = max(0.5, 0.15 * fps)
    sig_g = max(0.5, 0.3 * fps)
    px, py = gaussian_filter1d(px, sig_p, mode="nearest"), gaussian_filter1d(py, sig_p, mode="nearest")
    yawk = np.unwrap(np.arctan2(gy - py, gx - px))
    yawk = gaussian_filter1d(yawk, sig_g, mode="nearest")
    hd = np.hypot(gx - px, gy - py)
    pitch = np.arctan2(gz - h, np.maximum(hd, 0.3))
    pitch = gaussian_filter1d(np.clip(pitch, *np.radians(cfg.pitch_deg)), sig_g, mode="nearest")
    # small robot-like jitter: bobbing, pitch and roll wobble
    n = num_frames
    wob = lambda amp, sig: gaussian_filter1d(rng.standard_normal(n), max(1.0, sig * fps), mode="nearest") * amp * np.sqrt(max(1.0, sig * fps))
    z = h + wob(0.002, 0.3)
    pitch = pitch + wob(np.radians(0.6), 0.4)
    roll = wob(np.radians(0.5), 0.5)
    poses = np.empty((n, 4, 4))
    for i in range(n):
        eye = np.array([px[i], py[i], z[i]])
        d = np.array([np.cos(yawk[i]) * np.cos(pitch[i]), np.sin(yawk[i]) * np.cos(pitch[i]), np.sin(pitch[i])])
        T_ = look_at(eye, eye + d)
        c, s = np.cos(roll[i]), np.sin(roll[i])
        T_[:3, :3] = T_[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        poses[i] = T_
    _validate(grid, scene, poses, cfg)
    length = float(np.sum(np.hypot(np.diff(px), np.diff(py))))
    drifted = apply_drift(poses, cfg.drift, rng) if cfg.drift.enabled else None
    return Trajectory(poses, drifted, t0 + tk, h, length, cfg.style, foci)


def _validate(grid: _Grid, scene, poses: np.ndarray, cfg: TrajectoryConfig) -> None:
    import open3d as o3d
    eyes = poses[:, :3, 3]
    cl = grid.clearance(eyes[:, :2])
    if (cl < cfg.min_clearance).any():
        i = int(np.argmin(cl))
        raise TrajectoryError(f"camera {i} comes within {cl[i]:.2f} m of furniture")
    d = scene.compute_distance(o3d.core.Tensor(eyes.astype(np.float32))).numpy()
    if (d < cfg.min_clearance * 0.75).any():
        i = int(np.argmin(d))
        raise TrajectoryError(f"camera {i} comes within {d[i]:.2f} m of a surface")


def apply_drift(poses: np.ndarray, cfg: DriftConfig, rng: np.random.Generator) -> np.ndarray:
    """Odometry-like drifted copy of ``poses`` ``(N, 4, 4)`` (errors grow with distance travelled)."""
    p = poses[:, :3, 3]
    ds = np.r_[0.0, np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)]
    bias = np.radians(cfg.yaw_bias_deg_per_m) * (1 if rng.random() < 0.5 else -1)
    yaw = np.cumsum(bias * ds + np.radians(cfg.yaw_deg_per_sqrt_m) * np.sqrt(ds) * rng.standard_normal(len(ds)))
    txy = np.cumsum(cfg.trans_per_sqrt_m * np.sqrt(ds)[:, None] * rng.standard_normal((len(ds), 2)), axis=0)
    tz = np.cumsum(cfg.z_per_sqrt_m * np.sqrt(ds) * rng.standard_normal(len(ds)))
    out = poses.copy()
    p0 = p[0]
    for i in range(len(poses)):
        Rz = M.rot_z(yaw[i])
        E = np.eye(4)
        E[:3, :3] = Rz
        E[:3, 3] = p0 - Rz @ p0 + np.array([txy[i, 0], txy[i, 1], tz[i]])
        out[i] = E @ poses[i]
    return out
