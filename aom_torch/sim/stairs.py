"""Stairways with known parameters (chapter 3): treads, risers, optional nosing, solid or open.

Stair frame (before yaw/position): the flight ascends along +x, the first riser's face is the
plane x = 0, the width spans y in [-width/2, width/2], the floor is z = 0. Step ``i`` (1-based)
has its tread top at ``z = i * step_height`` and its riser face at ``x = (i - 1) * step_depth``;
the tread's front edge (nosing) overhangs the riser by ``nosing`` towards -x, so nosing-to-nosing
distance is ``step_depth``. The last tread ends at ``x = num_steps * step_depth``, where a landing
(part of the room, not of the stairway) may continue.

Ground truth in DESIGN.md's terms (:class:`StairParameters`):
``height = num_steps * step_height`` (total rise), ``depth = num_steps * step_depth``
(horizontal run, first riser to the back of the top step, matching DESIGN.md's example
``5 x 0.257 ~ 1.28``), ``pitch_deg = atan(step_height / step_depth)`` (the plane through the step
edges), and the flight box: centre ``(depth/2, 0, height/2)`` in the stair frame, size
``[depth, width, height]`` (along the flight, across it, up), yawed by ``yaw`` about world z.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.sim import mesh as M
from aom_torch.sim.attributes import PartRole as R
from aom_torch.sim.builder import PartBuilder
from aom_torch.sim.materials import MaterialLibrary

__all__ = ["StairParameters", "build_stairway", "stair_box", "step_edges"]


@dataclass(frozen=True)
class StairParameters:
    """Requested geometry of a flight.

    Attributes:
        step_height: rise of one step, metres.
        step_depth: going, nosing to nosing, metres.
        width: across the flight, metres.
        num_steps: number of risers (= treads, the top tread included).
        yaw: direction of ascent, radians from world +x.
        x, y: world position of the first riser's centre on the floor.
        nosing: tread overhang beyond the riser, metres.
        style: ``"solid"`` (closed risers, filled below) or ``"open"`` (treads on stringers).
    """

    step_height: float = 0.17
    step_depth: float = 0.28
    width: float = 1.0
    num_steps: int = 5
    yaw: float = 0.0
    x: float = 0.0
    y: float = 0.0
    nosing: float = 0.02
    style: str = "solid"

    def __post_init__(self) -> None:
        checks = [("step_height", 0.05 <= self.step_height <= 0.35), ("step_depth", 0.12 <= self.step_depth <= 0.6),
                  ("width", 0.3 <= self.width <= 4.0), ("num_steps", 1 <= int(self.num_steps) <= 40),
                  ("nosing", 0.0 <= self.nosing <= 0.06), ("style", self.style in ("solid", "open"))]
        for name, ok in checks:
            if not ok:
                raise InputError(f"stair parameter {name}={getattr(self, name)!r} is out of range "
                                 "(step_height 0.05-0.35 m, step_depth 0.12-0.6 m, width 0.3-4 m, num_steps 1-40, "
                                 "nosing 0-0.06 m, style solid|open)")

    @property
    def height(self) -> float:
        return self.num_steps * self.step_height

    @property
    def depth(self) -> float:
        return self.num_steps * self.step_depth

    @property
    def pitch_deg(self) -> float:
        return math.degrees(math.atan2(self.step_height, self.step_depth))

    def ground_truth(self) -> dict:
        """DESIGN.md ``parameters`` of the flight."""
        return {"step_height": self.step_height, "step_depth": self.step_depth, "width": self.width,
                "height": self.height, "depth": self.depth, "pitch_deg": self.pitch_deg,
                "num_steps": int(self.num_steps), "nosing": self.nosing, "style": self.style}

    def as_dict(self) -> dict:
        return asdict(self)


def stair_pose(p: StairParameters) -> np.ndarray:
    """``T_world_stair`` (4x4)."""
    return M.pose(M.rot_z(p.yaw), (p.x, p.y, 0.0))


def stair_box(p: StairParameters) -> dict:
    """The ground-aligned yawed box of the flight: ``{"center", "size", "yaw", "yaw_deg"}`` (world)."""
    T = stair_pose(p)
    c = T[:3, :3] @ np.array([p.depth / 2, 0.0, p.height / 2]) + T[:3, 3]
    return {"center": [float(v) for v in c], "size": [p.depth, p.width, p.height], "yaw": p.yaw,
            "yaw_deg": math.degrees(p.yaw)}


def step_edges(p: StairParameters) -> np.ndarray:
    """``(num_steps, 2, 3)`` world end points of the step edges (nosings)."""
    T = stair_pose(p)
    out = []
    for i in range(1, p.num_steps + 1):
        x = (i - 1) * p.step_depth - p.nosing
        z = i * p.step_height
        e = np.array([[x, -p.width / 2, z], [x, p.width / 2, z]])
        out.append(e @ T[:3, :3].T + T[:3, 3])
    return np.asarray(out)


def build_stairway(rng: np.random.Generator, lib: MaterialLibrary, params: StairParameters,
                   material: str | None = None) -> M.SceneObject:
    """A flight of stairs as a target object of class ``stairway`` (placed by its parameters).

    Parts: ``tread_i`` (role tread) and, for solid stairs, ``riser_i`` (the block under tread i,
    whose front face is the riser); for open stairs two ``stringer`` boards.
    """
    b = PartBuilder(rng, lib)
    p = params
    preset = material or b.choice(["concrete", "wood", "stone", "carpet", "tiles"], [0.35, 0.3, 0.15, 0.1, 0.1])
    tread_m = b.mat(preset)
    riser_m = tread_m if b.chance(0.6) or p.style == "open" else b.mat(b.choice(["paint", "wood_painted", "concrete"]))
    h, d, w, n = p.step_height, p.step_depth, p.width, int(p.num_steps)
    tt = min(0.04, h * 0.3)
    for i in range(1, n + 1):
        x0 = (i - 1) * d - p.nosing
        x1 = i * d
        z = i * h
        b.box(f"tread_{i}", R.TREAD, tread_m, (x1 - x0, w, tt), ((x0 + x1) / 2, 0.0, z - tt / 2), grain=1)
        if p.style == "solid":
            xr0 = (i - 1) * d
            zb = (i - 1) * h
            b.box(f"riser_{i}", R.RISER, riser_m, (n * d - xr0, w, z - tt - zb), ((xr0 + n * d) / 2, 0.0, (zb + z - tt) / 2))
    if p.style == "open":
        sm = b.mat(b.choice(["metal_painted", "wood"]))
        length = math.hypot(n * d, n * h)
        ang = math.atan2(n * h, n * d)
        for j, y in enumerate((w / 2 + 0.02, -w / 2 - 0.02)):
            c = (n * d / 2, y, n * h / 2 - 0.05)
            b.box(f"stringer_{j}", R.STRINGER, sm, (length, 0.04, 0.25), c, R=M.rot_y(-ang), grain=0)
    obj = M.SceneObject("stairway", b.parts, True, T_world_obj=stair_pose(p),
                        meta={"parameters": p.ground_truth(), "request": p.as_dict()})
    return obj
