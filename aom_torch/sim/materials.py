"""Materials: albedo texture mapped in metres, reflectance (Lambert + Blinn-Phong + mirror term),
transparency, emission, and how the Kinect's infrared sees them.

:func:`make_material` draws one from a named preset (``"wood"``, ``"cloth"``, ``"glass_green"``...)
with colour and texture variation from the generator; a scene keeps its materials in a
:class:`MaterialLibrary` so that every part references a material by index.

Reflectance model (per light, ``n`` shading normal, ``l`` light, ``h`` half vector)::

    L = albedo * (ambient + sum_l E_l max(n.l, 0) V_l) + ks * sum_l E_l (n.h)^shininess (s+8)/8 V_l
        + reflect * F(n.v) * env(r) + emission

``V_l`` is the shadow term; ``F`` Schlick's Fresnel; ``env`` a coarse room environment (bright
ceiling, dim floor). Clear materials additionally transmit ``transmission * tint`` of what lies
behind them (see :mod:`aom_torch.sim.render`).
"""

from __future__ import annotations

import colorsys
import contextvars
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.sim import textures as tx
from aom_torch.sim.attributes import MaterialKind

__all__ = ["Material", "MaterialLibrary", "make_material", "PRESETS", "PALETTES", "ACTIVE_STYLE"]

ACTIVE_STYLE: contextvars.ContextVar = contextvars.ContextVar("aom_sim_room_style", default=None)
"""The room style :func:`make_material` follows (a :class:`aom_torch.sim.styles.RoomStyle`), or None.

Set it with :func:`aom_torch.sim.styles.active_style`; with None (the default) nothing changes."""


@dataclass(eq=False)
class Material:
    """One surface material.

    Attributes:
        name: preset and colour, e.g. ``"cloth/navy"``.
        kind: what it is made of (material attributes).
        texture: albedo mip pyramid.
        tile: ``(tu, tv)`` metres covered by one texture repeat (a decal uses its part's size).
        wrap: repeat the texture (False: clamp, for decals such as labels and screens).
        specular: Blinn-Phong weight ``ks`` in [0, 1].
        shininess: Blinn-Phong exponent.
        reflect: mirror-reflection weight (environment) in [0, 1].
        transmission: fraction of the light from behind that passes (0 = opaque); > 0.5 is *clear*.
        tint: ``(3,)`` linear RGB filter of transmitted light.
        emission: radiance scale of the texture as a light source (screens on, lamps, windows).
        text: printed with glyphs (the *text* attribute).
        ir_dropout: probability that the Kinect returns no depth on this surface (dark, glossy).
    """

    name: str
    kind: MaterialKind
    texture: tx.Texture
    tile: tuple[float, float] = (0.5, 0.5)
    wrap: bool = True
    specular: float = 0.04
    shininess: float = 10.0
    reflect: float = 0.0
    transmission: float = 0.0
    tint: np.ndarray = field(default_factory=lambda: np.ones(3, np.float32))
    emission: float = 0.0
    text: bool = False
    ir_dropout: float = 0.0

    @property
    def clear(self) -> bool:
        """Transparent (the *clear* attribute)."""
        return self.transmission > 0.5

    @property
    def shiny(self) -> bool:
        """Has a visible specular highlight or mirror term (the *shiny* attribute)."""
        return self.specular >= 0.25 or self.reflect >= 0.15

    @property
    def albedo_srgb(self) -> np.ndarray:
        """Mean sRGB albedo; for clear materials the tint (what the eye sees of the material)."""
        if self.clear:
            return np.clip(tx.linear_to_srgb(self.tint), 0, 1)
        return self.texture.mean_srgb

    def describe(self) -> dict:
        """JSON-ready summary."""
        return {"name": self.name, "kind": self.kind.value, "clear": self.clear, "shiny": self.shiny,
                "text": self.text, "albedo_srgb": [round(float(c), 4) for c in self.albedo_srgb],
                "specular": round(self.specular, 4), "transmission": round(self.transmission, 4),
                "emission": round(self.emission, 4), "tile_m": [round(t, 4) for t in self.tile]}


class MaterialLibrary:
    """The materials of a scene, addressed by index."""

    def __init__(self) -> None:
        self.materials: list[Material] = []

    def add(self, m: Material) -> int:
        self.materials.append(m)
        return len(self.materials) - 1

    def __getitem__(self, i: int) -> Material:
        return self.materials[i]

    def __len__(self) -> int:
        return len(self.materials)


