"""Fixtures of the stairway tests: rendered stair frames, cached per session (ray casting is
the slow part). Scene helpers live in :mod:`aom_torch.stairs.scenes`."""

import math

import numpy as np
import pytest

from aom_torch.config import Config, config_from_dict
from aom_torch.core.types import CameraIntrinsics
from aom_torch.stairs.scenes import Scene, StairSpec, box_mesh, camera_pose, kinect_depth

K640 = CameraIntrinsics.kinect_default()
SPEC = StairSpec(0.196, 0.254, 0.965, 6, position=(3.0, 0.0), yaw=0.0)


def stair_scene(spec: StairSpec = SPEC, wall: bool = True) -> Scene:
    s = Scene.with_floor()
    s.add_stairway(spec)
    if wall:
        x_wall = (spec.num_steps - 1) * spec.step_depth + spec.landing_depth
        s.add(box_mesh([x_wall, -3, 0], [x_wall + 0.1, 3, 3], yaw=spec.yaw, origin=(*spec.position, 0)))
    return s


@pytest.fixture(scope="session")
def k640() -> CameraIntrinsics:
    return K640


@pytest.fixture(scope="session")
def spec() -> StairSpec:
    return SPEC


@pytest.fixture(scope="session")
def cfg() -> Config:
    return config_from_dict({})


@pytest.fixture(scope="session")
def scene() -> Scene:
    return stair_scene()


@pytest.fixture(scope="session")
def front_view(scene):
    """Ideal and Kinect-like depth of the flight seen from 3 m, camera 0.5 m up, tilted 12 deg."""
    T = camera_pose([0.0, 0.2, 0.5], 0.0, math.radians(12))
    ideal = scene.render(T, K640)
    noisy = kinect_depth(scene, T, K640, np.random.default_rng(0))
    return T, ideal, noisy
