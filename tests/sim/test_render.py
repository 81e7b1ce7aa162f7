"""Renderer on a hand-made scene with known answers (depth, mask, colour, see-through glass)."""

import numpy as np
import pytest

from aom_torch.core.geometry import look_at
from aom_torch.core.types import CameraIntrinsics
from aom_torch.sim import mesh as M
from aom_torch.sim.attributes import PartRole
from aom_torch.sim.builder import PartBuilder
from aom_torch.sim.materials import MaterialLibrary, make_material
from aom_torch.sim.render import Renderer
from aom_torch.sim.rooms import Light, Room
from aom_torch.sim.world import build_world_arrays


def _scene(glass: bool = False):
    lib = MaterialLibrary()
    rng = np.random.default_rng(0)
    wall = PartBuilder(rng, lib)
    wall.box("wall", PartRole.STRUCTURE, wall.mat("paint", "white"), (0.1, 6.0, 3.0), (3.05, 0.0, 1.5), faces=("-x",))
    structure = M.SceneObject("structure", wall.parts, False)
    b = PartBuilder(rng, lib)
    red = lib.add(make_material(rng, "plastic", "red"))
    if glass:
        red = lib.add(make_material(rng, "glass_clear"))
    b.box("body", PartRole.BODY, red, (0.4, 0.6, 0.8), (0.0, 0.0, 0.0))
    obj = M.SceneObject("box", b.parts, True, T_world_obj=M.pose(None, (1.5, 0.0, 1.0)))
    room = Room("test", (6.0, 6.0, 3.0), structure=[structure], objects=[obj],
                lights=[Light(np.array([0.0, 0.0, 2.8]), np.ones(3), power=3.0, radius=0.1)], ambient=0.3)
    return build_world_arrays(room, lib, rng, sample_density=1000)


def test_depth_mask_and_colour_of_a_box_in_front_of_a_wall():
    w = _scene()
    K = CameraIntrinsics.kinect_default(160, 120)
    r = Renderer(w, K)
    T = look_at(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 1.0]))
    out = r.render(T)
    # the box's front face is the plane x = 1.3 (1.3 m ahead); the wall is at x = 3.0
    c = out.depth[60, 80]
    assert c == pytest.approx(1.3, abs=1e-5) and out.instance[60, 80] == 0
    assert out.depth[5, 5] == pytest.approx(3.0, abs=1e-4) and out.instance[5, 5] == -1
    # the mask is the projection of the face: half-width 0.3 m at 1.3 m -> 0.3 / 1.3 * fx pixels
    ys, xs = np.nonzero(out.instance == 0)
    fx = K.fx
    assert xs.min() == pytest.approx(K.cx - 0.3 / 1.3 * fx, abs=1.0)
    assert xs.max() == pytest.approx(K.cx + 0.3 / 1.3 * fx, abs=1.0)
    assert ys.min() == pytest.approx(K.cy - 0.4 / 1.3 * fx, abs=1.0)
    rgb = out.rgb_linear[60, 80]
    assert rgb[0] > 5 * rgb[1] and rgb[0] > 5 * rgb[2]
    assert out.cos_incidence[60, 80] == pytest.approx(1.0, abs=1e-3)
    assert not out.clear.any() and not out.ir_shadow[60, 80]
    # projector shadow: left of the box, on the wall
    assert out.ir_shadow[60, :int(xs.min())].any() and not out.ir_shadow[60, int(xs.max()) + 1:].any()


def test_clear_box_reports_the_wall_behind_it():
    w = _scene(glass=True)
    r = Renderer(w, CameraIntrinsics.kinect_default(160, 120))
    out = r.render(look_at(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 1.0])))
    assert out.clear[60, 80] and out.depth[60, 80] == pytest.approx(1.3, abs=1e-5)
    assert out.depth_behind[60, 80] == pytest.approx(3.0, abs=0.05)
