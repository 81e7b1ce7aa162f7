"""The numpy half of the mask features (:mod:`aom_torch.attributes.pooling`): statistics of a mask's
pixels and 3D points, material statistics (highlights, texture energy), sample membership and code histograms, and the
mask head's file reader.

Nothing here needs torch, so the onnxruntime scorer (:mod:`aom_torch.attributes.onnx_scorer`)
computes the mask stage with numpy alone; the torch path (:func:`~aom_torch.attributes.pooling.mask_stage`)
uses the same statistics and a test checks that the numpy membership and histograms equal its
tensor ones. Where numba is available, the pixel statistics of uint8 images and the gathering,
centring and filtering of the shape statistics' points run as compiled kernels
(:mod:`aom_torch.attributes._fast`, the same values bit for bit; BLAS and LAPACK stay numpy's).

>>> import numpy as np
>>> appearance_statistics(np.full((4, 4, 3), 200, np.uint8), [np.ones((4, 4), bool)], [[0, 0, 4, 4]]).shape
(1, 40)
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple, Optional, Sequence

import numpy as np

from aom_torch.attributes import _fast
from aom_torch.attributes.colour import HUE_MIN_SATURATION, HUE_MIN_VALUE, colour_fractions, plane_fractions
from aom_torch.attributes.files import META_FILE, TENSORS_FILE
from aom_torch.core.errors import InputError, ModelFileError, PathLike

VALUE_BINS = 8
SATURATION_BINS = 4
RELATIVE_BINS = 8
RELATIVE_MAX = 2.0
"""Relative value histogram: ``V / median(V of the frame)`` in ``RELATIVE_BINS`` bins over [0, 2)."""
APPEARANCE_SIZE = 10 + VALUE_BINS + SATURATION_BINS + RELATIVE_BINS + 2 + 8
SHAPE_SIZE = 15
MATERIAL_SIZE = 23
"""Length of :func:`material_statistics` (mask head version 2; version 1 heads had none)."""
MAX_POINTS = 3000
"""Shape statistics use at most this many of a mask's 3D points (evenly strided)."""
EXTENT_SCALE = 2.0
"""Metres mapped to 1 in the extent features (clipped)."""


def _box_slices(box, width: int, height: int) -> tuple[slice, slice]:
    x0, y0 = int(np.clip(np.floor(box[0]), 0, width)), int(np.clip(np.floor(box[1]), 0, height))
    x1, y1 = int(np.clip(np.ceil(box[2]), 0, width)), int(np.clip(np.ceil(box[3]), 0, height))
    return slice(y0, max(y1, y0)), slice(x0, max(x1, x0))


def _hist(v: np.ndarray, bins: int, hi: float, nonnegative: bool = False) -> np.ndarray:
    """Fractions of ``v`` in ``bins`` equal bins over ``[0, hi)``, the values beyond in the end bins.
    ``nonnegative``: the caller knows ``v >= 0`` and finite, so only the top needs folding (the same
    counts without the clip's pass)."""
    if len(v) == 0:
        return np.zeros(bins)
    if nonnegative:
        c = np.bincount((v * (bins / hi)).astype(np.intp), minlength=bins)
        c[bins - 1] += c[bins:].sum()
        return c[:bins] / len(v)
    i = np.clip((v * (bins / hi)).astype(np.int64), 0, bins - 1)
    return np.bincount(i, minlength=bins)[:bins] / len(v)


def appearance_statistics(rgb: np.ndarray, masks: Sequence[Optional[np.ndarray]],
                          boxes: Sequence[Sequence[float]]) -> np.ndarray:
    """``(D, APPEARANCE_SIZE)`` colour statistics of each mask's pixels (the box's if the mask is
    None or empty inside the box), all in [0, 1].

    Columns: 10 HSV fractions (:data:`~aom_torch.attributes.colour.COLOUR_NAMES` order),
    ``VALUE_BINS`` value and ``SATURATION_BINS`` saturation fractions, ``RELATIVE_BINS``
    fractions of value relative to the frame's median value, the highlight fraction (value
    >= 0.9, saturation < 0.2), the fill fraction of the box, and 8 fractions of the
    mask's pixels per octant of the LAB-like opponent plane (hue in coarse octants, any
    saturation above 0.08)."""
    return pixel_statistics(rgb, masks, boxes, material=False)[0]


