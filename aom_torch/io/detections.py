"""Detections files (JSON Lines) and their assignment to frames.

One detection per line (DESIGN.md)::

    {"timestamp": 1305031102.175304, "class": "chair", "box": [x0, y0, x1, y1], "score": 0.91}

Each line is validated with :func:`~aom_torch.core.types.make_detection` against the image
size: class canonicalised (COCO aliases accepted), box clamped to the image (floor/ceil), score
in [0, 1]. Blank lines are ignored; other keys on a line are ignored. Any problem is an
:class:`~aom_torch.core.errors.InputError` naming file and line.

Notes:
    :class:`DetectionIndex` gives each detection to the frame with the nearest timestamp, if
    that is within ``max_dt`` (0.02 s, inclusive). Detections that match no frame are kept in
    :attr:`DetectionIndex.unmatched` and reported in one warning; they are not an error,
    because a detections file is often made for a longer recording than the one mapped.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Iterable, Optional, Sequence

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.types import Detection, make_detection
from aom_torch.io._text import atomic_write_text, read_lines

__all__ = ["read_detections", "write_detections", "DetectionIndex", "DETECTION_KEYS"]

#: Keys every detection line must have.
DETECTION_KEYS = ("timestamp", "class", "box", "score")


def _is_number(v: object) -> bool:
    """A JSON number that fits a float (bools and huge integers are not)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        float(v)
    except OverflowError:
        return False
    return True


def _parse_line(text: str, width: int, height: int, path: PathLike, line: int) -> Detection:
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg} at column {exc.colno})", path, line) from None
    except RecursionError:
        raise InputError("not valid JSON (nested too deeply)", path, line) from None
    if not isinstance(obj, dict):
        raise InputError(f"expected a JSON object with keys {', '.join(DETECTION_KEYS)}, got {type(obj).__name__}",
                         path, line)
    missing = [k for k in DETECTION_KEYS if k not in obj]
    if missing:
        raise InputError(f"missing key(s) {', '.join(repr(k) for k in missing)}", path, line)
    t = obj["timestamp"]
    if not _is_number(t) or not math.isfinite(float(t)):
        raise InputError(f"'timestamp' must be a finite number, got {t!r}", path, line)
    box = obj["box"]
    if not isinstance(box, list) or not all(_is_number(v) for v in box):
        raise InputError(f"'box' must be a list of 4 numbers [x0, y0, x1, y1], got {box!r}", path, line)
    score = obj["score"]
    if not _is_number(score):
        raise InputError(f"'score' must be a number, got {score!r}", path, line)
    return make_detection(obj["class"], box, score, width, height, timestamp=float(t),
                          source=str(path), line=line)


def read_detections(path: PathLike, width: int, height: int) -> list[Detection]:
    """All detections of a JSON Lines file, validated for a ``width`` x ``height`` image.

    Raises:
        InputError: missing file, bad JSON, missing key, unknown class, bad score, box not
            finite or empty after clamping (file and line in the message).
    """
    out = []
    for number, text in read_lines(path, "detections file"):
        if text.strip():
            out.append(_parse_line(text, width, height, path, number))
    return out


def write_detections(path: PathLike, detections: Iterable[Detection]) -> None:
    """Write detections as JSON Lines (atomically); :func:`read_detections` reads them back."""
    lines = []
    for d in detections:
        if not math.isfinite(d.timestamp):
            raise InputError(f"detection {d.class_name} {list(d.box)} has no timestamp", path)
        lines.append(json.dumps({"timestamp": float(d.timestamp), "class": d.class_name,
                                 "box": [int(v) for v in d.box], "score": float(d.score)}))
    atomic_write_text(path, "".join(line + "\n" for line in lines))


class DetectionIndex:
    """Detections grouped by the frame they belong to (nearest frame timestamp within ``max_dt``).

    Args:
        detections: the detections (each with a finite ``timestamp``).
        frame_timestamps: ``(N,)`` frame stamps, sorted increasing (e.g. ``seq.timestamps``).
        max_dt: largest detection-frame stamp difference, seconds (inclusive).
        source: name of the detections file, for the warning.
    """

    def __init__(self, detections: Iterable[Detection], frame_timestamps: Sequence[float], max_dt: float = 0.02,
                 source: Optional[PathLike] = None) -> None:
        ts = np.asarray(frame_timestamps, dtype=np.float64).reshape(-1)
        if ts.size > 1 and not np.all(np.diff(ts) > 0):
            raise InputError("frame timestamps must be strictly increasing", source)
        self.frame_timestamps = ts
        self.max_dt = float(max_dt)
        self._by_frame: list[list[Detection]] = [[] for _ in range(ts.size)]
        self.unmatched: list[Detection] = []
        for d in detections:
            i = self._nearest(d.timestamp)
            if i is None:
                self.unmatched.append(d)
            else:
                self._by_frame[i].append(d)
        if self.unmatched:
            where = f"{Path(source)}: " if source is not None else ""
            warnings.warn(f"{where}{len(self.unmatched)} detection(s) match no frame within {self.max_dt} s "
                          "and are ignored", stacklevel=2)

    @classmethod
    def from_file(cls, path: PathLike, frame_timestamps: Sequence[float], width: int, height: int,
                  max_dt: float = 0.02) -> "DetectionIndex":
        """Read a JSON Lines file (:func:`read_detections`) and index it."""
        return cls(read_detections(path, width, height), frame_timestamps, max_dt, source=path)

    def _nearest(self, t: float) -> Optional[int]:
        ts = self.frame_timestamps
        if ts.size == 0 or not math.isfinite(t):
            return None
        j = int(np.searchsorted(ts, t))
        best = None
        for k in (j - 1, j):  # the earlier frame wins a tie
            if 0 <= k < ts.size and abs(ts[k] - t) <= self.max_dt and (best is None or abs(ts[k] - t) < abs(ts[best] - t)):
                best = k
        return best

    def for_timestamp(self, t: float) -> list[Detection]:
        """Detections of the frame nearest to ``t`` (within ``max_dt``); [] if there is none."""
        i = self._nearest(float(t))
        return [] if i is None else list(self._by_frame[i])

    def for_frame(self, index: int) -> list[Detection]:
        """Detections of frame ``index``."""
        return list(self._by_frame[index])

    @property
    def num_matched(self) -> int:
        return sum(len(b) for b in self._by_frame)

    @property
    def num_unmatched(self) -> int:
        return len(self.unmatched)

    def __len__(self) -> int:
        """Number of frames indexed."""
        return len(self._by_frame)
