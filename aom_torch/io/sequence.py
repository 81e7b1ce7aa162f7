"""Open an RGB-D sequence folder of either supported layout (TUM or Redwood)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator, Protocol, Union, runtime_checkable

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.types import Frame
from aom_torch.io.redwood import RedwoodSequence
from aom_torch.io.tum import TumSequence

__all__ = ["RGBDSequence", "open_sequence", "sequence_layout"]


@runtime_checkable
class RGBDSequence(Protocol):
    """What every sequence reader offers: lazy, indexable, iterable frames."""

    path: Path

    def __len__(self) -> int: ...

    def __getitem__(self, index: int) -> Frame: ...

    def __iter__(self) -> Iterator[Frame]: ...

    @property
    def timestamps(self) -> np.ndarray: ...

    def validate(self) -> None: ...


def sequence_layout(path: PathLike) -> str:
    """``"tum"`` (``rgb.txt`` and ``depth.txt``) or ``"redwood"`` (``color/`` and ``depth/``).

    Raises:
        InputError: ``path`` is not a folder, or is neither layout.
    """
    p = Path(path)
    if not p.is_dir():
        raise InputError("sequence folder is missing or not a folder", p)
    if (p / "rgb.txt").is_file() and (p / "depth.txt").is_file():
        return "tum"
    if (p / "color").is_dir() and (p / "depth").is_dir():
        return "redwood"
    raise InputError("not a sequence folder: expected rgb.txt and depth.txt (TUM RGB-D layout) "
                     "or color/ and depth/ folders (Redwood layout)", p)


def open_sequence(path: PathLike, **kwargs: Any) -> Union[TumSequence, RedwoodSequence]:
    """The reader for the layout of ``path``; ``kwargs`` go to its constructor.

    >>> open_sequence("/nonexistent")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    aom_torch.core.errors.InputError: /nonexistent: sequence folder is missing or not a folder
    """
    layout = sequence_layout(path)
    return TumSequence(path, **kwargs) if layout == "tum" else RedwoodSequence(path, **kwargs)
