"""Compiled CPU kernels of the mapper (numba, through :mod:`aom_torch.core.jit`).

:func:`box_votes` is the per-point loop of :func:`aom_torch.mapping.objects.box_consistency`: the
multi-view box vote of every refit projects each model point into up to 60 views, which numpy does
in about fifteen passes over the points per view. The kernel does each point and view in one
step, in blocks of points that stay in cache while every view is visited. The projection
``R p + t`` is summed x, y, z in that order (numpy's ``matmul`` may round it differently in the
last bit); the divisions, offsets and comparisons are numpy's, in the same order.
:func:`mask_votes` is likewise the loop of :func:`aom_torch.mapping.objects.mask_votes`.
"""

from __future__ import annotations

import numpy as np

from aom_torch.core import jit

AVAILABLE = jit.AVAILABLE
"""Whether :func:`box_votes` can run (numba installed, ``AOM_NUMBA`` not 0)."""

_KERNELS = ("_camera", "_load_block", "_box_votes", "_box_votes_occluded", "_mask_votes")
_BLOCK = 2048


def _camera(c):
    """A camera row's ``R`` (row-major), ``t`` and ``fx, cx, fy, cy`` as scalars."""
    return c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11], c[12], c[13], c[14], c[15]


def _load_block(pts, s, m, bx, by, bz, bs, bi):
    """Points ``s .. s + m`` as three contiguous coordinate rows, their counts zeroed."""
    for i in range(m):
        bx[i] = pts[s + i, 0]
        by[i] = pts[s + i, 1]
        bz[i] = pts[s + i, 2]
        bs[i] = 0
        bi[i] = 0


def _box_votes(pts, cams, min_depth, block, seen, inside):
    n = pts.shape[0]
    bx = np.empty(block, np.float64)
    by = np.empty(block, np.float64)
    bz = np.empty(block, np.float64)
    bs = np.zeros(block, np.int32)
    bi = np.zeros(block, np.int32)
    for s in range(0, n, block):
        m = min(block, n - s)
        _load_block(pts, s, m, bx, by, bz, bs, bi)
        for v in range(cams.shape[0]):
            c = cams[v]
            r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2, fx, cx, fy, cy = _camera(c)
            width, height = c[16], c[17]
            x0, x1, y0, y1 = c[18], c[19], c[20], c[21]
            for i in range(m):
                px, py, pz = bx[i], by[i], bz[i]
                x = px * r00 + py * r01 + pz * r02 + t0
                y = px * r10 + py * r11 + pz * r12 + t1
                z = px * r20 + py * r21 + pz * r22 + t2
                front = z > min_depth
                zs = z if front else 1.0          # behind the camera: any divisor, the point is out
                u = x * fx / zs + cx
                w = y * fy / zs + cy
                # & not `and`: no branches, so the loop over the block's points vectorises
                img = front & (u >= 0.0) & (u < width) & (w >= 0.0) & (w < height)
                box = img & (u >= x0) & (u < x1) & (w >= y0) & (w < y1)
                bs[i] += np.int32(img)
                bi[i] += np.int32(box)
        for i in range(m):
            seen[s + i] = bs[i]
            inside[s + i] = bi[i]


def box_votes(pts: np.ndarray, cams: np.ndarray, min_depth: float) -> tuple[np.ndarray, np.ndarray]:
    """``(seen, inside)`` ``(N,)`` int32 of ``pts`` ``(N, 3)`` float64 for the cameras ``cams``
    ``(V, 22)``: the rows of ``R`` (world to camera), ``t``, ``fx, cx, fy, cy``, image width and
    height, and the grown box ``x0, x1, y0, y1`` clipped to the image."""
    # numpy's error model: the divisions raise nothing, the loop has no branch and vectorises
    jit.compile_kernels(globals(), _KERNELS, error_model="numpy")
    seen = np.zeros(len(pts), dtype=np.int32)
    inside = np.zeros(len(pts), dtype=np.int32)
    if len(pts) and len(cams):
        _box_votes(np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(cams, dtype=np.float64),
                   float(min_depth), _BLOCK, seen, inside)
    return seen, inside


