"""Kinect (v1, structured light) depth noise model applied to rendered depth.

Stages, in the order applied (each can be switched off in :class:`DepthNoiseConfig`):

1. **Clear surfaces** (glass, PET): the projected infrared pattern passes through or is
   refracted away. Per pixel, in spatially correlated blobs, the sensor returns the surface
   *behind* the clear one (probability ``glass_see_through``), the clear surface itself near
   normal incidence (``glass_surface``), or nothing; a 2-pixel band along the silhouette of a
   clear object is always lost (refraction at the rim).
2. **Projector shadow**: points the projector (``baseline`` to the camera's right) cannot see get
   no depth - the familiar invalid band on the left of foreground objects
   (:func:`aom_torch.sim.render.projector_shadow`).
3. **Material and grazing dropouts**: dark or glossy materials (``Material.ir_dropout``) and
   surfaces seen at grazing incidence lose depth; the probability rises linearly from
   ``grazing_start_deg`` to 1 at ``grazing_full_deg``.
4. **Lateral noise** (Nguyen et al. 2012, eq. 5): the depth image is resampled at pixel
   positions displaced by a smooth random field of standard deviation
   ``sigma_L = 0.8 + 0.035 theta / (pi/2 - theta)`` pixels (at 640 px width), which makes depth
   edges ragged as on the real sensor.
5. **Edge dropouts**: where the depth jumps by more than ``0.03 + 0.04 z`` within 3x3 pixels,
   the correlation window straddles two surfaces and the sensor often returns nothing
   (probability ``edge_dropout`` on the far side, a third of it on the near side).
6. **Axial noise** (Nguyen, Izadi and Lovell, *Modeling Kinect Sensor Noise for Improved 3D
   Reconstruction and Tracking*, 3DIMPVT 2012, eq. 4)::

       sigma_z(z, theta) = 0.0012 + 0.0019 (z - 0.4)^2 + 0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2   [m]

   (the angle term is used for theta > 10 deg, theta clipped at 80 deg). A part ``noise_correlation``
   of the variance is spatially correlated (the sensor's 9x9 correlation window), the rest white.
7. **Disparity quantisation** (Khoshelham and Elberink, *Accuracy and Resolution of Kinect Depth
   Data*, Sensors 2012): depth comes from disparity ``d = f b / z`` measured in 1/8 pixel steps,
   so ``z`` is quantised with step ``dz = z^2 / (8 f b)`` (f = 580 px, b = 7.5 cm: 2.9 mm at 1 m,
   2.6 cm at 3 m). Because Nguyen's sigma was measured on real, already quantised depth, the
   Gaussian part is reduced to ``sqrt(sigma_z^2 - dz^2 / 12)`` so that the total standard
   deviation stays ``sigma_z``.
8. **Range**: depth outside ``[z_min, z_max]`` (0.5-4.5 m by default) is invalid (0).

All random fields come from the generator passed in, so the output is reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import ndtri

__all__ = ["DepthNoiseConfig", "kinect_depth", "axial_sigma", "quantisation_step"]


@dataclass(frozen=True)
class DepthNoiseConfig:
    """Parameters of the Kinect depth model (defaults: Kinect v1 at 640x480)."""

    enabled: bool = True
    """Apply the model (False: the sensor returns the clean depth within the range limits)."""
    z_min: float = 0.5
    """Nearest valid depth, metres."""
    z_max: float = 4.5
    """Farthest valid depth, metres."""
    axial_a: float = 0.0012
    """Constant of Nguyen's axial noise, metres."""
    axial_b: float = 0.0019
    """Quadratic coefficient of Nguyen's axial noise, 1/m."""
    axial_z0: float = 0.4
    """Depth of the quadratic's minimum, metres."""
    axial_angle: float = 0.0001
    """Coefficient of the incidence-angle term of the axial noise."""
    noise_correlation: float = 0.5
    """Fraction of the axial variance that is spatially correlated."""
    focal_ir: float = 580.0
    """Focal length of the infrared camera, pixels (for the disparity quantisation)."""
    baseline: float = 0.075
    """Projector-camera baseline, metres."""
    subpixel: float = 0.125
    """Disparity quantisation step, pixels."""
    quantise: bool = True
    """Quantise disparity."""
    lateral: bool = True
    """Apply lateral noise (ragged edges)."""
    shadow: bool = True
    """Drop pixels in the projector's shadow."""
    edge_dropout: float = 0.6
    """Dropout probability on the far side of a depth discontinuity."""
    grazing_start_deg: float = 80.0
    """Incidence angle where grazing dropouts begin."""
    grazing_full_deg: float = 89.0
    """Incidence angle beyond which depth is always lost."""
    material_dropout: float = 1.0
    """Scale of the materials' infrared dropout probabilities."""
    glass_see_through: float = 0.55
    """Probability that a clear surface returns the surface behind it."""
    glass_surface: float = 0.08
    """Probability that a clear surface seen head-on returns itself."""


