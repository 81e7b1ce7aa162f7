"""Records that carry one frame through the pipeline: intrinsics, frame, detection.

Images are kept as numpy arrays as they come off disk (``rgb`` ``(H, W, 3)`` uint8, ``depth``
``(H, W)`` float32 metres, 0 = invalid); :meth:`Frame.to_tensors` gives the tensor layout of
DESIGN.md (``(1, 3, H, W)`` float32 in [0, 1] and ``(1, 1, H, W)`` metres).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from aom_torch.core.classes import canonical_class
from aom_torch.core.errors import InputError


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels, with the image size they belong to."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        vals = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(v) for v in vals) or self.fx <= 0 or self.fy <= 0:
            raise InputError(f"intrinsics need finite fx, fy > 0; got fx={self.fx}, fy={self.fy}, cx={self.cx}, cy={self.cy}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise InputError(f"intrinsics need a positive image size; got {self.width}x{self.height}")

    @classmethod
    def kinect_default(cls, width: int = 640, height: int = 480) -> "CameraIntrinsics":
        """The Kinect default of DESIGN.md (fx=fy=525, cx=319.5, cy=239.5), scaled to the size."""
        base = cls(525.0, 525.0, 319.5, 239.5, 640, 480)
        return base if (width, height) == (640, 480) else base.scaled(width, height)

    @property
    def K(self) -> np.ndarray:
        """``(3, 3)`` intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def scaled(self, width: int, height: int) -> "CameraIntrinsics":
        """The same camera at another resolution (pixel-centre convention kept)."""
        sx, sy = width / self.width, height / self.height
        return CameraIntrinsics(self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5,
                                (self.cy + 0.5) * sy - 0.5, int(width), int(height))


@dataclass(frozen=True)
class Detection:
    """A class-level 2D detection: half-open integer pixel box ``[x0, y0, x1, y1]``."""

    class_name: str
    box: tuple[int, int, int, int]
    score: float = 1.0
    timestamp: float = float("nan")

    @property
    def width(self) -> int:
        return self.box[2] - self.box[0]

    @property
    def height(self) -> int:
        return self.box[3] - self.box[1]


def clamp_box(box: Sequence[float], width: int, height: int, source: Optional[str] = None,
              line: Optional[int] = None) -> tuple[int, int, int, int]:
    """Integer half-open box: floor(x0), floor(y0), ceil(x1), ceil(y1), clamped to the image.

    Raises :class:`InputError` if a value is not finite or the box is empty after clamping.
    """
    if len(box) != 4:
        raise InputError(f"box must have 4 values [x0, y0, x1, y1], got {len(box)}", source, line)
    try:
        vals = [float(v) for v in box]
    except (TypeError, ValueError):
        raise InputError(f"box values must be numbers, got {list(box)!r}", source, line) from None
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"box values must be finite, got {vals}", source, line)
    x0 = max(0, min(width, math.floor(vals[0])))
    y0 = max(0, min(height, math.floor(vals[1])))
    x1 = max(0, min(width, math.ceil(vals[2])))
    y1 = max(0, min(height, math.ceil(vals[3])))
    if x1 <= x0 or y1 <= y0:
        raise InputError(
            f"box {vals} is empty after clamping to the {width}x{height} image", source, line)
    return (x0, y0, x1, y1)


def make_detection(class_name: str, box: Sequence[float], score: float, width: int, height: int,
                   timestamp: float = float("nan"), source: Optional[str] = None,
                   line: Optional[int] = None) -> Detection:
    """Validated :class:`Detection` (canonical class, clamped box, score in [0, 1])."""
    cls = canonical_class(class_name, source=source, line=line)
    try:
        score = float(score)
    except (TypeError, ValueError):
        raise InputError(f"score must be a number, got {score!r}", source, line) from None
    if not (0.0 <= score <= 1.0):
        raise InputError(f"score must lie in [0, 1], got {score}", source, line)
    return Detection(cls, clamp_box(box, width, height, source, line), score, float(timestamp))


@dataclass
class Frame:
    """One RGB-D frame with its camera and pose.

    Attributes:
        rgb: ``(H, W, 3)`` uint8.
        depth: ``(H, W)`` float32 metres, 0 = invalid (never NaN or negative).
        intrinsics: camera of this frame; its size equals the images'.
        T_world_cam: ``(4, 4)`` camera-to-world, or None when the source has no pose.
        timestamp: seconds.
        index: position in its sequence.
    """

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    T_world_cam: Optional[np.ndarray]
    timestamp: float
    index: int = 0
    name: str = ""
    detections: list[Detection] = field(default_factory=list)

    def __post_init__(self) -> None:
        src = self.name or f"frame {self.index}"
        if self.rgb.ndim != 3 or self.rgb.shape[2] != 3 or self.rgb.dtype != np.uint8:
            raise InputError(f"rgb must be (H, W, 3) uint8, got {self.rgb.shape} {self.rgb.dtype}", src)
        if self.depth.ndim != 2:
            raise InputError(f"depth must be (H, W), got {self.depth.shape}", src)
        if self.depth.shape != self.rgb.shape[:2]:
            raise InputError(f"rgb is {self.rgb.shape[1]}x{self.rgb.shape[0]} but depth is "
                             f"{self.depth.shape[1]}x{self.depth.shape[0]}", src)
        if (self.intrinsics.width, self.intrinsics.height) != (self.rgb.shape[1], self.rgb.shape[0]):
            raise InputError(f"intrinsics are for {self.intrinsics.width}x{self.intrinsics.height} but the "
                             f"images are {self.rgb.shape[1]}x{self.rgb.shape[0]}", src)
        self.depth = sanitize_depth(self.depth)
        if self.T_world_cam is not None:
            t = np.asarray(self.T_world_cam, dtype=np.float64)
            if t.shape != (4, 4) or not np.all(np.isfinite(t)):
                raise InputError("T_world_cam must be a finite 4x4 matrix", src)
            self.T_world_cam = t

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    def to_tensors(self, device: str = "cpu"):
        """``rgb (1, 3, H, W)`` float32 in [0, 1] and ``depth (1, 1, H, W)`` float32 metres."""
        import torch

        rgb = torch.from_numpy(np.ascontiguousarray(self.rgb)).to(device).permute(2, 0, 1)[None].float() / 255.0
        depth = torch.from_numpy(np.ascontiguousarray(self.depth)).to(device)[None, None]
        return rgb, depth


def sanitize_depth(depth: np.ndarray) -> np.ndarray:
    """float32 metres with NaN, inf and negative values turned into 0 (invalid)."""
    d = np.asarray(depth, dtype=np.float32)
    bad = ~np.isfinite(d) | (d < 0)
    if bad.any():
        d = d.copy()
        d[bad] = 0.0
    return d
