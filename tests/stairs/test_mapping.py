"""Stairways in the mapper: the 2 m centroid rule, refits every k, several stairways."""

import math

import numpy as np
import pytest

from aom_torch.config import config_from_dict
from aom_torch.mapping.mapper import Mapper
from aom_torch.mapping.objects import AttributedObjectMap, Observation
from aom_torch.stairs.mapping import StairwayFitter, StairwayMatcher, install_stairways, model_centroid
from aom_torch.stairs.scenes import StairSpec


def views(spec, n, seed=0, per_line=150, steps=None):
    """n observations, each a few noisy nosings of the flight (like one frame's detection)."""
    rng = np.random.default_rng(seed)
    ends = spec.nosings()
    out = []
    for k in range(n):
        chosen = steps or sorted(rng.choice(np.arange(2, spec.num_steps + 1), 4, replace=False))
        pts = []
        for i in chosen:
            a, b = ends[i - 1]
            t = rng.uniform(0, 1, per_line)
            pts.append(a + t[:, None] * (b - a) + rng.normal(0, 0.004, (per_line, 3)))
        out.append(Observation("stairway", float(k), k, (0, 0, 10, 10), np.concatenate(pts)))
    return out


A = StairSpec(0.17, 0.28, 1.1, 6, position=(0.0, 0.0), yaw=0.2)
B = StairSpec(0.19, 0.26, 0.9, 5, position=(8.0, 3.0), yaw=math.radians(-100))


@pytest.fixture
def mapper():
    m = Mapper(config_from_dict({"mapping": {"modeling_period": 5}}))
    install_stairways(m)
    return m


def test_matcher_joins_within_2_m_of_the_model_centroid():
    amap = AttributedObjectMap()
    obj = amap.new_object("stairway")
    obj.add_observation(Observation("stairway", 0, 0, (0, 0, 1, 1), np.zeros((10, 3))))
    match = StairwayMatcher(2.0)
    near = Observation("stairway", 1, 1, (0, 0, 1, 1), np.full((10, 3), 1.1))  # 1.9 m away
    far = Observation("stairway", 1, 1, (0, 0, 1, 1), np.full((10, 3), 1.2))  # 2.08 m away
    assert match(obj, near) and not match(obj, far)
    assert not match(obj, Observation("stairway", 1, 1, (0, 0, 1, 1), np.zeros((0, 3))))
    np.testing.assert_allclose(model_centroid(obj), 0.0)


def test_observations_of_two_stairways_make_two_models_fitted_every_k(mapper):
    for a, b in zip(views(A, 20, 1), views(B, 20, 2)):
        mapper.add(a)
        mapper.add(b)
    objs = mapper.amap.objects
    assert len(objs) == 2 and all(o.modeled and o.number_of_observations == 20 for o in objs)
    for obj, spec in zip(objs, (A, B)):
        p = obj.model.parameters
        assert p["step_height"] == pytest.approx(spec.step_height, abs=0.003)
        assert p["step_depth"] == pytest.approx(spec.step_depth, abs=0.003)
        assert p["width"] == pytest.approx(spec.width, abs=0.03)
        assert obj.model.traversable is True and obj.model.uncertainty["observations"] == 20
        assert math.cos(obj.model.box.yaw - spec.yaw) > 0.999
        assert len(obj.observations) == 0 and len(obj.model.points) < 20 * 600  # voxelised, bounded


def test_the_model_keeps_its_edge_cloud_voxelised_with_weights(mapper):
    obs = views(A, 5, 3)
    for o in obs:
        mapper.add(o)
    obj = mapper.amap.objects[0]
    assert obj.model.weights.sum() == pytest.approx(sum(len(o.points) for o in obs))
    assert len(obj.model.points) == len(obj.model.weights)


def test_a_stairway_seen_in_one_frame_stays_tentative_and_is_not_exported(mapper, tmp_path):
    mapper.add(views(A, 1, 4)[0])
    mapper.finish()
    obj = mapper.amap.objects[0]
    assert not obj.modeled and obj.number_of_observations == 1
    mapper.amap.save_json(tmp_path)
    assert AttributedObjectMap.load_json(tmp_path / "map.json").objects == []
    mapper.amap.save_json(tmp_path, include_tentative=True)
    (rec,) = AttributedObjectMap.load_json(tmp_path / "map.json").objects
    assert rec.modeled is False and rec.model.parameters == {}


def test_a_fit_without_steps_is_kept_and_judged_not_traversable(mapper):
    cfg = mapper.cfg
    obj = mapper.amap.new_object("stairway")
    obj.add_observation(views(A, 1, 5, per_line=20, steps=[2, 3])[0])
    StairwayFitter().fit(obj, cfg)
    assert "step_height" not in obj.model.parameters and "pitch_deg" in obj.model.parameters
    assert obj.model.traversable is False and "fewer than 2 step edges" in obj.model.traversable_reason


def test_an_unclimbable_stairway_is_reported_with_its_limit(mapper):
    steep = StairSpec(0.24, 0.25, 1.0, 6, position=(0.0, 0.0))
    for o in views(steep, 10, 6):
        mapper.add(o)
    obj = mapper.amap.objects[0]
    assert obj.model.traversable is False
    assert "step height 0.24" in obj.model.traversable_reason and "pitch 4" in obj.model.traversable_reason


def test_a_stairway_of_two_edges_stays_tentative_until_a_third_step_is_seen(mapper, tmp_path):
    # ten views of the same two nosings (a desk edge and what stands on it look like this): the
    # step dimensions are estimated, but two edges are no flight (Alg. 3.1 l. 9: multiple steps)
    for o in views(A, 10, 7, steps=[3, 4]):
        mapper.add(o)
    (obj,) = mapper.amap.objects
    assert "step_height" in obj.model.parameters and obj.model.uncertainty["steps"] == 2
    assert not obj.modeled and obj.model.traversable is False
    assert obj.model.traversable_reason == "no plausible flight yet: 2 supported step edges, a flight needs 3"
    mapper.amap.save_json(tmp_path)
    assert AttributedObjectMap.load_json(tmp_path / "map.json").objects == []
    # views of the whole flight: confirmed at the next refit, the same model
    for o in views(A, 5, 8):
        mapper.add(o)
    assert mapper.amap.objects == [obj] and obj.modeled and obj.model.traversable is True
    assert obj.number_of_observations == 15 and obj.model.uncertainty["steps"] >= 3


def test_an_unconfirmed_stairway_is_refitted_at_the_end_of_the_run(mapper):
    for o in views(A, 5, 9, steps=[3, 4]):
        mapper.add(o)
    for o in views(A, 3, 10, steps=[2, 3, 4, 5]):   # fewer than k: only finish() refits them
        mapper.add(o)
    (obj,) = mapper.amap.objects
    assert not obj.modeled and len(obj.observations) == 3
    mapper.finish()
    assert obj.modeled and obj.observations == []


def test_a_confirmed_stairway_stays_modeled(mapper):
    for o in views(A, 5, 11):
        mapper.add(o)
    (obj,) = mapper.amap.objects
    assert obj.modeled
    for o in views(A, 5, 12, steps=[3, 4]):   # later views add no new step: still a flight
        mapper.add(o)
    assert obj.modeled and obj.number_of_observations == 10
