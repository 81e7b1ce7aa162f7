"""Instances of the non-parametric classes built from parts: bottle, chair, sofa, diningtable, tvmonitor.

Each builder draws a variant and its dimensions from realistic ranges (furniture standards and
catalogue sizes: seat heights 0.40-0.48 m, table heights 0.72-0.77 m, 16:9 panels...), gives
every part a material, and returns a :class:`~aom_torch.sim.mesh.SceneObject` in its local frame:
origin on the floor (or support) under the object's centre, x = front, z = up.

``supports`` lists the horizontal surfaces other objects may stand on, as
``(x0, y0, x1, y1, z)`` rectangles in the local frame.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.sim import mesh as M
from aom_torch.sim.attributes import PartRole as R
from aom_torch.sim.builder import PartBuilder
from aom_torch.sim.materials import MaterialLibrary

__all__ = ["build_bottle", "build_chair", "build_sofa", "build_diningtable", "build_tvmonitor", "BUILDERS",
           "VARIANTS", "build_object"]

VARIANTS: dict[str, tuple[str, ...]] = {
    "bottle": ("wine", "beer", "water", "soda", "steel", "opaque"),
    "chair": ("dining", "office", "plastic", "armchair"),
    "sofa": ("cloth", "leather", "wool"),
    "diningtable": ("rect_wood", "round_wood", "glass", "laminate"),
    "tvmonitor": ("monitor", "tv", "tv_wall", "crt"),
}


def _variant(b: PartBuilder, cls: str, variant: Optional[str], p=None) -> str:
    if variant is None:
        return b.choice(VARIANTS[cls], p)
    if variant not in VARIANTS[cls]:
        raise InputError(f"unknown {cls} variant {variant!r}; known: {', '.join(VARIANTS[cls])}")
    return variant


def _obj(cls: str, b: PartBuilder, meta: dict, supports=None) -> M.SceneObject:
    return M.SceneObject(cls, b.parts, True, meta=meta, supports=list(supports or []))


# --------------------------------------------------------------------------- bottle


def _shoulder(r0: float, z0: float, r1: float, z1: float, n: int = 6) -> list[tuple[float, float]]:
    t = np.linspace(0, 1, n + 1)[1:]
    s = 0.5 - 0.5 * np.cos(np.pi * t)
    return [(r0 + (r1 - r0) * float(si), z0 + (z1 - z0) * float(ti) ** 0.9) for si, ti in zip(s, t)]


def build_bottle(rng: np.random.Generator, lib: MaterialLibrary, variant: Optional[str] = None,
                 lying: bool = False) -> M.SceneObject:
    """A bottle: body and neck (lathe), cap, printed label.

    Variants: ``wine`` (green/amber/clear glass, foil capsule), ``beer`` (amber/green glass, crown
    cap), ``water`` and ``soda`` (clear PET, plastic cap), ``steel`` (brushed steel flask),
    ``opaque`` (coloured plastic, detergent/juice). ``lying`` lays it on its side (x axis).
    """
    b = PartBuilder(rng, lib)
    v = _variant(b, "bottle", variant, [0.22, 0.18, 0.25, 0.12, 0.1, 0.13])
    label = True
    if v == "wine":
        H, Rb, rn = b.u(0.29, 0.33), b.u(0.036, 0.039), b.u(0.0115, 0.0135)
        zs, zn = H * b.u(0.58, 0.65), H * b.u(0.76, 0.8)
        body_m = b.mat(b.choice(["glass_green", "glass_amber", "glass_clear"], [0.5, 0.25, 0.25]))
        cap_m = b.mat("metal_painted", b.choice(["black", "red", "white", "brass"]))
        cap_h, cap_r = 0.045, rn + 0.0015
    elif v == "beer":
        H, Rb, rn = b.u(0.22, 0.25), b.u(0.029, 0.032), b.u(0.011, 0.013)
        zs, zn = H * b.u(0.5, 0.58), H * b.u(0.75, 0.8)
        body_m = b.mat(b.choice(["glass_amber", "glass_green", "glass_clear"], [0.6, 0.3, 0.1]))
        cap_m = b.mat("metal_brushed")
        cap_h, cap_r = 0.008, rn + 0.002
    elif v in ("water", "soda"):
        big = v == "soda"
        H = b.u(0.29, 0.33) if big else b.u(0.2, 0.26)
        Rb = b.u(0.043, 0.05) if big else b.u(0.03, 0.035)
        rn = b.u(0.013, 0.015)
        zs, zn = H * b.u(0.62, 0.72), H * b.u(0.88, 0.92)
        body_m = b.mat("plastic_clear")
        cap_m = b.mat("plastic", b.choice(["blue", "white", "red", "green", "orange", "black"]))
        cap_h, cap_r = 0.018, rn + 0.002
    elif v == "steel":
        H, Rb, rn = b.u(0.23, 0.28), b.u(0.033, 0.038), b.u(0.02, 0.026)
        zs, zn = H * b.u(0.82, 0.88), H * b.u(0.92, 0.95)
        body_m = b.mat(b.choice(["metal_brushed", "metal_chrome", "metal_painted"], [0.5, 0.2, 0.3]))
        cap_m = b.mat(b.choice(["plastic", "metal_brushed"]), None)
        cap_h, cap_r = 0.03, rn + 0.003
        label = b.chance(0.3)
    else:
        H, Rb, rn = b.u(0.2, 0.3), b.u(0.035, 0.05), b.u(0.014, 0.02)
        zs, zn = H * b.u(0.7, 0.8), H * b.u(0.86, 0.9)
        body_m = b.mat(b.choice(["plastic", "plastic_glossy"]), b.choice(["white", "yellow", "orange", "blue", "green", "red"]))
        cap_m = b.mat("plastic", b.choice(["white", "red", "blue", "black"]))
        cap_h, cap_r = 0.025, rn + 0.003
    body = [(0.0, 0.0), (Rb * 0.9, 0.0), (Rb, 0.006), (Rb, zs)]
    neck = [(Rb, zs)] + _shoulder(Rb, zs, rn, zn) + [(rn, H - cap_h * 0.5), (0.0, H - cap_h * 0.5)]
    b.lathe("body", R.BODY, body_m, body + [(0.0, zs)], segments=32)
    b.lathe("neck", R.NECK, body_m, neck, segments=24)
    b.cyl("cap", R.CAP, cap_m, (0, 0, H - cap_h), (0, 0, H), cap_r, segments=20)
    if label:
        z0 = zs * b.u(0.2, 0.35)
        z1 = min(zs * b.u(0.75, 0.95), zs - 0.005)
        rl = Rb + 0.0008
        lab = b.mat("label", size=(256, 512))
        lib[lab].tile = (2 * np.pi * rl, z1 - z0)
        b.lathe("label", R.LABEL, lab, [(rl, z0), (rl, z1)], segments=32, uv_radius=rl)
    meta = {"variant": v, "height": H, "diameter": 2 * Rb, "lying": bool(lying)}
    obj = _obj("bottle", b, meta)
    if lying:
        T = M.pose(M.rot_y(np.pi / 2), (-H / 2, 0.0, Rb))
        for p in obj.parts:
            p.mesh = p.mesh.transformed(T)
            if p.shape.value in ("lathe", "cylinder"):
                p.axis = "x"
    return obj


# --------------------------------------------------------------------------- chair


def build_chair(rng: np.random.Generator, lib: MaterialLibrary, variant: Optional[str] = None) -> M.SceneObject:
    """A chair: seat, back, legs (or a five-star base), optional arms. Front is +x."""
    b = PartBuilder(rng, lib)
    v = _variant(b, "chair", variant, [0.35, 0.3, 0.15, 0.2])
    {"dining": _chair_dining, "office": _chair_office, "plastic": _chair_plastic, "armchair": _chair_arm}[v](b)
    lo, hi = np.concatenate([p.mesh.vertices for p in b.parts]).min(0), np.concatenate([p.mesh.vertices for p in b.parts]).max(0)
    return _obj("chair", b, {"variant": v, "size": (hi - lo).tolist()})


def _chair_dining(b: PartBuilder) -> None:
    sw, sd, sh, st = b.u(0.4, 0.48), b.u(0.38, 0.46), b.u(0.43, 0.48), b.u(0.02, 0.035)
    bh = b.u(0.8, 0.98)
    wood = b.mat(b.choice(["wood", "wood_painted"], [0.8, 0.2]))
    lw = b.u(0.03, 0.045)
    round_legs = b.chance(0.4)
    inset = b.u(0.005, 0.02)
    xs = (sd / 2 - inset - lw / 2, -(sd / 2 - inset - lw / 2))
    ys = (sw / 2 - inset - lw / 2, -(sw / 2 - inset - lw / 2))
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            name = f"leg_{'front' if i == 0 else 'back'}_{'left' if j == 0 else 'right'}"
            if round_legs:
                b.cyl(name, R.LEG, wood, (x, y, 0), (x, y, sh - st), lw / 2, radius_top=lw / 2 * 1.15, segments=12)
            else:
                b.box(name, R.LEG, wood, (lw, lw, sh - st), (x, y, (sh - st) / 2))
    ah = b.u(0.05, 0.09)
    for k, (size, c) in enumerate([((sd - 2 * inset, 0.02, ah), (0, ys[0], sh - st - ah / 2)),
                                   ((sd - 2 * inset, 0.02, ah), (0, ys[1], sh - st - ah / 2)),
                                   ((0.02, sw - 2 * inset, ah), (xs[0], 0, sh - st - ah / 2)),
                                   ((0.02, sw - 2 * inset, ah), (xs[1], 0, sh - st - ah / 2))]):
        b.box(f"apron_{k}", R.SEAT, wood, size, c)
    if b.chance(0.45):
        zs = b.u(0.12, 0.2)
        b.box("stretcher_l", R.LEG, wood, (sd - 2 * inset, 0.018, 0.02), (0, ys[0], zs))
        b.box("stretcher_r", R.LEG, wood, (sd - 2 * inset, 0.018, 0.02), (0, ys[1], zs))
    if b.chance(0.4):
        pad = b.mat(b.choice(["cloth", "leather"], [0.7, 0.3]))
        b.box("seat", R.SEAT, pad, (sd, sw, st + 0.03), (0, 0, sh - st + (st + 0.03) / 2), radius=0.015)
    else:
        b.box("seat", R.SEAT, wood, (sd, sw, st), (0, 0, sh - st / 2), grain=0)
    tilt = np.radians(b.u(4, 12))
    Rt = M.rot_y(-tilt)
    post_h = bh - sh
    xb = xs[1]
    for j, y in enumerate(ys):
        c = np.array([xb - np.sin(tilt) * post_h / 2, y, sh + post_h / 2])
        b.box(f"back_post_{j}", R.BACK, wood, (lw, lw, post_h), c, R=Rt)
    style = b.choice(["rail", "slats", "panel"])
    top_h = b.u(0.06, 0.12)
    ctop = np.array([xb - np.sin(tilt) * (post_h - top_h / 2), 0, bh - top_h / 2])
    b.box("back_top_rail", R.BACK, wood, (0.02, sw - 2 * inset, top_h), ctop, R=Rt, grain=1)
    if style == "slats":
        zr = sh + 0.06
        b.box("back_low_rail", R.BACK, wood, (0.02, sw - 2 * inset - 2 * lw, 0.04),
              (xb - np.sin(tilt) * (zr - sh), 0, zr), R=Rt, grain=1)
        n = int(b.rng.integers(3, 6))
        sl_h = post_h - top_h - 0.08
        for k in range(n):
            y = -sw / 2 + inset + lw + (k + 0.5) * (sw - 2 * inset - 2 * lw) / n
            zc = sh + 0.08 + sl_h / 2
            c = np.array([xb - np.sin(tilt) * (zc - sh), y, zc])
            b.box(f"back_slat_{k}", R.BACK, wood, (0.012, 0.025, sl_h), c, R=Rt, grain=2)
    elif style == "panel":
        ph = (post_h - top_h) * b.u(0.5, 0.8)
        zc = bh - top_h - ph / 2
        c = np.array([xb - np.sin(tilt) * (zc - sh), 0, zc])
        b.box("back_panel", R.BACK, wood, (0.015, sw - 2 * inset - 2 * lw, ph), c, R=Rt, grain=1)
    else:
        zc = sh + (post_h - top_h) * 0.45
        c = np.array([xb - np.sin(tilt) * (zc - sh), 0, zc])
        b.box("back_mid_rail", R.BACK, wood, (0.02, sw - 2 * inset - 2 * lw, 0.05), c, R=Rt, grain=1)


def _chair_office(b: PartBuilder) -> None:
    sw, sd, sh = b.u(0.46, 0.52), b.u(0.44, 0.5), b.u(0.44, 0.52)
    frame = b.mat(b.choice(["plastic", "metal_chrome", "metal_painted"], [0.55, 0.25, 0.2]),
                  "black" if b.chance(0.8) else None)
    uph = b.mat(b.choice(["cloth", "leather"], [0.7, 0.3]),
                b.choice(["black", "charcoal", "gray", "navy", "blue", "red"]) if b.chance(0.5) else None)
    arm_l = b.u(0.28, 0.34)
    zb = b.u(0.06, 0.09)
    phase = b.u(0, 2 * np.pi / 5)
    for k in range(5):
        a = phase + 2 * np.pi * k / 5
        d = np.array([np.cos(a), np.sin(a)])
        c = np.array([d[0] * arm_l / 2, d[1] * arm_l / 2, zb])
        b.box(f"leg_{k}", R.LEG, frame, (arm_l, 0.04, 0.03), c, R=M.rot_z(a))
        b.sphere(f"caster_{k}", R.LEG, frame, 0.025, (d[0] * (arm_l - 0.02), d[1] * (arm_l - 0.02), 0.025), segments=10)
    st = b.u(0.07, 0.1)
    b.cyl("column", R.STAND, frame, (0, 0, zb), (0, 0, sh - st), b.u(0.022, 0.028), segments=14)
    b.box("seat_plate", R.SEAT, frame, (0.25, 0.25, 0.03), (0, 0, sh - st - 0.015))
    b.box("seat", R.SEAT, uph, (sd, sw, st), (0, 0, sh - st / 2), radius=0.03)
    bw, bt, bhh = sw * b.u(0.88, 1.0), b.u(0.05, 0.08), b.u(0.45, 0.68)
    tilt = np.radians(b.u(5, 14))
    z0 = sh + b.u(0.06, 0.12)
    zc = z0 + bhh / 2
    xb = -sd / 2 + bt / 2 - np.sin(tilt) * (zc - sh)
    b.box("back", R.BACK, uph, (bt, bw, bhh), (xb, 0, zc), radius=0.03, R=M.rot_y(-tilt))
    b.box("back_support", R.BACK, frame, (0.02, 0.06, z0 - sh + 0.12), (-sd / 2 - 0.005, 0, sh + (z0 - sh) / 2 - 0.03))
    if b.chance(0.7):
        ah = b.u(0.2, 0.26)
        for j, y in enumerate((sw / 2 + 0.03, -sw / 2 - 0.03)):
            b.box(f"arm_support_{j}", R.ARM, frame, (0.04, 0.03, ah), (-0.02, y, sh - 0.02 + ah / 2))
            b.box(f"arm_pad_{j}", R.ARM, frame, (0.25, 0.07, 0.03), (0.0, y, sh - 0.02 + ah), radius=0.012)


def _chair_plastic(b: PartBuilder) -> None:
    sw, sd, sh = b.u(0.42, 0.5), b.u(0.4, 0.46), b.u(0.43, 0.47)
    shell = b.mat(b.choice(["plastic", "plastic_glossy"]), None)
    metal = b.mat(b.choice(["metal_chrome", "metal_painted", "metal_brushed"]))
    st = 0.012
    for i, x in enumerate((sd / 2 - 0.04, -sd / 2 + 0.04)):
        for j, y in enumerate((sw / 2 - 0.04, -sw / 2 + 0.04)):
            foot = (x * 1.15, y * 1.15, 0.0)
            b.cyl(f"leg_{i}{j}", R.LEG, metal, foot, (x, y, sh - st), 0.011, segments=10)
    b.box("seat", R.SEAT, shell, (sd, sw, st * 2), (0, 0, sh - st), radius=0.01)
    tilt = np.radians(b.u(8, 16))
    bh = b.u(0.3, 0.42)
    zc = sh + 0.05 + bh / 2
    b.box("back", R.BACK, shell, (st * 2, sw * 0.95, bh), (-sd / 2 - np.sin(tilt) * (zc - sh), 0, zc),
          radius=0.01, R=M.rot_y(-tilt))
    for j, y in enumerate((sw / 2 - 0.05, -sw / 2 + 0.05)):
        b.cyl(f"back_strut_{j}", R.BACK, metal, (-sd / 2 + 0.04, y, sh - st), (-sd / 2 - np.sin(tilt) * 0.1, y, sh + 0.1),
              0.009, segments=8)
    if b.chance(0.3):
        for j, y in enumerate((sw / 2, -sw / 2)):
            b.cyl(f"arm_{j}", R.ARM, metal, (sd / 2 - 0.05, y, sh), (sd / 2 - 0.05, y, sh + 0.2), 0.009, segments=8)
            b.cyl(f"arm_top_{j}", R.ARM, metal, (sd / 2 - 0.05, y, sh + 0.2), (-sd / 2, y, sh + 0.22), 0.009, segments=8)


def _upholstery(b: PartBuilder, allow_wool: bool = True) -> int:
    p = [0.65, 0.3, 0.05] if allow_wool else [0.7, 0.3, 0.0]
    return b.mat(b.choice(["cloth", "leather", "wool"], p))


def _chair_arm(b: PartBuilder) -> None:
    w, d = b.u(0.7, 0.9), b.u(0.72, 0.88)
    sh, bh, ah = b.u(0.4, 0.46), b.u(0.8, 1.0), b.u(0.55, 0.66)
    leg_h = b.u(0.06, 0.16)
    uph = _upholstery(b)
    legm = b.mat(b.choice(["wood", "metal_painted", "metal_chrome"], [0.6, 0.25, 0.15]))
    aw = b.u(0.1, 0.18)
    ct = b.u(0.1, 0.15)
    bt = b.u(0.14, 0.22)
    b.box("base", R.SEAT, uph, (d, w - 2 * aw, sh - ct - leg_h), (0, 0, leg_h + (sh - ct - leg_h) / 2), radius=0.02)
    b.box("seat_cushion", R.SEAT, uph, (d - bt, w - 2 * aw, ct), (bt / 2, 0, sh - ct / 2), radius=0.035)
    b.box("back", R.BACK, uph, (bt, w - 2 * aw, bh - leg_h), (-d / 2 + bt / 2, 0, leg_h + (bh - leg_h) / 2), radius=0.04)
    for j, y in enumerate((w / 2 - aw / 2, -w / 2 + aw / 2)):
        b.box(f"arm_{j}", R.ARM, uph, (d, aw, ah - leg_h), (0, y, leg_h + (ah - leg_h) / 2), radius=0.035)
    for i, x in enumerate((d / 2 - 0.05, -d / 2 + 0.05)):
        for j, y in enumerate((w / 2 - 0.05, -w / 2 + 0.05)):
            b.cyl(f"leg_{i}{j}", R.LEG, legm, (x, y, 0), (x, y, leg_h), 0.018, radius_top=0.022, segments=10)
    if b.chance(0.2):
        throw = b.mat("wool")
        b.box("throw", R.OTHER, throw, (0.05, w * 0.6, 0.5), (-d / 2 + bt + 0.02, w * 0.05, bh - 0.3),
              radius=0.02, R=M.rot_y(-0.15))


# --------------------------------------------------------------------------- sofa


def build_sofa(rng: np.random.Generator, lib: MaterialLibrary, variant: Optional[str] = None) -> M.SceneObject:
    """A sofa: base, seat and back cushions, arms (usually), legs (usually), throw pillows."""
    b = PartBuilder(rng, lib)
    v = _variant(b, "sofa", variant, [0.62, 0.32, 0.06])
    W, D = b.u(1.5, 2.4), b.u(0.82, 1.0)
    sh, bh, ah = b.u(0.4, 0.47), b.u(0.75, 0.95), b.u(0.55, 0.68)
    uph = b.mat(v if v != "wool" else "wool")
    legs = b.chance(0.75)
    leg_h = b.u(0.06, 0.15) if legs else 0.0
    arms = b.chance(0.9)
    aw = b.u(0.12, 0.25) if arms else 0.0
    bt = b.u(0.18, 0.26)
    ct = b.u(0.12, 0.18)
    inner = W - 2 * aw
    b.box("base", R.BASE, uph, (D, inner, sh - ct - leg_h), (0, 0, leg_h + (sh - ct - leg_h) / 2), radius=0.02)
    b.box("back_frame", R.BACK, uph, (bt * 0.5, inner, bh - leg_h), (-D / 2 + bt * 0.25, 0, leg_h + (bh - leg_h) / 2),
          radius=0.03)
    n = 2 if inner < 1.6 else 3
    cw = inner / n
    for k in range(n):
        y = -inner / 2 + (k + 0.5) * cw
        b.box(f"seat_cushion_{k}", R.SEAT, uph, (D - bt * 0.5, cw - 0.01, ct), (bt * 0.25, y, sh - ct / 2), radius=0.04)
        bc_h = bh - sh - b.u(0.0, 0.05)
        tilt = np.radians(b.u(6, 14))
        b.box(f"back_cushion_{k}", R.BACK, uph, (bt * 0.55, cw - 0.01, bc_h),
              (-D / 2 + bt * 0.5 + bt * 0.27 + np.sin(tilt) * bc_h / 2 * 0.3, y, sh + bc_h / 2), radius=0.05,
              R=M.rot_y(-tilt))
    if arms:
        style_round = b.chance(0.4)
        for j, y in enumerate((W / 2 - aw / 2, -W / 2 + aw / 2)):
            b.box(f"arm_{j}", R.ARM, uph, (D, aw, ah - leg_h), (0, y, leg_h + (ah - leg_h) / 2),
                  radius=min(aw * 0.45, 0.08) if style_round else 0.03)
    if legs:
        legm = b.mat(b.choice(["wood", "metal_painted", "metal_chrome"], [0.6, 0.25, 0.15]))
        ys = [W / 2 - 0.06, -W / 2 + 0.06] + ([0.0] if W > 2.0 else [])
        for i, x in enumerate((D / 2 - 0.06, -D / 2 + 0.06)):
            for j, y in enumerate(ys):
                if b.chance(0.5):
                    b.cyl(f"leg_{i}{j}", R.LEG, legm, (x, y, 0), (x, y, leg_h), 0.02, radius_top=0.025, segments=10)
                else:
                    b.box(f"leg_{i}{j}", R.LEG, legm, (0.045, 0.045, leg_h), (x, y, leg_h / 2))
    for k in range(int(b.rng.integers(0, 4))):
        pm = b.mat(b.choice(["cloth", "wool", "leather"], [0.6, 0.3, 0.1]))
        y = b.u(-inner / 2 + 0.25, inner / 2 - 0.25)
        s = b.u(0.38, 0.5)
        b.box(f"pillow_{k}", R.CUSHION, pm, (0.12, s, s), (-D / 2 + bt * 0.9 + 0.08, y, sh + s / 2 - 0.02), radius=0.05,
              R=M.rot_z(b.u(-0.3, 0.3)) @ M.rot_y(-0.25))
    return _obj("sofa", b, {"variant": v, "size": [D, W, bh], "seat_height": sh},
                supports=[])


# --------------------------------------------------------------------------- table


def build_diningtable(rng: np.random.Generator, lib: MaterialLibrary, variant: Optional[str] = None,
                      length: Optional[float] = None) -> M.SceneObject:
    """A dining table: top and legs (four legs, or a pedestal), apron.

    Variants: ``rect_wood``, ``round_wood`` (pedestal), ``glass`` (clear top, metal legs),
    ``laminate`` (white/gray top, metal legs: kitchens, meeting rooms).
    """
    b = PartBuilder(rng, lib)
    v = _variant(b, "diningtable", variant, [0.45, 0.2, 0.12, 0.23])
    H = b.u(0.72, 0.77)
    if v == "round_wood":
        dia = b.u(0.8, 1.2)
        tt = b.u(0.025, 0.045)
        wood = b.mat("wood")
        b.lathe("tabletop", R.TABLETOP, wood, [(0, H - tt), (dia / 2, H - tt), (dia / 2, H), (0, H)], segments=48)
        b.cyl("pedestal", R.LEG, wood, (0, 0, 0.05), (0, 0, H - tt), b.u(0.045, 0.07), segments=20)
        if b.chance(0.5):
            b.lathe("base", R.BASE, wood, [(0, 0), (dia * 0.28, 0), (dia * 0.26, 0.05), (0, 0.05)], segments=32)
        else:
            for k in range(4):
                a = np.pi / 4 + k * np.pi / 2
                c = (np.cos(a) * dia * 0.15, np.sin(a) * dia * 0.15, 0.03)
                b.box(f"foot_{k}", R.LEG, wood, (dia * 0.3, 0.06, 0.06), c, R=M.rot_z(a))
        s = dia / 2 / np.sqrt(2)
        return _obj("diningtable", b, {"variant": v, "size": [dia, dia, H], "shape": "round"},
                    supports=[(-s, -s, s, s, H)])
    L = length if length is not None else b.u(0.9, 1.8)
    Wd = b.u(0.7, 0.95) if L > 1.0 else b.u(0.7, L)
    if v == "glass":
        tt = b.u(0.008, 0.012)
        top = b.mat("glass_clear")
        legm = b.mat(b.choice(["metal_chrome", "metal_brushed", "metal_painted"]))
    elif v == "laminate":
        tt = b.u(0.025, 0.035)
        top = b.mat("plastic", b.choice(["white", "gray", "beige"]))
        legm = b.mat(b.choice(["metal_painted", "metal_brushed", "metal_chrome"]))
    else:
        tt = b.u(0.028, 0.05)
        top = b.mat("wood")
        legm = top
    b.box("tabletop", R.TABLETOP, top, (L, Wd, tt), (0, 0, H - tt / 2), radius=0.004 if v != "glass" else 0.0, grain=0)
    inset = b.u(0.04, 0.1)
    lw = b.u(0.045, 0.08) if v == "rect_wood" else b.u(0.03, 0.05)
    xs, ys = (L / 2 - inset - lw / 2, -(L / 2 - inset - lw / 2)), (Wd / 2 - inset - lw / 2, -(Wd / 2 - inset - lw / 2))
    round_legs = v != "rect_wood" or b.chance(0.3)
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            if round_legs:
                b.cyl(f"leg_{i}{j}", R.LEG, legm, (x, y, 0), (x, y, H - tt), lw / 2 * 0.8, radius_top=lw / 2, segments=14)
            else:
                b.box(f"leg_{i}{j}", R.LEG, legm, (lw, lw, H - tt), (x, y, (H - tt) / 2))
    if v == "rect_wood" or b.chance(0.3):
        ah = b.u(0.06, 0.1)
        z = H - tt - ah / 2
        b.box("apron_0", R.APRON, legm, (L - 2 * inset, 0.02, ah), (0, ys[0], z))
        b.box("apron_1", R.APRON, legm, (L - 2 * inset, 0.02, ah), (0, ys[1], z))
        b.box("apron_2", R.APRON, legm, (0.02, Wd - 2 * inset, ah), (xs[0], 0, z))
        b.box("apron_3", R.APRON, legm, (0.02, Wd - 2 * inset, ah), (xs[1], 0, z))
    return _obj("diningtable", b, {"variant": v, "size": [L, Wd, H], "shape": "rect"},
                supports=[(-L / 2 + 0.04, -Wd / 2 + 0.04, L / 2 - 0.04, Wd / 2 - 0.04, H)])


# --------------------------------------------------------------------------- tv / monitor


def build_tvmonitor(rng: np.random.Generator, lib: MaterialLibrary, variant: Optional[str] = None,
                    screen_on: Optional[bool] = None) -> M.SceneObject:
    """A TV or monitor: screen, bezel, casing, neck and stand (or a wall mount, or a CRT box).

    The screen is a decal part on the front (+x) face; when on it shows a desktop or video
    frame (emissive, text), when off a dark glossy panel.
    """
    b = PartBuilder(rng, lib)
    v = _variant(b, "tvmonitor", variant, [0.5, 0.3, 0.1, 0.1])
    on = b.chance(0.55 if v == "monitor" else 0.35) if screen_on is None else bool(screen_on)
    bez = b.mat(b.choice(["plastic", "plastic_glossy", "metal_brushed"], [0.5, 0.35, 0.15]),
                "black" if b.chance(0.8) else b.choice(["gray", "white"]))
    scr = b.mat("screen_on" if on else "screen_off")
    if v == "crt":
        W = b.u(0.36, 0.5)
        Hs = W * 0.78
        Dp = W * b.u(0.85, 1.05)
        case = b.mat("plastic", b.choice(["beige", "gray", "black"]))
        b.box("casing", R.BODY, case, (Dp, W, Hs), (-Dp / 2, 0, Hs / 2 + 0.02), radius=0.02)
        b.box("foot", R.STAND, case, (Dp * 0.6, W * 0.6, 0.02), (-Dp / 2, 0, 0.01))
        sw_, sh_ = W * 0.84, Hs * 0.8
        lib[scr].tile = (sw_, sh_)
        b.box("screen", R.SCREEN, scr, (0.004, sw_, sh_), (0.002, 0, Hs / 2 + 0.02), grain=1)
        return _obj("tvmonitor", b, {"variant": v, "size": [Dp, W, Hs + 0.02], "screen_on": on})
    if v == "monitor":
        W = b.u(0.48, 0.72)
    else:
        W = b.u(0.8, 1.45)
    aspect = b.choice([16 / 9, 16 / 10]) if v == "monitor" else 16 / 9
    bw = b.u(0.006, 0.02) if v != "monitor" else b.u(0.008, 0.022)
    sw_ = W - 2 * bw
    sh_ = sw_ / aspect
    Hp = sh_ + 2 * bw + (b.u(0.0, 0.03) if v != "monitor" else 0.0)
    pt = b.u(0.012, 0.03) if v != "crt" else 0.05
    lift = 0.0 if v == "tv_wall" else (b.u(0.07, 0.16) if v == "monitor" else b.u(0.05, 0.12))
    zc = lift + Hp / 2
    b.box("panel", R.BEZEL, bez, (pt, W, Hp), (-pt / 2, 0, zc), radius=0.003)
    cd = b.u(0.015, 0.05)
    b.box("casing", R.BODY, bez, (cd, W * 0.7, Hp * 0.6), (-pt - cd / 2, 0, zc), radius=min(cd * 0.45, 0.02))
    lib[scr].tile = (sw_, sh_)
    b.box("screen", R.SCREEN, scr, (0.002, sw_, sh_), (0.001, 0, zc + (Hp - 2 * bw - sh_) / 2 * 0), grain=1)
    if v == "monitor":
        standm = bez if b.chance(0.6) else b.mat("metal_brushed")
        b.box("neck", R.NECK, standm, (0.025, 0.06, zc - 0.01), (-pt - cd - 0.015, 0, zc / 2 + 0.005))
        if b.chance(0.6):
            b.box("stand", R.STAND, standm, (0.2, 0.24, 0.014), (-pt - 0.05, 0, 0.007), radius=0.005)
        else:
            b.lathe("stand", R.STAND, standm, [(0, 0), (0.11, 0), (0.1, 0.014), (0, 0.014)], base=(-pt - 0.04, 0, 0),
                    segments=32)
        depth = 0.24
    elif v == "tv":
        standm = bez
        if b.chance(0.5):
            b.box("neck", R.NECK, standm, (0.03, 0.12, lift + Hp * 0.3), (-pt - 0.03, 0, (lift + Hp * 0.3) / 2))
            b.box("stand", R.STAND, standm, (0.25, W * 0.35, 0.02), (-pt - 0.03, 0, 0.01), radius=0.006)
        else:
            for j, y in enumerate((W * 0.4, -W * 0.4)):
                b.box(f"foot_{j}", R.STAND, standm, (0.22, 0.04, 0.015), (-pt - 0.02, y, 0.0075))
                b.box(f"foot_post_{j}", R.STAND, standm, (0.02, 0.03, lift + 0.05), (-pt - 0.02, y, (lift + 0.05) / 2))
        depth = 0.25
    else:
        b.box("wall_mount", R.STAND, b.mat("metal_painted", "black"), (0.04, 0.3, 0.2), (-pt - cd - 0.02, 0, zc))
        depth = pt + cd + 0.04
    return _obj("tvmonitor", b, {"variant": v, "size": [depth, W, lift + Hp], "screen_on": on,
                                 "diagonal_in": float(np.hypot(sw_, sh_) / 0.0254)})


BUILDERS: dict[str, Callable[..., M.SceneObject]] = {
    "bottle": build_bottle, "chair": build_chair, "sofa": build_sofa, "diningtable": build_diningtable,
    "tvmonitor": build_tvmonitor,
}


def build_object(cls: str, rng: np.random.Generator, lib: MaterialLibrary, **kw) -> M.SceneObject:
    """Build an instance of target class ``cls`` (a key of :data:`BUILDERS`)."""
    if cls not in BUILDERS:
        raise InputError(f"unknown object class {cls!r}; known: {', '.join(BUILDERS)}")
    return BUILDERS[cls](rng, lib, **kw)
