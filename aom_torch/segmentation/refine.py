"""Per-box appearance refinement of a first MRF cut (a GrabCut-like step seeded by the OSH cut).

Not part of chapter 2: the OSH unary term of eq. 2.3 knows only where a class's pixels lie in a
box at a given depth scale, so a chair's box gets a solid band that also takes in the wall seen
between its legs. The refinement learns, for each box, a foreground and a background histogram
of a joint colour + relative-depth code from the first cut's labels (the background also takes
a ring of pixels just outside the box, which are background by construction of a tight box),
adds ``weight * -ln p(code | label)`` to the unary term, with the OSH term kept as the prior,
and cuts again. ``iterations`` repeats the step.

Codes: ``levels`` levels per RGB channel (``levels**3`` colours) times ``depth_bins`` bins of
depth over the box's own depth range, plus one bin for pixels without depth. Histograms are
counted with one ``np.bincount`` per label and box: no loop over pixels (where numba is
available, by :mod:`._fast`'s kernels, with the same codes and counts).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from aom_torch.segmentation import _fast


def appearance_codes(rgb: np.ndarray, depth: np.ndarray, levels: int, depth_bins: int,
                     depth_range: Optional[tuple[float, float]] = None) -> tuple[np.ndarray, tuple[float, float], int]:
    """Joint colour + relative-depth code of each pixel.

    Args:
        rgb: ``(..., 3)`` uint8.
        depth: ``(...)`` metres, 0 = no depth.
        levels: levels per colour channel (1-256).
        depth_bins: bins of depth over ``depth_range`` (0 = colour only); no depth has its own bin.
        depth_range: ``(lo, hi)``; default the range of the valid depth of ``depth``.
    Returns:
        ``codes`` int64 of ``depth``'s shape, the depth range used, the number of codes.

    >>> c, rng, n = appearance_codes(np.array([[[0, 0, 0], [255, 255, 255]]], np.uint8),
    ...                              np.array([[1.0, 2.0]], np.float32), 2, 2)
    >>> c.tolist(), rng, n
    ([[0, 22]], (1.0, 2.0), 24)
    """
    if (_fast.AVAILABLE and rgb.dtype == np.uint8 and rgb.ndim == 3 and isinstance(depth, np.ndarray)
            and depth.dtype == np.float32 and depth.shape == rgb.shape[:2]):
        return _codes_fast(rgb, depth, levels, depth_bins, depth_range)
    # level (channel * levels) >> 8 (0..levels-1) of each channel, in Horner form: int32 arithmetic
    # on the channels is several times faster than gathers with uint8 indices
    colour = (rgb[..., 0].astype(np.int32) * levels) >> 8
    for c in (1, 2):
        colour *= levels
        colour += (rgb[..., c].astype(np.int32) * levels) >> 8
    if depth_bins > 0:
        colour *= depth_bins + 1
    if depth_bins <= 0:
        return colour, (0.0, 0.0), levels ** 3
    depth = np.asarray(depth)
    valid = depth > 0
    if depth_range is None:
        if valid.any():
            if depth.dtype == np.float32:  # a frame's depth: no masked copy
                depth_range = (_min_positive(depth), float(np.fmax.reduce(depth, axis=None)))  # fmax: NaN-free
            else:
                d = depth[valid]
                depth_range = (float(d.min()), float(d.max()))
        else:
            depth_range = (0.0, 0.0)
    lo, hi = depth_range
    scale = np.float32(depth_bins / max(hi - lo, 1e-6))
    d = depth - np.float32(lo)
    d *= scale
    np.fmax(d, 0, out=d)  # fmax: NaN (no depth) becomes 0
    np.minimum(d, depth_bins - 1, out=d)
    colour += d.astype(np.int32)
    colour += (~valid) * np.int32(depth_bins)  # no depth: 0 above (depth 0 <= lo), so exactly depth_bins
    return colour, depth_range, levels ** 3 * (depth_bins + 1)


def _code_scale(depth_bins: int, depth_range: tuple[float, float]) -> tuple[np.float32, np.float32]:
    """``(lo, scale)`` float32 of the depth part of the codes over ``depth_range``."""
    lo, hi = depth_range
    return np.float32(lo), np.float32(depth_bins / max(hi - lo, 1e-6))


def _codes_fast(rgb: np.ndarray, depth: np.ndarray, levels: int, depth_bins: int,
                depth_range: Optional[tuple[float, float]]) -> tuple[np.ndarray, tuple[float, float], int]:
    """:func:`appearance_codes` of ``(h, w, 3)`` uint8 and ``(h, w)`` float32 with the compiled
    kernels (:mod:`._fast`): the depth range in one pass, the codes in another (the same integer
    and float32 operations)."""
    _fast._compile()
    h, w = depth.shape
    depth = np.ascontiguousarray(depth)
    bins = int(depth_bins)
    if bins > 0 and depth_range is None:
        lo, hi = _fast._depth_range(depth.view(np.int32))
        depth_range = (float(np.array(lo, np.int32).view(np.float32)), float(np.array(hi, np.int32).view(np.float32))) \
            if hi > 0 else (0.0, 0.0)
    planes = np.empty((3, h, w), dtype=np.uint8)
    _fast._planes(rgb, planes[0], planes[1], planes[2])
    codes = np.empty((h, w), dtype=np.int32)
    lo32, scale = _code_scale(bins, depth_range) if bins > 0 else (np.float32(0.0), np.float32(0.0))
    _fast._codes(planes[0], planes[1], planes[2], depth, levels, max(bins, 0), lo32, scale, np.float32(bins - 1), codes)
    if bins <= 0:
        return codes, (0.0, 0.0), levels ** 3
    return codes, depth_range, levels ** 3 * (bins + 1)


def _min_positive(depth: np.ndarray) -> float:
    """Smallest value > 0 of a float32 array that has one, without a masked copy.

    The bits of float32 values >= +0 sort as the values; minus 1 (unsigned, wrapping) sends +0 to
    the top, and negative values (sign bit set) and NaN already lie above every positive float.
    """
    bits = depth.view(np.uint32) - np.uint32(1)
    return float(np.array(bits.min() + np.uint32(1), dtype=np.uint32).view(np.float32))


def _label_log_likelihoods(codes: np.ndarray, n_codes: int, fg: np.ndarray, ring_codes: Optional[np.ndarray],
                           ring_weight: float, pseudo_count: float, ring_counts: Optional[np.ndarray] = None
                           ) -> Optional[tuple[np.ndarray, np.ndarray]]:
    """``ln p(code | fg)`` and ``ln p(code | bg)`` per code (``(n_codes,)`` each), or None.

    ``ring_counts``: the histogram of the ring's codes (:func:`ring_histogram`), instead of the
    codes themselves."""
    if (_fast.AVAILABLE and codes.ndim == 2 and codes.dtype == np.int32 and fg.dtype == np.bool_
            and fg.shape == codes.shape):
        _fast._compile()  # both histograms in one pass, the same counts as the bincount below
        nf = np.zeros(n_codes, dtype=np.int64)
        nb = np.zeros(n_codes, dtype=np.int64)
        _fast._label_counts(codes, fg, nf, nb)
        cf = nf.astype(np.float64)
        cb = nb.astype(np.float64)
    else:  # one bincount of code * 2 + label gives both histograms (no boolean-mask copies)
        both = np.bincount((codes.reshape(-1) * 2 + fg.reshape(-1)), minlength=2 * n_codes)
        cf = both[1::2].astype(np.float64)
        cb = both[0::2].astype(np.float64)
    if ring_counts is None and ring_codes is not None and ring_codes.size:
        ring_counts = np.bincount(ring_codes.reshape(-1), minlength=n_codes)
    if ring_counts is not None and ring_weight > 0 and ring_counts.any():
        cb += ring_weight * ring_counts
    if cf.sum() <= 0 or cb.sum() <= 0:
        return None
    lf = np.log(cf + pseudo_count) - np.log(cf.sum() + pseudo_count * n_codes)
    lb = np.log(cb + pseudo_count) - np.log(cb.sum() + pseudo_count * n_codes)
    return lf, lb


def appearance_unary(codes: np.ndarray, n_codes: int, fg: np.ndarray, ring_codes: Optional[np.ndarray] = None,
                     weight: float = 1.0, ring_weight: float = 1.0, pseudo_count: float = 1.0) -> Optional[np.ndarray]:
    """``(2, h, w)`` cost ``weight * -ln p(code | fg)``, ``weight * -ln p(code | bg)``.

    The foreground histogram counts the codes of ``fg``; the background one those of ``~fg``
    plus ``ring_weight`` times ``ring_codes``. ``pseudo_count`` is added to every bin. Returns
    None where a label has no sample (nothing to learn from).

    >>> codes = np.array([[0, 0, 1, 1]]); fg = np.array([[True, True, False, False]])
    >>> u = appearance_unary(codes, 2, fg, pseudo_count=1.0)
    >>> bool(u[0, 0, 0] < u[1, 0, 0]) and bool(u[0, 0, 3] > u[1, 0, 3])
    True
    """
    ll = _label_log_likelihoods(codes, n_codes, fg, ring_codes, ring_weight, pseudo_count)
    if ll is None:
        return None
    lf, lb = ll
    out = np.empty((2,) + codes.shape, dtype=np.float64)
    out[0] = -lf[codes]
    out[1] = -lb[codes]
    out *= weight
    return out


def appearance_tlinks(codes: np.ndarray, n_codes: int, fg: np.ndarray, ring_codes: Optional[np.ndarray] = None,
                      weight: float = 1.0, ring_weight: float = 1.0, pseudo_count: float = 1.0,
                      ring_counts: Optional[np.ndarray] = None) -> Optional[np.ndarray]:
    """``(h, w)`` float64 ``u[1] - u[0]`` of :func:`appearance_unary` (the t-link form of
    :func:`~.graphcut.lattice_cut`), bitwise the same, with one gather per pixel instead of
    two: the difference is taken per code first. ``ring_counts``: the ring's histogram
    (:func:`ring_histogram`) in place of ``ring_codes``."""
    ll = _label_log_likelihoods(codes, n_codes, fg, ring_codes, ring_weight, pseudo_count, ring_counts)
    if ll is None:
        return None
    lf, lb = ll
    return np.take((-lb * weight) - (-lf * weight), codes)


def ring_pixels(image: np.ndarray, box: tuple[int, int, int, int], margin: int, step: int = 1) -> np.ndarray:
    """Pixels of ``image`` (``(H, W, ...)``) in a band of ``margin`` px around ``box``, outside it.

    Returns them flattened to ``(M, ...)``; four slices, clipped to the image, each taking every
    ``step``-th row and column.

    >>> ring_pixels(np.arange(25).reshape(5, 5), (1, 1, 4, 4), 1).tolist()
    [0, 1, 2, 3, 4, 20, 21, 22, 23, 24, 5, 10, 15, 9, 14, 19]
    """
    x0, y0, x1, y1 = box
    H, W = image.shape[:2]
    if margin <= 0:
        return image[:0, :0].reshape((0,) + image.shape[2:])
    a0, a1 = max(x0 - margin, 0), min(x1 + margin, W)
    k = max(int(step), 1)
    parts = [image[max(y0 - margin, 0):y0:k, a0:a1:k], image[y1:min(y1 + margin, H):k, a0:a1:k],
             image[y0:y1:k, a0:x0:k], image[y0:y1:k, x1:a1:k]]
    return np.concatenate([p.reshape((-1,) + image.shape[2:]) for p in parts], axis=0)


def ring_histogram(rgb: np.ndarray, depth: np.ndarray, box: tuple[int, int, int, int], margin: int, step: int,
                   levels: int, depth_bins: int, depth_range: tuple[float, float]) -> np.ndarray:
    """``(n_codes,)`` int64 counts of the codes (:func:`appearance_codes` over ``depth_range``) of
    the :func:`ring_pixels` of a frame's ``(H, W, 3)`` uint8 ``rgb`` and ``(H, W)`` ``depth``.

    With the compiled kernels (float32 depth) the ring is counted where it lies, without being
    gathered; the counts are those of ``np.bincount`` of the gathered codes.
    """
    n_codes = levels ** 3 * (depth_bins + 1) if depth_bins > 0 else levels ** 3
    if _fast.AVAILABLE and rgb.dtype == np.uint8 and depth.dtype == np.float32 and rgb.ndim == 3 and margin > 0:
        _fast._compile()
        bins = int(depth_bins)
        lo, scale = _code_scale(bins, depth_range) if bins > 0 else (np.float32(0.0), np.float32(0.0))
        counts = np.zeros(n_codes, dtype=np.int64)
        x0, y0, x1, y1 = (int(v) for v in box)
        _fast._ring_counts(rgb, depth, x0, y0, x1, y1, int(margin), max(int(step), 1), levels, max(bins, 0), lo,
                           scale, np.float32(bins - 1), counts)
        return counts
    codes, _, _ = appearance_codes(ring_pixels(rgb, box, margin, step), ring_pixels(depth, box, margin, step),
                                   levels, depth_bins, depth_range)
    return np.bincount(codes.reshape(-1), minlength=n_codes)
