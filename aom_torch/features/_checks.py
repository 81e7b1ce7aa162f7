"""Input checks and the dtype policy shared by the feature ops.

One policy for every op of :mod:`aom_torch.features`: float32 stays float32, float64 stays
float64, uint8 is scaled to float32 in [0, 1], float16/bfloat16 are promoted to float32, any other
dtype is refused. Messages say what was expected, what came and which argument it was.
"""

from __future__ import annotations

from typing import Sequence, Union

import numpy as np
import torch

from aom_torch.core.errors import InputError

ImageLike = Union[np.ndarray, torch.Tensor]
BoxesLike = Union[np.ndarray, torch.Tensor, Sequence[Sequence[float]]]


def float_dtype(dtype: torch.dtype) -> torch.dtype:
    """The working float dtype for an input dtype (float64 stays float64, else float32)."""
    return torch.float64 if dtype == torch.float64 else torch.float32


def check_shape(x: torch.Tensor, spec: str, name: str) -> None:
    """Check ``x`` against a shape spec such as ``"B,3,H,W"`` or ``"N,D"`` (numbers are exact).

    >>> check_shape(torch.zeros(2, 3, 4, 5), "B,3,H,W", "image")
    >>> check_shape(torch.zeros(2, 4), "B,3,H,W", "image")
    Traceback (most recent call last):
    ...
    aom_torch.core.errors.InputError: image: expected shape (B, 3, H, W), got (2, 4)
    """
    dims = [d.strip() for d in spec.split(",")]
    ok = x.dim() == len(dims) and all(not d.isdigit() or int(d) == s for d, s in zip(dims, x.shape))
    if not ok:
        raise InputError(f"{name}: expected shape ({', '.join(dims)}), got {tuple(x.shape)}")


def _fast_planes() -> bool:
    """Whether a uint8 array becomes float planes by the compiled kernel (numba, eager mode)."""
    from aom_torch.features import _fast

    return _fast.AVAILABLE and not torch.jit.is_tracing() and not torch.compiler.is_compiling()


def as_image(image: ImageLike, name: str = "image", device: Union[str, torch.device, None] = None) -> torch.Tensor:
    """One RGB image as a ``(1, 3, H, W)`` float tensor in [0, 1].

    Accepts a numpy ``(H, W, 3)`` array (as images come off disk) or a tensor ``(3, H, W)`` /
    ``(1, 3, H, W)``; uint8 is divided by 255, float must already lie in [0, 1].

    Raises:
        InputError: grayscale or RGBA images, other layouts, float values outside [0, 1], other dtypes.
    """
    if isinstance(image, np.ndarray):
        if image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (1, 4)):
            _channel_error(name, 1 if image.ndim == 2 else image.shape[2], "(H, W, 3)")
        if image.ndim != 3 or image.shape[2] != 3:
            raise InputError(f"{name}: expected an RGB array of shape (H, W, 3), got {image.shape}")
        if image.dtype not in (np.uint8, np.float32, np.float64, np.float16):
            raise InputError(f"{name}: expected uint8 or float pixels, got dtype {image.dtype}")
        if image.dtype == np.uint8 and (device is None or torch.device(device).type == "cpu") and _fast_planes():
            from aom_torch.features import _fast

            return _fast.image_from_uint8(image)
        t = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)[None]
    elif isinstance(image, torch.Tensor):
        t = image
        if t.dim() == 3:
            t = t[None]
        if t.dim() != 4:
            raise InputError(f"{name}: expected a tensor (3, H, W) or (1, 3, H, W), got {tuple(image.shape)}")
        if t.shape[1] in (1, 4):
            _channel_error(name, int(t.shape[1]), "(1, 3, H, W)")
        if t.shape[1] != 3:
            raise InputError(f"{name}: expected 3 channels at dim 1 ((1, 3, H, W)), got {tuple(image.shape)}")
        if t.shape[0] != 1:
            raise InputError(f"{name}: one image per call (its boxes are batched), got a batch of {t.shape[0]}")
    else:
        raise InputError(f"{name}: expected a numpy array or a torch tensor, got {type(image).__name__}")
    if device is not None:
        t = t.to(device)
    if t.dtype == torch.uint8:
        # contiguous (B, C, H, W): an (H, W, 3) array arrives as a permuted view, and every later
        # pass over a strided image is slower (the pixel grid's pooling about 4x)
        return t.to(torch.float32, memory_format=torch.contiguous_format) / 255.0
    if not t.dtype.is_floating_point:
        raise InputError(f"{name}: expected uint8 or float pixels, got dtype {t.dtype}")
    t = t.to(float_dtype(t.dtype), memory_format=torch.contiguous_format)
    if t.numel():
        lo, hi = float(t.min()), float(t.max())
        if not (lo >= -1e-6 and hi <= 1.0 + 1e-6):
            raise InputError(f"{name}: float pixels must lie in [0, 1], got values in [{lo:g}, {hi:g}]"
                             + ("; divide by 255 or pass uint8" if hi > 1.0 else ""))
    return t


