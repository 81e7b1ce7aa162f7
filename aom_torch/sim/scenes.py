"""Named scenes: a room type, what it must contain, how long the sequence is, how the camera moves,
and the sensor settings. ``aom sim --scene NAME`` and :func:`aom_torch.sim.generate_sequence`
take these names.

>>> "default" in list_scenes() and "stairs" in list_scenes()
True
>>> get_scene("default").room_type
'lounge'
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Optional

from aom_torch.core.classes import NONPARAMETRIC_CLASSES
from aom_torch.core.errors import InputError
from aom_torch.sim.groundtruth import DetectionConfig
from aom_torch.sim.noise import DepthNoiseConfig
from aom_torch.sim.render import RenderConfig
from aom_torch.sim.rooms import ROOM_TYPES
from aom_torch.sim.sensor import RgbSensorConfig
from aom_torch.sim.trajectory import TrajectoryConfig

__all__ = ["SceneSpec", "SCENES", "register_scene", "get_scene", "list_scenes"]


@dataclass(frozen=True)
class SceneSpec:
    """Everything that defines a simulated sequence except the seed and the image size."""

    name: str
    """Registry name."""
    room_type: str
    """A room type of :data:`aom_torch.sim.rooms.ROOM_TYPES`, or ``"random"`` (drawn from the seed)."""
    description: str = ""
    """One line for ``aom sim --list``."""
    num_frames: int = 120
    """Frames in the sequence."""
    fps: float = 30.0
    """Frame rate (timestamps are ``start_time + i / fps``)."""
    start_time: float = 1000.0
    """First timestamp, seconds."""
    required: dict = field(default_factory=dict)
    """Minimum counts of target classes, e.g. ``{"stairway": 1, "bottle": 2}``."""
    size: Optional[tuple] = None
    """Room size: ``(W, L, H)`` metres, or three ``(lo, hi)`` ranges; None = the room type's ranges."""
    stairs: Optional[dict] = None
    """Given stair parameters (``step_height``, ``step_depth``, ``width``, ``num_steps``, ``nosing``,
    ``style``; ``yaw``, ``x``, ``y`` place it explicitly)."""
    ceiling: Optional[bool] = None
    """Force a ceiling on or off (None: the room type's probability)."""
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    """Camera path."""
    depth_noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    """Kinect depth model."""
    rgb: RgbSensorConfig = field(default_factory=RgbSensorConfig)
    """Colour camera model."""
    render: RenderConfig = field(default_factory=RenderConfig)
    """Renderer settings."""
    detections: DetectionConfig = field(default_factory=DetectionConfig)
    """Synthetic detector."""

    def __post_init__(self) -> None:
        if self.room_type != "random" and self.room_type not in ROOM_TYPES:
            raise InputError(f"scene {self.name!r}: unknown room type {self.room_type!r}; known: "
                             f"{', '.join(ROOM_TYPES)}, random")
        if int(self.num_frames) < 1:
            raise InputError(f"scene {self.name!r}: num_frames must be >= 1, got {self.num_frames}")
        if not self.fps > 0:
            raise InputError(f"scene {self.name!r}: fps must be > 0, got {self.fps}")

    def replace(self, **changes) -> "SceneSpec":
        """A copy with some fields changed (``spec.replace(num_frames=10)``)."""
        return dataclasses.replace(self, **changes)


SCENES: dict[str, SceneSpec] = {}


def register_scene(spec: SceneSpec) -> SceneSpec:
    """Add (or replace) a named scene."""
    SCENES[spec.name] = spec
    return spec


def get_scene(name: str) -> SceneSpec:
    """The registered scene called ``name``."""
    if isinstance(name, SceneSpec):
        return name
    if name not in SCENES:
        raise InputError(f"unknown scene {name!r}; known scenes: {', '.join(SCENES)}")
    return SCENES[name]


def list_scenes() -> list[str]:
    """Names of the registered scenes."""
    return list(SCENES)


_ALL = {c: 1 for c in NONPARAMETRIC_CLASSES}

register_scene(SceneSpec(
    "default", "lounge",
    "lounge with a split-level stairway and at least one bottle, chair, sofa, dining table and TV (aom demo)",
    # 5 frames/s (a robot's keyframe rate) over 48 s: the tour reaches every target object
    # six steps (about 1 m of rise) and a camera 0.55-0.8 m up, as on a small robot: the step
    # nosings are depth edges from below the top step (Alg. 3.1 needs them)
    num_frames=240, fps=5.0, required={**_ALL, "stairway": 1}, stairs={"num_steps": 6},
    size=((6.2, 7.4), (5.4, 6.4), (2.6, 2.9)),
    trajectory=TrajectoryConfig(style="tour", height=(0.55, 0.8), speed=0.5, max_targets=8,
                                view_distance=(1.4, 3.0))))
register_scene(SceneSpec("office", "office", "office: desks, monitors, office chairs, shelves",
                         num_frames=150, fps=15.0, required={"tvmonitor": 1, "chair": 1}))
register_scene(SceneSpec("lounge", "lounge", "living room: sofas, armchairs, TV, coffee table, plants",
                         num_frames=150, fps=15.0, required={"sofa": 1}))
register_scene(SceneSpec("kitchen", "kitchen", "kitchen: counters, fridge, table and chairs, bottles",
                         num_frames=150, fps=15.0, required={"bottle": 2}))
register_scene(SceneSpec("corridor", "corridor", "corridor: doors, chairs or a bench, notice boards",
                         num_frames=150, fps=15.0, trajectory=TrajectoryConfig(style="line", speed=0.6)))
register_scene(SceneSpec("bedroom", "bedroom", "bedroom: bed, nightstands, wardrobe, sometimes desk and TV",
                         num_frames=150, fps=15.0))
register_scene(SceneSpec("diningroom", "diningroom", "dining room: a large table with chairs, bottles, sideboard",
                         num_frames=150, fps=15.0, required={"diningtable": 1, "chair": 2}))
register_scene(SceneSpec("stairwell", "stairwell", "stairwell: one flight to a landing, seen on a tour",
                         num_frames=150, fps=15.0, required={"stairway": 1},
                         trajectory=TrajectoryConfig(style="tour", height=(0.5, 1.2))))
register_scene(SceneSpec("stairs", "stairwell",
                         "stairwell flight seen from many distances and angles (stair modelling, chapter 3)",
                         num_frames=240, fps=15.0, required={"stairway": 1},
                         trajectory=TrajectoryConfig(style="orbit", height=(0.45, 1.0), speed=0.45)))
register_scene(SceneSpec("random", "random", "a room of a random type (drawn from the seed), for training data",
                         num_frames=60, fps=15.0))
