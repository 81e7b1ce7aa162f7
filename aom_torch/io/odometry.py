"""Camera poses from RGB-D alone (Open3D dense RGB-D odometry), and the absolute trajectory error.

When a sequence has no ``groundtruth.txt`` (a raw recording), ``aom map --poses odometry``
gives every frame a pose from frame-to-frame dense RGB-D odometry:

Stages (:class:`RgbdOdometry`, one call of :meth:`RgbdOdometry.track` per frame):
    1. wrap the frame as an Open3D ``RGBDImage`` (intensity + metric depth, truncated at
       ``depth_max``);
    2. estimate the motion from the current *keyframe* to the frame with
       ``o3d.pipelines.odometry.compute_rgbd_odometry`` and the hybrid photometric + geometric
       term (``RGBDOdometryJacobianFromHybridTerm``; Steinbruecker et al. 2011, Park et al.
       2017), started from a constant-velocity guess;
    3. if that fails (Open3D fails, fewer pixel correspondences than ``min_overlap`` of the
       image -- Open3D reports success even with none --, or an implausible jump), try once more
       against the previous frame; if that fails too the frame keeps the last pose, the
       failure is counted and logged, and the frame becomes the keyframe (tracking restarts
       there) -- unless it has too little valid depth itself, then it is skipped;
    4. chain: ``T_world_cam = T_world_key @ T_key_cam``; a new keyframe is taken when the
       camera has moved ``keyframe_translation`` metres or turned ``keyframe_rotation_deg``
       from the keyframe (keyframe-to-frame tracking drifts less than pure frame-to-frame,
       because small per-frame errors are not summed while the keyframe is kept).

The world frame is the first camera's frame (OpenCV: x right, y down, z forward) unless
``initial_pose`` is given: with odometry the map is *not* gravity aligned (DESIGN.md's
world has z up); ``aom map`` records this in ``OUT/run.json``.

:func:`absolute_trajectory_error` is the ATE of TUM's ``evaluate_ate.py``: the estimated
positions are rigidly aligned to the ground truth (Horn / Umeyama closed form, no scale),
and the error is the RMSE of the remaining position differences.

Notes:
    Odometry only: no loop closure or global optimisation, so the error grows with the
    length of the path. Depth beyond ``depth_max`` (Kinect noise grows with the square of
    depth) and pixels whose depth changes by more than ``depth_diff_max`` between the
    views are not used.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, NamedTuple, Optional, Sequence

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.geometry import invert_rigid, pose_to_tum
from aom_torch.core.types import CameraIntrinsics, Frame

__all__ = [
    "OdometryConfig",
    "OdometryStep",
    "RgbdOdometry",
    "OdometryPoses",
    "AteResult",
    "align_rigid",
    "absolute_trajectory_error",
    "write_tum_trajectory",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class OdometryConfig:
    """Settings of :class:`RgbdOdometry`."""

    depth_min: float = 0.1
    """Depth below this is not used, metres."""
    depth_max: float = 4.0
    """Depth beyond this is not used, metres."""
    depth_diff_max: float = 0.07
    """Largest depth difference of a correspondence, metres (Open3D default 0.03; Kinect noise at 3 m is ~4 cm)."""
    iterations: tuple[int, ...] = (20, 10, 5)
    """Gauss-Newton iterations per pyramid level, coarse to fine."""
    keyframe_translation: float = 0.15
    """A new keyframe when the camera is this far from the keyframe, metres."""
    keyframe_rotation_deg: float = 10.0
    """... or has turned this much from it, degrees."""
    min_overlap: float = 0.15
    """Fewer pixel correspondences than this fraction of the image is a failure (Open3D reports success with none)."""
    max_step_translation: float = 0.5
    """A frame-to-frame motion larger than this is a failure, metres."""
    max_step_rotation_deg: float = 45.0
    """... or a rotation larger than this, degrees."""

    def __post_init__(self) -> None:
        if not 0 <= self.depth_min < self.depth_max:
            raise InputError(f"odometry: need 0 <= depth_min < depth_max, got {self.depth_min}, {self.depth_max}")
        if not 0.0 <= self.min_overlap < 1.0:
            raise InputError(f"odometry: min_overlap must lie in [0, 1), got {self.min_overlap!r}")
        for name in ("depth_diff_max", "keyframe_translation", "keyframe_rotation_deg", "max_step_translation",
                     "max_step_rotation_deg"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"odometry: {name} must be a finite number > 0, got {v!r}")
        if not self.iterations or not all(isinstance(i, int) and i > 0 for i in self.iterations):
            raise InputError(f"odometry: iterations must be positive integers, got {self.iterations!r}")


class OdometryStep(NamedTuple):
    """The result of tracking one frame."""

    pose: np.ndarray  # (4, 4) T_world_cam
    success: bool  # False: tracking failed, the last pose was kept
    keyframe: bool  # this frame became the keyframe


def _rigid(t: np.ndarray) -> np.ndarray:
    """The nearest rigid transform (rotation projected onto SO(3) by SVD): chained poses stay rigid."""
    out = np.array(t, dtype=np.float64)
    u, _, vt = np.linalg.svd(out[:3, :3])
    if np.linalg.det(u @ vt) < 0:
        u[:, 2] = -u[:, 2]
    out[:3, :3] = u @ vt
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


def _rotation_deg(r: np.ndarray) -> float:
    c = (np.trace(r[:3, :3]) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


class RgbdOdometry:
    """Keyframe-to-frame dense RGB-D odometry (Open3D, hybrid term); see the module docstring.

    Args:
        intrinsics: the camera of every frame.
        config: settings.
        initial_pose: ``(4, 4)`` pose of the first frame (default identity: the world is the
            first camera's frame).

    Attributes:
        frames: frames tracked so far.
        failures: frames whose tracking failed (they kept the last pose).
    """

    def __init__(self, intrinsics: CameraIntrinsics, config: Optional[OdometryConfig] = None,
                 initial_pose: Optional[np.ndarray] = None) -> None:
        from aom_torch.core.optional import require

        o3d = require("open3d", "RGB-D odometry (aom map --poses odometry, or a sequence without poses)",
                      "pip install open3d", instead="a sequence with poses (groundtruth.txt)")

        self._o3d = o3d
        self.config = config or OdometryConfig()
        self.intrinsics = intrinsics
        self._pinhole = o3d.camera.PinholeCameraIntrinsic(int(intrinsics.width), int(intrinsics.height),
                                                          float(intrinsics.fx), float(intrinsics.fy),
                                                          float(intrinsics.cx), float(intrinsics.cy))
        self._option = o3d.pipelines.odometry.OdometryOption(
            iteration_number_per_pyramid_level=o3d.utility.IntVector(list(self.config.iterations)),
            depth_diff_max=float(self.config.depth_diff_max), depth_min=float(self.config.depth_min),
            depth_max=float(self.config.depth_max))
        self._jacobian = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()
        init = np.eye(4) if initial_pose is None else np.asarray(initial_pose, dtype=np.float64)
        if init.shape != (4, 4) or not np.all(np.isfinite(init)):
            raise InputError(f"odometry: initial_pose must be a finite 4x4 matrix, got shape {init.shape}")
        self._initial = _rigid(init)
        self.frames = 0
        self.failures = 0
        self._key = None  # (rgbd, T_world_key)
        self._prev = None  # (rgbd, T_world_prev)
        self._velocity = np.eye(4)  # T_prevprev_prev

    def _rgbd(self, rgb: np.ndarray, depth: np.ndarray):
        o3d = self._o3d
        h, w = depth.shape
        if (w, h) != (self.intrinsics.width, self.intrinsics.height) or rgb.shape[:2] != (h, w):
            raise InputError(f"odometry: frame is {w}x{h} (rgb {rgb.shape[1]}x{rgb.shape[0]}) but the camera is "
                             f"{self.intrinsics.width}x{self.intrinsics.height}")
        color = o3d.geometry.Image(np.ascontiguousarray(rgb, dtype=np.uint8))
        d = o3d.geometry.Image(np.ascontiguousarray(depth, dtype=np.float32))
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            color, d, depth_scale=1.0, depth_trunc=float(self.config.depth_max), convert_rgb_to_intensity=True)

    def _solve(self, source, target, init: np.ndarray) -> Optional[np.ndarray]:
        """``T_target_source`` (maps source-camera points into the target camera), or None."""
        ok, t, info = self._o3d.pipelines.odometry.compute_rgbd_odometry(
            source, target, self._pinhole, init, self._jacobian, self._option)
        if not ok or not np.all(np.isfinite(t)):
            return None
        # the information matrix's translation block is (number of correspondences) x identity
        if float(info[5, 5]) < self.config.min_overlap * self.intrinsics.width * self.intrinsics.height:
            return None
        return _rigid(t)

    def _plausible(self, t_prev_cur: np.ndarray) -> bool:
        c = self.config
        return (float(np.linalg.norm(t_prev_cur[:3, 3])) <= c.max_step_translation
                and _rotation_deg(t_prev_cur) <= c.max_step_rotation_deg)

    def track(self, rgb: np.ndarray, depth: np.ndarray) -> OdometryStep:
        """Pose of the next frame: ``rgb (H, W, 3)`` uint8, ``depth (H, W)`` float32 metres (0 = invalid)."""
        cur = self._rgbd(rgb, depth)
        self.frames += 1
        if self._prev is None:
            self._key = (cur, self._initial)
            self._prev = (cur, self._initial)
            return OdometryStep(self._initial.copy(), True, True)
        key_img, t_world_key = self._key
        prev_img, t_world_prev = self._prev
        predicted = t_world_prev @ self._velocity  # constant velocity
        pose = None
        t_key_cur = self._solve(cur, key_img, invert_rigid(t_world_key) @ predicted)
        if t_key_cur is not None:
            pose = _rigid(t_world_key @ t_key_cur)
            if not self._plausible(invert_rigid(t_world_prev) @ pose):
                pose = None
        if pose is None and prev_img is not key_img:
            t_prev_cur = self._solve(cur, prev_img, self._velocity)
            if t_prev_cur is not None and self._plausible(t_prev_cur):
                pose = _rigid(t_world_prev @ t_prev_cur)
        if pose is None:
            self.failures += 1
            log.warning("odometry failed at frame %d: it keeps the last pose", self.frames - 1)
            pose = t_world_prev.copy()
            c = self.config
            usable = float(np.count_nonzero((depth > c.depth_min) & (depth < c.depth_max))) / depth.size
            if usable < c.min_overlap:
                return OdometryStep(pose, False, False)  # a bad frame (no depth): skipped, tracking goes on
            self._velocity = np.eye(4)  # lost: restart from this frame
            self._key = (cur, pose)
            self._prev = (cur, pose)
            return OdometryStep(pose, False, True)
        self._velocity = invert_rigid(t_world_prev) @ pose
        self._prev = (cur, pose)
        t_key_cur = invert_rigid(t_world_key) @ pose
        new_key = (float(np.linalg.norm(t_key_cur[:3, 3])) >= self.config.keyframe_translation
                   or _rotation_deg(t_key_cur) >= self.config.keyframe_rotation_deg)
        if new_key:
            self._key = (cur, pose)
        return OdometryStep(pose, True, new_key)


class OdometryPoses:
    """A sequence whose frames get their ``T_world_cam`` from :class:`RgbdOdometry` (any pose they had is replaced).

    Iterate it once, in order (odometry is sequential). After iteration, :attr:`timestamps`
    and :attr:`poses` hold the trajectory and :attr:`failures` the failed frames.

    Args:
        frames: the frames (e.g. a :class:`~aom_torch.io.tum.TumSequence`).
        config: odometry settings.
        initial_pose: pose of the first frame (default identity: world = first camera frame).
        timer: a :class:`~aom_torch.mapping.pipeline.StageTimer` (or anything with
            ``add(stage, seconds)``) that gets the odometry time as stage ``odometry``.
    """

    def __init__(self, frames: Iterable[Frame], config: Optional[OdometryConfig] = None,
                 initial_pose: Optional[np.ndarray] = None, timer=None) -> None:
        self._frames = frames
        self._timer = timer
        self.config = config or OdometryConfig()
        self.initial_pose = initial_pose
        self.timestamps: list[float] = []
        self.poses: list[np.ndarray] = []
        self.failures = 0
        self.odometry: Optional[RgbdOdometry] = None

    def __len__(self) -> int:
        return len(self._frames)  # type: ignore[arg-type]

    def __iter__(self) -> Iterator[Frame]:
        for frame in self._frames:
            t0 = time.perf_counter()
            if self.odometry is None:
                self.odometry = RgbdOdometry(frame.intrinsics, self.config, self.initial_pose)
            step = self.odometry.track(frame.rgb, frame.depth)
            if self._timer is not None:
                self._timer.add("odometry", time.perf_counter() - t0)
            self.failures = self.odometry.failures
            frame.T_world_cam = step.pose
            self.timestamps.append(float(frame.timestamp))
            self.poses.append(step.pose)
            yield frame


# ---------------------------------------------------------------------- trajectory error


class AteResult(NamedTuple):
    """Absolute trajectory error after rigid alignment (metres)."""

    rmse: float
    mean: float
    median: float
    max: float
    errors: np.ndarray  # (N,) per-pose position error after alignment
    rotation: np.ndarray  # (3, 3) R of the alignment: aligned = R @ p + t
    translation: np.ndarray  # (3,)


def _positions(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 3 and a.shape[1:] == (4, 4):
        a = a[:, :3, 3]
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must be (N, 3) positions or (N, 4, 4) poses, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} has values that are not finite")
    return a


def align_rigid(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation ``R (3, 3)`` and translation ``t (3,)`` minimising ``sum |R @ source_i + t - target_i|^2``.

    Horn's / Umeyama's closed form without scale (as TUM's ``evaluate_ate.py``): SVD of the
    cross-covariance of the centred point sets, with the reflection case corrected.

    Args:
        source: ``(N, 3)`` points to move (the estimated positions).
        target: ``(N, 3)`` points to reach (the ground truth).

    >>> src = np.array([[0., 0, 0], [1, 0, 0], [0, 1, 0]]); dst = src[:, [1, 0, 2]] * [-1, 1, 1]
    >>> r, t = align_rigid(src, dst); bool(np.allclose(src @ r.T + t, dst))
    True
    """
    s = _positions(source, "source")
    d = _positions(target, "target")
    if s.shape != d.shape:
        raise InputError(f"source and target must have the same shape, got {s.shape} and {d.shape}")
    if len(s) < 1:
        raise InputError("need at least one point to align")
    ms, md = s.mean(axis=0), d.mean(axis=0)
    cov = (d - md).T @ (s - ms)  # sum_i d_i s_i^T
    u, _, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    r = u @ sign @ vt
    return r, md - r @ ms


def absolute_trajectory_error(estimate: np.ndarray, groundtruth: np.ndarray) -> AteResult:
    """ATE of TUM's ``evaluate_ate.py``: RMSE of positions after rigid alignment of the estimate to the ground truth.

    Args:
        estimate: ``(N, 3)`` positions or ``(N, 4, 4)`` poses (associated to the ground truth, same order).
        groundtruth: the same for the ground truth.
    """
    e = _positions(estimate, "estimate")
    g = _positions(groundtruth, "groundtruth")
    r, t = align_rigid(e, g)
    err = np.linalg.norm(e @ r.T + t - g, axis=1)
    return AteResult(float(np.sqrt(np.mean(err ** 2))), float(err.mean()), float(np.median(err)), float(err.max()),
                     err, r, t)


def write_tum_trajectory(path: PathLike, timestamps: Sequence[float], poses: Sequence[np.ndarray],
                         comment: str = "") -> Path:
    """Write ``timestamp tx ty tz qx qy qz qw`` lines (camera-to-world, TUM's ``groundtruth.txt`` format)."""
    from aom_torch.io._text import atomic_write_text

    lines = ["# camera-to-world trajectory" + (f": {comment}" if comment else ""), "# timestamp tx ty tz qx qy qz qw"]
    for t, p in zip(timestamps, poses):
        v = pose_to_tum(np.asarray(p, dtype=np.float64))
        lines.append(f"{float(t):.6f} " + " ".join(f"{x:.6f}" for x in v))
    atomic_write_text(path, "\n".join(lines) + "\n")
    return Path(path)
