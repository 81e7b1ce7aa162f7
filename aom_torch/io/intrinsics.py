"""Camera intrinsics files: ROS camera_info YAML and Open3D camera JSON.

Formats read (and written, so that a file round-trips):

* **ROS camera_info YAML** as written by ``camera_calibration_parsers`` (ROS 1 and 2)::

      image_width: 640
      image_height: 480
      camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}

  Also accepted: a dump of the ``sensor_msgs/CameraInfo`` message itself (``rostopic echo`` /
  ``ros2 topic echo``), i.e. ``width``, ``height`` and a flat row-major ``K`` (ROS 1) or ``k``
  (ROS 2) list of 9 values.
* **Open3D camera JSON** (``o3d.io.write_pinhole_camera_intrinsic``)::

      {"width": 640, "height": 480, "intrinsic_matrix": [fx, 0, 0, 0, fy, 0, cx, cy, 1]}

  ``intrinsic_matrix`` is the 3x3 matrix in column-major order.

Only :func:`yaml.safe_load`-level YAML is parsed (no Python tags). Every problem raises a
one-line :class:`~aom_torch.core.errors.InputError` naming the file, the key and, where the
parser knows it, the line.

Notes:
    The pinhole model here has no skew and no distortion. A non-zero skew is rejected; non-zero
    distortion coefficients are ignored with a warning (the images are taken as rectified).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any, Optional

import yaml

from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.types import CameraIntrinsics
from aom_torch.io._text import atomic_write_text

__all__ = [
    "load_intrinsics",
    "load_ros_camera_info",
    "load_open3d_intrinsics",
    "write_ros_camera_info",
    "write_open3d_intrinsics",
    "find_intrinsics_file",
    "resolve_intrinsics",
    "SEQUENCE_CAMERA_FILE",
]

#: Name of the optional camera file inside a sequence folder (DESIGN.md).
SEQUENCE_CAMERA_FILE = "camera.yaml"


# --------------------------------------------------------------------------- helpers


def _read_text(path: Path) -> str:
    if not path.is_file():
        raise InputError("intrinsics file is missing", path)
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"intrinsics file is unreadable ({exc.__class__.__name__})", path) from None


def _yaml_key_line(text: str, dotted: str) -> Optional[int]:
    """1-based line of ``dotted`` key (``a.b``) in a YAML text, or None (best effort)."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return None
    line = None
    for part in dotted.split("."):
        if not isinstance(node, yaml.MappingNode):
            return line
        for key, value in node.value:
            if isinstance(key, yaml.ScalarNode) and key.value == part:
                line = key.start_mark.line + 1
                node = value
                break
        else:
            return line
    return line


def _number(value: Any, key: str, path: Path, line: Optional[int]) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"key '{key}' must be a number, got {value!r}", path, line)
    try:
        v = float(value)
    except OverflowError:
        v = math.inf
    if not math.isfinite(v):
        raise InputError(f"key '{key}' must be finite, got {value!r}", path, line)
    return v


def _size(value: Any, key: str, path: Path, line: Optional[int]) -> int:
    v = _number(value, key, path, line)
    if v != int(v) or v <= 0:
        raise InputError(f"key '{key}' must be a positive integer, got {value!r}", path, line)
    return int(v)


def _matrix9(value: Any, key: str, path: Path, line: Optional[int]) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != 9:
        got = f"{len(value)} values" if isinstance(value, (list, tuple)) else repr(value)
        raise InputError(f"key '{key}' must be a list of 9 numbers (3x3 matrix), got {got}", path, line)
    return [_number(v, f"{key}[{i}]", path, line) for i, v in enumerate(value)]


def _from_row_major(k: list[float], width: int, height: int, key: str, path: Path,
                    line: Optional[int]) -> CameraIntrinsics:
    fx, skew, cx, r10, fy, cy, r20, r21, r22 = k
    if r10 != 0.0 or r20 != 0.0 or r21 != 0.0 or r22 != 1.0:
        raise InputError(f"key '{key}' is not a pinhole camera matrix (expected last row 0 0 1 and "
                         f"K[1][0] = 0), got {k}", path, line)
    if abs(skew) > 1e-9 * max(abs(fx), 1.0):
        raise InputError(f"key '{key}' has a non-zero skew {skew}; only zero skew is supported", path, line)
    try:
        return CameraIntrinsics(fx, fy, cx, cy, width, height)
    except InputError as exc:
        raise InputError(f"key '{key}': {exc}", path, line) from None


