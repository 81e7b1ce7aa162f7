"""Gravity and pose checks shared by the stair detector and modeller.

The stairway model is ground-aligned: its box has top and bottom parallel to the floor and a
yaw about the up axis (§3.2.2). The up axis is a configuration value (``general.up_axis``);
the modeller works in a frame where it is +z and maps results back.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from aom_torch.core.errors import InputError

__all__ = ["up_vector", "to_z_up", "check_rigid"]

_AXES = {"x": 0, "y": 1, "z": 2}


def up_vector(axis: str) -> np.ndarray:
    """Unit world vector of a configured up axis (``"z"``, ``"-y"``, ...).

    >>> up_vector("-y").tolist()
    [0.0, -1.0, 0.0]
    """
    a = axis.strip().lower()
    sign = -1.0 if a.startswith("-") else 1.0
    key = a.lstrip("+-")
    if key not in _AXES:
        raise InputError(f"up axis must be one of x, y, z, -x, -y, -z; got {axis!r}")
    v = np.zeros(3)
    v[_AXES[key]] = sign
    return v


def to_z_up(axis: str) -> np.ndarray:
    """Rotation ``R`` (3, 3) with ``R @ up_vector(axis) == [0, 0, 1]`` (a proper rotation).

    >>> R = to_z_up("y"); (R @ up_vector("y")).tolist(), round(float(np.linalg.det(R)), 6)
    ([0.0, 0.0, 1.0], 1.0)
    """
    up = up_vector(axis)
    if up[2] == 1.0:
        return np.eye(3)
    if up[2] == -1.0:
        return np.diag([1.0, -1.0, -1.0])
    # rotate up onto z about the axis up x z
    k = np.cross(up, [0.0, 0.0, 1.0])
    k /= np.linalg.norm(k)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + kx + kx @ kx  # angle 90 degrees: I + sin K + (1 - cos) K^2


def check_rigid(T: np.ndarray, source: Optional[str] = None, tol: float = 1e-4) -> np.ndarray:
    """The pose as a float64 ``(4, 4)`` if it is a rigid transform, else :class:`InputError`.

    Rigid: finite, last row ``0 0 0 1``, rotation orthonormal with determinant +1 (within
    ``tol``).

    >>> check_rigid(np.diag([2.0, 1, 1, 1]), "frame 3")
    Traceback (most recent call last):
    ...
    aom_torch.core.errors.InputError: frame 3: camera pose is not a rigid transform (rotation not orthonormal: |R^T R - I| = 3; det R = 2)
    """
    t = np.asarray(T, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise InputError(f"camera pose must be a finite 4x4 matrix, got shape {t.shape}", source)
    if np.abs(t[3] - [0, 0, 0, 1]).max() > tol:
        raise InputError(f"camera pose is not a rigid transform (last row {t[3].tolist()}, expected [0, 0, 0, 1])",
                         source)
    r = t[:3, :3]
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    det = float(np.linalg.det(r))
    if err > tol or abs(det - 1.0) > tol:
        raise InputError(f"camera pose is not a rigid transform (rotation not orthonormal: "
                         f"|R^T R - I| = {err:.3g}; det R = {det:.3g})", source)
    return t
