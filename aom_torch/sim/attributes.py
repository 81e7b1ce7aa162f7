"""Attribute labels of simulated objects: Table 1.1 (20) plus the colour attributes of appendix A (10).

Labels are derived, never drawn at random:

* **material** (metal, plastic, cloth, glass, wood, wool, leather): the material kinds of the
  object's parts that cover at least :data:`MATERIAL_MIN_AREA` of its surface;
* **appearance**: ``clear`` (a transparent part, e.g. a glass or PET body), ``shiny`` (a part
  with a strong specular or mirror term), ``text`` (a part printed with glyphs: labels, book
  spines, screens showing text);
* **parts** (furniture_arm/leg/back/seat, screen): the roles of the parts;
* **shape** (2d_boxy, 3d_boxy, round, vertical_cylinder, horizontal_cylinder): the primitive of
  each *major* part (at least :data:`SHAPE_MIN_AREA` of the surface): a box whose smallest side is
  under a quarter of its middle side is 2D boxy, otherwise 3D boxy; a cylinder or lathe solid
  taller than 0.6 of its diameter along its axis is a vertical / horizontal cylinder, a flatter
  one (a disc, a round table top) and a sphere are round;
* **colour** (appendix A): coarse HSV histograms of the object's albedo, sampled uniformly over
  its surface: hue sectors red/yellow/green/cyan/blue/magenta (60 degrees wide, centred on
  0/60/120/180/240/300) need more than 25 % of the samples, value bins black [0, 0.25),
  gray [0.25, 0.5), light [0.5, 0.75), bright [0.75, 1] more than 30 %.

Notes:
    Appendix A counts every ROI pixel in the hue histogram. The hue of an unsaturated or very
    dark colour is undefined (OpenCV returns 0, i.e. red), so here a sample votes for a hue only
    when its saturation is at least 0.25 and its value at least 0.15; it still counts in the
    denominator, as in the appendix.
"""

from __future__ import annotations

from enum import Enum
from typing import Iterable, Mapping, Sequence

import numpy as np

from aom_torch.config import ATTRIBUTES_TABLE_1_1, COLOUR_ATTRIBUTES

__all__ = [
    "ATTRIBUTES", "MATERIAL_ATTRIBUTES", "SHAPE_ATTRIBUTES", "PART_ATTRIBUTES", "APPEARANCE_ATTRIBUTES",
    "COLOUR_ATTRIBUTES", "MaterialKind", "PartRole", "ShapeKind", "colour_attributes", "attribute_vector",
    "shape_attributes", "MATERIAL_MIN_AREA", "SHAPE_MIN_AREA",
]

#: All 30 attribute names in the order of the configuration (Table 1.1 then appendix A).
ATTRIBUTES: tuple[str, ...] = tuple(ATTRIBUTES_TABLE_1_1) + tuple(COLOUR_ATTRIBUTES)
MATERIAL_ATTRIBUTES: tuple[str, ...] = ("metal", "plastic", "cloth", "glass", "wood", "wool", "leather")
SHAPE_ATTRIBUTES: tuple[str, ...] = ("2d_boxy", "3d_boxy", "round", "vertical_cylinder", "horizontal_cylinder")
APPEARANCE_ATTRIBUTES: tuple[str, ...] = ("clear", "shiny", "text")
PART_ATTRIBUTES: tuple[str, ...] = ("furniture_arm", "furniture_leg", "furniture_back", "furniture_seat", "screen")

#: A material counts for the object when its parts cover at least this fraction of the surface.
MATERIAL_MIN_AREA = 0.05
#: A part's primitive shapes the object when it covers at least this fraction of the surface.
SHAPE_MIN_AREA = 0.15

HUE_MIN_FRACTION = 0.25
VALUE_MIN_FRACTION = 0.30
HUE_MIN_SATURATION = 0.25
HUE_MIN_VALUE = 0.15


class MaterialKind(str, Enum):
    """What a surface is made of; the first seven are the material attributes of Table 1.1."""

    METAL = "metal"
    PLASTIC = "plastic"
    CLOTH = "cloth"
    GLASS = "glass"
    WOOD = "wood"
    WOOL = "wool"
    LEATHER = "leather"
    PAPER = "paper"
    PAINT = "paint"
    STONE = "stone"
    CERAMIC = "ceramic"
    FOLIAGE = "foliage"
    SCREEN = "screen"
    EMITTER = "emitter"


class PartRole(str, Enum):
    """What a part is for; arm/leg/back/seat/screen give the part attributes of Table 1.1."""

    SEAT = "seat"
    BACK = "back"
    LEG = "leg"
    ARM = "arm"
    SCREEN = "screen"
    BEZEL = "bezel"
    NECK = "neck"
    STAND = "stand"
    BODY = "body"
    CAP = "cap"
    LABEL = "label"
    TABLETOP = "tabletop"
    APRON = "apron"
    CUSHION = "cushion"
    BASE = "base"
    TREAD = "tread"
    RISER = "riser"
    STRINGER = "stringer"
    PANEL = "panel"
    SHELF = "shelf"
    DOOR = "door"
    HANDLE = "handle"
    POT = "pot"
    FOLIAGE = "foliage"
    STRUCTURE = "structure"
    OTHER = "other"


