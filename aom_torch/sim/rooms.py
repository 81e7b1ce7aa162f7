"""Room shells (floor, walls, optional ceiling, skirting, doors, windows, light fixtures), lights,
and the room-type catalogue.

A room is the box ``x in [0, W]``, ``y in [0, L]``, floor at ``z = 0``. Every room type has its
own size range, floor/wall material distributions, light colour and a furnishing recipe
(:mod:`aom_torch.sim.furnish`) whose object classes, counts and materials follow the type - so
that a place categoriser can learn room type from objects and attributes (appendix A).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.sim import mesh as M
from aom_torch.sim.attributes import PartRole as R
from aom_torch.sim.builder import PartBuilder
from aom_torch.sim.layout import Layout, wall_frame

__all__ = ["Light", "Room", "RoomType", "ROOM_TYPES", "build_shell", "add_door", "add_window", "add_ceiling_lights"]


@dataclass
class Light:
    """A disc area light (soft shadows) in the world frame.

    Attributes:
        position: ``(3,)`` metres.
        colour: ``(3,)`` linear RGB (white balance of the source).
        power: irradiance at 1 m, in the renderer's units (ambient is relative to it).
        radius: disc radius for soft shadows, metres.
        shadows: cast shadow rays for this light.
        normal: ``(3,)`` unit normal of the emitting disc (down for ceiling lights).
    """

    position: np.ndarray
    colour: np.ndarray
    power: float = 1.0
    radius: float = 0.15
    shadows: bool = True
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))

    def describe(self) -> dict:
        return {"position": [float(v) for v in self.position], "colour": [float(v) for v in self.colour],
                "power": float(self.power), "radius": float(self.radius), "shadows": bool(self.shadows)}


@dataclass
class Room:
    """A furnished room: structure, objects (targets and clutter), lights, and its layout."""

    room_type: str
    size: tuple[float, float, float]
    structure: list[M.SceneObject] = field(default_factory=list)
    objects: list[M.SceneObject] = field(default_factory=list)
    lights: list[Light] = field(default_factory=list)
    ambient: float = 0.25
    layout: Optional[Layout] = None
    has_ceiling: bool = True
    focus: list[M.SceneObject] = field(default_factory=list)
    doors: list[dict] = field(default_factory=list)


@dataclass(frozen=True)
class RoomType:
    """Distributions that define a room type."""

    name: str
    width: tuple[float, float]
    length: tuple[float, float]
    height: tuple[float, float]
    floors: tuple[tuple[str, float], ...]
    walls: tuple[tuple[str, float], ...]
    ceiling_p: float
    light_colour: tuple[float, float, float]
    windows: tuple[int, int]
    doors: tuple[int, int]
    description: str = ""


ROOM_TYPES: dict[str, RoomType] = {
    "office": RoomType("office", (3.8, 6.0), (4.2, 7.0), (2.6, 3.0), (("carpet", 0.7), ("vinyl", 0.3)),
                       (("paint", 0.9), ("blocks", 0.1)), 1.0, (1.0, 0.97, 0.93), (1, 2), (1, 1),
                       "desks with monitors and office chairs, shelves, whiteboard"),
    "lounge": RoomType("lounge", (4.5, 7.0), (4.5, 6.5), (2.5, 3.0), (("planks", 0.5), ("carpet", 0.3), ("tiles", 0.2)),
                       (("paint", 1.0),), 0.95, (1.0, 0.86, 0.7), (1, 2), (1, 1),
                       "sofas, armchairs, coffee table, TV, plants, sometimes a dining table"),
    "kitchen": RoomType("kitchen", (3.2, 5.0), (3.5, 6.0), (2.5, 2.8), (("tiles", 0.7), ("vinyl", 0.3)),
                        (("paint", 0.8), ("wall_tiles", 0.2)), 1.0, (1.0, 0.93, 0.85), (1, 1), (1, 1),
                        "counters, fridge, dining table and chairs, many bottles"),
    "corridor": RoomType("corridor", (1.8, 2.6), (6.0, 10.0), (2.5, 2.8), (("vinyl", 0.5), ("tiles", 0.3), ("carpet", 0.2)),
                         (("paint", 0.8), ("blocks", 0.2)), 1.0, (1.0, 0.98, 0.95), (0, 1), (3, 6),
                         "long and narrow, doors, a few chairs or a bench, notice boards"),
    "bedroom": RoomType("bedroom", (3.2, 4.5), (3.4, 5.0), (2.4, 2.7), (("carpet", 0.5), ("planks", 0.5)),
                        (("paint", 1.0),), 1.0, (1.0, 0.85, 0.68), (1, 1), (1, 1),
                        "bed, nightstands, wardrobe, sometimes a desk, a TV"),
    "stairwell": RoomType("stairwell", (2.8, 4.2), (5.5, 8.0), (3.0, 3.0), (("concrete", 0.5), ("tiles", 0.3), ("vinyl", 0.2)),
                          (("blocks", 0.6), ("paint", 0.4)), 0.6, (1.0, 0.98, 0.95), (0, 1), (1, 2),
                          "a flight of stairs to a landing, railing, fire extinguisher"),
    "diningroom": RoomType("diningroom", (3.5, 5.5), (4.0, 6.0), (2.5, 2.9), (("planks", 0.6), ("tiles", 0.25), ("carpet", 0.15)),
                           (("paint", 1.0),), 1.0, (1.0, 0.88, 0.74), (1, 2), (1, 1),
                           "a large dining table with many chairs, sideboard with bottles"),
}


def _pick(rng: np.random.Generator, options) -> str:
    names = [o for o, _ in options]
    p = np.array([w for _, w in options], float)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def build_shell(b: PartBuilder, rt: RoomType, W: float, L: float, H: float, ceiling: bool) -> M.SceneObject:
    """Floor, four walls, skirting boards and (optionally) the ceiling, as one structure object."""
    rng = b.rng
    fpre = _pick(rng, rt.floors)
    neutral = {"tiles": ["white", "cream", "gray", "terracotta", "black"], "vinyl": ["white", "cream", "gray"]}
    fl = b.mat(fpre, b.choice(neutral[fpre]) if fpre in neutral else None)
    wl = b.mat(_pick(rng, rt.walls))
    t = 0.1
    # only the faces seen from inside (the others would only cost triangles); without a ceiling the
    # walls rise higher (an open stairwell / loft), so that no view ends in the void above them
    HW = H if ceiling else H + 2.5
    b.box("floor", R.STRUCTURE, fl, (W + 2 * t, L + 2 * t, t), (W / 2, L / 2, -t / 2), grain=0, faces=("+z",))
    b.box("wall_south", R.STRUCTURE, wl, (W + 2 * t, t, HW), (W / 2, -t / 2, HW / 2), faces=("+y",))
    b.box("wall_north", R.STRUCTURE, wl, (W + 2 * t, t, HW), (W / 2, L + t / 2, HW / 2), faces=("-y",))
    b.box("wall_west", R.STRUCTURE, wl, (t, L, HW), (-t / 2, L / 2, HW / 2), faces=("+x",))
    b.box("wall_east", R.STRUCTURE, wl, (t, L, HW), (W + t / 2, L / 2, HW / 2), faces=("-x",))
    if ceiling:
        cm = b.mat("paint", "white")
        b.box("ceiling", R.STRUCTURE, cm, (W + 2 * t, L + 2 * t, t), (W / 2, L / 2, H + t / 2), faces=("-z",))
    if rng.random() < 0.8:
        sk = b.mat(b.choice(["wood_painted", "wood", "plastic"]), "white" if rng.random() < 0.6 else None)
        h, d = float(rng.uniform(0.06, 0.12)), 0.012
        b.box("skirting_s", R.STRUCTURE, sk, (W, d, h), (W / 2, d / 2, h / 2))
        b.box("skirting_n", R.STRUCTURE, sk, (W, d, h), (W / 2, L - d / 2, h / 2))
        b.box("skirting_w", R.STRUCTURE, sk, (d, L - 2 * d, h), (d / 2, L / 2, h / 2))
        b.box("skirting_e", R.STRUCTURE, sk, (d, L - 2 * d, h), (W - d / 2, L / 2, h / 2))
    return M.SceneObject("structure", b.parts, False, meta={"floor": b.lib[fl].name, "walls": b.lib[wl].name})


def _wall_pose(layout: Layout, wall: int, s: float, z: float) -> np.ndarray:
    origin, along, inward, _ = wall_frame(wall, layout.W, layout.L)
    p = origin + along * s
    yaw = float(np.arctan2(inward[1], inward[0]))
    return M.pose(M.rot_z(yaw), (float(p[0]), float(p[1]), z))


def add_door(b: PartBuilder, layout: Layout, wall: Optional[int] = None, tries: int = 30) -> Optional[M.SceneObject]:
    """A closed door with frame and handle on a wall; keeps the floor in front of it clear."""
    rng = b.rng
    dw, dh = float(rng.uniform(0.8, 1.0)), float(rng.uniform(2.0, 2.1))
    for _ in range(tries):
        w = int(rng.integers(0, 4)) if wall is None else int(wall)
        _, _, _, length = wall_frame(w, layout.W, layout.L)
        if length < dw + 0.4:
            continue
        s = float(rng.uniform(dw / 2 + 0.15, length - dw / 2 - 0.15))
        if not layout.wall_free(w, s - dw / 2 - 0.1, s + dw / 2 + 0.1, 0.0, dh + 0.1):
            continue
        T = _wall_pose(layout, w, s, 0.0)
        front = np.array([[0.0, -dw / 2 - 0.1], [0.9, -dw / 2 - 0.1], [0.9, dw / 2 + 0.1], [0.0, dw / 2 + 0.1]])
        poly = front @ T[:2, :2].T + T[:2, 3]
        if not layout.floor_free(poly, allow_reserved=True):
            continue
        pb = PartBuilder(rng, b.lib)
        leaf = pb.mat(pb.choice(["wood", "wood_painted", "metal_painted"], [0.5, 0.4, 0.1]))
        frame = pb.mat("wood_painted", "white") if rng.random() < 0.6 else leaf
        pb.box("door_leaf", R.DOOR, leaf, (0.03, dw, dh), (0.02, 0, dh / 2), grain=2)
        for k, (size, c) in enumerate([((0.02, 0.07, dh + 0.07), (0.01, dw / 2 + 0.035, (dh + 0.07) / 2)),
                                       ((0.02, 0.07, dh + 0.07), (0.01, -dw / 2 - 0.035, (dh + 0.07) / 2)),
                                       ((0.02, dw + 0.14, 0.07), (0.01, 0, dh + 0.035))]):
            pb.box(f"frame_{k}", R.STRUCTURE, frame, size, c)
        hm = pb.mat(pb.choice(["metal_brushed", "metal_chrome"]))
        pb.cyl("handle", R.HANDLE, hm, (0.035, -dw / 2 + 0.08, 1.0), (0.09, -dw / 2 + 0.08, 1.0), 0.01, segments=8)
        pb.cyl("handle_lever", R.HANDLE, hm, (0.09, -dw / 2 + 0.08, 1.0), (0.09, -dw / 2 + 0.2, 1.0), 0.01, segments=8)
        obj = M.SceneObject("door", pb.parts, False, T_world_obj=T)
        layout.occupy_wall(w, s - dw / 2 - 0.1, s + dw / 2 + 0.1, 0.0, dh + 0.1)
        layout.reserve_polygon(poly)  # no furniture in front of a door (the camera may pass)
        return obj
    return None


def add_window(b: PartBuilder, layout: Layout, wall: Optional[int] = None, tries: int = 30) -> Optional[tuple[M.SceneObject, Light]]:
    """A window (outdoor view, frame, sill) with a daylight source just inside it."""
    rng = b.rng
    ww = float(rng.uniform(0.8, 2.0))
    sill = float(rng.uniform(0.8, 1.0))
    top = float(rng.uniform(2.0, 2.3))
    for _ in range(tries):
        w = int(rng.integers(0, 4)) if wall is None else int(wall)
        _, _, _, length = wall_frame(w, layout.W, layout.L)
        if length < ww + 0.6:
            continue
        s = float(rng.uniform(ww / 2 + 0.3, length - ww / 2 - 0.3))
        if not layout.wall_free(w, s - ww / 2 - 0.05, s + ww / 2 + 0.05, sill - 0.05, top + 0.05):
            continue
        T = _wall_pose(layout, w, s, 0.0)
        pb = PartBuilder(rng, b.lib)
        view = pb.mat("sky")
        pb.lib[view].tile = (ww, top - sill)
        pb.box("view", R.STRUCTURE, view, (0.005, ww, top - sill), (0.003, 0, (sill + top) / 2), grain=1)
        fm = pb.mat(pb.choice(["plastic", "wood_painted", "metal_painted"]), "white")
        for k, (size, c) in enumerate([((0.05, ww + 0.1, 0.05), (0.025, 0, top + 0.025)),
                                       ((0.05, 0.05, top - sill), (0.025, ww / 2 + 0.025, (sill + top) / 2)),
                                       ((0.05, 0.05, top - sill), (0.025, -ww / 2 - 0.025, (sill + top) / 2)),
                                       ((0.05, 0.04, top - sill), (0.025, 0, (sill + top) / 2))]):
            pb.box(f"frame_{k}", R.STRUCTURE, fm, size, c)
        pb.box("sill", R.STRUCTURE, fm, (0.18, ww + 0.16, 0.03), (0.09, 0, sill - 0.015))
        obj = M.SceneObject("window", pb.parts, False, T_world_obj=T)
        layout.occupy_wall(w, s - ww / 2 - 0.05, s + ww / 2 + 0.05, sill - 0.05, top + 0.05)
        pos = T[:3, :3] @ np.array([0.4, 0.0, (sill + top) / 2]) + T[:3, 3]
        inward = T[:3, 0]
        light = Light(pos, np.array([0.85, 0.92, 1.0]), power=float(rng.uniform(0.6, 1.2)) * ww * (top - sill),
                      radius=min(0.35, ww / 2), shadows=True, normal=inward.copy())
        obj.meta["wall"] = w
        return obj, light
    return None


def add_ceiling_lights(b: PartBuilder, W: float, L: float, H: float, colour, ceiling: bool) -> tuple[list[M.SceneObject], list[Light]]:
    """Light fixtures on a grid under the ceiling (or high on the walls when there is none)."""
    rng = b.rng
    # at most two fixtures along the long side (each light costs shading time per pixel)
    nx, ny = (2 if W > 4.2 else 1, 1) if W >= L else (1, 2 if L > 4.2 else 1)
    objs, lights = [], []
    col = np.asarray(colour, float) * (1.0 + 0.03 * rng.standard_normal(3))
    panel = rng.random() < 0.6
    for i in range(nx):
        for j in range(ny):
            x = (i + 0.5) * W / nx + float(rng.normal(0, 0.05))
            y = (j + 0.5) * L / ny + float(rng.normal(0, 0.05))
            z = H - 0.02 if ceiling else min(H - 0.3, 2.6)
            pb = PartBuilder(rng, b.lib)
            em = pb.mat("light")
            if panel and ceiling:
                pb.box("light_panel", R.STRUCTURE, em, (0.6, 0.6, 0.02), (0, 0, 0))
            else:
                pb.lathe("light_bulb_shade", R.STRUCTURE, em, [(0, -0.06), (0.12, -0.04), (0.14, 0.0), (0, 0.0)], segments=20)
            objs.append(M.SceneObject("light", pb.parts, False, T_world_obj=M.pose(None, (x, y, z))))
            lights.append(Light(np.array([x, y, z - 0.05 if (ceiling and panel) else z - 0.1]), col,
                                power=float(rng.uniform(0.8, 1.2)) * 4.0 * (12.0 * nx * ny / (W * L)) ** -0.5, radius=0.25 if panel else 0.1, shadows=True))
    return objs, lights


def room_type(name: str) -> RoomType:
    if name not in ROOM_TYPES:
        raise InputError(f"unknown room type {name!r}; known: {', '.join(ROOM_TYPES)}")
    return ROOM_TYPES[name]
