"""A scene graph of an attributed object map: objects, stairways, rooms and on / near / in relations.

The graph is a ``networkx.MultiDiGraph`` (several relations may link the same pair; the edge key
is the relation) written as networkx node-link JSON, so that::

    G = networkx.node_link_graph(json.load(open("graph.json")))

gives it back. Nodes (``id`` and attributes):

* ``object:<id>`` — ``kind: "object"``, ``class``, ``box`` (``center``, ``size`` metres; world
  axis-aligned), ``observations``, ``attributes`` (OAD values), ``top_attributes``;
* ``stairway:<id>`` — ``kind: "stairway"``, ``box`` with ``yaw_deg``, ``parameters``,
  ``traversable``;
* ``room:<n>`` — ``kind: "room"``, ``label`` (a place category, or None until one is known), and
  ``box``: the union of its members' boxes. Without room information the map is one room.

Edges (``relation`` attribute = edge key):

* ``A -on-> B``: A's bottom face lies within ``on_tolerance`` of B's top face, A's top is above
  B's top, and at least ``on_min_overlap`` of A's footprint lies over B's footprint; of several
  such B, the one with the smallest gap (ties: the higher top) is kept — a thing stands on one
  support. ``gap`` = A bottom - B top (m).
* ``A -near-> B`` and ``B -near-> A``: centre distance below ``near_distance`` (``distance``, m).
* ``A -in-> room``: every object and stairway is in the room whose footprint holds its centre
  (the single room when there is no room information).

Boxes of yawed stairways are compared through their axis-aligned hulls.

Notes:
    networkx >= 3.4 reads the edge list from ``"edges"`` (older releases from ``"links"``); the
    file carries both keys with the same list, so any networkx 2.x / 3.x loads it with its
    default arguments.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.mapping.objects import AttributedObjectMap, Box3D

__all__ = ["GraphObject", "GraphSettings", "Room", "build_scene_graph", "is_on", "objects_from_map",
           "scene_graph_data", "write_scene_graph", "load_scene_graph"]

GRAPH_FORMAT = "aom_torch.scene_graph/1"


def _nx():
    try:
        import networkx
    except ModuleNotFoundError:
        raise InputError("the scene graph needs networkx: pip install networkx (or aom-torch[viz])") from None
    return networkx


@dataclass(frozen=True)
class GraphSettings:
    """Thresholds of the relations."""

    on_tolerance: float = 0.05
    """Largest |A bottom - B top| (m) for ``A on B``."""
    on_min_overlap: float = 0.5
    """Smallest share of A's footprint over B's footprint for ``A on B``."""
    near_distance: float = 1.0
    """``A near B`` when their box centres are closer than this (m)."""
    top_attributes: int = 3
    """Attributes listed in a node's ``top_attributes``."""

    def __post_init__(self) -> None:
        for name in ("on_tolerance", "near_distance"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"scene graph {name} must be a number >= 0, got {v!r}")
        if not (0.0 <= self.on_min_overlap <= 1.0):
            raise InputError(f"scene graph on_min_overlap must lie in [0, 1], got {self.on_min_overlap!r}")


@dataclass(frozen=True)
class GraphObject:
    """One object (or stairway) of the map, as the graph sees it."""

    id: int
    class_name: str
    box: Box3D
    observations: int = 0
    attributes: dict[str, float] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    traversable: Optional[bool] = None

    @property
    def stairway(self) -> bool:
        return self.class_name == "stairway"

    @property
    def node(self) -> str:
        return f"{'stairway' if self.stairway else 'object'}:{self.id}"


@dataclass(frozen=True)
class Room:
    """A room: an id, a place label (or None) and its floor footprint ``(x0, y0, x1, y1)`` (None: everything)."""

    id: int = 0
    label: Optional[str] = None
    footprint: Optional[tuple[float, float, float, float]] = None

    def holds(self, xy: np.ndarray) -> bool:
        if self.footprint is None:
            return True
        x0, y0, x1, y1 = self.footprint
        return bool(x0 <= xy[0] <= x1 and y0 <= xy[1] <= y1)


def objects_from_map(amap: AttributedObjectMap, include_tentative: bool = False) -> list[GraphObject]:
    """The boxed objects of a map (modeled ones, tentative ones too if asked)."""
    out = []
    for o in amap.objects:
        if not (o.modeled or include_tentative):
            continue
        box = o.current_box()
        if box is None:
            continue
        attrs = {} if o.model.oad is None else {k: float(v) for k, v in o.model.oad.as_dict().items()}
        params = dict(o.model.parameters) if o.parametric else {}
        out.append(GraphObject(o.id, o.class_name, box, int(o.number_of_observations), attrs, params,
                               o.model.traversable if o.parametric else None))
    return out


def _footprint(box: Box3D) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = box.aabb()
    return lo, hi


def is_on(a: Box3D, b: Box3D, tolerance: float = 0.05, min_overlap: float = 0.5) -> Optional[float]:
    """The gap (A bottom - B top, m) when A stands on B, else None (see the module docstring).

    >>> table = Box3D([0.5, 0.5, 0.375], [1.0, 1.0, 0.75])
    >>> cup = Box3D([0.5, 0.5, 0.8], [0.1, 0.1, 0.1])
    >>> round(is_on(cup, table), 6), is_on(table, cup)
    (0.0, None)
    """
    a_lo, a_hi = _footprint(a)
    b_lo, b_hi = _footprint(b)
    gap = float(a_lo[2] - b_hi[2])
    if abs(gap) > tolerance or not a_hi[2] > b_hi[2]:
        return None
    ox = min(a_hi[0], b_hi[0]) - max(a_lo[0], b_lo[0])
    oy = min(a_hi[1], b_hi[1]) - max(a_lo[1], b_lo[1])
    if ox <= 0 or oy <= 0:
        return None
    area = float((a_hi[0] - a_lo[0]) * (a_hi[1] - a_lo[1]))
    share = 1.0 if area <= 0 else float(ox * oy) / area
    return gap if share >= min_overlap else None


