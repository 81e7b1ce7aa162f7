"""Placing objects in a rectangular room without collisions.

The room is ``x in [0, W]``, ``y in [0, L]``. Floor footprints are rasterised on a 2 cm grid;
walls keep lists of occupied ``(s0, s1, z0, z1)`` spans (doors, windows, furniture, pictures),
``s`` measured along the wall counter-clockwise. A *reserved* floor region (the camera's
driving zone) stays free of floor furniture. Items on support surfaces (tables, desks,
shelves) are checked against what already stands on that surface.

Walls: 0 south (y = 0, inward +y), 1 east (x = W, inward -x), 2 north (y = L, inward -y),
3 west (x = 0, inward +x).
"""

from __future__ import annotations

from typing import Optional, Sequence

import cv2
import numpy as np

from aom_torch.sim import mesh as M

__all__ = ["Layout", "wall_frame"]


def wall_frame(wall: int, W: float, L: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``(origin, along, inward, length)`` of a wall (2D)."""
    if wall == 0:
        return np.array([0.0, 0.0]), np.array([1.0, 0.0]), np.array([0.0, 1.0]), W
    if wall == 1:
        return np.array([W, 0.0]), np.array([0.0, 1.0]), np.array([-1.0, 0.0]), L
    if wall == 2:
        return np.array([W, L]), np.array([-1.0, 0.0]), np.array([0.0, -1.0]), W
    return np.array([0.0, L]), np.array([0.0, -1.0]), np.array([1.0, 0.0]), L


class Layout:
    """Occupancy of a room's floor, walls and support surfaces."""

    def __init__(self, rng: np.random.Generator, W: float, L: float, res: float = 0.02) -> None:
        self.rng, self.W, self.L, self.res = rng, float(W), float(L), float(res)
        self.nx, self.ny = int(np.ceil(W / res)), int(np.ceil(L / res))
        self.floor = np.zeros((self.ny, self.nx), np.uint8)
        self.reserved = np.zeros((self.ny, self.nx), np.uint8)
        self.walls: dict[int, list[tuple[float, float, float, float]]] = {0: [], 1: [], 2: [], 3: []}
        self.on_support: dict[int, list[np.ndarray]] = {}
        self.placed: list[M.SceneObject] = []

    # ------------------------------------------------------------------ rasters
    def _poly_mask(self, poly: np.ndarray) -> np.ndarray:
        m = np.zeros_like(self.floor)
        pts = np.round(np.asarray(poly) / self.res * 8).astype(np.int32)
        cv2.fillPoly(m, [pts], 1, lineType=cv2.LINE_8, shift=3)
        return m

    def reserve_polyline(self, pts: np.ndarray, half_width: float, closed: bool = False) -> None:
        """Reserve a band around a path (the camera's driving zone)."""
        p = np.round(np.asarray(pts) / self.res * 8).astype(np.int32)
        th = max(1, int(round(2 * half_width / self.res)))
        cv2.polylines(self.reserved, [p], closed, 1, thickness=th, lineType=cv2.LINE_8, shift=3)

    def reserve_polygon(self, poly: np.ndarray) -> None:
        self.reserved |= self._poly_mask(poly)

    def inside(self, poly: np.ndarray, margin: float = 0.0) -> bool:
        p = np.asarray(poly)
        return bool(p[:, 0].min() >= margin - 1e-6 and p[:, 1].min() >= margin - 1e-6
                    and p[:, 0].max() <= self.W - margin + 1e-6 and p[:, 1].max() <= self.L - margin + 1e-6)

    def floor_free(self, poly: np.ndarray, allow_reserved: bool = False) -> bool:
        """No floor furniture (and, unless allowed, no reserved zone) under ``poly`` (clipped to the room)."""
        m = self._poly_mask(poly).astype(bool)
        if (self.floor[m] > 0).any():
            return False
        return allow_reserved or not (self.reserved[m] > 0).any()

    def occupy_floor(self, poly: np.ndarray) -> None:
        self.floor |= self._poly_mask(poly)

    # ------------------------------------------------------------------ walls
    def wall_free(self, wall: int, s0: float, s1: float, z0: float, z1: float) -> bool:
        for a0, a1, b0, b1 in self.walls[wall]:
            if s0 < a1 and a0 < s1 and z0 < b1 and b0 < z1:
                return False
        return True

    def occupy_wall(self, wall: int, s0: float, s1: float, z0: float, z1: float) -> None:
        self.walls[wall].append((s0, s1, z0, z1))

    # ------------------------------------------------------------------ placement
    def set_pose(self, obj: M.SceneObject, x: float, y: float, yaw: float, z: float = 0.0) -> None:
        obj.T_world_obj = M.pose(M.rot_z(yaw), (x, y, z))

    def try_pose(self, obj: M.SceneObject, x: float, y: float, yaw: float, margin: float = 0.03,
                 allow_reserved: bool = False, occupy: bool = True) -> bool:
        """Place ``obj`` on the floor at ``(x, y, yaw)`` if its footprint (+ margin) is free."""
        old = obj.T_world_obj
        self.set_pose(obj, x, y, yaw)
        fp = obj.footprint(margin)
        if not self.floor_free(fp, allow_reserved) or not self.inside(obj.footprint(0.0), 0.0):
            obj.T_world_obj = old
            return False
        if occupy:
            self.occupy_floor(obj.footprint(0.0))
            self.placed.append(obj)
        return True

    def against_wall(self, obj: M.SceneObject, wall: Optional[int] = None, s: Optional[float] = None,
                     gap: float = 0.01, tries: int = 40, allow_reserved: bool = False,
                     yaw_offset: float = 0.0) -> bool:
        """Place ``obj`` with its back (local -x) to a wall, not over doors (and low under windows)."""
        lo, hi = obj.local_bounds()
        width = hi[1] - lo[1]
        height = hi[2]
        gap = max(gap, 0.015)
        walls = [wall] if wall is not None else list(self.rng.permutation(4))
        for _ in range(tries):
            w = int(walls[int(self.rng.integers(0, len(walls)))])
            origin, along, inward, length = wall_frame(w, self.W, self.L)
            if width + 0.1 > length:
                continue
            sc = float(s) if s is not None else float(self.rng.uniform(width / 2 + 0.05, length - width / 2 - 0.05))
            s0, s1 = sc - width / 2, sc + width / 2
            if not self.wall_free(w, s0, s1, 0.0, height):
                if s is not None:
                    return False
                continue
            yaw = float(np.arctan2(inward[1], inward[0])) + yaw_offset
            ly = np.array([-inward[1], inward[0]])
            sign = float(np.dot(ly, along))
            p = origin + along * (sc - sign * (lo[1] + hi[1]) / 2) + inward * (-lo[0] + gap)
            if self.try_pose(obj, float(p[0]), float(p[1]), yaw, margin=0.02, allow_reserved=allow_reserved):
                fp_s = [float(np.dot(c - origin, along)) for c in obj.footprint(0.0)]
                self.occupy_wall(w, min(fp_s), max(fp_s), 0.0, height)
                obj.meta.setdefault("placement", {})["wall"] = w
                return True
            if s is not None:
                return False
        return False

    def free_spot(self, obj: M.SceneObject, region: Optional[Sequence[float]] = None, yaw: Optional[float] = None,
                  tries: int = 60, margin: float = 0.05, allow_reserved: bool = False) -> bool:
        """Place ``obj`` anywhere free in ``region`` ``(x0, y0, x1, y1)`` (default the room)."""
        x0, y0, x1, y1 = region if region is not None else (0.0, 0.0, self.W, self.L)
        for _ in range(tries):
            x, y = self.rng.uniform(x0, x1), self.rng.uniform(y0, y1)
            a = float(self.rng.uniform(-np.pi, np.pi)) if yaw is None else float(yaw)
            if self.try_pose(obj, float(x), float(y), a, margin, allow_reserved):
                return True
        return False

    def near(self, obj: M.SceneObject, anchor: np.ndarray, facing: np.ndarray, dist: tuple[float, float],
             spread: float = 0.4, tries: int = 40, allow_reserved: bool = False, yaw_noise: float = 0.15) -> bool:
        """Place ``obj`` at ``dist`` from ``anchor`` roughly along ``facing`` and turned towards the anchor."""
        base = float(np.arctan2(facing[1], facing[0]))
        for _ in range(tries):
            a = base + float(self.rng.uniform(-spread, spread))
            r = float(self.rng.uniform(*dist))
            p = anchor[:2] + r * np.array([np.cos(a), np.sin(a)])
            yaw = a + np.pi + float(self.rng.normal(0, yaw_noise))
            if self.try_pose(obj, float(p[0]), float(p[1]), yaw, 0.03, allow_reserved):
                return True
        return False

    def on(self, item: M.SceneObject, support: M.SceneObject, tries: int = 30, edge: float = 0.02,
           yaw: Optional[float] = None, where: Optional[Sequence[float]] = None) -> bool:
        """Stand ``item`` on a support surface of ``support`` (its first, or the rect ``where``)."""
        if not support.supports and where is None:
            return False
        rect = where if where is not None else support.supports[int(self.rng.integers(0, len(support.supports)))]
        sx0, sy0, sx1, sy1, sz = rect
        lo, hi = item.local_bounds()
        key = id(support)
        taken = self.on_support.setdefault(key, [])
        for _ in range(tries):
            a = float(self.rng.uniform(-np.pi, np.pi)) if yaw is None else float(yaw)
            c, s_ = np.cos(a), np.sin(a)
            corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
            rc = corners @ np.array([[c, s_], [-s_, c]])
            ext_lo, ext_hi = rc.min(0), rc.max(0)
            if ext_hi[0] - ext_lo[0] > sx1 - sx0 - 2 * edge or ext_hi[1] - ext_lo[1] > sy1 - sy0 - 2 * edge:
                continue
            x = float(self.rng.uniform(sx0 + edge - ext_lo[0], sx1 - edge - ext_hi[0]))
            y = float(self.rng.uniform(sy0 + edge - ext_lo[1], sy1 - edge - ext_hi[1]))
            box = np.array([x + ext_lo[0], y + ext_lo[1], x + ext_hi[0], y + ext_hi[1]])
            if any(box[0] < t[2] and t[0] < box[2] and box[1] < t[3] and t[1] < box[3] for t in taken):
                continue
            taken.append(box)
            local = M.pose(M.rot_z(a), (x, y, sz))
            item.T_world_obj = support.T_world_obj @ local
            item.meta.setdefault("placement", {})["on"] = support.category
            self.placed.append(item)
            return True
        return False

    def on_wall(self, item: M.SceneObject, z_center: Optional[float] = None, wall: Optional[int] = None,
                tries: int = 40, gap: float = 0.0) -> bool:
        """Hang ``item`` (front +x) on a wall at height ``z_center`` where the wall is free."""
        lo, hi = item.local_bounds()
        width, height = hi[1] - lo[1], hi[2] - lo[2]
        for _ in range(tries):
            w = int(self.rng.integers(0, 4)) if wall is None else int(wall)
            origin, along, inward, length = wall_frame(w, self.W, self.L)
            if width + 0.3 > length:
                continue
            sc = float(self.rng.uniform(width / 2 + 0.15, length - width / 2 - 0.15))
            zc = float(z_center if z_center is not None else self.rng.uniform(1.3, 1.7))
            z0 = zc - height / 2 - 0.05
            z1 = zc + height / 2 + 0.05
            if not self.wall_free(w, sc - width / 2 - 0.05, sc + width / 2 + 0.05, z0, z1):
                continue
            yaw = float(np.arctan2(inward[1], inward[0]))
            ly = np.array([-inward[1], inward[0]])
            sign = float(np.dot(ly, along))
            p = origin + along * (sc - sign * (lo[1] + hi[1]) / 2) + inward * (-lo[0] + gap)
            item.T_world_obj = M.pose(M.rot_z(yaw), (float(p[0]), float(p[1]), zc - (lo[2] + hi[2]) / 2))
            self.occupy_wall(w, sc - width / 2, sc + width / 2, z0, z1)
            item.meta.setdefault("placement", {})["wall"] = w
            self.placed.append(item)
            return True
        return False
