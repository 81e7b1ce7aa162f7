"""The MRF terms of one box with numpy, for the cut on the CPU (the fast path of ``MRFSegmenter``).

:func:`~.potentials.mrf_potentials` computes the terms of a padded batch of boxes as tensors
(CPU, CUDA, ONNX). On the CPU a box of 100x100 pixels is small for torch: each of its ~150 ops
costs several microseconds of dispatch. This module gives the graph cut what it needs for one
box in far fewer, larger numpy ops, with the same float32 arithmetic in the same order:

1. t-links: ``cost(background) - cost(foreground)`` of eq. 2.3, the only form of the unary term
   the cut uses. One gather per box from a per-class float64 table that holds exactly
   ``float64(alpha * -ln OSH_bg) - float64(alpha * -ln OSH_fg)`` of the float32 terms (the
   ``(u_n, v_n)`` table of pixels without depth merged in), so the t-links are bitwise those of
   the tensor path. The table is laid out ``[v_n][d_n][u_n]`` (a row of pixels at about one
   depth reads consecutive entries), the no-depth entries after the ``B`` depth bins. The
   Gaussian prior (GCS, classes without OSH) depends on the box size only and is kept per size.
2. n-links: ``D_XYZ + D_color + kappa`` (eqs. 2.4-2.6) of the ``h (w - 1)`` right edges, then
   the ``(h - 1) w`` lower edges, as one flat float64 vector in the edge order of
   :func:`~.graphcut.lattice_edges`, ready for :func:`~.graphcut.lattice_cut`.

Notes:
    The HSV cone coordinates use numpy's ``cos`` / ``sin``, which may differ from torch's in the
    last bit; everything else is the same IEEE float32 operation as the tensor path. The normal
    term of HCSN is not implemented here (that variant keeps the tensor path). Where numba is
    available, :mod:`._fast`'s kernels compute both terms, bit for bit the numpy code below, in
    a few passes per box (the numpy code runs where :data:`._fast.AVAILABLE` is False).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Optional

import numpy as np

from aom_torch.attributes.colour import hue_numerator
from aom_torch.core.errors import InputError
from aom_torch.segmentation import _fast
from aom_torch.segmentation.methods import GAUSSIAN_SIGMA_FRACTION, METHOD_TERMS

_F32 = np.float32


class BoxTerms:
    """Settings and tables of the numpy terms; :meth:`terms` gives one box's t- and n-links.

    Memory: one float64 t-link table of ``B^2 (B + 1)`` entries per class, built when the class is
    first seen (8 MB for the dissertation's ``B = 100``).

    Args:
        method: a variant of Table 2.1 without the normal term (``"hcs"``, ``"hc"``, ``"hs"``,
            ``"gcs"``).
        neglog3, neglog2: ``(C, 2, B^3)`` / ``(C, 2, B^2)`` float32 ``-ln OSH`` tables of
            :meth:`ObjectScaleHistograms.neg_log_tables`, or None (Gaussian prior for all).
        scale_max: upper edge of the ``d_n`` axis.
        Other keywords: the weights of :func:`~.potentials.mrf_potentials`.

    >>> bt = BoxTerms("hs", None, None, 3.0, alpha=500.0, beta=0.5, gamma=2000.0, kappa=250.0,
    ...               hsv_scale=255.0, xyz_floor=1e-3, colour_floor=1.0, empty_bin_probability=1e-6)
    >>> t, n = bt.terms(np.zeros((2, 3, 3), np.uint8), np.ones((2, 3), np.float32), (0, 0, 3, 2), -1,
    ...                 (525.0, 525.0, 319.5, 239.5), (640, 480))
    >>> t.shape, n.tolist()  # HS: kappa on the 2 x 2 right and 1 x 3 lower edges
    ((2, 3), [250.0, 250.0, 250.0, 250.0, 250.0, 250.0, 250.0])
    """

    def __init__(self, method: str, neglog3: Optional[np.ndarray], neglog2: Optional[np.ndarray],
                 scale_max: float, *, alpha: float, beta: float, gamma: float, kappa: float,
                 hsv_scale: float, xyz_floor: float, colour_floor: float, empty_bin_probability: float):
        if method not in METHOD_TERMS or METHOD_TERMS[method][2]:
            raise InputError(f"the numpy terms support {[m for m, t in METHOD_TERMS.items() if not t[2]]}, "
                             f"got {method!r}")
        self.method = method
        self.colour, self.spatial, _ = METHOD_TERMS[method]
        self.has_tables = method != "gcs" and neglog3 is not None and neglog2 is not None
        self.neglog3 = np.asarray(neglog3, dtype=np.float32) if self.has_tables else None
        self.neglog2 = np.asarray(neglog2, dtype=np.float32) if self.has_tables else None
        self.bins = math.isqrt(self.neglog2.shape[-1]) if self.neglog2 is not None else 0
        self.scale_max = float(scale_max)
        self.alpha, self.beta, self.gamma, self.kappa = float(alpha), float(beta), float(gamma), float(kappa)
        self.hsv_scale, self.xyz_floor, self.colour_floor = float(hsv_scale), float(xyz_floor), float(colour_floor)
        self.empty_bin_probability = float(empty_bin_probability)
        self._tables: dict[int, np.ndarray] = {}
        self._gauss: dict[tuple[int, int], np.ndarray] = {}

    # ------------------------------------------------------------------ unary

    def tlink_table(self, class_index: int) -> np.ndarray:
        """``(B * B * (B + 1),)`` float64 t-link table of a class (built on first use).

        Entry ``(iv * (B + 1) + id) * B + iu`` holds the 3D bin ``(iu, iv, id)`` for ``id < B``,
        and the no-depth bin ``(iu, iv)`` for ``id = B``: one gather for every pixel.
        """
        t = self._tables.get(class_index)
        if t is None:
            assert self.neglog3 is not None and self.neglog2 is not None
            b, a = self.bins, _F32(self.alpha)
            u3 = (a * self.neglog3[class_index]).reshape(2, b, b, b)  # float32 alpha * -ln p, [label][iu][iv][id]
            u2 = (a * self.neglog2[class_index]).reshape(2, b, b)
            t = np.empty((b, b + 1, b), dtype=np.float64)  # [iv][id or no depth][iu]
            t[:, :b, :] = (u3[1].astype(np.float64) - u3[0]).transpose(1, 2, 0)
            t[:, b, :] = (u2[1].astype(np.float64) - u2[0]).T
            t = self._tables[class_index] = t.reshape(-1)
        return t

    def gaussian_tlinks(self, h: int, w: int) -> np.ndarray:
        """``(h, w)`` float64 t-links of the Gaussian prior (GCS) for an ``h x w`` box."""
        t = self._gauss.get((h, w))
        if t is None:
            t = gaussian_tlinks(h, w, self.alpha, self.empty_bin_probability)
            t.flags.writeable = False  # shared by every box of that size
            if len(self._gauss) >= 64:
                self._gauss.clear()
            self._gauss[(h, w)] = t
        return t

    def osh_tlinks(self, depth: np.ndarray, valid: Optional[np.ndarray], class_index: int,
                   image_size: tuple[int, int]) -> np.ndarray:
        """``(h, w)`` float64 t-links of eq. 2.3 by backprojection (``depth`` >= 0, 0 where invalid;
        ``valid``: ``depth > 0``, or None to have it computed)."""
        h, w = depth.shape
        b = self.bins
        W, H = image_size
        diag = np.sqrt(_F32(w * w + h * h)) / np.sqrt(_F32(W * W + H * H))
        if _fast.AVAILABLE and depth.dtype == np.float32:  # one pass (valid is depth > 0 there)
            _fast._compile()
            iu, iv = _cell_axes(h, w, b)
            out = np.empty((h, w), dtype=np.float64)
            _fast._osh_tlinks(np.ascontiguousarray(depth), iu, iv * ((b + 1) * b),
                              self.tlink_table(class_index), diag, _F32(1.0 / self.scale_max), _F32(b), _F32(b - 1),
                              b, out)
            return out
        if valid is None:
            valid = depth > 0
        dz = depth * diag
        dz *= _F32(1.0 / self.scale_max)
        dz *= _F32(b)
        np.minimum(dz, _F32(b - 1), out=dz)  # >= 0: the cast truncates, i.e. floors
        idx = dz.astype(np.intp)  # 0 where there is no depth ...
        idx += (~valid) * b  # ... so exactly b, the no-depth entry
        idx *= b
        idx += _cells(h, w, b)
        return np.take(self.tlink_table(class_index), idx)

    # ------------------------------------------------------------------ pairwise

    def _cone(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """HSV cone coordinates ``(s cos h, s sin h, v) * hsv_scale`` of ``(h, w, 3)`` uint8."""
        rgbf = np.ascontiguousarray(rgb.transpose(2, 0, 1)).astype(np.float32)
        rgbf /= _F32(255.0)  # as tensor.float() / 255.0
        r, g, b = rgbf
        maxc = np.maximum(np.maximum(r, g), b)
        delta = maxc - np.minimum(np.minimum(r, g), b)
        inv = _F32(1.0) / np.maximum(delta, _F32(1e-12))
        s = delta / np.maximum(maxc, _F32(1e-12))
        # hue in sixths, the formula picked by the max channel (red first, then green)
        hue, _, is_g, is_b = hue_numerator(r, g, b, maxc)
        hue *= inv
        hue += is_g.view(np.uint8) * _F32(2.0) + is_b.view(np.uint8) * _F32(4.0)
        # remainder(hue, 6): only the red formula goes below 0 (not below -1)
        hue += (hue < 0) * _F32(6.0)
        hue *= _F32(math.pi / 3.0)
        s *= _F32(self.hsv_scale)
        maxc *= _F32(self.hsv_scale)
        c = np.cos(hue)
        c *= s
        s *= np.sin(hue)
        return c, s, maxc

    def nlinks(self, rgb: np.ndarray, depth: np.ndarray, valid: Optional[np.ndarray], x0: int, y0: int,
               intrinsics: tuple[float, float, float, float]) -> np.ndarray:
        """``(h (w - 1) + (h - 1) w,)`` float64 weights of the right, then the lower edges
        (``depth`` >= 0, 0 where invalid; ``valid``: ``depth > 0``, or None to have it computed)."""
        h, w = depth.shape
        nr = h * (w - 1)
        caps = np.empty(nr + (h - 1) * w, dtype=np.float64)
        if _fast.AVAILABLE and depth.dtype == np.float32 and rgb.dtype == np.uint8:
            return self._nlinks_fast(rgb, depth, x0, y0, intrinsics, caps)
        if valid is None:
            valid = depth > 0
        cone = self._cone(rgb) if self.colour and self.gamma > 0 else None
        xyz = None
        if self.spatial and self.beta > 0:
            fx, fy, cx, cy = (_F32(v) for v in intrinsics)
            u = (_F32(x0) + np.arange(w, dtype=_F32)) - cx
            v = (_F32(y0) + np.arange(h, dtype=_F32)) - cy
            px = u[None, :] * depth
            px /= fx
            py = v[:, None] * depth
            py /= fy
            xyz = (px, py, depth)
        gamma, beta, kappa = _F32(self.gamma), _F32(self.beta), _F32(self.kappa)
        for axis, out in ((1, caps[:nr]), (0, caps[nr:])):
            n = (h, w)[axis]
            if n < 2:
                continue
            ta = (slice(None), slice(1, None)) if axis else (slice(1, None), slice(None))
            tb = (slice(None), slice(0, n - 1)) if axis else (slice(0, n - 1), slice(None))
            wgt = None
            if cone is not None:  # gamma / max(d_HSV, floor), as 1 / x * gamma (torch's scalar / tensor)
                wgt = np.maximum(_norm3(cone, ta, tb), _F32(self.colour_floor))
                np.divide(_F32(1.0), wgt, out=wgt)
                wgt *= gamma
            if xyz is not None:
                ds = np.maximum(_norm3(xyz, ta, tb), _F32(self.xyz_floor))
                np.divide(_F32(1.0), ds, out=ds)
                ds *= beta
                ds *= valid[ta] & valid[tb]  # D_XYZ only where both ends have depth
                if wgt is None:
                    wgt = ds
                else:
                    wgt += ds
            if wgt is None:
                out[:] = kappa
            else:
                wgt += kappa
                out.reshape(wgt.shape)[...] = wgt
        return caps

    def _nlinks_fast(self, rgb: np.ndarray, depth: np.ndarray, x0: int, y0: int,
                     intrinsics: tuple[float, float, float, float], caps: np.ndarray) -> np.ndarray:
        """:meth:`nlinks` with the compiled kernels (:mod:`._fast`), bit for bit: the hue, ``s`` and
        ``v`` in one pass, numpy's ``cos`` / ``sin`` of the hue, then every edge in one pass."""
        _fast._compile()
        h, w = depth.shape
        depth = np.ascontiguousarray(depth)
        colour = bool(self.colour and self.gamma > 0)
        spatial = bool(self.spatial and self.beta > 0)
        c0 = c1 = c2 = px = py = depth  # the terms left out are not read
        if colour:
            planes = np.empty((3, h, w), dtype=np.uint8)
            _fast._planes(rgb, planes[0], planes[1], planes[2])
            hue, sat, c2 = np.empty((3, h, w), dtype=_F32)
            _fast._hue_cone(planes[0], planes[1], planes[2], _F32(self.hsv_scale), hue, sat, c2)
            c0 = np.cos(hue)
            c1 = np.sin(hue, out=hue)
            _fast._cone(c0, c1, sat)
        fx, fy, cx, cy = (_F32(v) for v in intrinsics)
        if spatial:
            px, py = np.empty((2, h, w), dtype=_F32)
            _fast._xyz(depth, x0, y0, fx, fy, cx, cy, px, py)
        _fast._nlinks(c0, c1, c2, px, py, depth, colour, spatial, _F32(self.gamma), _F32(self.beta),
                      _F32(self.kappa), _F32(self.colour_floor), _F32(self.xyz_floor), caps)
        return caps

    # ------------------------------------------------------------------ both

    def terms(self, rgb: np.ndarray, depth: np.ndarray, box: tuple[int, int, int, int], class_index: int,
              intrinsics: tuple[float, float, float, float], image_size: tuple[int, int]
              ) -> tuple[np.ndarray, np.ndarray]:
        """t-links and n-links of one box.

        Args:
            rgb: ``(h, w, 3)`` uint8 crop of the box; depth: ``(h, w)`` float32 metres, 0 = none.
            box: ``(x0, y0, x1, y1)`` in the image; class_index: row in the tables, -1 for the
                Gaussian prior; intrinsics: ``fx, fy, cx, cy``; image_size: ``(W, H)``.
        Returns:
            ``tlinks (h, w)`` float64 (``cost(bg) - cost(fg)``) and ``nlinks`` float64 as
            :meth:`nlinks`.
        """
        h, w = depth.shape
        if rgb.shape != (h, w, 3) or rgb.dtype != np.uint8 or (box[2] - box[0], box[3] - box[1]) != (w, h):
            raise InputError(f"rgb must be ({h}, {w}, 3) uint8 and the box {w}x{h}, got rgb {rgb.shape} "
                             f"{rgb.dtype} and box {list(box)}")
        n_classes = 0 if self.neglog3 is None else len(self.neglog3)
        if self.has_tables and class_index >= n_classes:
            raise InputError(f"class index {class_index} is outside the {n_classes} classes of the OSH tables")
        depth = np.asarray(depth, dtype=np.float32)
        if _fast.AVAILABLE:  # the kernels take valid as depth > 0, and rows read from 0
            _fast._compile()
            valid = None
            depth = np.ascontiguousarray(depth)
            if _fast._needs_sanitising(depth):  # NaN, inf or < 0: no depth (as a Frame)
                depth = np.where((depth > 0) & np.isfinite(depth), depth, _F32(0.0))
        else:
            valid = depth > 0
            if not (depth.min() >= 0 and depth.max() < np.inf):  # NaN, inf or < 0: no depth (as a Frame)
                valid &= np.isfinite(depth)
                depth = np.where(valid, depth, _F32(0.0))
        if self.has_tables and class_index >= 0:
            t = self.osh_tlinks(depth, valid, class_index, image_size)
        else:
            t = self.gaussian_tlinks(h, w)
        return t, self.nlinks(rgb, depth, valid, box[0], box[1], intrinsics)


def _cell_axes(h: int, w: int, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """``iu (w,)`` and ``iv (h,)`` intp: the ``u_n`` bin of each column and the ``v_n`` bin of each
    row of an ``h x w`` box (eq. 2.1, the float32 operations of ``osh_unary``)."""
    fb = _F32(bins)
    iu = np.minimum(np.floor((np.arange(w, dtype=_F32) + _F32(0.5)) / _F32(w) * fb), bins - 1).astype(np.intp)
    iv = np.minimum(np.floor((np.arange(h, dtype=_F32) + _F32(0.5)) / _F32(h) * fb), bins - 1).astype(np.intp)
    return iu, iv


@lru_cache(maxsize=16)
def _cells(h: int, w: int, bins: int) -> np.ndarray:
    """``(h, w)`` ``iv * (B + 1) * B + iu``: the entry of the ``(u_n, v_n)`` cell of each pixel of
    an ``h x w`` box for ``d_n`` bin 0 in a t-link table (:func:`_cell_axes`). Read-only."""
    iu, iv = _cell_axes(h, w, bins)
    c = iv[:, None] * ((bins + 1) * bins) + iu[None, :]
    c.flags.writeable = False
    return c


def _norm3(p: tuple[np.ndarray, np.ndarray, np.ndarray], a: tuple, b: tuple) -> np.ndarray:
    """``|p[a] - p[b]|`` over the three channels, ``sqrt(d0^2 + d1^2 + d2^2)`` in that order."""
    d = p[0][a] - p[0][b]
    acc = d * d
    d = p[1][a] - p[1][b]
    d *= d
    acc += d
    d = p[2][a] - p[2][b]
    d *= d
    acc += d
    return np.sqrt(acc, out=acc)


def gaussian_tlinks(h: int, w: int, alpha: float, floor: float) -> np.ndarray:
    """``(h, w)`` float64 t-links (background minus foreground unary) of the GCS Gaussian prior.

    With torch installed, those of :func:`~.potentials.gaussian_unary` (bitwise the tensor
    path); without it (the robot runtime, docs/robot.md) the same float32 operations in numpy,
    which differ in the last bits of ``exp`` / ``log`` (up to 1e-4 of the largest t-link where
    ``1 - p_f`` cancels; tests/segmentation/test_cpu_terms.py).
    """
    try:
        import torch
    except ImportError:
        torch = None
    if torch is not None:
        from aom_torch.segmentation.potentials import gaussian_unary

        u = gaussian_unary(torch.tensor([[w, h]], dtype=torch.float32), h, w, alpha, floor, torch.float32)[0].numpy()
    else:
        u = gaussian_unary_numpy(h, w, alpha, floor)
    return u[1].astype(np.float64) - u[0]


def gaussian_unary_numpy(h: int, w: int, alpha: float, floor: float = 1e-6) -> np.ndarray:
    """``(2, h, w)`` float32: :func:`~.potentials.gaussian_unary` of one ``h x w`` box with numpy."""
    wf, hf, frac = _F32(w), _F32(h), _F32(GAUSSIAN_SIGMA_FRACTION)
    x = (np.arange(w, dtype=_F32)[None, :] + _F32(0.5) - wf / _F32(2)) / (wf * frac)
    y = (np.arange(h, dtype=_F32)[:, None] + _F32(0.5) - hf / _F32(2)) / (hf * frac)
    pf = np.exp(_F32(-0.5) * (x * x + y * y))
    p = np.maximum(np.stack([pf, _F32(1) - pf]), _F32(floor))
    return _F32(alpha) * -np.log(p)
