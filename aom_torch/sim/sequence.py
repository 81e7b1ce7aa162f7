"""Frames in memory: build a scene from a spec and a seed, plan the camera path, render frames.

:class:`Simulator` is the low-level API for training-data generators that need no files;
:func:`aom_torch.sim.writer.generate_sequence` writes the same frames as a TUM folder.

Randomness: one :class:`numpy.random.SeedSequence` per seed; the world, the trajectory and the
sequence-level sensor settings get their own child streams, and every frame ``i`` its own
``SeedSequence([seed, i])`` children (depth noise, colour noise, detections). A frame is
therefore identical whether it is rendered alone, in order, or in another thread.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Iterator, Optional, Sequence, Union

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.core.types import CameraIntrinsics, Frame, make_detection
from aom_torch.sim.furnish import PlacementError, furnish_room
from aom_torch.sim.groundtruth import ObjectView, boxes_from_mask, frame_views, synth_detections
from aom_torch.sim.materials import MaterialLibrary
from aom_torch.sim.noise import kinect_depth
from aom_torch.sim.render import Renderer, RenderOutput
from aom_torch.sim.rooms import ROOM_TYPES
from aom_torch.sim.scenes import SceneSpec, get_scene
from aom_torch.sim.sensor import rgb_sensor
from aom_torch.sim.trajectory import Trajectory, TrajectoryError, plan_trajectory
from aom_torch.sim.world import World, build_world_arrays

__all__ = ["SimFrame", "Simulator", "build_world", "iter_frames"]

_ATTEMPTS = 12


@dataclass
class SimFrame:
    """One rendered frame with its ground truth.

    Attributes:
        index, timestamp: position in the sequence and time (seconds).
        rgb: ``(H, W, 3)`` uint8 colour (sensor model applied).
        depth: ``(H, W)`` float32 sensor depth, metres, 0 = invalid (Kinect model applied).
        depth_clean: ``(H, W)`` float32 exact depth z of the first surface, 0 = nothing.
        instance: ``(H, W)`` int32 object id, -1 = none (structure or nothing).
        parts: ``(H, W)`` int32 global part index, -1 = nothing.
        T_world_cam: ``(4, 4)`` ground-truth camera-to-world.
        T_world_cam_drifted: ``(4, 4)`` with odometry drift, or None.
        views: visible target objects (boxes from the mask, visibility).
        detections: synthetic detector output (``class``, ``box``, ``score``, ``object``).
    """

    index: int
    timestamp: float
    rgb: np.ndarray
    depth: np.ndarray
    depth_clean: np.ndarray
    instance: np.ndarray
    parts: np.ndarray
    T_world_cam: np.ndarray
    T_world_cam_drifted: Optional[np.ndarray]
    views: list[ObjectView]
    detections: list[dict]
    render: Optional[RenderOutput] = field(default=None, repr=False)

    @property
    def mask(self) -> np.ndarray:
        """``(H, W)`` uint16 label image: 0 = no object, id + 1 otherwise."""
        return (self.instance + 1).astype(np.uint16)

    def to_frame(self, intrinsics: CameraIntrinsics, drifted: bool = False) -> Frame:
        """The pipeline's :class:`~aom_torch.core.types.Frame` (with the detections)."""
        T = self.T_world_cam_drifted if (drifted and self.T_world_cam_drifted is not None) else self.T_world_cam
        f = Frame(self.rgb, self.depth, intrinsics, T, self.timestamp, self.index)
        f.detections = [make_detection(d["class"], d["box"], d["score"], intrinsics.width, intrinsics.height,
                                       self.timestamp) for d in self.detections]
        return f


def _draw_size(spec: SceneSpec, rng: np.random.Generator):
    if spec.size is None:
        return None
    vals = []
    for v in spec.size:
        vals.append(float(rng.uniform(v[0], v[1])) if isinstance(v, (tuple, list)) else float(v))
    return tuple(vals)


