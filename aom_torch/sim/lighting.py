"""Baked diffuse lighting: irradiance per mesh vertex, computed once per world.

The scene and its lights are static, so diffuse irradiance does not depend on the camera. For
every vertex (box faces are gridded to cells of at most :data:`aom_torch.sim.mesh.MAX_EDGE`):

* direct light from each disc light, ``E_l = P_l cos(theta) V_l / max(d^2, 0.2)``, where the
  visibility ``V_l`` is the fraction of ``light_samples`` shadow rays to points spread over the
  disc that reach it (soft shadows);
* ambient (bounce) light ``A (0.75 + 0.25 n_z) (1 - ao_strength * occlusion)``, the occlusion
  being the fraction of ``ao_rays`` cosine-distributed rays that hit something within
  ``ao_distance`` (ambient occlusion: darker corners, contact shadows under furniture).

The renderer interpolates these per pixel with the hit's barycentric coordinates and adds the
view-dependent terms (specular, reflection, emission) itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

__all__ = ["BakeConfig", "BakedLighting", "bake_lighting"]


@dataclass(frozen=True)
class BakeConfig:
    """Quality of the baked lighting."""

    light_samples: int = 6
    """Shadow rays per vertex and light."""
    ao_rays: int = 12
    """Ambient-occlusion rays per vertex."""
    ao_distance: float = 0.5
    """Reach of the ambient-occlusion rays, metres."""
    ao_strength: float = 0.7
    """How much full occlusion removes of the ambient light."""


@dataclass
class BakedLighting:
    """Per-vertex diffuse irradiance ``E (V, 3)`` (linear RGB) and light visibility ``vis (V, L)``."""

    E: np.ndarray
    vis: np.ndarray


def _rays(o: np.ndarray, d: np.ndarray) -> o3d.core.Tensor:
    out = np.empty((len(o), 6), np.float32)
    out[:, :3] = o
    out[:, 3:] = d
    return o3d.core.Tensor(out)


def _disc_points(centre, normal, radius, n, rng) -> np.ndarray:
    nrm = np.asarray(normal, float) / max(np.linalg.norm(normal), 1e-12)
    a = np.array([1.0, 0.0, 0.0]) if abs(nrm[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(nrm, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(nrm, e1)
    r = radius * np.sqrt(rng.random(n))
    t = rng.random(n) * 2 * np.pi
    return np.asarray(centre)[None, :] + (r * np.cos(t))[:, None] * e1 + (r * np.sin(t))[:, None] * e2


def bake_lighting(vertices: np.ndarray, normals: np.ndarray, scene: o3d.t.geometry.RaycastingScene, lights,
                  ambient_rgb: np.ndarray, rng: np.random.Generator, cfg: BakeConfig = BakeConfig(),
                  skip: np.ndarray | None = None) -> BakedLighting:
    """Irradiance at every vertex.

    Args:
        vertices, normals: ``(V, 3)`` world positions and unit normals.
        scene: shadow casters (opaque, non-emitting geometry).
        lights: :class:`~aom_torch.sim.rooms.Light` list.
        ambient_rgb: ``(3,)`` ambient irradiance before occlusion.
        rng: generator for the sample directions.
        skip: ``(V,)`` bool, vertices that need no lighting (emitters).
    """
    V = len(vertices)
    E = np.zeros((V, 3), np.float64)
    vis = np.ones((V, len(lights)), np.float32)
    todo = np.arange(V) if skip is None else np.flatnonzero(~skip)
    if len(todo) == 0:
        return BakedLighting(E.astype(np.float32), vis)
    p = vertices[todo].astype(np.float64)
    n = normals[todo].astype(np.float64)
    src = p + n * 0.004
    for li, light in enumerate(lights):
        L = light.position[None, :] - p
        d2 = np.einsum("ij,ij->i", L, L)
        cos = np.einsum("ij,ij->i", n, L) / np.sqrt(d2)
        lit = np.flatnonzero(cos > 0)
        v = np.zeros(len(todo))
        if len(lit):
            if light.shadows:
                k = cfg.light_samples
                pts = _disc_points(light.position, light.normal, light.radius, k * len(lit), rng).reshape(len(lit), k, 3)
                o = np.repeat(src[lit], k, axis=0)
                d = pts.reshape(-1, 3) - o
                occ = scene.test_occlusions(_rays(o, d), tnear=0.0, tfar=0.999).numpy().reshape(len(lit), k)
                v[lit] = 1.0 - occ.mean(axis=1)
            else:
                v[lit] = 1.0
        vis[todo, li] = v
        e = np.maximum(cos, 0.0) * light.power / np.maximum(d2, 0.2) * v
        E[todo] += e[:, None] * np.asarray(light.colour, float)[None, :]
    # ambient occlusion: cosine-weighted hemisphere rays
    k = cfg.ao_rays
    a = np.where(np.abs(n[:, 0:1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    u1 = rng.random((len(todo), k))
    u2 = rng.random((len(todo), k))
    r = np.sqrt(u1)
    phi = 2 * np.pi * u2
    lx, ly, lz = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1 - u1, 0))
    dirs = lx[..., None] * t1[:, None] + ly[..., None] * t2[:, None] + lz[..., None] * n[:, None]
    o = np.repeat(src, k, axis=0)
    occ = scene.test_occlusions(_rays(o, dirs.reshape(-1, 3) * cfg.ao_distance), tnear=0.0, tfar=1.0).numpy()
    occl = occ.reshape(len(todo), k).mean(axis=1)
    amb = (0.75 + 0.25 * n[:, 2]) * (1.0 - cfg.ao_strength * occl)
    E[todo] += amb[:, None] * np.asarray(ambient_rgb, float)[None, :]
    return BakedLighting(E.astype(np.float32), vis)
