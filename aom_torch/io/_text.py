"""Shared helpers for the line-based text inputs (TUM lists, Redwood logs, JSON Lines)."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Iterator, Optional

from aom_torch.core.errors import InputError, PathLike


def read_lines(path: PathLike, what: str = "file") -> Iterator[tuple[int, str]]:
    """``(line_number, text)`` of every line of a UTF-8 text file (1-based, ``\\r\\n`` allowed).

    Raises:
        InputError: the file is missing or unreadable, or a line is not UTF-8.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} is missing", p)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{what} is unreadable ({exc.strerror or exc.__class__.__name__})", p) from None
    for i, raw in enumerate(data.split(b"\n"), start=1):
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise InputError("line is not valid UTF-8 text", p, i) from None
        yield i, text.rstrip("\r")


def parse_float(token: str, what: str, path: PathLike, line: int) -> float:
    """A finite float from a text token, else :class:`InputError` naming file and line."""
    try:
        v = float(token)
    except ValueError:
        raise InputError(f"{what} must be a number, got {token!r}", path, line) from None
    if not math.isfinite(v):
        raise InputError(f"{what} must be finite, got {token!r}", path, line)
    return v


def strip_prefix(exc: InputError) -> str:
    """The message of an :class:`InputError` without its ``file:line:`` prefix."""
    msg = str(exc)
    if exc.source is not None:
        prefix = exc.source + (f":{exc.line}" if exc.line is not None else "") + ": "
        if msg.startswith(prefix):
            return msg[len(prefix):]
    return msg


def atomic_write_text(path: PathLike, text: str) -> None:
    """Write a text file through a temporary file, so no half-written file is left behind."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, p)


def png_header(path: PathLike) -> Optional[tuple[int, int, int, int]]:
    """``(width, height, bit_depth, colour_type)`` from a PNG's IHDR, or None if not a PNG.

    Reads 33 bytes; decodes nothing.
    """
    with open(path, "rb") as f:
        head = f.read(33)
    if len(head) < 33 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    w = int.from_bytes(head[16:20], "big")
    h = int.from_bytes(head[20:24], "big")
    return w, h, head[24], head[25]
