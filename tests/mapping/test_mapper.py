import numpy as np

from aom_torch.config import config_from_dict
from aom_torch.mapping.mapper import Mapper
from aom_torch.mapping.objects import Observation


def _obs(cls, centre, t, rng, attrs=None, n=100, spread=0.25):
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
        m.add(_obs("sofa", [0, 0, 0.3], t, rng, attrs=[0.9, 0.1], spread=0.2))
    for t in range(4):
        m.add(_obs("sofa", [0.6, 0, 0.3], 10 + t, rng, attrs=[0.3, 0.6], spread=0.2))
    assert len(m.amap.objects) == 2
    # an observation that bridges both boxes joins the first and, on refit, the two merge
    m.add(_obs("sofa", [0.3, 0, 0.3], 20, rng, attrs=[0.5, 0.5], spread=0.25))
    m.add(_obs("sofa", [0.3, 0, 0.3], 21, rng, attrs=[0.5, 0.5], spread=0.25))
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


def _frames_of_two_chairs(rng, frames=9):
    """Per frame, the observations of two chairs 3 m apart (and a sparse stray cluster beside one)."""
    out = []
    for t in range(frames):
        a = np.concatenate([rng.uniform([-0.25, -0.25, 0.05], [0.25, 0.25, 0.9], size=(1500, 3)),
                            rng.uniform([0.9, 0.9, 0.5], [1.0, 1.0, 0.6], size=(3, 3))])
        b = rng.uniform([2.75, -0.25, 0.05], [3.25, 0.25, 0.9], size=(1500, 3))
        out.append([Observation("chair", float(t), t, (0, 0, 10, 10), a),
                    Observation("chair", t + 0.5, t, (0, 0, 10, 10), b)])
    return out


def _run(frames, background, **mapping):
    from aom_torch.config import Config

    cfg = Config()
    cfg.mapping.modeling_period = 3
    for k, v in mapping.items():
        setattr(cfg.mapping, k, v)
    m = Mapper(cfg, background=background)
    for obs in frames:
        m.apply_pending()               # what build_map does before each frame's observations
        for o in obs:
            m.add(o)
    m.finish()
    return m


def test_background_refits_give_the_map_of_refits_in_the_loop():
    """Refits in the worker thread (SciPy k-NN) against refits in the loop (Open3D k-NN), where a
    one-frame delay of the fit cannot change an assignment (two chairs 3 m apart)."""
    frames = _frames_of_two_chairs(np.random.default_rng(3))
    sync, bg = _run(frames, False), _run(frames, True)
    assert bg._executor is None, "finish() must stop the worker thread"
    assert [(o.id, o.number_of_observations, o.modeled) for o in bg.amap.objects] == \
        [(o.id, o.number_of_observations, o.modeled) for o in sync.amap.objects] == [(0, 9, True), (1, 9, True)]
    for a, b in zip(sync.amap.objects, bg.amap.objects):
        np.testing.assert_allclose(b.model.points, a.model.points)
        np.testing.assert_allclose(b.model.weights, a.model.weights)
    # the stray cluster 1 m off the first chair is an outlier of Alg. 5.3 in both
    assert sync.amap.objects[0].model.box.max[0] < 0.3


def test_a_model_whose_first_fit_is_running_still_takes_its_observations():
    """Until the worker's first fit is installed, Alg. 5.1 matches the boxes it consumed: no duplicate."""
    from aom_torch.config import Config

    cfg = Config()
    cfg.mapping.modeling_period = 2
    m = Mapper(cfg, background=True)
    rng = np.random.default_rng(4)
    for t in range(3):                   # no apply_pending in between: the first fit stays pending
        m.add(_obs("chair", [0, 0, 0.5], float(t), rng))
    assert len(m.amap.objects) == 1 and len(m._pending) == 1
    assert m.expire_tentative(1000.0) == 0, "a model being fitted is not tentative"
    assert m.apply_pending() == 1 and m.amap.objects[0].modeled
    assert len(m.amap.objects[0].observations) == 1
    m.close()
    assert m._executor is None


