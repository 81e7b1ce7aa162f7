"""Scene edits: move, remove or add target objects of a furnished room (a later visit of a place).

``aom diff`` compares two mapping runs of one place; to measure it, the simulator renders the
same room twice, the second time after some edits. An edit names a target object by its
ground-truth id in the *unedited* scene (targets are numbered 0 .. n-1 in placement order, the
``id`` of ``groundtruth.json``), so a list of edits reads against the first run's ground truth:

>>> edits = [MoveObject(3, distance=1.0), RemoveObject(5), AddObject("chair", seed=1)]
>>> [e.kind for e in edits]
['move', 'remove', 'add']

:func:`apply_edits` changes the room in place before it is flattened into a
:class:`~aom_torch.sim.world.World` (``build_world(..., edits=...)``,
``Simulator(..., edits=...)``, ``generate_sequence(..., edits=...)``). Without edits nothing
changes, so sequences stay byte-identical.

Rules:
    * Moves and additions go to the floor: the new footprint (+ ``margin``) must be free of other
      floor-standing objects, inside the room and off the camera's reserved driving zone.
    * Things that rest on a moved or removed object (a bottle on a table) move or go with it.
    * The search for a free spot is deterministic (a fixed ring of candidate positions, and for
      additions a generator seeded by ``AddObject.seed``); an edit that finds no place raises
      :class:`~aom_torch.core.errors.InputError`.
    * Ids in the edited run's ground truth are renumbered (targets first, placement order);
      :func:`edit_report` says where each edit put its object, in world coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Union

import numpy as np

from aom_torch.core.classes import NONPARAMETRIC_CLASSES
from aom_torch.core.errors import InputError
from aom_torch.sim import mesh as M
from aom_torch.sim.layout import Layout

__all__ = ["MoveObject", "RemoveObject", "AddObject", "SceneEdit", "apply_edits", "edit_report"]

_FLOOR_EPS = 0.02


@dataclass(frozen=True)
class MoveObject:
    """Move target ``target`` on the floor by about ``distance`` metres (or to ``to = (x, y)``)."""

    target: int
    distance: float = 1.0
    """Wanted displacement of the centre, metres (the first free spot on rings at this distance)."""
    to: Optional[tuple[float, float]] = None
    """Exact new floor position of the object's origin; overrides ``distance``."""
    yaw: Optional[float] = None
    """New yaw, radians (None: keep it)."""
    margin: float = 0.05
    """Free clearance around the footprint, metres."""
    kind: str = "move"


@dataclass(frozen=True)
class RemoveObject:
    """Take target ``target`` (and whatever rests on it) out of the room."""

    target: int
    kind: str = "remove"


@dataclass(frozen=True)
class AddObject:
    """Put a new object of ``category`` on the floor (at ``at = (x, y)`` or a free spot)."""

    category: str
    seed: int = 0
    """Seed of the new object's shape, materials and (without ``at``) its spot."""
    at: Optional[tuple[float, float]] = None
    yaw: Optional[float] = None
    variant: Optional[str] = None
    margin: float = 0.05
    kind: str = "add"


SceneEdit = Union[MoveObject, RemoveObject, AddObject]


def _targets(room) -> list[M.SceneObject]:
    return [o for o in room.objects if o.is_target]


def _resolve(room, index: int, what: str) -> M.SceneObject:
    targets = _targets(room)
    if not isinstance(index, (int, np.integer)) or not 0 <= int(index) < len(targets):
        raise InputError(f"{what}: target {index!r} does not exist; the scene has targets 0..{len(targets) - 1}")
    return targets[int(index)]


def _riders(room, base: M.SceneObject) -> list[M.SceneObject]:
    """Objects whose bottom rests on ``base``'s top surfaces, inside its footprint."""
    lo, hi = base.world_bounds()
    out = []
    for o in room.objects:
        if o is base:
            continue
        olo, ohi = o.world_bounds()
        c = (olo[:2] + ohi[:2]) / 2
        if olo[2] > _FLOOR_EPS and lo[2] < olo[2] <= hi[2] + 0.05 and np.all(c >= lo[:2]) and np.all(c <= hi[:2]):
            out.append(o)
    return out


