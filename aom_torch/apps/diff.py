"""Change between two mapping runs of one place: objects added, removed, moved, re-described.

Two maps ``A`` (earlier) and ``B`` (later) in the same world frame are compared object by object.

Stages:
    1. **Match** objects of the same class by the distance between their box centres, one to
       one, with the Hungarian algorithm (``scipy.optimize.linear_sum_assignment``) over the
       cost ``distance`` (metres). Pairs farther apart than ``gate`` cannot match; leaving an
       object unmatched costs ``gate``, so the assignment never trades a close pair for two far
       ones.
    2. **Classify**: an object of A without partner was **removed**, one of B without partner
       was **added** - unless its box centre lies inside the box of an object of its class in
       the other map: then it is a **fragment** of that object (the reconstruction split or
       merged it differently in the two runs), listed apart and not counted as a change. A
       matched pair **moved** when the centres lie more than ``move_threshold`` apart and (with
       ``box_test``) neither centre lies inside the other object's box: a box centre
       reconstructed from other views of the same object shifts by up to about half its size,
       so only moves that carry the object out of its old box are told apart from that noise.
       The distance is reported. A matched pair whose OADs differ by more than
       ``attribute_threshold`` on some attribute **changed** (those attributes, with both
       values, are listed). A pair may be both moved and changed.

Notes:
    The dissertation's worldmodel offered this comparison between runs (§6.2) without a
    method; the gate and thresholds are ours. The default gate of 1.5 m reads a displacement
    of up to 1.5 m as a move of the same object; an object taken away and another of its class
    put down within the gate looks like a move (nothing in a class-level map tells the two
    apart but the OAD, which ``attribute_threshold`` then reports).

>>> from aom_torch.mapping.objects import AttributedObjectMap, Box3D
>>> a, b = AttributedObjectMap(), AttributedObjectMap()
>>> for m, x in ((a, 0.0), (b, 0.5)):
...     o = m.new_object("chair"); o.model.box = Box3D([x, 0, 0.4], [0.5, 0.5, 0.8]); o.modeled = True
>>> d = diff_maps(a, b)
>>> [(c.kind, round(c.distance, 2)) for c in d.changes]
[('moved', 0.5)]
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from aom_torch.core.errors import InputError
from aom_torch.mapping.objects import AttributedObjectMap, ObjectModel

__all__ = ["ObjectChange", "MapDiff", "diff_maps", "format_diff", "diff_to_json"]


@dataclass
class ObjectChange:
    """One reported change.

    Attributes:
        kind: ``"added"``, ``"removed"``, ``"moved"`` or ``"changed"``.
        class_name: the object's class.
        id_a, id_b: ids in map A and B (None where the object is absent).
        center_a, center_b: box centres, metres (None where absent).
        distance: centre distance for matched pairs, metres (None otherwise).
        attributes: ``(name, value_a, value_b)`` of the attributes that changed (``changed``).
    """

    kind: str
    class_name: str
    id_a: Optional[int] = None
    id_b: Optional[int] = None
    center_a: Optional[tuple[float, float, float]] = None
    center_b: Optional[tuple[float, float, float]] = None
    distance: Optional[float] = None
    attributes: list[tuple[str, float, float]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        def vec(v):
            return None if v is None else [round(float(x), 4) for x in v]

        return {"kind": self.kind, "class": self.class_name, "id_a": self.id_a, "id_b": self.id_b,
                "center_a": vec(self.center_a), "center_b": vec(self.center_b),
                "distance": None if self.distance is None else round(self.distance, 4),
                "attributes": [{"name": n, "a": round(va, 4), "b": round(vb, 4)} for n, va, vb in self.attributes]}


@dataclass
class MapDiff:
    """Result of :func:`diff_maps`: the changes, the unchanged pairs ``(id_a, id_b)``, the settings."""

    changes: list[ObjectChange]
    unchanged: list[tuple[int, int]]
    settings: dict[str, float]
    fragments: list[ObjectChange] = field(default_factory=list)
    """Unmatched objects inside a box of their class in the other map (kind ``"fragment"``)."""

    def of_kind(self, kind: str) -> list[ObjectChange]:
        return [c for c in self.changes if c.kind == kind]

    @property
    def added(self) -> list[ObjectChange]:
        return self.of_kind("added")

    @property
    def removed(self) -> list[ObjectChange]:
        return self.of_kind("removed")

    @property
    def moved(self) -> list[ObjectChange]:
        return self.of_kind("moved")

    @property
    def changed(self) -> list[ObjectChange]:
        return self.of_kind("changed")


def _centre(o: ObjectModel) -> Optional[np.ndarray]:
    box = o.current_box()
    return None if box is None else np.asarray(box.center, dtype=np.float64)


def _inside(p: np.ndarray, o: ObjectModel) -> bool:
    box = o.current_box()
    if box is None:
        return False
    lo, hi = box.aabb()
    return bool(np.all(p >= lo) and np.all(p <= hi))


def _attr_changes(a: ObjectModel, b: ObjectModel, threshold: float) -> list[tuple[str, float, float]]:
    oa, ob = a.model.oad, b.model.oad
    if oa is None or ob is None or oa.count == 0 or ob.count == 0:
        return []
    va, vb = oa.as_dict(), ob.as_dict()
    out = [(n, va[n], vb[n]) for n in oa.names if n in vb and abs(va[n] - vb[n]) > threshold]
    return sorted(out, key=lambda t: -abs(t[1] - t[2]))


def _match(ca: np.ndarray, cb: np.ndarray, gate: float) -> list[tuple[int, int]]:
    """One-to-one pairs ``(i, j)`` minimising the total distance, pairs beyond ``gate`` excluded;
    an unmatched object costs ``gate`` (augmented square assignment)."""
    na, nb = len(ca), len(cb)
    if na == 0 or nb == 0:
        return []
    d = np.linalg.norm(ca[:, None, :] - cb[None, :, :], axis=-1)
    big = 1e6
    n = na + nb
    cost = np.full((n, n), big)
    cost[:na, :nb] = np.where(d <= gate, d, big)
    cost[:na, nb:] = np.where(np.eye(na) > 0, gate, big)          # A_i left unmatched
    cost[na:, :nb] = np.where(np.eye(nb) > 0, gate, big)          # B_j left unmatched
    cost[na:, nb:] = 0.0
    rows, cols = linear_sum_assignment(cost)
    return [(int(i), int(j)) for i, j in zip(rows, cols) if i < na and j < nb and d[i, j] <= gate]


def diff_maps(a: AttributedObjectMap, b: AttributedObjectMap, gate: float = 1.5, move_threshold: float = 0.15,
              attribute_threshold: float = 0.5, box_test: bool = True, any_class_fragments: bool = False) -> MapDiff:
    """Compare map ``a`` (earlier run) with map ``b`` (later run); see the module docstring.

    Args:
        gate: largest centre distance, metres, at which two objects of a class can be the same.
        move_threshold: a matched pair farther apart than this, metres, moved.
        attribute_threshold: an OAD value that differs by more than this changed.
        box_test: a move must also carry each centre out of the other object's box, and an
            unmatched object inside a box of its class in the other map is a fragment.
        any_class_fragments: an unmatched object inside the box of an object of *another* class
            in the other map, a box at least 4 times its volume, is a fragment too (the other run
            merged it into that object); off by default, since it also hides an object replaced
            by a larger one of another class.
    Returns:
        The :class:`MapDiff`: changes ordered removed, added, moved, changed (by class, id).
    """
    if not gate > 0:
        raise InputError(f"gate must be > 0 metres, got {gate}")
    if not 0 <= move_threshold < gate:
        raise InputError(f"move threshold must lie in [0, gate = {gate}), got {move_threshold}")
    if not 0 < attribute_threshold <= 1:
        raise InputError(f"attribute threshold must lie in (0, 1], got {attribute_threshold}")
    if a.frame != b.frame:
        raise InputError(f"the maps are in different frames ({a.frame!r}, {b.frame!r})")
    def host_of(p: np.ndarray, obj: ObjectModel, cls: str, others: AttributedObjectMap) -> Optional[ObjectModel]:
        if not box_test:
            return None
        vol = float(np.prod(obj.current_box().size))
        for x in others.objects:
            if x.class_name == cls and _inside(p, x):
                return x
        if any_class_fragments:
            for x in others.objects:
                if x.class_name != cls and x.current_box() is not None and _inside(p, x) \
                        and float(np.prod(x.current_box().size)) >= 4 * vol:
                    return x
        return None

    changes: list[ObjectChange] = []
    fragments: list[ObjectChange] = []
    unchanged: list[tuple[int, int]] = []
    classes = sorted({o.class_name for o in a.objects} | {o.class_name for o in b.objects})
    for cls in classes:
        oa = [o for o in a.objects if o.class_name == cls and _centre(o) is not None]
        ob = [o for o in b.objects if o.class_name == cls and _centre(o) is not None]
        ca = np.array([_centre(o) for o in oa]).reshape(-1, 3)
        cb = np.array([_centre(o) for o in ob]).reshape(-1, 3)
        pairs = _match(ca, cb, gate)
        ia, ib = {i for i, _ in pairs}, {j for _, j in pairs}
        for i, o in enumerate(oa):
            if i not in ia:
                host = host_of(ca[i], o, cls, b)
                rec = ObjectChange("removed" if host is None else "fragment", cls, id_a=o.id, center_a=tuple(ca[i]),
                                   id_b=None if host is None else host.id)
                (changes if host is None else fragments).append(rec)
        for j, o in enumerate(ob):
            if j not in ib:
                host = host_of(cb[j], o, cls, a)
                rec = ObjectChange("added" if host is None else "fragment", cls, id_b=o.id, center_b=tuple(cb[j]),
                                   id_a=None if host is None else host.id)
                (changes if host is None else fragments).append(rec)
        for i, j in pairs:
            dist = float(np.linalg.norm(ca[i] - cb[j]))
            base = dict(class_name=cls, id_a=oa[i].id, id_b=ob[j].id, center_a=tuple(ca[i]), center_b=tuple(cb[j]),
                        distance=dist)
            attrs = _attr_changes(oa[i], ob[j], attribute_threshold)
            moved = dist > move_threshold and not (box_test and (_inside(ca[i], ob[j]) or _inside(cb[j], oa[i])))
            if moved:
                changes.append(ObjectChange("moved", **base))
            if attrs:
                changes.append(ObjectChange("changed", attributes=attrs, **base))
            if not moved and not attrs:
                unchanged.append((oa[i].id, ob[j].id))
    order = {"removed": 0, "added": 1, "moved": 2, "changed": 3}
    changes.sort(key=lambda c: (order[c.kind], c.class_name, c.id_a if c.id_a is not None else -1,
                                c.id_b if c.id_b is not None else -1))
    return MapDiff(changes, sorted(unchanged), {"gate": gate, "move_threshold": move_threshold,
                                                "attribute_threshold": attribute_threshold,
                                                "box_test": box_test, "any_class_fragments": any_class_fragments},
                   fragments)


def _vec(v: Optional[Sequence[float]]) -> str:
    return "-" if v is None else "(" + ", ".join(f"{x:.2f}" for x in v) + ")"


def format_diff(d: MapDiff, max_attributes: int = 4) -> str:
    """A plain-text table of the changes, then a one-line summary."""
    head = ["change", "class", "id A", "id B", "centre A (m)", "centre B (m)", "distance", "attributes (A -> B)"]
    rows = []
    for c in d.changes:
        attrs = ", ".join(f"{n} {va:.2f}->{vb:.2f}" for n, va, vb in c.attributes[:max_attributes])
        if len(c.attributes) > max_attributes:
            attrs += f", +{len(c.attributes) - max_attributes}"
        rows.append([c.kind, c.class_name, "-" if c.id_a is None else str(c.id_a),
                     "-" if c.id_b is None else str(c.id_b), _vec(c.center_a), _vec(c.center_b),
                     "-" if c.distance is None else f"{c.distance:.2f} m", attrs or "-"])
    lines = []
    if rows:
        widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
        lines.append("  ".join(h.ljust(w) for h, w in zip(head, widths)).rstrip())
        lines += ["  ".join(x.ljust(w) for x, w in zip(r, widths)).rstrip() for r in rows]
    lines.append(f"{len(d.removed)} removed, {len(d.added)} added, {len(d.moved)} moved, "
                 f"{len(d.changed)} with changed attributes, {len(d.unchanged)} unchanged"
                 + (f"; {len(d.fragments)} fragment(s) inside an object of the other map, not counted: "
                    + ", ".join(f"{c.class_name} {'A' if c.center_a is not None else 'B'}"
                                f"{c.id_a if c.center_a is not None else c.id_b}" for c in d.fragments)
                    if d.fragments else ""))
    return "\n".join(lines)


def diff_to_json(d: MapDiff) -> str:
    return json.dumps({"settings": d.settings, "changes": [c.to_json() for c in d.changes],
                       "fragments": [c.to_json() for c in d.fragments],
                       "unchanged": [list(p) for p in d.unchanged]}, indent=1)
