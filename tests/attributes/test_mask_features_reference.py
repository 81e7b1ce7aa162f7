"""The fast mask statistics (planar channels, shared per-box pixels, hue only at chromatic pixels)
equal, bit for bit, the plain formulas they replace, kept here as the reference."""

import numpy as np
import pytest

from aom_torch.attributes import colour as C
from aom_torch.attributes import mask_features as M


def ref_colour_fractions(pixels):
    c = np.clip(np.asarray(pixels, dtype=np.float32).reshape(-1, 3), 0.0, 1.0)
    out = np.zeros(10, dtype=np.float64)
    if len(c) == 0:
        return out
    r, g, b = c[:, 0], c[:, 1], c[:, 2]
    mx, mn = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)
    s = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-12), 0.0)
    d = np.maximum(mx - mn, 1e-12)
    h = np.where(mx == r, ((g - b) / d) % 6.0, np.where(mx == g, (b - r) / d + 2.0, (r - g) / d + 4.0)) * 60.0
    chromatic = (s >= C.HUE_MIN_SATURATION) & (mx >= C.HUE_MIN_VALUE)
    sector = (np.floor(((h % 360.0 + 30.0) % 360.0) / 60.0).astype(np.int64)) % 6
    out[:6] = np.bincount(sector[chromatic], minlength=6)[:6] / len(c)
    vbin = np.clip(np.floor(mx / 0.25).astype(np.int64), 0, 3)
    out[6:] = np.bincount(vbin, minlength=4)[:4] / len(c)
    return out


def ref_appearance_statistics(rgb, masks, boxes):
    img = np.asarray(rgb)
    h, w = img.shape[:2]
    f = img.astype(np.float32) / (255.0 if img.dtype == np.uint8 else 1.0)
    vmed = float(np.median(f[::4, ::4].max(axis=2))) if h and w else 0.0
    out = np.zeros((len(boxes), M.APPEARANCE_SIZE))
    for i, box in enumerate(boxes):
        ys, xs = M._box_slices(box, w, h)
        crop = f[ys, xs]
        m = masks[i] if i < len(masks) else None
        mm = np.asarray(m, dtype=bool)[ys, xs] if m is not None else None
        px = crop[mm] if mm is not None and mm.any() else crop.reshape(-1, 3)
        area = max(crop.shape[0] * crop.shape[1], 1)
        fill = float(mm.sum()) / area if mm is not None else 1.0
        if len(px) == 0:
            out[i, -9] = fill
            continue
        r, g, b = px[:, 0], px[:, 1], px[:, 2]
        mx, mn = np.maximum(np.maximum(r, g), b), np.minimum(np.minimum(r, g), b)
        sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-6), 0.0)
        rel = mx / max(vmed, 1e-3)
        ang = np.arctan2(np.sqrt(3.0) * (g - b), 2.0 * r - g - b)
        octant = (np.floor((ang + np.pi) / (np.pi / 4)).astype(np.int64)) % 8
        chroma = sat >= 0.08
        oct_hist = np.bincount(octant[chroma], minlength=8)[:8] / len(px)
        k = 0
        for block in (ref_colour_fractions(px), M._hist(mx, M.VALUE_BINS, 1.0), M._hist(sat, M.SATURATION_BINS, 1.0),
                      M._hist(rel, M.RELATIVE_BINS, M.RELATIVE_MAX), [float(((mx >= 0.9) & (sat < 0.2)).mean())],
                      [fill], oct_hist):
            block = np.asarray(block, dtype=np.float64)
            out[i, k:k + len(block)] = block
            k += len(block)
    return np.clip(out, 0.0, 1.0)


def ref_material_statistics(rgb, masks, boxes):
    img = np.asarray(rgb)
    h, w = img.shape[:2]
    out = np.zeros((len(boxes), M.MATERIAL_SIZE))
    for i, box in enumerate(boxes):
        ys, xs = M._box_slices(box, w, h)
        crop = img[ys, xs].astype(np.float32) / (255.0 if img.dtype == np.uint8 else 1.0)
        m = masks[i] if i < len(masks) else None
        mm = np.asarray(m, dtype=bool)[ys, xs] if m is not None else None
        if mm is None or not mm.any():
            mm = np.ones(crop.shape[:2], bool)
        if mm.sum() < 4:
            continue
        r, g, b = crop[..., 0], crop[..., 1], crop[..., 2]
        val = np.maximum(np.maximum(r, g), b)
        low = np.minimum(np.minimum(r, g), b)
        sat = np.where(val > 0, (val - low) / np.maximum(val, 1e-6), 0.0)
        v, s = val[mm], sat[mm]
        q = np.percentile(v, [5, 25, 50, 75, 95, 99])
        med = max(float(q[2]), 1e-3)
        hi, lo = v >= q[4], v <= q[2]
        s_hi, s_lo = float(s[hi].mean()), float(s[lo].mean())
        dx, dy = np.abs(np.diff(val, axis=1)), np.abs(np.diff(val, axis=0))
        d = np.concatenate([dx[mm[:, 1:] & mm[:, :-1]], dy[mm[1:, :] & mm[:-1, :]]])
        if len(d) == 0:
            d = np.zeros(1)
        grad = np.zeros_like(val)
        grad[:, 1:] = np.maximum(grad[:, 1:], dx)
        grad[1:, :] = np.maximum(grad[1:, :], dy)
        sur = val[~mm]
        s_med = float(np.median(sur)) if len(sur) >= 4 else med
        out[i] = [*q, q[5] - q[2], q[2] - q[0], *(float((v > k * med).mean()) for k in (1.3, 1.6, 2.0)),
                  s_hi, s_lo, min(s_hi / max(s_lo, 0.05), 2.0) / 2.0, min(4 * float(d.mean()), 1.0),
                  *(float((d > t).mean()) for t in (0.03, 0.1, 0.25)), min(4 * float(grad[mm][hi].mean()), 1.0),
                  2 * float(v.std()), 2 * float(s.std()), s_med, min(med / max(s_med, 1e-3), 2.0) / 2.0]
    return np.clip(out, 0.0, 1.0)