def material_statistics(rgb: np.ndarray, masks: Sequence[Optional[np.ndarray]],
                        boxes: Sequence[Sequence[float]]) -> np.ndarray:
    """``(D, MATERIAL_SIZE)`` statistics of each mask's pixels for the reflectance attributes, in [0, 1]
    (the box's pixels if the mask is None or empty inside the box; zeros under 4 pixels).

    The simulator (:mod:`aom_torch.sim.materials`, :mod:`aom_torch.sim.render`) renders shiny,
    metal and plastic surfaces with a Blinn-Phong lobe and a Fresnel mirror term: highlights that
    stand out from the surface's own median brightness, sharp (high exponent) on chrome, broad on
    plastic, and tinted by the albedo on metal (white on plastic); cloth and brushed metal carry a
    fine texture. Columns: value (``max(R, G, B)``) percentiles 5, 25, 50, 75, 95, 99; p99 - p50 and
    p50 - p5; fractions of pixels brighter than 1.3, 1.6 and 2 times the median; mean saturation of
    the brightest 5 % and of the darker half and their ratio (/ 2, capped at 1); neighbour
    differences of value inside the mask: 4 x mean, fractions above 0.03, 0.1, 0.25; 4 x mean
    gradient at the brightest 5 %; 2 x standard deviation of value and of saturation; median value
    of the box's pixels outside the mask, and the mask's median over it (/ 2, capped at 1).

    Reads the pixels inside each box only (like :func:`appearance_statistics`), so the torch scorer
    (masks cut to their boxes) and the onnxruntime scorer (whole masks) give the same values.
    """
    return pixel_statistics(rgb, masks, boxes, appearance=False)[1]


def pixel_statistics(rgb: np.ndarray, masks: Sequence[Optional[np.ndarray]], boxes: Sequence[Sequence[float]],
                     appearance: bool = True, material: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """:func:`appearance_statistics` and :func:`material_statistics` of the same masks in one pass:
    each box's pixels are read, converted and gathered once for both.

    Args:
        rgb: ``(H, W, 3)`` uint8 (``/ 255``) or float image.
        masks, boxes: per detection (a None mask uses its box).
        appearance, material: which of the two to compute (the other is returned as zeros).
    Returns:
        ``(D, APPEARANCE_SIZE)`` and ``(D, MATERIAL_SIZE)`` float64.
    """
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"rgb: expected (H, W, 3), got {img.shape}")
    h, w = img.shape[:2]
    app = np.zeros((len(boxes), APPEARANCE_SIZE))
    mat = np.zeros((len(boxes), MATERIAL_SIZE))
    if _fast.AVAILABLE and img.dtype == np.uint8 and all(
            m is None or np.shape(m) == (h, w) for m in masks[:len(boxes)]):
        _fast.pixel_statistics_u8(img, masks, boxes, appearance, material, app, mat)   # the same values
        return np.clip(app, 0.0, 1.0), np.clip(mat, 0.0, 1.0)
    vmed = 0.0
    if appearance and h and w:  # the frame's median value, on every 4th pixel
        sub = _float_pixels(img[::4, ::4], img.dtype)
        vmed = float(np.median(np.maximum(np.maximum(sub[..., 0], sub[..., 1]), sub[..., 2])))
    for i, box in enumerate(boxes):
        ys, xs = _box_slices(box, w, h)
        planes = _float_pixels(img[ys, xs], img.dtype, planar=True)      # (3, h, w) float32
        m = masks[i] if i < len(masks) else None
        mm = np.asarray(m, dtype=bool)[ys, xs] if m is not None else None
        count = int(np.count_nonzero(mm)) if mm is not None else 0
        sel = mm if count else None                                       # None: all the box's pixels
        r, g, b = (planes[c][sel] if sel is not None else planes[c].reshape(-1) for c in range(3))
        mx = np.maximum(np.maximum(r, g), b)
        mn = np.minimum(np.minimum(r, g), b)
        sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-6), 0.0)
        if appearance:
            area = max(planes.shape[1] * planes.shape[2], 1)
            fill = float(count) / area if mm is not None else 1.0
            _appearance_row(app[i], r, g, b, mx, mn, sat, vmed, fill)
        if material and len(mx) >= 4:
            val = np.maximum(np.maximum(planes[0], planes[1]), planes[2])
            _material_row(mat[i], val, sel if sel is not None else np.ones(val.shape, bool), mx, sat)
    return np.clip(app, 0.0, 1.0), np.clip(mat, 0.0, 1.0)


