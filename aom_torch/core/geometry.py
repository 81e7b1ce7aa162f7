"""Rigid transforms, quaternions, pose interpolation, pinhole projection (numpy).

Conventions (DESIGN.md): poses are camera-to-world 4x4 ``T_world_cam``; camera frame is
OpenCV (x right, y down, z forward); quaternions are ``(qx, qy, qz, qw)`` as in TUM files.
"""

from __future__ import annotations

import sys

import numpy as np

from aom_torch.core import jit
from aom_torch.core.errors import InputError

AVAILABLE = jit.AVAILABLE
"""Whether :func:`backproject` runs its compiled kernel for masked pixels (numba installed,
``AOM_NUMBA`` not 0); numpy otherwise (the same points)."""

_KERNELS = ("_backproject_masked",)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion.

    Args:
        q: ``(..., 4)`` as ``(qx, qy, qz, qw)``; normalised here.
    Returns:
        ``(..., 3, 3)`` rotation matrices.
    """
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(~np.isfinite(q)) or np.any(n < 1e-12):
        raise InputError("quaternion must be finite and non-zero")
    x, y, z, w = np.moveaxis(q / n, -1, 0)
    r = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return r.reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(qx, qy, qz, qw)`` with ``qw >= 0`` of a ``(3, 3)`` rotation matrix."""
    r = np.asarray(r, dtype=np.float64)
    t = np.trace(r)
    if t > 0:
        s = np.sqrt(t + 1.0) * 2
        q = np.array([(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s])
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        q = np.array([0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s])
    elif r[1, 1] > r[2, 2]:
        s = np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        q = np.array([(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s])
    else:
        s = np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        q = np.array([(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s])
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical linear interpolation between unit quaternions, ``u`` in [0, 1], shortest arc."""
    q0 = np.asarray(q0, dtype=np.float64) / np.linalg.norm(q0)
    q1 = np.asarray(q1, dtype=np.float64) / np.linalg.norm(q1)
    d = float(np.dot(q0, q1))
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(min(d, 1.0))
    s = np.sin(theta)
    return (np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / s


def pose_from_tum(values: np.ndarray) -> np.ndarray:
    """4x4 camera-to-world from ``tx ty tz qx qy qz qw``."""
    values = np.asarray(values, dtype=np.float64)
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(values[3:7])
    t[:3, 3] = values[:3]
    return t


def pose_to_tum(t: np.ndarray) -> np.ndarray:
    """``tx ty tz qx qy qz qw`` of a 4x4 rigid transform."""
    return np.concatenate([t[:3, 3], matrix_to_quat(t[:3, :3])])


def interpolate_pose(t0: float, p0: np.ndarray, t1: float, p1: np.ndarray, t: float) -> np.ndarray:
    """Pose at time ``t`` between TUM poses ``p0`` (at ``t0``) and ``p1`` (at ``t1``).

    Translation is interpolated linearly, rotation by slerp. Returns ``(7,)`` TUM values.
    """
    u = 0.0 if t1 == t0 else float(np.clip((t - t0) / (t1 - t0), 0.0, 1.0))
    trans = (1 - u) * np.asarray(p0[:3]) + u * np.asarray(p1[:3])
    return np.concatenate([trans, slerp(p0[3:7], p1[3:7], u)])


def transform_points(t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to ``(N, 3)`` points."""
    # np.dot and an in-place add: the same values as ``points @ R.T + t`` in a sixth of the time
    # for large float64 clouds (one BLAS call, no second temporary)
    out = np.dot(points, t[:3, :3].T)
    out += t[:3, 3]
    return out


def invert_rigid(t: np.ndarray) -> np.ndarray:
    """Inverse of a 4x4 rigid transform."""
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """Camera-to-world pose (OpenCV camera axes) of a camera at ``eye`` looking at ``target``."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, np.array([1.0, 0.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, y, z, eye
    return t


def backproject(depth: np.ndarray, k: np.ndarray, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points of the valid depth pixels.

    Args:
        depth: ``(H, W)`` metres, 0 = invalid.
        k: ``(3, 3)`` intrinsic matrix.
        mask: optional ``(H, W)`` bool; only these pixels.
    Returns:
        points ``(N, 3)`` float64 and their flat pixel indices ``(N,)``.
    """
    if (AVAILABLE and mask is not None and depth.ndim == 2 and np.shape(mask) == depth.shape
            and np.asarray(mask).dtype == bool and depth.dtype.kind in "fiu" and depth.dtype != np.float16):
        jit.compile_kernels(globals(), _KERNELS)
        m = np.ascontiguousarray(mask)
        if m.shape[1] % 8 == 0 and sys.byteorder == "little":
            words = m.view(np.uint64)
        else:
            words = m.view(np.uint8)
        return _backproject_masked(depth, m, words, m.shape[1] // words.shape[1],
                                   float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))
    valid = depth > 0
    if mask is not None:
        valid &= mask
    idx = np.flatnonzero(valid)
    h, w = depth.shape
    v, u = np.divmod(idx, w)
    z = depth.reshape(-1)[idx].astype(np.float64)
    x = (u - k[0, 2]) * z / k[0, 0]
    y = (v - k[1, 2]) * z / k[1, 1]
    return np.stack([x, y, z], axis=1), idx


def _backproject_masked(depth, mask, words, per, fx, fy, cx, cy):
    """:func:`backproject` of the pixels of ``mask`` (seen as ``words`` of ``per`` pixels: words
    that are 0 are skipped): numpy's arithmetic, ``(u - cx) * z / fx``, in its order."""
    h, w = depth.shape
    nw = words.shape[1]
    n = 0
    for y in range(h):
        row = words[y]
        for i in range(nw):
            if row[i]:
                for x in range(per * i, per * i + per):
                    n += mask[y, x] & (depth[y, x] > 0)
    pts = np.empty((n, 3))
    idx = np.empty(n, np.int64)
    t = 0
    for y in range(h):
        row = words[y]
        vf = np.float64(y) - cy
        for i in range(nw):
            if row[i]:
                for x in range(per * i, per * i + per):
                    if mask[y, x] and depth[y, x] > 0:
                        z = np.float64(depth[y, x])
                        pts[t, 0] = (np.float64(x) - cx) * z / fx
                        pts[t, 1] = vf * z / fy
                        pts[t, 2] = z
                        idx[t] = y * w + x
                        t += 1
    return pts, idx