# --------------------------------------------------------------------------- palettes (sRGB)

PALETTES: dict[str, dict[str, tuple[float, float, float]]] = {
    "wood": {"oak": (0.66, 0.48, 0.30), "light_oak": (0.78, 0.62, 0.42), "walnut": (0.36, 0.23, 0.14),
             "cherry": (0.55, 0.30, 0.18), "mahogany": (0.42, 0.19, 0.12), "pine": (0.82, 0.66, 0.44),
             "birch": (0.86, 0.76, 0.58), "dark_stain": (0.2, 0.13, 0.08), "teak": (0.6, 0.4, 0.22)},
    "cloth": {"beige": (0.76, 0.70, 0.60), "gray": (0.52, 0.52, 0.54), "charcoal": (0.25, 0.25, 0.27),
              "navy": (0.15, 0.2, 0.38), "blue": (0.25, 0.38, 0.66), "red": (0.66, 0.14, 0.13),
              "burgundy": (0.42, 0.1, 0.15), "green": (0.22, 0.45, 0.26), "olive": (0.45, 0.45, 0.25),
              "mustard": (0.8, 0.62, 0.18), "teal": (0.12, 0.45, 0.48), "brown": (0.42, 0.3, 0.2),
              "cream": (0.9, 0.87, 0.78), "orange": (0.88, 0.45, 0.14), "purple": (0.42, 0.25, 0.52),
              "pink": (0.86, 0.55, 0.62), "black": (0.08, 0.08, 0.09), "white": (0.9, 0.9, 0.88)},
    "leather": {"black": (0.07, 0.065, 0.065), "dark_brown": (0.25, 0.14, 0.08), "tan": (0.62, 0.42, 0.24),
                "cognac": (0.5, 0.25, 0.1), "oxblood": (0.35, 0.08, 0.08), "white": (0.88, 0.86, 0.82),
                "gray": (0.4, 0.4, 0.42)},
    "wool": {"cream": (0.9, 0.86, 0.76), "gray": (0.6, 0.6, 0.6), "red": (0.7, 0.15, 0.15),
             "charcoal": (0.3, 0.3, 0.32), "mustard": (0.8, 0.64, 0.25), "blue": (0.3, 0.4, 0.65),
             "green": (0.3, 0.5, 0.3)},
    "plastic": {"white": (0.92, 0.92, 0.9), "black": (0.08, 0.08, 0.09), "gray": (0.55, 0.55, 0.56),
                "red": (0.82, 0.1, 0.1), "blue": (0.1, 0.3, 0.78), "green": (0.15, 0.62, 0.25),
                "yellow": (0.95, 0.82, 0.1), "orange": (0.95, 0.5, 0.1), "beige": (0.85, 0.8, 0.7),
                "cyan": (0.1, 0.7, 0.8), "magenta": (0.8, 0.15, 0.6)},
    "metal": {"steel": (0.62, 0.62, 0.64), "aluminium": (0.8, 0.81, 0.82), "chrome": (0.78, 0.78, 0.8),
              "black": (0.1, 0.1, 0.11), "brass": (0.78, 0.6, 0.3), "copper": (0.75, 0.45, 0.3),
              "white": (0.88, 0.88, 0.87), "red": (0.7, 0.08, 0.07)},
    "glass": {"clear": (0.93, 0.96, 0.95), "green": (0.35, 0.62, 0.35), "amber": (0.55, 0.33, 0.12),
              "blue": (0.35, 0.5, 0.8)},
    "painted": {"white": (0.92, 0.92, 0.9), "cream": (0.9, 0.87, 0.78), "light_gray": (0.75, 0.75, 0.74),
                "gray": (0.5, 0.5, 0.5), "charcoal": (0.22, 0.22, 0.24), "sage": (0.6, 0.66, 0.55),
                "dusty_blue": (0.5, 0.6, 0.7), "navy": (0.15, 0.2, 0.35), "black": (0.08, 0.08, 0.08),
                "beige": (0.82, 0.76, 0.65), "olive": (0.45, 0.45, 0.3), "oxblood": (0.45, 0.12, 0.12)},
    "wall": {"off_white": (0.9, 0.88, 0.84), "warm_white": (0.93, 0.9, 0.82), "beige": (0.86, 0.8, 0.7),
             "light_gray": (0.78, 0.79, 0.8), "pale_blue": (0.75, 0.82, 0.88), "pale_green": (0.8, 0.86, 0.76),
             "pale_yellow": (0.93, 0.89, 0.72), "terracotta": (0.72, 0.46, 0.36), "sage": (0.62, 0.68, 0.56),
             "white": (0.94, 0.94, 0.93)},
    "carpet": {"gray": (0.45, 0.45, 0.47), "blue_gray": (0.35, 0.4, 0.5), "beige": (0.7, 0.64, 0.54),
               "charcoal": (0.22, 0.22, 0.24), "green": (0.3, 0.4, 0.32), "red": (0.5, 0.18, 0.16)},
    "stone": {"granite_dark": (0.2, 0.2, 0.22), "granite_light": (0.72, 0.7, 0.66), "concrete": (0.6, 0.59, 0.56),
              "marble": (0.9, 0.89, 0.86), "slate": (0.3, 0.32, 0.34)},
    "ceramic": {"white": (0.93, 0.93, 0.91), "cream": (0.9, 0.86, 0.76), "gray": (0.6, 0.6, 0.6),
                "blue": (0.3, 0.45, 0.65), "terracotta": (0.68, 0.38, 0.25), "black": (0.1, 0.1, 0.1),
                "green": (0.35, 0.55, 0.4)},
}