def _float_pixels(a: np.ndarray, dtype, planar: bool = False) -> np.ndarray:
    """float32 pixels of ``a`` (``(..., 3)``): ``a.astype(np.float32) / 255.0`` for uint8, else the cast;
    with ``planar`` as one contiguous ``(3, ...)`` plane per channel."""
    if planar:
        out = np.empty((3,) + a.shape[:-1], np.float32)
        for c in range(3):
            out[c] = a[..., c]
    else:
        out = a.astype(np.float32)
    if dtype == np.uint8:
        out /= np.float32(255.0)
    return out


def _appearance_row(out: np.ndarray, r, g, b, mx, mn, sat, vmed: float, fill: float) -> None:
    """One row of :func:`appearance_statistics` from the ``(N,)`` float32 channels of the pixels, their
    value ``mx``, minimum ``mn`` and saturation ``sat`` (before the final clip)."""
    n = len(r)
    if n == 0:
        out[-9] = fill
        return
    chroma = np.flatnonzero(sat >= 0.08)
    oct_hist = np.zeros(8)
    if len(chroma):
        rc, gc, bc = r[chroma], g[chroma], b[chroma]
        ang = np.arctan2(np.sqrt(3.0) * (gc - bc), 2.0 * rc - gc - bc)
        # floor((ang + pi) / (pi / 4)) mod 8: the value is >= 0, so the cast floors; 8 is octant 0
        octs = np.bincount(((ang + np.pi) / (np.pi / 4)).astype(np.intp), minlength=9)
        octs[0] += octs[8:].sum()
        oct_hist = octs[:8] / n
    unit = bool(mn.min() >= 0 and mx.max() <= 1)  # (NaN fails it)
    if unit:   # in [0, 1]: colour_fractions' clip changes nothing, reuse mx and sat
        # chromatic needs mx >= HUE_MIN_VALUE, where both saturations' floors (1e-6, 1e-12) do nothing
        fractions = plane_fractions(r, g, b, mx, (sat >= HUE_MIN_SATURATION) & (mx >= HUE_MIN_VALUE))
    else:
        fractions = colour_fractions(np.stack([r, g, b], 1))
    k = 0
    for block in (fractions, _hist(mx, VALUE_BINS, 1.0, unit), _hist(sat, SATURATION_BINS, 1.0, unit),
                  _hist(mx / max(vmed, 1e-3), RELATIVE_BINS, RELATIVE_MAX, unit and np.isfinite(vmed)),
                  [np.count_nonzero((mx >= 0.9) & (sat < 0.2)) / n], [fill], oct_hist):
        block = np.asarray(block, dtype=np.float64)
        out[k:k + len(block)] = block
        k += len(block)


