"""A small helper that assembles the parts of one object (used by objects, clutter, stairs, rooms)."""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from aom_torch.sim import mesh as M
from aom_torch.sim.attributes import PartRole, ShapeKind
from aom_torch.sim.materials import MaterialLibrary, make_material

__all__ = ["PartBuilder"]


class PartBuilder:
    """Collects :class:`~aom_torch.sim.mesh.Part` objects in an object's local frame.

    Materials are created through :meth:`mat` (added to the scene's library; returns the index).
    """

    def __init__(self, rng: np.random.Generator, lib: MaterialLibrary) -> None:
        self.rng = rng
        self.lib = lib
        self.parts: list[M.Part] = []

    # -- materials
    def mat(self, preset: str, colour: Optional[str] = None, **kw) -> int:
        return self.lib.add(make_material(self.rng, preset, colour, **kw))

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def chance(self, p: float) -> bool:
        return bool(self.rng.random() < p)

    def choice(self, options: Sequence, p: Optional[Sequence[float]] = None):
        i = int(self.rng.choice(len(options), p=None if p is None else np.asarray(p, float) / np.sum(p)))
        return options[i]

    # -- parts
    def add(self, name: str, role: PartRole, material: int, mesh: M.TriMesh, shape: ShapeKind = ShapeKind.OTHER,
            dims: Sequence[float] = (), axis: str = "z", T: Optional[np.ndarray] = None) -> M.Part:
        if T is not None:
            mesh = mesh.transformed(T)
        p = M.Part(name, role, material, mesh, shape, tuple(float(d) for d in dims), axis)
        self.parts.append(p)
        return p

    def box(self, name: str, role: PartRole, material: int, size: Sequence[float], center: Sequence[float],
            radius: float = 0.0, grain: Optional[int] = None, R: Optional[np.ndarray] = None,
            faces: Optional[Sequence[str]] = None) -> M.Part:
        """Box of ``size`` centred at ``center``, optionally rounded and rotated by ``R`` about its centre."""
        mesh = M.rounded_box(size, radius, grain=grain) if radius > 0 else M.box(size, grain=grain, faces=faces)
        T = M.pose(R, center)
        return self.add(name, role, material, mesh, ShapeKind.BOX, size, T=T)

    def cyl(self, name: str, role: PartRole, material: int, p0: Sequence[float], p1: Sequence[float], radius: float,
            radius_top: Optional[float] = None, segments: int = 16, caps: bool = True) -> M.Part:
        """Cylinder (frustum) from point ``p0`` to ``p1``."""
        p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
        d = p1 - p0
        length = float(np.linalg.norm(d))
        mesh = M.cylinder(radius, length, segments=segments, caps=caps, radius_top=radius_top)
        R = _align_z(d / max(length, 1e-12))
        vertical = abs(d[2]) / max(length, 1e-12) > 0.7
        return self.add(name, role, material, mesh, ShapeKind.CYLINDER, (2 * max(radius, radius_top or 0), length),
                        "z" if vertical else "h", T=M.pose(R, p0))

    def lathe(self, name: str, role: PartRole, material: int, profile, base: Sequence[float] = (0, 0, 0),
              segments: int = 32, uv_radius: Optional[float] = None, R: Optional[np.ndarray] = None,
              axis: str = "z") -> M.Part:
        mesh = M.lathe(profile, segments, uv_radius=uv_radius)
        prof = np.asarray(profile)
        dims = (2 * float(prof[:, 0].max()), float(prof[:, 1].max() - prof[:, 1].min()))
        return self.add(name, role, material, mesh, ShapeKind.LATHE, dims, axis, T=M.pose(R, base))

    def sphere(self, name: str, role: PartRole, material: int, radius, center: Sequence[float],
               segments: int = 16) -> M.Part:
        mesh = M.sphere(radius, segments=segments)
        r = np.broadcast_to(np.asarray(radius, float), (3,))
        return self.add(name, role, material, mesh, ShapeKind.SPHERE, (2 * float(r.max()),), T=M.pose(None, center))


def _align_z(d: np.ndarray) -> np.ndarray:
    """Rotation taking +z to unit vector ``d``."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, d)
    c = float(np.dot(z, d))
    if np.linalg.norm(v) < 1e-9:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * (1.0 / (1.0 + c))
