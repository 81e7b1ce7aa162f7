"""StairwayHook as the mapping frame loop uses it: ``hook = StairwayHook(mapper)`` once, then
``hook(frame)`` for every frame; the stairway ends up in map.json per DESIGN.md."""

import json
import math

import numpy as np
import pytest

from aom_torch.config import config_from_dict
from aom_torch.core.errors import InputError
from aom_torch.core.types import Frame
from aom_torch.mapping.mapper import Mapper
from aom_torch.stairs.mapping import StairwayHook
from aom_torch.stairs.scenes import kinect_depth, robot_path


@pytest.fixture(scope="module")
def flight_frames(scene, spec, k640):
    rng = np.random.default_rng(3)
    centre, _, _ = spec.box()
    poses = robot_path(centre[:2], 12, rng, start_distance=4.0, end_distance=2.6, approach_yaw=math.pi)
    rgb = np.zeros((k640.height, k640.width, 3), np.uint8)
    return [Frame(rgb, kinect_depth(scene, T, k640, rng), k640, T, 0.1 * i, i) for i, T in enumerate(poses)]


def test_the_hook_models_the_flight_into_map_json(flight_frames, spec, tmp_path):
    mapper = Mapper(config_from_dict({"mapping": {"modeling_period": 4}}))
    hook = StairwayHook(mapper)
    models = [hook(f) for f in flight_frames]
    mapper.finish()
    assert hook.observer.frames == len(flight_frames) and hook.observer.detections >= 10
    assert sum(m is not None for m in models) == hook.observer.detections
    (obj,) = mapper.amap.objects
    assert obj.class_name == "stairway" and obj.modeled
    mapper.amap.save_json(tmp_path)
    (rec,) = json.loads((tmp_path / "map.json").read_text())["objects"]
    p, u = rec["parameters"], rec["uncertainty"]
    assert p["step_height"] == pytest.approx(spec.step_height, abs=0.01)
    assert p["step_depth"] == pytest.approx(spec.step_depth, abs=0.01)
    assert p["width"] == pytest.approx(spec.width, abs=0.05)
    assert p["pitch_deg"] == pytest.approx(spec.pitch_deg, abs=1.5)
    assert p["num_steps"] == spec.num_steps
    assert rec["traversable"] is True  # 19.6 cm, 37.7 deg, 96.5 cm: within the default robot profile
    assert set(u) >= {"step_height", "step_depth", "width", "pitch_deg", "observations"}
    assert u["observations"] == rec["observations"] == hook.observer.detections
    assert all(0 <= u[k] < 0.05 for k in ("step_height", "step_depth", "width"))
    # the box: first riser to the back of the top step, floor to the top nosing
    c, sz, _ = spec.box()
    np.testing.assert_allclose(rec["box"]["size"], sz, atol=0.06)
    np.testing.assert_allclose(rec["box"]["center"], c, atol=0.06)


def test_the_hook_installs_once_and_skips_frames_without_pose(flight_frames):
    mapper = Mapper(config_from_dict({}))
    hook = StairwayHook(mapper)
    f = flight_frames[0]
    assert hook(Frame(f.rgb, f.depth, f.intrinsics, None, 0.0, 0)) is None
    assert hook.observer.without_pose == 1 and not mapper.amap.objects
    bad = np.diag([1.0, 1.0, 2.0, 1.0])
    with pytest.raises(InputError, match="not a rigid transform"):
        hook(Frame(f.rgb, f.depth, f.intrinsics, bad, 0.0, 1))


def test_the_hook_models_the_default_scenes_stairway():
    """The simulator's default scene (six-step flight, camera 0.55-0.8 m up, as on a small robot):
    frames of its tour that look at the flight give a stairway model near the true parameters."""
    sim_seq = pytest.importorskip("aom_torch.sim.sequence")
    sim = sim_seq.Simulator("default", seed=0, width=320, height=240)
    cfg = config_from_dict({"mapping": {"modeling_period": 4}})
    mapper = Mapper(cfg)
    hook = StairwayHook(mapper)
    for i in range(126, 152, 2):
        f = sim.frame(i)
        hook(Frame(f.rgb, f.depth, sim.K, f.T_world_cam, f.timestamp, i))
    models = [o for o in mapper.amap.objects if o.modeled]
    assert len(models) == 1 and models[0].class_name == "stairway"
    p = models[0].model.parameters
    # ground truth of this scene (groundtruth.json of `aom sim --seed 0`): 15.7 cm, 28.9 cm, 28.6 deg
    assert abs(p["step_height"] - 0.157) < 0.01 and abs(p["step_depth"] - 0.289) < 0.015
    assert abs(p["pitch_deg"] - 28.6) < 2.0


def test_detect_in_a_worker_thread_then_add_equals_the_hook_call():
    """The frame loop runs ``hook.detect`` for the next frame in its prefetch thread and
    ``hook.add`` in the loop: the stairway model must be the one ``hook(frame)`` builds."""
    from concurrent.futures import ThreadPoolExecutor

    sim_seq = pytest.importorskip("aom_torch.sim.sequence")
    sim = sim_seq.Simulator("default", seed=0, width=320, height=240)
    frames = []
    for i in range(126, 146, 2):
        f = sim.frame(i)
        frames.append(Frame(f.rgb, f.depth, sim.K, f.T_world_cam, f.timestamp, i))
    cfg = config_from_dict({"mapping": {"modeling_period": 4}})
    plain, split = StairwayHook(Mapper(cfg)), StairwayHook(Mapper(cfg))
    for f in frames:
        plain(f)
    with ThreadPoolExecutor(1) as pool:
        futures = [pool.submit(split.detect, f) for f in frames]
        for f, fut in zip(frames, futures):
            split.add(f, fut.result())
    a, b = ([o for o in h.mapper.amap.objects if o.modeled] for h in (plain, split))
    assert len(a) == len(b) == 1
    assert a[0].model.parameters == b[0].model.parameters
    assert (plain.observer.frames, plain.observer.detections) == (split.observer.frames, split.observer.detections)