def _pick(rng: np.random.Generator, palette: str, colour: Optional[str]) -> tuple[str, tuple[float, float, float]]:
    """A palette colour by name; a name the palette lacks (e.g. "white" wood) draws one at random."""
    table = PALETTES[palette]
    if colour is None or colour not in table:
        colour = sorted(table)[int(rng.integers(0, len(table)))]
    return colour, table[colour]


def _hsv_jitter(rng: np.random.Generator, rgb, dh: float = 0.015, ds: float = 0.06, dv: float = 0.06):
    h, s, v = colorsys.rgb_to_hsv(*[float(c) for c in rgb])
    h = (h + dh * rng.standard_normal()) % 1.0
    s = float(np.clip(s * (1 + ds * rng.standard_normal()), 0, 1))
    v = float(np.clip(v * (1 + dv * rng.standard_normal()), 0, 1))
    return colorsys.hsv_to_rgb(h, s, v)


# --------------------------------------------------------------------------- presets

def _m(name, kind, img, **kw) -> Material:
    return Material(name=name, kind=kind, texture=tx.Texture.from_srgb(img), **kw)


def _wood(rng, colour=None, **kw):
    c, rgb = _pick(rng, "wood", colour)
    return _m(f"wood/{c}", MaterialKind.WOOD, tx.wood(rng, _hsv_jitter(rng, rgb)), tile=(0.6, 0.6),
              specular=float(rng.uniform(0.05, 0.3)), shininess=float(rng.uniform(15, 60)), **kw)


def _wood_painted(rng, colour=None, **kw):
    c, rgb = _pick(rng, "painted", colour)
    img = 0.85 * tx.paint(rng, rgb) + 0.15 * tx.wood(rng, rgb)
    return _m(f"wood_painted/{c}", MaterialKind.WOOD, img, tile=(0.6, 0.6), specular=0.2, shininess=30, **kw)


def _planks(rng, colour=None, **kw):
    c, rgb = _pick(rng, "wood", colour)
    return _m(f"planks/{c}", MaterialKind.WOOD, tx.planks(rng, _hsv_jitter(rng, rgb)), tile=(1.2, 1.2),
              specular=0.25, shininess=40, **kw)


def _cloth(rng, colour=None, **kw):
    c, rgb = _pick(rng, "cloth", colour)
    second = None
    if rng.random() < 0.25:
        second = _hsv_jitter(rng, rgb, 0.02, 0.2, 0.25)
    return _m(f"cloth/{c}", MaterialKind.CLOTH, tx.cloth(rng, _hsv_jitter(rng, rgb), second=second),
              tile=(0.06, 0.06), specular=0.02, shininess=4, ir_dropout=0.01 if rgb[0] + rgb[1] + rgb[2] > 0.4 else 0.1,
              **kw)


def _leather(rng, colour=None, **kw):
    c, rgb = _pick(rng, "leather", colour)
    dark = sum(rgb) < 0.4
    return _m(f"leather/{c}", MaterialKind.LEATHER, tx.leather(rng, _hsv_jitter(rng, rgb)), tile=(0.12, 0.12),
              specular=float(rng.uniform(0.3, 0.5)), shininess=float(rng.uniform(18, 40)), reflect=0.05,
              ir_dropout=0.15 if dark else 0.02, **kw)