def _box_votes_occluded(pts, cams, flat, table, min_depth, tol, tol_z2, block, seen, inside):
    # blocks of points visiting every view, as _box_votes, each view in three branch-free passes
    # over the block: the projection, which also writes each point's depth-sample index (int32)
    # and flags; the gather of the samples; the test. The projection and the test then vectorise,
    # and only the gather runs one point at a time (one loop over points and views, with the
    # lookup inside, was 6x the plain vote; these passes are about 2.5x it)
    n = pts.shape[0]
    bx = np.empty(block, np.float64)
    by = np.empty(block, np.float64)
    bz = np.empty(block, np.float64)
    bs = np.zeros(block, np.int32)
    bi = np.zeros(block, np.int32)
    zz = np.empty(block, np.float64)
    ix = np.empty(block, np.int32)
    fl = np.empty(block, np.int32)
    dd = np.empty(block, np.float32)
    for s in range(0, n, block):
        m = min(block, n - s)
        _load_block(pts, s, m, bx, by, bz, bs, bi)
        for v in range(cams.shape[0]):
            c = cams[v]
            r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2, fx, cx, fy, cy = _camera(c)
            width, height = c[16], c[17]
            x0, x1, y0, y1 = c[18], c[19], c[20], c[21]
            start, h, w, step = table[v, 0], table[v, 1], table[v, 2], table[v, 3]
            has = start >= 0
            base = np.int32(max(start, 0))
            hm = np.int32(max(h, 1))
            wm = np.int32(max(w, 1))
            inv = 1.0 / np.float64(max(step, 1))
            for i in range(m):
                px, py, pz = bx[i], by[i], bz[i]
                x = px * r00 + py * r01 + pz * r02 + t0
                y = px * r10 + py * r11 + pz * r12 + t1
                z = px * r20 + py * r21 + pz * r22 + t2
                front = z > min_depth
                zs = z if front else 1.0
                u = x * fx / zs + cx
                r = y * fy / zs + cy
                img = front & (u >= 0.0) & (u < width) & (r >= 0.0) & (r < height)
                box = img & (u >= x0) & (u < x1) & (r >= y0) & (r < y1)
                # the depth sample of the nearest pixel centre: floor(u + 0.5) // step, as
                # (floor + 1/2) / step truncated (it lies 1/(2 step) or more from a whole number,
                # so the product by the rounded 1 / step truncates alike), clamped into the grid;
                # past its last row or column, or outside the image: none
                uu = u if img else 0.0
                rr = r if img else 0.0
                jj = np.int32((np.floor(uu + 0.5) + 0.5) * inv)
                ii = np.int32((np.floor(rr + 0.5) + 0.5) * inv)
                ok = img & has & (ii < hm) & (jj < wm)
                ix[i] = base + min(ii, hm - 1) * wm + min(jj, wm - 1)
                fl[i] = np.int32(img) + 2 * np.int32(box) + 4 * np.int32(ok)
                zz[i] = z
            for i in range(m):
                dd[i] = flat[ix[i]]
            for i in range(m):
                f = fl[i]
                d = np.float64(dd[i])
                hidden = ((f & 4) != 0) & (d > 0) & (zz[i] > d + tol + tol_z2 * d * d)
                vis = ((f & 1) != 0) & ~hidden
                bs[i] += np.int32(vis)
                bi[i] += np.int32(vis & ((f & 2) != 0))
        for i in range(m):
            seen[s + i] = bs[i]
            inside[s + i] = bi[i]


def box_votes_occluded(pts: np.ndarray, cams: np.ndarray, flat: np.ndarray, table: np.ndarray, min_depth: float,
                       tol: float, tol_z2: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`box_votes` where a view with a sampled depth (``table`` ``(V, 4)`` int64: start in the
    flat float32 ``flat``, height, width, step; start -1: none) does not see a point more than
    ``tol + tol_z2 d^2`` behind its depth ``d`` at the point's nearest pixel centre."""
    jit.compile_kernels(globals(), _KERNELS, error_model="numpy")
    seen = np.zeros(len(pts), dtype=np.int32)
    inside = np.zeros(len(pts), dtype=np.int32)
    if len(pts) and len(cams):
        _box_votes_occluded(np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(cams, dtype=np.float64),
                            np.ascontiguousarray(flat, dtype=np.float32), np.ascontiguousarray(table, dtype=np.int64),
                            float(min_depth), float(tol), float(tol_z2), _BLOCK, seen, inside)
    return seen, inside


def _mask_votes(pts, cams, crops, depth, mask, tol, tol_z2, min_depth, seen, inside):
    n = pts.shape[0]
    for v in range(cams.shape[0]):
        r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2, fx, cx, fy, cy = _camera(cams[v])
        start, h, w, x0, y0, step = crops[v, 0], crops[v, 1], crops[v, 2], crops[v, 3], crops[v, 4], crops[v, 5]
        for i in range(n):
            px, py, pz = pts[i, 0], pts[i, 1], pts[i, 2]
            z = px * r20 + py * r21 + pz * r22 + t2
            if not z > min_depth:
                continue
            x = px * r00 + py * r01 + pz * r02 + t0
            y = px * r10 + py * r11 + pz * r12 + t1
            u = np.floor(x * fx / z + cx + 0.5) - x0
            r = np.floor(y * fy / z + cy + 0.5) - y0
            if u < 0 or u >= w * step or r < 0 or r >= h * step:
                continue
            k = start + (np.int64(r) // step) * w + np.int64(u) // step
            d = np.float64(depth[k])
            if d > 0 and abs(d - z) <= tol + tol_z2 * z * z:
                seen[i] += 1
                if mask[k]:
                    inside[i] += 1


def mask_votes(pts: np.ndarray, cams: np.ndarray, crops: np.ndarray, depth: np.ndarray, mask: np.ndarray,
               tol: float, tol_z2: float, min_depth: float) -> tuple[np.ndarray, np.ndarray]:
    """``(seen, inside)`` ``(N,)`` int32 of ``pts`` ``(N, 3)`` float64 for the cameras ``cams``
    ``(V, 16)`` (the rows of ``R``, ``t``, ``fx, cx, fy, cy``) and their crops ``crops`` ``(V, 6)``
    int64 (start in the flat ``depth`` float32 / ``mask`` uint8 arrays, height, width, x0, y0, step)."""
    jit.compile_kernels(globals(), _KERNELS, error_model="numpy")
    seen = np.zeros(len(pts), dtype=np.int32)
    inside = np.zeros(len(pts), dtype=np.int32)
    if len(pts) and len(cams):
        _mask_votes(np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(cams, dtype=np.float64),
                    np.ascontiguousarray(crops, dtype=np.int64), depth, mask, float(tol), float(tol_z2),
                    float(min_depth), seen, inside)
    return seen, inside
