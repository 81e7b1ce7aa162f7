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
