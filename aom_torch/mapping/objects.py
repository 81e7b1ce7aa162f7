"""Data model of the map: observations, object models (ObjectModel.msg, Fig. 5.4), the map.

``ObjectModel`` keeps the fields of the dissertation's ObjectModel.msg: ``model`` (the
aggregated object: box, points, OAD or parameters), ``modeled``, ``number_of_observations``,
``initial_observation``, ``length_of_observation`` and ``observations`` (those since the last
refit). :class:`AttributedObjectMap` round-trips through ``map.json`` (DESIGN.md, Outputs).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from aom_torch.attributes.oad import ObjectAttributeDescriptor
from aom_torch.core.classes import PARAMETRIC_CLASSES, canonical_class
from aom_torch.core.errors import InputError, OutputError, PathLike
from aom_torch.io.ply import read_ply, write_ply
from aom_torch.mapping import _fast
from aom_torch.reconstruction.voxel import bounds

SCHEMA_VERSION = 1


def _vec3(value: Any, key: str, src: Optional[PathLike]) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{key} must be 3 numbers, got {value!r}", src) from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{key} must be 3 finite numbers, got {value!r}", src)
    return v


@dataclass
class Box3D:
    """A world box: ``center`` and ``size`` ``(3,)`` metres, ``yaw`` radians about the up axis.

    ``yaw == 0`` is an axis-aligned box (the non-parametric objects); stairways carry a yaw.
    """

    center: np.ndarray
    size: np.ndarray
    yaw: float = 0.0

    def __post_init__(self) -> None:
        self.center = np.asarray(self.center, dtype=np.float64).reshape(3)
        self.size = np.asarray(self.size, dtype=np.float64).reshape(3)
        if np.any(self.size < 0) or not np.all(np.isfinite(self.size)) or not np.all(np.isfinite(self.center)):
            raise InputError(f"box needs finite centre and non-negative size, got {self.center}, {self.size}")

    @classmethod
    def from_points(cls, points: np.ndarray) -> "Box3D":
        """Axis-aligned bounding box of ``(N, 3)`` points (N >= 1)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(pts) == 0:
            raise InputError("cannot box an empty point set")
        box = bounds(pts)               # by a kernel: numpy's strided reductions over (N, 3) take longer
        if box is not None and np.all(box[0]) and np.all(box[1]):
            lo, hi = box
        else:                           # no kernel, a coordinate not finite, or an extreme 0 (its sign numpy's)
            lo, hi = pts.min(axis=0), pts.max(axis=0)
        return cls((lo + hi) / 2, hi - lo)

    @property
    def min(self) -> np.ndarray:
        return self.center - self.size / 2

    @property
    def max(self) -> np.ndarray:
        return self.center + self.size / 2

    def intersects(self, other: "Box3D", margin: float = 0.0) -> bool:
        """Axis-aligned overlap test (closed boxes, optionally grown by ``margin``).

        Yawed boxes are compared by their axis-aligned hulls.
        """
        a_lo, a_hi = self.aabb()
        b_lo, b_hi = other.aabb()
        return bool(np.all(a_lo - margin <= b_hi) and np.all(b_lo - margin <= a_hi))

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned hull (min, max) of the (possibly yawed) box."""
        if self.yaw == 0.0:
            return self.min, self.max
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hx = abs(c) * self.size[0] / 2 + abs(s) * self.size[1] / 2
        hy = abs(s) * self.size[0] / 2 + abs(c) * self.size[1] / 2
        half = np.array([hx, hy, self.size[2] / 2])
        return self.center - half, self.center + half

    def union(self, other: "Box3D") -> "Box3D":
        a_lo, a_hi = self.aabb()
        b_lo, b_hi = other.aabb()
        lo, hi = np.minimum(a_lo, b_lo), np.maximum(a_hi, b_hi)
        return Box3D((lo + hi) / 2, hi - lo)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"center": [round(float(v), 6) for v in self.center],
                               "size": [round(float(v), 6) for v in self.size]}
        if self.yaw != 0.0:
            out["yaw_deg"] = round(math.degrees(self.yaw), 4)
        return out

    @classmethod
    def from_json(cls, data: Any, src: Optional[PathLike] = None) -> "Box3D":
        if not isinstance(data, dict) or "center" not in data or "size" not in data:
            raise InputError("box must be an object with 'center' and 'size'", src)
        yaw = data.get("yaw_deg", 0.0)
        if not isinstance(yaw, (int, float)) or not math.isfinite(yaw):
            raise InputError(f"box yaw_deg must be a number, got {yaw!r}", src)
        return cls(_vec3(data["center"], "box.center", src), _vec3(data["size"], "box.size", src),
                   math.radians(yaw))


@dataclass
class Observation:
    """One detection of one object in one frame, lifted to 3D.

    Attributes:
        class_name: canonical class.
        timestamp: frame time, seconds.
        frame_index: index of the frame in its sequence.
        box2d: pixel box ``[x0, y0, x1, y1]``.
        points: ``(N, 3)`` world points of the object in this view (stairways: edge points).
        box: world box of ``points``.
        attributes: ``(K,)`` attribute probabilities of this view, or None.
        score: detector score.
        weights: point weights (see below).
    """

    class_name: str
    timestamp: float
    frame_index: int
    box2d: tuple[int, int, int, int]
    points: np.ndarray
    box: Optional[Box3D] = None
    attributes: Optional[np.ndarray] = None
    score: float = 1.0
    weights: Optional[np.ndarray] = None
    """``(N,)`` how many raw points each of ``points`` stands for (a voxel-downsampled view), or None: 1 each."""
    view: Optional["ViewGeometry"] = None
    """Where the camera was and what the box covered (for the multi-view box consistency of refits)."""

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        if self.weights is not None:
            self.weights = np.asarray(self.weights, dtype=np.float64).reshape(-1)
            if len(self.weights) != len(self.points):
                raise InputError(f"observation has {len(self.points)} points but {len(self.weights)} weights")
        if self.box is None and len(self.points):
            self.box = Box3D.from_points(self.points)


@dataclass
class ViewCrop:
    """What one view showed inside its detection box: the sensor depth (metres, 0 = invalid) and
    the object's cleaned mask there, both ``(h, w)``, the crop's top-left pixel ``(x0, y0)``;
    every ``step``-th pixel of the box in both directions (sample ``(i, j)`` is the pixel
    ``(x0 + step j, y0 + step i)`` and stands for the ``step x step`` pixels from there)."""

    x0: int
    y0: int
    depth: np.ndarray
    mask: np.ndarray
    step: int = 1

    @classmethod
    def from_view(cls, depth: np.ndarray, mask: np.ndarray, box, step: int = 1) -> "ViewCrop":
        """The crop of a full-image ``depth`` and ``mask`` to ``box`` ``(x0, y0, x1, y1)`` (clipped
        to the image; copies, so the frame's arrays can go), every ``step``-th pixel.

        >>> c = ViewCrop.from_view(np.ones((4, 6)), np.eye(4, 6, dtype=bool), (1, 1, 3, 9))
        >>> (c.x0, c.y0, c.depth.shape, c.mask.tolist())
        (1, 1, (3, 2), [[True, False], [False, True], [False, False]])
        >>> ViewCrop.from_view(np.ones((4, 6)), np.eye(4, 6, dtype=bool), (0, 0, 6, 4), step=2).mask.tolist()
        [[True, False, False], [False, True, False]]
        """
        step = int(step)
        if step < 1:
            raise InputError(f"view crop: step must be >= 1, got {step}")
        d, m = np.asarray(depth), np.asarray(mask, dtype=bool)
        if d.shape != m.shape or d.ndim != 2:
            raise InputError(f"view crop: depth {d.shape} and mask {m.shape} must be the same (H, W)")
        h, w = d.shape
        x0, y0 = min(max(int(math.floor(box[0])), 0), w), min(max(int(math.floor(box[1])), 0), h)
        x1, y1 = max(min(int(math.ceil(box[2])), w), x0), max(min(int(math.ceil(box[3])), h), y0)
        return cls(x0, y0, d[y0:y1:step, x0:x1:step].astype(np.float32), m[y0:y1:step, x0:x1:step].copy(), step)


@dataclass
class ViewDepth:
    """One view's sensor depth over the whole image, every ``step``-th pixel in both directions
    (float16 metres, 0 = invalid; sample ``(i, j)`` stands for the ``step x step`` pixels from
    ``(step j, step i)``): what hides a point from the view in the box vote
    (``mapping.view_consistency_occlusion``)."""

    depth: np.ndarray
    step: int = 4

    @classmethod
    def from_frame(cls, depth: np.ndarray, step: int = 4) -> "ViewDepth":
        """Every ``step``-th pixel of a frame's ``(H, W)`` ``depth`` (a float16 copy: 38 kB for
        640 x 480 at step 4).

        >>> ViewDepth.from_frame(np.arange(16.0).reshape(4, 4), 2).depth.tolist()
        [[0.0, 2.0], [8.0, 10.0]]
        """
        step = int(step)
        if step < 1:
            raise InputError(f"view depth: step must be >= 1, got {step}")
        d = np.asarray(depth)
        if d.ndim != 2:
            raise InputError(f"view depth: depth must be (H, W), got {d.shape}")
        d = np.nan_to_num(d[::step, ::step].astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
        return cls(np.where(d > 0, d, 0).astype(np.float16), step)


@dataclass
class ViewGeometry:
    """The camera of one observation: world-to-camera transform, intrinsics, image size, box;
    ``crop``: what it saw in the box, for the mask vote (``mapping.view_mask_vote``; else None);
    ``depth``: its sampled sensor depth, for the box vote's occlusion test (else None)."""

    T_cam_world: np.ndarray
    K: np.ndarray
    width: int
    height: int
    box2d: tuple[int, int, int, int]
    crop: Optional[ViewCrop] = None
    depth: Optional[ViewDepth] = None