def _material_row(out: np.ndarray, val: np.ndarray, mm: np.ndarray, v: np.ndarray, s: np.ndarray) -> None:
    """One row of :func:`material_statistics`: ``val`` ``(h, w)`` the box's values, ``mm`` its (non-empty)
    mask, ``v`` / ``s`` the value and saturation of the mask's pixels (``val[mm]``, row-major)."""
    # percentiles depend on the values only, not their order: numpy's SIMD sort and a select in the
    # sorted copy cost less than the six selects in v
    q = np.percentile(np.sort(v), [5, 25, 50, 75, 95, 99], overwrite_input=True)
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
    out[:] = [*q, q[5] - q[2], q[2] - q[0], *(float((v > k * med).mean()) for k in (1.3, 1.6, 2.0)),
              s_hi, s_lo, min(s_hi / max(s_lo, 0.05), 2.0) / 2.0, min(4 * float(d.mean()), 1.0),
              *(float((d > t).mean()) for t in (0.03, 0.1, 0.25)), min(4 * float(grad[mm][hi].mean()), 1.0),
              2 * float(v.std()), 2 * float(s.std()), s_med, min(med / max(s_med, 1e-3), 2.0) / 2.0]


def _fit_residuals(xy: np.ndarray) -> tuple[float, float]:
    """RMS residuals of a least-squares line and circle (Kasa) through 2D points, relative to
    the points' spread (1 = no better than the spread, 0 = exact)."""
    c = xy - xy.mean(0)
    spread = float(np.sqrt((c ** 2).sum(1).mean()))
    if spread < 1e-6 or len(xy) < 5:
        return 0.0, 0.0
    ev = np.linalg.eigvalsh(c.T @ c / len(c))
    line = float(np.sqrt(max(ev[0], 0.0))) / spread
    a = np.empty((len(c), 3))
    np.multiply(c, 2, out=a[:, :2])
    a[:, 2] = 1.0
    sol, *_ = np.linalg.lstsq(a, (c ** 2).sum(1), rcond=None)
    rad = float(np.sqrt(max(sol[2] + sol[0] ** 2 + sol[1] ** 2, 0.0)))
    if rad <= 0:
        return min(line, 1.0), 1.0
    res = np.abs(np.sqrt(((c - sol[:2]) ** 2).sum(1)) - rad)
    return min(line, 1.0), min(float(np.sqrt((res ** 2).mean())) / spread, 1.0)