def _channel_error(name: str, channels: int, want: str) -> None:
    kind = {1: "grayscale", 4: "RGBA"}.get(channels, f"{channels}-channel")
    hint = ("replicate the channel to RGB if that is what you mean" if channels == 1
            else "drop the alpha channel (image[..., :3])")
    raise InputError(f"{name}: expected an RGB image {want}, got a {kind} image; {hint}")


def as_boxes(boxes: BoxesLike, width: int, height: int, name: str = "boxes",
             device: Union[str, torch.device, None] = None) -> torch.Tensor:
    """Pixel boxes ``[x0, y0, x1, y1]`` as a ``(D, 4)`` float tensor, clamped to the image.

    As DESIGN.md: floor(x0), floor(y0), ceil(x1), ceil(y1), half-open, clamped to the image.
    ``D = 0`` is allowed (a frame without detections).

    Raises:
        InputError: not ``(D, 4)``, non-finite values, or a box empty after clamping (out of the
        image or of zero area); the message names the box.

    >>> as_boxes([[10.2, 5, 20.5, 30]], 640, 480).tolist()
    [[10.0, 5.0, 21.0, 30.0]]
    """
    if isinstance(boxes, torch.Tensor):
        b = boxes.detach().to("cpu", torch.float64)
    else:
        try:
            b = torch.as_tensor(np.asarray(boxes, dtype=np.float64))
        except (TypeError, ValueError):
            raise InputError(f"{name}: expected numbers [[x0, y0, x1, y1], ...]") from None
    if b.numel() == 0:
        b = b.reshape(0, 4)
    if b.dim() == 1 and b.shape[0] == 4:
        b = b[None]
    if b.dim() != 2 or b.shape[1] != 4:
        raise InputError(f"{name}: expected shape (D, 4) [x0, y0, x1, y1], got {tuple(b.shape)}")
    if not torch.isfinite(b).all():
        bad = int((~torch.isfinite(b)).any(1).nonzero()[0, 0])
        raise InputError(f"{name}[{bad}]: box values must be finite, got {b[bad].tolist()}")
    lo = torch.stack([torch.floor(b[:, 0]).clamp(0, width), torch.floor(b[:, 1]).clamp(0, height)], 1)
    hi = torch.stack([torch.ceil(b[:, 2]).clamp(0, width), torch.ceil(b[:, 3]).clamp(0, height)], 1)
    empty = (hi <= lo).any(1)
    if empty.any():
        i = int(empty.nonzero()[0, 0])
        raise InputError(f"{name}[{i}]: box {b[i].tolist()} is empty after clamping to the "
                         f"{width}x{height} image")
    out = torch.cat([lo, hi], 1).to(torch.float32)
    return out if device is None else out.to(device)
