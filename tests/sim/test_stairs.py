"""Stair parameters recomputed from the generated geometry equal the requested ones."""

import math

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.sim import StairParameters
from aom_torch.sim.materials import MaterialLibrary
from aom_torch.sim.stairs import build_stairway, stair_box, step_edges


def _measure(obj):
    """Step height/depth, width and count from the tread vertices (stair frame recovered from the pose)."""
    T = obj.T_world_obj
    Tinv = np.linalg.inv(T)
    tops, fronts, ys = [], [], []
    for p in obj.parts:
        if not p.name.startswith("tread_"):
            continue
        v = p.mesh.transformed(T).vertices
        vl = v @ Tinv[:3, :3].T + Tinv[:3, 3]
        tops.append(vl[:, 2].max())
        fronts.append(vl[:, 0].min())
        ys.append((vl[:, 1].min(), vl[:, 1].max()))
    order = np.argsort(tops)
    tops, fronts = np.asarray(tops)[order], np.asarray(fronts)[order]
    return {"step_height": float(np.mean(np.diff(tops))) if len(tops) > 1 else float(tops[0]),
            "first_rise": float(tops[0]),
            "step_depth": float(np.mean(np.diff(fronts))) if len(fronts) > 1 else None,
            "width": float(np.mean([b - a for a, b in ys])), "num_steps": len(tops),
            "nosing": float(-fronts[0])}


@pytest.mark.parametrize("h,d,w,n,nos,style,yaw", [
    (0.172, 0.257, 0.977, 5, 0.0, "solid", 0.21),
    (0.18, 0.28, 1.2, 12, 0.025, "solid", -2.0),
    (0.15, 0.30, 0.9, 3, 0.02, "open", math.pi / 2),
])
def test_tread_geometry_gives_back_the_requested_parameters(h, d, w, n, nos, style, yaw):
    p = StairParameters(step_height=h, step_depth=d, width=w, num_steps=n, nosing=nos, style=style, yaw=yaw,
                        x=1.5, y=-0.4)
    obj = build_stairway(np.random.default_rng(1), MaterialLibrary(), p)
    m = _measure(obj)
    assert m["num_steps"] == n
    assert m["step_height"] == pytest.approx(h, abs=1e-6) and m["first_rise"] == pytest.approx(h, abs=1e-6)
    assert m["step_depth"] == pytest.approx(d, abs=1e-6)
    assert m["width"] == pytest.approx(w, abs=1e-6)
    assert m["nosing"] == pytest.approx(nos, abs=1e-6)
    gt = p.ground_truth()
    assert gt["height"] == pytest.approx(n * h) and gt["depth"] == pytest.approx(n * d)
    assert gt["pitch_deg"] == pytest.approx(math.degrees(math.atan(h / d)))


def test_flight_box_spans_first_riser_to_top_step_and_floor_to_top():
    p = StairParameters(step_height=0.17, step_depth=0.28, width=1.1, num_steps=6, yaw=0.7, x=2.0, y=3.0)
    box = stair_box(p)
    assert box["size"] == pytest.approx([6 * 0.28, 1.1, 6 * 0.17])
    assert box["yaw_deg"] == pytest.approx(math.degrees(0.7))
    c = np.array(box["center"])
    fwd = np.array([math.cos(0.7), math.sin(0.7), 0.0])
    assert c == pytest.approx(np.array([2.0, 3.0, 0.0]) + fwd * 6 * 0.28 / 2 + [0, 0, 6 * 0.17 / 2])
    obj = build_stairway(np.random.default_rng(0), MaterialLibrary(), p)
    Tinv = np.linalg.inv(obj.T_world_obj)
    treads = [q for q in obj.parts if q.role.value == "tread"]
    v = np.concatenate([q.mesh.vertices for q in treads])
    assert v[:, 2].max() == pytest.approx(6 * 0.17) and v[:, 0].max() == pytest.approx(6 * 0.28)
    e = step_edges(p)
    assert e.shape == (6, 2, 3) and e[-1, 0, 2] == pytest.approx(6 * 0.17)
    # the edges lie on a plane of the requested pitch
    el = e.reshape(-1, 3) @ Tinv[:3, :3].T + Tinv[:3, 3]
    slope = np.polyfit(el[:, 0], el[:, 2], 1)[0]
    assert math.degrees(math.atan(slope)) == pytest.approx(p.pitch_deg, abs=1e-6)


def test_stairwell_ground_truth_reports_the_requested_stairs():
    from aom_torch.sim.furnish import furnish_room
    from aom_torch.sim.world import build_world_arrays

    lib = MaterialLibrary()
    rng = np.random.default_rng(5)
    req = {"step_height": 0.175, "step_depth": 0.29, "width": 1.1, "num_steps": 9}
    room = furnish_room(rng, lib, "stairwell", stairs=req)
    w = build_world_arrays(room, lib, rng, sample_density=2000)
    st = [o for o in w.targets if o.category == "stairway"]
    assert len(st) == 1
    gt = st[0].obj.meta["parameters"]
    for k, v in req.items():
        assert gt[k] == pytest.approx(v)
    m = _measure(st[0].obj)
    assert m["step_height"] == pytest.approx(0.175, abs=1e-6) and m["step_depth"] == pytest.approx(0.29, abs=1e-6)
    assert st[0].attributes["furniture_leg"] == 0 and st[0].aabb[0][2] == pytest.approx(0.0, abs=0.06)


def test_out_of_range_stair_parameters_are_refused_with_the_name():
    with pytest.raises(InputError, match="step_height"):
        StairParameters(step_height=0.5)
    with pytest.raises(InputError, match="style"):
        StairParameters(style="spiral")