def shape_statistics(depth: Optional[np.ndarray], masks: Sequence[Optional[np.ndarray]],
                     boxes: Sequence[Sequence[float]], intrinsics: Optional[Sequence[float]] = None,
                     T_world_cam: Optional[np.ndarray] = None) -> np.ndarray:
    """``(D, SHAPE_SIZE)`` shape statistics of each mask's 3D points, in [0, 1].

    Args:
        depth: ``(H, W)`` metres (0 = invalid) or None (all zeros).
        masks, boxes: per detection (a None mask uses its box).
        intrinsics: ``(fx, fy, cx, cy)``.
        T_world_cam: ``(4, 4)`` camera-to-world (world z up); None = camera axes (y down).

    Columns: has-depth flag, the three principal extents (2-sigma, / :data:`EXTENT_SCALE`),
    their ratios s2/s1, s3/s1, s3/s2, the absolute up-component of the first and last
    principal axes, the vertical extent and the horizontal footprint's two extents
    (/ :data:`EXTENT_SCALE`), the line and circle residuals of the footprint, and the
    fraction of the mask with valid depth.
    """
    out = np.zeros((len(boxes), SHAPE_SIZE))
    if depth is None or intrinsics is None:
        return out
    d = np.asarray(depth, dtype=np.float32)
    h, w = d.shape[:2]
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    if T_world_cam is not None:
        T = np.asarray(T_world_cam, dtype=np.float64).reshape(4, 4)
        rot, up = T[:3, :3], np.array([0.0, 0.0, 1.0])
    else:
        rot, up = np.eye(3), np.array([0.0, -1.0, 0.0])
    basis = np.linalg.svd(np.eye(3) - np.outer(up, up))[0][:, :2]  # of the horizontal plane
    # the compiled kernels gather, centre and filter the points (the same values); BLAS and LAPACK stay numpy's
    fast = _fast.AVAILABLE and all(m is None or np.shape(m) == (h, w) for m in masks[:len(boxes)])
    if fast:
        d = np.ascontiguousarray(d)
    for i, box in enumerate(boxes):
        ys, xs = _box_slices(box, w, h)
        m = masks[i] if i < len(masks) else None
        compiled = fast
        if compiled:
            nsel, nok, pc = _fast.shape_points(d, None if m is None else np.asarray(m, dtype=bool), (ys, xs),
                                               (fx, fy, cx, cy), MAX_POINTS)
            if nsel == 0 or nok < 10:
                continue
            p = pc @ rot.T
            valid = nok / nsel
            compiled = bool(np.isfinite(p).all())     # else this box in numpy (its NaN semantics)
            if compiled:
                q = _fast.shape_centre(p)
        if not compiled:
            if m is not None:
                sel = np.asarray(m, dtype=bool)[ys, xs]
            else:
                sel = np.ones((ys.stop - ys.start, xs.stop - xs.start), bool)
            if not sel.any():
                continue
            dd = d[ys, xs]
            ok = sel & (dd > 0) & np.isfinite(dd)
            flat = np.flatnonzero(ok)  # row-major, as np.nonzero, and far faster
            if len(flat) < 10:
                continue
            flat = flat[::max(1, len(flat) // MAX_POINTS)]
            r, c = np.divmod(flat, ok.shape[1])
            z = dd.reshape(-1)[flat].astype(np.float64)
            u, v = c + xs.start + 0.5, r + ys.start + 0.5
            p = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], 1) @ rot.T
            q = p - np.median(p, 0)
            dist = np.linalg.norm(q, axis=1)
            q = q[dist < 5 * np.median(dist) + 1e-6]                        # flying pixels out
            q -= q.mean(0)
            valid = float(ok.sum()) / float(sel.sum())
        ev, vec = np.linalg.eigh(q.T @ q / max(len(q), 1))
        s = 2 * np.sqrt(np.clip(ev[::-1], 0, None))                    # s1 >= s2 >= s3
        vec = vec[:, ::-1]
        hz = q @ up
        horiz = q - np.outer(hz, up)
        xy = horiz @ basis
        hev = np.sqrt(np.clip(np.linalg.eigvalsh(np.cov(xy.T) if len(xy) > 2 else np.zeros((2, 2))), 0, None))[::-1]
        line, circ = _fit_residuals(xy)
        p95, p5 = _fast.percentile_95_5(hz) if compiled else np.percentile(hz, [95, 5])
        vz = p95 - p5
        out[i] = [1.0, *(s / EXTENT_SCALE), s[1] / max(s[0], 1e-9), s[2] / max(s[0], 1e-9),
                  s[2] / max(s[1], 1e-9), abs(vec[:, 0] @ up), abs(vec[:, 2] @ up), vz / EXTENT_SCALE,
                  *(4 * hev / EXTENT_SCALE), line, circ, valid]
    return np.clip(out, 0.0, 1.0)


def check_masks(masks: Optional[Sequence[Optional[np.ndarray]]], count: int, height: int, width: int) -> None:
    """Raise :class:`InputError` naming the first mask that is not ``(height, width)``."""
    if masks is not None and len(masks) != count:
        raise InputError(f"masks: {len(masks)} masks for {count} boxes")
    for i, m in enumerate(masks or ()):
        if m is not None and np.shape(m) != (height, width):
            raise InputError(f"masks[{i}]: expected shape ({height}, {width}) like the image, got {np.shape(m)}")


