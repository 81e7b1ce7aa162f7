"""Procedural albedo textures: wood grain, cloth weave, leather grain, knitted wool, brushed metal,
paint, carpet, planks, tiles, concrete, block walls, printed text, screens, foliage, sky.

Every generator takes a :class:`numpy.random.Generator` and returns an sRGB ``(H, W, 3)`` float32
image in [0, 1] that tiles seamlessly (noise is synthesised in the Fourier domain, so it is
periodic; cell patterns use a periodic k-d tree). Textures are mapped in metres (see
:mod:`aom_torch.sim.materials`), so the frequency content of, e.g., a cloth weave is the same in
every scene: texton and HOG features learnt on it mean something.

:class:`Texture` keeps a linear-RGB mip pyramid for the renderer, which picks the level whose
texel matches the pixel footprint (no aliasing of fine weaves at a distance).
"""

from __future__ import annotations

import string
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "Texture", "srgb_to_linear", "linear_to_srgb", "periodic_noise", "worley",
    "wood", "planks", "cloth", "leather", "wool", "brushed_metal", "plastic", "paint", "carpet",
    "tiles", "concrete", "blocks", "speckle", "cardboard", "text_label", "book_spines", "screen_content",
    "poster", "whiteboard", "foliage", "sky", "light_panel", "uniform",
]


