"""Change between mapping runs (aom_torch.apps.diff, ``aom diff``) and the simulator's scene edits."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from aom_torch.apps.diff import _match, diff_maps
from aom_torch.attributes.oad import ObjectAttributeDescriptor
from aom_torch.cli.main import main
from aom_torch.core.errors import InputError
from aom_torch.mapping.objects import AttributedObjectMap, Box3D

NAMES = ("metal", "wood", "clear")


def _map(specs) -> AttributedObjectMap:
    """``specs``: (class, centre, OAD values or None)."""
    amap = AttributedObjectMap(attribute_names=NAMES)
    for cls, c, vals in specs:
        o = amap.new_object(cls)
        o.modeled = True
        o.number_of_observations = 10
        o.model.box = Box3D(c, [0.5, 0.5, 0.8])
        if vals is not None:
            o.model.oad = ObjectAttributeDescriptor(NAMES, np.array(vals, float), 10)
    return amap


@pytest.fixture
def runs():
    a = _map([("chair", [1, 1, 0.4], [0.1, 0.8, 0.1]),      # 0: moves 1.0 m
              ("chair", [3, 1, 0.4], [0.1, 0.8, 0.1]),      # 1: stays
              ("sofa", [5, 5, 0.4], [0.1, 0.1, 0.1]),       # 2: removed
              ("bottle", [2, 4, 0.9], [0.2, 0.0, 0.9]),     # 3: stays, turns metal and opaque
              ("stairway", [0, 6, 0.5], None)])             # 4: stays (small jitter)
    b = _map([("chair", [3.05, 1, 0.4], [0.12, 0.78, 0.1]),     # 0 = A1
              ("bottle", [2, 4.02, 0.9], [0.8, 0.0, 0.2]),      # 1 = A3
              ("chair", [1, 2, 0.4], [0.1, 0.8, 0.1]),          # 2 = A0 moved
              ("stairway", [0.03, 6, 0.5], None),               # 3 = A4
              ("diningtable", [6, 2, 0.4], [0.1, 0.9, 0.1])])   # 4: added
    return a, b


def test_edits_are_reported_exactly(runs):
    d = diff_maps(*runs)
    got = [(c.kind, c.class_name, c.id_a, c.id_b) for c in d.changes]
    assert got == [("removed", "sofa", 2, None), ("added", "diningtable", None, 4), ("moved", "chair", 0, 2),
                   ("changed", "bottle", 3, 1)]
    assert d.moved[0].distance == pytest.approx(1.0)
    assert [(n, va, vb) for n, va, vb in d.changed[0].attributes] == [("clear", 0.9, 0.2), ("metal", 0.2, 0.8)]  # largest first
    assert d.unchanged == [(1, 0), (4, 3)]


def test_the_same_map_has_no_changes(runs):
    d = diff_maps(runs[0], runs[0])
    assert d.changes == [] and len(d.unchanged) == 5


def test_a_move_beyond_the_gate_is_a_removal_and_an_addition(runs):
    d = diff_maps(*runs, gate=0.8)
    kinds = sorted((c.kind, c.class_name) for c in d.changes if c.class_name == "chair")
    assert kinds == [("added", "chair"), ("removed", "chair")]


def test_thresholds_decide_moved_and_changed(runs):
    d = diff_maps(*runs, move_threshold=0.04, attribute_threshold=0.7, box_test=False)
    assert sorted(c.id_a for c in d.moved) == [0, 1]      # the 5 cm jitter of chair 1 now counts
    assert d.changed == []                                # 0.7 > |0.8 - 0.2|
    # with the box test a move must leave the old box: the jitter stays inside it
    assert [c.id_a for c in diff_maps(*runs, move_threshold=0.04).moved] == [0]


def test_an_unmatched_object_inside_a_box_of_its_class_is_a_fragment_not_an_addition():
    a = _map([("sofa", [1, 1, 0.4], None)])
    a.objects[0].model.box = Box3D([1, 1, 0.4], [0.9, 2.0, 0.8])
    b = _map([("sofa", [1, 0.6, 0.4], None), ("sofa", [1.1, 1.7, 0.4], None), ("sofa", [1, 3.5, 0.4], None)])
    d = diff_maps(a, b)
    assert [(c.kind, c.id_b) for c in d.changes] == [("added", 2)]
    assert [(c.kind, c.id_a, c.id_b) for c in d.fragments] == [("fragment", 0, 1)]
    assert d.unchanged == [(0, 0)]
    d = diff_maps(a, b, box_test=False)
    assert sorted(c.id_b for c in d.added) == [1, 2] and d.fragments == []


def test_an_object_merged_into_a_larger_one_of_another_class_can_count_as_a_fragment():
    a = _map([("diningtable", [2, 2, 0.4], None)])
    a.objects[0].model.box = Box3D([2, 2, 0.4], [2.0, 2.0, 0.8])      # run A merged a chair into the table
    b = _map([("diningtable", [2, 2, 0.4], None), ("chair", [2.6, 2.6, 0.4], None), ("chair", [5, 5, 0.4], None)])
    b.objects[0].model.box = Box3D([2, 2, 0.4], [2.0, 2.0, 0.8])
    assert sorted(c.id_b for c in diff_maps(a, b).added) == [1, 2]
    d = diff_maps(a, b, any_class_fragments=True)
    assert [c.id_b for c in d.added] == [2] and [(c.id_a, c.id_b) for c in d.fragments] == [(0, 1)]


def test_hungarian_matching_beats_greedy_nearest():
    # greedy would pair A1-B0 (0.4 m) and leave A0, B1 1.6 m apart (beyond the gate)
    a = _map([("chair", [0, 0, 0], None), ("chair", [1, 0, 0], None)])
    b = _map([("chair", [0.6, 0, 0], None), ("chair", [1.6, 0, 0], None)])
    d = diff_maps(a, b)
    assert [(c.kind, c.id_a, c.id_b) for c in d.changes] == [("moved", 0, 0), ("moved", 1, 1)]
    assert [c.distance for c in d.moved] == pytest.approx([0.6, 0.6])


def _brute_force(ca, cb, gate):
    """Smallest total cost (matched distances + gate per unmatched object), by enumeration."""
    best = (len(ca) + len(cb)) * gate
    for k in range(1, min(len(ca), len(cb)) + 1):
        for ia in itertools.combinations(range(len(ca)), k):
            for ib in itertools.permutations(range(len(cb)), k):
                d = [np.linalg.norm(ca[i] - cb[j]) for i, j in zip(ia, ib)]
                if max(d) <= gate:
                    best = min(best, sum(d) + (len(ca) + len(cb) - 2 * k) * gate)
    return best


def test_matching_is_optimal_against_enumeration_on_random_sets():
    rng = np.random.default_rng(7)
    for _ in range(60):
        ca = rng.uniform(0, 3, (int(rng.integers(0, 5)), 3))
        cb = rng.uniform(0, 3, (int(rng.integers(0, 5)), 3))
        gate = float(rng.uniform(0.3, 2.0))
        pairs = _match(ca, cb, gate)
        assert len({i for i, _ in pairs}) == len(pairs) == len({j for _, j in pairs})
        cost = sum(np.linalg.norm(ca[i] - cb[j]) for i, j in pairs) + (len(ca) + len(cb) - 2 * len(pairs)) * gate
        assert cost == pytest.approx(_brute_force(ca, cb, gate), abs=1e-9)


def test_bad_settings_and_frames_are_input_errors(runs):
    with pytest.raises(InputError, match="gate"):
        diff_maps(*runs, gate=0)
    with pytest.raises(InputError, match="move threshold"):
        diff_maps(*runs, move_threshold=2.0)
    with pytest.raises(InputError, match="attribute threshold"):
        diff_maps(*runs, attribute_threshold=0)
    other = _map([])
    other.frame = "map"
    with pytest.raises(InputError, match="different frames"):
        diff_maps(runs[0], other)


def _store(path, amap):
    from aom_torch.mapping.store import MapStore

    with MapStore(path) as s:
        s.set_map_info(frame="world", attribute_names=NAMES)
        s.save_map(amap)
    return path


def test_cli_diff_of_two_map_databases(tmp_path, runs, capsys):
    pa = _store(tmp_path / "a" / "map.db", runs[0])
    pb = _store(tmp_path / "b" / "map.db", runs[1])
    assert main(["diff", str(pa), str(pb)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:4] == ["change", "class", "id", "A"]
    assert [line.split()[0] for line in out[1:5]] == ["removed", "added", "moved", "changed"]
    assert "1.00 m" in out[3] and "clear 0.90->0.20, metal 0.20->0.80" in out[4]
    assert out[-1] == "1 removed, 1 added, 1 moved, 1 with changed attributes, 2 unchanged"
    assert main(["diff", str(pa.parent), str(pb), "--json", "--move", "0.01", "--no-box-test"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["settings"]["move_threshold"] == 0.01 and doc["settings"]["box_test"] is False
    assert sorted(c["kind"] for c in doc["changes"]) == ["added", "changed"] + ["moved"] * 4 + ["removed"]


def test_cli_missing_map_is_one_line_exit_2(tmp_path, capsys):
    assert main(["diff", str(tmp_path / "x.db"), str(tmp_path / "y.db")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


# ------------------------------------------------------------------ simulator edits
def _gt_map(world) -> AttributedObjectMap:
    """A map made of the world's ground-truth targets (boxes from the meshes, OAD = 0/1 attributes)."""
    from aom_torch.sim.attributes import ATTRIBUTES

    amap = AttributedObjectMap(attribute_names=ATTRIBUTES)
    for t in world.targets:
        o = amap.new_object(t.category)
        o.modeled = True
        o.model.box = Box3D((t.aabb[0] + t.aabb[1]) / 2, t.aabb[1] - t.aabb[0])
        if o.model.oad is not None:
            o.model.oad = ObjectAttributeDescriptor(ATTRIBUTES, np.array([t.attributes[a] for a in ATTRIBUTES], float), 1)
    return amap