def test_background_maps_are_deterministic():
    frames = _frames_of_two_chairs(np.random.default_rng(5), frames=12)
    a, b = _run(frames, True), _run(frames, True)
    for x, y in zip(a.amap.objects, b.amap.objects):
        assert np.array_equal(x.model.points, y.model.points) and np.array_equal(x.model.weights, y.model.weights)


def test_coarse_refit_statistics_drop_the_stray_cluster_and_keep_the_chair():
    frames = _frames_of_two_chairs(np.random.default_rng(6))
    m = _run(frames, False, refit_stats_voxel=0.02)
    chair = m.amap.objects[0]
    assert chair.model.box.max[0] < 0.3 and chair.model.box.size[2] > 0.8
    # the chair's volume is 5 mm voxels of the kept 2 cm cells, not the cells themselves
    assert np.unique(np.floor(chair.model.points / 0.005), axis=0).shape[0] == len(chair.model.points)


def test_refit_stats_voxel_is_validated():
    import pytest

    from aom_torch.core.errors import ConfigError

    for bad in (-0.01, float("inf"), float("nan")):
        with pytest.raises(ConfigError, match="mapping.refit_stats_voxel"):
            config_from_dict({"mapping": {"refit_stats_voxel": bad}})


def test_refit_growth_schedule_doubles_the_period_up_to_the_cap_and_zero_keeps_every_k():
    def refits_at(cfg, n=130):
        m = Mapper(config_from_dict({"mapping": cfg}))
        seen = []
        m.on_refit = lambda o: seen.append(o.number_of_observations)
        rng = np.random.default_rng(3)
        for t in range(n):
            m.add(_obs("chair", [0, 0, 0.5], t, rng, n=60))
        return seen

    assert refits_at({"modeling_period": 10, "refit_growth": 0.0})[:5] == [10, 20, 30, 40, 50]
    # g = 1: the queue must hold as many observations as the model has fused: 10, 20, 40, 80, then the cap of 40
    assert refits_at({"modeling_period": 10, "refit_growth": 1.0, "refit_max_period": 40}) == [10, 20, 40, 80, 120]
    assert refits_at({"modeling_period": 10, "refit_growth": 0.5, "refit_max_period": 40})[:5] == [10, 20, 30, 45, 68]


def test_refit_growth_config_errors_name_the_key():
    import pytest

    from aom_torch.core.errors import ConfigError

    for bad, key in (({"refit_growth": -1.0}, "refit_growth"), ({"refit_max_period": 0}, "refit_max_period")):
        with pytest.raises(ConfigError, match=f"mapping.{key}"):
            config_from_dict({"mapping": bad}).validate()


def test_background_refits_are_installed_after_the_install_delay_and_in_order():
    cfg = config_from_dict({"mapping": {"modeling_period": 2, "refit_growth": 0.0}})
    m = Mapper(cfg, background=True, install_delay=2)
    rng = np.random.default_rng(4)
    installed = []
    m.on_refit = lambda o: installed.append((o.id, m._tick))
    try:
        for t in range(2):
            m.add(_obs("chair", [0, 0, 0.5], t, rng))
            m.add(_obs("sofa", [3, 0, 0.5], t + 0.5, rng))
        assert installed == [] and len(m._pending) == 2       # started while "frame 0" was mapped
        for _ in range(2):
            assert m.apply_due() == 0                         # frames 1 and 2: still running, no wait
        assert not any(o.modeled for o in m.amap.objects)
        assert m.apply_due() == 2                             # frame 3 = 0 + 1 + delay: both, in order
        assert [i for i, _ in installed] == [o.id for o in m.amap.objects] and all(o.modeled for o in m.amap.objects)
    finally:
        m.close()


def test_install_delay_zero_installs_at_the_next_frame():
    cfg = config_from_dict({"mapping": {"modeling_period": 2}})
    m = Mapper(cfg, background=True)
    rng = np.random.default_rng(5)
    try:
        for t in range(2):
            m.add(_obs("chair", [0, 0, 0.5], t, rng))
        assert m.apply_due() == 1 and m.amap.objects[0].modeled
    finally:
        m.close()


