"""RGB camera model: linear radiance from the renderer to an 8-bit Kinect-like colour frame.

Stages:
    1. auto-exposure on the frame's log-average luminance (``key``), times a slow exposure drift
       (a smooth function of time, so consecutive frames differ a little, as with a real
       auto-exposure loop), and a per-sequence white-balance error;
    2. vignetting ``(1 + k r^2)^-2`` (r normalised to the half diagonal);
    3. optical blur (Gaussian, ``blur_px`` at 640 px width, at least 3/4 of it at smaller sizes) and
       motion blur: a line kernel along the
       image motion of the camera's rotation during the exposure (``exposure_s``);
    4. Bayer RGGB mosaic; shot and read noise on the mosaic, ``sigma^2 = shot * x + read^2``
       (linear, full scale 1);
    5. tone curve ``1 - exp(-x)`` (soft highlight roll-off) and sRGB encoding, 8-bit quantisation;
    6. bilinear demosaicing (OpenCV), which gives the zipper and colour fringes of cheap sensors;
    7. optional JPEG round trip (``jpeg_quality``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["RgbSensorConfig", "rgb_sensor", "tone_map", "motion_kernel"]


@dataclass(frozen=True)
class RgbSensorConfig:
    """Parameters of the colour camera model."""

    enabled: bool = True
    """Apply noise, blur, vignetting and demosaicing (False: exposure and tone curve only)."""
    key: float = 0.22
    """Target log-average linear luminance after exposure."""
    exposure_drift: float = 0.08
    """Amplitude (log units) of the slow exposure drift."""
    white_balance: float = 0.03
    """Standard deviation of the per-sequence white balance gains."""
    vignetting: float = 0.22
    """k of the vignetting falloff (corners about 1/(1+k)^2)."""
    blur_px: float = 0.7
    """Optical blur sigma at 640 px width."""
    shot: float = 0.004
    """Shot-noise variance per unit signal."""
    read: float = 0.004
    """Read-noise standard deviation."""
    bayer: bool = True
    """Mosaic and demosaic (colour fringes)."""
    jpeg_quality: int = 0
    """JPEG quality of a compression round trip, 0 = none."""
    exposure_s: float = 0.01
    """Exposure time for motion blur, seconds (0 = no motion blur)."""


def tone_map(x: np.ndarray) -> np.ndarray:
    """Linear exposure-scaled radiance to sRGB in [0, 1] (soft shoulder then sRGB curve)."""
    y = 1.0 - np.exp(-np.maximum(x, 0.0))
    return np.where(y <= 0.0031308, 12.92 * y, 1.055 * np.power(np.maximum(y, 1e-8), 1 / 2.4) - 0.055).astype(np.float32)


def _vignette(h: int, w: int, k: float) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
    return (1.0 / (1.0 + k * r2) ** 2).astype(np.float32)


_VIG_CACHE: dict = {}


def motion_kernel(du: float, dv: float) -> np.ndarray | None:
    """Normalised line kernel for an image motion of ``(du, dv)`` pixels during the exposure, or None."""
    length = float(np.hypot(du, dv))
    if length < 1.0:
        return None
    n = int(np.ceil(length)) | 1
    k = np.zeros((n, n), np.float32)
    c = (n - 1) / 2
    steps = max(2, int(np.ceil(length * 2)))
    for s in np.linspace(-0.5, 0.5, steps):
        x, y = c + s * du, c + s * dv
        k[int(round(y)), int(round(x))] += 1.0
    return k / k.sum()


def rgb_sensor(linear: np.ndarray, rng: np.random.Generator, cfg: RgbSensorConfig = RgbSensorConfig(),
               t: float = 0.0, wb_gains: np.ndarray | None = None, drift_phase: float = 0.0,
               motion_px: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """8-bit RGB frame from a linear radiance image.

    Args:
        linear: ``(H, W, 3)`` float32 linear radiance.
        rng: generator for this frame's noise.
        t: time (seconds) for the exposure drift.
        wb_gains: ``(3,)`` per-sequence white balance gains (default 1).
        drift_phase: per-sequence phase of the exposure drift.
        motion_px: image motion ``(du, dv)`` in pixels per second (camera rotation), for motion blur.
    Returns:
        ``(H, W, 3)`` uint8.
    """
    H, W = linear.shape[:2]
    lum = 0.2126 * linear[..., 0] + 0.7152 * linear[..., 1] + 0.0722 * linear[..., 2]
    sub = lum[::4, ::4]
    logavg = float(np.exp(np.mean(np.log(np.maximum(sub, 1e-4)))))
    drift = cfg.exposure_drift * (np.sin(0.7 * t + drift_phase) + 0.5 * np.sin(1.9 * t + 2.1 * drift_phase))
    expo = np.float32(cfg.key / max(logavg, 1e-4) * np.exp(drift))
    gains = np.ones(3, np.float32) if wb_gains is None else np.asarray(wb_gains, np.float32)
    img = linear * (expo * gains)[None, None, :]
    if not cfg.enabled:
        return np.clip(np.rint(tone_map(img) * 255), 0, 255).astype(np.uint8)
    key = (H, W, cfg.vignetting)
    if key not in _VIG_CACHE:
        _VIG_CACHE.clear()
        _VIG_CACHE[key] = _vignette(H, W, cfg.vignetting)
    img *= _VIG_CACHE[key][..., None]
    # smaller images are like downsampled Kinect frames: their pixels integrate more, blur less
    s = cfg.blur_px * max(W / 640.0, 0.75)
    if s > 0.2:
        img = cv2.GaussianBlur(img, (0, 0), s)
    if cfg.exposure_s > 0:
        k = motion_kernel(motion_px[0] * cfg.exposure_s, motion_px[1] * cfg.exposure_s)
        if k is not None:
            img = cv2.filter2D(img, -1, k, borderType=cv2.BORDER_REFLECT)
    if cfg.bayer:
        mos = np.empty((H, W), np.float32)
        mos[0::2, 0::2] = img[0::2, 0::2, 0]
        mos[0::2, 1::2] = img[0::2, 1::2, 1]
        mos[1::2, 0::2] = img[1::2, 0::2, 1]
        mos[1::2, 1::2] = img[1::2, 1::2, 2]
        sig = np.sqrt(cfg.shot * np.clip(mos, 0, 4) + cfg.read ** 2).astype(np.float32)
        mos += sig * rng.standard_normal((H, W), dtype=np.float32)
        m8 = np.clip(np.rint(tone_map(mos) * 255), 0, 255).astype(np.uint8)
        # OpenCV names Bayer patterns from the second row and column: an RGGB mosaic is "BG"
        out = cv2.cvtColor(m8, cv2.COLOR_BayerBG2RGB) if H >= 2 and W >= 2 else np.repeat(m8[..., None], 3, 2)
    else:
        sig = np.sqrt(cfg.shot * np.clip(img, 0, 4) + cfg.read ** 2).astype(np.float32)
        img = img + sig * rng.standard_normal(img.shape, dtype=np.float32)
        out = np.clip(np.rint(tone_map(img) * 255), 0, 255).astype(np.uint8)
    if cfg.jpeg_quality > 0:
        ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(cfg.jpeg_quality)])
        out = np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
    return out