def box_mask_membership(points: np.ndarray, boxes: np.ndarray, masks: Sequence[Optional[np.ndarray]],
                        height: int, width: int) -> np.ndarray:
    """``(D, N)`` bool: the pixel under sample centre ``points[n] = (x, y)`` lies in box ``d`` and in
    its mask (the whole box where the mask is None); :func:`~aom_torch.attributes.pooling.mask_membership`
    of the masks cut to their boxes, without the ``(D, H, W)`` array.

    Args:
        points: ``(N, 2)`` sample centres, continuous pixel coordinates.
        boxes: ``(D, 4)`` clamped integer-valued boxes.
        masks: ``D`` masks ``(height, width)`` (non-zero = inside) or None.
    """
    pts = np.asarray(points)
    xi = np.clip(np.floor(pts[:, 0]).astype(np.int64), 0, width - 1)
    yi = np.clip(np.floor(pts[:, 1]).astype(np.int64), 0, height - 1)
    out = np.zeros((len(boxes), len(pts)), bool)
    for i, (x0, y0, x1, y1) in enumerate(np.round(np.asarray(boxes, np.float64)).astype(np.int64).tolist()):
        inside = np.flatnonzero((xi >= x0) & (xi < x1) & (yi >= y0) & (yi < y1))
        m = masks[i]
        out[i, inside] = True if m is None else np.asarray(m)[yi[inside], xi[inside]] != 0
    return out


def code_histograms(codes: np.ndarray, member: np.ndarray, num_codes: int) -> np.ndarray:
    """``(D, K)`` float32 histograms of ``codes (N,)`` over the samples with ``member[d]``, normalised
    to sum 1 (an empty mask gives zeros): :func:`~aom_torch.attributes.pooling.mask_histograms` in numpy."""
    c = np.asarray(codes, np.int64)
    out = np.zeros((len(member), num_codes), np.float32)
    for d, m in enumerate(member):
        n = np.bincount(c[m], minlength=num_codes)[:num_codes].astype(np.float32)
        out[d] = n / np.float32(max(float(n.sum()), 1.0))
    return out


def mask_code_histograms(pixel_xy: np.ndarray, hog_xy: np.ndarray, codes: Sequence[np.ndarray], boxes: np.ndarray,
                         masks: Sequence[Optional[np.ndarray]], sizes: Sequence[int], height: int,
                         width: int) -> np.ndarray:
    """``(D, Kc + Kt + Kh)`` float32: the colour and texton histograms of the pixel samples
    (``pixel_xy``, ``codes[0]``, ``codes[1]``) and the HOG histogram of the blocks (``hog_xy``,
    ``codes[2]``) in each box and mask: :func:`box_mask_membership` then :func:`code_histograms`
    (with numba, one compiled kernel call per detection, the same values). Masks must be
    ``(height, width)`` (:func:`check_masks`)."""
    if _fast.AVAILABLE:
        return _fast.mask_code_histograms(pixel_xy, hog_xy, codes, boxes, masks, sizes, height, width)
    px = box_mask_membership(pixel_xy, boxes, masks, height, width)
    hb = box_mask_membership(hog_xy, boxes, masks, height, width)
    kc, kt, kh = sizes
    return np.concatenate([code_histograms(codes[0], px, kc), code_histograms(codes[1], px, kt),
                           code_histograms(codes[2], hb, kh)], 1)


HEAD_FORMAT = "aom_torch.attributes.mask_head"
HEAD_VERSION = 2
"""2: the mask features end with :func:`material_statistics` (YAML ``material_size``); a version-1
head (without them) does not fit this pooling and is refused."""
HEAD_KEY = "mask_head"
"""The head lives in the box model's two files: tensors ``mask_head.*`` in ``attributes.safetensors``
and a ``mask_head`` mapping in ``attributes.yaml`` (the box model's loader ignores both)."""
HEAD_TENSOR_NAMES = ("mask_head.weight_index", "mask_head.weight_value", "mask_head.bias")


class HeadArrays(NamedTuple):
    """The mask head as stored: sparse weights of a ``(K, F)`` matrix, ``F = box_size + mask_size +
    len(classes)`` (see :class:`~aom_torch.attributes.pooling.MaskAttributeHead`)."""

    index: np.ndarray
    """``(nnz,)`` int64 flat indices into the weight matrix."""
    value: np.ndarray
    """``(nnz,)`` float32."""
    bias: np.ndarray
    """``(K,)`` float32."""
    names: tuple
    use: tuple
    classes: tuple
    box_size: int
    mask_size: int
    meta: dict

    @property
    def num_features(self) -> int:
        return self.box_size + self.mask_size + len(self.classes)

    def dense(self) -> np.ndarray:
        """``(K, F)`` float32 weight matrix."""
        w = np.zeros(len(self.names) * self.num_features, np.float32)
        w[self.index] = self.value
        return w.reshape(len(self.names), self.num_features)