def _wool(rng, colour=None, **kw):
    c, rgb = _pick(rng, "wool", colour)
    return _m(f"wool/{c}", MaterialKind.WOOL, tx.wool(rng, _hsv_jitter(rng, rgb)), tile=(0.12, 0.12),
              specular=0.01, shininess=2, **kw)


def _metal_brushed(rng, colour=None, **kw):
    c, rgb = _pick(rng, "metal", colour or ("steel" if rng.random() < 0.6 else "aluminium"))
    return _m(f"metal_brushed/{c}", MaterialKind.METAL, tx.brushed_metal(rng, rgb), tile=(0.3, 0.3),
              specular=0.5, shininess=40, reflect=0.25, ir_dropout=0.05, **kw)


def _metal_chrome(rng, colour=None, **kw):
    c, rgb = _pick(rng, "metal", colour or "chrome")
    return _m(f"metal_chrome/{c}", MaterialKind.METAL, tx.brushed_metal(rng, np.asarray(rgb) * 0.6), tile=(0.3, 0.3),
              specular=0.9, shininess=200, reflect=0.6, ir_dropout=0.2, **kw)


def _metal_painted(rng, colour=None, **kw):
    c, rgb = _pick(rng, "metal", colour or ("black" if rng.random() < 0.5 else "white"))
    return _m(f"metal_painted/{c}", MaterialKind.METAL, tx.plastic(rng, rgb), tile=(0.3, 0.3),
              specular=0.3, shininess=30, reflect=0.08, ir_dropout=0.05 if c == "black" else 0.0, **kw)


def _plastic(rng, colour=None, **kw):
    c, rgb = _pick(rng, "plastic", colour)
    return _m(f"plastic/{c}", MaterialKind.PLASTIC, tx.plastic(rng, _hsv_jitter(rng, rgb)), tile=(0.2, 0.2),
              specular=float(rng.uniform(0.1, 0.3)), shininess=float(rng.uniform(10, 40)),
              ir_dropout=0.08 if sum(rgb) < 0.4 else 0.0, **kw)


def _plastic_glossy(rng, colour=None, **kw):
    c, rgb = _pick(rng, "plastic", colour)
    return _m(f"plastic_glossy/{c}", MaterialKind.PLASTIC, tx.plastic(rng, _hsv_jitter(rng, rgb)), tile=(0.2, 0.2),
              specular=0.5, shininess=80, reflect=0.12, ir_dropout=0.1 if sum(rgb) < 0.4 else 0.0, **kw)


def _glass(colour):
    def make(rng, _colour=None, **kw):
        c, rgb = _pick(rng, "glass", _colour or colour)
        tint = tx.srgb_to_linear(np.asarray(_hsv_jitter(rng, rgb, 0.01, 0.05, 0.03), np.float32))
        trans = {"clear": 0.9, "green": 0.7, "blue": 0.7, "amber": 0.55}[c]
        return _m(f"glass/{c}", MaterialKind.GLASS, tx.uniform(rgb), tile=(1.0, 1.0), specular=1.0, shininess=300,
                  reflect=0.5, transmission=trans, tint=tint, ir_dropout=0.0, **kw)
    return make


def _plastic_clear(rng, colour=None, **kw):
    tint = tx.srgb_to_linear(np.asarray(_hsv_jitter(rng, (0.9, 0.95, 0.97), 0.02, 0.2, 0.02), np.float32))
    return _m("plastic_clear/clear", MaterialKind.PLASTIC, tx.uniform((0.9, 0.95, 0.97)), tile=(1.0, 1.0),
              specular=0.8, shininess=150, reflect=0.35, transmission=0.85, tint=tint, **kw)


def _paint(rng, colour=None, **kw):
    c, rgb = _pick(rng, "wall", colour)
    return _m(f"paint/{c}", MaterialKind.PAINT, tx.paint(rng, _hsv_jitter(rng, rgb, 0.005, 0.05, 0.02)),
              tile=(1.5, 1.5), specular=0.03, shininess=6, **kw)


