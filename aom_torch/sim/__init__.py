"""Synthetic RGB-D scenes with ground truth: the project's training and test data.

Rooms of a type (office, lounge, kitchen, corridor, bedroom, stairwell, dining room) furnished
with target objects built from parts (bottle, chair, sofa, diningtable, tvmonitor), stairways
of known parameters and clutter; procedural materials; ray-cast rendering (Open3D); Kinect-like
depth noise and colour sensor; robot-like camera paths; per-frame instance and part masks,
boxes, visibility and synthetic detections; per-object attributes (Table 1.1 and appendix A).

Entry points:
    * :func:`generate_sequence` - write a TUM RGB-D folder with ground truth;
    * :class:`Simulator` / :func:`iter_frames` - frames in memory;
    * :mod:`aom_torch.sim.scenes` - the named scenes (``list_scenes()``, ``get_scene(name)``).

>>> "default" in list_scenes()
True
"""

from aom_torch.sim.attributes import ATTRIBUTES
from aom_torch.sim.scenes import SCENES, SceneSpec, get_scene, list_scenes, register_scene
from aom_torch.sim.sequence import SimFrame, Simulator, build_world, iter_frames
from aom_torch.sim.stairs import StairParameters
from aom_torch.sim.writer import generate_sequence, write_sequence

__all__ = [
    "ATTRIBUTES", "SCENES", "SceneSpec", "SimFrame", "Simulator", "StairParameters", "build_world",
    "generate_sequence", "get_scene", "iter_frames", "list_scenes", "register_scene", "write_sequence",
]