def test_colour_fractions_equal_the_plain_formula_pixel_by_pixel_over_every_colour_class():
    rng = np.random.default_rng(0)
    u8 = rng.integers(0, 256, (200_000, 3)).astype(np.float32) / 255.0
    special = np.array([[0, 0, 0], [1, 1, 1], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [1, 0, 1],
                        [1, 0, 1e-7], [1, 1e-7, 0], [0.5, 0.5, 0.5], [0.15, 0.1125, 0.1125], [0.2, 0.15, 0.15]],
                       np.float32)
    # every pixel alone (so a wrong sector cannot be offset by another pixel's), then in batches
    for px in list(special) + list(u8[:3000]):
        np.testing.assert_array_equal(C.colour_fractions(px[None]), ref_colour_fractions(px[None]))
    for n in (0, 1, 7, 1000, 200_000):
        np.testing.assert_array_equal(C.colour_fractions(u8[:n]), ref_colour_fractions(u8[:n]))
    wide = rng.uniform(-0.3, 1.3, (5000, 3))                       # out of [0, 1], float64: clipped first
    np.testing.assert_array_equal(C.colour_fractions(wide), ref_colour_fractions(wide))


def _scene(rng, h, w, d, dtype):
    img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    img[: h // 2, : w // 2] = (230, 30, 30)                       # a flat saturated patch, and a bright one
    img[h // 2:, w // 2:] = 250
    if dtype != np.uint8:
        img = img.astype(dtype) / 255.0
    masks, boxes = [], []
    for j in range(d):
        x0, y0 = rng.integers(0, w - 2), rng.integers(0, h - 2)
        boxes.append([x0 + rng.uniform(-0.4, 0.4), y0, min(x0 + rng.integers(1, 40), w) + 0.3, y0 + rng.integers(1, 40)])
        kind = j % 5
        m = None if kind == 0 else (rng.random((h, w)) < rng.uniform(0.05, 0.95))
        if kind == 3:
            m[:] = False                                          # empty: the box's pixels
        if kind == 4:
            m[:] = False
            m[y0, x0] = True                                      # a single pixel: no material row
        masks.append(m)
    return img, masks, boxes


@pytest.mark.parametrize("dtype", [np.uint8, np.float32, np.float64])
def test_appearance_and_material_statistics_equal_the_plain_formulas(dtype):
    rng = np.random.default_rng(1)
    for trial in range(15):
        img, masks, boxes = _scene(rng, int(rng.integers(6, 70)), int(rng.integers(6, 90)), int(rng.integers(1, 7)),
                                   dtype)
        app, mat = ref_appearance_statistics(img, masks, boxes), ref_material_statistics(img, masks, boxes)
        np.testing.assert_array_equal(M.appearance_statistics(img, masks, boxes), app)
        np.testing.assert_array_equal(M.material_statistics(img, masks, boxes), mat)
        both = M.pixel_statistics(img, masks, boxes)
        np.testing.assert_array_equal(both[0], app)
        np.testing.assert_array_equal(both[1], mat)
        assert app[:, :10].sum() > 0 and np.abs(mat).sum() > 0


def test_appearance_statistics_of_an_image_outside_zero_one_clip_only_the_hsv_fractions():
    rng = np.random.default_rng(2)
    img = rng.uniform(-0.2, 1.4, (30, 40, 3)).astype(np.float32)
    masks, boxes = [rng.random((30, 40)) < 0.5, None], [[2, 3, 30, 28], [0, 0, 40, 30]]
    np.testing.assert_array_equal(M.appearance_statistics(img, masks, boxes), ref_appearance_statistics(img, masks, boxes))
    np.testing.assert_array_equal(M.material_statistics(img, masks, boxes), ref_material_statistics(img, masks, boxes))


def test_a_nan_pixel_outside_the_boxes_gives_the_plain_formulas_values_and_no_crash():
    rng = np.random.default_rng(4)
    img = rng.random((24, 32, 3)).astype(np.float32)
    img[0, 0] = np.nan                                             # on the every-4th grid of the median
    masks, boxes = [rng.random((24, 32)) < 0.5], [[4, 4, 30, 22]]
    with np.errstate(invalid="ignore"):                            # NaN cast to a bin index, as before
        np.testing.assert_array_equal(M.appearance_statistics(img, masks, boxes),
                                      ref_appearance_statistics(img, masks, boxes))
        img[5, 6] = np.nan                                         # and one inside the box
        np.testing.assert_array_equal(M.appearance_statistics(img, masks, boxes),
                                      ref_appearance_statistics(img, masks, boxes))