@pytest.fixture(scope="module")
def worlds():
    from aom_torch.sim.edits import AddObject, MoveObject, RemoveObject
    from aom_torch.sim.sequence import build_world

    edits = [MoveObject(4, distance=1.0), RemoveObject(7), AddObject("chair", seed=1)]
    return build_world("default", 0), build_world("default", 0, edits=edits), edits


def test_scene_edits_move_remove_and_add_targets(worlds):
    a, b, _ = worlds
    ca = {t.id: (t.aabb[0] + t.aabb[1]) / 2 for t in a.targets}
    rep = b.room.edits
    assert [r["edit"] for r in rep] == ["move", "remove", "add"]
    assert np.allclose(rep[0]["center_before"], ca[4])
    assert np.linalg.norm(np.subtract(rep[0]["center_after"], ca[4])) == pytest.approx(1.0, abs=1e-6)
    assert np.allclose(rep[1]["center_before"], ca[7])
    assert len(b.targets) == len(a.targets)            # one removed, one added
    # every other target is where it was
    cb = [(t.category, (t.aabb[0] + t.aabb[1]) / 2) for t in b.targets]
    for tid, c in ca.items():
        if tid in (4, 7):
            continue
        assert any(cat == a.targets[tid].category and np.allclose(c, x) for cat, x in cb), tid