def axial_sigma(z: np.ndarray, theta: np.ndarray | float = 0.0, cfg: DepthNoiseConfig = DepthNoiseConfig()) -> np.ndarray:
    """Nguyen et al.'s axial standard deviation (metres) at depth ``z`` and incidence ``theta`` (rad).

    >>> round(float(axial_sigma(1.0)), 5), round(float(axial_sigma(3.0)), 5)
    (0.00188, 0.01404)
    """
    dt = np.float32 if isinstance(z, np.ndarray) and z.dtype == np.float32 else np.float64
    z = np.asarray(z, dtype=dt)
    th = np.clip(np.asarray(theta, dtype=dt), 0.0, dt(np.radians(80.0)))
    s = dt(cfg.axial_a) + dt(cfg.axial_b) * (z - dt(cfg.axial_z0)) ** 2
    ang = dt(cfg.axial_angle) / np.sqrt(np.maximum(z, dt(1e-3))) * th * th / (dt(np.pi / 2) - th) ** 2
    return s + np.where(th > dt(np.radians(10.0)), ang, dt(0.0))


def quantisation_step(z: np.ndarray, cfg: DepthNoiseConfig = DepthNoiseConfig()) -> np.ndarray:
    """Depth step of one disparity quantum at ``z`` (metres)."""
    z = np.asarray(z, dtype=np.float64)
    return z * z * cfg.subpixel / (cfg.focal_ir * cfg.baseline)


