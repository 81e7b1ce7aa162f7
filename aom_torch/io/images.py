"""Reading and writing the image files of a sequence (8-bit RGB, 16-bit depth PNG).

Every reader raises :class:`~aom_torch.core.errors.InputError` naming the file when it is
missing, unreadable, truncated, or of the wrong kind (e.g. an 8-bit depth image).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.types import sanitize_depth


def _imread(path: PathLike, flags: int) -> np.ndarray:
    p = Path(path)
    if not p.is_file():
        raise InputError("image file is missing", p)
    data = np.fromfile(str(p), dtype=np.uint8)
    img = cv2.imdecode(data, flags) if data.size else None
    if img is None:
        raise InputError("image file is unreadable (corrupt, truncated or not an image)", p)
    return img


def read_rgb(path: PathLike) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB from an 8-bit colour (or grey) image file."""
    img = _imread(path, cv2.IMREAD_UNCHANGED)
    if img.dtype != np.uint8:
        img = (img / 257).astype(np.uint8) if img.dtype == np.uint16 else img
        if img.dtype != np.uint8:
            raise InputError(f"colour image must be 8-bit, got {img.dtype}", path)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    else:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return np.ascontiguousarray(img)


def read_depth_raw(path: PathLike) -> np.ndarray:
    """``(H, W)`` uint16 raw values of a 16-bit single-channel depth image (PNG or PGM)."""
    img = _imread(path, cv2.IMREAD_UNCHANGED)
    if img.ndim != 2:
        raise InputError(f"depth image must have one channel, got {img.shape[2]}", path)
    if img.dtype != np.uint16:
        raise InputError(f"depth image must be 16-bit, got {img.dtype} "
                         "(an 8-bit depth image has lost its metric scale)", path)
    return img


def read_depth(path: PathLike, depth_scale: float = 5000.0) -> np.ndarray:
    """``(H, W)`` float32 metres = value / ``depth_scale``; 0 = invalid."""
    if not depth_scale > 0:
        raise InputError(f"depth_scale must be > 0, got {depth_scale}", path)
    raw = read_depth_raw(path)
    return sanitize_depth(raw.astype(np.float32) / np.float32(depth_scale))


def _atomic_write(path: Path, ext: str, img: np.ndarray) -> None:
    ok, buf = cv2.imencode(ext, img)
    if not ok:
        raise InputError("could not encode image", path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(buf.tobytes())
    os.replace(tmp, path)


def write_rgb(path: PathLike, rgb: np.ndarray) -> None:
    """Write ``(H, W, 3)`` uint8 RGB (PNG/JPEG by suffix), atomically."""
    p = Path(path)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise InputError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}", p)
    _atomic_write(p, p.suffix or ".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def write_depth(path: PathLike, depth: np.ndarray, depth_scale: float = 5000.0) -> None:
    """Write metres as 16-bit PNG ``round(depth * depth_scale)``; invalid and out-of-range -> 0."""
    d = sanitize_depth(depth).astype(np.float64) * depth_scale
    d = np.where(d > 65535, 0, np.rint(d)).astype(np.uint16)
    _atomic_write(Path(path), ".png", d)


def write_mask(path: PathLike, mask: np.ndarray) -> None:
    """Write a bool/uint8 mask as 8-bit PNG (255 foreground), or a uint16 label image as 16-bit."""
    m = np.asarray(mask)
    if m.dtype == bool:
        m = m.astype(np.uint8) * 255
    if m.dtype not in (np.uint8, np.uint16):
        raise InputError(f"mask must be bool, uint8 or uint16, got {m.dtype}", path)
    _atomic_write(Path(path), ".png", m)