def _floor_layout(room, skip: Sequence[M.SceneObject]) -> Layout:
    """A fresh occupancy raster of the floor-standing objects except ``skip``, with the reserved zone."""
    W, L, _ = room.size
    lay = Layout(np.random.default_rng(0), W, L)
    if room.layout is not None and room.layout.reserved.shape == lay.reserved.shape:
        lay.reserved = room.layout.reserved.copy()
    for o in _floor_objects(room):
        if not any(o is s for s in skip):
            lay.occupy_floor(o.footprint(0.0))
    return lay


def _fits(lay: Layout, obj: M.SceneObject, x: float, y: float, yaw: float, margin: float) -> bool:
    old = obj.T_world_obj
    obj.T_world_obj = M.pose(M.rot_z(yaw), (x, y, old[2, 3]))
    ok = lay.inside(obj.footprint(0.0), 0.0) and lay.floor_free(obj.footprint(margin))
    obj.T_world_obj = old
    return bool(ok)


def _place(obj: M.SceneObject, riders: list[M.SceneObject], x: float, y: float, yaw: float) -> None:
    old = obj.T_world_obj.copy()
    obj.T_world_obj = M.pose(M.rot_z(yaw), (x, y, old[2, 3]))
    rel = obj.T_world_obj @ np.linalg.inv(old)
    for r in riders:
        r.T_world_obj = rel @ r.T_world_obj


def _centre_offset(obj: M.SceneObject) -> np.ndarray:
    """World xy of the box centre minus the origin."""
    lo, hi = obj.world_bounds()
    return (lo[:2] + hi[:2]) / 2 - obj.T_world_obj[:2, 3]


def _move(room, e: MoveObject) -> None:
    obj = _resolve(room, e.target, "MoveObject")
    if obj.category not in NONPARAMETRIC_CLASSES:
        raise InputError(f"MoveObject: target {e.target} is a {obj.category}; only {', '.join(NONPARAMETRIC_CLASSES)} move")
    if obj.world_bounds()[0][2] > _FLOOR_EPS:
        raise InputError(f"MoveObject: target {e.target} ({obj.category}) does not stand on the floor")
    riders = _riders(room, obj)
    yaw = obj.yaw if e.yaw is None else float(e.yaw)
    lay = _floor_layout(room, [obj] + riders)
    x0, y0 = obj.T_world_obj[0, 3], obj.T_world_obj[1, 3]
    if e.to is not None:
        cands = [(float(e.to[0]), float(e.to[1]))]
    else:
        if not e.distance > 0:
            raise InputError(f"MoveObject: distance must be > 0, got {e.distance}")
        cands = [(x0 + r * np.cos(a), y0 + r * np.sin(a))
                 for r in (e.distance, e.distance * 1.15, e.distance * 0.9, e.distance * 1.3)
                 for a in np.linspace(0, 2 * np.pi, 24, endpoint=False)]
    for x, y in cands:
        if _fits(lay, obj, x, y, yaw, e.margin):
            _place(obj, riders, x, y, yaw)
            return
    raise InputError(f"MoveObject: no free floor spot for target {e.target} ({obj.category})")


def _remove(room, e: RemoveObject) -> None:
    obj = _resolve(room, e.target, "RemoveObject")
    gone = [obj] + _riders(room, obj)
    room.objects = [o for o in room.objects if not any(o is g for g in gone)]
    room.focus = [o for o in room.focus if not any(o is g for g in gone)]