def _salt(name: str) -> int:
    """A stable number of a scene name, so that one seed gives different rooms in different scenes."""
    return zlib.crc32(name.encode("utf-8"))


def build_world(spec: Union[str, SceneSpec], seed: int = 0, edits: Optional[Sequence] = None) -> World:
    """Furnish and flatten the scene of ``spec`` for ``seed`` (retrying placements deterministically).

    ``edits``: optional scene edits (:mod:`aom_torch.sim.edits`) applied to the furnished room.
    """
    spec = get_scene(spec)
    ss = np.random.SeedSequence([int(seed), 0x5EED, _salt(spec.name)])
    last = None
    for attempt in range(_ATTEMPTS):
        rng = np.random.default_rng(ss.spawn(attempt + 1)[-1])
        room_type = spec.room_type
        if room_type == "random":
            names = sorted(ROOM_TYPES)
            room_type = names[int(rng.integers(0, len(names)))]
        lib = MaterialLibrary()
        try:
            room = furnish_room(rng, lib, room_type, spec.required, _draw_size(spec, rng), spec.stairs, spec.ceiling)
        except PlacementError as exc:
            last = exc
            continue
        if edits:
            from aom_torch.sim.edits import apply_edits

            apply_edits(room, lib, edits)
        return build_world_arrays(room, lib, rng)
    raise InputError(f"scene {spec.name!r} (seed {seed}): could not furnish the room after {_ATTEMPTS} attempts ({last})")


