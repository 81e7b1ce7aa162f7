"""Room styles: per-room-type material and colour distributions (the place dataset of appendix A).

Real rooms differ not only in which objects they hold but in what those objects are made of: a
kitchen's stools and fittings are chrome, steel and white or red plastic; an office's chairs are
black or grey cloth on plastic and painted metal; a lounge's sofas are brown leather or warm
cloth on wooden legs; a bedroom's are soft cloth and wool in light colours; a dining room's
furniture is wood. A :class:`RoomStyle` writes such a distribution down, per material *family*,
and :func:`active_style` makes the simulator follow it while a room is built.

How a style acts (in :func:`aom_torch.sim.materials.make_material`): when a style is active and an
object asks for a preset of a family below, the preset is redrawn within the family with
probability proportional to ``style weight x affinity`` (affinity 1 within the requested preset's
sub-group - woods, metals, plastics - and :attr:`RoomStyle.cross` across sub-groups, so a metal
can becomes wood only rarely), and when the style gives a palette for the resulting preset, the
colour is drawn from it (overriding the recipe's colour). Presets outside the families (walls,
floors, screens, labels, paper...) are untouched. With no active style nothing changes, and the
generator's draws are exactly those of an unstyled world.

Families::

    upholstery   cloth, leather, wool
    rigid        wood, wood_painted | metal_brushed, metal_chrome, metal_painted | plastic, plastic_glossy
    clear        glass_clear, glass_green, glass_amber, glass_blue, plastic_clear

Notes:
    The weights were written from what such rooms commonly look like (catalogue furniture,
    building stairwells and corridors), *before* any place-categorization result on the styled
    dataset was seen, and are not tuned on results (docs/apps/places.md).

>>> import numpy as np
>>> from aom_torch.sim.materials import make_material
>>> with active_style("kitchen"):
...     m = make_material(np.random.default_rng(0), "wood")      # kitchens are mostly chrome / steel / plastic
>>> m.name.split("/")[0] in FAMILIES["rigid"]
True
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Iterator, Optional, Union

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.sim.materials import ACTIVE_STYLE, PALETTES

__all__ = ["RoomStyle", "STYLES", "FAMILIES", "SUBGROUPS", "PRESET_PALETTE", "family_of", "get_style",
           "active_style"]

FAMILIES: dict[str, tuple[str, ...]] = {
    "upholstery": ("cloth", "leather", "wool"),
    "rigid": ("wood", "wood_painted", "metal_brushed", "metal_chrome", "metal_painted", "plastic", "plastic_glossy"),
    "clear": ("glass_clear", "glass_green", "glass_amber", "glass_blue", "plastic_clear"),
}
"""Material families: a style may replace a preset by another of the same family only."""

SUBGROUPS: dict[str, str] = {
    "cloth": "upholstery", "leather": "upholstery", "wool": "upholstery",
    "wood": "wood", "wood_painted": "wood",
    "metal_brushed": "metal", "metal_chrome": "metal", "metal_painted": "metal",
    "plastic": "plastic", "plastic_glossy": "plastic",
    "glass_clear": "clear", "glass_green": "clear", "glass_amber": "clear", "glass_blue": "clear",
    "plastic_clear": "clear",
}
"""Sub-group of each family member; replacing across sub-groups is damped by :attr:`RoomStyle.cross`."""

PRESET_PALETTE: dict[str, str] = {
    "cloth": "cloth", "leather": "leather", "wool": "wool", "wood": "wood", "wood_painted": "painted",
    "metal_brushed": "metal", "metal_chrome": "metal", "metal_painted": "metal", "plastic": "plastic",
    "plastic_glossy": "plastic", "ceramic": "ceramic",
}
"""The :data:`~aom_torch.sim.materials.PALETTES` table a preset's colour names come from."""


def family_of(preset: str) -> Optional[str]:
    """The family of a preset, or None (a preset no style replaces)."""
    for fam, members in FAMILIES.items():
        if preset in members:
            return fam
    return None