def _bar(cls, centre, t, rng, size, n=200):
    """Points filling a box of ``size`` (x, y, z) around ``centre``: a leg, a strip of wall."""
    return Observation(cls, t, int(t), (0, 0, 10, 10),
                       np.asarray(centre) + rng.uniform(-0.5, 0.5, size=(n, 3)) * np.asarray(size))


def test_a_model_too_small_for_its_class_stays_tentative_takes_its_views_and_expires():
    """mapping.plausible_size: a 'chair' of 4 x 4 x 45 cm (a leg) is fitted but not confirmed."""
    rng = np.random.default_rng(5)
    m = Mapper(config_from_dict({"mapping": {"modeling_period": 3, "tentative_timeout": 5.0}}))
    for t in range(7):
        m.add(_bar("chair", [1.0, 0.0, 0.4], t, rng, (0.04, 0.04, 0.45)))
    (leg,) = m.amap.objects
    assert not leg.modeled and leg.model.box is not None          # fitted twice, never confirmed
    assert "short horizontal side" in m.implausibility(leg)
    assert leg.number_of_observations == 7                       # its views intersect its box: one model
    assert m.amap.to_json_dict()["objects"] == []                # not exported
    m.add(_bar("chair", [4.0, 0.0, 0.45], 20.0, rng, (0.5, 0.5, 0.9)))   # 13 s later, elsewhere
    assert leg not in m.amap.objects and m.expired == 1


def test_a_partial_model_is_confirmed_once_it_reaches_the_plausible_size():
    rng = np.random.default_rng(6)
    m = Mapper(config_from_dict({"mapping": {"modeling_period": 2}}))
    for t in range(2):          # the top of a chair's back only: 45 x 5 x 15 cm
        m.add(_bar("chair", [0.0, 0.0, 0.8], t, rng, (0.45, 0.05, 0.15)))
    (obj,) = m.amap.objects
    assert not obj.modeled
    for t in range(2, 4):       # then the whole chair
        m.add(_bar("chair", [0.0, 0.15, 0.45], t, rng, (0.45, 0.45, 0.85), n=4000))
    assert m.amap.objects == [obj] and obj.modeled and obj.number_of_observations == 4


def test_plausible_size_zero_confirms_every_fitted_model():
    rng = np.random.default_rng(7)
    m = Mapper(config_from_dict({"mapping": {"modeling_period": 2, "plausible_size": 0}}))
    for t in range(2):
        m.add(_bar("chair", [1.0, 0.0, 0.4], t, rng, (0.04, 0.04, 0.45)))
    assert m.amap.objects[0].modeled


def test_size_implausibility_uses_the_up_axis_and_leaves_unbounded_classes_alone():
    from aom_torch.core.classes import MIN_CLASS_SIZE, size_implausibility

    assert size_implausibility("chair", (0.5, 0.5, 0.9), 1 / 3) == ""
    assert size_implausibility("chair", (0.5, 0.9, 0.5), 1 / 3, up_axis=1) == ""
    assert size_implausibility("chair", (0.5, 0.5, 0.2), 1 / 3).startswith("height 0.20 m < 0.25 m")
    assert size_implausibility("tvmonitor", (0.01, 0.7, 0.4), 1 / 3) == ""        # a thin panel
    assert size_implausibility("tvmonitor", (0.1, 0.1, 0.4), 1 / 3).startswith("long horizontal side")
    assert size_implausibility("bottle", (0.01, 0.01, 0.02), 1 / 3) == ""
    assert size_implausibility("stairway", (0.01, 0.01, 0.01), 1 / 3) == ""
    assert size_implausibility("chair", (0.01, 0.01, 0.01), 0) == ""
    assert set(MIN_CLASS_SIZE) == {"bottle", "chair", "sofa", "diningtable", "tvmonitor"}


