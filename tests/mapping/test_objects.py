import json

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.mapping.objects import AttributedObjectMap, Box3D, Observation


def _map(tmp_path):
    amap = AttributedObjectMap(attribute_names=("wood", "metal", "shiny"))
    chair = amap.new_object("chair")
    rng = np.random.default_rng(0)
    chair.add_observation(Observation("chair", 10.0, 0, (1, 2, 30, 40), rng.uniform(size=(50, 3))))
    chair.add_observation(Observation("chair", 12.5, 5, (1, 2, 30, 40), rng.uniform(size=(50, 3))))
    chair.model.points = rng.uniform(size=(80, 3))
    chair.model.weights = rng.integers(1, 5, size=80).astype(float)
    chair.model.box = Box3D.from_points(chair.model.points)
    chair.model.oad.update([0.7, 0.2, 0.4])
    chair.modeled = True
    stairs = amap.new_object("stairway")
    stairs.modeled = True
    stairs.number_of_observations = 80
    stairs.model.box = Box3D([3, 1, 0.43], [1.28, 0.977, 0.86], np.radians(12))
    stairs.model.parameters = {"step_height": 0.172, "step_depth": 0.257, "width": 0.977, "height": 0.86,
                               "depth": 1.28, "pitch_deg": 34.0, "num_steps": 5}
    stairs.model.traversable = True
    tentative = amap.new_object("bottle")
    tentative.add_observation(Observation("bottle", 11.0, 2, (0, 0, 3, 3), rng.uniform(size=(5, 3))))
    return amap


def test_map_json_has_the_design_schema(tmp_path):
    amap = _map(tmp_path)
    amap.save_json(tmp_path)
    data = json.loads((tmp_path / "map.json").read_text())
    assert data["frame"] == "world"
    chair, stairs = data["objects"]
    assert chair["class"] == "chair" and chair["observations"] == 2
    assert set(chair["box"]) == {"center", "size"} and chair["points"] == "objects/0.ply"
    assert chair["attributes"] == {"wood": 0.7, "metal": 0.2, "shiny": 0.4}
    assert chair["length_of_observation"] == 2.5
    assert stairs["box"]["yaw_deg"] == pytest.approx(12.0)
    assert stairs["parameters"]["num_steps"] == 5 and stairs["traversable"] is True
    assert (tmp_path / "objects" / "0.ply").is_file()
    assert all(o["class"] != "bottle" for o in data["objects"]), "tentative objects need --all"


def test_map_json_round_trip_keeps_boxes_points_weights_and_attributes(tmp_path):
    amap = _map(tmp_path)
    amap.save_json(tmp_path, include_tentative=True)
    back = AttributedObjectMap.load_json(tmp_path / "map.json")
    assert [o.class_name for o in back.objects] == ["chair", "stairway", "bottle"]
    c0, c1 = amap.objects[0], back.objects[0]
    np.testing.assert_allclose(c1.model.points, c0.model.points, atol=1e-6)
    np.testing.assert_allclose(c1.model.weights, c0.model.weights)
    np.testing.assert_allclose(c1.model.box.center, c0.model.box.center, atol=1e-6)
    np.testing.assert_allclose(c1.model.oad.values, c0.model.oad.values)
    assert c1.model.oad.count == 1 and c1.number_of_observations == 2
    assert back.objects[1].model.box.yaw == pytest.approx(np.radians(12))
    assert back.objects[1].model.parameters == amap.objects[1].model.parameters
    assert back.objects[2].modeled is False
    assert back.next_id == 3
    back.save_json(tmp_path / "again", include_tentative=True)
    assert json.loads((tmp_path / "again" / "map.json").read_text()) == json.loads((tmp_path / "map.json").read_text())


@pytest.mark.parametrize("path", ["../../etc/passwd", "/etc/passwd", "objects/../../x.ply"])
def test_point_cloud_paths_outside_the_map_folder_are_refused(tmp_path, path):
    (tmp_path / "map.json").write_text(json.dumps(
        {"frame": "world", "objects": [{"id": 0, "class": "chair", "points": path}]}))
    with pytest.raises(InputError, match="refusing point-cloud path"):
        AttributedObjectMap.load_json(tmp_path / "map.json")


