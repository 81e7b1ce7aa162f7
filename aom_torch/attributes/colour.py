"""The colour attributes of appendix A by HSV histogram thresholding, on an object's own pixels.

Appendix A labels the 10 colour attributes without training: the ROI is converted to HSV, hue is
binned into red / yellow / green / cyan / blue / magenta (60-degree sectors centred on 0, 60, ...)
and value into black [0, 0.25), gray [0.25, 0.5), light [0.5, 0.75), bright [0.75, 1]; an
attribute is on when its bin holds more than 25 % (hue) or 30 % (value) of the pixels. Here the
pixels are the segmentation mask's, not the whole box (the background of a box is what a
box-level colour classifier confuses with the object), pixels of low saturation or value vote for
no hue (their hue is undefined), and the thresholds are softened into probabilities with a
logistic of width :data:`SOFTNESS` so that the running mean of the OAD stays informative.

The rule and the constants are the simulator's ground-truth labelling
(:func:`aom_torch.sim.attributes.colour_attributes`, on albedo samples), so the two agree on
unshaded pixels; a test checks it.

>>> import numpy as np
>>> rgb = np.zeros((4, 4, 3), np.uint8); rgb[..., 0] = 230; rgb[..., 1] = 30; rgb[..., 2] = 30
>>> p = hsv_colour_probabilities(rgb, [np.ones((4, 4), bool)])
>>> [COLOUR_NAMES[i] for i in np.flatnonzero(p[0] > 0.5)]
['red', 'bright']
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

COLOUR_NAMES: tuple[str, ...] = ("red", "yellow", "green", "cyan", "blue", "magenta", "black", "gray", "light",
                                 "bright")
HUE_MIN_FRACTION = 0.25
VALUE_MIN_FRACTION = 0.30
HUE_MIN_SATURATION = 0.25
HUE_MIN_VALUE = 0.15
SOFTNESS = 0.04
"""Width of the logistic around each threshold, as a fraction of the pixels."""


def hue_numerator(r: np.ndarray, g: np.ndarray, b: np.ndarray, maxc: np.ndarray):
    """The numerator of the HSV hue in sixths, ``g - b``, ``b - r`` or ``r - g`` as the max channel is
    red, green or blue (red first, then green), and the three one-hot masks: ``(num, is_r, is_g, is_b)``.

    The formula is picked by one-hot products (exact: ``x * 1 + (+-0) = x``), far faster than
    masked copies; the caller divides by the chroma and adds 2 (green) or 4 (blue).
    """
    is_r = maxc == r
    is_g = (maxc == g) & ~is_r
    is_b = ~(is_r | is_g)
    q = np.subtract(g, b) * is_r
    t = np.subtract(b, r)
    t *= is_g
    q += t
    np.subtract(r, g, out=t)
    t *= is_b
    q += t
    return q, is_r, is_g, is_b


def colour_fractions(pixels: np.ndarray) -> np.ndarray:
    """``(10,)`` fractions of ``(N, 3)`` sRGB pixels in [0, 1] falling in each hue / value bin."""
    c = np.asarray(pixels, dtype=np.float32).reshape(-1, 3)
    if len(c) == 0:
        return np.zeros(10, dtype=np.float64)
    planes = np.array(c.T, order="C")  # one contiguous plane per channel: the ops below run far faster
    np.clip(planes, 0.0, 1.0, out=planes)
    return plane_fractions(planes[0], planes[1], planes[2])


def plane_fractions(r: np.ndarray, g: np.ndarray, b: np.ndarray, mx: Optional[np.ndarray] = None,
                    chromatic: Optional[np.ndarray] = None) -> np.ndarray:
    """:func:`colour_fractions` of pixels given as three ``(N,)`` float32 channels in [0, 1].

    ``mx`` (``max(r, g, b)``) and ``chromatic`` (saturation >= :data:`HUE_MIN_SATURATION` and
    value >= :data:`HUE_MIN_VALUE`) may be passed when the caller has them.

    The hue sector of each pixel is that of the textbook formula ``h = 60 * ((g - b) / d mod 6)``
    (max red), ``60 * ((b - r) / d + 2)`` (green), ``60 * ((r - g) / d + 4)`` (blue), sector
    ``floor(((h mod 360 + 30) mod 360) / 60) mod 6``, with the same float32 operations, taken
    only at the chromatic pixels and with the ``mod`` of values known to lie within one period
    done as a compare and a subtract (what ``mod`` computes there, exactly).
    """
    n = len(r)
    out = np.zeros(10, dtype=np.float64)
    if n == 0:
        return out
    if mx is None:
        mx = np.maximum(np.maximum(r, g), b)
    if chromatic is None:
        mn = np.minimum(np.minimum(r, g), b)
        # saturation (mx - mn) / max(mx, 1e-12) where mx > 0; chromatic needs mx >= HUE_MIN_VALUE > 0
        s = np.subtract(mx, mn)
        s /= np.maximum(mx, np.float32(1e-12))
        chromatic = (s >= HUE_MIN_SATURATION) & (mx >= HUE_MIN_VALUE)
    idx = np.flatnonzero(chromatic)
    if len(idx):
        rc, gc, bc, mc = r[idx], g[idx], b[idx], mx[idx]
        d = np.maximum(mc - np.minimum(np.minimum(rc, gc), bc), np.float32(1e-12))
        q, is_r, is_g, is_b = hue_numerator(rc, gc, bc, mc)
        q /= d
        # + 2 (green), + 4 (blue); red: mod 6 of a value in [-1, 1] is + 6 below 0
        q += is_g.view(np.uint8) * np.float32(2.0) + is_b.view(np.uint8) * np.float32(4.0) \
            + (is_r & (q < 0)).view(np.uint8) * np.float32(6.0)
        q *= np.float32(60.0)                                     # h in [0, 360]
        q -= (q >= 360.0) * np.float32(360.0)                     # h mod 360
        q += np.float32(30.0)
        q -= (q >= 360.0) * np.float32(360.0)                     # (h + 30) mod 360, in [0, 360)
        q /= np.float32(60.0)
        sec = np.bincount(q.astype(np.intp), minlength=7)         # floor (q >= 0); 6 is sector 0 (mod 6)
        sec[0] += sec[6]
        out[:6] = sec[:6] / n
    vbin = np.clip((mx * np.float32(4.0)).astype(np.intp), 0, 3)  # floor(v / 0.25) (v >= 0; / 0.25 is * 4)
    out[6:] = np.bincount(vbin, minlength=4)[:4] / n
    return out


def fractions_to_probabilities(frac: np.ndarray, softness: float = SOFTNESS) -> np.ndarray:
    """Soft thresholds: ``sigmoid((fraction - threshold) / softness)`` per bin, ``(..., 10)``."""
    thr = np.array([HUE_MIN_FRACTION] * 6 + [VALUE_MIN_FRACTION] * 4)
    return 1.0 / (1.0 + np.exp(-(np.asarray(frac, dtype=np.float64) - thr) / max(softness, 1e-6)))


def hsv_colour_probabilities(rgb: np.ndarray, masks: Sequence[np.ndarray],
                             boxes: Optional[Sequence[Sequence[float]]] = None,
                             softness: float = SOFTNESS) -> np.ndarray:
    """``(D, 10)`` colour-attribute probabilities of each detection, in :data:`COLOUR_NAMES` order.

    Args:
        rgb: ``(H, W, 3)`` uint8 image.
        masks: ``D`` boolean ``(H, W)`` masks (a detection's segmentation).
        boxes: the detections' boxes; an empty mask falls back to its box's pixels.
    """
    out = np.zeros((len(masks), 10))
    img = np.asarray(rgb)
    for i, m in enumerate(masks):
        px = img[np.asarray(m, dtype=bool)] if m is not None else img[:0]
        if len(px) == 0 and boxes is not None:
            x0, y0, x1, y1 = (int(np.floor(boxes[i][0])), int(np.floor(boxes[i][1])), int(np.ceil(boxes[i][2])),
                              int(np.ceil(boxes[i][3])))
            px = img[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)].reshape(-1, 3)
        out[i] = fractions_to_probabilities(colour_fractions(px / 255.0), softness)
    return out


def mask_inside_box(mask: np.ndarray, box) -> bool:
    """Whether ``mask`` has no pixel outside the clamped integer ``box`` ``[x0, y0, x1, y1]``."""
    x0, y0, x1, y1 = (int(v) for v in box)
    m = np.asarray(mask, dtype=bool)
    return int(np.count_nonzero(m)) == int(np.count_nonzero(m[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)]))


def hue_probabilities(rgb: np.ndarray, masks: Sequence[np.ndarray], boxes: Sequence[Sequence[float]],
                      fractions: Optional[np.ndarray] = None, softness: float = SOFTNESS) -> np.ndarray:
    """:func:`hsv_colour_probabilities`, reusing ``fractions`` ``(D, 10)`` where they were already
    computed (the first columns of the mask head's appearance statistics, which are
    :func:`colour_fractions` of the mask's pixels inside its box): for a mask that lies inside its
    clamped integer box those are the same numbers (uint8 / 255 is the same float32 either way), so
    only the other masks are computed again."""
    if fractions is None:
        return hsv_colour_probabilities(rgb, masks, boxes, softness)
    out = np.empty((len(masks), len(COLOUR_NAMES)))
    again = []
    for j, (m, b) in enumerate(zip(masks, boxes)):
        if mask_inside_box(m, b):
            out[j] = fractions_to_probabilities(fractions[j], softness)
        else:
            again.append(j)
    if again:
        out[again] = hsv_colour_probabilities(rgb, [masks[j] for j in again], [boxes[j] for j in again], softness)
    return out