def test_plausible_size_must_not_be_negative():
    import pytest

    from aom_torch.core.errors import ConfigError

    with pytest.raises(ConfigError, match="plausible_size"):
        config_from_dict({"mapping": {"plausible_size": -0.1}}).validate()


def _views_of(points_of_box, n=6, radius=2.5):
    """Cameras around the origin and the detection box that ``points_of_box`` projects to."""
    from aom_torch.core.geometry import invert_rigid, look_at
    from aom_torch.mapping.objects import ViewGeometry

    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    out = []
    for ang in np.linspace(0.2, np.pi - 0.2, n):
        Tcw = invert_rigid(look_at(np.array([radius * np.cos(ang), -radius * np.sin(ang), 0.8]), np.array([0.0, 0.0, 0.45])))
        c = points_of_box @ Tcw[:3, :3].T + Tcw[:3, 3]
        u, v = 300 * c[:, 0] / c[:, 2] + 160, 300 * c[:, 1] / c[:, 2] + 120
        box = (int(u.min()), int(v.min()), int(np.ceil(u.max())), int(np.ceil(v.max())))
        out.append(ViewGeometry(Tcw, K, 320, 240, box))
    return out


def test_a_model_covering_a_tenth_of_its_detection_boxes_stays_tentative():
    """mapping.view_coverage: the plant in front of a TV, inside the TV's boxes, is not a TV."""
    rng = np.random.default_rng(8)
    tv = np.array([[-0.5, -0.05, 0.8], [0.5, 0.05, 1.4]])                 # the detected object's extent
    plant = rng.uniform([-0.1, -1.1, 0.8], [0.1, -0.9, 1.0], size=(1500, 3))  # 20 cm, 1 m in front of it
    for coverage, expect in ((0.2, False), (0.0, True)):
        m = Mapper(config_from_dict({"mapping": {"modeling_period": 6, "view_coverage": coverage}}))
        for i, view in enumerate(_views_of(np.array([[x, y, z] for x in tv[:, 0] for y in tv[:, 1] for z in tv[:, 2]]))):
            m.add(Observation("tvmonitor", float(i), i, view.box2d, plant, view=view))
        (obj,) = m.amap.objects
        assert obj.modeled is expect, (coverage, m.implausibility(obj))
        if not expect:
            assert m.implausibility(obj).startswith("covers 0.")


def test_a_model_filling_its_detection_boxes_is_confirmed():
    rng = np.random.default_rng(9)
    chair = rng.uniform([-0.25, -0.25, 0.0], [0.25, 0.25, 0.9], size=(3000, 3))
    m = Mapper(config_from_dict({"mapping": {"modeling_period": 6}}))
    for i, view in enumerate(_views_of(chair)):
        m.add(Observation("chair", float(i), i, view.box2d, chair, view=view))
    (obj,) = m.amap.objects
    assert obj.modeled and m.implausibility(obj) == ""


def test_box_coverage_is_the_projected_rectangle_inside_the_box():
    from aom_torch.mapping.objects import ViewGeometry, box_coverage

    v = ViewGeometry(np.eye(4), np.array([[100.0, 0, 50], [0, 100, 50], [0, 0, 1]]), 100, 100, (40, 40, 60, 60))
    square = np.array([[-0.1, -0.1, 1.0], [0.1, 0.1, 1.0]])                 # projects onto the box exactly
    behind = np.array([[0.0, 0.0, -1.0]])
    assert box_coverage(square, [v]).tolist() == [1.0]
    assert box_coverage(np.concatenate([square * [1, 0.5, 1]]), [v]).tolist() == [0.5]
    assert box_coverage(behind, [v]).tolist() == [0.0]
    wide = np.array([[-1.0, -0.1, 1.0], [1.0, 0.1, 1.0]])                  # clipped to the image, then the box
    assert box_coverage(wide, [v]).tolist() == [1.0]


def test_view_coverage_outside_0_1_is_refused():
    import pytest

    from aom_torch.core.errors import ConfigError

    with pytest.raises(ConfigError, match="view_coverage"):
        config_from_dict({"mapping": {"view_coverage": 1.5}}).validate()


