"""Map-against-ground-truth evaluation: one-to-one matching and what the map can be expected to hold."""

import math

import numpy as np

from aom_torch.cli.demo_cmd import compare_with_ground_truth
from aom_torch.mapping.evaluation import detections_per_object, evaluate_map
from aom_torch.mapping.objects import AttributedObjectMap, Box3D


def _gt_object(oid, cls, center, size, yaw_deg=None):
    box = {"center": list(center), "size": list(size)}
    if yaw_deg is not None:
        box["yaw_deg"] = yaw_deg
    return {"id": oid, "class": cls, "box": box}


def _scene(detected: dict[int, int], visible: dict[int, int] = {}):
    """Two bottles 0.5 m apart on a shelf, a third one high up, a stairway; ``detected[id]``
    frames with a true detection of the object, ``visible[id]`` frames showing it."""
    objects = [_gt_object(0, "bottle", (1.0, 2.0, 0.9), (0.08, 0.08, 0.25)),
               _gt_object(1, "bottle", (1.5, 2.0, 0.9), (0.08, 0.08, 0.25)),
               _gt_object(2, "bottle", (3.0, 5.0, 2.1), (0.06, 0.06, 0.22)),
               _gt_object(3, "stairway", (5.0, 1.0, 0.5), (1.7, 1.2, 1.0), yaw_deg=90.0)]
    n = max([0, *detected.values(), *visible.values()])
    frames = []
    for t in range(n):
        dets = [{"class": "bottle", "box": [0, 0, 10, 10], "score": 0.8, "object": i}
                for i, k in detected.items() if t < k]
        dets.append({"class": "chair", "box": [0, 0, 50, 50], "score": 0.4, "object": None})  # a false positive
        views = [{"id": i, "class": "stairway", "box": [0, 0, 9, 9], "pixels": 81 if t < k else 0}
                 for i, k in visible.items()]
        frames.append({"index": t, "timestamp": float(t), "detections": dets, "objects": views})
    return {"objects": objects, "frames": frames}


def _map(*objects):
    """A map of modeled objects: (class, centre, size[, yaw_deg])."""
    amap = AttributedObjectMap()
    for cls, c, s, *yaw in objects:
        o = amap.new_object(cls)
        o.modeled = True
        o.model.box = Box3D(np.asarray(c, float), np.asarray(s, float), math.radians(yaw[0]) if yaw else 0.0)
    return amap


def test_detections_per_object_counts_true_detections_and_the_frames_showing_a_stairway():
    gt = _scene({0: 12, 1: 30}, {3: 17})
    assert detections_per_object(gt) == {0: 12, 1: 30, 2: 0, 3: 17}
    assert detections_per_object({"objects": gt["objects"]}) is None


def test_an_object_never_detected_is_not_expected_in_the_map():
    """The demo's case: a bottle on top of a bookshelf is never detected; the map holds every
    other object once, which is all a map built from these detections can hold."""
    gt = _scene({0: 12, 1: 30}, {3: 40})
    amap = _map(("bottle", (1.01, 2.0, 0.9), (0.08, 0.08, 0.24)), ("bottle", (1.5, 2.02, 0.9), (0.08, 0.08, 0.25)),
                ("stairway", (5.0, 1.05, 0.5), (1.7, 1.2, 1.0), 90.0))
    ev = evaluate_map(amap.objects, gt, min_detections=10)
    assert [r.map_id for r in ev.rows] == [0, 1, None, 2]
    assert [r.gt_id for r in ev.unobservable] == [2] and not ev.missed and not ev.extra and ev.complete
    assert np.allclose([ev.rows[0].centre_error, ev.rows[1].centre_error, ev.rows[3].centre_error],
                       [0.01, 0.02, 0.05])
    text = compare_with_ground_truth(amap, gt, 10)
    assert "3 modeled objects for 3 ground-truth objects" in text
    assert "missed 0, extra 0" in text and "bottle #2" in text


def test_fewer_detections_than_a_model_needs_make_an_object_unobservable():
    gt = _scene({0: 9, 1: 10})
    ev = evaluate_map(_map(("bottle", (1.5, 2.0, 0.9), (0.08, 0.08, 0.25))).objects, gt, min_detections=10)
    assert [r.observable for r in ev.rows[:3]] == [False, True, False]
    assert ev.complete and [r.map_id for r in ev.rows[:3]] == [None, 0, None]
    # the stairway of this ground truth is never in view either
    assert not ev.rows[3].observable and len(ev.expected) == 1


def test_one_modeled_object_matches_one_ground_truth_object():
    """Two observable bottles 0.5 m apart and one model on the first: the second is missed, not
    matched to the same model again."""
    gt = _scene({0: 20, 1: 20})
    ev = evaluate_map(_map(("bottle", (1.0, 2.0, 0.9), (0.08, 0.08, 0.25))).objects, gt)
    assert [r.map_id for r in ev.rows[:2]] == [0, None]
    assert [r.gt_id for r in ev.missed] == [1] and not ev.complete


def test_a_model_spanning_two_objects_matches_only_one_of_them():
    """Two bottles merged into one model (box across both): one matched, the other missed."""
    gt = _scene({0: 20, 1: 20})
    ev = evaluate_map(_map(("bottle", (1.3, 2.0, 0.9), (0.6, 0.1, 0.25))).objects, gt)
    assert sorted(r.map_id is None for r in ev.rows[:2]) == [False, True]
    assert len(ev.missed) == 1 and ev.rows[[r.map_id for r in ev.rows[:2]].index(0)].gt_id == 1


def test_a_duplicate_model_is_extra():
    gt = _scene({0: 20, 1: 20})
    amap = _map(("bottle", (1.0, 2.0, 0.9), (0.08, 0.08, 0.25)), ("bottle", (1.5, 2.0, 0.9), (0.08, 0.08, 0.25)),
                ("bottle", (1.02, 2.0, 0.95), (0.06, 0.06, 0.15)))
    ev = evaluate_map(amap.objects, gt)
    assert [r.map_id for r in ev.rows[:2]] == [0, 1] and ev.extra == [2] and not ev.complete
    assert "extra 1" in ev.format()


def test_a_model_of_the_wrong_class_or_place_matches_nothing():
    gt = _scene({0: 20})
    amap = _map(("chair", (1.0, 2.0, 0.9), (0.5, 0.5, 0.9)), ("bottle", (1.0, 3.0, 0.9), (0.08, 0.08, 0.25)))
    ev = evaluate_map(amap.objects, gt)
    assert ev.rows[0].map_id is None and ev.extra == [0, 1]


def test_tentative_objects_are_not_counted():
    gt = _scene({0: 20})
    amap = _map(("bottle", (1.0, 2.0, 0.9), (0.08, 0.08, 0.25)))
    amap.objects[0].modeled = False
    ev = evaluate_map(amap.objects, gt)
    assert ev.num_modeled == 0 and [r.gt_id for r in ev.missed] == [0]


def test_ground_truth_without_frames_expects_every_object():
    gt = _scene({})
    del gt["frames"]
    ev = evaluate_map(_map().objects, gt)
    assert all(r.detections is None and r.observable for r in ev.rows) and len(ev.missed) == 4
