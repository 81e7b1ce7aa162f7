"""Scene graph: on / near / in relations against the simulator's placement ground truth and
hand-made boxes; the node-link JSON must load with ``networkx.node_link_graph(json.load(f))``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

nx = pytest.importorskip("networkx")

from aom_torch.cli.main import main  # noqa: E402
from aom_torch.core.errors import InputError  # noqa: E402
from aom_torch.mapping.objects import AttributedObjectMap, Box3D  # noqa: E402
from aom_torch.mapping.scene_graph import (  # noqa: E402
    GraphObject, GraphSettings, Room, build_scene_graph, is_on, load_scene_graph, objects_from_map,
    scene_graph_data, write_scene_graph)


def _box(lo, hi, yaw: float = 0.0) -> Box3D:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Box3D((lo + hi) / 2, hi - lo, yaw)


@pytest.fixture(scope="module", params=["default", "kitchen"])
def sim_world(request):
    from aom_torch.sim.sequence import build_world

    return build_world(request.param, seed=0)


def _flat_topped(o) -> bool:
    """A clutter object whose highest support surface is the top of its box (a coffee table, a
    bookcase; not a counter with a backsplash): 'on' compares box faces, so only these count."""
    if not o.obj.supports:
        return False
    z = float(o.obj.T_world_obj[2, 3]) + max(float(r[4]) for r in o.obj.supports)
    return abs(z - float(o.aabb[1][2])) < 0.01


def _graph_objects(world):
    keep = [o for o in world.objects if o.is_target or _flat_topped(o)]
    return keep, [GraphObject(o.id, o.category, _box(*o.aabb)) for o in keep]


def test_on_edges_are_the_simulator_placements(sim_world):
    keep, objs = _graph_objects(sim_world)
    g = build_scene_graph(objs)
    by_id = {o.id: o for o in keep}
    classes = {o.category for o in keep}
    placed = {o.id: o.obj.meta["placement"]["on"] for o in keep if "on" in o.obj.meta.get("placement", {})}
    on = {}
    for u, v, k in g.edges(keys=True):
        if k == "on":
            assert g.nodes[u]["object_id"] not in on, "one support per object"
            on[g.nodes[u]["object_id"]] = g.nodes[v]["object_id"]
    checked = 0
    for oid, support_class in placed.items():
        if support_class not in classes:  # its support is not in the graph: nothing else may hold it
            assert oid not in on, f"{by_id[oid].category} {oid} is 'on' {by_id[on[oid]].category}"
            continue
        assert oid in on, f"{by_id[oid].category} {oid} placed on a {support_class} has no 'on' edge"
        assert by_id[on[oid]].category == support_class
        lo, hi = by_id[on[oid]].aabb
        c = (by_id[oid].aabb[0] + by_id[oid].aabb[1]) / 2
        assert lo[0] <= c[0] <= hi[0] and lo[1] <= c[1] <= hi[1]
        checked += 1
    assert checked >= 2
    for oid in on:
        assert oid in placed, f"{by_id[oid].category} {oid} is 'on' {by_id[on[oid]].category} but was not placed there"


def test_every_object_is_in_the_single_room_and_near_edges_follow_centre_distance(sim_world):
    _, objs = _graph_objects(sim_world)
    g = build_scene_graph(objs, GraphSettings(near_distance=1.5))
    rooms = [n for n, d in g.nodes(data=True) if d["kind"] == "room"]
    assert rooms == ["room:0"] and g.nodes["room:0"]["label"] is None
    assert {u for u, v, k in g.edges(keys=True) if k == "in"} == {o.node for o in objs}
    near = {(u, v) for u, v, k in g.edges(keys=True) if k == "near"}
    for a in objs:
        for b in objs:
            if a is not b:
                d = float(np.linalg.norm(a.box.center - b.box.center))
                assert ((a.node, b.node) in near) == (d < 1.5)


@pytest.mark.parametrize("lo_z, x0, expect", [
    (0.75, 0.5, True),     # standing on the top face
    (0.78, 0.5, True),     # 3 cm gap, within the 5 cm tolerance
    (0.72, 0.5, True),     # sunk 3 cm (noisy reconstruction)
    (0.85, 0.5, False),    # 10 cm above
    (0.75, 0.93, True),    # 70 % of its footprint over the table
    (0.75, 0.97, False),   # 30 % over the table: overhangs, not on it
    (0.75, 1.20, False),   # beside the table
])
def test_on_needs_touching_faces_and_footprint_overlap(lo_z, x0, expect):
    table = _box([0, 0, 0], [1.0, 0.6, 0.75])
    bottle = _box([x0, 0.2, lo_z], [x0 + 0.1, 0.3, lo_z + 0.25])
    assert (is_on(bottle, table) is not None) == expect
    assert is_on(table, bottle) is None  # never the other way round


def test_the_closest_support_wins_and_yawed_stairways_use_their_hull():
    table = GraphObject(0, "diningtable", _box([0, 0, 0], [1, 1, 0.75]))
    tray = GraphObject(1, "tvmonitor", _box([0.2, 0.2, 0.75], [0.8, 0.8, 0.78]))
    bottle = GraphObject(2, "bottle", _box([0.4, 0.4, 0.785], [0.5, 0.5, 1.0]))
    stair = GraphObject(3, "stairway", Box3D([3.0, 0.0, 0.45], [1.0, 2.0, 0.9], math.radians(30.0)),
                        observations=12, parameters={"num_steps": 5, "step_height": 0.18}, traversable=True)
    g = build_scene_graph([table, tray, bottle, stair])
    assert {(u, v) for u, v, k in g.edges(keys=True) if k == "on"} == {("object:2", "object:1"),
                                                                       ("object:1", "object:0")}
    s = g.nodes["stairway:3"]
    assert s["kind"] == "stairway" and s["traversable"] is True and s["parameters"]["num_steps"] == 5
    assert s["box"]["yaw_deg"] == pytest.approx(30.0)


def test_rooms_hold_the_objects_whose_centre_lies_on_their_footprint():
    a = GraphObject(0, "chair", _box([0, 0, 0], [0.5, 0.5, 0.9]))
    b = GraphObject(1, "sofa", _box([5, 0, 0], [6, 2, 0.8]))
    g = build_scene_graph([a, b], rooms=[Room(0, "office", (-1, -1, 3, 3)), Room(1, None, (4, -1, 8, 3))])
    assert set(g.successors("object:0")) == {"room:0"} and set(g.successors("object:1")) == {"room:1"}
    assert g.nodes["room:0"]["label"] == "office"


def _hand_map(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    doc = {"frame": "world", "objects": [
        {"id": 0, "class": "diningtable", "box": {"center": [1.0, 1.0, 0.375], "size": [1.2, 0.8, 0.75]},
         "observations": 20, "attributes": {"wood": 0.8, "metal": 0.1, "shiny": 0.3}},
        {"id": 1, "class": "bottle", "box": {"center": [1.2, 1.1, 0.875], "size": [0.08, 0.08, 0.25]},
         "observations": 9, "attributes": {"wood": 0.0, "metal": 0.2, "shiny": 0.9}},
        {"id": 2, "class": "stairway", "box": {"center": [4.0, 1.0, 0.45], "size": [1.0, 1.5, 0.9],
                                               "yaw_deg": 15.0},
         "observations": 30, "parameters": {"step_height": 0.18, "num_steps": 5}, "traversable": True},
        {"id": 3, "class": "chair", "box": {"center": [1.0, 2.0, 0.45], "size": [0.5, 0.5, 0.9]},
         "observations": 2, "modeled": False},
    ]}
    (folder / "map.json").write_text(json.dumps(doc))
    return folder


def test_a_map_gives_object_and_stairway_nodes_with_attributes(tmp_path):
    amap = AttributedObjectMap.load_json(_hand_map(tmp_path / "m") / "map.json", load_points=False)
    g = build_scene_graph(amap)
    assert set(g.nodes) == {"object:0", "object:1", "stairway:2", "room:0"}  # tentative chair left out
    assert g.nodes["object:1"]["top_attributes"] == ["shiny", "metal", "wood"]
    assert g.nodes["object:1"]["attributes"]["shiny"] == pytest.approx(0.9)
    assert g.has_edge("object:1", "object:0", key="on")
    assert len(objects_from_map(amap, include_tentative=True)) == 4


def test_the_json_loads_with_node_link_graph_as_it_is_and_as_old_networkx_reads_it(tmp_path):
    amap = AttributedObjectMap.load_json(_hand_map(tmp_path / "m") / "map.json", load_points=False)
    g = build_scene_graph(amap)
    path = write_scene_graph(g, tmp_path / "g.json")
    with open(path) as f:
        h = nx.node_link_graph(json.load(f))
    assert isinstance(h, nx.MultiDiGraph)
    assert dict(h.nodes(data=True)) == dict(g.nodes(data=True))
    assert sorted(h.edges(keys=True, data=True)) == sorted(g.edges(keys=True, data=True))
    old = nx.node_link_graph(json.loads(path.read_text()), edges="links")  # networkx < 3.4 key
    assert sorted(old.edges(keys=True)) == sorted(g.edges(keys=True))
    assert sorted(load_scene_graph(path).edges(keys=True)) == sorted(g.edges(keys=True))
    assert scene_graph_data(g)["graph"]["format"] == "aom_torch.scene_graph/1"


def test_aom_export_scene_graph_writes_a_loadable_graph(tmp_path, capsys):
    folder = _hand_map(tmp_path / "m")
    out = tmp_path / "graph.json"
    assert main(["export", "scene-graph", "--map", str(folder), "--out", str(out), "--near", "0.5"]) == 0
    assert "1 on" in capsys.readouterr().out
    with open(out) as f:
        g = nx.node_link_graph(json.load(f))
    assert g.graph["settings"]["near_distance"] == 0.5
    assert g.has_edge("object:1", "object:0", key="on") and not g.has_edge("object:1", "object:0", key="near")


@pytest.mark.parametrize("argv, what", [
    (["--out", "g.json"], "--map DIR is required"),
    (["--map", "nowhere", "--out", "g.json"], "map is missing"),
    (["--map", ".", "--out", "g.json"], "holds no map.json or map.db"),
    (["--map", "m", "--out", "g.json", "--near", "-1"], "near_distance must be a number >= 0"),
])
def test_aom_export_scene_graph_bad_input_is_one_line(tmp_path, capsys, monkeypatch, argv, what):
    monkeypatch.chdir(tmp_path)
    _hand_map(tmp_path / "m")
    assert main(["export", "scene-graph"] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert what in err and "\n" not in err


def test_bad_settings_and_outputs_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="on_min_overlap"):
        GraphSettings(on_min_overlap=1.5)
    with pytest.raises(InputError, match="not a folder"):
        write_scene_graph(build_scene_graph([]), tmp_path)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(InputError, match="not valid JSON"):
        load_scene_graph(tmp_path / "bad.json")