class Simulator:
    """A simulated sequence: world, camera path, and frames rendered on demand.

    Args:
        scene: a registered scene name or a :class:`~aom_torch.sim.scenes.SceneSpec`.
        seed: random seed (same seed, same sequence, byte for byte).
        noise_seed: another draw of the per-frame randomness (sensor noise, detections) for
            the same room and camera path (repeated trials, Table 5.1); None: from ``seed``.
        width, height: image size; the Kinect intrinsics (fx = fy = 525 at 640x480) are scaled.
        num_frames: override the scene's frame count.
        intrinsics: use these instead of the scaled Kinect default.
        edits: scene edits (:mod:`aom_torch.sim.edits`: move, remove, add objects) applied after
            the room is furnished; None: the scene as it is.

    >>> sim = Simulator("default", seed=0, width=64, height=48, num_frames=2)  # doctest: +SKIP
    >>> f = sim.frame(0); f.rgb.shape, f.depth.dtype                            # doctest: +SKIP
    ((48, 64, 3), dtype('float32'))
    """

    def __init__(self, scene: Union[str, SceneSpec] = "default", seed: int = 0, width: int = 640, height: int = 480,
                 num_frames: Optional[int] = None, intrinsics: Optional[CameraIntrinsics] = None,
                 noise_seed: Optional[int] = None, edits: Optional[Sequence] = None) -> None:
        spec = get_scene(scene)
        if num_frames is not None:
            if int(num_frames) < 1:
                raise InputError(f"num_frames must be >= 1, got {num_frames}")
            spec = spec.replace(num_frames=int(num_frames))
        if intrinsics is None:
            if int(width) < 8 or int(height) < 8:
                raise InputError(f"image size must be at least 8x8, got {width}x{height}")
            intrinsics = CameraIntrinsics.kinect_default(int(width), int(height))
        self.spec = spec
        self.seed = int(seed)
        self.noise_seed = None if noise_seed is None else int(noise_seed)
        self.K = intrinsics
        self.edits = tuple(edits) if edits else None
        self.world = build_world(spec, self.seed, self.edits)
        self.renderer = Renderer(self.world, intrinsics, spec.render)
        self.trajectory = self._plan()
        rs = np.random.default_rng(np.random.SeedSequence([self.seed, 0x0C0102]))
        self.wb_gains = (1.0 + spec.rgb.white_balance * rs.standard_normal(3)).astype(np.float32)
        self.drift_phase = float(rs.uniform(0, 2 * np.pi))

    def _plan(self) -> Trajectory:
        ss = np.random.SeedSequence([self.seed, 0x7A1, _salt(self.spec.name)])
        last = None
        for attempt in range(_ATTEMPTS):
            rng = np.random.default_rng(ss.spawn(attempt + 1)[-1])
            try:
                return plan_trajectory(self.world, self.renderer.scene, self.spec.num_frames, self.spec.fps,
                                       self.spec.trajectory, rng, t0=self.spec.start_time)
            except TrajectoryError as exc:
                last = exc
        raise InputError(f"scene {self.spec.name!r} (seed {self.seed}): no collision-free camera path ({last})")

    def __len__(self) -> int:
        return self.spec.num_frames

    @property
    def timestamps(self) -> np.ndarray:
        return self.trajectory.timestamps

    def frame(self, i: int, keep_render: bool = False) -> SimFrame:
        """Render frame ``i`` (0-based) with its ground truth."""
        if not 0 <= i < len(self):
            raise InputError(f"frame index {i} is out of range 0..{len(self) - 1}")
        T = self.trajectory.poses[i]
        key = [self.seed, int(i)] if self.noise_seed is None else [self.seed, int(i), 0x401, self.noise_seed]
        seeds = np.random.SeedSequence(key).spawn(4)
        r_render, r_depth, r_rgb, r_det = (np.random.default_rng(s) for s in seeds)
        out = self.renderer.render(T, r_render)
        spec = self.spec
        depth = kinect_depth(out.depth, out.cos_incidence, r_depth, spec.depth_noise, out.clear, out.depth_behind,
                             out.ir_shadow, out.ir_dropout)
        t = float(self.trajectory.timestamps[i])
        rgb = rgb_sensor(out.rgb_linear, r_rgb, spec.rgb, t - spec.start_time, self.wb_gains, self.drift_phase,
                         self._image_motion(i))
        views = frame_views(self.world, out.instance, out.visibility)
        clutter = boxes_from_mask(out.instance, [o.id for o in self.world.clutter])
        cboxes = [b for b, n in clutter.values() if n > 200 * (self.K.width / 640.0) ** 2]
        dets = synth_detections(views, self.K.width, self.K.height, r_det, spec.detections, cboxes)
        drifted = None if self.trajectory.poses_drifted is None else self.trajectory.poses_drifted[i]
        return SimFrame(i, t, rgb, depth, out.depth, out.instance, out.part, T, drifted, views, dets,
                        out if keep_render else None)

    def _image_motion(self, i: int) -> tuple[float, float]:
        """Image motion at the centre caused by the camera's rotation at frame ``i``, pixels per second."""
        P = self.trajectory.poses
        a, b = max(0, i - 1), min(len(P) - 1, i + 1)
        if a == b:
            return (0.0, 0.0)
        Rr = P[a][:3, :3].T @ P[b][:3, :3]  # rotation in the camera frame
        ang = np.arccos(np.clip((np.trace(Rr) - 1) / 2, -1, 1))
        if ang < 1e-9:
            return (0.0, 0.0)
        axis = np.array([Rr[2, 1] - Rr[1, 2], Rr[0, 2] - Rr[2, 0], Rr[1, 0] - Rr[0, 1]]) / (2 * np.sin(ang))
        w = axis * ang / ((b - a) / self.spec.fps)
        return (float(self.K.fx * w[1]), float(-self.K.fy * w[0]))

    def __iter__(self) -> Iterator[SimFrame]:
        for i in range(len(self)):
            yield self.frame(i)


def iter_frames(scene: Union[str, SceneSpec] = "default", seed: int = 0, num_frames: Optional[int] = None,
                width: int = 640, height: int = 480) -> Iterator[SimFrame]:
    """Frames of a simulated sequence, in memory (see :class:`Simulator`)."""
    yield from Simulator(scene, seed, width, height, num_frames)
