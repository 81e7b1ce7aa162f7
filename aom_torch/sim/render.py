"""Ray-cast rendering of a :class:`~aom_torch.sim.world.World` with Open3D's ``RaycastingScene``.

Once per world:
    * diffuse irradiance is baked per vertex (soft shadows of every disc light, ambient occlusion;
      :mod:`aom_torch.sim.lighting`) - the scene and its lights are static;
    * the opaque subset of the geometry gets its own scene (for rays through clear surfaces).

Per frame:
    1. primary rays through every pixel centre (OpenCV camera, direction with camera z = 1, so
       the hit distance *is* the depth z);
    2. per hit: part / object / material from the triangle; barycentric interpolation of the
       metric texture coordinates and of the baked irradiance; albedo from the material's mip
       level that matches the pixel footprint;
    3. shading in linear RGB: ``albedo * E`` plus, for shiny materials, normalised Blinn-Phong
       highlights of the strongest light (visibility from the bake) and a Schlick-Fresnel mirror term
       against a coarse room environment; emission (screens, lamps, windows);
    4. clear materials: a second ray through the surface (bent along the normal to fake
       refraction) against the opaque geometry; the shaded background is filtered by the tint
       (twice: front and back wall) and mixed with the surface's reflection;
    5. sensor-side geometry for the depth noise model: incidence angle, the infrared projector's
       shadow (:func:`projector_shadow`, ``ir_baseline`` to the camera's right), the depth behind
       clear surfaces, the material's infrared dropout probability;
    6. per target object, its unoccluded projection on a coarse pixel lattice (rays against the
       object alone), giving visible and in-image fractions.

Notes:
    Rendering is deterministic; the bake's sample directions come from the generator given to
    :class:`Renderer`. Per-pixel work is done on structure-of-arrays ``(3, N)`` data.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import cv2
import numpy as np
import open3d as o3d

from aom_torch.core.types import CameraIntrinsics
from aom_torch.sim.lighting import BakeConfig, bake_lighting
from aom_torch.sim.world import World

__all__ = ["RenderConfig", "RenderOutput", "Renderer"]


@dataclass(frozen=True)
class RenderConfig:
    """Renderer settings."""

    shadows: bool = True
    """Soft shadows in the baked lighting."""
    bake: BakeConfig = field(default_factory=BakeConfig)
    """Quality of the baked diffuse lighting (shadows, ambient occlusion)."""
    refraction: float = 0.25
    """How much rays through clear surfaces bend along the surface normal."""
    ir_baseline: float = 0.075
    """Distance from the infrared camera to the projector along camera +x, metres (Kinect: 7.5 cm)."""
    visibility_stride: int = 4
    """Pixel step of the lattice used to measure each object's unoccluded projection (at 640 px width)."""


@dataclass
class RenderOutput:
    """Everything one frame's rendering produces (``(H, W)`` unless stated)."""

    depth: np.ndarray          # float32 z metres of the first surface, 0 = no hit
    rgb_linear: np.ndarray     # (H, W, 3) float32 linear radiance
    instance: np.ndarray       # int32 object id, -1 = none/structure
    part: np.ndarray           # int32 global part index, -1 = no hit
    material: np.ndarray       # int32 material index, -1 = no hit
    cos_incidence: np.ndarray  # float32 |n . ray|
    clear: np.ndarray          # bool, first surface is clear
    depth_behind: np.ndarray   # float32 z of the opaque surface behind a clear one, 0 = none
    ir_shadow: np.ndarray      # bool, not lit by the infrared projector
    ir_dropout: np.ndarray     # float32 material dropout probability
    visibility: dict           # object id -> (visible_fraction, in_image_fraction, lattice_hits)


