"""Compiled CPU kernels (numba) for the per-frame image passes of the stair detector and the
statistics of the modeller's outlier removal.

* :func:`prepare_depth` — the invalid-depth threshold, the hole filling (a maximum filter,
  on the rows near invalid pixels only) and the inverse depth of
  :func:`~aom_torch.stairs.detector.depth_edges` in one kernel (``cv2.threshold``,
  ``cv2.dilate``, ``cv2.copyTo``, ``cv2.min`` and ``np.divide``);
* :func:`excess_gradient` — the gradient in excess of its local mean and its int16 conversion
  for Canny (``cv2.max``, ``cv2.divide``, ``cv2.subtract``, ``cv2.multiply``, ``astype``);
* :func:`clear_margin` — the boundary-edge removal (``cv2.dilate`` of the invalid mask and the
  masked assignment), on the rows near invalid pixels only;
* :func:`line_jumps` — the occlusion test's samples, extrapolations and signed medians;
* :func:`near_depths` — the near-side depth (median of a window's near values) of the edge pixels;
* :func:`open3d_inliers` — Open3D's ``remove_statistical_outlier`` statistics on k-NN distances.

Each computes what the OpenCV / numpy / Open3D code computes, operation for operation in the
same float32 / float64 arithmetic and order (no fast-math), so the results are the same bit for
bit (tests/stairs/test_fast.py compares both paths; NaN depth, which the detector replaces by 0
before, is invalid here while OpenCV's threshold keeps it). The Sobel gradients (OpenCV sums
their border columns in an order not reproduced here), their magnitude (OpenCV's rounds
differently, in the last bit, with the alignment of its output buffer), the box filter, Canny and
the Hough transform stay OpenCV's. Divisions follow numba's ``"numpy"`` error model (no zero
test, so the loops vectorise; the inverse depth's 1000 / 0 at invalid pixels gives inf, which
is discarded). Without numba, or with
``AOM_NUMBA=0``, :data:`AVAILABLE` is False and the OpenCV / numpy / Open3D code runs.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from aom_torch.core import jit

AVAILABLE = jit.AVAILABLE
"""Whether the compiled kernels are used (numba installed and not disabled by ``AOM_NUMBA=0``)."""

_scratch = threading.local()

_KERNELS = ("_prepare", "_excess", "_clear", "_median_sorted", "_jumps", "_near", "_open3d_keep")


def _compile() -> None:
    """Replace the kernels below by their jitted dispatchers (:func:`aom_torch.core.jit.compile_kernels`)."""
    jit.compile_kernels(globals(), _KERNELS, error_model="numpy")


# ----------------------------------------------------------------------------- depth_edges
def _prepare(depth, thr, max_depth, radius, hmax, valid, ok, inv):
    """``d0 = depth if depth > thr else 0`` (``cv2.THRESH_TOZERO``), ``valid = d0 > 0``; invalid
    pixels take the maximum of ``d0`` over the ``(2 radius + 1)^2`` square inside the image (the
    dilation), ``ok`` = filled depth > 0, ``inv = 1000 / min(filled, max_depth)`` where ok, else 0.
    ``inv`` holds the filled depth until the last pass; ``hmax`` is scratch (rows' horizontal
    maxima, only the rows an invalid pixel's square reaches). The depth has no NaN after the
    threshold, so the order of the maxima does not matter."""
    h, w = depth.shape
    row_bad = np.zeros(h, np.bool_)
    zero = np.float32(0.0)
    any_bad = False
    for y in range(h):
        src = depth[y]
        dst = inv[y]
        vr = valid[y]
        good = 0
        for x in range(w):
            v = src[x]
            z = v if v > thr else zero
            dst[x] = z
            vr[x] = z > zero
            good += vr[x]
        if good < w:
            row_bad[y] = True
            any_bad = True
    if radius > 0 and any_bad:
        need = np.zeros(h, np.bool_)
        for y in range(h):
            if row_bad[y]:
                need[max(y - radius, 0):min(y + radius, h - 1) + 1] = True
        for y in range(h):
            if not need[y]:
                continue
            src = inv[y]
            dst = hmax[y]
            dst[:] = src
            for o in range(1, min(radius, w - 1) + 1):   # shifted slices: max with x + o and x - o
                a = dst[:w - o]
                b = src[o:]
                for x in range(w - o):
                    a[x] = max(a[x], b[x])
                a = dst[o:]
                b = src[:w - o]
                for x in range(w - o):
                    a[x] = max(a[x], b[x])
        vmax = np.empty(w, np.float32)
        for y in range(h):
            if not row_bad[y]:
                continue
            y0 = max(y - radius, 0)
            y1 = min(y + radius, h - 1)
            vmax[:] = hmax[y0]
            for yy in range(y0 + 1, y1 + 1):        # the square's maximum, a row at a time
                b = hmax[yy]
                for x in range(w):
                    vmax[x] = max(vmax[x], b[x])
            vr = valid[y]
            dst = inv[y]
            for x in range(w):
                dst[x] = dst[x] if vr[x] else vmax[x]
    scale = np.float32(1000.0)
    for y in range(h):
        src = inv[y]
        o = ok[y]
        dst = inv[y]
        for x in range(w):
            z = src[x]
            good = z > zero
            o[x] = good
            m = z if z < max_depth else max_depth
            q = scale / m
            dst[x] = q if good else zero


def _excess(fx, fy, g, mean, factor, ix, iy):
    """``s = max(1 - (mean * factor) / max(g, 1e-3), 0)`` and ``ix, iy = int16(fx * s), int16(fy * s)``
    in float32, as the OpenCV calls of :func:`~aom_torch.stairs.detector.depth_edges`."""
    h, w = fx.shape
    eps = np.float32(1e-3)
    one = np.float32(1.0)
    zero = np.float32(0.0)
    for y in range(h):
        gx, gy, gg, mm, ox, oy = fx[y], fy[y], g[y], mean[y], ix[y], iy[y]
        for x in range(w):
            a = gg[x]
            den = eps if a < eps else a
            r = (mm[x] * factor) / den
            s = one - r
            s = zero if s < zero else s
            ox[x] = np.int16(gx[x] * s)
            oy[x] = np.int16(gy[x] * s)


def _clear(edges, ok, m, hbad):
    """Zero the edge pixels with an invalid pixel (``ok`` False) in their ``(2 m + 1)^2`` square
    inside the image (``hbad``: scratch, the rows' horizontal dilation of the invalid pixels)."""
    h, w = edges.shape
    row_bad = np.zeros(h, np.bool_)
    src = np.empty(w, np.uint8)
    for y in range(h):
        o = ok[y]
        dst = hbad[y]
        cnt = 0
        for x in range(w):
            b = np.uint8(1) - np.uint8(o[x])
            dst[x] = b
            cnt += b
        if cnt == 0:
            continue
        row_bad[y] = True
        src[:] = dst
        for s in range(1, min(m, w - 1) + 1):           # shifted slices: or with x + s and x - s
            a = dst[:w - s]
            b = src[s:]
            for x in range(w - s):
                a[x] |= b[x]
            a = dst[s:]
            b = src[:w - s]
            for x in range(w - s):
                a[x] |= b[x]
    for y in range(h):
        y0 = max(y - m, 0)
        y1 = min(y + m, h - 1)
        hit = False
        for yy in range(y0, y1 + 1):
            hit |= row_bad[yy]
        if not hit:
            continue
        er = edges[y]
        for yy in range(y0, y1 + 1):
            if not row_bad[yy]:
                continue
            b = hbad[yy]
            for x in range(w):
                er[x] = np.uint8(0) if b[x] else er[x]


# ----------------------------------------------------------------------------- medians
def _median_sorted(buf, k):
    """The median of the sorted ``buf[:k]`` as ``_finite_median`` takes it (inf when ``k`` is 0)."""
    if k == 0:
        return np.inf
    return (buf[(k - 1) // 2] + buf[k // 2]) / 2


# ----------------------------------------------------------------------------- line_jumps
def _jumps(seg, t, offs, inv, out):
    """``out[l]``: the occlusion test's jump of segment ``seg[l]`` (see
    :func:`~aom_torch.stairs.detector.line_jumps`), samples at fractions ``t``, pixels at
    ``offs`` (near, near + 1, -near, -(near + 1)) along the normal."""
    h, w = inv.shape
    ns = t.shape[0]
    buf = np.empty(ns, np.float64)
    zz = np.empty(4, np.float64)
    dd = np.empty(4, np.float64)
    for l in range(seg.shape[0]):
        ax, ay, bx, by = seg[l, 0], seg[l, 1], seg[l, 2], seg[l, 3]
        ex = bx - ax
        ey = by - ay
        nn = max(math.sqrt(ex * ex + ey * ey), 1e-9)
        nx = -ey / nn
        ny = ex / nn
        k = 0
        for s in range(ns):
            px = ax + t[s] * ex
            py = ay + t[s] * ey
            bad = False
            for j in range(4):
                qx = px + offs[j] * nx
                qy = py + offs[j] * ny
                u = min(max(int(np.floor(qx + 0.5)), 0), w - 1)
                v = min(max(int(np.floor(qy + 0.5)), 0), h - 1)
                z = np.float64(inv[v, u])
                zz[j] = z
                if z <= 0:
                    bad = True
                dd[j] = (u - px) * nx + (v - py) * ny
            if bad:
                continue
            den_a = dd[1] - dd[0]
            den_b = dd[3] - dd[2]
            if not (abs(den_a) > 0.25) or not (abs(den_b) > 0.25):
                continue
            a = zz[0] - dd[0] * (zz[1] - zz[0]) / den_a
            b = zz[2] - dd[2] * (zz[3] - zz[2]) / den_b
            top = a if a > b else b
            top = top if top > 1e-9 else 1e-9
            jump = (a - b) / top
            if not math.isfinite(jump):
                continue
            q = k                           # insertion: buf[:k] stays sorted
            while q > 0 and buf[q - 1] > jump:
                buf[q] = buf[q - 1]
                q -= 1
            buf[q] = jump
            k += 1
        med = _median_sorted(buf, k)
        out[l] = min(max(abs(med), 0.0), 1.0) if math.isfinite(med) else 0.0


# ----------------------------------------------------------------------------- line_edge_points
def _near(depth, valid, uu, vv, r, tol, out):
    """``out[i]``: the median of the valid depths (float64) within ``r`` rows and one column of
    pixel ``(uu[i], vv[i])`` (clamped to the image) no farther than ``(1 + tol)`` times the
    nearest one; inf where there is none."""
    h, w = depth.shape
    kmax = 3 * (2 * r + 1)
    win = np.empty(kmax, np.float64)
    buf = np.empty(kmax, np.float64)
    lim = 1.0 + tol
    for i in range(uu.shape[0]):
        u, v = uu[i], vv[i]
        n = 0
        zmin = np.inf
        for dv in range(-r, r + 1):
            y = min(max(v + dv, 0), h - 1)
            for du in range(-1, 2):
                x = min(max(u + du, 0), w - 1)
                z = np.float64(depth[y, x]) if valid[y, x] else np.inf
                win[n] = z
                n += 1
                zmin = z if z < zmin else zmin
        cut = zmin * lim
        k = 0
        for j in range(n):
            z = win[j]
            if z > cut or not math.isfinite(z):
                continue
            q = k
            while q > 0 and buf[q - 1] > z:
                buf[q] = buf[q - 1]
                q -= 1
            buf[q] = z
            k += 1
        out[i] = _median_sorted(buf, k)


# ----------------------------------------------------------------------------- statistical_outliers
def _open3d_keep(d, std_ratio, keep):
    """Open3D's statistical outlier test on the k-NN distances ``d (N, k)`` (the point itself
    included): a point's score is ``sum(d[i]) / k`` (summed in order), the threshold the mean
    plus ``std_ratio`` standard deviations (Bessel) of the positive scores, summed in point
    order over all ``N`` points; ``keep`` = 0 < score < threshold."""
    n, k = d.shape
    score = np.empty(n, np.float64)
    for i in range(n):
        s = 0.0
        for j in range(k):
            s += d[i, j]
        score[i] = s / k
    tot = 0.0
    for i in range(n):
        if score[i] > 0:
            tot += score[i]
    mean = tot / n
    sq = 0.0
    for i in range(n):
        if score[i] > 0:
            sq += (score[i] - mean) * (score[i] - mean)
    thr = mean + std_ratio * math.sqrt(sq / (n - 1))
    for i in range(n):
        keep[i] = score[i] > 0 and score[i] < thr


# ----------------------------------------------------------------------------- wrappers
def prepare_depth(depth: np.ndarray, thr: np.float32, max_depth: float, radius: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The valid mask (before filling), the filled mask and the inverse depth of ``depth``
    ``(H, W)`` float32 (see :func:`~aom_torch.stairs.detector.depth_edges`)."""
    _compile()
    d = np.ascontiguousarray(depth, dtype=np.float32)
    h, w = d.shape
    hmax = getattr(_scratch, "hmax", None)
    if hmax is None or hmax.shape != (h, w):
        hmax = _scratch.hmax = np.empty((h, w), np.float32)   # per thread, kept: no page faults per frame
    valid = np.empty((h, w), np.bool_)
    ok = np.empty((h, w), np.bool_)
    inv = np.empty((h, w), np.float32)
    _prepare(d, np.float32(thr), np.float32(max_depth), int(radius), hmax, valid, ok, inv)
    return valid, ok, inv


def excess_gradient(fx: np.ndarray, fy: np.ndarray, g: np.ndarray, mean: np.ndarray, factor: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The int16 gradients for Canny after the excess-gradient scaling (``factor`` = ``gradient_excess``)."""
    _compile()
    ix = np.empty(fx.shape, np.int16)
    iy = np.empty(fx.shape, np.int16)
    _excess(fx, fy, g, mean, np.float32(factor), ix, iy)
    return ix, iy


def clear_margin(edges: np.ndarray, ok: np.ndarray, margin: int) -> None:
    """Zero, in place, the edges within ``margin`` pixels (a square) of a pixel where ``ok`` is False."""
    _compile()
    _clear(edges, ok, int(max(margin, 0)), np.empty(edges.shape, np.uint8))


def line_jumps(inv: np.ndarray, seg: np.ndarray, t: np.ndarray, offs: np.ndarray) -> np.ndarray:
    """``(L,)`` jumps of the segments ``seg`` ``(L, 4)`` float64 on ``inv`` ``(H, W)`` float32."""
    _compile()
    out = np.empty(len(seg), np.float64)
    _jumps(np.ascontiguousarray(seg, dtype=np.float64), t, offs, np.ascontiguousarray(inv), out)
    return out


def near_depths(depth: np.ndarray, valid: np.ndarray, uu: np.ndarray, vv: np.ndarray, radius: int,
                tolerance: float) -> np.ndarray:
    """``(N,)`` float64 near-side depths of the pixels ``(uu, vv)`` (inf where none)."""
    _compile()
    out = np.empty(len(uu), np.float64)
    _near(depth, valid, np.ascontiguousarray(uu, dtype=np.int64), np.ascontiguousarray(vv, dtype=np.int64),
          int(radius), float(tolerance), out)
    return out


def open3d_inliers(dist: np.ndarray, std_ratio: float) -> np.ndarray:
    """``(M,)`` int64 sorted indices kept by Open3D's statistical test on the k-NN distances ``dist``."""
    _compile()
    keep = np.empty(len(dist), np.bool_)
    _open3d_keep(np.ascontiguousarray(dist, dtype=np.float64), float(std_ratio), keep)
    return np.flatnonzero(keep).astype(np.int64)


def warm_up() -> None:
    """Compile (or load from the disk cache) the detector's image passes and the modeller's outlier
    test on a tiny depth image. Called by :func:`aom_torch.core.jit.warm_up`."""
    from aom_torch.reconstruction.knn_grid import knn_distances

    rng = np.random.default_rng(0)
    depth = np.full((24, 32), 2.0, np.float32)
    depth[5:9, 6:12] = 0.0
    valid, ok, inv = prepare_depth(depth, np.float32(0.3), 5.0, 3)
    g = np.ones(depth.shape, np.float32)
    excess_gradient(g, g, g, g, 1.5)
    clear_margin(np.zeros(depth.shape, np.uint8), ok, 2)
    line_jumps(inv, np.array([[2.0, 12, 30, 12]]), np.linspace(0.05, 0.95, 8), np.array([2.0, 3, -2, -3]))
    near_depths(depth, valid, np.array([3, 20]), np.array([4, 15]), 3, 0.02)
    open3d_inliers(knn_distances(rng.random((60, 3)), 8, threads=1), 1.0)