@dataclass(frozen=True)
class RoomStyle:
    """Material and colour distribution of one room type.

    Attributes:
        name: the room type.
        presets: per family, weights over its presets (need not sum to 1; missing presets weigh 0).
        colours: per preset, weights over colour names of its palette (:data:`PRESET_PALETTE`);
            a preset not listed keeps the recipe's colour.
        cross: affinity of a replacement across sub-groups (wood / metal / plastic), in [0, 1].
    """

    name: str
    presets: dict = field(default_factory=dict)
    colours: dict = field(default_factory=dict)
    cross: float = 0.35

    def __post_init__(self) -> None:
        for fam, w in self.presets.items():
            if fam not in FAMILIES:
                raise InputError(f"style {self.name}: unknown family {fam!r}; known: {', '.join(FAMILIES)}")
            bad = [p for p in w if p not in FAMILIES[fam]]
            if bad or any(float(v) < 0 for v in w.values()) or sum(float(v) for v in w.values()) <= 0:
                raise InputError(f"style {self.name}: family {fam} needs non-negative weights over "
                                 f"{FAMILIES[fam]}, got {dict(w)}")
        for p, w in self.colours.items():
            if p not in PRESET_PALETTE:
                raise InputError(f"style {self.name}: colours for {p!r}, which has no palette; "
                                 f"known: {', '.join(PRESET_PALETTE)}")
            bad = [c for c in w if c not in PALETTES[PRESET_PALETTE[p]]]
            if bad or any(float(v) < 0 for v in w.values()) or sum(float(v) for v in w.values()) <= 0:
                raise InputError(f"style {self.name}: colours of {p} must weigh names of palette "
                                 f"{PRESET_PALETTE[p]!r}; bad: {bad or dict(w)}")
        if not 0.0 <= float(self.cross) <= 1.0:
            raise InputError(f"style {self.name}: cross must lie in [0, 1], got {self.cross}")

    def preset_probabilities(self, requested: str) -> dict[str, float]:
        """The distribution of the preset that replaces ``requested`` (``{requested: 1}`` outside the families)."""
        fam = family_of(requested)
        if fam is None or fam not in self.presets:
            return {requested: 1.0}
        w = {p: float(self.presets[fam].get(p, 0.0)) * (1.0 if SUBGROUPS[p] == SUBGROUPS[requested] else self.cross)
             for p in FAMILIES[fam]}
        total = sum(w.values())
        if total <= 0:  # the style gives the requested sub-group no weight and cross is 0
            return {requested: 1.0}
        return {p: v / total for p, v in w.items() if v > 0}

    def remap(self, rng: np.random.Generator, preset: str, colour: Optional[str]) -> tuple[str, Optional[str]]:
        """The preset and colour to build instead of ``(preset, colour)``, drawn from ``rng``."""
        probs = self.preset_probabilities(preset)
        if len(probs) > 1:
            names = list(probs)
            preset = names[int(rng.choice(len(names), p=np.asarray([probs[n] for n in names])))]
        cw = self.colours.get(preset)
        if cw:
            names = list(cw)
            p = np.asarray([float(cw[n]) for n in names])
            colour = names[int(rng.choice(len(names), p=p / p.sum()))]
        return preset, colour


def _style(name, upholstery, rigid, clear, colours, cross=0.35) -> RoomStyle:
    return RoomStyle(name, {"upholstery": upholstery, "rigid": rigid, "clear": clear}, colours, cross)


