"""Point clouds as PLY files (binary little-endian, x y z float32 and an optional weight).

Files written here open in Open3D, MeshLab and CloudCompare. The reader accepts only what a
point cloud needs (vertex x, y, z and scalar properties, ascii or binary little-endian) and
reports anything else as an :class:`InputError` naming the file.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

import numpy as np

from aom_torch.core.errors import InputError, PathLike

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def write_ply(path: PathLike, points: np.ndarray, weights: Optional[np.ndarray] = None,
              colors: Optional[np.ndarray] = None) -> None:
    """Write ``(N, 3)`` points (+ ``(N,)`` weights, + ``(N, 3)`` uint8 colours), atomically."""
    p = Path(path)
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(pts)}",
              "property float x", "property float y", "property float z"]
    if colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    if weights is not None:
        fields.append(("weight", "<f4"))
        header.append("property float weight")
    header.append("end_header")
    rec = np.empty(len(pts), dtype=fields)
    rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    if colors is not None:
        c = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)
        rec["red"], rec["green"], rec["blue"] = c[:, 0], c[:, 1], c[:, 2]
    if weights is not None:
        rec["weight"] = np.asarray(weights, dtype=np.float32).reshape(-1)
    tmp = p.with_name(p.name + ".tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(("\n".join(header) + "\n").encode("ascii"))
            fh.write(rec.tobytes())
        os.replace(tmp, p)
    except BaseException:  # full disk, read-only folder: no half-written file is left behind
        tmp.unlink(missing_ok=True)
        raise


def read_ply(path: PathLike) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``(N, 3)`` float64 points and a dict of the other vertex properties of a PLY file."""
    p = Path(path)
    if not p.is_file():
        raise InputError("point cloud file is missing", p)
    data = p.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise InputError("not a PLY file (no 'ply' magic or no end_header)", p)
    nl = data.find(b"\n", end)
    header = data[:end].decode("ascii", errors="replace").splitlines()
    body = data[nl + 1:] if nl >= 0 else b""
    fmt, count, props, in_vertex = None, 0, [], False
    for line in header[1:]:
        parts = line.split()
        if not parts or parts[0] in ("comment", "obj_info"):
            continue
        if parts[0] == "format" and len(parts) >= 2:
            fmt = parts[1]
        elif parts[0] == "element" and len(parts) == 3:
            in_vertex = parts[1] == "vertex"
            if in_vertex:
                try:
                    count = int(parts[2])
                except ValueError:
                    raise InputError(f"bad vertex count {parts[2]!r}", p) from None
            elif count == 0 and not props:
                raise InputError("PLY must have the vertex element first", p)
        elif parts[0] == "property" and in_vertex:
            if len(parts) != 3 or parts[1] not in _PLY_TYPES:
                raise InputError(f"unsupported vertex property {' '.join(parts[1:])!r}", p)
            props.append((parts[2], _PLY_TYPES[parts[1]]))
    names = [n for n, _ in props]
    if not {"x", "y", "z"} <= set(names) or count < 0:
        raise InputError("PLY vertices need x, y and z properties", p)
    if fmt == "binary_little_endian":
        dt = np.dtype([(n, "<" + t) for n, t in props])
        if len(body) < dt.itemsize * count:
            raise InputError(f"PLY is truncated: {count} vertices need {dt.itemsize * count} bytes, "
                             f"{len(body)} present", p)
        rec = np.frombuffer(body, dtype=dt, count=count)
        cols = {n: rec[n].astype(np.float64) for n in names}
    elif fmt == "ascii":
        rows = body.decode("ascii", errors="replace").split("\n")[:count]
        try:
            arr = np.array([[float(v) for v in r.split()[:len(names)]] for r in rows], dtype=np.float64)
        except ValueError:
            raise InputError("PLY has a non-numeric vertex value", p) from None
        if arr.shape != (count, len(names)) and count:
            raise InputError("PLY is truncated or has short vertex lines", p)
        cols = {n: arr[:, i] if count else np.zeros(0) for i, n in enumerate(names)}
    else:
        raise InputError(f"unsupported PLY format {fmt!r}", p)
    pts = np.stack([cols.pop("x"), cols.pop("y"), cols.pop("z")], axis=1)
    return pts, cols