def _field(rng: np.random.Generator, shape, sigma_px: float) -> np.ndarray:
    """Unit-variance Gaussian random field with correlation length ``sigma_px``.

    Fields smoother than 2 px are synthesised at half resolution and upsampled (bilinear).
    """
    if sigma_px >= 2.0 and min(shape) >= 16:
        h, w = shape
        small = _field(rng, ((h + 1) // 2, (w + 1) // 2), sigma_px / 2)
        up = cv2.resize(small, (2 * small.shape[1], 2 * small.shape[0]), interpolation=cv2.INTER_LINEAR)[:h, :w]
        return up / np.float32(max(float(up.std()), 1e-6))
    g = rng.standard_normal(shape, dtype=np.float32)
    if sigma_px > 0.3:
        ks = int(round(sigma_px * 8 + 1)) | 1  # OpenCV's kernel size for float images
        k1 = cv2.getGaussianKernel(ks, sigma_px, cv2.CV_64F).ravel()
        g = cv2.GaussianBlur(g, (ks, ks), sigma_px, borderType=cv2.BORDER_REFLECT)
        g *= np.float32(1.0 / float(np.sum(k1 * k1)))  # blurred unit white noise has variance (sum k^2)^2
    return g


def _half_field(rng: np.random.Generator, H: int, W: int) -> np.ndarray:
    """Unit-variance field correlated over about a pixel: white noise at half size, bilinear up."""
    if min(H, W) < 16:
        return _field(rng, (H, W), 1.0)
    small = rng.standard_normal(((H + 1) // 2, (W + 1) // 2), dtype=np.float32)
    up = cv2.resize(small, (2 * small.shape[1], 2 * small.shape[0]), interpolation=cv2.INTER_LINEAR)[:H, :W]
    return up * np.float32(1.0 / 0.625)  # bilinear 2x upsampling of white noise: std 0.625


_GRIDS: dict = {}


def _grid(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    if (h, w) not in _GRIDS:
        _GRIDS.clear()
        _GRIDS[(h, w)] = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    return _GRIDS[(h, w)]


def _q(p: float) -> float:
    """Standard normal quantile of probability ``p`` (clipped): ``P(g < _q(p)) = p``."""
    return float(ndtri(min(max(p, 1e-9), 1 - 1e-9)))


def kinect_depth(depth: np.ndarray, cos_incidence: np.ndarray, rng: np.random.Generator,
                 cfg: DepthNoiseConfig = DepthNoiseConfig(), clear: np.ndarray | None = None,
                 depth_behind: np.ndarray | None = None, ir_shadow: np.ndarray | None = None,
                 ir_dropout: np.ndarray | None = None) -> np.ndarray:
    """Sensor depth (float32 metres, 0 = invalid) from a rendering's clean depth.

    Args:
        depth: ``(H, W)`` clean depth z, 0 = no surface.
        cos_incidence: ``(H, W)`` |cos| of the angle between ray and surface normal.
        rng: generator for all random fields.
        clear, depth_behind: ``(H, W)`` clear-surface mask and the depth of the surface behind it.
        ir_shadow: ``(H, W)`` pixels in the projector's shadow.
        ir_dropout: ``(H, W)`` per-pixel material dropout probability.
    """
    z = np.asarray(depth, np.float32).copy()
    H, W = z.shape
    if not cfg.enabled:
        z[(z < cfg.z_min) | (z > cfg.z_max)] = 0.0
        return z
    scale = W / 640.0
    theta = np.arccos(np.clip(cos_incidence, 0.0, 1.0)).astype(np.float32)
    # correlated Gaussian fields are compared with inverse-normal thresholds: P(g < ndtri(p)) = p
    blobs = _field(rng, (H, W), 2.5 * scale)
    # 1. clear surfaces
    if clear is not None and clear.any():
        g = _field(rng, (H, W), 4.0 * scale)
        behind = depth_behind if depth_behind is not None else np.zeros_like(z)
        through = clear & (g < _q(cfg.glass_see_through))
        itself = clear & ~through & (g < _q(cfg.glass_see_through + cfg.glass_surface)) & (cos_incidence > 0.9)
        z = np.where(through, behind, np.where(clear & ~itself, 0.0, z)).astype(np.float32)
        rim = cv2.dilate((~clear).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool) & clear
        z[rim] = 0.0
    # 2. projector shadow
    if cfg.shadow and ir_shadow is not None:
        z[ir_shadow] = 0.0
    # 3. materials and grazing incidence
    p = np.zeros((H, W), np.float32)
    if ir_dropout is not None and cfg.material_dropout > 0:
        p = np.asarray(ir_dropout, np.float32) * np.float32(cfg.material_dropout)
    t0, t1 = np.radians(cfg.grazing_start_deg), np.radians(cfg.grazing_full_deg)
    p = np.maximum(p, np.clip((theta - t0) / (t1 - t0), 0.0, 1.0))
    some = np.flatnonzero((p > 0).ravel())
    if len(some):
        thr = ndtri(np.clip(p.ravel()[some], 1e-9, 1 - 1e-9)).astype(np.float32)
        zf = z.ravel()
        zf[some[blobs.ravel()[some] < thr]] = 0.0
    # 4. lateral noise: resample at displaced positions
    if cfg.lateral:
        sl = (0.8 + 0.035 * np.minimum(theta, 1.4) / (np.pi / 2 - np.minimum(theta, 1.4))) * scale
        du = _half_field(rng, H, W) * sl
        dv = _half_field(rng, H, W) * sl
        gx, gy = _grid(H, W)
        z = cv2.remap(z, gx + du, gy + dv, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    # 5. edge dropouts
    valid = z > 0
    big = np.where(valid, z, 0.0).astype(np.float32)
    small = np.where(valid, z, 1e3).astype(np.float32)
    k = np.ones((3, 3), np.uint8)
    zmax = cv2.dilate(big, k)
    zmin = cv2.erode(small, k)
    thr = 0.03 + 0.04 * z
    far_side = valid & (z - zmin > thr)
    near_side = valid & (zmax - z > thr)
    ge = _field(rng, (H, W), 0.8 * scale)
    z[(far_side & (ge < _q(cfg.edge_dropout))) | (near_side & (ge < _q(cfg.edge_dropout / 3)))] = 0.0
    # 6. axial noise (total sigma = Nguyen's sigma once quantisation is added)
    valid = z > 0
    zs = np.where(valid, z, 1.0)
    sig = axial_sigma(zs, theta, cfg).astype(np.float32)
    if cfg.quantise:
        q = quantisation_step(zs, cfg).astype(np.float32)
        sig = np.sqrt(np.maximum(sig * sig - q * q / 12.0, 0.0)).astype(np.float32)
    rho = float(np.clip(cfg.noise_correlation, 0.0, 1.0))
    n = rng.standard_normal((H, W), dtype=np.float32) * np.float32(np.sqrt(1 - rho))
    if rho > 0:
        n += _field(rng, (H, W), 1.5 * scale) * np.float32(np.sqrt(rho))
    zn = zs + sig * n
    # 7. disparity quantisation
    if cfg.quantise:
        fb = cfg.focal_ir * cfg.baseline
        disp = np.rint(fb / np.maximum(zn, 1e-3) / cfg.subpixel) * cfg.subpixel
        zn = (fb / np.maximum(disp, cfg.subpixel)).astype(np.float32)
    # 8. range
    out = np.where(valid & (zn >= cfg.z_min) & (zn <= cfg.z_max), zn, 0.0).astype(np.float32)
    return out