def _srgb_to_linear_exact(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


_LUT_N = 4096
_LUT = _srgb_to_linear_exact(np.linspace(0.0, 1.0, _LUT_N))


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB (IEC 61966-2-1) to linear, elementwise (4096-entry table, inputs clipped to [0, 1])."""
    c = np.asarray(c, dtype=np.float32)
    if c.size < 64:
        return _srgb_to_linear_exact(np.clip(c, 0, 1))
    idx = np.rint(np.clip(c, 0.0, 1.0) * np.float32(_LUT_N - 1)).astype(np.int32)
    return _LUT[idx]


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """Linear to sRGB, elementwise (input clipped to [0, 1])."""
    c = np.clip(np.asarray(c, dtype=np.float32), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1 / 2.4) - 0.055).astype(np.float32)


@dataclass(eq=False)
class Texture:
    """Linear-RGB mip pyramid of a tileable albedo image.

    Attributes:
        levels: ``[(H, W, 3), (H/2, W/2, 3), ...]`` float32 linear RGB, level 0 full size.
        mean_srgb: ``(3,)`` mean sRGB colour (for reports and colour attributes).
    """

    levels: list[np.ndarray]
    mean_srgb: np.ndarray

    @classmethod
    def from_srgb(cls, img: np.ndarray) -> "Texture":
        img = np.clip(np.asarray(img, dtype=np.float32), 0.0, 1.0)
        lin = srgb_to_linear(img)
        levels = [lin]
        while min(levels[-1].shape[:2]) > 4:
            levels.append(cv2.resize(levels[-1], (levels[-1].shape[1] // 2, levels[-1].shape[0] // 2),
                                     interpolation=cv2.INTER_AREA))
        return cls(levels, img.reshape(-1, 3).mean(axis=0))

    @property
    def shape(self) -> tuple[int, int]:
        return self.levels[0].shape[:2]

    def srgb(self) -> np.ndarray:
        """Level 0 back in sRGB (``(H, W, 3)`` float32)."""
        return linear_to_srgb(self.levels[0])


# --------------------------------------------------------------------------- noise


def periodic_noise(rng: np.random.Generator, shape: tuple[int, int], beta: float = 2.0,
                   stretch: tuple[float, float] = (1.0, 1.0), lowpass: float | None = None) -> np.ndarray:
    """Tileable zero-mean unit-variance noise with power spectrum ``~ f^-beta``.

    Args:
        shape: ``(H, W)``.
        beta: spectral slope (0 white, 2 "cloudy", 3+ smooth).
        stretch: ``(along_rows, along_cols)`` frequency scale; a large second value makes streaks
            that run along the columns axis (image x), as in brushed metal or wood fibres.
        lowpass: optional cutoff in cycles/pixel (Gaussian roll-off).
    """
    h, w = shape
    white = rng.standard_normal((h, w), dtype=np.float32)
    fy = (np.fft.fftfreq(h)[:, None] * h / 64.0 * stretch[0]).astype(np.float32)
    fx = (np.fft.rfftfreq(w)[None, :] * w / 64.0 * stretch[1]).astype(np.float32)
    f = np.sqrt(fx * fx + fy * fy)
    f[0, 0] = 1.0
    amp = f ** np.float32(-beta / 2.0)
    amp[0, 0] = 0.0
    if lowpass is not None:
        fr = np.sqrt((np.fft.fftfreq(h)[:, None]) ** 2 + (np.fft.rfftfreq(w)[None, :]) ** 2)
        amp = amp * np.exp(-(fr / lowpass) ** 2).astype(np.float32)
    n = np.fft.irfft2(np.fft.rfft2(white) * amp, s=(h, w)).astype(np.float32)
    n -= n.mean()
    return n / np.float32(n.std() + 1e-12)


def worley(rng: np.random.Generator, shape: tuple[int, int], cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tileable cellular noise: distances to the nearest and second nearest seed, and the cell index.

    Distances are in units of the mean seed spacing.
    """
    h, w = shape
    n = max(4, int(cells) ** 2)
    seeds = rng.random((n, 2)) * [h, w]
    tree = cKDTree(seeds, boxsize=[h, w])
    yy, xx = np.mgrid[0:h, 0:w]
    q = np.stack([yy.ravel() + 0.5, xx.ravel() + 0.5], axis=1) % [h, w]
    d, i = tree.query(q, k=2)
    spacing = np.sqrt(h * w / n)
    f1 = (d[:, 0] / spacing).reshape(h, w).astype(np.float32)
    f2 = (d[:, 1] / spacing).reshape(h, w).astype(np.float32)
    return f1, f2, i[:, 0].reshape(h, w)


def _jitter(rng: np.random.Generator, rgb, amount: float = 0.04) -> np.ndarray:
    c = np.asarray(rgb, dtype=np.float32)
    return np.clip(c * (1.0 + amount * rng.standard_normal(3)), 0.0, 1.0).astype(np.float32)


def _shade(base, f: np.ndarray) -> np.ndarray:
    return np.clip(np.asarray(base, dtype=np.float32)[None, None, :] * f[..., None], 0.0, 1.0).astype(np.float32)


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def uniform(rgb, size: int = 8) -> np.ndarray:
    """A flat colour."""
    return np.broadcast_to(np.asarray(rgb, dtype=np.float32), (size, size, 3)).copy()


# --------------------------------------------------------------------------- materials


def wood(rng: np.random.Generator, base, size: int = 256, rings: int | None = None) -> np.ndarray:
    """Wood grain running along image x: growth rings warped by low-frequency noise, fibres, pores."""
    s = size
    rings = int(rings or rng.integers(5, 14))
    v = (np.arange(s, dtype=np.float32) / s)[:, None]
    warp = periodic_noise(rng, (s, s), beta=3.5, stretch=(1.0, 5.0))
    phase = rings * v + 0.35 * warp + 0.08 * periodic_noise(rng, (s, s), beta=2.5)
    ring = phase - np.floor(phase)
    late = _smoothstep(0.55, 0.9, ring) * (1.0 - _smoothstep(0.9, 1.0, ring))
    fibres = periodic_noise(rng, (s, s), beta=1.2, stretch=(1.0, 14.0))
    pores = periodic_noise(rng, (s, s), beta=0.3, stretch=(1.0, 6.0))
    f = 1.0 - 0.28 * late + 0.05 * fibres - 0.04 * np.clip(pores - 1.5, 0, None)
    f *= 1.0 + 0.06 * periodic_noise(rng, (s, s), beta=3.0)
    base = _jitter(rng, base, 0.05)
    img = _shade(base, f)
    img[..., 0] *= 1.0 + 0.04 * late  # late wood slightly redder
    return np.clip(img, 0, 1)


def planks(rng: np.random.Generator, base, size: int = 512, n_planks: int = 6) -> np.ndarray:
    """Floor boards along x: per-board wood, tint and staggered end joints, dark seams."""
    s = size
    grain = wood(rng, base, size=s, rings=int(rng.integers(10, 24)))
    out = np.empty_like(grain)
    pw = s // n_planks
    for j in range(n_planks):
        r0, r1 = j * pw, (j + 1) * pw if j < n_planks - 1 else s
        shift = int(rng.integers(0, s))
        row = np.roll(grain, (int(rng.integers(0, s)), shift), axis=(0, 1))[r0:r1]
        tint = 1.0 + 0.07 * rng.standard_normal(3) * np.array([1.0, 0.8, 0.6])
        row = row * tint.astype(np.float32) * float(1.0 + 0.06 * rng.standard_normal())
        joint = int(rng.integers(0, s))
        for jx in (joint, (joint + s // 2) % s):
            row[:, max(0, jx - 1):jx + 1] *= 0.55
        row[:2] *= 0.5
        out[r0:r1] = row
    return np.clip(out, 0, 1)


def cloth(rng: np.random.Generator, base, size: int = 256, threads: int | None = None,
          twill: bool | None = None, second=None) -> np.ndarray:
    """Woven fabric: plain or twill weave of warp/weft threads, yarn colour jitter, fuzz, mottling."""
    s = size
    n = int(threads or rng.integers(40, 72))
    twill = bool(rng.random() < 0.4) if twill is None else twill
    x = (np.arange(s, dtype=np.float32) / s * n)[None, :].repeat(s, 0)
    y = (np.arange(s, dtype=np.float32) / s * n)[:, None].repeat(s, 1)
    cu, cv = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - cu, y - cv
    over = ((cu + cv) % 3 == 0) if twill else ((cu + cv) % 2 == 0)
    warp = 0.72 + 0.28 * np.sin(np.pi * fx)
    weft = 0.72 + 0.28 * np.sin(np.pi * fy)
    f = np.where(over, warp, weft).astype(np.float32)
    yarn_u = (1.0 + 0.06 * rng.standard_normal(n)).astype(np.float32)[cu % n]
    yarn_v = (1.0 + 0.06 * rng.standard_normal(n)).astype(np.float32)[cv % n]
    f *= np.where(over, yarn_u, yarn_v)
    f *= 1.0 + 0.05 * periodic_noise(rng, (s, s), beta=3.0) + 0.06 * periodic_noise(rng, (s, s), beta=0.6)
    base = _jitter(rng, base, 0.03)
    img = _shade(base, f)
    if second is not None:
        sec = np.asarray(second, dtype=np.float32)
        img = np.where(over[..., None], img, _shade(sec, f))
    return img


def leather(rng: np.random.Generator, base, size: int = 256) -> np.ndarray:
    """Leather: cellular grain with dark creases between cells, pores and mottling."""
    s = size
    f1, f2, _ = worley(rng, (s, s), cells=int(rng.integers(22, 34)))
    crease = _smoothstep(0.0, 0.18, f2 - f1)
    pores = np.clip(periodic_noise(rng, (s, s), beta=0.2) - 2.0, 0, None)
    f = 0.82 + 0.18 * crease - 0.08 * pores
    f *= 1.0 + 0.07 * periodic_noise(rng, (s, s), beta=3.2)
    return _shade(_jitter(rng, base, 0.04), f)


def wool(rng: np.random.Generator, base, size: int = 256) -> np.ndarray:
    """Knitted wool: rows of V-shaped stitches with fuzzy fibres."""
    s = size
    n = int(rng.integers(18, 30))
    x = np.arange(s, dtype=np.float32)[None, :] / s * n
    y = np.arange(s, dtype=np.float32)[:, None] / s * n * 1.4
    fx = x - np.floor(x)
    st = y + 0.9 * np.abs(fx - 0.5)
    st = st - np.floor(st)
    f = 0.65 + 0.35 * np.sin(np.pi * st) ** 0.6
    f = f * (0.8 + 0.2 * np.sin(np.pi * fx) ** 0.5)
    fuzz = periodic_noise(rng, (s, s), beta=0.8)
    f = cv2.GaussianBlur(f.astype(np.float32), (0, 0), 0.8) * (1.0 + 0.08 * fuzz)
    return _shade(_jitter(rng, base, 0.04), f)


def brushed_metal(rng: np.random.Generator, base, size: int = 256) -> np.ndarray:
    """Brushed metal: fine streaks along x, faint low-frequency waviness."""
    s = size
    streak = periodic_noise(rng, (s, s), beta=1.0, stretch=(1.0, 40.0))
    f = 1.0 + 0.07 * streak + 0.03 * periodic_noise(rng, (s, s), beta=3.0) + 0.015 * periodic_noise(rng, (s, s), 0.0)
    return _shade(_jitter(rng, base, 0.02), f)


def plastic(rng: np.random.Generator, base, size: int = 128) -> np.ndarray:
    """Moulded plastic: almost uniform, faint orange-peel and low-frequency variation."""
    f = 1.0 + 0.02 * periodic_noise(rng, (size, size), 3.0) + 0.012 * periodic_noise(rng, (size, size), 0.5)
    return _shade(_jitter(rng, base, 0.02), f)


def paint(rng: np.random.Generator, base, size: int = 256) -> np.ndarray:
    """Painted plaster: roller mottling and fine roughness."""
    f = 1.0 + 0.02 * periodic_noise(rng, (size, size), 3.2) + 0.012 * periodic_noise(rng, (size, size), 0.7)
    return _shade(_jitter(rng, base, 0.015), f)


def carpet(rng: np.random.Generator, base, size: int = 256, fleck=None, tiles: int = 2) -> np.ndarray:
    """Loop-pile carpet: high-frequency two-tone flecks; ``tiles`` x ``tiles`` carpet tiles laid quarter-turned."""
    s = size
    fl = periodic_noise(rng, (s, s), beta=0.4)
    f = 0.85 + 0.12 * np.tanh(fl) + 0.05 * periodic_noise(rng, (s, s), 2.5)
    base = _jitter(rng, base, 0.03)
    img = _shade(base, f)
    if fleck is not None:
        m = (periodic_noise(rng, (s, s), beta=0.2) > 1.6)[..., None]
        img = np.where(m, _shade(np.asarray(fleck, dtype=np.float32), f), img)
    if tiles > 1:
        t = s // tiles
        yy, xx = np.mgrid[0:s, 0:s]
        checker = ((yy // t + xx // t) % 2).astype(np.float32)
        img *= (1.0 + 0.05 * (checker - 0.5))[..., None]
        seam = ((yy % t) < 1) | ((xx % t) < 1)
        img[seam] *= 0.85
    return np.clip(img, 0, 1)


def tiles(rng: np.random.Generator, base, size: int = 256, n: int = 2, grout=(0.6, 0.6, 0.58),
          marble: float = 0.5) -> np.ndarray:
    """Ceramic tiles: ``n`` x ``n`` tiles per texture tile, grout lines, per-tile tint, marbling."""
    s = size
    t = s // n
    yy, xx = np.mgrid[0:s, 0:s]
    cell = np.minimum(yy // t, n - 1) * n + np.minimum(xx // t, n - 1)
    tint = (1.0 + 0.04 * rng.standard_normal((n * n, 3))).astype(np.float32)
    veins = np.abs(periodic_noise(rng, (s, s), beta=2.6))
    f = 1.0 - marble * 0.12 * np.exp(-veins * 3.0) + 0.02 * periodic_noise(rng, (s, s), 1.0)
    img = _shade(_jitter(rng, base, 0.02), f) * tint[cell]
    gw = max(1, s // 128)
    g = ((yy % t) < gw) | ((xx % t) < gw)
    img[g] = np.asarray(grout, dtype=np.float32)
    return np.clip(img, 0, 1)


def concrete(rng: np.random.Generator, base, size: int = 256) -> np.ndarray:
    """Concrete: cloudy low and mid frequencies, small dark pits."""
    s = size
    f = 1.0 + 0.08 * periodic_noise(rng, (s, s), 3.0) + 0.05 * periodic_noise(rng, (s, s), 1.2)
    pits = np.clip(periodic_noise(rng, (s, s), beta=0.0) - 2.6, 0, None)
    f -= 0.25 * pits
    return _shade(_jitter(rng, base, 0.02), f)


def blocks(rng: np.random.Generator, base, size: int = 256, rows: int = 4, cols: int = 2,
           mortar=(0.62, 0.62, 0.6)) -> np.ndarray:
    """Painted concrete block wall in running bond (``cols`` blocks x ``rows`` courses per tile)."""
    s = size
    img = concrete(rng, base, s)
    img = img * 0.5 + _shade(np.asarray(base, dtype=np.float32), np.ones((s, s), np.float32)) * 0.5
    yy, xx = np.mgrid[0:s, 0:s]
    rh, cw = s // rows, s // cols
    course = yy // rh
    xo = (xx + (course % 2) * (cw // 2)) % s
    m = ((yy % rh) < 2) | ((xo % cw) < 2)
    img[m] = np.asarray(mortar, dtype=np.float32) * np.asarray(base, dtype=np.float32) / max(np.max(base), 1e-3)
    return np.clip(img, 0, 1)


def speckle(rng: np.random.Generator, base, size: int = 256, colours=None) -> np.ndarray:
    """Vinyl / linoleum / terrazzo: a base with flecks of a few colours."""
    s = size
    img = _shade(_jitter(rng, base, 0.02), 1.0 + 0.03 * periodic_noise(rng, (s, s), 2.5))
    colours = colours if colours is not None else [(0.2, 0.2, 0.2), (0.9, 0.9, 0.88)]
    for c in colours:
        m = periodic_noise(rng, (s, s), beta=0.6) > 1.9
        img[m] = np.asarray(c, dtype=np.float32)
    return img


def cardboard(rng: np.random.Generator, base=(0.62, 0.46, 0.3), size: int = 256) -> np.ndarray:
    """Corrugated cardboard: faint flutes along x, fibres."""
    s = size
    y = np.arange(s, dtype=np.float32)[:, None] / s * 60
    f = 1.0 + 0.025 * np.sin(2 * np.pi * y) + 0.04 * periodic_noise(rng, (s, s), 1.0, stretch=(1, 6)) \
        + 0.03 * periodic_noise(rng, (s, s), 3.0)
    return _shade(_jitter(rng, base, 0.05), np.broadcast_to(f, (s, s)).astype(np.float32))


# --------------------------------------------------------------------------- print and images

_FONTS = (cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_DUPLEX, cv2.FONT_HERSHEY_COMPLEX, cv2.FONT_HERSHEY_TRIPLEX,
          cv2.FONT_HERSHEY_PLAIN)
_LETTERS = string.ascii_uppercase + string.ascii_lowercase + string.digits


def _word(rng: np.random.Generator, lo: int = 3, hi: int = 9, upper: bool = False) -> str:
    n = int(rng.integers(lo, hi + 1))
    chars = string.ascii_uppercase if upper else _LETTERS
    return "".join(chars[int(i)] for i in rng.integers(0, len(chars), n))


def _c(colour) -> tuple[int, int, int]:
    return tuple(int(round(float(np.clip(c, 0, 1)) * 255)) for c in colour)


def _put(img: np.ndarray, text: str, org, font: int, scale: float, colour, thick: int) -> None:
    cv2.putText(img, text, (int(org[0]), int(org[1])), font, float(scale), _c(colour), int(thick), cv2.LINE_AA)


def _canvas(h: int, w: int, colour) -> np.ndarray:
    img = np.empty((h, w, 3), np.uint8)
    img[:] = _c(colour)
    return img


def _f32(img: np.ndarray) -> np.ndarray:
    return img.astype(np.float32) / 255.0


def text_label(rng: np.random.Generator, size: tuple[int, int] = (256, 512), bg=None, fg=None,
               accent=None) -> np.ndarray:
    """A printed label (bottles, boxes): brand word, lines of small text, stripes, a barcode.

    Args:
        size: ``(H, W)`` pixels; the label is mapped once over its part (decal).
    """
    h, w = size
    bg = np.asarray(bg if bg is not None else rng.random(3) * 0.9 + 0.05, dtype=np.float32)
    lum = float(bg @ [0.3, 0.59, 0.11])
    fg = np.asarray(fg if fg is not None else ((0.05, 0.05, 0.05) if lum > 0.5 else (0.95, 0.95, 0.92)), np.float32)
    accent = np.asarray(accent if accent is not None else rng.random(3), dtype=np.float32)
    img = _canvas(h, w, bg)
    if rng.random() < 0.7:
        y0 = int(rng.integers(0, h // 3))
        cv2.rectangle(img, (0, y0), (w, y0 + int(h * rng.uniform(0.05, 0.2))), _c(accent), -1)
    font = _FONTS[int(rng.integers(0, len(_FONTS)))]
    brand = _word(rng, 3, 8, upper=rng.random() < 0.5)
    scale = w / (len(brand) * 22.0 + 1)
    _put(img, brand, (w * 0.08, h * 0.5), font, scale, fg, max(1, int(scale * 2)))
    for k in range(int(rng.integers(2, 6))):
        y = h * 0.62 + k * h * 0.08
        if y > h * 0.95:
            break
        line = " ".join(_word(rng, 2, 7) for _ in range(int(rng.integers(2, 6))))
        _put(img, line, (w * 0.08, y), cv2.FONT_HERSHEY_SIMPLEX, h / 700.0, fg, 1)
    if rng.random() < 0.5:
        x0, y0 = int(w * 0.75), int(h * 0.7)
        for k in range(30):
            if rng.random() < 0.5:
                x = x0 + k * 3
                cv2.line(img, (x, y0), (x, y0 + h // 5), _c(fg), 1 + int(rng.random() < 0.3))
    return _f32(img)


def book_spines(rng: np.random.Generator, size: tuple[int, int] = (256, 512), n: int = 12) -> np.ndarray:
    """A row of book spines across x (each book a colour band with a vertical title)."""
    h, w = size
    img = np.zeros((h, w, 3), np.uint8)
    edges = np.sort(rng.choice(np.arange(8, w - 8), n - 1, replace=False))
    edges = np.concatenate([[0], edges, [w]])
    for a, b in zip(edges[:-1], edges[1:]):
        c = rng.random(3) * 0.8 + 0.1
        sw = int(b - a)
        spine = _canvas(sw, h, c)
        if sw >= 10:
            fg = (0.95, 0.93, 0.85) if c.mean() < 0.5 else (0.05, 0.05, 0.05)
            _put(spine, _word(rng, 4, 10), (h * 0.1, sw * 0.7), _FONTS[int(rng.integers(0, 4))], sw / 40.0, fg, 1)
        img[:, a:b] = np.rot90(spine, 1)
        img[:, a:a + 1] = (img[:, a:a + 1] * 0.6).astype(np.uint8)
    return _f32(img)


def screen_content(rng: np.random.Generator, size: tuple[int, int] = (270, 480), kind: str | None = None) -> np.ndarray:
    """What a switched-on screen shows: a desktop with windows and text, or a video frame."""
    h, w = size
    kind = kind or ("desktop" if rng.random() < 0.6 else "video")
    if kind == "desktop":
        img = _canvas(h, w, rng.random(3) * 0.5 + 0.2)
        img[: h // 14] = _c((0.15, 0.15, 0.17))
        for _ in range(int(rng.integers(1, 4))):
            x0, y0 = int(rng.integers(0, w // 2)), int(rng.integers(h // 10, h // 2))
            x1 = min(w - 1, x0 + int(rng.integers(w // 3, w * 3 // 4)))
            y1 = min(h - 1, y0 + int(rng.integers(h // 3, h * 2 // 3)))
            cv2.rectangle(img, (x0, y0), (x1, y1), _c((0.96, 0.96, 0.96)), -1)
            cv2.rectangle(img, (x0, y0), (x1, y0 + 10), _c(rng.random(3) * 0.6), -1)
            y = y0 + 24
            while y < y1 - 4:
                line = " ".join(_word(rng, 2, 8) for _ in range(int(rng.integers(2, 7))))
                _put(img, line, (x0 + 6, y), cv2.FONT_HERSHEY_SIMPLEX, 0.3, (0.1, 0.1, 0.1), 1)
                y += 11
        return _f32(img)
    img = _canvas(h, w, rng.random(3) * 0.6)
    for _ in range(int(rng.integers(4, 10))):
        c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        cv2.circle(img, c, int(rng.integers(h // 10, h // 2)), _c(rng.random(3)), -1)
    return np.clip(cv2.GaussianBlur(_f32(img), (0, 0), h / 25.0), 0, 1)


def poster(rng: np.random.Generator, size: tuple[int, int] = (384, 256)) -> np.ndarray:
    """A framed picture / poster: blurred colour shapes, sometimes a title."""
    h, w = size
    img = (screen_content(rng, (h, w), kind="video") * 255).astype(np.uint8)
    if rng.random() < 0.5:
        _put(img, _word(rng, 4, 9, upper=True), (w * 0.08, h * 0.9), cv2.FONT_HERSHEY_DUPLEX, w / 260.0,
             (0.95, 0.95, 0.95), 2)
    return _f32(img)


def whiteboard(rng: np.random.Generator, size: tuple[int, int] = (256, 384)) -> np.ndarray:
    """A whiteboard with a few lines of marker handwriting."""
    h, w = size
    base = np.clip(0.93 * (1.0 + 0.02 * periodic_noise(rng, (h, w), 3.0)), 0, 1)
    img = (np.repeat(base[..., None], 3, axis=2) * 255).astype(np.uint8)
    inks = [(0.1, 0.15, 0.6), (0.05, 0.05, 0.05), (0.7, 0.1, 0.1), (0.1, 0.5, 0.2)]
    for k in range(int(rng.integers(2, 7))):
        ink = inks[int(rng.integers(0, len(inks)))]
        line = " ".join(_word(rng, 2, 7) for _ in range(int(rng.integers(1, 5))))
        _put(img, line, (w * rng.uniform(0.03, 0.3), h * (0.15 + 0.13 * k)), cv2.FONT_HERSHEY_SCRIPT_SIMPLEX,
             h / 400.0, ink, 1)
    return _f32(img)


def foliage(rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """Leaves: cells of varied greens with dark gaps and central veins."""
    s = size
    f1, f2, cell = worley(rng, (s, s), cells=int(rng.integers(10, 18)))
    greens = np.array([[0.18, 0.38, 0.12], [0.25, 0.48, 0.16], [0.12, 0.3, 0.1], [0.35, 0.52, 0.2],
                       [0.2, 0.42, 0.22]], np.float32)
    pick = rng.integers(0, len(greens), cell.max() + 1)
    img = greens[pick[cell]] * (1.0 + 0.1 * rng.standard_normal((cell.max() + 1, 1))).astype(np.float32)[cell]
    gap = _smoothstep(0.0, 0.12, f2 - f1)
    img *= (0.35 + 0.65 * gap)[..., None] * (1.0 - 0.2 * f1.clip(0, 1))[..., None]
    return np.clip(img, 0, 1)


def sky(rng: np.random.Generator, size: tuple[int, int] = (256, 256)) -> np.ndarray:
    """View through a window: sky gradient above, blurred trees / buildings below."""
    h, w = size
    y = np.linspace(0, 1, h, dtype=np.float32)[:, None, None]
    top = np.array([0.55, 0.7, 0.92], np.float32)
    hor = np.array([0.85, 0.9, 0.95], np.float32)
    img = np.broadcast_to(top * (1 - y) + hor * y, (h, w, 3)).copy()
    clouds = periodic_noise(rng, (h, w), 2.8)
    img += 0.12 * np.clip(clouds, 0, None)[..., None]
    ground = h * rng.uniform(0.45, 0.7) + 18 * periodic_noise(rng, (1, w), 2.0)[0]
    mask = np.arange(h)[:, None] > ground[None, :]
    trees = np.array([0.25, 0.35, 0.2], np.float32) * (1 + 0.25 * periodic_noise(rng, (h, w), 1.5))[..., None]
    img = np.where(mask[..., None], trees, img)
    return np.clip(cv2.GaussianBlur(img, (0, 0), 1.5), 0, 1)


def light_panel(rng: np.random.Generator, size: int = 64) -> np.ndarray:
    """A ceiling light diffuser: bright, with a faint louvre grid."""
    img = np.ones((size, size, 3), np.float32)
    yy, xx = np.mgrid[0:size, 0:size]
    img[(yy % (size // 4) < 2) | (xx % (size // 4) < 2)] = 0.8
    return img