def test_symlink_leading_outside_the_map_folder_is_refused(tmp_path):
    (tmp_path / "m").mkdir()
    (tmp_path / "secret.ply").write_text("x")
    (tmp_path / "m" / "0.ply").symlink_to(tmp_path / "secret.ply")
    (tmp_path / "m" / "map.json").write_text(json.dumps(
        {"objects": [{"id": 0, "class": "chair", "points": "0.ply"}]}))
    with pytest.raises(InputError, match="outside"):
        AttributedObjectMap.load_json(tmp_path / "m" / "map.json")


@pytest.mark.parametrize("text,match", [
    ("{", "not valid JSON"),
    ('{"objects": 3}', "'objects' list"),
    ('{"objects": [{"id": 0, "class": "giraffe"}]}', "known 'class'"),
    ('{"objects": [{"id": 0, "class": "chair"}, {"id": 0, "class": "sofa"}]}', "duplicate id"),
    ('{"objects": [{"id": 0, "class": "chair", "box": {"center": [0, 0], "size": [1, 1, 1]}}]}', "box.center"),
    ('{"objects": [{"id": 0, "class": "chair", "attributes": {"wood": 3}}]}', "attributes"),
])
def test_malformed_map_json_is_a_one_line_error_naming_the_file(tmp_path, text, match):
    (tmp_path / "map.json").write_text(text)
    with pytest.raises(InputError, match=match) as info:
        AttributedObjectMap.load_json(tmp_path / "map.json")
    assert "map.json" in str(info.value) and "\n" not in str(info.value)


def test_box_intersection_is_symmetric_and_handles_touching_and_yaw():
    a = Box3D([0, 0, 0], [2, 2, 2])
    assert a.intersects(Box3D([2, 0, 0], [2, 2, 2]))  # touching faces
    assert not a.intersects(Box3D([2.01, 0, 0], [2, 2, 2]))
    yawed = Box3D([1.8, 0, 0], [2, 0.2, 1], np.radians(90))  # thin along x once turned
    assert not a.intersects(yawed) and not yawed.intersects(a)
    assert a.intersects(Box3D([1.8, 0, 0], [2, 0.2, 1]))


def test_box_from_points_equals_numpys_min_and_max():
    """Box3D.from_points takes the bounds from a kernel: the same box as numpy's min / max, bit
    for bit, for clouds with exact and signed zeros at the extremes, and the same error for NaN."""
    from aom_torch.core.errors import InputError
    from aom_torch.mapping.objects import Box3D

    rng = np.random.default_rng(3)
    clouds = [rng.normal(size=(n, 3)) * rng.uniform(0.01, 10) + rng.normal(size=3) for n in (1, 2, 7, 1000)]
    z = rng.normal(size=(50, 3))
    z[[3, 9], 0] = 0.0
    z[[4, 10], 1] = -0.0
    z[:, 2] = np.abs(z[:, 2])
    z[[5, 6], 2] = [-0.0, 0.0]
    clouds += [z, -z, np.zeros((4, 3)), np.full((3, 3), -0.0), rng.normal(size=(20, 3)).astype(np.float32)]
    for pts in clouds:
        box = Box3D.from_points(pts)
        p = np.asarray(pts, dtype=np.float64)
        lo, hi = p.min(axis=0), p.max(axis=0)
        assert box.center.tobytes() == ((lo + hi) / 2).tobytes() and box.size.tobytes() == (hi - lo).tobytes()
    bad = clouds[3].copy()
    bad[7, 1] = np.nan
    with pytest.raises(InputError):
        Box3D.from_points(bad)


def _plane_view(tx: float):
    """A camera at (tx, 0, 0) looking along +z at the wall z = 2 (sensor depth 2 everywhere)."""
    from aom_torch.mapping.objects import ViewGeometry

    K = np.array([[100.0, 0, 50], [0, 100, 40], [0, 0, 1]])
    T = np.eye(4)
    T[0, 3] = -tx                                  # world -> camera
    return ViewGeometry(T, K, 100, 80, (10, 10, 90, 70)), np.full((80, 100), 2.0, np.float32)


