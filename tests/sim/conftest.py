"""Shared fixtures of the simulator tests: one small scene rendered once per session."""

import numpy as np
import pytest

from aom_torch.sim import Simulator


@pytest.fixture(scope="session")
def small_sim():
    """The default scene (every target class and a stairway) at 160x120, 12 frames."""
    return Simulator("default", seed=3, width=160, height=120, num_frames=12)


@pytest.fixture(scope="session")
def small_frames(small_sim):
    return [small_sim.frame(i, keep_render=True) for i in range(0, len(small_sim), 3)]


@pytest.fixture(scope="session")
def mesh_scene(small_sim):
    """Open3D scene of the whole world, for point-to-surface distances."""
    return small_sim.renderer.scene


def world_points(depth: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    from aom_torch.core.geometry import backproject, transform_points

    pts, _ = backproject(depth, K)
    return transform_points(T, pts)