def read_mask_head(folder: PathLike, box_size: int, mask_size: int) -> Optional[HeadArrays]:
    """The mask head stored in model ``folder`` (numpy arrays), None if the folder has none.

    Args:
        folder: model folder (its ``attributes.yaml`` and ``attributes.safetensors``).
        box_size, mask_size: the feature sizes the head must take (of the codebooks and this
            version's pooling).
    Raises:
        ModelFileError: an inconsistent head, naming the file (one line).
    """
    import yaml
    from safetensors import safe_open

    root = Path(folder)
    tfile, mfile = root / TENSORS_FILE, root / META_FILE
    try:
        meta = yaml.safe_load(mfile.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError, UnicodeDecodeError):
        return None                      # the box model's loader reports its own files' problems
    if not isinstance(meta, dict) or HEAD_KEY not in meta:
        return None
    try:
        head = meta[HEAD_KEY]
        if not isinstance(head, dict) or head.get("format") != HEAD_FORMAT:
            raise ModelFileError(f"mask_head: not a mask head (format "
                                 f"{head.get('format') if isinstance(head, dict) else None!r})", mfile)
        if int(head.get("version", -1)) > HEAD_VERSION:
            raise ModelFileError(f"mask_head: version {head.get('version')} is newer than this aom_torch reads", mfile)
        sizes = (int(head["box_feature_size"]), int(head["mask_feature_size"]), int(head["appearance_size"]),
                 int(head["shape_size"]), int(head.get("material_size", 0)))
        want = (int(box_size), int(mask_size), APPEARANCE_SIZE, SHAPE_SIZE, MATERIAL_SIZE)
        if sizes != want:
            old = " (a version-1 head, without the material statistics: retrain it)" if sizes[4] == 0 else ""
            raise ModelFileError(f"mask_head: feature sizes {sizes} (box, mask, appearance, shape, material) do not "
                                 f"fit the codebooks and this version's pooling {want}{old}", mfile)
        with safe_open(str(tfile), framework="np") as f:
            missing = [k for k in HEAD_TENSOR_NAMES if k not in f.keys()]
            if missing:
                raise ModelFileError(f"mask head tensors {missing} are missing", tfile)
            idx, val, bias = (f.get_tensor(k) for k in HEAD_TENSOR_NAMES)
        names = tuple(str(n) for n in head["attributes"])
        classes = tuple(str(c) for c in (head.get("classes") or []))
        k, nf = len(names), sizes[0] + sizes[1] + len(classes)
        idx, val = np.asarray(idx).astype(np.int64), np.asarray(val).astype(np.float32)
        if idx.shape != val.shape or idx.ndim != 1 or (idx.size and (int(idx.min()) < 0 or int(idx.max()) >= k * nf)):
            raise ModelFileError(f"mask_head: weight_index/weight_value do not fit a ({k}, {nf}) weight matrix", tfile)
        bias = np.asarray(bias).astype(np.float32)
        if bias.shape != (k,):
            raise ModelFileError(f"mask_head: bias has shape {bias.shape}, expected ({k},)", tfile)
        use = tuple(str(n) for n in head.get("use", names))
        bad = [n for n in use if n not in names]
        if bad:
            raise ModelFileError(f"mask head: use lists {bad}, which it has no weights for", mfile)
        extra = {key: head[key] for key in ("training", "metrics") if key in head}
        return HeadArrays(idx, val, bias, names, use, classes, sizes[0], sizes[1], extra)
    except ModelFileError:
        raise
    except Exception as exc:  # noqa: BLE001 - any malformed head is one clear error
        raise ModelFileError(f"malformed mask head ({type(exc).__name__}: {exc})".replace("\n", " "), mfile) from None