def test_mask_votes_count_the_views_that_see_a_point_and_hold_it_in_their_masks():
    from aom_torch.mapping.objects import ViewCrop, mask_votes

    rng = np.random.default_rng(0)
    views, crops = [], []
    for tx, split in ((0.0, 50), (0.3, 30), (-0.3, 70)):
        v, depth = _plane_view(tx)
        mask = np.zeros_like(depth, dtype=bool)
        mask[:, :split] = True                     # each view's mask: the image left of its column
        depth[:, 95:] = 0                          # no depth at the right edge
        views.append(v)
        crops.append(ViewCrop.from_view(depth, mask, v.box2d))
    # points on the wall, in front of it (seen by no view: the sensor sees the wall behind) and behind
    pts = np.concatenate([np.c_[rng.uniform(-0.8, 0.8, (300, 2)), np.full(300, 2.0)],
                          np.c_[rng.uniform(-0.8, 0.8, (50, 2)), np.full(50, 1.5)],
                          np.c_[rng.uniform(-0.8, 0.8, (50, 2)), np.full(50, 2.5)]])
    seen, inside = mask_votes(pts, views, crops, tol=0.02, tol_z2=0.0)
    # reference: each point and view by hand
    ref_seen, ref_in = np.zeros(len(pts), int), np.zeros(len(pts), int)
    for v, (tx, split) in zip(views, ((0.0, 50), (0.3, 30), (-0.3, 70))):
        for i, (x, y, z) in enumerate(pts):
            u, r = int(np.floor(100 * (x - tx) / z + 50.5)), int(np.floor(100 * y / z + 40.5))
            if 10 <= u < 90 and 10 <= r < 70 and u < 95 and abs(z - 2.0) <= 0.02:
                ref_seen[i] += 1
                ref_in[i] += u < split
    assert seen.tolist() == ref_seen.tolist() and inside.tolist() == ref_in.tolist()
    assert seen[:300].max() == 3 and seen[300:].max() == 0 and 0 < inside[:300].sum() < seen[:300].sum()
    # a view without a crop counts for nothing; mismatched lists are refused by name
    assert np.array_equal(mask_votes(pts, views + [views[0]], crops + [None])[0], mask_votes(pts, views, crops)[0])
    with pytest.raises(InputError, match="mask_votes: 3 views but 2 crops"):
        mask_votes(pts, views, crops[:2])
    with pytest.raises(InputError, match=r"view crop: depth \(80, 100\) and mask \(80, 99\)"):
        ViewCrop.from_view(np.ones((80, 100)), np.ones((80, 99), bool), (0, 0, 5, 5))


def test_box_consistency_occlusion_a_point_hidden_behind_the_view_depth_is_not_seen():
    """One camera at the origin looking along +z; the box holds the left half of the image. A point
    on the right at 3 m behind a surface measured at 2 m is hidden: it does not count against the
    box; at 2 m (the measured surface) or in front of it the view sees it. Invalid depth hides
    nothing."""
    from aom_torch.mapping.objects import ViewDepth, ViewGeometry, box_consistency

    K = np.array([[100.0, 0, 50], [0, 100, 50], [0, 0, 1]])
    depth = np.full((100, 100), 2.0)
    depth[:, 90:] = 0.0                                  # no depth at the right edge
    v = ViewGeometry(np.eye(4), K, 100, 100, (0, 0, 50, 100), depth=ViewDepth.from_frame(depth, 4))
    pts = np.array([[0.6, 0, 3.0],       # right, 1 m behind the measured 2 m: hidden
                    [0.4, 0, 2.0],       # right, on the measured surface: seen, outside the box
                    [0.3, 0, 1.0],       # right, in front of it: seen
                    [-0.6, 0, 3.0],      # left, hidden (inside the box, but not seen either)
                    [1.35, 0, 3.0]])     # pixel 95: invalid depth, seen
    seen, inside = box_consistency(pts, [v], 0.0, occlusion=0.03, occlusion_z2=0.01)
    assert seen.tolist() == [0, 1, 1, 0, 1] and inside.tolist() == [0, 0, 0, 0, 0]
    plain, _ = box_consistency(pts, [v], 0.0)
    assert plain.tolist() == [1, 1, 1, 1, 1]
    # within the tolerance (3 cm + 0.01 x 2^2 = 7 cm behind 2 m) a point is still seen
    near = box_consistency(np.array([[0.4, 0, 2.06], [0.4, 0, 2.08]]), [v], 0.0, occlusion=0.03, occlusion_z2=0.01)[0]
    assert near.tolist() == [1, 0]
    with pytest.raises(Exception, match="step"):
        ViewDepth.from_frame(depth, 0)