def _blocks(rng, colour=None, **kw):
    c, rgb = _pick(rng, "wall", colour)
    return _m(f"blocks/{c}", MaterialKind.PAINT, tx.blocks(rng, rgb), tile=(0.8, 0.8), specular=0.05, shininess=8, **kw)


def _carpet(rng, colour=None, **kw):
    c, rgb = _pick(rng, "carpet", colour)
    fleck = _hsv_jitter(rng, rgb, 0.05, 0.3, 0.4) if rng.random() < 0.6 else None
    return _m(f"carpet/{c}", MaterialKind.CLOTH, tx.carpet(rng, rgb, fleck=fleck), tile=(1.0, 1.0),
              specular=0.0, shininess=1, **kw)


def _rug(rng, colour=None, **kw):
    c, rgb = _pick(rng, "wool", colour)
    img = tx.wool(rng, rgb)
    s = img.shape[0]
    yy, xx = np.mgrid[0:s, 0:s]
    border = (np.minimum(np.minimum(yy, s - 1 - yy), np.minimum(xx, s - 1 - xx)) < s // 12)
    img[border] *= 0.55
    return _m(f"rug/{c}", MaterialKind.WOOL, img, tile=(1.0, 1.0), wrap=False, specular=0.0, **kw)


def _tiles(rng, colour=None, **kw):
    c, rgb = _pick(rng, "ceramic", colour)
    n = int(rng.choice([2, 3, 4]))
    return _m(f"tiles/{c}", MaterialKind.CERAMIC, tx.tiles(rng, _hsv_jitter(rng, rgb), n=n),
              tile=(0.3 * n, 0.3 * n), specular=0.45, shininess=60, reflect=0.1, **kw)


def _wall_tiles(rng, colour=None, **kw):
    c, rgb = _pick(rng, "ceramic", colour)
    return _m(f"wall_tiles/{c}", MaterialKind.CERAMIC, tx.tiles(rng, _hsv_jitter(rng, rgb), n=6, marble=0.1),
              tile=(0.9, 0.9), specular=0.5, shininess=80, reflect=0.12, **kw)


def _concrete(rng, colour=None, **kw):
    c, rgb = _pick(rng, "stone", colour or "concrete")
    return _m(f"concrete/{c}", MaterialKind.STONE, tx.concrete(rng, rgb), tile=(1.0, 1.0), specular=0.03, **kw)


def _stone(rng, colour=None, **kw):
    c, rgb = _pick(rng, "stone", colour)
    img = tx.speckle(rng, rgb, colours=[np.asarray(rgb) * 0.5, np.clip(np.asarray(rgb) * 1.3, 0, 1)])
    return _m(f"stone/{c}", MaterialKind.STONE, img, tile=(0.6, 0.6), specular=0.5, shininess=90, reflect=0.12, **kw)


def _vinyl(rng, colour=None, **kw):
    c, rgb = _pick(rng, "ceramic", colour)
    return _m(f"vinyl/{c}", MaterialKind.PLASTIC, tx.speckle(rng, rgb), tile=(0.6, 0.6), specular=0.3,
              shininess=30, **kw)


def _ceramic(rng, colour=None, **kw):
    c, rgb = _pick(rng, "ceramic", colour)
    return _m(f"ceramic/{c}", MaterialKind.CERAMIC, tx.plastic(rng, rgb), tile=(0.2, 0.2), specular=0.5,
              shininess=70, reflect=0.1, **kw)


def _cardboard(rng, colour=None, **kw):
    return _m("cardboard/brown", MaterialKind.PAPER, tx.cardboard(rng), tile=(0.4, 0.4), specular=0.01, **kw)


def _label(rng, colour=None, size=(256, 512), **kw):
    bg = None
    if colour is not None:
        bg = PALETTES["plastic"].get(colour)
    return _m("paper/label", MaterialKind.PAPER, tx.text_label(rng, size, bg=bg), wrap=False, specular=0.15,
              shininess=20, text=True, **kw)


def _books(rng, colour=None, **kw):
    return _m("paper/books", MaterialKind.PAPER, tx.book_spines(rng), wrap=False, specular=0.08, shininess=10,
              text=True, **kw)


def _poster(rng, colour=None, **kw):
    img = tx.poster(rng)
    return _m("paper/poster", MaterialKind.PAPER, img, wrap=False, specular=0.15, shininess=30,
              text=False, **kw)


def _whiteboard(rng, colour=None, **kw):
    return _m("plastic/whiteboard", MaterialKind.PLASTIC, tx.whiteboard(rng), wrap=False, specular=0.6,
              shininess=60, reflect=0.1, text=True, **kw)


def _screen_off(rng, colour=None, **kw):
    img = tx.uniform((0.04, 0.045, 0.05))
    return _m("screen/off", MaterialKind.SCREEN, img, wrap=False, specular=0.8, shininess=120, reflect=0.35,
              ir_dropout=0.45, **kw)


def _screen_on(rng, colour=None, **kw):
    img = tx.screen_content(rng)
    return _m("screen/on", MaterialKind.SCREEN, img, wrap=False, specular=0.7, shininess=120, reflect=0.2,
              emission=float(rng.uniform(0.3, 0.55)), text=True, ir_dropout=0.3, **kw)


def _foliage(rng, colour=None, **kw):
    return _m("foliage/green", MaterialKind.FOLIAGE, tx.foliage(rng), tile=(0.15, 0.15), specular=0.2,
              shininess=15, ir_dropout=0.05, **kw)


def _soil(rng, colour=None, **kw):
    return _m("soil/brown", MaterialKind.STONE, tx.concrete(rng, (0.25, 0.18, 0.12)), tile=(0.2, 0.2), **kw)


def _sky(rng, colour=None, **kw):
    return _m("window/view", MaterialKind.EMITTER, tx.sky(rng), wrap=False, emission=float(rng.uniform(1.5, 3.0)),
              specular=0.0, ir_dropout=1.0, **kw)


def _light(rng, colour=None, **kw):
    return _m("emitter/light", MaterialKind.EMITTER, tx.light_panel(rng), tile=(0.6, 0.6),
              emission=float(rng.uniform(3.0, 5.0)), ir_dropout=0.3, **kw)


def _cork(rng, colour=None, **kw):
    img = tx.speckle(rng, (0.62, 0.45, 0.28), colours=[(0.45, 0.3, 0.18), (0.72, 0.56, 0.38)])
    return _m("cork/brown", MaterialKind.WOOD, img, tile=(0.3, 0.3), specular=0.02, **kw)


PRESETS: dict[str, Callable[..., Material]] = {
    "wood": _wood, "wood_painted": _wood_painted, "planks": _planks, "cloth": _cloth, "leather": _leather,
    "wool": _wool, "metal_brushed": _metal_brushed, "metal_chrome": _metal_chrome, "metal_painted": _metal_painted,
    "plastic": _plastic, "plastic_glossy": _plastic_glossy, "plastic_clear": _plastic_clear,
    "glass_clear": _glass("clear"), "glass_green": _glass("green"), "glass_amber": _glass("amber"),
    "glass_blue": _glass("blue"), "paint": _paint, "blocks": _blocks, "carpet": _carpet, "rug": _rug,
    "tiles": _tiles, "wall_tiles": _wall_tiles, "concrete": _concrete, "stone": _stone, "vinyl": _vinyl,
    "ceramic": _ceramic, "cardboard": _cardboard, "label": _label, "books": _books, "poster": _poster,
    "whiteboard": _whiteboard, "screen_off": _screen_off, "screen_on": _screen_on, "foliage": _foliage,
    "soil": _soil, "sky": _sky, "light": _light, "cork": _cork,
}


def make_material(rng: np.random.Generator, preset: str, colour: Optional[str] = None, **overrides) -> Material:
    """A new material of a preset, with colour / texture variation drawn from ``rng``.

    Args:
        preset: a key of :data:`PRESETS`.
        colour: a palette colour name (else drawn).
        overrides: Material fields to set afterwards (e.g. ``tile=(0.3, 0.1)``).

    >>> m = make_material(np.random.default_rng(0), "glass_clear")
    >>> m.clear, m.shiny, m.kind.value
    (True, True, 'glass')
    """
    if preset not in PRESETS:
        raise InputError(f"unknown material preset {preset!r}; known: {', '.join(sorted(PRESETS))}")
    style = ACTIVE_STYLE.get()
    if style is not None:  # a room style may redraw the preset within its family and the colour from its palette
        preset, colour = style.remap(rng, preset, colour)
    extra = {k: overrides.pop(k) for k in ("size",) if k in overrides}
    m = PRESETS[preset](rng, colour, **extra)
    for k, v in overrides.items():
        if not hasattr(m, k):
            raise InputError(f"unknown material field {k!r}")
        setattr(m, k, v)
    return m
