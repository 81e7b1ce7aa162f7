"""Markers: a map written as visualization_msgs/MarkerArray into a ROS 2 bag, read back with AnyReader.

References: the map.json the test writes (boxes, yaw, attributes, PLY points) and the quaternion
of a rotation about z by the box yaw, (0, 0, sin(yaw/2), cos(yaw/2)).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.interfaces import QosDurability  # noqa: E402

from aom_torch.cli.main import main  # noqa: E402
from aom_torch.core.errors import InputError  # noqa: E402
from aom_torch.io.ply import write_ply  # noqa: E402
from aom_torch.mapping.objects import AttributedObjectMap  # noqa: E402
from aom_torch.ros.markers import map_marker_array, write_markers_bag  # noqa: E402

N_POINTS = 1234
CUBE, POINTS, TEXT, DELETEALL = 1, 8, 9, 3


@pytest.fixture
def map_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "map"
    (folder / "objects").mkdir(parents=True)
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.7, 0.7, 0.0], [1.3, 1.3, 0.75], size=(N_POINTS, 3))
    write_ply(folder / "objects" / "0.ply", pts)
    doc = {"frame": "world", "objects": [
        {"id": 0, "class": "diningtable", "box": {"center": [1.0, 1.0, 0.375], "size": [0.6, 0.6, 0.75]},
         "observations": 20, "attributes": {"wood": 0.8, "metal": 0.1, "shiny": 0.3, "red": 0.5},
         "points": "objects/0.ply", "initial_observation": 1000.0, "length_of_observation": 7.5},
        {"id": 4, "class": "stairway", "box": {"center": [4.0, 1.0, 0.45], "size": [1.0, 1.5, 0.9],
                                               "yaw_deg": 30.0},
         "observations": 30, "parameters": {"step_height": 0.18, "num_steps": 5}, "traversable": True},
        {"id": 5, "class": "chair", "box": {"center": [1.0, 2.0, 0.45], "size": [0.5, 0.5, 0.9]},
         "observations": 2, "modeled": False},
    ]}
    (folder / "map.json").write_text(json.dumps(doc))
    return folder


def _read(bag: Path):
    with AnyReader([bag]) as r:
        msgs = [(c, t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages()]
        topics = dict(r.topics)
    return msgs, topics


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_markers_read_back_match_the_map(map_dir, tmp_path, storage):
    amap = AttributedObjectMap.load_json(map_dir / "map.json")
    bag = write_markers_bag(amap, tmp_path / "objects", storage=storage, frame_id="map", max_points=500)
    msgs, topics = _read(bag)
    assert list(topics) == ["/aom/objects"] and len(msgs) == 1
    conn, t, msg = msgs[0]
    assert conn.msgtype == "visualization_msgs/msg/MarkerArray"
    assert t == 1007_500_000_000  # the map's last observation
    qos = conn.ext.offered_qos_profiles
    assert qos and qos[0].durability == QosDurability.TRANSIENT_LOCAL
    m = msg.markers
    assert m[0].action == DELETEALL
    assert all(x.header.frame_id == "map" for x in m)
    cubes = {x.id: x for x in m if x.ns == "boxes"}
    texts = {x.id: x for x in m if x.ns == "labels"}
    clouds = {x.id: x for x in m if x.ns == "points"}
    assert set(cubes) == set(texts) == {0, 4}  # the tentative chair is left out
    assert set(clouds) == {0}  # no point model for a stairway
    for oid, rec in ((o["id"], o) for o in json.loads((map_dir / "map.json").read_text())["objects"]):
        if oid not in cubes:
            continue
        c = cubes[oid]
        assert c.type == CUBE
        p, s, q = c.pose.position, c.scale, c.pose.orientation
        np.testing.assert_allclose([p.x, p.y, p.z], rec["box"]["center"], atol=1e-12)
        np.testing.assert_allclose([s.x, s.y, s.z], rec["box"]["size"], atol=1e-12)
        yaw = math.radians(rec["box"].get("yaw_deg", 0.0))
        np.testing.assert_allclose([q.x, q.y, q.z, q.w], [0, 0, math.sin(yaw / 2), math.cos(yaw / 2)], atol=1e-12)
        assert 0 < c.color.a < 1
        top = rec["box"]["center"][2] + rec["box"]["size"][2] / 2
        assert texts[oid].type == TEXT and texts[oid].pose.position.z > top
    assert texts[0].text == "diningtable #0\nwood 0.80 red 0.50 shiny 0.30"
    assert texts[4].text.startswith("stairway #4\n5 steps") and "traversable" in texts[4].text
    cloud = clouds[0]
    assert cloud.type == POINTS
    pts = amap.get(0).model.points
    step = math.ceil(N_POINTS / 500)
    got = np.array([[v.x, v.y, v.z] for v in cloud.points])
    np.testing.assert_allclose(got, pts[::step], atol=1e-12)


def test_aom_export_markers_writes_a_bag_with_the_frame_id(map_dir, tmp_path, capsys):
    out = tmp_path / "b"
    assert main(["export", "markers", "--map", str(map_dir), "--out", str(out), "--frame-id", "odom",
                 "--storage", "sqlite3", "--no-points", "--all"]) == 0
    assert "3 objects" in capsys.readouterr().out
    (_, _, msg), = _read(out)[0]
    assert {x.header.frame_id for x in msg.markers} == {"odom"}
    assert {x.ns for x in msg.markers} == {"", "boxes", "labels"}
    assert {x.id for x in msg.markers if x.ns == "boxes"} == {0, 4, 5}
    # a bare .mcap file
    single = tmp_path / "objects.mcap"
    assert main(["export", "markers", "--map", str(map_dir), "--out", str(single)]) == 0
    assert single.is_file() and len(_read(single)[0]) == 1


@pytest.mark.parametrize("argv, what", [
    (["--out", "b"], "--map DIR is required"),
    (["--map", "map", "--out", "map"], "output exists already"),
    (["--map", "map", "--out", "b", "--frame-id", ""], "frame id must not be empty"),
    (["--map", "map", "--out", "b", "--distro", "kinetic"], "distribution must be one of"),
    (["--map", "map", "--out", "b.mcap", "--storage", "sqlite3", "--max-points", "0"], "--max-points"),
])
def test_aom_export_markers_bad_input_is_one_line(map_dir, tmp_path, capsys, monkeypatch, argv, what):
    monkeypatch.chdir(tmp_path)
    assert main(["export", "markers"] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert what in err and "\n" not in err
    assert not (tmp_path / "b").exists()


@pytest.mark.parametrize("distro", ["foxy", "jazzy"])
def test_other_distributions_serialise_their_own_marker_definition(map_dir, distro):
    from rosbags.typesys import Stores, get_typestore

    amap = AttributedObjectMap.load_json(map_dir / "map.json")
    msg = map_marker_array(amap, distro=distro)
    ts = get_typestore(Stores[f"ROS2_{distro.upper()}"])
    back = ts.deserialize_cdr(ts.serialize_cdr(msg, "visualization_msgs/msg/MarkerArray"),
                              "visualization_msgs/msg/MarkerArray")
    assert [x.ns for x in back.markers] == [x.ns for x in msg.markers]


def test_a_storage_that_disagrees_with_the_file_suffix_is_an_error(map_dir, tmp_path):
    amap = AttributedObjectMap.load_json(map_dir / "map.json")
    with pytest.raises(InputError, match="is mcap storage"):
        write_markers_bag(amap, tmp_path / "x.mcap", storage="sqlite3")
