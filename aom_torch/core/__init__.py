"""Shared checks, errors, geometry and the records that carry a frame through the pipeline."""

from aom_torch.core.errors import AomError, ConfigError, InputError, ModelFileError
from aom_torch.core.types import CameraIntrinsics, Detection, Frame

__all__ = [
    "AomError",
    "CameraIntrinsics",
    "ConfigError",
    "Detection",
    "Frame",
    "InputError",
    "ModelFileError",
]
