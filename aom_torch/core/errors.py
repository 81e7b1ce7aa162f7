"""Domain errors. Each subclasses a built-in so callers can catch it as one.

Messages say what was expected, what came, and which input it was (file, line, key).
"""

from __future__ import annotations

import os
from typing import Optional, Union

PathLike = Union[str, "os.PathLike[str]"]


def one_line(text: str) -> str:
    """``text`` with line breaks written as ``\\n`` (names from a hostile file may hold them):
    every error of ours prints as one line."""
    return text.replace("\r", "\\r").replace("\n", "\\n")


class AomError(Exception):
    """Base of all errors raised on purpose by aom_torch."""


class InputError(AomError, ValueError):
    """Bad input data: a file, a line of a file, an argument."""

    def __init__(self, message: str, source: Optional[PathLike] = None, line: Optional[int] = None):
        where = ""
        if source is not None:
            where = f"{os.fspath(source)}"
            if line is not None:
                where += f":{line}"
            where += ": "
        super().__init__(one_line(f"{where}{message}"))
        self.source = None if source is None else os.fspath(source)
        self.line = line


class ConfigError(InputError):
    """A configuration key with a bad value; the message names the key and the accepted values."""


class ModelFileError(InputError):
    """A model file (safetensors/npz + YAML) that is missing, corrupt or of another kind."""


class OutputError(AomError, OSError):
    """An output that cannot be written (full disk, read-only folder, no permission); names the path.
    What was stored before stays as it was."""

    def __init__(self, message: str, target: Optional[PathLike] = None):
        super().__init__(one_line(f"{os.fspath(target)}: {message}" if target is not None else message))
        self.target = None if target is None else os.fspath(target)