def _scene(vertices: np.ndarray, triangles: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    s = o3d.t.geometry.RaycastingScene()
    if len(triangles):
        s.add_triangles(o3d.core.Tensor(np.ascontiguousarray(vertices, np.float32)),
                        o3d.core.Tensor(np.ascontiguousarray(triangles, np.uint32)))
    return s


def _rays(o, d) -> o3d.core.Tensor:
    """Interleave origins and directions (each a 3-tuple of ``(N,)`` float32 or scalars) into ``(N, 6)``."""
    n = len(d[0])
    chans = [np.full(n, c, np.float32) if np.ndim(c) == 0 else np.ascontiguousarray(c, np.float32) for c in (*o, *d)]
    return o3d.core.Tensor(cv2.merge([c.reshape(-1, 1) for c in chans]).reshape(n, 6))


def projector_shadow(z: np.ndarray, f_baseline: float) -> np.ndarray:
    """Pixels the infrared projector cannot see (rectified projector on the camera's +x axis).

    A point at column ``u`` and depth ``z`` lands on projector column ``u' = u - f b / z``. It is
    occluded when some point further right in the same row lands further left in the projector
    (a closer surface crosses its projector ray): ``min_{q > u} u'_q < u'_u``.

    Args:
        z: ``(H, W)`` depth, 0 = no surface.
        f_baseline: focal length (pixels) times baseline (metres).
    Returns:
        ``(H, W)`` bool.
    """
    H, W = z.shape
    u = np.arange(W, dtype=np.float32)[None, :]
    up = np.where(z > 0, u - f_baseline / np.maximum(z, 1e-3), np.inf).astype(np.float32)
    rev = np.minimum.accumulate(up[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate([rev[:, 1:], np.full((H, 1), np.inf, np.float32)], axis=1)
    return (z > 0) & (right_min < up - 0.5)


class Renderer:
    """Renders RGB, depth, instance and part images of a world for camera poses.

    Internally every per-pixel vector is kept as three contiguous ``(N,)`` arrays (structure of
    arrays): numpy's ``(N, 3)`` broadcasting is an order of magnitude slower.
    """

    def __init__(self, world: World, intrinsics: CameraIntrinsics, config: RenderConfig = RenderConfig(),
                 rng: Optional[np.random.Generator] = None) -> None:
        self.world, self.K, self.cfg = world, intrinsics, config
        #: Embree threads per cast (0 = all cores; 1 when frames are rendered in parallel processes).
        self.cast_threads = 0
        w = world
        self.scene = _scene(w.vertices, w.triangles)
        mats = w.materials.materials
        trans = np.array([m.transmission for m in mats], np.float32)
        self.mat_trans = trans
        self.mat_clear = trans > 0.0
        tri_mat = w.part_material[w.tri_part]
        opaque = np.flatnonzero(~self.mat_clear[tri_mat])
        self.has_clear = len(opaque) < len(w.triangles)
        self.opaque_map = opaque.astype(np.int64)
        self.opaque_scene = _scene(w.vertices, w.triangles[opaque]) if self.has_clear else self.scene
        self.mat_spec = np.array([m.specular for m in mats], np.float32)
        self.mat_shin = np.array([m.shininess for m in mats], np.float32)
        self.mat_refl = np.array([m.reflect for m in mats], np.float32)
        self.mat_emit = np.array([m.emission for m in mats], np.float32)
        self.mat_tint = np.array([m.tint for m in mats], np.float32).reshape(-1, 3).T.copy()
        self.mat_ir = np.array([m.ir_dropout for m in mats], np.float32)
        self.mat_metal = np.array([m.kind.value == "metal" for m in mats])
        self.tex = []
        for m in mats:
            lv = []
            for img in m.texture.levels:
                h, wd = img.shape[:2]
                lv.append((h, wd, np.ascontiguousarray(img.reshape(-1, 3).T)))
            self.tex.append(lv)
        self.mat_tile = np.array([m.tile for m in mats], np.float32).reshape(-1, 2)
        self.mat_wrap = np.array([m.wrap for m in mats])
        self.tri_n = np.ascontiguousarray(w.tri_normals.reshape(-1, 9).T)   # (9, T)
        # texture coordinates in texture repeats (metres / tile of the triangle's material)
        tile = np.array([m.tile for m in mats], np.float32).reshape(-1, 2)[tri_mat]          # (T, 2)
        self.tri_uv = np.ascontiguousarray((w.tri_uv / tile[:, None, :]).reshape(-1, 6).T)  # (6, T)
        self.tri_mat = tri_mat.astype(np.int32)
        self._object_scenes: dict[int, o3d.t.geometry.RaycastingScene] = {}
        H, W = intrinsics.height, intrinsics.width
        u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
        self.dirs_cam = np.stack([((u - intrinsics.cx) / intrinsics.fx).ravel(), ((v - intrinsics.cy) / intrinsics.fy).ravel(),
                                  np.ones(H * W)]).astype(np.float32)  # (3, N)
        self.inv_norm = (1.0 / np.linalg.norm(self.dirs_cam, axis=0)).astype(np.float32)  # rotation-invariant
        lights = w.lights
        self.light_pos = np.array([l.position for l in lights], np.float32).reshape(-1, 3)
        self.light_col = np.array([l.colour for l in lights], np.float32).reshape(-1, 3)
        self.light_pow = np.array([l.power for l in lights], np.float32)
        self.light_rad = np.array([l.radius for l in lights], np.float32)
        self.light_shadow = np.array([l.shadows for l in lights], bool)
        self.light_normal = np.array([l.normal for l in lights], np.float32).reshape(-1, 3)
        tot = self.light_col * self.light_pow[:, None]
        self.mean_light = tot.mean(axis=0) if len(lights) else np.ones(3, np.float32)
        # emission is relative to what a white wall sends back under the room's lighting
        self.ref_radiance = (self.mean_light * (w.ambient + 0.3)).astype(np.float32)
        # baked diffuse lighting per vertex (static scene and lights)
        emitter = np.array([m.kind.value == "emitter" for m in mats])
        casters = np.flatnonzero(~self.mat_clear[tri_mat] & ~emitter[tri_mat])
        shadow_scene = _scene(w.vertices, w.triangles[casters])
        vn = np.zeros((len(w.vertices), 3), np.float32)
        vn[:, 2] = 1.0  # vertices no triangle uses
        for k in range(3):
            vn[w.triangles[:, k]] = w.tri_normals[:, k]
        skip = np.zeros(len(w.vertices), bool)
        skip[w.triangles[emitter[tri_mat]].ravel()] = True
        bake_lights = lights if config.shadows else [type(l)(l.position, l.colour, l.power, l.radius, False, l.normal)
                                                      for l in lights]
        baked = bake_lighting(w.vertices, vn, shadow_scene, bake_lights, w.ambient * self.mean_light,
                              rng if rng is not None else np.random.default_rng(0), config.bake, skip)
        self.vert_E = np.ascontiguousarray(baked.E.T)        # (3, V)
        self.vert_vis = np.ascontiguousarray(baked.vis.T)    # (L, V)
        self.tri_v = np.ascontiguousarray(w.triangles.T.astype(np.int64))  # (3, T)
        # per-triangle corner irradiance (9, T): row 3 k + c = channel c at corner k
        self.tri_E = np.ascontiguousarray(np.stack([self.vert_E[c][self.tri_v[k]] for k in range(3) for c in range(3)]))
        self.tri_vis = np.ascontiguousarray(self.vert_vis[:, self.tri_v[0]])  # (L, T) at corner 0
        # highlights from the strongest light only (each light costs a pass over the shiny pixels);
        # the others show in the mirror term's bright-ceiling environment
        self.spec_lights = [int(i) for i in np.argsort(-self.light_pow, kind="stable")[:1]]
        self.mat_shiny = (self.mat_spec >= 0.15) | (self.mat_refl > 0)

    # ------------------------------------------------------------------ casting
    def _cast(self, scene, o, d) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """t_hit ``(N,)``, primitive ids ``(N,)``, barycentrics ``(2, N)``, geometric normals ``(3, N)``."""
        r = scene.cast_rays(_rays(o, d), nthreads=self.cast_threads)
        uv = r["primitive_uvs"].numpy()
        nn = r["primitive_normals"].numpy()
        return (r["t_hit"].numpy(), r["primitive_ids"].numpy().astype(np.int64),
                np.stack([uv[:, 0], uv[:, 1]]), np.stack([nn[:, 0], nn[:, 1], nn[:, 2]]))

    # ------------------------------------------------------------------ frame
    def render(self, T_world_cam: np.ndarray, rng: Optional[np.random.Generator] = None,
               visibility: bool = True) -> RenderOutput:
        """Render one frame from camera-to-world ``T_world_cam`` (4x4).

        ``rng`` is accepted for API stability; rendering itself is deterministic (the lighting is
        baked at construction).
        """
        H, W = self.K.height, self.K.width
        n_pix = H * W
        R = T_world_cam[:3, :3].astype(np.float32)
        o = T_world_cam[:3, 3].astype(np.float32)
        d = R @ self.dirs_cam
        t, prim, bary, ng = self._cast(self.scene, o, d)
        hit = np.isfinite(t)
        full = bool(hit.all())  # closed rooms: every ray hits, no compaction needed
        idx = slice(None) if full else np.flatnonzero(hit)

        def spread(vals, fill, dtype):
            if full:
                return np.ascontiguousarray(vals, dtype=dtype)
            out = np.full(n_pix, fill, dtype)
            out[idx] = vals
            return out

        th = t[idx]
        dd = d[:, idx]

        def X(sub):
            return o[:, None] + dd[:, sub] * th[sub]

        sh = self._shade(X, dd, prim[idx], bary[:, idx], ng[:, idx], th, self.inv_norm[idx])
        L = sh["L"]
        depth = spread(th, 0.0, np.float32)
        part = spread(sh["part"], -1, np.int32)
        inst = spread(self.world.part_object[sh["part"]], -1, np.int32)
        mat = spread(sh["mat"], -1, np.int32)
        cosi = spread(sh["cos"], 0.0, np.float32)
        clear = np.zeros(n_pix, bool)
        behind = np.zeros(n_pix, np.float32)
        if self.has_clear:
            csel = np.flatnonzero(self.mat_clear[sh["mat"]])
            if len(csel):
                pi, bi = prim[idx], bary[:, idx]
                ncl = self._normals(pi[csel], bi[:, csel], sh["sgn"][csel])
                Lc, zb = self._through(X(csel), dd[:, csel], ncl, sh["mat"][csel], L[:, csel],
                                       sh["cos"][csel], T_world_cam)
                L[:, csel] = Lc
                pix = csel if full else idx[csel]
                clear[pix] = True
                behind[pix] = zb
        # infrared projector shadow (rectified: the projector sits on the camera's +x axis)
        zo = depth.copy()
        zo[clear] = behind[clear]
        irs = projector_shadow(zo.reshape(H, W), self.K.fx * self.cfg.ir_baseline).reshape(-1)
        ird = self.mat_ir[np.maximum(mat, 0)] * (mat >= 0)
        if full:
            rgb_img = cv2.merge([L[k].reshape(H, W) for k in range(3)])
        else:
            rgb = np.zeros((3, n_pix), np.float32)
            rgb[:, idx] = L
            rgb_img = cv2.merge([rgb[k].reshape(H, W) for k in range(3)])
        vis = self._visibility(T_world_cam, inst.reshape(H, W)) if visibility else {}
        return RenderOutput(depth.reshape(H, W), rgb_img, inst.reshape(H, W), part.reshape(H, W),
                            mat.reshape(H, W), cosi.reshape(H, W), clear.reshape(H, W), behind.reshape(H, W),
                            irs.reshape(H, W), ird.astype(np.float32).reshape(H, W), vis)

    # ------------------------------------------------------------------ shading
    def _normals(self, tri, bary, sgn) -> np.ndarray:
        """Interpolated shading normals ``(3, N)``, facing the viewer side given by ``sgn``."""
        b1, b2 = bary[0], bary[1]
        b0 = 1.0 - b1 - b2
        tn = self.tri_n
        n = np.stack([b0 * tn[k][tri] + b1 * tn[3 + k][tri] + b2 * tn[6 + k][tri] for k in range(3)])
        n *= sgn / np.maximum(np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]), 1e-12)
        return n.astype(np.float32)

    def _albedo(self, mat: np.ndarray, uv, z: np.ndarray, cos: np.ndarray) -> np.ndarray:
        """Albedo ``(3, N)``: pixels sorted by material, texel of the mip level matching the footprint."""
        n = len(mat)
        out = np.empty((3, n), np.float32)
        if n == 0:
            return out
        order = np.argsort(mat.astype(np.int16 if len(self.tex) < 32000 else np.int32), kind="stable")
        ms = mat[order]
        cuts = np.flatnonzero(ms[1:] != ms[:-1]) + 1
        starts = np.concatenate([[0], cuts])
        ends = np.concatenate([cuts, [n]])
        us, vs = uv[0][order], uv[1][order]
        lf = np.log2(np.maximum(z / np.float32(self.K.fx) / np.maximum(cos, 0.3), 1e-9))[order]
        srt = np.empty((3, n), np.float32)
        for s0, s1 in zip(starts.tolist(), ends.tolist()):
            mi = int(ms[s0])
            levels = self.tex[mi]
            fu, fv = us[s0:s1], vs[s0:s1]
            if self.mat_wrap[mi]:
                fu = fu - np.floor(fu)
                fv = fv - np.floor(fv)
            else:
                fu = np.clip(fu, 0.0, 0.99999)
                fv = np.clip(fv, 0.0, 0.99999)
            if len(levels) > 1:
                off = np.float32(0.5 - np.log2(self.mat_tile[mi][0] / levels[0][1]))
                lvl = np.clip(np.floor(lf[s0:s1] + off), 0, len(levels) - 1).astype(np.int8)
                lmin, lmax = int(lvl.min()), int(lvl.max())
            else:
                lvl, lmin, lmax = None, 0, 0
            for l in range(lmin, lmax + 1):
                if lmin == lmax:
                    k, fu_l, fv_l, tgt = None, fu, fv, slice(s0, s1)
                else:
                    k = np.flatnonzero(lvl == l)
                    if len(k) == 0:
                        continue
                    fu_l, fv_l, tgt = fu[k], fv[k], k + s0
                h, wd, planes = levels[l]
                x = (fu_l * wd).astype(np.int64)
                np.minimum(x, wd - 1, out=x)
                y = ((1.0 - fv_l) * h).astype(np.int64)
                np.clip(y, 0, h - 1, out=y)
                flat = y * wd + x
                for c in range(3):
                    srt[c, tgt] = planes[c][flat]
        for c in range(3):
            out[c, order] = srt[c]
        return out

    def _shade(self, X, dd, tri, bary, ng, z, inv) -> dict:
        """Shade hits. ``X(sub)`` returns the ``(3, len(sub))`` hit points of a subset (computed
        lazily: only highlights and clear surfaces need them); ``inv`` is 1 / |ray direction|."""
        b1, b2 = bary[0], bary[1]
        b0 = 1.0 - b1 - b2
        part = self.world.tri_part[tri]
        mat = self.tri_mat[tri]
        gd = ng[0] * dd[0] + ng[1] * dd[1] + ng[2] * dd[2]
        cos = np.abs(gd) * inv
        tu = self.tri_uv
        uv = [b0 * tu[k][tri] + b1 * tu[2 + k][tri] + b2 * tu[4 + k][tri] for k in range(2)]
        alb = self._albedo(mat, uv, z, cos)
        tE = self.tri_E
        L = np.stack([alb[c] * (b0 * tE[c][tri] + b1 * tE[3 + c][tri] + b2 * tE[6 + c][tri]) for c in range(3)])
        sgn = np.where(gd > 0, np.float32(-1.0), np.float32(1.0))
        sh = np.flatnonzero(self.mat_shiny[mat])
        if len(sh):
            n_sh = self._normals(tri[sh], bary[:, sh], sgn[sh])
            dn = dd[:, sh] * inv[sh]
            L[:, sh] += self._specular(X(sh), dn, n_sh, alb[:, sh], mat[sh], tri[sh])
        em = self.mat_emit[mat]
        es = np.flatnonzero(em > 0)
        if len(es):
            L[:, es] += alb[:, es] * em[es][None, :] * self.ref_radiance[:, None]
        return {"L": L, "part": part, "mat": mat, "sgn": sgn, "cos": cos}

    def _specular(self, X, dn, n, alb, mat, tri) -> np.ndarray:
        """Blinn-Phong highlights of the strongest lights (shadowed by the baked visibility) and
        the Fresnel mirror term against a coarse room environment, for shiny pixels."""
        ks = self.mat_spec[mat]
        shin = self.mat_shin[mat]
        norm_s = ks * (shin + 8.0) / 8.0
        vx, vy, vz = -dn[0], -dn[1], -dn[2]
        S = np.zeros((3, len(mat)), np.float32)
        for li in self.spec_lights:
            lp, lc, pw = self.light_pos[li], self.light_col[li], float(self.light_pow[li])
            lx, ly, lz = lp[0] - X[0], lp[1] - X[1], lp[2] - X[2]
            d2 = lx * lx + ly * ly + lz * lz
            il = 1.0 / np.sqrt(d2)
            lx, ly, lz = lx * il, ly * il, lz * il
            ndl = np.maximum(n[0] * lx + n[1] * ly + n[2] * lz, 0.0)
            # shadowed highlights: the light's baked visibility at a corner of the triangle
            v = self.tri_vis[li][tri]
            hx, hy, hz = lx + vx, ly + vy, lz + vz
            hn = np.sqrt(hx * hx + hy * hy + hz * hz) + 1e-9
            ndh = np.clip((n[0] * hx + n[1] * hy + n[2] * hz) / hn, 0.0, 1.0)
            # Schlick's rational approximation of ndh ** shininess (no pow per pixel)
            sv = norm_s * (ndh / (shin - shin * ndh + ndh + 1e-12)) * ndl * v * (pw / np.maximum(d2, 0.2))
            for c in range(3):
                S[c] += sv * lc[c]
        refl = self.mat_refl[mat]
        cv = np.clip(n[0] * vx + n[1] * vy + n[2] * vz, 0, 1)
        F = 0.04 + 0.96 * (1 - cv) ** 5
        metal = self.mat_metal[mat]
        F = np.where(metal, np.maximum(F, 0.5), F)
        rz = -vz + 2 * cv * n[2]
        envs = refl * F * (1.2 + 1.8 * np.clip(rz, 0, 1) ** 2)
        amb = self.world.ambient * self.mean_light
        S += envs[None, :] * amb[:, None].astype(np.float32)
        if metal.any():
            tint = np.where(metal[None, :], alb / np.maximum(alb.max(axis=0, keepdims=True), 1e-3), 1.0)
            S *= tint
        return S

    def _through(self, X, dd, n, mat, L_surf, cos, T_world_cam):
        """Radiance through clear surfaces and the depth behind them."""
        dn = dd / np.sqrt(dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2])
        nd = n[0] * dn[0] + n[1] * dn[1] + n[2] * dn[2]
        d2 = dn - self.cfg.refraction * (n - nd * dn)
        d2 /= np.sqrt(d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2])
        src = X + dn * 2e-3
        t2, prim, bary, ng2 = self._cast(self.opaque_scene, src, d2)
        ok = np.flatnonzero(np.isfinite(t2))
        Lb = np.zeros_like(L_surf)
        zb = np.zeros(X.shape[1], np.float32)
        if len(ok):
            tri = self.opaque_map[prim[ok]]
            X2 = src[:, ok] + d2[:, ok] * t2[ok]
            c = T_world_cam[:3, 3].astype(np.float32)
            zax = T_world_cam[:3, 2].astype(np.float32)
            zcam = ((X2[0] - c[0]) * zax[0] + (X2[1] - c[1]) * zax[1] + (X2[2] - c[2]) * zax[2]).astype(np.float32)
            zb[ok] = zcam
            sh = self._shade(lambda sub: X2[:, sub], d2[:, ok], tri, bary[:, ok], ng2[:, ok], zcam,
                             np.ones(len(ok), np.float32))
            Lb[:, ok] = sh["L"]
        trans = self.mat_trans[mat]
        tint = self.mat_tint[:, mat]
        F = 0.04 + 0.96 * (1 - np.clip(cos, 0, 1)) ** 5
        L = L_surf * (1 - trans) + Lb * (trans * (1 - F)) * tint * tint
        return L.astype(np.float32), zb

    # ------------------------------------------------------------------ visibility
    def _object_scene(self, oid: int) -> o3d.t.geometry.RaycastingScene:
        if oid not in self._object_scenes:
            tri = self.world.object_triangles(oid)
            self._object_scenes[oid] = _scene(self.world.vertices, self.world.triangles[tri])
        return self._object_scenes[oid]

    def _visibility(self, T_world_cam: np.ndarray, inst: np.ndarray) -> dict:
        """Per target object: fraction of its unoccluded in-image projection that is visible, and
        fraction of its whole projection that lies in the image (on a pixel lattice)."""
        K = self.K
        H, W = K.height, K.width
        s = max(1, int(round(self.cfg.visibility_stride * W / 640.0)))
        Tinv = np.linalg.inv(T_world_cam)
        out = {}
        o = T_world_cam[:3, 3].astype(np.float32)
        R = T_world_cam[:3, :3].astype(np.float32)
        for info in self.world.targets:
            lo, hi = info.aabb
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            pc = corners @ Tinv[:3, :3].T + Tinv[:3, 3]
            if (pc[:, 2] < 0.05).all():
                continue
            if (pc[:, 2] < 0.05).any():
                u0, v0, u1, v1 = -W / 2, -H / 2, 1.5 * W, 1.5 * H
            else:
                u = K.fx * pc[:, 0] / pc[:, 2] + K.cx
                v = K.fy * pc[:, 1] / pc[:, 2] + K.cy
                u0, u1 = max(u.min(), -W / 2), min(u.max(), 1.5 * W)
                v0, v1 = max(v.min(), -H / 2), min(v.max(), 1.5 * H)
                if u1 < 0 or v1 < 0 or u0 >= W or v0 >= H:
                    continue
            # lattice step: the configured stride, coarser for large projections (<= ~4000 rays)
            so = max(s, int(np.ceil(np.sqrt((u1 - u0 + 1) * (v1 - v0 + 1) / 4000.0))))
            gu = np.arange(np.floor(u0 / so) * so, u1 + 1, so)
            gv = np.arange(np.floor(v0 / so) * so, v1 + 1, so)
            if len(gu) == 0 or len(gv) == 0:
                continue
            uu, vv = np.meshgrid(gu, gv)
            uu, vv = uu.ravel(), vv.ravel()
            dc = np.stack([(uu - K.cx) / K.fx, (vv - K.cy) / K.fy, np.ones_like(uu)]).astype(np.float32)
            d = R @ dc
            hitm = self._object_scene(info.id).test_occlusions(_rays(o, d), nthreads=self.cast_threads).numpy().astype(bool)
            total = int(hitm.sum())
            if total == 0:
                continue
            inimg = hitm & (uu >= 0) & (uu < W) & (vv >= 0) & (vv < H)
            n_in = int(inimg.sum())
            ui, vi = uu[inimg].astype(int), vv[inimg].astype(int)
            n_vis = int((inst[vi, ui] == info.id).sum())
            out[info.id] = (min(1.0, n_vis / n_in) if n_in else 0.0, n_in / total, n_in)
        return out
