"""Synthetic buildings: many rooms of several types, each a short robot tour (place categorization, appendix A).

A *building* is a list of :class:`BuildingRoom` records - a room type, a seed and the scene
spec that the simulator renders. Rooms are furnished by the room-type recipes of
:mod:`aom_torch.sim.furnish` (their object classes, counts and materials follow the type), with
no required objects: a kitchen holds whatever its recipe draws. Two buildings with different
seeds share no room (the room seeds are independent 31-bit draws from the building seed salted
with the building name; within a building they are distinct), so one can train a place
categoriser on one and test it on the other.

Each room gets the camera path of the registered scene of its type (a tour; a line along a
corridor) at a low frame rate, so that a few dozen frames cover the room as a robot's keyframes
would.

By default every room is built under its type's room style (:mod:`aom_torch.sim.styles`): the
materials and colours of its objects follow per-type distributions (chrome and white plastic in
kitchens, wood in dining rooms...), as the place dataset of issue 7 asks. ``styled=False`` gives
the unstyled rooms (materials independent of the type, as before).

>>> b = make_building("train", seed=0, rooms_per_type=2, room_types=("office", "kitchen"))
>>> [r.room_type for r in b], len({r.seed for r in b})
(['office', 'office', 'kitchen', 'kitchen'], 4)
>>> b[0].spec.required, b[0].spec.num_frames, b[0].style
({}, 30, 'office')
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.sim.rooms import ROOM_TYPES
from aom_torch.sim.scenes import SCENES, SceneSpec

__all__ = ["BuildingRoom", "PLACE_TYPES", "make_building", "room_scene", "room_simulator"]

PLACE_TYPES: tuple[str, ...] = ("office", "lounge", "kitchen", "corridor", "bedroom", "stairwell", "diningroom")
"""Room types of a default building (every type of :data:`aom_torch.sim.rooms.ROOM_TYPES`)."""


@dataclass(frozen=True)
class BuildingRoom:
    """One room of a building.

    Attributes:
        building: name of the building it belongs to.
        index: position in the building.
        room_type: a key of :data:`~aom_torch.sim.rooms.ROOM_TYPES` (the place label).
        seed: simulator seed of the room (furniture, materials, camera path, noise).
        spec: the scene the simulator renders.
        style: the room style (:data:`aom_torch.sim.styles.STYLES` key) its materials follow, or None.
    """

    building: str
    index: int
    room_type: str
    seed: int
    spec: SceneSpec
    style: Optional[str] = None

    @property
    def key(self) -> str:
        """A file-name-safe identifier (``train_03_office_123456``; ``..._s-office`` when styled)."""
        base = f"{self.building}_{self.index:02d}_{self.room_type}_{self.seed}"
        return base if self.style is None else f"{base}_s-{self.style}"


def room_scene(room_type: str, num_frames: int = 30, fps: float = 2.0) -> SceneSpec:
    """The scene of one building room of ``room_type``: the type's registered camera path, no required objects.

    Args:
        room_type: a key of :data:`~aom_torch.sim.rooms.ROOM_TYPES`.
        num_frames: frames of the tour.
        fps: frame rate; ``num_frames / fps`` seconds of tour (2 fps: keyframes 0.2-0.4 m apart).
    """
    if room_type not in ROOM_TYPES:
        raise InputError(f"room_type: unknown room type {room_type!r}; known: {', '.join(ROOM_TYPES)}")
    if int(num_frames) < 1:
        raise InputError(f"num_frames: must be >= 1, got {num_frames}")
    if not fps > 0:
        raise InputError(f"fps: must be > 0, got {fps}")
    base = SCENES.get(room_type)
    kw = {} if base is None else {"trajectory": base.trajectory, "depth_noise": base.depth_noise, "rgb": base.rgb,
                                  "render": base.render, "detections": base.detections}
    return SceneSpec(f"building_{room_type}", room_type, f"a building room of type {room_type}",
                     num_frames=int(num_frames), fps=float(fps), required={}, **kw)


def make_building(name: str = "train", seed: int = 0, rooms_per_type: int = 4,
                  room_types: Sequence[str] = PLACE_TYPES, num_frames: int = 30, fps: float = 2.0,
                  counts: Optional[dict] = None, styled: bool = True) -> list[BuildingRoom]:
    """The rooms of a building, grouped by type in the order of ``room_types``.

    Args:
        name: building name (part of every room's key and of its seed).
        seed: building seed; another seed gives other rooms.
        rooms_per_type: rooms of every type (unless ``counts`` gives it).
        room_types: the types present.
        num_frames, fps: the tour of each room (see :func:`room_scene`).
        counts: per-type room counts overriding ``rooms_per_type`` (unequal classes, as in appendix A).
        styled: build each room under its type's room style (:mod:`aom_torch.sim.styles`).
    Returns:
        The rooms; their seeds are distinct 31-bit numbers.
    """
    if not room_types:
        raise InputError("room_types: must name at least one room type")
    unknown = [t for t in room_types if t not in ROOM_TYPES]
    if unknown:
        raise InputError(f"room_types: unknown room type(s) {unknown}; known: {', '.join(ROOM_TYPES)}")
    counts = dict(counts or {})
    bad = [t for t in counts if t not in room_types]
    if bad:
        raise InputError(f"counts: room type(s) {bad} are not in room_types {list(room_types)}")
    per = {t: int(counts.get(t, rooms_per_type)) for t in room_types}
    if any(n < 0 for n in per.values()) or sum(per.values()) < 1:
        raise InputError(f"rooms_per_type/counts: need non-negative counts and at least one room, got {per}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode("utf-8")), 0xB111D]))
    seeds: list[int] = []
    rooms: list[BuildingRoom] = []
    for t in room_types:
        spec = room_scene(t, num_frames, fps)
        for _ in range(per[t]):
            s = int(rng.integers(0, 2**31 - 1))
            while s in seeds:
                s = int(rng.integers(0, 2**31 - 1))
            seeds.append(s)
            rooms.append(BuildingRoom(name, len(rooms), t, s, spec, t if styled else None))
    return rooms


def room_simulator(room: BuildingRoom, width: int = 320, height: int = 240, attempts: int = 4):
    """The :class:`~aom_torch.sim.Simulator` of a building room.

    A room whose furniture leaves no collision-free camera path (a crowded corridor) is redrawn
    from the seeds ``seed + 1, seed + 2, ...`` (deterministically), at most ``attempts`` times.
    The world is built under the room's style (:func:`aom_torch.sim.styles.active_style`).

    Raises:
        InputError: no attempt gave a room with a camera path.
    """
    from aom_torch.sim.sequence import Simulator
    from aom_torch.sim.styles import active_style

    last: Optional[InputError] = None
    for k in range(max(1, int(attempts))):
        try:
            with active_style(room.style):
                return Simulator(room.spec, (room.seed + k) % (2**31 - 1), width, height)
        except InputError as exc:
            last = exc
    raise InputError(f"room {room.key}: no simulable room in {attempts} seeds ({last})")
