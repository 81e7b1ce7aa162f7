"""Non-target objects that make rooms look lived in and give detectors hard negatives.

Furniture that is *not* one of the target classes (desks, cabinets, shelves, beds, coffee
tables, counters), small things (boxes, books, plants, lamps, mugs, bins, keyboards) and wall
fixtures (pictures, whiteboards, clocks, radiators). Same conventions as
:mod:`aom_torch.sim.objects`: local frame on the floor, x = front, z = up; ``supports`` are the
surfaces to put things on, ``(x0, y0, x1, y1, z)``.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.sim import mesh as M
from aom_torch.sim.attributes import PartRole as R
from aom_torch.sim.builder import PartBuilder
from aom_torch.sim.materials import MaterialLibrary

__all__ = ["CLUTTER", "build_clutter"]


def _obj(kind: str, b: PartBuilder, meta: Optional[dict] = None, supports=None) -> M.SceneObject:
    return M.SceneObject(kind, b.parts, False, meta=dict(meta or {}), supports=list(supports or []))


def box_item(b: PartBuilder, size=None) -> M.SceneObject:
    """A cardboard box (tape strip, sometimes a printed label)."""
    sx, sy, sz = size or (b.u(0.2, 0.6), b.u(0.2, 0.5), b.u(0.15, 0.45))
    card = b.mat("cardboard")
    b.box("box", R.BODY, card, (sx, sy, sz), (0, 0, sz / 2))
    tape = b.mat("plastic_glossy", b.choice(["beige", "white"]))
    b.box("tape", R.OTHER, tape, (sx + 0.002, 0.05, 0.002), (0, 0, sz + 0.001))
    if b.chance(0.5):
        lab = b.mat("label", size=(256, 384))
        w, h = sy * 0.6, sz * 0.5
        b.lib[lab].tile = (w, h)
        b.box("label", R.LABEL, lab, (0.002, w, h), (sx / 2 + 0.001, 0, sz / 2), grain=1)
    return _obj("box", b, {"size": [sx, sy, sz]}, supports=[(-sx / 2, -sy / 2, sx / 2, sy / 2, sz)])


def books(b: PartBuilder, stack: Optional[bool] = None) -> M.SceneObject:
    """A stack of books lying flat, or a short row standing."""
    stack = b.chance(0.5) if stack is None else stack
    if stack:
        z = 0.0
        for k in range(int(b.rng.integers(2, 7))):
            w, d, t = b.u(0.15, 0.25), b.u(0.2, 0.3), b.u(0.015, 0.05)
            m = b.mat(b.choice(["plastic", "cloth"], [0.6, 0.4]))
            b.box(f"book_{k}", R.OTHER, m, (d, w, t), (b.u(-0.02, 0.02), b.u(-0.02, 0.02), z + t / 2),
                  R=M.rot_z(b.u(-0.2, 0.2)), radius=0.002)
            z += t
        return _obj("books", b, {"stack": True})
    n_w = b.u(0.2, 0.5)
    h = b.u(0.18, 0.26)
    m = b.mat("books")
    b.lib[m].tile = (n_w, h)
    b.box("books", R.OTHER, m, (b.u(0.14, 0.2), n_w, h), (0, 0, h / 2), grain=1)
    return _obj("books", b, {"stack": False})


def bookshelf(b: PartBuilder) -> M.SceneObject:
    """An open shelf unit with books (decals) and boxes."""
    W, D, H = b.u(0.6, 1.2), b.u(0.28, 0.4), b.u(0.8, 2.0)
    wood = b.mat(b.choice(["wood", "wood_painted"], [0.6, 0.4]))
    t = 0.018
    b.box("side_l", R.PANEL, wood, (D, t, H), (0, W / 2 - t / 2, H / 2), grain=2)
    b.box("side_r", R.PANEL, wood, (D, t, H), (0, -W / 2 + t / 2, H / 2), grain=2)
    b.box("back", R.PANEL, wood, (0.006, W, H), (-D / 2 + 0.003, 0, H / 2), grain=2)
    n = max(2, int(round(H / b.u(0.3, 0.4))))
    supports = []
    for k in range(n + 1):
        z = 0.05 + k * (H - 0.05 - t) / n
        b.box(f"shelf_{k}", R.SHELF, wood, (D, W - 2 * t, t), (0, 0, z + t / 2), grain=1)
        if k < n:
            gap = (H - 0.05 - t) / n - t
            x = 0.0
            y = -W / 2 + t
            while y < W / 2 - t - 0.1:
                seg = min(b.u(0.15, 0.5), W / 2 - t - y)
                if b.chance(0.75):
                    h = min(gap - 0.02, b.u(0.18, 0.3))
                    if h > 0.08:
                        m = b.mat("books")
                        b.lib[m].tile = (seg, h)
                        b.box(f"books_{k}_{len(b.parts)}", R.OTHER, m, (D * b.u(0.6, 0.85), seg - 0.005, h),
                              (x + 0.01, y + seg / 2, z + t + h / 2), grain=1)
                elif b.chance(0.5):
                    h = min(gap - 0.02, b.u(0.1, 0.25))
                    if h > 0.05:
                        b.box(f"bin_{k}_{len(b.parts)}", R.OTHER, b.mat("cardboard"), (D * 0.8, seg - 0.02, h),
                              (0.0, y + seg / 2, z + t + h / 2))
                y += seg
        supports.append(z + t)
    return _obj("bookshelf", b, {"size": [D, W, H]}, supports=[(-D / 2 + 0.03, -W / 2 + 0.03, D / 2 - 0.03, W / 2 - 0.03, H)])


def cabinet(b: PartBuilder, size=None, kind: str = "cabinet") -> M.SceneObject:
    """A closed cabinet / sideboard / TV stand / nightstand with doors or drawers and handles."""
    W, D, H = size or (b.u(0.8, 1.8), b.u(0.35, 0.5), b.u(0.45, 0.85))
    body = b.mat(b.choice(["wood", "wood_painted", "plastic"], [0.5, 0.35, 0.15]), b.choice(["white", "gray", "black", "beige"]))
    front = body if b.chance(0.7) else b.mat(b.choice(["wood", "wood_painted"]))
    handle = b.mat(b.choice(["metal_brushed", "metal_chrome", "metal_painted"]))
    plinth = b.u(0.0, 0.08)
    b.box("body", R.BODY, body, (D, W, H - plinth), (0, 0, plinth + (H - plinth) / 2))
    if plinth > 0.01:
        b.box("plinth", R.BASE, body, (D - 0.04, W - 0.04, plinth), (-0.02, 0, plinth / 2))
    n = max(1, int(round(W / b.u(0.4, 0.6))))
    drawers = b.chance(0.35)
    rows = int(b.rng.integers(2, 4)) if drawers else 1
    dw = (W - 0.01) / n
    dh = (H - plinth - 0.01) / rows
    for i in range(n):
        for r in range(rows):
            yc = -W / 2 + 0.005 + (i + 0.5) * dw
            zc = plinth + 0.005 + (r + 0.5) * dh
            b.box(f"door_{i}_{r}", R.DOOR, front, (0.016, dw - 0.006, dh - 0.006), (D / 2 + 0.008, yc, zc), grain=2)
            if drawers:
                b.box(f"handle_{i}_{r}", R.HANDLE, handle, (0.02, min(0.12, dw * 0.4), 0.015),
                      (D / 2 + 0.026, yc, zc + dh * 0.25))
            else:
                yh = yc + (dw / 2 - 0.05) * (1 if i % 2 == 0 else -1)
                b.cyl(f"handle_{i}_{r}", R.HANDLE, handle, (D / 2 + 0.035, yh, zc), (D / 2 + 0.035, yh, zc + 0.1), 0.006,
                      segments=8)
    return _obj(kind, b, {"size": [D, W, H]}, supports=[(-D / 2 + 0.02, -W / 2 + 0.02, D / 2 - 0.02, W / 2 - 0.02, H)])


def desk(b: PartBuilder) -> M.SceneObject:
    """An office desk: top, drawer pedestal or panel legs, modesty panel."""
    W, D, H = b.u(1.2, 1.8), b.u(0.6, 0.8), b.u(0.72, 0.76)
    top = b.mat(b.choice(["wood", "plastic", "wood_painted"], [0.45, 0.4, 0.15]), b.choice(["white", "gray", "beige"]) if b.chance(0.5) else None)
    frame = b.mat(b.choice(["metal_painted", "plastic", "wood"]), None)
    t = 0.025
    b.box("top", R.PANEL, top, (D, W, t), (0, 0, H - t / 2), grain=1)
    if b.chance(0.5):
        for j, y in enumerate((W / 2 - 0.02, -W / 2 + 0.02)):
            b.box(f"panel_leg_{j}", R.PANEL, frame, (D - 0.04, 0.025, H - t), (0, y, (H - t) / 2))
    else:
        for i, x in enumerate((D / 2 - 0.04, -D / 2 + 0.04)):
            for j, y in enumerate((W / 2 - 0.04, -W / 2 + 0.04)):
                b.box(f"leg_{i}{j}", R.OTHER, frame, (0.05, 0.05, H - t), (x, y, (H - t) / 2))
    b.box("modesty", R.PANEL, frame, (0.015, W - 0.1, H * 0.45), (-D / 2 + 0.05, 0, H - t - H * 0.225))
    if b.chance(0.6):
        pw = 0.4
        sgn = b.choice([1, -1])
        b.box("pedestal", R.BODY, top, (D - 0.1, pw, H - t - 0.02), (0.0, sgn * (W / 2 - pw / 2 - 0.04), (H - t - 0.02) / 2))
        hm = b.mat("metal_brushed")
        for k in range(3):
            b.box(f"drawer_handle_{k}", R.HANDLE, hm, (0.02, 0.1, 0.012),
                  (D / 2 - 0.04, sgn * (W / 2 - pw / 2 - 0.04), (k + 0.75) * (H - t) / 3))
    return _obj("desk", b, {"size": [D, W, H]}, supports=[(-D / 2 + 0.05, -W / 2 + 0.05, D / 2 - 0.03, W / 2 - 0.05, H)])


def coffee_table(b: PartBuilder) -> M.SceneObject:
    """A low table (not a dining table: 0.35-0.5 m high)."""
    W, D, H = b.u(0.8, 1.3), b.u(0.45, 0.7), b.u(0.35, 0.5)
    top = b.mat(b.choice(["wood", "glass_clear", "stone"], [0.65, 0.2, 0.15]))
    legm = b.mat(b.choice(["wood", "metal_painted", "metal_chrome"]))
    t = 0.03 if "glass" not in b.lib[top].name else 0.01
    b.box("top", R.PANEL, top, (D, W, t), (0, 0, H - t / 2), grain=1)
    if b.chance(0.5):
        b.box("shelf", R.SHELF, legm, (D - 0.08, W - 0.08, 0.02), (0, 0, 0.1))
    for i, x in enumerate((D / 2 - 0.04, -D / 2 + 0.04)):
        for j, y in enumerate((W / 2 - 0.04, -W / 2 + 0.04)):
            b.box(f"leg_{i}{j}", R.OTHER, legm, (0.04, 0.04, H - t), (x, y, (H - t) / 2))
    return _obj("coffee_table", b, {"size": [D, W, H]}, supports=[(-D / 2 + 0.04, -W / 2 + 0.04, D / 2 - 0.04, W / 2 - 0.04, H)])


def plant(b: PartBuilder, small: Optional[bool] = None) -> M.SceneObject:
    """A potted plant: pot (lathe), soil, foliage blobs."""
    small = b.chance(0.5) if small is None else small
    pr = b.u(0.06, 0.1) if small else b.u(0.14, 0.25)
    ph = pr * b.u(1.0, 1.6)
    pot = b.mat(b.choice(["ceramic", "plastic"], [0.7, 0.3]))
    b.lathe("pot", R.POT, pot, [(0, 0), (pr * 0.75, 0), (pr, ph), (pr * 1.05, ph), (pr * 1.05, ph + 0.01), (0, ph + 0.01)])
    b.lathe("soil", R.OTHER, b.mat("soil"), [(0, ph - 0.01), (pr * 0.97, ph - 0.01), (pr * 0.97, ph), (0, ph)])
    leaf = b.mat("foliage")
    top = ph + (b.u(0.1, 0.3) if small else b.u(0.5, 1.3))
    n = int(b.rng.integers(10, 22))
    spread = pr * (1.3 if small else 1.6)
    for k in range(n):
        f = b.u(0.25, 1.0)
        z = ph + (top - ph) * f
        rr = spread * b.u(0.25, 0.55) * (1.2 - 0.5 * f)
        a = b.u(0, 2 * np.pi)
        off = spread * b.u(0.1, 0.9) * (1.1 - 0.4 * f)
        b.sphere(f"foliage_{k}", R.FOLIAGE, leaf, (rr, rr * b.u(0.5, 1.0), rr * b.u(0.35, 0.8)),
                 (np.cos(a) * off, np.sin(a) * off, z), segments=10)
    if not small:
        b.cyl("stem", R.OTHER, b.mat("wood", "dark_stain"), (0, 0, ph), (0, 0, top * 0.9), 0.015, segments=8)
    return _obj("plant", b, {"small": small})


def lamp(b: PartBuilder, floor: Optional[bool] = None) -> M.SceneObject:
    """A floor or table lamp: base, pole, fabric shade."""
    floor = b.chance(0.5) if floor is None else floor
    H = b.u(1.4, 1.75) if floor else b.u(0.35, 0.6)
    metal = b.mat(b.choice(["metal_brushed", "metal_painted", "metal_chrome"]))
    shade = b.mat("cloth", b.choice(["cream", "white", "beige", "gray"]))
    br = b.u(0.12, 0.18) if floor else b.u(0.06, 0.1)
    b.lathe("base", R.BASE, metal, [(0, 0), (br, 0), (br * 0.9, 0.02), (0, 0.03)])
    sh = b.u(0.2, 0.3) if floor else b.u(0.15, 0.22)
    b.cyl("pole", R.STAND, metal, (0, 0, 0.02), (0, 0, H - sh * 0.6), 0.01 if floor else 0.008, segments=8)
    r1 = b.u(0.15, 0.22) if floor else b.u(0.1, 0.15)
    b.lathe("shade", R.OTHER, shade, [(r1, H - sh), (r1 * b.u(0.55, 0.9), H)], segments=24)
    return _obj("lamp", b, {"floor": floor, "height": H})


def mug(b: PartBuilder) -> M.SceneObject:
    """A mug or cup."""
    r, h = b.u(0.035, 0.045), b.u(0.08, 0.11)
    m = b.mat("ceramic")
    b.lathe("body", R.BODY, m, [(0, 0), (r * 0.9, 0), (r, h), (r * 0.9, h), (r * 0.9, 0.008), (0, 0.008)])
    b.cyl("handle", R.HANDLE, m, (r + 0.01, 0, h * 0.25), (r + 0.01, 0, h * 0.8), 0.007, segments=8)
    return _obj("mug", b)


def keyboard(b: PartBuilder) -> M.SceneObject:
    """A keyboard and a mouse (on desks in front of monitors)."""
    m = b.mat("plastic", b.choice(["black", "white", "gray"]))
    b.box("keyboard", R.BODY, m, (0.14, 0.44, 0.022), (0, 0, 0.011), radius=0.004)
    keys = b.mat("plastic", "gray" if b.lib[m].name.endswith("black") else "white")
    b.box("keys", R.OTHER, keys, (0.11, 0.4, 0.006), (0.0, 0, 0.024))
    b.box("mouse", R.OTHER, m, (0.1, 0.06, 0.03), (0.02, -0.32, 0.015), radius=0.015)
    return _obj("keyboard", b)


def bin_(b: PartBuilder) -> M.SceneObject:
    """A waste bin."""
    r, h = b.u(0.12, 0.18), b.u(0.3, 0.45)
    m = b.mat(b.choice(["plastic", "metal_painted", "metal_brushed"]))
    b.lathe("bin", R.BODY, m, [(0, 0), (r * 0.85, 0), (r, h), (r * 0.96, h), (r * 0.81, 0.01), (0, 0.01)])
    return _obj("bin", b)


def bed(b: PartBuilder) -> M.SceneObject:
    """A bed: frame, mattress, duvet, pillows, headboard. Headboard at -x."""
    W = b.choice([0.9, 1.4, 1.6, 1.8]) + b.u(0, 0.05)
    L = b.u(1.95, 2.1)
    frame = b.mat(b.choice(["wood", "cloth", "metal_painted"], [0.6, 0.3, 0.1]))
    sheets = b.mat("cloth", b.choice(["white", "cream", "gray", "blue", "beige"]))
    duvet = b.mat(b.choice(["cloth", "wool"], [0.8, 0.2]))
    fh = b.u(0.2, 0.35)
    mt = b.u(0.18, 0.25)
    b.box("frame", R.BASE, frame, (L, W, fh), (0, 0, fh / 2))
    b.box("mattress", R.CUSHION, sheets, (L - 0.05, W - 0.05, mt), (0, 0, fh + mt / 2), radius=0.04)
    b.box("duvet", R.CUSHION, duvet, (L * 0.7, W + 0.04, 0.06), (L * 0.13, 0, fh + mt + 0.02), radius=0.03)
    for k in range(1 if W < 1.2 else 2):
        y = 0 if W < 1.2 else (W / 4 if k == 0 else -W / 4)
        b.box(f"pillow_{k}", R.CUSHION, sheets, (0.35, min(0.6, W / 2 - 0.05) if W >= 1.2 else 0.6, 0.12),
              (-L / 2 + 0.25, y, fh + mt + 0.06), radius=0.05)
    hb = b.u(0.9, 1.3)
    b.box("headboard", R.PANEL, frame, (0.06, W + 0.04, hb), (-L / 2 - 0.03, 0, hb / 2), radius=0.01)
    return _obj("bed", b, {"size": [L, W, fh + mt]})


def counter(b: PartBuilder, length: Optional[float] = None) -> M.SceneObject:
    """A run of kitchen base cabinets with a worktop, handles and a sink."""
    W = length or b.u(1.5, 3.0)
    D, H = 0.6, b.u(0.88, 0.92)
    body = b.mat(b.choice(["wood_painted", "plastic_glossy", "wood"], [0.4, 0.35, 0.25]),
                 b.choice(["white", "gray", "beige", "blue", "green"]) if b.chance(0.7) else None)
    top = b.mat(b.choice(["stone", "wood", "plastic"], [0.5, 0.3, 0.2]))
    handle = b.mat(b.choice(["metal_brushed", "metal_chrome"]))
    b.box("carcass", R.BODY, body, (D - 0.02, W, H - 0.04), (-0.01, 0, (H - 0.04) / 2))
    b.box("plinth", R.BASE, b.mat("plastic", "black"), (0.02, W, 0.1), (D / 2 - 0.07, 0, 0.05))
    b.box("worktop", R.PANEL, top, (D + 0.02, W, 0.04), (0.01, 0, H - 0.02), grain=1)
    n = max(1, int(round(W / 0.6)))
    dw = W / n
    for i in range(n):
        yc = -W / 2 + (i + 0.5) * dw
        b.box(f"door_{i}", R.DOOR, body, (0.018, dw - 0.004, H - 0.16), (D / 2 - 0.01, yc, 0.1 + (H - 0.16) / 2 + 0.01))
        b.box(f"handle_{i}", R.HANDLE, handle, (0.025, 0.14, 0.012), (D / 2 + 0.012, yc, H - 0.12))
    if b.chance(0.7):
        ys = b.u(-W / 2 + 0.4, W / 2 - 0.4)
        b.box("sink", R.OTHER, b.mat("metal_brushed"), (0.42, 0.5, 0.004), (0.02, ys, H + 0.002))
        b.cyl("tap", R.OTHER, b.mat("metal_chrome"), (-0.22, ys, H), (-0.22, ys, H + 0.25), 0.012, segments=10)
        b.cyl("spout", R.OTHER, b.mat("metal_chrome"), (-0.22, ys, H + 0.25), (-0.06, ys, H + 0.22), 0.01, segments=10)
    return _obj("counter", b, {"size": [D, W, H]}, supports=[(-D / 2 + 0.05, -W / 2 + 0.05, D / 2 - 0.05, W / 2 - 0.05, H)])


def fridge(b: PartBuilder) -> M.SceneObject:
    """A fridge-freezer."""
    W, D, H = b.u(0.55, 0.75), b.u(0.6, 0.7), b.u(1.7, 1.95)
    m = b.mat(b.choice(["metal_painted", "metal_brushed"]), "white" if b.chance(0.6) else None)
    b.box("body", R.BODY, m, (D, W, H), (0, 0, H / 2), radius=0.01)
    hm = b.mat("metal_chrome")
    split = H * b.u(0.55, 0.65)
    b.box("gap", R.OTHER, b.mat("plastic", "black"), (0.004, W - 0.01, 0.008), (D / 2 + 0.001, 0, split))
    for k, z in enumerate((split + 0.25, split - 0.35)):
        b.box(f"handle_{k}", R.HANDLE, hm, (0.03, 0.025, 0.3), (D / 2 + 0.02, W / 2 - 0.06, z))
    return _obj("fridge", b, {"size": [D, W, H]})


def microwave(b: PartBuilder) -> M.SceneObject:
    """A microwave oven (glossy black door)."""
    W, D, H = b.u(0.45, 0.52), b.u(0.33, 0.4), b.u(0.26, 0.3)
    m = b.mat("metal_painted", b.choice(["white", "black"]))
    b.box("body", R.BODY, m, (D, W, H), (0, 0, H / 2), radius=0.005)
    b.box("door", R.DOOR, b.mat("plastic_glossy", "black"), (0.01, W * 0.72, H * 0.8), (D / 2 + 0.005, W * 0.12, H / 2))
    return _obj("microwave", b)


def wardrobe(b: PartBuilder) -> M.SceneObject:
    """A tall wardrobe with two or three doors."""
    W, D, H = b.u(0.9, 1.6), b.u(0.55, 0.62), b.u(1.9, 2.2)
    return cabinet(b, (W, D, H), kind="wardrobe")


def bench(b: PartBuilder) -> M.SceneObject:
    """A corridor bench (seat slats on metal frame) - not a chair (no back)."""
    W, D, H = b.u(1.0, 1.8), b.u(0.35, 0.45), b.u(0.42, 0.46)
    wood = b.mat("wood")
    metal = b.mat("metal_painted")
    for k in range(3):
        b.box(f"slat_{k}", R.OTHER, wood, (D / 3 - 0.01, W, 0.025), (-D / 3 + k * D / 3, 0, H - 0.0125), grain=1)
    for j, y in enumerate((W / 2 - 0.1, -W / 2 + 0.1)):
        b.box(f"frame_{j}", R.OTHER, metal, (D, 0.04, H - 0.025), (0, y, (H - 0.025) / 2))
    return _obj("bench", b)


def radiator(b: PartBuilder) -> M.SceneObject:
    """A panel radiator (ribbed) on a wall."""
    W, H = b.u(0.6, 1.4), b.u(0.4, 0.6)
    m = b.mat("metal_painted", "white")
    n = int(W / 0.05)
    for k in range(n):
        b.box(f"rib_{k}", R.OTHER, m, (0.08, 0.035, H), (0, -W / 2 + (k + 0.5) * W / n, 0.15 + H / 2), radius=0.008)
    return _obj("radiator", b)


def picture(b: PartBuilder, kind: Optional[str] = None) -> M.SceneObject:
    """A wall decoration: framed picture, whiteboard, cork board or clock (front is +x)."""
    kind = kind or b.choice(["picture", "whiteboard", "cork", "clock"], [0.55, 0.2, 0.1, 0.15])
    if kind == "clock":
        r = b.u(0.12, 0.2)
        face = b.mat("label", "white", size=(128, 128))
        b.lib[face].tile = (2 * np.pi * r, r)
        b.lathe("clock", R.OTHER, face, [(0, 0), (r, 0), (r, 0.04), (0, 0.04)], R=M.rot_y(np.pi / 2), segments=32)
        return _obj("clock", b, {"size": [0.04, 2 * r, 2 * r]})
    if kind == "whiteboard":
        W, H = b.u(0.9, 1.8), b.u(0.6, 1.2)
        face = b.mat("whiteboard")
    elif kind == "cork":
        W, H = b.u(0.6, 1.2), b.u(0.45, 0.9)
        face = b.mat("cork")
    else:
        W, H = b.u(0.3, 1.0), b.u(0.3, 0.9)
        face = b.mat("poster")
    b.lib[face].tile = (W, H)
    frame = b.mat(b.choice(["wood", "metal_brushed", "plastic"]), None)
    fw = 0.025
    b.box("face", R.PANEL, face, (0.01, W, H), (0.005, 0, 0), grain=1)
    for k, (size, c) in enumerate([((0.025, W + 2 * fw, fw), (0.0125, 0, H / 2 + fw / 2)),
                                   ((0.025, W + 2 * fw, fw), (0.0125, 0, -H / 2 - fw / 2)),
                                   ((0.025, fw, H), (0.0125, W / 2 + fw / 2, 0)),
                                   ((0.025, fw, H), (0.0125, -W / 2 - fw / 2, 0))]):
        b.box(f"frame_{k}", R.OTHER, frame, size, c)
    return _obj(kind, b, {"size": [0.025, W + 2 * fw, H + 2 * fw]})


def rug(b: PartBuilder) -> M.SceneObject:
    """A rug on the floor."""
    W, L = b.u(1.2, 2.4), b.u(1.6, 3.0)
    m = b.mat("rug")
    b.lib[m].tile = (L, W)
    b.box("rug", R.OTHER, m, (L, W, 0.01), (0, 0, 0.005), grain=0)
    return _obj("rug", b, {"size": [L, W, 0.01]})


def extinguisher(b: PartBuilder) -> M.SceneObject:
    """A fire extinguisher (red cylinder, black hose) - a cylinder that is not a bottle."""
    r, h = b.u(0.06, 0.08), b.u(0.45, 0.6)
    red = b.mat("metal_painted", "red")
    b.lathe("body", R.BODY, red, [(0, 0), (r, 0), (r, h * 0.85)] + [(r * np.cos(a), h * 0.85 + r * np.sin(a)) for a in np.linspace(0.3, 1.4, 4)] + [(0.015, h), (0, h)])
    b.cyl("valve", R.OTHER, b.mat("metal_chrome"), (0, 0, h), (0, 0, h + 0.06), 0.015, segments=8)
    return _obj("extinguisher", b)


def railing(b: PartBuilder, length: float, rise: float, height: float = 0.9, posts: int = 5) -> M.SceneObject:
    """A stair railing along +x rising by ``rise`` over ``length`` (posts + handrail), metal or wood."""
    m = b.mat(b.choice(["metal_brushed", "metal_painted", "wood"], [0.4, 0.3, 0.3]))
    r = 0.02 if "wood" in b.lib[m].name else 0.016
    for k in range(posts):
        x = (k + 0.5) * length / posts
        z0 = rise * (k + 0.5) / posts
        b.cyl(f"post_{k}", R.OTHER, m, (x, 0, z0), (x, 0, z0 + height), 0.012, segments=8)
    b.cyl("handrail", R.OTHER, m, (0, 0, height), (length, 0, rise + height), r, segments=12)
    return _obj("railing", b, {"length": length})


CLUTTER: dict[str, Callable[..., M.SceneObject]] = {
    "box": box_item, "books": books, "bookshelf": bookshelf, "cabinet": cabinet, "desk": desk,
    "coffee_table": coffee_table, "plant": plant, "lamp": lamp, "mug": mug, "keyboard": keyboard, "bin": bin_,
    "bed": bed, "counter": counter, "fridge": fridge, "microwave": microwave, "wardrobe": wardrobe,
    "bench": bench, "radiator": radiator, "picture": picture, "rug": rug, "extinguisher": extinguisher,
}


def build_clutter(kind: str, rng: np.random.Generator, lib: MaterialLibrary, **kw) -> M.SceneObject:
    """Build a clutter object of ``kind`` (a key of :data:`CLUTTER`)."""
    if kind not in CLUTTER:
        raise InputError(f"unknown clutter kind {kind!r}; known: {', '.join(sorted(CLUTTER))}")
    return CLUTTER[kind](PartBuilder(rng, lib), **kw)