def _r(v: Any, nd: int = 6) -> Any:
    if isinstance(v, dict):
        return {k: _r(x, nd) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_r(x, nd) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return round(float(v), nd) if math.isfinite(float(v)) else None
    return v


def build_scene_graph(objects: Sequence[GraphObject] | AttributedObjectMap, settings: GraphSettings = GraphSettings(),
                      rooms: Optional[Sequence[Room]] = None):
    """The scene graph (``networkx.MultiDiGraph``) of a map's objects.

    Args:
        objects: a map (its modeled objects are used) or :class:`GraphObject` records.
        settings: relation thresholds.
        rooms: known rooms; None: one room (``room:0``, label None) holding everything.
    Returns:
        ``networkx.MultiDiGraph``; graph attributes ``format``, ``frame`` and ``settings``.
    """
    nx = _nx()

    frame = "world"
    if isinstance(objects, AttributedObjectMap):
        frame = objects.frame
        objects = objects_from_map(objects)
    objs = list(objects)
    rooms = list(rooms) if rooms else [Room()]
    g = nx.MultiDiGraph(format=GRAPH_FORMAT, frame=frame,
                        settings={"on_tolerance": settings.on_tolerance, "on_min_overlap": settings.on_min_overlap,
                                  "near_distance": settings.near_distance})
    for o in objs:
        box = {"center": _r(o.box.center), "size": _r(o.box.size)}
        if o.box.yaw != 0.0:
            box["yaw_deg"] = _r(math.degrees(o.box.yaw), 4)
        attrs: dict[str, Any] = {"kind": "stairway" if o.stairway else "object", "class": o.class_name,
                                 "object_id": int(o.id), "box": box, "observations": int(o.observations)}
        if o.stairway:
            attrs["parameters"] = _r(o.parameters)
            attrs["traversable"] = o.traversable
        else:
            attrs["attributes"] = _r(o.attributes)
            top = sorted(o.attributes.items(), key=lambda kv: (-kv[1], kv[0]))[: settings.top_attributes]
            attrs["top_attributes"] = [k for k, _ in top]
        g.add_node(o.node, **attrs)

    members: dict[int, list[GraphObject]] = {r.id: [] for r in rooms}
    for o in objs:
        room = next((r for r in rooms if r.holds(o.box.center[:2])), None)
        if room is not None:
            members[room.id].append(o)
    for r in rooms:
        box = None
        if members[r.id]:
            lo = np.min([m.box.aabb()[0] for m in members[r.id]], axis=0)
            hi = np.max([m.box.aabb()[1] for m in members[r.id]], axis=0)
            box = {"center": _r((lo + hi) / 2), "size": _r(hi - lo)}
        g.add_node(f"room:{r.id}", kind="room", label=r.label, room_id=int(r.id), box=box,
                   footprint=None if r.footprint is None else _r(list(r.footprint)))
        for m in members[r.id]:
            g.add_edge(m.node, f"room:{r.id}", key="in", relation="in")

    for a in objs:
        best: Optional[tuple[float, float, GraphObject]] = None
        for b in objs:
            if b is a:
                continue
            gap = is_on(a.box, b.box, settings.on_tolerance, settings.on_min_overlap)
            if gap is not None:
                cand = (abs(gap), -float(b.box.aabb()[1][2]), b)
                if best is None or cand[:2] < best[:2]:
                    best = cand
        if best is not None:
            gap = float(a.box.aabb()[0][2] - best[2].box.aabb()[1][2])
            g.add_edge(a.node, best[2].node, key="on", relation="on", gap=_r(gap))
    for i, a in enumerate(objs):
        for b in objs[i + 1:]:
            d = float(np.linalg.norm(a.box.center - b.box.center))
            if d < settings.near_distance:
                g.add_edge(a.node, b.node, key="near", relation="near", distance=_r(d))
                g.add_edge(b.node, a.node, key="near", relation="near", distance=_r(d))
    return g


def scene_graph_data(graph) -> dict[str, Any]:
    """Node-link data of ``graph`` (with both ``edges`` and ``links`` keys, see the Notes above)."""
    nx = _nx()

    try:
        data = nx.node_link_data(graph, edges="edges")
    except TypeError:  # networkx < 3.4 has no ``edges`` argument
        data = nx.node_link_data(graph)
        data["edges"] = data["links"]
    data["links"] = data["edges"]
    return data


def write_scene_graph(graph, path: PathLike) -> Path:
    """Write the node-link JSON of ``graph`` to ``path`` (atomically)."""
    p = Path(path)
    if p.is_dir():
        raise InputError("scene graph output must be a file, not a folder", p)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(scene_graph_data(graph), indent=1), encoding="utf-8")
    os.replace(tmp, p)
    return p


def load_scene_graph(path: PathLike):
    """Read a scene-graph JSON back into a ``networkx.MultiDiGraph``."""
    nx = _nx()

    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("scene graph file is missing", p) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"scene graph file is not valid JSON ({exc})", p) from None
    if not isinstance(data, dict) or "nodes" not in data:
        raise InputError("not a node-link scene graph (no 'nodes')", p)
    return nx.node_link_graph(data)
