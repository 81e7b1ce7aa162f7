"""Depth encodings of public RGB-D datasets (NYU Depth v2, SUN RGB-D) -> metres.

Both decoders follow Open3D's ``RGBDImage.create_from_nyu_format`` /
``create_from_sun_format`` (``cpp/open3d/geometry/RGBDImageFactory.cpp``):

* **NYU**: the 16-bit PGM holds raw Kinect disparity with its two bytes swapped; after the
  swap, ``metres = 351.3 / (1092.5 - v)``, and a value <= 0 (e.g. the Kinect "no reading"
  2047) is invalid. Values beyond ``max_depth`` (default 7 m, Open3D's ``depth_trunc`` for
  NYU) are invalid.
* **SUN**: ``metres = (((v >> 3) | (v << 13)) & 0xFFFF) / 1000`` (a 16-bit rotation right by
  3), and values beyond ``max_depth`` (default 7 m, as Open3D) are invalid.

Notes:
    Open3D stores the NYU depth as whole millimetres (``floor(m * 1000 + 0.5)`` in uint16)
    before dividing by 1000; here the depth is kept at full precision, so the two differ by up
    to 0.5 mm. Open3D's uint16 cast also wraps for depths above 65.535 m (``v`` close to
    1092); those pixels are invalid here by the ``max_depth`` cut. Open3D's converters modify
    the depth ``Image`` passed to them in place; these functions never modify their input.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.types import CameraIntrinsics, Frame
from aom_torch.io.images import read_depth_raw, read_rgb

__all__ = ["decode_nyu_depth", "decode_sun_depth", "load_nyu_frame", "load_sun_frame",
           "NYU_MAX_DEPTH", "SUN_MAX_DEPTH"]

#: Default truncation (metres) of NYU depth, as Open3D's ``create_from_nyu_format``.
NYU_MAX_DEPTH = 7.0
#: Default truncation (metres) of SUN depth, as Open3D's ``create_from_sun_format``.
SUN_MAX_DEPTH = 7.0


def _check_raw(raw: np.ndarray, name: str) -> np.ndarray:
    raw = np.asarray(raw)
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise InputError(f"{name} depth must be a (H, W) uint16 array, got {raw.shape} {raw.dtype}")
    return raw


def _truncate(d: np.ndarray, max_depth: Optional[float]) -> np.ndarray:
    if max_depth is not None:
        d[d > max_depth] = 0.0
    return d


def decode_nyu_depth(raw: np.ndarray, max_depth: Optional[float] = NYU_MAX_DEPTH) -> np.ndarray:
    """Metres from NYU Depth v2 raw depth.

    Args:
        raw: ``(H, W)`` uint16 as read from the PGM by its header (big-endian), e.g. by
            :func:`~aom_torch.io.images.read_depth_raw`.
        max_depth: larger depths become 0 (invalid); None keeps all.
    Returns:
        ``(H, W)`` float32 metres, 0 = invalid.

    >>> decode_nyu_depth(np.array([[0xFF07, 0x0004]], dtype=np.uint16))  # 2047 invalid; 1024 -> 5.13 m
    array([[0.      , 5.128467]], dtype=float32)
    """
    v = _check_raw(raw, "NYU").byteswap().astype(np.float64)
    with np.errstate(divide="ignore"):
        d = 351.3 / (1092.5 - v)
    d[~(d > 0)] = 0.0
    return _truncate(d, max_depth).astype(np.float32)


def decode_sun_depth(raw: np.ndarray, max_depth: Optional[float] = SUN_MAX_DEPTH) -> np.ndarray:
    """Metres from SUN RGB-D depth (16-bit value rotated right by 3 bits, millimetres).

    Args:
        raw: ``(H, W)`` uint16 PNG values.
        max_depth: larger depths become 0 (invalid); None keeps all.
    Returns:
        ``(H, W)`` float32 metres, 0 = invalid.

    >>> decode_sun_depth(np.array([[8 * 1500]], dtype=np.uint16))
    array([[1.5]], dtype=float32)
    """
    v = _check_raw(raw, "SUN")
    mm = ((v >> np.uint16(3)) | (v << np.uint16(13))).astype(np.float64)  # uint16 wraps: & 0xFFFF
    return _truncate(mm / 1000.0, max_depth).astype(np.float32)


def _frame(color_path: PathLike, depth: np.ndarray, intrinsics: Optional[CameraIntrinsics]) -> Frame:
    rgb = read_rgb(color_path)
    h, w = rgb.shape[:2]
    if depth.shape != (h, w):
        raise InputError(f"colour image is {w}x{h} but the depth image is {depth.shape[1]}x{depth.shape[0]}",
                         color_path)
    intr = CameraIntrinsics.kinect_default(w, h) if intrinsics is None else intrinsics
    return Frame(rgb=rgb, depth=depth, intrinsics=intr, T_world_cam=np.eye(4), timestamp=0.0, index=0,
                 name=str(color_path))


def load_nyu_frame(color_path: PathLike, depth_path: PathLike, intrinsics: Optional[CameraIntrinsics] = None,
                   max_depth: Optional[float] = NYU_MAX_DEPTH) -> Frame:
    """A NYU Depth v2 frame (colour PPM/PNG/JPEG, raw depth PGM): Kinect default camera, identity pose."""
    return _frame(color_path, decode_nyu_depth(read_depth_raw(depth_path), max_depth), intrinsics)


def load_sun_frame(color_path: PathLike, depth_path: PathLike, intrinsics: Optional[CameraIntrinsics] = None,
                   max_depth: Optional[float] = SUN_MAX_DEPTH) -> Frame:
    """A SUN RGB-D frame (colour JPEG, depth PNG): Kinect default camera, identity pose."""
    return _frame(color_path, decode_sun_depth(read_depth_raw(depth_path), max_depth), intrinsics)
