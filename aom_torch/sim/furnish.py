"""Furnishing recipes: which objects a room type holds, how many, and where they go.

Each recipe places the type's furniture (against walls, around tables, on desks and counters),
target objects with type-specific counts and variants, and clutter. Typical contents:

=========== ==============================================================================
office      1-3 desks with monitors, keyboards, office chairs; shelves; whiteboard; bins;
            sometimes a meeting table (laminate) with chairs, rarely a sofa
lounge      1-2 sofas, coffee table, TV on a stand or on the wall, armchairs, plants, lamp,
            rug, bottles; often a dining table with chairs
kitchen     counters (L-shape), fridge, microwave, dining table with 2-4 chairs, many bottles
corridor    doors, a row of chairs or a bench, notice boards, extinguisher, rarely a screen
bedroom     bed, nightstands with lamps, wardrobe, sometimes desk + chair + monitor, TV
stairwell   a flight of stairs to a landing, railing, extinguisher, doors
diningroom  a large dining table with 4-8 chairs, sideboard with bottles, pictures
=========== ==============================================================================

``required`` counts (e.g. ``{"stairway": 1, "sofa": 1}``) are guaranteed on top of the recipe;
:class:`PlacementError` is raised when they cannot be placed (the caller retries with another
seed).
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from aom_torch.core.errors import AomError
from aom_torch.sim import mesh as M
from aom_torch.sim.attributes import PartRole as R
from aom_torch.sim.builder import PartBuilder
from aom_torch.sim.clutter import CLUTTER, railing
from aom_torch.sim.layout import Layout, wall_frame
from aom_torch.sim.materials import MaterialLibrary
from aom_torch.sim.objects import build_object
from aom_torch.sim.rooms import Room, add_ceiling_lights, add_door, add_window, build_shell, room_type
from aom_torch.sim.stairs import StairParameters, build_stairway

__all__ = ["furnish_room", "PlacementError", "RECIPES"]


class PlacementError(AomError):
    """A required object did not fit (the caller retries with another seed)."""


class Furnisher:
    """Shared state of one recipe run."""

    def __init__(self, rng: np.random.Generator, lib: MaterialLibrary, room: Room, layout: Layout) -> None:
        self.rng, self.lib, self.room, self.lay = rng, lib, room, layout

    # -- construction
    def target(self, cls: str, **kw) -> M.SceneObject:
        return build_object(cls, self.rng, self.lib, **kw)

    def clutter(self, what: str, **kw) -> M.SceneObject:
        return CLUTTER[what](PartBuilder(self.rng, self.lib), **kw)

    def keep(self, obj: M.SceneObject) -> M.SceneObject:
        self.room.objects.append(obj)
        return obj

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def n(self, lo: int, hi: int) -> int:
        return int(self.rng.integers(lo, hi + 1))

    def p(self, prob: float) -> bool:
        return bool(self.rng.random() < prob)

    def count(self, cls: str) -> int:
        return sum(1 for o in self.room.objects if o.is_target and o.category == cls)

    # -- placement shortcuts (return the object when placed, else None)
    def wall(self, obj, **kw):
        return self.keep(obj) if self.lay.against_wall(obj, **kw) else None

    def free(self, obj, **kw):
        return self.keep(obj) if self.lay.free_spot(obj, **kw) else None

    def on(self, item, support, **kw):
        return self.keep(item) if support is not None and self.lay.on(item, support, **kw) else None

    def hang(self, item, z=None, **kw):
        return self.keep(item) if self.lay.on_wall(item, z, **kw) else None

    def front_of(self, obj: M.SceneObject, item: M.SceneObject, gap: tuple[float, float], turn: float = np.pi,
                 lateral: float = 0.0, allow_reserved: bool = False, yaw_noise: float = 0.15, tries: int = 12):
        """Place ``item`` in front (+x) of ``obj`` at a gap, turned by ``turn`` relative to ``obj``."""
        lo, hi = obj.local_bounds()
        ilo, ihi = item.local_bounds()
        for _ in range(tries):
            g = self.u(*gap)
            off = hi[0] + g + (-ilo[0] if abs(np.cos(turn)) < 0.5 else (ihi[0] if np.cos(turn) < 0 else -ilo[0]))
            lat = lateral + float(self.rng.normal(0, 0.05))
            p = obj.T_world_obj @ np.array([off, lat, 0.0, 1.0])
            yaw = obj.yaw + turn + float(self.rng.normal(0, yaw_noise))
            if self.lay.try_pose(item, float(p[0]), float(p[1]), yaw, 0.02, allow_reserved):
                return self.keep(item)
        return None

    def chairs_around(self, table: M.SceneObject, n: int, variant: Optional[str] = None) -> int:
        lo, hi = table.local_bounds()
        round_ = table.meta.get("shape") == "round"
        slots = []
        if round_:
            r = (hi[0] - lo[0]) / 2
            for k in range(max(n, 1)):
                a = 2 * np.pi * k / max(n, 1) + self.u(-0.1, 0.1)
                slots.append((np.array([np.cos(a), np.sin(a)]) * r, a))
        else:
            L, Wd = hi[0] - lo[0], hi[1] - lo[1]
            per_side = max(1, int(L // 0.6))
            for side in (1, -1):
                for k in range(per_side):
                    x = -L / 2 + (k + 0.5) * L / per_side
                    slots.append((np.array([x, side * Wd / 2]), side * np.pi / 2))
            for side in (1, -1):
                slots.append((np.array([side * L / 2, 0.0]), 0.0 if side > 0 else np.pi))
        order = self.rng.permutation(len(slots))
        placed = 0
        var = variant
        for i in order:
            if placed >= n:
                break
            edge, a = slots[int(i)]
            chair = self.target("chair", variant=var or self.rng.choice(["dining", "dining", "plastic"]))
            var = var or chair.meta["variant"]
            clo, chi = chair.local_bounds()
            d = self.u(0.05, 0.3) + chi[0]
            pl = edge + np.array([np.cos(a), np.sin(a)]) * d
            pw = table.T_world_obj @ np.array([pl[0], pl[1], 0.0, 1.0])
            yaw = table.yaw + a + np.pi + float(self.rng.normal(0, 0.12))
            if self.lay.try_pose(chair, float(pw[0]), float(pw[1]), yaw, 0.02, allow_reserved=False):
                self.keep(chair)
                placed += 1
        return placed

    def scatter_small(self, supports: list, kinds: list[tuple[str, float]], n: int) -> None:
        """Put ``n`` small things (clutter kinds or ``"bottle"``) on random supports."""
        sup = [s for s in supports if s is not None and s.supports]
        if not sup:
            return
        names = [k for k, _ in kinds]
        p = np.array([w for _, w in kinds], float)
        for _ in range(n):
            k = names[int(self.rng.choice(len(names), p=p / p.sum()))]
            item = self.target("bottle", lying=self.p(0.04)) if k == "bottle" else self.clutter(k)
            s = sup[int(self.rng.integers(0, len(sup)))]
            self.on(item, s)

    def decorate_walls(self, n: int, kinds=None) -> None:
        for _ in range(n):
            item = self.clutter("picture", kind=kinds[int(self.rng.integers(0, len(kinds)))] if kinds else None)
            self.hang(item, self.u(1.35, 1.75))

    def floor_things(self, kinds: list[tuple[str, float]], n: int) -> None:
        names = [k for k, _ in kinds]
        p = np.array([w for _, w in kinds], float)
        for _ in range(n):
            k = names[int(self.rng.choice(len(names), p=p / p.sum()))]
            obj = self.clutter(k)
            if not self.wall(obj, gap=self.u(0.02, 0.15), yaw_offset=self.u(-0.3, 0.3)):
                self.free(obj)

    # -- stairs
    def stairs_along_wall(self, params: Optional[dict] = None, n_range=(3, 6), wall: Optional[int] = None,
                          landing: bool = True) -> Optional[M.SceneObject]:
        """A flight along a wall ending in a corner landing (split level)."""
        params = dict(params or {})
        for _ in range(30):
            p = _stair_params(self.rng, params, n_range)
            walls = [wall] if wall is not None else list(self.rng.permutation(4))
            w = int(walls[0])
            origin, along, inward, length = wall_frame(w, self.lay.W, self.lay.L)
            land_d = self.u(0.9, 1.3) if landing else 0.0
            run = p.num_steps * p.step_depth
            if run + land_d + 1.0 > length:
                continue
            forward = self.p(0.5)
            gap = 0.01
            if forward:
                s0 = length - land_d - run
                start = origin + along * s0 + inward * (p.width / 2 + gap)
                yaw = float(np.arctan2(along[1], along[0]))
            else:
                s0 = land_d + run
                start = origin + along * s0 + inward * (p.width / 2 + gap)
                yaw = float(np.arctan2(-along[1], -along[0]))
            p = StairParameters(**{**p.as_dict(), "yaw": yaw, "x": float(start[0]), "y": float(start[1])})
            obj = self._place_stairs(p, land_d, open_sides=(-1,) if _left_is_wall(yaw, inward) else (1,))
            if obj is not None:
                sv = (obj.meta["footprint"] - origin) @ along
                self.lay.occupy_wall(w, float(sv.min()) - 0.05, float(sv.max()) + 0.05, 0.0, p.height + 1.2)
                return obj
        return None

    def stairs_in_hall(self, params: Optional[dict] = None, n_range=(7, 14)) -> Optional[M.SceneObject]:
        """A stairwell flight ascending towards the north wall to a full-width landing."""
        params = dict(params or {})
        for _ in range(30):
            p = _stair_params(self.rng, params, n_range, max_rise=2.7)
            run = p.num_steps * p.step_depth
            land_d = self.u(1.1, 1.6)
            W, L = self.lay.W, self.lay.L
            if run + land_d + 2.5 > L or p.width + 0.2 > W:
                continue
            along_wall = self.p(0.7)
            if along_wall:
                side = 1 if self.p(0.5) else -1
                x = p.width / 2 + 0.01 if side > 0 else W - p.width / 2 - 0.01
            else:
                x = self.u(p.width / 2 + 0.8, W - p.width / 2 - 0.8) if W > p.width + 1.6 else W / 2
            y = L - land_d - run
            p = StairParameters(**{**p.as_dict(), "yaw": np.pi / 2, "x": float(x), "y": float(y)})
            sides = (1, -1)
            if along_wall:
                sides = (-1,) if x < W / 2 else (1,)
            obj = self._place_stairs(p, land_d, open_sides=sides, landing_full_width=True)
            if obj is not None:
                self.lay.occupy_wall(2, 0.0, W, 0.0, p.height + 1.2)
                if along_wall:
                    self.lay.occupy_wall(3 if x < W / 2 else 1, 0.0, L, 0.0, p.height + 1.2)
                return obj
        return None

    def _place_stairs(self, p: StairParameters, land_d: float, open_sides=(1,), landing_full_width=False):
        obj = build_stairway(self.rng, self.lib, p)
        # footprint check (flight + landing + a little space before the first step)
        T = obj.T_world_obj
        x0, x1 = -p.nosing - 0.05, p.depth + land_d
        hw = p.width / 2
        poly = np.array([[x0, -hw], [x1, -hw], [x1, hw], [x0, hw]]) @ T[:2, :2].T + T[:2, 3]
        if not self.lay.floor_free(poly, allow_reserved=False):
            return None
        self.lay.occupy_floor(poly)
        self.lay.placed.append(obj)
        obj.meta["footprint"] = poly
        self.keep(obj)
        tm = obj.parts[0].material
        if land_d > 0:
            b = PartBuilder(self.rng, self.lib)
            if landing_full_width:
                W = self.lay.W
                c_world = np.array([W / 2, self.lay.L - land_d / 2])
                b.box("landing", R.STRUCTURE, tm, (W, land_d, p.height), (c_world[0], c_world[1], p.height / 2))
                land = M.SceneObject("landing", b.parts, False)
                poly2 = np.array([[0, self.lay.L - land_d], [W, self.lay.L - land_d], [W, self.lay.L], [0, self.lay.L]])
                self.lay.occupy_floor(poly2)
            else:
                b.box("landing", R.STRUCTURE, tm, (land_d, p.width, p.height), (p.depth + land_d / 2, 0, p.height / 2))
                land = M.SceneObject("landing", b.parts, False, T_world_obj=T.copy())
            self.room.structure.append(land)
        if self.p(0.85):
            for side in open_sides:
                pb = PartBuilder(self.rng, self.lib)
                rail = railing(pb, p.depth, p.height, height=self.u(0.85, 1.0), posts=max(2, p.num_steps // 2))
                rail.T_world_obj = T @ M.pose(None, (0.0, side * (hw - 0.04), 0.0))
                self.keep(rail)
        return obj

    # -- generic placement of a missing target
    def add_missing(self, cls: str, supports: list) -> bool:
        if cls == "bottle":
            sup = [s for s in supports if s is not None and s.supports]
            for s in self.rng.permutation(len(sup)) if sup else []:
                if self.on(self.target("bottle"), sup[int(s)]):
                    return True
            t = self.target("diningtable", variant=self.rng.choice(["rect_wood", "laminate", "round_wood"]))
            if self.wall(t) or self.free(t):
                supports.append(t)
                return bool(self.on(self.target("bottle"), t))
            return False
        if cls == "chair":
            c = self.target("chair")
            return bool(self.wall(c, gap=self.u(0.05, 0.3), yaw_offset=self.u(-0.4, 0.4)) or self.free(c))
        if cls == "sofa":
            return bool(self.wall(self.target("sofa")))
        if cls == "diningtable":
            t = self.target("diningtable")
            ok = self.free(t) or self.wall(t)
            if ok:
                supports.append(t)
                self.chairs_around(t, self.n(0, 2))
            return bool(ok)
        if cls == "tvmonitor":
            sup = [s for s in supports if s is not None and s.supports and s.category in ("cabinet", "desk", "counter", "tv_stand")]
            for s in sup:
                tv = self.target("tvmonitor", variant="monitor" if s.category == "desk" else "tv")
                if self.on(tv, s, yaw=float(self.rng.normal(0, 0.1))):
                    return True
            tv = self.target("tvmonitor", variant="tv_wall")
            return bool(self.hang(tv, self.u(1.1, 1.5)))
        if cls == "stairway":
            return self.stairs_along_wall() is not None
        return False


def _left_is_wall(yaw: float, inward: np.ndarray) -> bool:
    left = np.array([-np.sin(yaw), np.cos(yaw)])
    return float(np.dot(left, inward)) < 0


def _stair_params(rng: np.random.Generator, given: dict, n_range, max_rise: float = 10.0) -> StairParameters:
    h = given.get("step_height", float(rng.uniform(0.15, 0.195)))
    d = given.get("step_depth", float(rng.uniform(0.25, 0.33)))
    w = given.get("width", float(rng.uniform(0.85, 1.5)))
    n = given.get("num_steps", int(rng.integers(n_range[0], n_range[1] + 1)))
    if "num_steps" not in given:
        n = int(min(n, max(1, np.floor(max_rise / h))))
    nos = given.get("nosing", float(rng.uniform(0.015, 0.035)) if rng.random() < 0.6 else 0.0)
    style = given.get("style", "solid" if rng.random() < 0.8 else "open")
    return StairParameters(step_height=float(h), step_depth=float(d), width=float(w), num_steps=int(n),
                           nosing=float(nos), style=style, yaw=float(given.get("yaw", 0.0)),
                           x=float(given.get("x", 0.0)), y=float(given.get("y", 0.0)))


# --------------------------------------------------------------------------- recipes


def _office(f: Furnisher, req: dict) -> list:
    supports = []
    for _ in range(f.n(1, 3)):
        desk = f.wall(f.clutter("desk"))
        if desk is None:
            continue
        supports.append(desk)
        lo, hi = desk.local_bounds()
        back = (lo[0] + 0.02, lo[1] + 0.1, lo[0] + (hi[0] - lo[0]) * 0.62, hi[1] - 0.1, hi[2])
        for _ in range(1 if f.p(0.75) else 2):
            f.on(f.target("tvmonitor", variant="monitor"), desk, where=back, yaw=float(f.rng.normal(0, 0.15)))
        front = (lo[0] + (hi[0] - lo[0]) * 0.5, lo[1] + 0.25, hi[0] - 0.03, hi[1] - 0.25, hi[2])
        f.on(f.clutter("keyboard"), desk, where=front, yaw=float(f.rng.normal(0, 0.08)))
        f.front_of(desk, f.target("chair", variant="office" if f.p(0.85) else "dining"), (0.0, 0.35),
                   turn=np.pi + f.u(-0.5, 0.5))
        f.scatter_small([desk], [("bottle", 0.4), ("mug", 0.3), ("books", 0.2), ("plant", 0.1)], f.n(0, 3))
    for _ in range(f.n(0, 2)):
        s = f.wall(f.clutter("bookshelf"))
        if s is not None:
            supports.append(s)
            f.scatter_small([s], [("box", 0.3), ("plant", 0.3), ("bottle", 0.2), ("books", 0.2)], f.n(0, 2))
    if f.p(0.4):
        cab = f.wall(f.clutter("cabinet"))
        if cab is not None:
            supports.append(cab)
            f.scatter_small([cab], [("plant", 0.4), ("box", 0.3), ("bottle", 0.3)], f.n(0, 2))
    if f.p(0.25) or req.get("diningtable", 0):
        t = f.free(f.target("diningtable", variant="laminate" if f.p(0.7) else "rect_wood"))
        if t is not None:
            supports.append(t)
            f.chairs_around(t, f.n(2, 4), variant=f.rng.choice(["office", "plastic"]))
            f.scatter_small([t], [("bottle", 0.6), ("mug", 0.4)], f.n(0, 3))
    if f.p(0.1) or req.get("sofa", 0):
        f.wall(f.target("sofa", variant="leather" if f.p(0.5) else "cloth"))
    f.decorate_walls(1, ["whiteboard"]) if f.p(0.5) else None
    f.decorate_walls(f.n(0, 2), ["picture", "cork", "clock"])
    f.floor_things([("bin", 0.4), ("box", 0.4), ("plant", 0.2)], f.n(1, 4))
    return supports


def _lounge(f: Furnisher, req: dict) -> list:
    supports = []
    sofa = f.wall(f.target("sofa"))
    ct = None
    if sofa is not None:
        ct = f.front_of(sofa, f.clutter("coffee_table"), (0.35, 0.55), turn=0.0)
        if ct is not None:
            supports.append(ct)
    if f.p(0.3) or req.get("sofa", 0) > 1:
        f.wall(f.target("sofa"))
    tvm = None
    if f.p(0.75) or req.get("tvmonitor", 0):
        if f.p(0.7):
            stand = f.wall(f.clutter("cabinet", size=(f.u(1.0, 1.8), f.u(0.38, 0.48), f.u(0.4, 0.6)), kind="tv_stand"))
            if stand is not None:
                supports.append(stand)
                tvm = f.on(f.target("tvmonitor", variant="tv"), stand, yaw=float(f.rng.normal(0, 0.05)),
                           where=_centre_rect(stand))
        if tvm is None:
            tvm = f.hang(f.target("tvmonitor", variant="tv_wall"), f.u(1.1, 1.4))
    for _ in range(f.n(0, 2)):
        a = f.target("chair", variant="armchair")
        if ct is not None and f.p(0.7):
            if not f.lay.near(a, ct.T_world_obj[:3, 3], ct.T_world_obj[:2, 1] * f.rng.choice([1, -1]), (0.8, 1.2), 0.5):
                continue
            f.keep(a)
        else:
            f.wall(a, gap=f.u(0.05, 0.3), yaw_offset=f.u(-0.4, 0.4))
    if f.p(0.45) or req.get("diningtable", 0):
        t = f.free(f.target("diningtable", variant=f.rng.choice(["rect_wood", "round_wood", "glass"])), margin=0.6)
        if t is None:
            t = f.free(f.target("diningtable", variant="round_wood"))
        if t is not None:
            supports.append(t)
            f.chairs_around(t, f.n(1, 4), variant="dining")
    if f.p(0.4):
        s = f.wall(f.clutter("bookshelf"))
        if s is not None:
            supports.append(s)
    if f.p(0.3):
        sb = f.wall(f.clutter("cabinet"))
        if sb is not None:
            supports.append(sb)
    f.scatter_small(supports, [("bottle", 0.45), ("mug", 0.2), ("books", 0.2), ("plant", 0.15)], f.n(2, 6))
    if f.p(0.6):
        rug = f.clutter("rug")
        x, y = (ct.T_world_obj[0, 3], ct.T_world_obj[1, 3]) if ct is not None else (f.lay.W / 2, f.lay.L / 2)
        rug.T_world_obj = M.pose(M.rot_z(ct.yaw if ct is not None else 0.0), (x, y, 0.0))
        lo, hi = rug.world_bounds()
        if lo[0] > 0 and lo[1] > 0 and hi[0] < f.lay.W and hi[1] < f.lay.L:
            f.keep(rug)
    f.floor_things([("plant", 0.6), ("lamp", 0.4)], f.n(1, 3))
    f.decorate_walls(f.n(1, 3), ["picture", "picture", "clock"])
    return supports


def _centre_rect(s: M.SceneObject):
    x0, y0, x1, y1, z = s.supports[0]
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return (x0, cy - (y1 - y0) * 0.3, x1, cy + (y1 - y0) * 0.3, z)


def _kitchen(f: Furnisher, req: dict) -> list:
    supports = []
    w0 = int(f.rng.integers(0, 4))
    _, _, _, l0 = wall_frame(w0, f.lay.W, f.lay.L)
    c1 = f.wall(f.clutter("counter", length=min(l0 - 1.0, f.u(1.8, 3.2))), wall=w0)
    if c1 is not None:
        supports.append(c1)
    if f.p(0.6):
        w1 = (w0 + f.rng.choice([1, 3])) % 4
        _, _, _, l1 = wall_frame(w1, f.lay.W, f.lay.L)
        c2 = f.wall(f.clutter("counter", length=min(l1 - 1.4, f.u(1.2, 2.4))), wall=w1)
        if c2 is not None:
            supports.append(c2)
    f.wall(f.clutter("fridge"))
    counters = [s for s in supports if s.category == "counter"]
    if counters and f.p(0.6):
        f.on(f.clutter("microwave"), counters[0], yaw=0.0)
    if f.p(0.8) or req.get("diningtable", 0):
        t = f.free(f.target("diningtable", variant=f.rng.choice(["rect_wood", "laminate", "round_wood"]),
                            length=f.u(0.8, 1.4)), margin=0.3)
        if t is not None:
            supports.append(t)
            f.chairs_around(t, f.n(2, 4), variant=f.rng.choice(["dining", "plastic"]))
    f.scatter_small(supports, [("bottle", 0.6), ("mug", 0.2), ("box", 0.1), ("plant", 0.1)], f.n(3, 8))
    if f.p(0.15) and counters:
        f.on(f.target("tvmonitor", variant="monitor"), counters[-1], yaw=float(f.rng.normal(0, 0.2)))
    f.floor_things([("bin", 0.7), ("box", 0.3)], f.n(1, 2))
    f.decorate_walls(f.n(0, 2), ["picture", "clock", "cork"])
    return supports


def _corridor(f: Furnisher, req: dict) -> list:
    supports = []
    long_walls = [1, 3] if f.lay.L > f.lay.W else [0, 2]
    if f.p(0.6):
        w = int(f.rng.choice(long_walls))
        var = f.rng.choice(["plastic", "dining"])
        for _ in range(f.n(1, 4)):
            f.wall(f.target("chair", variant=var), wall=w, gap=0.03)
    if f.p(0.4):
        b = f.wall(f.clutter("bench"), wall=int(f.rng.choice(long_walls)))
        if b is not None and f.p(0.25):
            pass
    if f.p(0.6):
        f.wall(f.clutter("extinguisher"), gap=0.05)
    if f.p(0.15) or req.get("tvmonitor", 0):
        f.hang(f.target("tvmonitor", variant="tv_wall", screen_on=True), f.u(1.5, 1.8))
    if f.p(0.2):
        cab = f.wall(f.clutter("cabinet"))
        if cab is not None:
            supports.append(cab)
            f.scatter_small([cab], [("bottle", 0.5), ("plant", 0.5)], f.n(1, 2))
    f.floor_things([("plant", 0.5), ("bin", 0.5)], f.n(1, 3))
    f.decorate_walls(f.n(1, 4), ["picture", "cork", "cork", "whiteboard"])
    for _ in range(f.n(0, 2)):
        f.wall(f.clutter("radiator"), gap=0.03)
    return supports


def _bedroom(f: Furnisher, req: dict) -> list:
    supports = []
    bed = f.wall(f.clutter("bed"), gap=0.0)
    if bed is not None:
        lo, hi = bed.local_bounds()
        for side in (1, -1):
            if f.p(0.8):
                ns = f.clutter("cabinet", size=(f.u(0.4, 0.55), f.u(0.35, 0.45), f.u(0.45, 0.6)), kind="nightstand")
                nlo, nhi = ns.local_bounds()
                p = bed.T_world_obj @ np.array([lo[0] - nlo[0] + 0.02, side * (hi[1] + (nhi[1] - nlo[1]) / 2 + 0.04), 0, 1])
                if f.lay.try_pose(ns, float(p[0]), float(p[1]), bed.yaw, 0.01):
                    f.keep(ns)
                    supports.append(ns)
                    if f.p(0.7):
                        f.on(f.clutter("lamp", floor=False), ns)
                    f.scatter_small([ns], [("bottle", 0.35), ("books", 0.4), ("mug", 0.25)], f.n(0, 1))
    f.wall(f.clutter("wardrobe"))
    if f.p(0.4) or req.get("chair", 0):
        desk = f.wall(f.clutter("desk"))
        if desk is not None:
            supports.append(desk)
            if f.p(0.5):
                f.on(f.target("tvmonitor", variant="monitor"), desk, yaw=float(f.rng.normal(0, 0.15)))
            f.front_of(desk, f.target("chair", variant=f.rng.choice(["office", "dining"])), (0.0, 0.35),
                       turn=np.pi + f.u(-0.5, 0.5))
    if f.p(0.4):
        dresser = f.wall(f.clutter("cabinet", size=(f.u(0.8, 1.4), f.u(0.4, 0.5), f.u(0.7, 0.9)), kind="dresser"))
        if dresser is not None:
            supports.append(dresser)
            if f.p(0.6):
                f.on(f.target("tvmonitor", variant="tv"), dresser, yaw=float(f.rng.normal(0, 0.05)), where=_centre_rect(dresser))
    if f.p(0.2):
        f.wall(f.target("chair", variant="armchair"), gap=0.1, yaw_offset=f.u(-0.5, 0.5))
    if f.p(0.1):
        f.wall(f.target("sofa"))
    f.scatter_small(supports, [("books", 0.4), ("plant", 0.3), ("box", 0.3)], f.n(0, 2))
    f.floor_things([("plant", 0.3), ("box", 0.4), ("bin", 0.3)], f.n(0, 2))
    f.decorate_walls(f.n(1, 2), ["picture", "clock"])
    return supports


def _stairwell(f: Furnisher, req: dict, stairs: Optional[dict] = None) -> list:
    if f.count("stairway") == 0:
        f.stairs_in_hall(stairs)
    if f.p(0.6):
        f.wall(f.clutter("extinguisher"), gap=0.05)
    if f.p(0.3):
        f.wall(f.clutter("radiator"), gap=0.03)
    f.floor_things([("bin", 0.5), ("plant", 0.3), ("box", 0.2)], f.n(0, 2))
    if f.p(0.1):
        f.wall(f.target("chair", variant="plastic"), gap=0.05)
    f.decorate_walls(f.n(0, 2), ["cork", "picture"])
    return []


def _diningroom(f: Furnisher, req: dict) -> list:
    supports = []
    t = f.free(f.target("diningtable", variant=f.rng.choice(["rect_wood", "rect_wood", "glass", "round_wood"]),
                        length=f.u(1.4, 2.1)), margin=0.7, region=(1.2, 1.2, f.lay.W - 1.2, f.lay.L - 1.2))
    if t is None:
        t = f.free(f.target("diningtable", variant="rect_wood"))
    if t is not None:
        supports.append(t)
        f.chairs_around(t, f.n(4, 8), variant=f.rng.choice(["dining", "dining", "plastic"]))
    sb = f.wall(f.clutter("cabinet"))
    if sb is not None:
        supports.append(sb)
    f.scatter_small(supports, [("bottle", 0.6), ("mug", 0.2), ("plant", 0.2)], f.n(2, 7))
    if f.p(0.2):
        f.hang(f.target("tvmonitor", variant="tv_wall"), f.u(1.2, 1.5))
    f.floor_things([("plant", 0.7), ("lamp", 0.3)], f.n(0, 2))
    f.decorate_walls(f.n(1, 3), ["picture", "picture", "clock"])
    return supports


RECIPES: dict[str, Callable] = {"office": _office, "lounge": _lounge, "kitchen": _kitchen, "corridor": _corridor,
                                "bedroom": _bedroom, "stairwell": _stairwell, "diningroom": _diningroom}


def furnish_room(rng: np.random.Generator, lib: MaterialLibrary, type_name: str, required: Optional[dict] = None,
                 size: Optional[tuple[float, float, float]] = None, stairs: Optional[dict] = None,
                 ceiling: Optional[bool] = None) -> Room:
    """Build and furnish a room of a type.

    Args:
        type_name: a key of :data:`~aom_torch.sim.rooms.ROOM_TYPES`.
        required: minimum counts of target classes (``{"stairway": 1, "bottle": 2}``).
        size: ``(W, L, H)`` metres, else drawn from the type's ranges.
        stairs: given stair parameters (``step_height``, ``step_depth``, ``width``, ``num_steps``,
            ``nosing``, ``style``; ``yaw``/``x``/``y`` place the flight explicitly).
        ceiling: force a ceiling on/off.
    Raises:
        PlacementError: a required object did not fit.
    """
    rt = room_type(type_name)
    required = dict(required or {})
    if type_name == "stairwell":
        required["stairway"] = max(1, required.get("stairway", 0))
    if size is None:
        W, L, H = (float(rng.uniform(*rt.width)), float(rng.uniform(*rt.length)), float(rng.uniform(*rt.height)))
    else:
        W, L, H = (float(v) for v in size)
    has_ceiling = bool(rng.random() < rt.ceiling_p) if ceiling is None else bool(ceiling)
    if type_name == "stairwell":
        n_max = (stairs or {}).get("num_steps", 14)
        h_st = (stairs or {}).get("step_height", 0.195)
        H = max(H, min(n_max * h_st, 2.7) + 2.5)
        if size is None:
            L = max(L, 2.6 + min(n_max, 14) * (stairs or {}).get("step_depth", 0.3) + 1.6 + 0.4)
    layout = Layout(rng, W, L)
    room = Room(type_name, (W, L, H), layout=layout, has_ceiling=has_ceiling)
    b = PartBuilder(rng, lib)
    room.structure.append(build_shell(b, rt, W, L, H, has_ceiling))
    # the robot starts near the middle: keep a disc free
    c = np.array([W / 2, L / 2])
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    r0 = {"corridor": 0.3, "bedroom": 0.0, "kitchen": 0.3, "stairwell": 0.0}.get(type_name, 0.4)
    if r0 > 0:
        layout.reserve_polygon(c + r0 * np.stack([np.cos(ang), np.sin(ang)], 1))
    f = Furnisher(rng, lib, room, layout)
    if type_name != "stairwell" and required.get("stairway", 0):
        if stairs and "yaw" in stairs:
            p = StairParameters(**{k: v for k, v in stairs.items()})
            if f._place_stairs(p, f.u(0.9, 1.3), open_sides=(1, -1)) is None:
                raise PlacementError("the given stairway does not fit in the room")
        elif f.stairs_along_wall(stairs) is None:
            raise PlacementError("no wall is long enough for the stairway")
    elif type_name == "stairwell" and stairs and "yaw" in stairs:
        p = StairParameters(**stairs)
        if f._place_stairs(p, f.u(1.1, 1.5), open_sides=(1, -1)) is None:
            raise PlacementError("the given stairway does not fit in the stairwell")
    for _ in range(int(rng.integers(rt.doors[0], rt.doors[1] + 1))):
        d = add_door(PartBuilder(rng, lib), layout)
        if d is not None:
            room.structure.append(d)
    for _ in range(int(rng.integers(rt.windows[0], rt.windows[1] + 1))):
        res = add_window(PartBuilder(rng, lib), layout)
        if res is not None:
            room.structure.append(res[0])
            if not room.lights:  # daylight from the first window only
                room.lights.append(res[1])
            if rng.random() < 0.5:
                rad = CLUTTER["radiator"](PartBuilder(rng, lib))
                if layout.against_wall(rad, wall=res[0].meta["wall"], gap=0.03):
                    room.objects.append(rad)
    recipe = RECIPES[type_name]
    if type_name == "stairwell":
        supports = recipe(f, required, None if (stairs and "yaw" in stairs) else stairs)
    else:
        supports = recipe(f, required)
    for cls, n in required.items():
        tries = 0
        while f.count(cls) < n:
            if tries > 6:
                raise PlacementError(f"could not place a required {cls} in the {type_name}")
            f.add_missing(cls, supports)
            tries += 1
    objs, lights = add_ceiling_lights(b, W, L, H, rt.light_colour, has_ceiling)
    room.structure.extend(objs)
    # shadows from the ceiling lights, and from windows while the total stays small (cost per light)
    for i, light in enumerate(room.lights):
        light.shadows = len(lights) + i < 3
    room.lights.extend(lights)
    room.ambient = float(rng.uniform(0.18, 0.32))
    return room
