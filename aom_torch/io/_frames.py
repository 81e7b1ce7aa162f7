"""The lazy sequence protocol shared by the readers (TUM, Redwood, ROS bags).

A reader keeps one record per frame in ``self._infos`` (with a ``timestamp`` field) and reads a
frame with ``self._load(info)``; this base gives it ``len``, indexing (negative indices too),
iteration, ``timestamps`` and ``frame_info``.
"""

from __future__ import annotations

from typing import Any, Iterator

import numpy as np

from aom_torch.core.types import Frame


class IndexedFrames:
    """Mixin: the :class:`~aom_torch.io.sequence.RGBDSequence` protocol over ``_infos`` and ``_load``."""

    _infos: list

    def _load(self, info: Any) -> Frame:  # pragma: no cover - every reader defines it
        raise NotImplementedError

    def __len__(self) -> int:
        return len(self._infos)

    def __getitem__(self, index: int) -> Frame:
        if not isinstance(index, (int, np.integer)):
            raise TypeError(f"frame index must be an integer, got {type(index).__name__}")
        n = len(self._infos)
        i = int(index) + n if index < 0 else int(index)
        if not 0 <= i < n:
            raise IndexError(f"frame index {index} out of range for {n} frames")
        return self._load(self._infos[i])

    def __iter__(self) -> Iterator[Frame]:
        for info in self._infos:
            yield self._load(info)

    @property
    def timestamps(self) -> np.ndarray:
        """``(N,)`` frame timestamps."""
        return np.array([i.timestamp for i in self._infos], dtype=np.float64)

    def frame_info(self, index: int) -> Any:
        """The record of a frame (stamps, sources, pose), without reading its images."""
        return self._infos[index]