# --------------------------------------------------------------------------- readers


def load_ros_camera_info(path: PathLike) -> CameraIntrinsics:
    """Intrinsics from a ROS camera_info YAML file (calibration file or CameraInfo dump).

    Args:
        path: the YAML file.
    Returns:
        the camera, with the image size of the file.
    Raises:
        InputError: missing file, YAML syntax error, missing or malformed key.
    """
    p = Path(path)
    text = _read_text(p)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or "syntax error"
        raise InputError(f"not valid YAML ({problem})", p, None if mark is None else mark.line + 1) from None
    except RecursionError:
        raise InputError("not valid YAML (nested too deeply)", p) from None
    if not isinstance(data, dict):
        raise InputError(f"expected a ROS camera_info mapping, got {type(data).__name__}", p)

    def line(key: str) -> Optional[int]:
        return _yaml_key_line(text, key)

    if "camera_matrix" in data:  # camera_calibration_parsers layout
        wkey, hkey = "image_width", "image_height"
        cm = data["camera_matrix"]
        if not isinstance(cm, dict) or "data" not in cm:
            raise InputError("key 'camera_matrix.data' is missing", p, line("camera_matrix"))
        for rc in ("rows", "cols"):
            if rc in cm and cm[rc] != 3:
                raise InputError(f"key 'camera_matrix.{rc}' must be 3, got {cm[rc]!r}", p, line(f"camera_matrix.{rc}"))
        kkey, kval = "camera_matrix.data", cm["data"]
        dist = data.get("distortion_coefficients")
        dist = dist.get("data") if isinstance(dist, dict) else dist
    else:  # sensor_msgs/CameraInfo message dump
        kkey = "K" if "K" in data else "k" if "k" in data else None
        if kkey is None:
            raise InputError("no camera matrix: expected key 'camera_matrix.data' (calibration file) "
                             "or 'K' / 'k' (CameraInfo message)", p)
        wkey = "width" if "width" in data else "image_width"
        hkey = "height" if "height" in data else "image_height"
        kval = data[kkey]
        dist = data.get("D", data.get("d"))
    for key in (wkey, hkey):
        if key not in data:
            raise InputError(f"key '{key}' is missing", p)
    width = _size(data[wkey], wkey, p, line(wkey))
    height = _size(data[hkey], hkey, p, line(hkey))
    k = _matrix9(kval, kkey, p, line(kkey))
    intr = _from_row_major(k, width, height, kkey, p, line(kkey))
    if isinstance(dist, (list, tuple)) and any(isinstance(d, (int, float)) and d != 0 for d in dist):
        warnings.warn(f"{p}: non-zero distortion coefficients are ignored (images are taken as rectified)",
                      stacklevel=2)
    return intr


def load_open3d_intrinsics(path: PathLike) -> CameraIntrinsics:
    """Intrinsics from an Open3D ``PinholeCameraIntrinsic`` JSON file (column-major matrix).

    Raises:
        InputError: missing file, JSON syntax error, missing or malformed key.
    """
    p = Path(path)
    text = _read_text(p)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg})", p, exc.lineno) from None
    except RecursionError:
        raise InputError("not valid JSON (nested too deeply)", p) from None
    if not isinstance(data, dict):
        raise InputError(f"expected an Open3D camera JSON object, got {type(data).__name__}", p)
    for key in ("width", "height", "intrinsic_matrix"):
        if key not in data:
            raise InputError(f"key '{key}' is missing", p)
    width = _size(data["width"], "width", p, None)
    height = _size(data["height"], "height", p, None)
    m = _matrix9(data["intrinsic_matrix"], "intrinsic_matrix", p, None)
    row_major = [m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8]]
    return _from_row_major(row_major, width, height, "intrinsic_matrix", p, None)