def _panel_and_wall_views(vote: float):
    """A 0.9 x 0.5 m screen (the object) 0.85 m before a wall, seen by 5 cameras; view 0's mask also
    holds a strip of the wall above it (a wrong depth segment). Depth by z-buffer."""
    from aom_torch.config import Config
    from aom_torch.core.geometry import backproject, invert_rigid, look_at, transform_points
    from aom_torch.mapping.objects import ViewCrop, ViewGeometry

    g = np.mgrid[-0.45:0.45:0.004, 0.2:0.7:0.004].reshape(2, -1).T
    panel = np.c_[g[:, 0], np.full(len(g), -0.25), g[:, 1]]
    g = np.mgrid[-3.0:3.0:0.006, 0:2.0:0.006].reshape(2, -1).T
    wall = np.c_[g[:, 0], np.full(len(g), 0.6), g[:, 1]]
    pts = np.concatenate([panel, wall])
    is_panel = np.arange(len(pts)) < len(panel)
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    cfg = Config()
    cfg.mapping.modeling_period = 5
    cfg.mapping.view_consistency = 0.0
    cfg.mapping.view_mask_vote = vote
    cfg.mapping.floor_clearance = 0.0
    cfg.reconstruction.outlier_std = 50.0        # the strip is sparser than the screen: no k-NN removal here
    m = Mapper(cfg)
    for i, a in enumerate(np.linspace(-0.5, 0.5, 5)):
        T = look_at(np.array([2.5 * np.sin(a), -2.5 * np.cos(a), 0.8]), np.array([0.0, 0.0, 0.45]))
        Tcw = invert_rigid(T)
        c = pts @ Tcw[:3, :3].T + Tcw[:3, 3]
        u = np.floor(300 * c[:, 0] / c[:, 2] + 160.5).astype(int)
        v = np.floor(300 * c[:, 1] / c[:, 2] + 120.5).astype(int)
        ok = (u >= 0) & (u < 320) & (v >= 0) & (v < 240)
        depth = np.full((240, 320), np.inf)
        np.minimum.at(depth, (v[ok], u[ok]), c[ok, 2])
        front = np.full((240, 320), -1)
        hit = ok & (c[:, 2] <= depth[np.clip(v, 0, 239), np.clip(u, 0, 319)] + 1e-9)
        front[v[hit], u[hit]] = np.flatnonzero(hit)
        depth[~np.isfinite(depth)] = 0.0
        pu, pv = u[is_panel & ok], v[is_panel & ok]
        box = (int(pu.min()) - 40, int(pv.min()) - 30, int(pu.max()) + 40, int(pv.max()) + 5)   # loose boxes
        mask = (front >= 0) & is_panel[np.maximum(front, 0)]
        if i == 0:                               # the wall above the screen in view 0's mask
            mask[box[1]:box[1] + 20, box[0]:box[2]] |= front[box[1]:box[1] + 20, box[0]:box[2]] >= len(panel)
        pc, _ = backproject(depth, K, mask)
        view = ViewGeometry(Tcw, K, 320, 240, box, ViewCrop.from_view(depth, mask, box))
        m.add(Observation("tvmonitor", float(i), i, box, transform_points(T, pc), view=view))
    (obj,) = m.amap.objects
    assert obj.modeled
    return obj


def test_mask_vote_drops_a_wall_strip_that_one_view_of_five_gave_the_object():
    kept = _panel_and_wall_views(0.0)
    voted = _panel_and_wall_views(0.5)
    wall_kept, wall_voted = (np.sum(o.model.points[:, 1] > 0.3) for o in (kept, voted))
    screen_kept, screen_voted = (np.sum(o.model.points[:, 1] < -0.2) for o in (kept, voted))
    assert wall_kept > 1000, "the wall strip was meant to be in the model without the vote"
    # what stays of it: the part seen by no other view inside its box (not judged) or by one (1 of 2)
    assert wall_voted < 0.35 * wall_kept
    assert screen_voted >= 0.99 * screen_kept and voted.model.box.size[0] > 0.85
