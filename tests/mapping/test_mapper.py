import numpy as np

from aom_torch.config import config_from_dict
from aom_torch.mapping.mapper import Mapper
from aom_torch.mapping.objects import Observation


def _obs(cls, centre, t, rng, attrs=None, n=100, spread=0.1):
    return Observation(cls, t, int(t), (0, 0, 10, 10), np.asarray(centre) + rng.uniform(-spread, spread, size=(n, 3)),
                       attributes=attrs)


def test_observations_of_two_separate_chairs_make_two_models_refit_every_k():
    rng = np.random.default_rng(0)
    m = Mapper(config_from_dict({"mapping": {"modeling_period": 3}}))
    for t in range(6):
        m.add(_obs("chair", [0, 0, 0.5], t, rng))
        m.add(_obs("chair", [3, 0, 0.5], t + 0.5, rng))
    objs = m.amap.objects
    assert len(objs) == 2 and all(o.modeled for o in objs)
    assert [o.number_of_observations for o in objs] == [6, 6]
    np.testing.assert_allclose(objs[1].model.box.center, [3, 0, 0.5], atol=0.02)


def test_same_place_but_other_class_does_not_join():
    rng = np.random.default_rng(1)
    m = Mapper(config_from_dict({}))
    m.add(_obs("chair", [0, 0, 0], 0, rng))
    m.add(_obs("sofa", [0, 0, 0], 1, rng))
    assert [o.class_name for o in m.amap.objects] == ["chair", "sofa"]


def test_models_that_grow_into_each_other_are_merged_with_the_oad_weighted_by_counts():
    rng = np.random.default_rng(2)
    names = ("wood", "metal")
    m = Mapper(config_from_dict({"mapping": {"modeling_period": 2},
                                 "general": {"attributes": list(names)}}))
    for t in range(2):
        m.add(_obs("sofa", [0, 0, 0], t, rng, attrs=[0.9, 0.1], spread=0.2))
    for t in range(4):
        m.add(_obs("sofa", [0.6, 0, 0], 10 + t, rng, attrs=[0.3, 0.6], spread=0.2))
    assert len(m.amap.objects) == 2
    # an observation that bridges both boxes joins the first and, on refit, the two merge
    m.add(_obs("sofa", [0.3, 0, 0], 20, rng, attrs=[0.5, 0.5], spread=0.25))
    m.add(_obs("sofa", [0.3, 0, 0], 21, rng, attrs=[0.5, 0.5], spread=0.25))
    assert len(m.amap.objects) == 1 and len(m.merges) == 1
    o = m.amap.objects[0]
    assert o.number_of_observations == 8
    assert o.initial_observation == 0 and o.length_of_observation == 21
    expected = (2 * np.array([0.9, 0.1]) + 4 * np.array([0.3, 0.6]) + 2 * np.array([0.5, 0.5])) / 8
    np.testing.assert_allclose(o.model.oad.values, expected)


def test_box_consistency_drops_background_seen_in_one_view_only():
    """A model point outside the object's box in the other views is removed at the refit."""
    from aom_torch.config import Config
    from aom_torch.core.geometry import invert_rigid, look_at
    from aom_torch.mapping.mapper import Mapper
    from aom_torch.mapping.objects import Observation, ViewGeometry

    cfg = Config()
    cfg.mapping.modeling_period = 6
    cfg.reconstruction.outlier_std = 3.0
    rng = np.random.default_rng(0)
    chair = rng.uniform([-0.25, -0.25, 0.0], [0.25, 0.25, 0.9], size=(3000, 3))
    floor_behind = np.array([[0.0, 1.2, 0.0]]) + rng.uniform(-0.05, 0.05, size=(200, 3))  # only in view 0's mask
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    m = Mapper(cfg)
    for i, ang in enumerate(np.linspace(0, np.pi, 6)):
        eye = np.array([2.5 * np.cos(ang), -2.5 * np.sin(ang) if i else -2.5, 0.8])
        T = look_at(eye, np.array([0.0, 0.0, 0.45]))
        Tcw = invert_rigid(T)
        c = chair @ Tcw[:3, :3].T + Tcw[:3, 3]
        u, v = 300 * c[:, 0] / c[:, 2] + 160, 300 * c[:, 1] / c[:, 2] + 120
        box = (int(u.min()), int(v.min()), int(np.ceil(u.max())), int(np.ceil(v.max())))
        pts = np.concatenate([chair, floor_behind]) if i == 0 else chair
        m.add(Observation("chair", float(i), i, box, pts, view=ViewGeometry(Tcw, K, 320, 240, box)))
    (obj,) = m.amap.objects
    assert obj.modeled
    assert obj.model.box.max[1] < 0.4, "background behind the chair stayed in the model"
    assert obj.model.box.size[2] > 0.8


def test_tentative_models_not_seen_again_expire_and_modeled_ones_stay():
    from aom_torch.config import Config
    from aom_torch.mapping.mapper import Mapper
    from aom_torch.mapping.objects import Observation

    cfg = Config()
    cfg.mapping.modeling_period = 3
    cfg.mapping.tentative_timeout = 5.0
    m = Mapper(cfg)
    rng = np.random.default_rng(1)
    chair = lambda t: Observation("chair", t, int(t), (0, 0, 10, 10), rng.uniform(0, 0.5, (400, 3)))
    ghost = Observation("bottle", 0.0, 0, (0, 0, 5, 5), rng.uniform(3, 3.1, (400, 3)))
    m.add(ghost)                                # a false positive, never seen again
    for t in (0.0, 1.0, 2.0):
        m.add(chair(t))                         # modeled at t = 2
    assert [o.class_name for o in m.amap.objects] == ["bottle", "chair"]
    m.add(chair(10.0))
    assert [o.class_name for o in m.amap.objects] == ["chair"] and m.expired == 1
    m.add(chair(100.0))                         # a modeled object never expires
    assert len(m.amap.objects) == 1 and m.amap.objects[0].modeled
