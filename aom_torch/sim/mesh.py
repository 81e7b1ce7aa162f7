"""Triangle-mesh primitives with metric texture coordinates and shading normals, and the records
that carry a scene's geometry: :class:`Part`, :class:`SceneObject`.

Every primitive returns a :class:`TriMesh` in its own frame: vertices ``(V, 3)``, triangles
``(T, 3)``, per-corner texture coordinates in metres ``uv (T, 3, 2)`` and per-corner shading
normals ``normals (T, 3, 3)`` (smooth on curved surfaces, flat on boxes). Triangles wind
counter-clockwise seen from outside.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from aom_torch.sim.attributes import PartRole, ShapeKind

__all__ = ["TriMesh", "Part", "SceneObject", "box", "rounded_box", "cylinder", "lathe", "sphere", "merge",
           "rot_z", "rot_x", "rot_y", "pose"]


@dataclass(eq=False)
class TriMesh:
    """Triangles with per-corner uv (metres) and shading normals."""

    vertices: np.ndarray
    triangles: np.ndarray
    uv: np.ndarray
    normals: np.ndarray

    def transformed(self, t: np.ndarray) -> "TriMesh":
        """The mesh moved by a 4x4 rigid transform (scales are not allowed)."""
        r = t[:3, :3]
        return TriMesh(self.vertices @ r.T + t[:3, 3], self.triangles.copy(), self.uv.copy(),
                       (self.normals.reshape(-1, 3) @ r.T).reshape(self.normals.shape).astype(np.float32))

    @property
    def area(self) -> float:
        return float(triangle_areas(self.vertices, self.triangles).sum())


def triangle_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def merge(meshes: Sequence[TriMesh]) -> TriMesh:
    """One mesh of several (triangle order kept)."""
    vs, fs, uvs, ns, off = [], [], [], [], 0
    for m in meshes:
        vs.append(m.vertices)
        fs.append(m.triangles + off)
        uvs.append(m.uv)
        ns.append(m.normals)
        off += len(m.vertices)
    return TriMesh(np.concatenate(vs), np.concatenate(fs).astype(np.int64), np.concatenate(uvs).astype(np.float32),
                   np.concatenate(ns).astype(np.float32))


# --------------------------------------------------------------------------- transforms


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def pose(r: Optional[np.ndarray] = None, t: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """4x4 from a rotation (default identity) and a translation."""
    out = np.eye(4)
    if r is not None:
        out[:3, :3] = r
    out[:3, 3] = t
    return out


# --------------------------------------------------------------------------- primitives


def _quad_grid(origin, du, dv, nu_pts: np.ndarray, nv_pts: np.ndarray, uv_scale=(1.0, 1.0)):
    """Vertices of a grid on a plane: origin + a*du + b*dv for a in nu_pts, b in nv_pts (in [0, 1])."""
    a, b = np.meshgrid(nu_pts, nv_pts, indexing="xy")
    p = origin[None, None, :] + a[..., None] * du[None, None, :] + b[..., None] * dv[None, None, :]
    uv = np.stack([a * uv_scale[0], b * uv_scale[1]], axis=-1)
    return p, uv


def _grid_triangles(nu: int, nv: int) -> np.ndarray:
    idx = np.arange(nu * nv).reshape(nv, nu)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


#: Largest edge of the grid a box face is split into: the renderer bakes lighting per vertex.
MAX_EDGE = 0.15


def box(size: Sequence[float], center: Sequence[float] = (0.0, 0.0, 0.0), grain: Optional[int] = None,
        max_edge: float = MAX_EDGE, faces: Optional[Sequence[str]] = None) -> TriMesh:
    """Axis-aligned box of ``size`` ``(sx, sy, sz)`` around ``center``; faces are grids of cells
    no larger than ``max_edge``.

    Args:
        grain: axis (0, 1, 2) along which texture u runs where it lies in a face (wood grain,
            brushing); default the longest axis.
        faces: keep only these faces (``"+x"``, ``"-z"``...), e.g. the inner face of a wall.
    """
    s = np.asarray(size, dtype=np.float64)
    c = np.asarray(center, dtype=np.float64)
    g = int(np.argmax(s)) if grain is None else int(grain)
    verts, tris, uvs, norms, off = [], [], [], [], 0
    for axis in range(3):
        for sign in (-1.0, 1.0):
            if faces is not None and f"{'+' if sign > 0 else '-'}{'xyz'[axis]}" not in faces:
                continue
            others = [a for a in range(3) if a != axis]
            ua = g if g in others else others[int(np.argmax(s[others]))]
            va = [a for a in others if a != ua][0]
            nu = max(1, int(np.ceil(s[ua] / max_edge)))
            nv = max(1, int(np.ceil(s[va] / max_edge)))
            a_, b_ = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="xy")
            p = np.zeros(a_.shape + (3,))
            p[..., ua] = (a_ - 0.5) * s[ua]
            p[..., va] = (b_ - 0.5) * s[va]
            p[..., axis] = sign * s[axis] / 2
            p = p.reshape(-1, 3) + c
            uv = np.stack([a_ * s[ua], b_ * s[va]], -1).reshape(-1, 2)
            t = _grid_triangles(nu + 1, nv + 1)
            n = np.zeros(3)
            n[axis] = sign
            du = np.zeros(3)
            du[ua] = 1
            dv = np.zeros(3)
            dv[va] = 1
            if np.dot(np.cross(du, dv), n) < 0:
                t = t[:, [0, 2, 1]]
            verts.append(p)
            tris.append(t + off)
            uvs.append(uv[t])
            norms.append(np.broadcast_to(n, t.shape + (3,)))
            off += len(p)
    return TriMesh(np.concatenate(verts), np.concatenate(tris), np.concatenate(uvs).astype(np.float32),
                   np.concatenate(norms).astype(np.float32))


def rounded_box(size: Sequence[float], radius: float, center: Sequence[float] = (0.0, 0.0, 0.0),
                steps: int = 3, grain: Optional[int] = None) -> TriMesh:
    """Box with rounded edges and corners (cushions, upholstered arms, monitor casings)."""
    s = np.asarray(size, dtype=np.float64)
    c = np.asarray(center, dtype=np.float64)
    r = float(min(radius, 0.49 * s.min()))
    if r <= 1e-4:
        return box(size, center, grain)
    half = s / 2
    inner = half - r
    g = int(np.argmax(s)) if grain is None else int(grain)
    # parameter samples along each axis: dense in the rounded bands
    def samples(ax):
        t = np.sin(np.linspace(0, np.pi / 2, steps + 1))
        lo = -half[ax] + r * (1 - t)
        hi = half[ax] - r * (1 - t[::-1])
        n_mid = max(1, int(np.ceil(2 * inner[ax] / MAX_EDGE)))
        mid = np.linspace(-inner[ax], inner[ax], n_mid + 1)
        return np.unique(np.round(np.concatenate([lo, mid, hi]), 9))
    verts, tris, uvs, norms, off = [], [], [], [], 0
    for axis in range(3):
        for sign in (-1.0, 1.0):
            others = [a for a in range(3) if a != axis]
            ua = g if g in others else others[int(np.argmax(s[others]))]
            va = [a for a in others if a != ua][0]
            su, sv = samples(ua), samples(va)
            uu, vv = np.meshgrid(su, sv, indexing="xy")
            p = np.zeros(uu.shape + (3,))
            p[..., ua], p[..., va], p[..., axis] = uu, vv, sign * half[axis]
            q = np.clip(p, -inner, inner)
            d = p - q
            dn = np.linalg.norm(d, axis=-1, keepdims=True)
            nrm = np.where(dn > 1e-12, d / np.maximum(dn, 1e-12), 0)
            nrm[..., axis] = np.where(dn[..., 0] > 1e-12, nrm[..., axis], sign)
            pos = q + nrm * r
            nu, nv = len(su), len(sv)
            t = _grid_triangles(nu, nv)
            n_face = np.zeros(3)
            n_face[axis] = sign
            du = np.zeros(3)
            du[ua] = 1
            dv = np.zeros(3)
            dv[va] = 1
            if np.dot(np.cross(du, dv), n_face) < 0:
                t = t[:, [0, 2, 1]]
            uv = np.stack([uu + half[ua], vv + half[va]], -1).reshape(-1, 2)
            pos = pos.reshape(-1, 3) + c
            nrm = nrm.reshape(-1, 3)
            verts.append(pos)
            tris.append(t + off)
            uvs.append(uv[t])
            norms.append(nrm[t])
            off += len(pos)
    return TriMesh(np.concatenate(verts), np.concatenate(tris), np.concatenate(uvs).astype(np.float32),
                   np.concatenate(norms).astype(np.float32))


def lathe(profile: Sequence[tuple[float, float]], segments: int = 32, uv_radius: Optional[float] = None,
          crease_deg: float = 40.0) -> TriMesh:
    """Surface of revolution about +z of a profile of ``(radius, z)`` points (bottom to top).

    Texture u runs around (arc length at ``uv_radius``, default the largest radius), v along the
    profile (arc length). Points with radius 0 close the surface (bottom / top). Where the profile
    turns by more than ``crease_deg`` the edge is sharp (normals are not averaged across it).
    """
    raw = np.asarray(profile, dtype=np.float64)
    keep = np.concatenate([[True], np.hypot(*np.diff(raw, axis=0).T) > 1e-9])
    prof = raw[keep]
    seg_d = np.diff(prof, axis=0)
    seg_n = np.stack([seg_d[:, 1], -seg_d[:, 0]], 1)
    seg_n /= np.linalg.norm(seg_n, axis=1, keepdims=True)
    cos_crease = np.cos(np.radians(crease_deg))
    pts, nrm2 = [], []
    n0 = len(prof)
    for i in range(n0):
        left = seg_n[i - 1] if i > 0 else None
        right = seg_n[i] if i < n0 - 1 else None
        if left is None or right is None:
            pts.append(prof[i]); nrm2.append(right if left is None else left)
        elif float(np.dot(left, right)) < cos_crease:
            pts.append(prof[i]); nrm2.append(left)
            pts.append(prof[i]); nrm2.append(right)
        else:
            m = left + right
            pts.append(prof[i]); nrm2.append(m / np.linalg.norm(m))
    pts, nrm2 = np.asarray(pts), np.asarray(nrm2)
    rr, zz = pts[:, 0], pts[:, 1]
    n = len(pts)
    seg = int(segments)
    ang = np.linspace(0, 2 * np.pi, seg + 1)
    ur = float(uv_radius if uv_radius is not None else rr.max())
    arc = np.concatenate([[0], np.cumsum(np.hypot(np.diff(rr), np.diff(zz)))])
    ca, sa = np.cos(ang), np.sin(ang)
    pos = np.stack([rr[:, None] * ca[None, :], rr[:, None] * sa[None, :], np.broadcast_to(zz[:, None], (n, seg + 1))], -1)
    nr, nz = nrm2[:, 0], nrm2[:, 1]
    nrm = np.stack([nr[:, None] * ca[None, :], nr[:, None] * sa[None, :], np.broadcast_to(nz[:, None], (n, seg + 1))], -1)
    uv = np.stack([np.broadcast_to(ang[None, :] * ur, (n, seg + 1)), np.broadcast_to(arc[:, None], (n, seg + 1))], -1)
    t = _grid_triangles(seg + 1, n)
    pos, nrm, uv = pos.reshape(-1, 3), nrm.reshape(-1, 3), uv.reshape(-1, 2)
    a, b, c = pos[t[:, 0]], pos[t[:, 1]], pos[t[:, 2]]
    face_n = np.cross(b - a, c - a)
    t = t[np.linalg.norm(face_n, axis=1) > 1e-14]
    a, b, c = pos[t[:, 0]], pos[t[:, 1]], pos[t[:, 2]]
    face_n = np.cross(b - a, c - a)
    flip = np.einsum("ij,ij->i", face_n, nrm[t].mean(axis=1)) < 0
    t[flip] = t[flip][:, [0, 2, 1]]
    tuv = uv[t]
    # flat caps (discs, table tops) get planar texture coordinates instead of polar ones
    fz = np.abs(face_n[:, 2]) / np.maximum(np.linalg.norm(face_n, axis=1), 1e-15)
    cap = fz > 0.95
    if cap.any():
        tuv[cap] = pos[t[cap]][..., :2] + ur
    return TriMesh(pos, t, tuv.astype(np.float32), nrm[t].astype(np.float32))


def cylinder(radius: float, height: float, segments: int = 24, caps: bool = True,
             radius_top: Optional[float] = None, z0: float = 0.0) -> TriMesh:
    """Cylinder (or frustum with ``radius_top``) along +z from ``z0`` to ``z0 + height``, smooth sides."""
    rt = radius if radius_top is None else radius_top
    side = lathe([(radius, z0), (rt, z0 + height)], segments)
    parts = [side]
    if caps:
        for r, z, up in ((radius, z0, False), (rt, z0 + height, True)):
            if r <= 0:
                continue
            parts.append(_disc(r, z, up, segments))
    return merge(parts)


def _disc(r: float, z: float, up: bool, segments: int) -> TriMesh:
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    rim = np.stack([r * np.cos(ang), r * np.sin(ang), np.full(segments, z)], 1)
    v = np.concatenate([[[0.0, 0.0, z]], rim])
    i = np.arange(segments)
    f = np.stack([np.zeros(segments, int), 1 + i, 1 + (i + 1) % segments], 1)
    if not up:
        f = f[:, [0, 2, 1]]
    n = np.array([0, 0, 1.0 if up else -1.0])
    uv = (v[:, :2] + r)[f]
    return TriMesh(v, f, uv.astype(np.float32), np.broadcast_to(n, f.shape + (3,)).astype(np.float32).copy())


def sphere(radius: float | Sequence[float], segments: int = 16, center: Sequence[float] = (0.0, 0.0, 0.0)) -> TriMesh:
    """Sphere or ellipsoid (``radius`` a scalar or ``(rx, ry, rz)``) with smooth normals."""
    rad = np.broadcast_to(np.asarray(radius, dtype=np.float64), (3,))
    k = max(4, segments // 2)
    th = np.linspace(0, np.pi, k + 1)
    prof = [(np.sin(t), -np.cos(t)) for t in th]
    m = lathe(prof, segments, uv_radius=1.0, crease_deg=179.0)
    v = m.vertices * rad + np.asarray(center)
    n = m.vertices[m.triangles] / rad
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return TriMesh(v, m.triangles, (m.uv * float(rad.mean())).astype(np.float32), n.astype(np.float32))


# --------------------------------------------------------------------------- scene records


@dataclass(eq=False)
class Part:
    """A named piece of an object with one material.

    Attributes:
        name: e.g. ``"leg_front_left"``.
        role: what it is (drives the part attributes).
        material: index into the scene's material library.
        mesh: geometry in the *object* frame.
        shape: primitive for the shape attributes, with ``dims`` (see
            :func:`aom_torch.sim.attributes.shape_attributes`) and ``axis``.
    """

    name: str
    role: PartRole
    material: int
    mesh: TriMesh
    shape: ShapeKind = ShapeKind.OTHER
    dims: tuple[float, ...] = ()
    axis: str = "z"


@dataclass(eq=False)
class SceneObject:
    """An object instance: parts in its local frame, placed by ``T_world_obj`` (yaw about z).

    ``category`` is a class of :mod:`aom_torch.core.classes` for target objects, or a clutter kind
    (``"bookshelf"``, ``"box"``...). ``meta`` holds builder facts (variant, dimensions, stair
    parameters) that go into the ground truth.
    """

    category: str
    parts: list[Part]
    is_target: bool = True
    T_world_obj: np.ndarray = field(default_factory=lambda: np.eye(4))
    meta: dict = field(default_factory=dict)
    supports: list = field(default_factory=list)
    id: int = -1

    @property
    def yaw(self) -> float:
        return float(np.arctan2(self.T_world_obj[1, 0], self.T_world_obj[0, 0]))

    def local_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        v = np.concatenate([p.mesh.vertices for p in self.parts])
        return v.min(axis=0), v.max(axis=0)

    def world_vertices(self) -> np.ndarray:
        v = np.concatenate([p.mesh.vertices for p in self.parts])
        return v @ self.T_world_obj[:3, :3].T + self.T_world_obj[:3, 3]

    def world_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        v = self.world_vertices()
        return v.min(axis=0), v.max(axis=0)

    def footprint(self, margin: float = 0.0) -> np.ndarray:
        """``(4, 2)`` world xy corners of the local xy bounding rectangle (+ margin)."""
        lo, hi = self.local_bounds()
        c = np.array([[lo[0] - margin, lo[1] - margin], [hi[0] + margin, lo[1] - margin],
                      [hi[0] + margin, hi[1] + margin], [lo[0] - margin, hi[1] + margin]])
        r = self.T_world_obj[:2, :2]
        return c @ r.T + self.T_world_obj[:2, 3]

