"""TUM RGB-D sequence folders: ``rgb.txt``, ``depth.txt``, ``groundtruth.txt``, images.

Layout (DESIGN.md, "File formats (inputs)")::

    SEQ/rgb.txt, SEQ/depth.txt   "timestamp filename" lines, '#' comments
    SEQ/groundtruth.txt          "timestamp tx ty tz qx qy qz qw", camera-to-world (optional)
    SEQ/rgb/<t>.png              8-bit RGB
    SEQ/depth/<t>.png            16-bit, metres = value / depth_scale (5000), 0 = invalid
    SEQ/camera.yaml              optional intrinsics (see :mod:`aom_torch.io.intrinsics`)

Stages:
    1. parse the three text files (construction; images are not touched);
    2. associate RGB and depth stamps as TUM's ``associate.py`` does (:func:`associate`);
    3. give each frame a pose interpolated between the bracketing ground-truth poses
       (linear translation, slerp rotation; :func:`~aom_torch.core.geometry.interpolate_pose`);
    4. read and decode a frame's two images only when that frame is asked for.

Notes:
    * Fields may be separated by spaces, tabs or commas (as ``associate.py`` accepts); a line
      whose first non-blank character is ``#`` is a comment; blank lines are skipped.
    * Timestamps in each file must be strictly increasing (the TUM files are); a repeated or
      decreasing stamp is an error, not a silent re-sort.
    * Pose of a frame at time ``t``: interpolated when ``t`` lies between two ground-truth
      stamps at most ``max_pose_gap`` apart, or within ``max_dt`` of one of them; the first /
      last pose when ``t`` lies outside the ground-truth span by at most ``max_dt``; otherwise
      None (outside the span, or inside a tracking gap longer than ``max_pose_gap``). With
      ``require_poses=True`` a frame without a pose (or a missing ``groundtruth.txt``) is an error.
    * The frame timestamp is the RGB timestamp (detections refer to ``rgb.txt`` stamps).
    * Intrinsics: an explicit ``intrinsics_file`` wins over ``SEQ/camera.yaml``; without
      either, each frame gets the Kinect default scaled to its image size. A file made for
      another image size is an error when the frame is read (or in :meth:`TumSequence.validate`).
    * Image errors name the list file and line that lists the image (``rgb.txt:12: ...``).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Iterator, NamedTuple, Optional, Sequence

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.io._frames import IndexedFrames
from aom_torch.core.geometry import interpolate_pose, pose_from_tum
from aom_torch.core.types import CameraIntrinsics, Frame
from aom_torch.io._text import parse_float, png_header, read_lines, strip_prefix
from aom_torch.io.images import read_depth, read_rgb
from aom_torch.io.intrinsics import find_intrinsics_file, load_intrinsics

__all__ = [
    "ListEntry",
    "PoseTrack",
    "TumFrameInfo",
    "TumSequence",
    "associate",
    "read_file_list",
    "read_groundtruth",
]


class ListEntry(NamedTuple):
    """One data line of ``rgb.txt`` / ``depth.txt``."""

    timestamp: float
    filename: str
    line: int


class PoseTrack(NamedTuple):
    """Ground-truth poses: ``timestamps (N,)``, TUM values ``poses (N, 7)``, source ``lines (N,)``."""

    timestamps: np.ndarray
    poses: np.ndarray
    lines: np.ndarray


class TumFrameInfo(NamedTuple):
    """What is known about a frame without reading its images."""

    index: int
    timestamp: float
    rgb: ListEntry
    depth: ListEntry
    pose: Optional[np.ndarray]  # (7,) tx ty tz qx qy qz qw, or None


def _data_lines(path: PathLike, what: str) -> Iterator[tuple[int, list[str]]]:
    for number, text in read_lines(path, what):
        s = text.strip()
        if not s or s.startswith("#"):
            continue
        yield number, s.replace(",", " ").split()


def _check_increasing(t: float, prev: Optional[float], path: PathLike, line: int) -> None:
    if prev is not None and not t > prev:
        raise InputError(f"timestamps must increase; {t!r} follows {prev!r}", path, line)


def read_file_list(path: PathLike, skip_disordered: bool = False) -> list[ListEntry]:
    """Entries of a TUM ``rgb.txt`` / ``depth.txt`` (``timestamp filename`` per line).

    Args:
        skip_disordered: drop (with one warning naming the file and the count) the lines whose
            timestamp does not increase — a duplicated or reversed stamp — instead of raising.

    Raises:
        InputError: missing file, wrong column count, a timestamp that is not a finite number,
            or (without ``skip_disordered``) timestamps that do not strictly increase (file and
            line in the message).
    """
    out: list[ListEntry] = []
    prev: Optional[float] = None
    dropped: list[int] = []
    for number, fields in _data_lines(path, "image list"):
        if len(fields) != 2:
            raise InputError(f"expected 2 columns 'timestamp filename', got {len(fields)}", path, number)
        t = parse_float(fields[0], "timestamp", path, number)
        if skip_disordered and prev is not None and not t > prev:
            dropped.append(number)
            continue
        _check_increasing(t, prev, path, number)
        prev = t
        out.append(ListEntry(t, fields[1], number))
    if dropped:
        warnings.warn(f"{path}: {len(dropped)} line(s) with a timestamp that does not increase were skipped "
                      f"(first: line {dropped[0]})", stacklevel=2)
    return out


def read_groundtruth(path: PathLike) -> PoseTrack:
    """Poses of a TUM ``groundtruth.txt`` (``timestamp tx ty tz qx qy qz qw`` per line).

    Quaternions are normalised. Raises :class:`InputError` (file and line) on a wrong column
    count, a non-number, NaN/inf, a zero quaternion, or non-increasing timestamps.
    """
    stamps: list[float] = []
    poses: list[list[float]] = []
    lines: list[int] = []
    names = ("timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw")
    for number, fields in _data_lines(path, "ground-truth file"):
        if len(fields) != 8:
            raise InputError(f"expected 8 columns 'timestamp tx ty tz qx qy qz qw', got {len(fields)}",
                             path, number)
        vals = [parse_float(f, n, path, number) for f, n in zip(fields, names)]
        _check_increasing(vals[0], stamps[-1] if stamps else None, path, number)
        q = np.asarray(vals[4:8])
        n = float(np.linalg.norm(q))
        if not n > 1e-9:
            raise InputError(f"quaternion (qx qy qz qw) is zero: {fields[4:8]}", path, number)
        stamps.append(vals[0])
        poses.append(vals[1:4] + list(q / n))
        lines.append(number)
    return PoseTrack(np.asarray(stamps, dtype=np.float64), np.asarray(poses, dtype=np.float64).reshape(-1, 7),
                     np.asarray(lines, dtype=np.int64))


def associate(first: Sequence[float], second: Sequence[float], max_dt: float = 0.02,
              offset: float = 0.0) -> list[tuple[int, int]]:
    """Match two stamp lists as TUM's ``associate.py`` does.

    All pairs with ``|a - (b + offset)| < max_dt`` are candidates; they are taken greedily by
    smallest difference (ties by ``a`` then ``b``), each stamp used at most once; the matches
    are returned sorted by ``a``. Unlike ``associate.py`` this does not form all N x M pairs:
    only the candidates inside the window, found by binary search on the sorted ``second``.

    Args:
        first, second: stamps, each sorted increasing.
    Returns:
        index pairs ``(i, j)`` into ``first`` and ``second``, sorted by ``i``.
    """
    a = np.asarray(first, dtype=np.float64)
    b = np.asarray(second, dtype=np.float64) + offset
    if a.size == 0 or b.size == 0:
        return []
    slack = max_dt + 1e-9 * (np.abs(a) + 1.0)  # window a little wider; the strict test below decides
    lo = np.searchsorted(b, a - slack, side="left")
    hi = np.searchsorted(b, a + slack, side="right")
    counts = np.maximum(hi - lo, 0)
    ii = np.repeat(np.arange(a.size), counts)
    starts = np.repeat(lo, counts)
    jj = starts + (np.arange(ii.size) - np.repeat(np.cumsum(counts) - counts, counts))
    diff = np.abs(a[ii] - b[jj])
    keep = diff < max_dt
    ii, jj, diff = ii[keep], jj[keep], diff[keep]
    order = np.lexsort((b[jj], a[ii], diff))
    used_a = np.zeros(a.size, dtype=bool)
    used_b = np.zeros(b.size, dtype=bool)
    matches = []
    for k in order:
        i, j = int(ii[k]), int(jj[k])
        if not used_a[i] and not used_b[j]:
            used_a[i] = used_b[j] = True
            matches.append((i, j))
    matches.sort()
    return matches


def _pose_at(track: PoseTrack, t: float, max_dt: float, max_pose_gap: float) -> Optional[np.ndarray]:
    ts, ps = track.timestamps, track.poses
    if ts.size == 0:
        return None
    if t <= ts[0]:
        return ps[0].copy() if ts[0] - t <= max_dt else None
    if t >= ts[-1]:
        return ps[-1].copy() if t - ts[-1] <= max_dt else None
    i = int(np.searchsorted(ts, t, side="left"))  # ts[i-1] < t <= ts[i]
    if ts[i] == t:
        return ps[i].copy()
    t0, t1 = ts[i - 1], ts[i]
    if t1 - t0 > max_pose_gap and min(t - t0, t1 - t) > max_dt:
        return None
    return interpolate_pose(t0, ps[i - 1], t1, ps[i], t)


class TumSequence(IndexedFrames):
    """A TUM RGB-D folder as a lazy sequence of :class:`~aom_torch.core.types.Frame`.

    Construction parses the text files (and the intrinsics file) only; a frame's images are
    read when it is indexed or reached by iteration, and nothing is cached, so a long
    sequence never sits in memory.

    Args:
        path: the sequence folder.
        depth_scale: depth PNG value per metre (TUM: 5000).
        intrinsics_file: explicit camera file; wins over ``SEQ/camera.yaml``
            (see :func:`~aom_torch.io.intrinsics.resolve_intrinsics`).
        max_dt: largest RGB-depth stamp difference (s, strict as in ``associate.py``), and the
            tolerance for poses outside the ground-truth span.
        require_poses: every frame must get a pose from ``groundtruth.txt``.
        max_pose_gap: longest ground-truth gap (s) that is interpolated across.
        skip_disordered: skip image-list lines whose timestamp does not increase (duplicated or
            reversed stamps) with a warning, instead of raising (``aom map`` does, unless ``--strict``).

    Example:
        >>> seq = TumSequence("SEQ")            # doctest: +SKIP
        >>> frame = seq[0]; frame.depth.dtype  # doctest: +SKIP
        dtype('float32')
    """

    def __init__(self, path: PathLike, depth_scale: float = 5000.0, intrinsics_file: Optional[PathLike] = None,
                 max_dt: float = 0.02, require_poses: bool = False, max_pose_gap: float = 0.5,
                 skip_disordered: bool = False) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise InputError("sequence folder is missing (expected a TUM folder with rgb.txt, depth.txt)", self.path)
        if not (isinstance(depth_scale, (int, float)) and depth_scale > 0 and np.isfinite(depth_scale)):
            raise InputError(f"depth_scale must be a finite number > 0, got {depth_scale!r}", self.path)
        if not (max_dt >= 0 and max_pose_gap >= 0):
            raise InputError(f"max_dt and max_pose_gap must be >= 0, got {max_dt!r}, {max_pose_gap!r}", self.path)
        self.depth_scale = float(depth_scale)
        self.max_dt = float(max_dt)
        self.rgb_list = self.path / "rgb.txt"
        self.depth_list = self.path / "depth.txt"
        self.groundtruth_file = self.path / "groundtruth.txt"

        rgb = read_file_list(self.rgb_list, skip_disordered)
        depth = read_file_list(self.depth_list, skip_disordered)
        if not rgb:
            raise InputError("empty sequence: no 'timestamp filename' lines", self.rgb_list)
        if not depth:
            raise InputError("empty sequence: no 'timestamp filename' lines", self.depth_list)
        pairs = associate([e.timestamp for e in rgb], [e.timestamp for e in depth], self.max_dt)
        if not pairs:
            raise InputError(f"empty sequence: no RGB stamp has a depth stamp within {self.max_dt} s "
                             f"in {self.depth_list}", self.rgb_list)

        if self.groundtruth_file.is_file():
            track: Optional[PoseTrack] = read_groundtruth(self.groundtruth_file)
        elif require_poses:
            raise InputError("ground-truth file is missing (require_poses=True)", self.groundtruth_file)
        else:
            track = None

        infos: list[TumFrameInfo] = []
        for k, (i, j) in enumerate(pairs):
            t = rgb[i].timestamp
            pose = None if track is None else _pose_at(track, t, self.max_dt, max_pose_gap)
            if pose is None and require_poses:
                raise InputError(f"frame at {t!r} has no ground-truth pose (outside {self.groundtruth_file.name}'s "
                                 f"span or in a gap > {max_pose_gap} s; require_poses=True)", self.rgb_list, rgb[i].line)
            infos.append(TumFrameInfo(k, t, rgb[i], depth[j], pose))
        self._infos = infos
        self.groundtruth = track

        self.intrinsics_file = find_intrinsics_file(self.path, intrinsics_file)
        self._intrinsics: Optional[CameraIntrinsics] = (
            None if self.intrinsics_file is None else load_intrinsics(self.intrinsics_file))

    # ------------------------------------------------------------------ sequence protocol (IndexedFrames)

    def intrinsics_for(self, width: int, height: int) -> CameraIntrinsics:
        """The camera of a ``width`` x ``height`` frame of this sequence.

        Raises:
            InputError: an intrinsics file is in use and is for another size.
        """
        if self._intrinsics is None:
            return CameraIntrinsics.kinect_default(width, height)
        if (self._intrinsics.width, self._intrinsics.height) != (width, height):
            raise InputError(f"intrinsics are for {self._intrinsics.width}x{self._intrinsics.height} images but "
                             f"the images are {width}x{height}", self.intrinsics_file)
        return self._intrinsics

    def validate(self, check_headers: bool = True) -> None:
        """Check that every image of every frame exists, without decoding any.

        With ``check_headers`` the PNG headers (33 bytes each) are read too: a PNG signature,
        16-bit single-channel depth, and equal RGB / depth / intrinsics sizes.

        Raises:
            InputError: the first problem found, naming the list file and line.
        """
        for info in self._infos:
            r = self._image_path(info.rgb, self.rgb_list, "rgb")
            d = self._image_path(info.depth, self.depth_list, "depth")
            if not check_headers:
                continue
            rh = self._header(r, info.rgb, self.rgb_list, "rgb")
            dh = self._header(d, info.depth, self.depth_list, "depth")
            if dh is not None and (dh[2] != 16 or dh[3] != 0):
                raise InputError(f"depth image {info.depth.filename!r} must be 16-bit single-channel PNG, got "
                                 f"bit depth {dh[2]}, colour type {dh[3]}", self.depth_list, info.depth.line)
            if rh is not None and dh is not None:
                self._check_sizes(info, (rh[0], rh[1]), (dh[0], dh[1]))

    # ------------------------------------------------------------------ loading

    def _image_path(self, entry: ListEntry, list_file: Path, kind: str) -> Path:
        p = self.path / entry.filename
        if not p.is_file():
            raise InputError(f"{kind} image {entry.filename!r} is missing (looked for {p})", list_file, entry.line)
        return p

    @staticmethod
    def _header(p: Path, entry: ListEntry, list_file: Path, kind: str) -> Optional[tuple[int, int, int, int]]:
        if p.suffix.lower() != ".png":
            return None
        try:
            h = png_header(p)
        except OSError as exc:
            raise InputError(f"{kind} image {entry.filename!r} is unreadable ({exc})", list_file, entry.line) from None
        if h is None:
            raise InputError(f"{kind} image {entry.filename!r} is not a valid PNG (bad or truncated header)",
                             list_file, entry.line)
        return h

    def _check_sizes(self, info: TumFrameInfo, rgb_wh: tuple[int, int], depth_wh: tuple[int, int]) -> CameraIntrinsics:
        if rgb_wh != depth_wh:
            raise InputError(f"rgb image {info.rgb.filename!r} is {rgb_wh[0]}x{rgb_wh[1]} but its depth image "
                             f"{info.depth.filename!r} is {depth_wh[0]}x{depth_wh[1]}", self.rgb_list, info.rgb.line)
        try:
            return self.intrinsics_for(*rgb_wh)
        except InputError as exc:
            raise InputError(f"rgb image {info.rgb.filename!r}: {exc}", self.rgb_list, info.rgb.line) from None

    def _load(self, info: TumFrameInfo) -> Frame:
        rp = self._image_path(info.rgb, self.rgb_list, "rgb")
        dp = self._image_path(info.depth, self.depth_list, "depth")
        try:
            rgb = read_rgb(rp)
        except InputError as exc:
            raise InputError(f"rgb image {info.rgb.filename!r}: {strip_prefix(exc)}", self.rgb_list,
                             info.rgb.line) from None
        try:
            depth = read_depth(dp, self.depth_scale)
        except InputError as exc:
            raise InputError(f"depth image {info.depth.filename!r}: {strip_prefix(exc)}", self.depth_list,
                             info.depth.line) from None
        intr = self._check_sizes(info, (rgb.shape[1], rgb.shape[0]), (depth.shape[1], depth.shape[0]))
        pose = None if info.pose is None else pose_from_tum(info.pose)
        return Frame(rgb=rgb, depth=depth, intrinsics=intr, T_world_cam=pose, timestamp=info.timestamp,
                     index=info.index, name=info.rgb.filename)

    def __repr__(self) -> str:
        return f"TumSequence({str(self.path)!r}, frames={len(self)})"
