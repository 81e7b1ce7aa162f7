"""Object class names (PASCAL VOC style) and accepted aliases (COCO)."""

from __future__ import annotations

from typing import Optional, Sequence

from aom_torch.core.errors import InputError

NONPARAMETRIC_CLASSES: tuple[str, ...] = ("bottle", "chair", "sofa", "diningtable", "tvmonitor")
PARAMETRIC_CLASSES: tuple[str, ...] = ("stairway",)
CLASSES: tuple[str, ...] = NONPARAMETRIC_CLASSES + PARAMETRIC_CLASSES

ALIASES: dict[str, str] = {
    "couch": "sofa",
    "dining table": "diningtable",
    "dining_table": "diningtable",
    "table": "diningtable",
    "tv": "tvmonitor",
    "tv_monitor": "tvmonitor",
    "monitor": "tvmonitor",
    "stairs": "stairway",
    "staircase": "stairway",
    "stair": "stairway",
}


def canonical_class(name: str, classes: Sequence[str] = CLASSES, source: Optional[str] = None,
                    line: Optional[int] = None) -> str:
    """Return the canonical class name for ``name`` (case-insensitive, aliases accepted).

    >>> canonical_class("Couch")
    'sofa'
    """
    if not isinstance(name, str):
        raise InputError(f"class must be a string, got {type(name).__name__}", source, line)
    key = name.strip().lower()
    key = ALIASES.get(key, key)
    if key not in classes:
        raise InputError(f"unknown class {name!r}; known classes: {', '.join(classes)}", source, line)
    return key


#: The smallest instance of each non-parametric class, metres, as the sides of its box:
#: ``(short horizontal side, long horizontal side, height)``. A chair's seat is at least about
#: 0.38 x 0.40 m and its back reaches 0.75 m or more; a screen is at least about 0.36 m wide and
#: 0.25 m high (a thin panel: no bound across it); a sofa seats two (0.7 x 0.9 m, 0.6 m high at
#: the back); a dining table is at least 0.6 x 0.7 m (its height is not bounded: jittered boxes
#: cut tables); bottles are not bounded (a clear bottle's model holds only the few pixels with
#: depth). The simulator's instances are all larger (``aom_torch.sim.objects``).
MIN_CLASS_SIZE: dict[str, tuple[float, float, float]] = {
    "chair": (0.38, 0.40, 0.75),
    "tvmonitor": (0.0, 0.36, 0.25),
    "sofa": (0.7, 0.9, 0.6),
    "diningtable": (0.6, 0.7, 0.0),
    "bottle": (0.0, 0.0, 0.0),
}


def size_implausibility(class_name: str, size: Sequence[float], fraction: float, up_axis: int = 2) -> str:
    """Why a model box of ``size`` (three sides, metres) is too small to be an object of its class;
    ``""`` when it is not.

    The box must reach ``fraction`` of :data:`MIN_CLASS_SIZE` on each side (sorted horizontal
    sides, then the height along ``up_axis``). A model that does not is a piece of something
    (a chair's leg, a strip of wall beside a chair) rather than a partial view of the object:
    a third of the smallest chair's seat is 13 cm. Classes without an entry, and ``fraction``
    0, are never implausible.

    >>> size_implausibility("chair", (0.04, 0.05, 0.48), 1 / 3)
    'short horizontal side 0.04 m < 0.13 m'
    >>> size_implausibility("chair", (0.44, 0.2, 0.65), 1 / 3)
    ''
    """
    low = MIN_CLASS_SIZE.get(class_name)
    if low is None or fraction <= 0:
        return ""
    s = [float(v) for v in size]
    height = s[up_axis]
    short, long_ = sorted(v for i, v in enumerate(s) if i != up_axis)
    for name, have, need in (("short horizontal side", short, low[0]), ("long horizontal side", long_, low[1]),
                             ("height", height, low[2])):
        if have < fraction * need:
            return f"{name} {have:.2f} m < {fraction * need:.2f} m"
    return ""
