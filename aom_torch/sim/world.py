"""A scene ready to render: every part of every object in world coordinates, flattened into the
arrays the ray caster and shader index (triangles -> part -> object / material), with the ground
truth of each object (class, attributes, parts, boxes, surface samples).

Object ids: target objects first (0 .. n_targets-1, in placement order), then clutter.
Structure (floor, walls, ceiling, doors, windows, lights, landings) has no object id.
Instance masks store ``id + 1`` (0 = no object).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from aom_torch.sim import mesh as M
from aom_torch.sim.attributes import (MATERIAL_MIN_AREA, SHAPE_MIN_AREA, attribute_vector,
                                      colour_attributes, material_attribute, role_attribute, shape_attributes)
from aom_torch.sim.materials import MaterialLibrary
from aom_torch.sim.rooms import Light, Room
from aom_torch.sim.textures import linear_to_srgb

__all__ = ["World", "PartInfo", "ObjectInfo", "build_world_arrays", "sample_surface"]


@dataclass
class PartInfo:
    """One part of the scene (global index = position in :attr:`World.parts`)."""

    object_id: int
    object_category: str
    name: str
    role: str
    material: int
    area: float
    attributes: list[str]


@dataclass
class ObjectInfo:
    """Ground truth of one object (target or clutter)."""

    id: int
    category: str
    is_target: bool
    obj: M.SceneObject
    parts: list[int]
    area: float
    attributes: dict[str, int] = field(default_factory=dict)
    aabb: tuple[np.ndarray, np.ndarray] = (np.zeros(3), np.zeros(3))
    centroid: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(eq=False)
class World:
    """Flattened scene.

    Attributes:
        vertices: ``(V, 3)`` float32 world.
        triangles: ``(T, 3)`` uint32.
        tri_part: ``(T,)`` int32 global part index of each triangle.
        tri_uv: ``(T, 3, 2)`` float32 texture coordinates (metres).
        tri_normals: ``(T, 3, 3)`` float32 world shading normals per corner.
        part_object: ``(P,)`` int32 object id of each part (-1 = structure).
        part_material: ``(P,)`` int32 material index of each part.
    """

    room: Room
    materials: MaterialLibrary
    objects: list[ObjectInfo]
    parts: list[PartInfo]
    vertices: np.ndarray
    triangles: np.ndarray
    tri_part: np.ndarray
    tri_uv: np.ndarray
    tri_normals: np.ndarray
    part_object: np.ndarray
    part_material: np.ndarray
    lights: list[Light]
    ambient: float

    @property
    def targets(self) -> list[ObjectInfo]:
        return [o for o in self.objects if o.is_target]

    @property
    def clutter(self) -> list[ObjectInfo]:
        return [o for o in self.objects if not o.is_target]

    def object_triangles(self, oid: int) -> np.ndarray:
        """Indices of the triangles of object ``oid``."""
        return np.flatnonzero(self.part_object[self.tri_part] == oid)


def _part_attributes(world_lib: MaterialLibrary, p: M.Part) -> set[str]:
    m = world_lib[p.material]
    out = set()
    a = material_attribute(m.kind)
    if a:
        out.add(a)
    if m.clear:
        out.add("clear")
    if m.shiny:
        out.add("shiny")
    if m.text:
        out.add("text")
    r = role_attribute(p.role)
    if r:
        out.add(r)
    if p.dims:
        out |= shape_attributes(p.shape, p.dims, p.axis)
    return out


def build_world_arrays(room: Room, lib: MaterialLibrary, rng: np.random.Generator,
                       sample_density: float = 20000.0) -> World:
    """Flatten a furnished room and derive every object's ground truth.

    Args:
        sample_density: surface samples per m^2 used for the colour attributes.
    """
    targets = [o for o in room.objects if o.is_target]
    clutter = [o for o in room.objects if not o.is_target]
    ordered = targets + clutter
    for i, o in enumerate(ordered):
        o.id = i
    verts, tris, tpart, tuv, tnorm = [], [], [], [], []
    parts: list[PartInfo] = []
    objects: list[ObjectInfo] = []
    voff = 0
    for o in ordered + room.structure:
        oid = o.id if o in ordered else -1
        T = o.T_world_obj
        pidx = []
        areas = []
        for p in o.parts:
            mw = p.mesh.transformed(T)
            gi = len(parts)
            area = mw.area
            parts.append(PartInfo(oid, o.category, p.name, p.role.value, p.material, area,
                                  sorted(_part_attributes(lib, p))))
            verts.append(mw.vertices.astype(np.float32))
            tris.append((mw.triangles + voff).astype(np.int64))
            tpart.append(np.full(len(mw.triangles), gi, np.int32))
            tuv.append(mw.uv)
            tnorm.append(mw.normals)
            voff += len(mw.vertices)
            pidx.append(gi)
            areas.append(area)
        if oid >= 0:
            info = ObjectInfo(oid, o.category, o.is_target, o, pidx, float(np.sum(areas)))
            objects.append(info)
    w = World(room, lib, objects, parts, np.concatenate(verts), np.concatenate(tris).astype(np.uint32),
              np.concatenate(tpart), np.concatenate(tuv).astype(np.float32), np.concatenate(tnorm).astype(np.float32),
              np.array([p.object_id for p in parts], np.int32), np.array([p.material for p in parts], np.int32),
              list(room.lights), float(room.ambient))
    for info in objects:
        _object_ground_truth(w, info, rng, sample_density)
    return w


def _object_ground_truth(w: World, info: ObjectInfo, rng: np.random.Generator, density: float) -> None:
    tri = w.object_triangles(info.id)
    v = w.vertices[w.triangles[tri].reshape(-1)]
    info.aabb = (v.min(axis=0).astype(np.float64), v.max(axis=0).astype(np.float64))
    total = max(info.area, 1e-9)
    names: set[str] = set()
    for gi in info.parts:
        p = w.parts[gi]
        frac = p.area / total
        for a in p.attributes:
            if a in ("metal", "plastic", "cloth", "glass", "wood", "wool", "leather", "clear", "shiny", "text"):
                if frac >= MATERIAL_MIN_AREA:
                    names.add(a)
            elif a in ("2d_boxy", "3d_boxy", "round", "vertical_cylinder", "horizontal_cylinder"):
                if frac >= SHAPE_MIN_AREA:
                    names.add(a)
            else:
                names.add(a)
    n = int(np.clip(total * density, 500, 6000))
    pts, _, cols, _ = sample_surface(w, info.id, n, rng)
    info.centroid = pts.mean(axis=0) if len(pts) else (info.aabb[0] + info.aabb[1]) / 2
    info.attributes = attribute_vector(names, colour_attributes(cols))


def sample_surface(w: World, oid: int, n: int, rng: np.random.Generator
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Area-uniform samples of an object's surface.

    Returns:
        points ``(n, 3)`` float64 world, normals ``(n, 3)``, albedo ``(n, 3)`` sRGB in [0, 1]
        (for clear parts the tint), part index ``(n,)``.
    """
    tri = w.object_triangles(oid)
    if len(tri) == 0 or n <= 0:
        z = np.zeros((0, 3))
        return z, z, z, np.zeros(0, np.int32)
    f = w.triangles[tri].astype(np.int64)
    a, b, c = (w.vertices[f[:, k]].astype(np.float64) for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    cdf = np.cumsum(area)
    pick = np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right").clip(0, len(tri) - 1)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w0, w1, w2 = 1 - s, s * (1 - r2), s * r2
    pts = w0[:, None] * a[pick] + w1[:, None] * b[pick] + w2[:, None] * c[pick]
    ti = tri[pick]
    nrm = (w0[:, None] * w.tri_normals[ti, 0] + w1[:, None] * w.tri_normals[ti, 1] + w2[:, None] * w.tri_normals[ti, 2])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    uv = (w0[:, None] * w.tri_uv[ti, 0] + w1[:, None] * w.tri_uv[ti, 1] + w2[:, None] * w.tri_uv[ti, 2])
    part = w.tri_part[ti]
    mat = w.part_material[part]
    cols = np.zeros((n, 3), np.float32)
    for m in np.unique(mat):
        sel = np.flatnonzero(mat == m)
        material = w.materials[int(m)]
        if material.clear:
            cols[sel] = material.albedo_srgb
        else:
            cols[sel] = linear_to_srgb(sample_texture(material, uv[sel], None))
    return pts, nrm, cols, part


def sample_texture(material, uv: np.ndarray, level: Optional[np.ndarray]) -> np.ndarray:
    """Nearest-texel lookup of a material's albedo (linear RGB) at metric ``uv`` ``(N, 2)``.

    Args:
        level: ``(N,)`` mip level per sample (None = 0).
    """
    tex = material.texture
    tu, tv = material.tile
    fu = uv[:, 0] / tu
    fv = uv[:, 1] / tv
    if material.wrap:
        fu = fu - np.floor(fu)
        fv = fv - np.floor(fv)
    else:
        fu = np.clip(fu, 0.0, 0.99999)
        fv = np.clip(fv, 0.0, 0.99999)
    out = np.empty((len(uv), 3), np.float32)
    if level is None:
        levels = {0: np.arange(len(uv))}
    else:
        levels = {int(l): np.flatnonzero(level == l) for l in np.unique(level)}
    for l, idx in levels.items():
        img = tex.levels[min(l, len(tex.levels) - 1)]
        h, wd = img.shape[:2]
        x = (fu[idx] * wd).astype(np.int64) % wd
        y = ((1.0 - fv[idx]) * h).astype(np.int64).clip(0, h - 1)
        out[idx] = img[y, x]
    return out