def test_diff_of_ground_truth_maps_reports_exactly_the_scene_edits(worlds):
    a, b, _ = worlds
    d = diff_maps(_gt_map(a), _gt_map(b))
    rep = b.room.edits
    assert [(c.kind, c.class_name) for c in d.changes] == [("removed", "chair"), ("added", "chair"), ("moved", "chair")]
    assert d.removed[0].id_a == 7 and np.allclose(d.removed[0].center_a, rep[1]["center_before"])
    assert np.allclose(d.added[0].center_b, rep[2]["center_after"])
    assert d.moved[0].id_a == 4 and d.moved[0].distance == pytest.approx(1.0, abs=1e-6)


def _bad_edits():
    from aom_torch.sim.edits import AddObject, MoveObject, RemoveObject

    return [(MoveObject(99), "target 99 does not exist"), (MoveObject(0), "stairway"),
            (MoveObject(8), "does not stand on the floor"), (AddObject("stairway"), "category must be one of"),
            (RemoveObject(-1), "does not exist"), ("move it", "expected MoveObject")]


@pytest.mark.parametrize("edit, msg", _bad_edits())
def test_bad_edits_are_input_errors(worlds, edit, msg):
    import copy

    from aom_torch.sim.edits import apply_edits

    room = copy.deepcopy(worlds[0].room)
    with pytest.raises(InputError, match=msg):
        apply_edits(room, worlds[0].materials, [edit])