def box_coverage(points: np.ndarray, views: Sequence[ViewGeometry], min_depth: float = 0.1,
                 max_points: int = 4096) -> np.ndarray:
    """Per view: the fraction of its detection box that the model covers, i.e. the area of the
    rectangle around the projections of ``points`` (those in front of the camera, clipped to
    the image) inside the box, over the box's area. 0 for a view that sees none of the points.
    At most ``max_points`` points are projected (an even stride through them).

    >>> v = ViewGeometry(np.eye(4), np.array([[100., 0, 50], [0, 100, 50], [0, 0, 1]]), 100, 100, (40, 40, 60, 60))
    >>> box_coverage(np.array([[-0.1, -0.1, 1], [0.0, 0.0, 1]]), [v]).round(2).tolist()
    [0.25]
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) > max_points:
        pts = pts[:: -(-len(pts) // max_points)]
    out = np.zeros(len(views))
    for i, v in enumerate(views):
        pc = pts @ v.T_cam_world[:3, :3].T + v.T_cam_world[:3, 3]
        pc = pc[pc[:, 2] > min_depth]
        if not len(pc):
            continue
        u = v.K[0, 0] * pc[:, 0] / pc[:, 2] + v.K[0, 2]
        w = v.K[1, 1] * pc[:, 1] / pc[:, 2] + v.K[1, 2]
        u0, u1 = np.clip([u.min(), u.max()], 0.0, float(v.width))
        w0, w1 = np.clip([w.min(), w.max()], 0.0, float(v.height))
        x0, y0, x1, y1 = (float(c) for c in v.box2d)
        iw, ih = max(0.0, min(u1, x1) - max(u0, x0)), max(0.0, min(w1, y1) - max(w0, y0))
        out[i] = iw * ih / max((x1 - x0) * (y1 - y0), 1.0)
    return out


def _camera_rows(views: Sequence[ViewGeometry], extra: int = 0) -> np.ndarray:
    """One row per view: ``R`` (world to camera, row-major), ``t``, ``fx, cx, fy, cy``, then ``extra``
    columns for the caller to fill (the compiled vote kernels' camera table)."""
    cams = np.empty((len(views), 16 + extra))
    for row, v in zip(cams, views):
        T = np.asarray(v.T_cam_world, dtype=np.float64)
        row[:9] = T[:3, :3].reshape(-1)
        row[9:12] = T[:3, 3]
        row[12:16] = (v.K[0, 0], v.K[0, 2], v.K[1, 1], v.K[1, 2])
    return cams


def box_consistency(points: np.ndarray, views: Sequence[ViewGeometry], margin: float = 0.05,
                    min_depth: float = 0.1, occlusion: float = 0.0,
                    occlusion_z2: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Per point: in how many ``views`` it lies in the image in front of the camera, and in how
    many of those it projects inside the view's detection box (grown by ``margin`` of its size).

    With ``occlusion`` > 0, a view that has a :class:`ViewDepth` does not see a point that lies
    more than ``occlusion + occlusion_z2 d^2`` behind the sensor depth ``d`` at its pixel (the
    nearest pixel centre, as :func:`mask_votes`; invalid depth hides nothing): a chair's leg behind
    the table in one view lies outside that view's box, and would otherwise count against it.

    >>> v = ViewGeometry(np.eye(4), np.array([[100., 0, 50], [0, 100, 50], [0, 0, 1]]), 100, 100, (40, 40, 60, 60))
    >>> seen, inside = box_consistency(np.array([[0., 0, 1], [0.3, 0, 1], [0, 0, -1]]), [v])
    >>> seen.tolist(), inside.tolist()
    ([1, 1, 0], [1, 0, 0])
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    seen = np.zeros(len(pts), dtype=np.int32)
    inside = np.zeros(len(pts), dtype=np.int32)
    # one row per view: the camera, then the image width and height and the box grown by margin,
    # clipped to the image (the box test within the image)
    cams = _camera_rows(views, 6)
    for row, v in zip(cams, views):
        x0, y0, x1, y1 = v.box2d
        mx, my = margin * (x1 - x0) + 2, margin * (y1 - y0) + 2
        row[16:] = (float(v.width), float(v.height),
                    max(x0 - mx, 0.0), min(x1 + mx, float(v.width)), max(y0 - my, 0.0), min(y1 + my, float(v.height)))
    if occlusion > 0 and any(v.depth is not None for v in views):
        return _box_votes_occluded(pts, cams, views, min_depth, occlusion, occlusion_z2)
    if _fast.AVAILABLE:
        # one compiled pass per block of points and view (the projection may round differently in
        # the last bit from numpy's matmul below)
        return _fast.box_votes(pts, cams, min_depth)
    # blocks of points small enough for the temporaries to stay in cache, reused for every view
    for s in range(0, len(pts), _BLOCK):
        p = pts[s:s + _BLOCK]
        c = np.empty_like(p)
        zs = np.empty(len(p))
        u = np.empty(len(p))
        w = np.empty(len(p))
        front = np.empty(len(p), dtype=bool)
        tmp = np.empty(len(p), dtype=bool)
        sb, ib = seen[s:s + _BLOCK], inside[s:s + _BLOCK]
        for row in cams:
            fx, cx, fy, cy, width, height, bx0, bx1, by0, by1 = row[12:].tolist()
            np.matmul(p, np.ascontiguousarray(row[:9].reshape(3, 3).T), out=c)
            c += row[9:12]
            z = c[:, 2]
            np.greater(z, min_depth, out=front)
            np.copyto(zs, 1.0)
            np.copyto(zs, z, where=front)
            np.multiply(c[:, 0], fx, out=u)
            u /= zs
            u += cx
            np.multiply(c[:, 1], fy, out=w)
            w /= zs
            w += cy
            # in the image: in front, 0 <= u < width, 0 <= w < height
            img = front
            img &= np.greater_equal(u, 0, out=tmp)
            img &= np.less(u, width, out=tmp)
            img &= np.greater_equal(w, 0, out=tmp)
            img &= np.less(w, height, out=tmp)
            sb += img
            img &= np.greater_equal(u, bx0, out=tmp)
            img &= np.less(u, bx1, out=tmp)
            img &= np.greater_equal(w, by0, out=tmp)
            img &= np.less(w, by1, out=tmp)
            ib += img
    return seen, inside


_BLOCK = 32768


def _depth_table(views: Sequence[ViewGeometry]) -> tuple[np.ndarray, np.ndarray]:
    """The views' sampled depths as one flat float32 array and per view ``(start, h, w, step)``
    int64 (start -1: no depth)."""
    table = np.full((len(views), 4), -1, dtype=np.int64)
    parts, start = [], 0
    for row, v in zip(table, views):
        if v.depth is None:
            continue
        d = np.asarray(v.depth.depth)
        row[:] = (start, d.shape[0], d.shape[1], int(v.depth.step))
        parts.append(d.reshape(-1).astype(np.float32))
        start += d.size
    flat = np.concatenate(parts) if parts else np.zeros(0, np.float32)
    return flat, table


def _box_votes_occluded(pts, cams, views, min_depth, tol, tol_z2):
    """:func:`box_consistency` with the occlusion test (compiled where numba is, else numpy; the same
    counts)."""
    flat, table = _depth_table(views)
    if _fast.AVAILABLE and flat.size < 2 ** 31:     # the kernel indexes the samples with int32
        return _fast.box_votes_occluded(pts, cams, flat, table, min_depth, tol, tol_z2)
    seen = np.zeros(len(pts), dtype=np.int32)
    inside = np.zeros(len(pts), dtype=np.int32)
    for row, (start, h, w, step) in zip(cams, table):
        c = pts @ row[:9].reshape(3, 3).T + row[9:12]
        z = c[:, 2]
        front = z > min_depth
        zs = np.where(front, z, 1.0)
        fx, cx, fy, cy, width, height, bx0, bx1, by0, by1 = row[12:].tolist()
        u = c[:, 0] * fx / zs + cx
        v = c[:, 1] * fy / zs + cy
        img = front & (u >= 0) & (u < width) & (v >= 0) & (v < height)
        if start >= 0:
            # the sample of the nearest pixel centre (outside the sampled grid: none, nothing hides)
            pu = np.floor(u + 0.5)
            pv = np.floor(v + 0.5)
            ok = img & (pu >= 0) & (pv >= 0)
            j = np.where(ok, pu, 0).astype(np.int64) // step
            i = np.where(ok, pv, 0).astype(np.int64) // step
            ok &= (i < h) & (j < w)
            d = np.where(ok, flat[start + np.where(ok, i * w + j, 0)], 0.0).astype(np.float64)
            img &= ~((d > 0) & (z > d + tol + tol_z2 * d * d))
        seen += img
        inside += img & (u >= bx0) & (u < bx1) & (v >= by0) & (v < by1)
    return seen, inside


def mask_votes(points: np.ndarray, views: Sequence[ViewGeometry], crops: Optional[Sequence[Optional[ViewCrop]]] = None,
               tol: float = 0.02, tol_z2: float = 0.01, min_depth: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Per point: in how many views it is *seen* inside the view's crop (it projects to a pixel
    whose sensor depth lies within ``tol + tol_z2 z^2`` of its own depth ``z``: the view sees that
    surface, not something in front of it or through it), and in how many of those that pixel is
    in the view's cleaned mask.

    The multi-view choice of a view's depth segments: a surface that the cleaning gave to the
    object in a minority of the views that see it (the floor between a table's legs, the wall behind
    a chair, a neighbour's part) is not the object's. ``crops``: one per view (default: each view's
    own ``crop``); views without one (``None``) are skipped.
    The pixel of a point is the nearest pixel centre of its projection (``backproject``'s
    convention: pixel ``(u, v)`` at ``x = (u - cx) z / fx``).

    >>> v = ViewGeometry(np.eye(4), np.array([[100., 0, 50], [0, 100, 50], [0, 0, 1]]), 100, 100, (40, 40, 60, 60))
    >>> depth, mask = np.full((100, 100), 1.0), np.zeros((100, 100), bool)
    >>> mask[50, 50] = True
    >>> c = ViewCrop.from_view(depth, mask, v.box2d)
    >>> seen, inside = mask_votes(np.array([[0., 0, 1], [0.01, 0, 1], [0, 0, 0.5], [0, 0, 3]]), [v], [c])
    >>> seen.tolist(), inside.tolist()     # in the mask; seen, not in it; in front of the surface; behind it
    ([1, 1, 0, 0], [1, 0, 0, 0])
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    seen = np.zeros(len(pts), dtype=np.int32)
    inside = np.zeros(len(pts), dtype=np.int32)
    if crops is None:
        crops = [v.crop for v in views]
    if len(views) != len(crops):
        raise InputError(f"mask_votes: {len(views)} views but {len(crops)} crops")
    if _fast.AVAILABLE:
        # one compiled pass per view over the points (the projection may round differently in the
        # last bit from numpy's matmul below)
        used = [(v, c) for v, c in zip(views, crops) if c is not None and c.depth.size]
        cams = _camera_rows([v for v, _ in used])
        table = np.empty((len(used), 6), dtype=np.int64)
        start = 0
        for trow, (_, c) in zip(table, used):
            trow[:] = (start, c.depth.shape[0], c.depth.shape[1], c.x0, c.y0, c.step)
            start += c.depth.size
        depth = (np.concatenate([c.depth.reshape(-1) for _, c in used]).astype(np.float32, copy=False) if used
                 else np.zeros(0, np.float32))
        mask = np.concatenate([c.mask.reshape(-1) for _, c in used]).view(np.uint8) if used else np.zeros(0, np.uint8)
        return _fast.mask_votes(pts, cams, table, depth, mask, tol, tol_z2, min_depth)
    for v, c in zip(views, crops):
        if c is None or c.depth.size == 0:
            continue
        T = np.asarray(v.T_cam_world, dtype=np.float64)
        h, w = c.depth.shape
        for s in range(0, len(pts), _BLOCK):
            cam = pts[s:s + _BLOCK] @ T[:3, :3].T + T[:3, 3]
            z = cam[:, 2]
            front = z > min_depth
            zs = np.where(front, z, 1.0)
            u = np.floor(cam[:, 0] * v.K[0, 0] / zs + v.K[0, 2] + 0.5) - c.x0
            r = np.floor(cam[:, 1] * v.K[1, 1] / zs + v.K[1, 2] + 0.5) - c.y0
            idx = np.flatnonzero(front & (u >= 0) & (u < w * c.step) & (r >= 0) & (r < h * c.step))
            if not len(idx):
                continue
            ui, ri = u[idx].astype(np.intp) // c.step, r[idx].astype(np.intp) // c.step
            d = c.depth[ri, ui]
            zz = z[idx]
            ok = (d > 0) & (np.abs(d - zz) <= tol + tol_z2 * zz * zz)
            seen[s + idx[ok]] += 1
            inside[s + idx[ok & c.mask[ri, ui]]] += 1
    return seen, inside


@dataclass
class ObjectData:
    """The aggregated, model-level object (the ``Object`` inside ObjectModel.msg)."""

    class_name: str
    box: Optional[Box3D] = None
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    oad: Optional[ObjectAttributeDescriptor] = None
    parameters: dict[str, float] = field(default_factory=dict)
    uncertainty: dict[str, float] = field(default_factory=dict)
    traversable: Optional[bool] = None
    traversable_reason: str = ""


@dataclass
class ObjectModel:
    """ObjectModel.msg (Fig. 5.4) plus a map-wide ``id``."""

    id: int
    model: ObjectData
    modeled: bool = False
    number_of_observations: int = 0
    initial_observation: float = float("nan")
    last_observation: float = float("nan")
    observations: list[Observation] = field(default_factory=list)
    views: list[ViewGeometry] = field(default_factory=list, repr=False)
    """Camera geometry of every observation of this run (not persisted; refits use it)."""

    @property
    def class_name(self) -> str:
        return self.model.class_name

    @property
    def length_of_observation(self) -> float:
        """Duration between the first and last observation, seconds."""
        if math.isnan(self.initial_observation):
            return 0.0
        return self.last_observation - self.initial_observation

    @property
    def parametric(self) -> bool:
        return self.model.class_name in PARAMETRIC_CLASSES

    def add_observation(self, obs: Observation) -> None:
        """Queue an observation until the next refit, and keep the bookkeeping."""
        self.observations.append(obs)
        if obs.view is not None:
            self.views.append(obs.view)
        self.number_of_observations += 1
        t = obs.timestamp
        self.initial_observation = t if math.isnan(self.initial_observation) else min(self.initial_observation, t)
        self.last_observation = t if math.isnan(self.last_observation) else max(self.last_observation, t)

    def current_box(self) -> Optional[Box3D]:
        """The fitted box, or the union of the queued observations' boxes before the first fit."""
        if self.modeled and self.model.box is not None:
            return self.model.box
        boxes = [o.box for o in self.observations if o.box is not None]
        if not boxes:
            return self.model.box
        out = boxes[0]
        for b in boxes[1:]:
            out = out.union(b)
        return out


@dataclass
class AttributedObjectMap:
    """The inventory of object models of one place, in one world frame."""

    objects: list[ObjectModel] = field(default_factory=list)
    frame: str = "world"
    attribute_names: tuple[str, ...] = ()
    next_id: int = 0

    def new_object(self, class_name: str) -> ObjectModel:
        obj = ObjectModel(self.next_id, ObjectData(class_name))
        if not obj.parametric and self.attribute_names:
            obj.model.oad = ObjectAttributeDescriptor(self.attribute_names)
        self.next_id += 1
        self.objects.append(obj)
        return obj

    def get(self, object_id: int) -> ObjectModel:
        for o in self.objects:
            if o.id == object_id:
                return o
        raise KeyError(object_id)

    # ---------------------------------------------------------------- map.json
    def to_json_dict(self, include_tentative: bool = False, points_dir: str = "objects") -> dict[str, Any]:
        objs = []
        for o in self.objects:
            if not (o.modeled or include_tentative):
                continue
            box = o.current_box()
            rec: dict[str, Any] = {"id": o.id, "class": o.class_name}
            if box is not None:
                rec["box"] = box.to_json()
            rec["observations"] = o.number_of_observations
            rec["modeled"] = o.modeled
            if not math.isnan(o.initial_observation):
                rec["initial_observation"] = o.initial_observation
                rec["length_of_observation"] = round(o.length_of_observation, 6)
            if o.parametric:
                rec["parameters"] = {k: (round(v, 6) if isinstance(v, float) else v)
                                     for k, v in o.model.parameters.items()}
                if o.model.uncertainty:
                    rec["uncertainty"] = {k: round(v, 6) for k, v in o.model.uncertainty.items()}
                if o.model.traversable is not None:
                    rec["traversable"] = o.model.traversable
                    if o.model.traversable_reason:
                        rec["traversable_reason"] = o.model.traversable_reason
            else:
                if o.model.oad is not None:
                    rec["attributes"] = {k: round(v, 6) for k, v in o.model.oad.as_dict().items()}
                    rec["attribute_observations"] = o.model.oad.count
                rec["points"] = f"{points_dir}/{o.id}.ply"
            objs.append(rec)
        return {"frame": self.frame, "schema_version": SCHEMA_VERSION, "objects": objs}

    def save_json(self, out_dir: PathLike, include_tentative: bool = False) -> Path:
        """Write ``OUT/map.json`` and ``OUT/objects/<id>.ply``; the JSON is replaced atomically."""
        out = Path(out_dir)
        (out / "objects").mkdir(parents=True, exist_ok=True)
        data = self.to_json_dict(include_tentative)
        exported = {r["id"] for r in data["objects"]}
        for o in self.objects:
            if o.id in exported and not o.parametric:
                pts = o.model.points
                if len(pts) == 0 and o.observations:
                    pts = np.concatenate([ob.points for ob in o.observations])
                w = o.model.weights if len(o.model.weights) == len(pts) and len(pts) else None
                write_ply(out / "objects" / f"{o.id}.ply", pts, weights=w)
        path = out / "map.json"
        tmp = path.with_name("map.json.tmp")
        try:
            tmp.write_text(json.dumps(data, indent=1), encoding="utf-8")
            os.replace(tmp, path)
        except OSError as exc:  # the previous map.json stays as it was
            tmp.unlink(missing_ok=True)
            raise OutputError(f"cannot write the map ({exc.strerror or exc}); the previous map.json is kept",
                              path) from None
        return path

    @classmethod
    def load_json(cls, path: PathLike, load_points: bool = True,
                  attribute_names: Sequence[str] | None = None) -> "AttributedObjectMap":
        """Read a ``map.json`` (and its PLY files); paths outside its folder are refused."""
        p = Path(path)
        if not p.is_file():
            raise InputError("map file is missing", p)
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"map is not valid JSON ({exc.__class__.__name__}: {exc})", p) from None
        if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
            raise InputError("map.json must be an object with an 'objects' list", p)
        root = p.parent.resolve()
        amap = cls(frame=str(data.get("frame", "world")))
        names: Optional[tuple[str, ...]] = tuple(attribute_names) if attribute_names else None
        for i, rec in enumerate(data["objects"]):
            where = f"objects[{i}]"
            if not isinstance(rec, dict):
                raise InputError(f"{where} must be an object", p)
            try:
                names = cls._object_from_json(amap, rec, where, p, root, names, load_points)
            except InputError:
                raise
            except (TypeError, ValueError, KeyError, AttributeError, OverflowError) as exc:
                raise InputError(f"{where}: malformed field ({type(exc).__name__}: {exc})", p) from None
        amap.next_id = max((o.id for o in amap.objects), default=-1) + 1
        amap.attribute_names = names or ()
        return amap

    @staticmethod
    def _object_from_json(amap: "AttributedObjectMap", rec: dict, where: str, p: Path, root: Path,
                          names: Optional[tuple[str, ...]], load_points: bool) -> Optional[tuple[str, ...]]:
        """Append the object of one ``map.json`` record to ``amap``; returns the attribute names seen."""
        try:
            oid = int(rec["id"])
            cls_name = canonical_class(str(rec["class"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{where}: needs an integer 'id' and a known 'class' ({exc})", p) from None
        if any(o.id == oid for o in amap.objects):
            raise InputError(f"{where}: duplicate id {oid}", p)
        data_obj = ObjectData(cls_name)
        if "box" in rec:
            data_obj.box = Box3D.from_json(rec["box"], p)
        nobs = rec.get("observations", 0)
        if not isinstance(nobs, int) or nobs < 0:
            raise InputError(f"{where}: observations must be a non-negative integer", p)
        if "attributes" in rec:
            attrs = rec["attributes"]
            if not isinstance(attrs, dict) or not all(
                    isinstance(v, (int, float)) and 0 <= v <= 1 for v in attrs.values()):
                raise InputError(f"{where}: attributes must map names to numbers in [0, 1]", p)
            names = names or tuple(attrs)
            data_obj.oad = ObjectAttributeDescriptor.from_dict(
                attrs, int(rec.get("attribute_observations", nobs)), names)
        if "parameters" in rec:
            if not isinstance(rec["parameters"], dict):
                raise InputError(f"{where}: parameters must be an object", p)
            data_obj.parameters = dict(rec["parameters"])
            data_obj.uncertainty = dict(rec.get("uncertainty", {}))
        if "traversable" in rec:
            data_obj.traversable = bool(rec["traversable"])
            data_obj.traversable_reason = str(rec.get("traversable_reason", ""))
        if load_points and "points" in rec:
            ply = safe_child_path(root, rec["points"], p)
            pts, props = read_ply(ply)
            data_obj.points = pts
            data_obj.weights = props.get("weight", np.ones(len(pts)))
        obj = ObjectModel(oid, data_obj, modeled=bool(rec.get("modeled", True)),
                          number_of_observations=nobs)
        if "initial_observation" in rec:
            obj.initial_observation = float(rec["initial_observation"])
            obj.last_observation = obj.initial_observation + float(rec.get("length_of_observation", 0.0))
        amap.objects.append(obj)
        return names


def safe_child_path(root: Path, rel: Any, src: Optional[PathLike] = None) -> Path:
    """``root / rel`` if it stays inside ``root`` (no absolute paths, '..' or escaping links)."""
    if not isinstance(rel, str) or not rel or os.path.isabs(rel) or "\\" in rel:
        raise InputError(f"refusing point-cloud path {rel!r}: must be relative to the map's folder", src)
    target = (root / rel).resolve()
    if root != target and root not in target.parents:
        raise InputError(f"refusing point-cloud path {rel!r}: it leads outside the map's folder", src)
    return target