# Written from what such rooms look like (before any result on the styled dataset): see the module docstring.
STYLES: dict[str, RoomStyle] = {s.name: s for s in [
    _style("office",
           {"cloth": 0.75, "leather": 0.2, "wool": 0.05},
           {"plastic": 0.3, "metal_painted": 0.25, "metal_brushed": 0.15, "metal_chrome": 0.1, "wood": 0.1,
            "wood_painted": 0.05, "plastic_glossy": 0.05},
           {"plastic_clear": 0.6, "glass_clear": 0.3, "glass_green": 0.05, "glass_amber": 0.05},
           {"cloth": {"charcoal": 3, "gray": 3, "black": 2, "navy": 2, "blue": 1},
            "leather": {"black": 4, "gray": 1},
            "plastic": {"black": 3, "gray": 3, "white": 2, "beige": 1},
            "plastic_glossy": {"black": 2, "gray": 1, "white": 1},
            "metal_painted": {"black": 3, "white": 1},
            "wood": {"light_oak": 2, "birch": 2, "oak": 1},
            "wood_painted": {"gray": 2, "white": 2, "light_gray": 1, "charcoal": 1}}),
    _style("lounge",
           {"leather": 0.45, "cloth": 0.4, "wool": 0.15},
           {"wood": 0.55, "wood_painted": 0.1, "metal_brushed": 0.1, "metal_painted": 0.1, "metal_chrome": 0.05,
            "plastic": 0.05, "plastic_glossy": 0.05},
           {"glass_amber": 0.35, "glass_green": 0.3, "glass_clear": 0.3, "glass_blue": 0.05},
           {"leather": {"dark_brown": 3, "tan": 3, "cognac": 2, "black": 1},
            "cloth": {"beige": 2, "brown": 2, "cream": 1, "mustard": 1, "olive": 1, "green": 1, "burgundy": 1},
            "wool": {"cream": 2, "mustard": 1, "gray": 1},
            "wood": {"walnut": 3, "oak": 2, "teak": 2, "cherry": 1, "dark_stain": 1},
            "wood_painted": {"cream": 1, "beige": 1, "sage": 1},
            "metal_brushed": {"brass": 2, "copper": 1},
            "metal_painted": {"black": 1}}),
    _style("kitchen",
           {"leather": 0.5, "cloth": 0.4, "wool": 0.1},
           {"metal_chrome": 0.3, "metal_brushed": 0.25, "plastic_glossy": 0.15, "plastic": 0.15, "wood_painted": 0.1,
            "wood": 0.05, "metal_painted": 0.05},
           {"plastic_clear": 0.35, "glass_clear": 0.35, "glass_green": 0.15, "glass_amber": 0.15},
           {"leather": {"white": 2, "oxblood": 1, "black": 1},
            "cloth": {"red": 2, "white": 2, "gray": 1},
            "wool": {"red": 1, "cream": 1},
            "metal_brushed": {"steel": 3, "aluminium": 2},
            "metal_painted": {"white": 2, "red": 1},
            "plastic": {"white": 3, "red": 2, "yellow": 1},
            "plastic_glossy": {"white": 3, "red": 2},
            "wood_painted": {"white": 3},
            "wood": {"birch": 1, "pine": 1},
            "ceramic": {"white": 3, "cream": 1, "blue": 1}}),
    _style("corridor",
           {"cloth": 0.7, "leather": 0.3},
           {"metal_painted": 0.45, "plastic": 0.25, "metal_brushed": 0.15, "wood": 0.05, "wood_painted": 0.05,
            "metal_chrome": 0.05},
           {"plastic_clear": 0.7, "glass_clear": 0.3},
           {"cloth": {"gray": 2, "blue": 2, "charcoal": 1, "navy": 1},
            "leather": {"black": 1, "gray": 1},
            "metal_painted": {"black": 2, "white": 2, "red": 1},
            "plastic": {"gray": 2, "black": 1, "blue": 1, "orange": 1}}),
    _style("bedroom",
           {"cloth": 0.5, "wool": 0.45, "leather": 0.05},
           {"wood": 0.4, "wood_painted": 0.35, "plastic": 0.1, "metal_painted": 0.1, "metal_brushed": 0.03,
            "metal_chrome": 0.02},
           {"glass_clear": 0.5, "plastic_clear": 0.4, "glass_blue": 0.1},
           {"cloth": {"pink": 2, "blue": 2, "cream": 2, "white": 1, "purple": 1, "teal": 1},
            "wool": {"cream": 2, "blue": 2, "red": 1, "gray": 1},
            "wood": {"pine": 2, "birch": 2, "light_oak": 2, "oak": 1},
            "wood_painted": {"white": 3, "cream": 2, "dusty_blue": 1, "sage": 1},
            "plastic": {"white": 2, "magenta": 1, "blue": 1},
            "metal_painted": {"white": 1}}),
    _style("stairwell",
           {"cloth": 0.5, "leather": 0.5},
           {"metal_painted": 0.55, "metal_brushed": 0.2, "plastic": 0.15, "wood": 0.05, "metal_chrome": 0.05},
           {"plastic_clear": 0.8, "glass_clear": 0.2},
           {"cloth": {"gray": 1, "charcoal": 1},
            "leather": {"black": 1},
            "metal_painted": {"red": 2, "black": 2, "white": 1},
            "plastic": {"gray": 2, "black": 1, "red": 1}}),
    _style("diningroom",
           {"cloth": 0.5, "leather": 0.35, "wool": 0.15},
           {"wood": 0.7, "wood_painted": 0.1, "metal_painted": 0.07, "metal_brushed": 0.05, "metal_chrome": 0.04,
            "plastic": 0.04},
           {"glass_green": 0.35, "glass_clear": 0.35, "glass_amber": 0.2, "glass_blue": 0.1},
           {"cloth": {"cream": 2, "beige": 2, "burgundy": 1, "green": 1, "brown": 1},
            "leather": {"dark_brown": 2, "tan": 1, "cognac": 1, "oxblood": 1},
            "wool": {"cream": 1, "red": 1},
            "wood": {"mahogany": 2, "walnut": 2, "cherry": 2, "oak": 1, "teak": 1},
            "wood_painted": {"white": 1, "cream": 1, "black": 1},
            "metal_brushed": {"brass": 1}}),
]}
"""The style of every room type of :data:`aom_torch.sim.rooms.ROOM_TYPES`."""


def get_style(style: Union[str, RoomStyle]) -> RoomStyle:
    """A style by room-type name (or the style itself)."""
    if isinstance(style, RoomStyle):
        return style
    if style not in STYLES:
        raise InputError(f"style: unknown room style {style!r}; known: {', '.join(STYLES)}")
    return STYLES[style]


@contextlib.contextmanager
def active_style(style: Union[str, RoomStyle, None]) -> Iterator[Optional[RoomStyle]]:
    """Make :func:`~aom_torch.sim.materials.make_material` follow ``style`` inside the block (None: no style)."""
    s = None if style is None else get_style(style)
    token = ACTIVE_STYLE.set(s)
    try:
        yield s
    finally:
        ACTIVE_STYLE.reset(token)

