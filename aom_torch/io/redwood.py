"""Redwood / Open3D ``.log`` trajectories and Redwood-style RGB-D folders.

``.log`` format (http://redwood-data.org/indoor/fileformat.html): per item, a metadata line
of three integers, then a 4x4 matrix in 4 lines. In a camera trajectory the matrix is
camera-to-world and the third integer is the frame number of the depth image, counted from 1.

Folder layout read by :class:`RedwoodSequence`::

    SEQ/color/*.jpg|*.png    8-bit colour
    SEQ/depth/*.png          uint16, metres = value / 1000, 0 = invalid
    SEQ/rgbd.match           optional "depth/<f>.png color/<f>.jpg" lines pairing the images
    SEQ/trajectory.log       optional camera-to-world poses
    SEQ/camera.yaml          optional intrinsics; else the Kinect default

Notes:
    * Without ``rgbd.match`` the sorted colour and depth files are paired by rank (their
      counts must be equal).
    * Poses are assigned by the third metadata integer (frame ``n`` -> index ``n - 1``), as the
      Redwood format defines; Open3D's reader uses the item order instead, which is the same for
      a complete trajectory in order. Frames without an item get pose None.
    * The folder has no timestamps; frame ``i`` gets ``timestamp = i / fps`` (30 Hz default).
    * Depth is not truncated (Open3D's ``create_from_redwood_format`` cuts at 4 m and
      ``create_from_color_and_depth`` at 3 m by default).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Iterator, NamedTuple, Optional

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.io._frames import IndexedFrames
from aom_torch.core.types import CameraIntrinsics, Frame
from aom_torch.io._text import atomic_write_text, parse_float, read_lines, strip_prefix
from aom_torch.io.images import read_depth, read_rgb
from aom_torch.io.intrinsics import find_intrinsics_file, load_intrinsics

__all__ = ["LogEntry", "read_log", "read_log_lines", "write_log", "RedwoodSequence", "RedwoodFrameInfo"]

_RIGID_TOL = 1e-4


class LogEntry(NamedTuple):
    """One item of a ``.log`` file: three metadata integers and a ``(4, 4)`` matrix."""

    ids: tuple[int, int, int]
    matrix: np.ndarray


def read_log(path: PathLike, check_rigid: bool = True) -> list[LogEntry]:
    """Items of a Redwood/Open3D ``.log`` file, as ``(ids, matrix)`` pairs.

    Blank lines are skipped. With ``check_rigid`` every matrix must be a rigid transform
    (orthonormal rotation with det +1, last row ``0 0 0 1``, within 1e-4).

    Raises:
        InputError: a metadata line that is not three integers, a matrix line that is not four
            finite numbers, an incomplete last item, a non-rigid matrix (file and line).
    """
    return [e for e, _ in read_log_lines(path, check_rigid)]


def read_log_lines(path: PathLike, check_rigid: bool = True) -> list[tuple[LogEntry, int]]:
    """As :func:`read_log`, each item with the line number of its metadata line."""
    lines = [(n, t.split()) for n, t in read_lines(path, "trajectory file") if t.strip()]
    out: list[tuple[LogEntry, int]] = []
    k = 0
    while k < len(lines):
        number, fields = lines[k]
        if len(fields) != 3:
            raise InputError(f"expected a metadata line of 3 integers, got {len(fields)} fields", path, number)
        try:
            ids = tuple(int(f) for f in fields)
        except ValueError:
            raise InputError(f"metadata must be 3 integers, got {' '.join(fields)!r}", path, number) from None
        if k + 4 >= len(lines):
            raise InputError(f"incomplete item: a 4x4 matrix (4 lines) must follow this metadata line, got "
                             f"{len(lines) - k - 1} lines", path, number)
        rows = []
        for r in range(4):
            rn, rf = lines[k + 1 + r]
            if len(rf) != 4:
                raise InputError(f"expected a matrix row of 4 numbers, got {len(rf)} fields", path, rn)
            rows.append([parse_float(f, "matrix value", path, rn) for f in rf])
        m = np.asarray(rows, dtype=np.float64)
        if check_rigid:
            rot = m[:3, :3]
            if (np.abs(m[3] - [0.0, 0.0, 0.0, 1.0]).max() > _RIGID_TOL
                    or np.abs(rot @ rot.T - np.eye(3)).max() > _RIGID_TOL or np.linalg.det(rot) < 0):
                raise InputError("matrix is not a rigid transform (rotation not orthonormal with det +1, or last row "
                                 "not 0 0 0 1)", path, number)
        out.append((LogEntry(ids, m), number))  # type: ignore[arg-type]
        k += 5
    return out


def write_log(path: PathLike, entries: Iterable[tuple[Iterable[int], np.ndarray]]) -> None:
    """Write a ``.log`` file (exact float round trip), atomically.

    Args:
        entries: ``(ids, matrix)`` pairs, e.g. :class:`LogEntry` items, ``ids`` three integers,
            ``matrix`` ``(4, 4)``.
    """
    parts = []
    for item in entries:
        ids, m = item[0], np.asarray(item[1], dtype=np.float64)
        ids = [int(i) for i in ids]
        if len(ids) != 3 or m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise InputError(f"a .log item needs 3 integer ids and a finite 4x4 matrix, got {ids}, {m.shape}", path)
        parts.append(" ".join(str(i) for i in ids))
        parts.extend(" ".join(repr(float(v)) for v in row) for row in m)
    atomic_write_text(path, "\n".join(parts) + ("\n" if parts else ""))


class RedwoodFrameInfo(NamedTuple):
    """What is known about a frame without reading its images."""

    index: int
    timestamp: float
    color: Path
    depth: Path
    pose: Optional[np.ndarray]  # (4, 4) camera-to-world or None
    source: Path  # file that names the pair (rgbd.match or the colour file)
    line: Optional[int]


class RedwoodSequence(IndexedFrames):
    """A Redwood-style folder as a lazy sequence of :class:`~aom_torch.core.types.Frame`.

    Args:
        path: the folder.
        depth_scale: depth PNG value per metre (Redwood: 1000).
        intrinsics_file: explicit camera file; wins over ``SEQ/camera.yaml``; else Kinect default.
        fps: frame rate used to make timestamps (``i / fps``).
        trajectory: file name of the trajectory inside ``path`` (absent file: no poses).
    """

    def __init__(self, path: PathLike, depth_scale: float = 1000.0, intrinsics_file: Optional[PathLike] = None,
                 fps: float = 30.0, trajectory: str = "trajectory.log") -> None:
        self.path = Path(path)
        if not (self.path / "color").is_dir() or not (self.path / "depth").is_dir():
            raise InputError("not a Redwood folder: expected sub-folders color/ and depth/", self.path)
        if not (isinstance(depth_scale, (int, float)) and depth_scale > 0 and np.isfinite(depth_scale)):
            raise InputError(f"depth_scale must be a finite number > 0, got {depth_scale!r}", self.path)
        if not (fps > 0 and np.isfinite(fps)):
            raise InputError(f"fps must be > 0, got {fps!r}", self.path)
        self.depth_scale = float(depth_scale)
        pairs = self._pairs()
        if not pairs:
            raise InputError("empty sequence: no colour/depth image pairs", self.path)
        poses: list[Optional[np.ndarray]] = [None] * len(pairs)
        self.trajectory_file = self.path / trajectory
        if self.trajectory_file.is_file():
            seen: dict[int, int] = {}
            for e, line in read_log_lines(self.trajectory_file):
                i = e.ids[2] - 1
                if not 0 <= i < len(pairs):
                    raise InputError(f"frame number {e.ids[2]} (third metadata value) is outside 1..{len(pairs)}",
                                     self.trajectory_file, line)
                if i in seen:
                    raise InputError(f"frame number {e.ids[2]} already has a pose (line {seen[i]})",
                                     self.trajectory_file, line)
                seen[i] = line
                poses[i] = e.matrix
        self._infos = [RedwoodFrameInfo(k, k / float(fps), c, d, poses[k], src, line)
                       for k, (c, d, src, line) in enumerate(pairs)]
        self.intrinsics_file = find_intrinsics_file(self.path, intrinsics_file)
        self._intrinsics: Optional[CameraIntrinsics] = (
            None if self.intrinsics_file is None else load_intrinsics(self.intrinsics_file))

    def _pairs(self) -> list[tuple[Path, Path, Path, Optional[int]]]:
        match = self.path / "rgbd.match"
        if match.is_file():
            out = []
            for number, text in read_lines(match, "rgbd.match"):
                fields = text.split()
                if not fields or fields[0].startswith("#"):
                    continue
                if len(fields) != 2:
                    raise InputError(f"expected 2 columns 'depth-file colour-file', got {len(fields)}", match, number)
                out.append((self.path / fields[1], self.path / fields[0], match, number))
            return out
        colors = sorted(p for p in (self.path / "color").iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
        depths = sorted(p for p in (self.path / "depth").iterdir() if p.suffix.lower() == ".png")
        if len(colors) != len(depths):
            raise InputError(f"{len(colors)} colour images but {len(depths)} depth images, and no rgbd.match "
                             "to pair them", self.path)
        return [(c, d, c, None) for c, d in zip(colors, depths)]


    def validate(self) -> None:
        """Check that every image exists, without decoding any (first problem raises InputError)."""
        for info in self._infos:
            for p in (info.color, info.depth):
                if not p.is_file():
                    raise InputError(f"image {str(p)!r} is missing", info.source, info.line)

    def _load(self, info: RedwoodFrameInfo) -> Frame:
        try:
            rgb = read_rgb(info.color)
            depth = read_depth(info.depth, self.depth_scale)
        except InputError as exc:
            raise InputError(strip_prefix(exc) + f" ({exc.source})", info.source, info.line) from None
        h, w = rgb.shape[:2]
        if depth.shape != (h, w):
            raise InputError(f"colour image {info.color.name} is {w}x{h} but depth image {info.depth.name} is "
                             f"{depth.shape[1]}x{depth.shape[0]}", info.source, info.line)
        if self._intrinsics is None:
            intr = CameraIntrinsics.kinect_default(w, h)
        elif (self._intrinsics.width, self._intrinsics.height) != (w, h):
            raise InputError(f"intrinsics in {self.intrinsics_file} are for {self._intrinsics.width}x"
                             f"{self._intrinsics.height} images but {info.color.name} is {w}x{h}",
                             info.source, info.line)
        else:
            intr = self._intrinsics
        return Frame(rgb=rgb, depth=depth, intrinsics=intr,
                     T_world_cam=None if info.pose is None else info.pose.copy(),
                     timestamp=info.timestamp, index=info.index, name=str(info.color.relative_to(self.path))
                     if info.color.is_relative_to(self.path) else str(info.color))

    def __repr__(self) -> str:
        return f"RedwoodSequence({str(self.path)!r}, frames={len(self)})"