def _add(room, lib, e: AddObject) -> None:
    from aom_torch.sim.objects import build_object

    if e.category not in NONPARAMETRIC_CLASSES:
        raise InputError(f"AddObject: category must be one of {', '.join(NONPARAMETRIC_CLASSES)}, got {e.category!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(e.seed), 0xADD]))
    obj = build_object(e.category, rng, lib, **({"variant": e.variant} if e.variant else {}))
    lo, _ = obj.local_bounds()
    obj.T_world_obj = M.pose(None, (0.0, 0.0, -float(lo[2])))
    lay = _floor_layout(room, [])
    W, L, _ = room.size
    if e.at is not None:
        cands = [(float(e.at[0]), float(e.at[1]), float(e.yaw or 0.0))]
    else:
        cands = [(float(rng.uniform(0, W)), float(rng.uniform(0, L)),
                  float(rng.uniform(-np.pi, np.pi)) if e.yaw is None else float(e.yaw)) for _ in range(200)]
    for x, y, yaw in cands:
        if _fits(lay, obj, x, y, yaw, e.margin):
            obj.T_world_obj = M.pose(M.rot_z(yaw), (x, y, -float(lo[2])))
            obj.meta["edit"] = "added"
            room.objects.append(obj)
            return
    raise InputError(f"AddObject: no free floor spot for a new {e.category}")


def apply_edits(room, lib, edits: Optional[Sequence[SceneEdit]]) -> list[dict]:
    """Apply ``edits`` in order to a furnished ``room`` (in place); returns :func:`edit_report` rows.

    Target indices refer to the room *before* any edit, so removing target 2 does not renumber
    the target a later edit names.
    """
    if not edits:
        return []
    targets = _targets(room)
    old_footprints = [o.footprint(0.0) for o in _floor_objects(room)]
    report = []
    for i, e in enumerate(edits):
        if isinstance(e, (MoveObject, RemoveObject)):
            if not isinstance(e.target, (int, np.integer)) or not 0 <= int(e.target) < len(targets):
                raise InputError(f"edits[{i}]: target {e.target!r} does not exist; targets 0..{len(targets) - 1}")
            obj = targets[int(e.target)]
            if not any(o is obj for o in room.objects):
                raise InputError(f"edits[{i}]: target {e.target} was removed by an earlier edit")
            before = obj.world_bounds()
            # resolve against the original numbering
            idx = _targets(room).index(obj)
            if isinstance(e, MoveObject):
                _move(room, MoveObject(idx, e.distance, e.to, e.yaw, e.margin))
            else:
                _remove(room, RemoveObject(idx))
            after = obj.world_bounds() if isinstance(e, MoveObject) else None
            report.append({"edit": e.kind, "target": int(e.target), "class": obj.category,
                           "center_before": ((before[0] + before[1]) / 2).tolist(),
                           "center_after": None if after is None else ((after[0] + after[1]) / 2).tolist()})
        elif isinstance(e, AddObject):
            _add(room, lib, e)
            lo, hi = room.objects[-1].world_bounds()
            report.append({"edit": "add", "target": None, "class": e.category, "center_before": None,
                           "center_after": ((lo + hi) / 2).tolist()})
        else:
            raise InputError(f"edits[{i}]: expected MoveObject, RemoveObject or AddObject, got {type(e).__name__}")
    _refresh_floor(room, old_footprints)
    room.edits = report
    return report


def _floor_objects(room) -> list[M.SceneObject]:
    return [o for o in list(room.objects) + [s for s in room.structure
                                             if s.category not in ("structure", "light", "door", "window")]
            if o.world_bounds()[0][2] <= _FLOOR_EPS]


def _refresh_floor(room, old_footprints: list[np.ndarray]) -> None:
    """Clear the old footprints of edited objects from the room's floor raster (the camera path
    planner reads it), then draw every floor-standing object again."""
    lay = room.layout
    if lay is None:
        return
    for fp in old_footprints:
        lay.floor &= ~lay._poly_mask(fp)
    for o in _floor_objects(room):
        lay.occupy_floor(o.footprint(0.0))


def edit_report(room) -> list[dict]:
    """What :func:`apply_edits` did to ``room``: one row per edit (``edit``, ``target``, ``class``,
    ``center_before`` and ``center_after`` of the world box, metres); empty for an unedited room."""
    return list(getattr(room, "edits", []))