class ShapeKind(str, Enum):
    """Primitive a part was built from (drives the shape attributes)."""

    BOX = "box"
    CYLINDER = "cylinder"
    LATHE = "lathe"
    SPHERE = "sphere"
    OTHER = "other"


_ROLE_ATTRIBUTE = {
    PartRole.ARM: "furniture_arm",
    PartRole.LEG: "furniture_leg",
    PartRole.BACK: "furniture_back",
    PartRole.SEAT: "furniture_seat",
    PartRole.SCREEN: "screen",
}


def role_attribute(role: PartRole) -> str | None:
    """The part attribute of a role (``leg`` -> ``furniture_leg``), or None."""
    return _ROLE_ATTRIBUTE.get(role)


def material_attribute(kind: MaterialKind) -> str | None:
    """The material attribute of a material kind (``wood`` -> ``wood``), or None (paint, stone...)."""
    return kind.value if kind.value in MATERIAL_ATTRIBUTES else None


def shape_attributes(shape: ShapeKind, dims: Sequence[float], axis: str = "z") -> set[str]:
    """Shape attributes of one primitive.

    Args:
        shape: the primitive.
        dims: box ``(sx, sy, sz)``; cylinder/lathe ``(diameter, length)``; sphere ``(diameter,)``.
        axis: axis of a cylinder or lathe in the object frame (``z`` = vertical).

    >>> sorted(shape_attributes(ShapeKind.BOX, (1.2, 0.8, 0.03)))
    ['2d_boxy']
    >>> sorted(shape_attributes(ShapeKind.CYLINDER, (0.07, 0.3)))
    ['vertical_cylinder']
    """
    if shape == ShapeKind.BOX:
        a, b, _ = sorted(float(d) for d in dims)
        return {"2d_boxy"} if a < 0.25 * b else {"3d_boxy"}
    if shape in (ShapeKind.CYLINDER, ShapeKind.LATHE):
        diameter, length = float(dims[0]), float(dims[1])
        if length < 0.6 * diameter:
            return {"round"}
        return {"vertical_cylinder"} if axis == "z" else {"horizontal_cylinder"}
    if shape == ShapeKind.SPHERE:
        return {"round"}
    return set()


def colour_attributes(rgb: np.ndarray, weights: np.ndarray | None = None) -> dict[str, int]:
    """The 10 HSV colour attributes of appendix A from colour samples.

    Args:
        rgb: ``(N, 3)`` sRGB in [0, 1] (albedo samples or ROI pixels).
        weights: optional ``(N,)`` non-negative weights (e.g. area).
    Returns:
        ``{name: 0 or 1}`` for the names of :data:`COLOUR_ATTRIBUTES`.

    >>> colour_attributes(np.array([[0.9, 0.1, 0.1]]))["red"], colour_attributes(np.array([[0.9, 0.1, 0.1]]))["bright"]
    (1, 1)
    """
    c = np.clip(np.asarray(rgb, dtype=np.float64).reshape(-1, 3), 0.0, 1.0)
    w = np.ones(len(c)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    total = float(w.sum())
    out = {name: 0 for name in COLOUR_ATTRIBUTES}
    if total <= 0 or len(c) == 0:
        return out
    mx, mn = c.max(axis=1), c.min(axis=1)
    v = mx
    s = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-12), 0.0)
    h = _hue_deg(c, mx, mn)
    chromatic = (s >= HUE_MIN_SATURATION) & (v >= HUE_MIN_VALUE)
    sector = np.floor(((h + 30.0) % 360.0) / 60.0).astype(int)
    for i, name in enumerate(("red", "yellow", "green", "cyan", "blue", "magenta")):
        if w[chromatic & (sector == i)].sum() > HUE_MIN_FRACTION * total:
            out[name] = 1
    vbin = np.clip(np.floor(v / 0.25).astype(int), 0, 3)
    for i, name in enumerate(("black", "gray", "light", "bright")):
        if w[vbin == i].sum() > VALUE_MIN_FRACTION * total:
            out[name] = 1
    return out


def _hue_deg(c: np.ndarray, mx: np.ndarray, mn: np.ndarray) -> np.ndarray:
    r, g, b = c[:, 0], c[:, 1], c[:, 2]
    d = np.maximum(mx - mn, 1e-12)
    h = np.where(mx == r, ((g - b) / d) % 6.0, np.where(mx == g, (b - r) / d + 2.0, (r - g) / d + 4.0))
    return (h * 60.0) % 360.0


def attribute_vector(names: Iterable[str], colour: Mapping[str, int] | None = None) -> dict[str, int]:
    """``{attribute: 0/1}`` over all :data:`ATTRIBUTES`, 1 for ``names`` and the colour labels."""
    on = set(names)
    unknown = on - set(ATTRIBUTES)
    if unknown:
        raise ValueError(f"unknown attribute names {sorted(unknown)}")
    out = {a: int(a in on) for a in ATTRIBUTES}
    if colour:
        out.update({k: int(v) for k, v in colour.items()})
    return out