def load_intrinsics(path: PathLike) -> CameraIntrinsics:
    """Intrinsics from a ROS YAML (``.yaml``/``.yml``) or Open3D JSON (``.json``) file.

    Another suffix is read as JSON when the text starts with ``{``, else as ROS YAML.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".json":
        return load_open3d_intrinsics(p)
    if suffix in (".yaml", ".yml"):
        return load_ros_camera_info(p)
    text = _read_text(p)
    return load_open3d_intrinsics(p) if text.lstrip().startswith("{") else load_ros_camera_info(p)


# --------------------------------------------------------------------------- writers


def write_ros_camera_info(path: PathLike, intrinsics: CameraIntrinsics, camera_name: str = "camera") -> None:
    """Write a ROS calibration YAML (``camera_calibration_parsers`` layout, zero distortion)."""
    i = intrinsics
    data = {
        "image_width": int(i.width),
        "image_height": int(i.height),
        "camera_name": camera_name,
        "camera_matrix": {"rows": 3, "cols": 3,
                          "data": [float(i.fx), 0.0, float(i.cx), 0.0, float(i.fy), float(i.cy), 0.0, 0.0, 1.0]},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [0.0] * 5},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]},
        "projection_matrix": {"rows": 3, "cols": 4,
                              "data": [float(i.fx), 0.0, float(i.cx), 0.0, 0.0, float(i.fy), float(i.cy), 0.0,
                                       0.0, 0.0, 1.0, 0.0]},
    }
    atomic_write_text(Path(path), yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def write_open3d_intrinsics(path: PathLike, intrinsics: CameraIntrinsics) -> None:
    """Write an Open3D camera JSON (readable by ``o3d.io.read_pinhole_camera_intrinsic``)."""
    i = intrinsics
    data = {
        "width": int(i.width),
        "height": int(i.height),
        "intrinsic_matrix": [float(i.fx), 0.0, 0.0, 0.0, float(i.fy), 0.0, float(i.cx), float(i.cy), 1.0],
    }
    atomic_write_text(Path(path), json.dumps(data, indent=1) + "\n")


# --------------------------------------------------------------------------- resolution


def find_intrinsics_file(seq_dir: Optional[PathLike], intrinsics_file: Optional[PathLike] = None) -> Optional[Path]:
    """The intrinsics file that applies to a sequence, or None for the Kinect default.

    Precedence: an explicit ``intrinsics_file`` (``--intrinsics FILE``) first, then
    ``SEQ/camera.yaml``, then none. An explicit file that does not exist is an error, not a
    silent fall-back.
    """
    if intrinsics_file is not None:
        p = Path(intrinsics_file)
        if not p.is_file():
            raise InputError("intrinsics file given with --intrinsics is missing", p)
        return p
    if seq_dir is not None:
        p = Path(seq_dir) / SEQUENCE_CAMERA_FILE
        if p.is_file():
            return p
    return None


def resolve_intrinsics(seq_dir: Optional[PathLike], intrinsics_file: Optional[PathLike] = None, *,
                       width: Optional[int] = None, height: Optional[int] = None) -> CameraIntrinsics:
    """The camera of a sequence.

    Order (first that applies): ``intrinsics_file`` given by the user, ``SEQ/camera.yaml``, the
    Kinect default (fx = fy = 525, cx = 319.5, cy = 239.5 at 640x480, scaled to ``width`` x
    ``height`` when those are given).

    Notes:
        DESIGN.md lists ``SEQ/camera.yaml`` before ``--intrinsics FILE``; here the explicit file
        wins, because a user who names a file on the command line means to override what ships
        with the sequence (e.g. a better calibration). Without an explicit file the order is as
        in DESIGN.md.

    Args:
        seq_dir: sequence folder (may be None).
        intrinsics_file: explicit file (ROS YAML or Open3D JSON), or None.
        width, height: image size, when known; a file for another size is then an error.
    Raises:
        InputError: a missing explicit file, a malformed file, or a file for another image size.
    """
    path = find_intrinsics_file(seq_dir, intrinsics_file)
    if path is None:
        if width is None or height is None:
            return CameraIntrinsics.kinect_default()
        return CameraIntrinsics.kinect_default(int(width), int(height))
    intr = load_intrinsics(path)
    if width is not None and height is not None and (intr.width, intr.height) != (int(width), int(height)):
        raise InputError(f"intrinsics are for {intr.width}x{intr.height} images but the images are "
                         f"{int(width)}x{int(height)}", path)
    return intr
