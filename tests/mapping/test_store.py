"""SQLite map store: round trips, history, merges, revisions, bad files."""

import json
import sqlite3

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.mapping.objects import AttributedObjectMap, Box3D, Observation
from aom_torch.mapping.store import APPLICATION_ID, STORE_VERSION, MapStore

NAMES = ("wood", "metal", "shiny")


def _map():
    rng = np.random.default_rng(0)
    amap = AttributedObjectMap(attribute_names=NAMES)
    chair = amap.new_object("chair")
    for t in (10.0, 12.5):
        chair.add_observation(Observation("chair", t, int(t), (1, 2, 30, 40), rng.uniform(size=(50, 3))))
    chair.model.points = rng.uniform(size=(80, 3))
    chair.model.weights = rng.integers(1, 5, size=80).astype(float)
    chair.model.box = Box3D.from_points(chair.model.points)
    chair.model.oad.update([0.7, 0.2, 0.4])
    chair.modeled = True
    chair.observations = []
    stairs = amap.new_object("stairway")
    stairs.modeled = True
    stairs.number_of_observations = 80
    stairs.initial_observation, stairs.last_observation = 3.0, 9.0
    stairs.model.box = Box3D([3, 1, 0.43], [1.28, 0.977, 0.86], np.radians(12))
    stairs.model.parameters = {"step_height": 0.172, "num_steps": 5}
    stairs.model.uncertainty = {"step_height": 0.004}
    stairs.model.traversable, stairs.model.traversable_reason = False, "too steep"
    bottle = amap.new_object("bottle")
    bottle.add_observation(Observation("bottle", 11.0, 2, (0, 0, 3, 3), rng.uniform(size=(5, 3))))
    return amap


def test_a_new_store_has_the_schema_version_wal_and_our_application_id(tmp_path):
    with MapStore(tmp_path / "out" / "map.db") as st:
        assert st.refits == 0
    db = sqlite3.connect(tmp_path / "out" / "map.db")
    assert db.execute("PRAGMA user_version").fetchone()[0] == STORE_VERSION
    assert db.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")} >= {
        "meta", "objects", "oad_values", "observations", "merges"}


def test_save_and_load_round_trip_keeps_every_field(tmp_path):
    amap = _map()
    with MapStore(tmp_path / "map.db") as st:
        st.save_map(amap)
        back = st.load_map(include_tentative=True)
        assert st.check() == []
    assert [o.id for o in back.objects] == [0, 1, 2] and back.next_id == 3
    assert back.attribute_names == NAMES and back.frame == "world"
    c0, c1 = amap.objects[0], back.objects[0]
    np.testing.assert_allclose(c1.model.points, c0.model.points, atol=1e-6)
    np.testing.assert_allclose(c1.model.weights, c0.model.weights)
    np.testing.assert_allclose(c1.model.box.center, c0.model.box.center)
    assert c1.model.oad.names == NAMES and c1.model.oad.count == 1
    np.testing.assert_allclose(c1.model.oad.values, [0.7, 0.2, 0.4])
    assert (c1.number_of_observations, c1.initial_observation, c1.last_observation) == (2, 10.0, 12.5)
    s1 = back.objects[1]
    assert s1.model.box.yaw == pytest.approx(np.radians(12)) and s1.model.parameters["num_steps"] == 5
    assert s1.model.uncertainty == {"step_height": 0.004}
    assert s1.model.traversable is False and s1.model.traversable_reason == "too steep"
    assert len(s1.model.points) == 0 and s1.model.oad is None
    b = back.objects[2]
    assert not b.modeled and b.model.box is not None     # the box of its queued observations
    with MapStore(tmp_path / "map.db") as st:
        assert [o.id for o in st.load_map().objects] == [0, 1]  # tentative ones on request only
        assert st.load_map().next_id == 3


def test_refits_write_new_revisions_and_delete_the_superseded_file(tmp_path):
    amap = _map()
    chair = amap.objects[0]
    with MapStore(tmp_path / "map.db") as st:
        st.save_refit([chair])
        files = sorted(p.name for p in (tmp_path / "map.points").iterdir())
        assert files == ["0-1.ply"]
        chair.model.points = chair.model.points[:20]
        chair.model.weights = chair.model.weights[:20]
        st.save_refit([chair])
        assert sorted(p.name for p in (tmp_path / "map.points").iterdir()) == ["0-2.ply"]
        assert len(st.load_map().objects[0].model.points) == 20 and st.refits == 2


def test_a_failed_transaction_rolls_back_and_removes_its_files(tmp_path):
    amap = _map()
    with MapStore(tmp_path / "map.db") as st:
        st.save_refit([amap.objects[0]])
        amap.objects[1].model.class_name = "unicorn"
        with pytest.raises(InputError, match="unknown class"):
            st.save_refit([amap.objects[0], amap.objects[1]])
        assert st.refits == 1 and [o.id for o in st.load_map().objects] == [0]
        assert sorted(p.name for p in (tmp_path / "map.points").iterdir()) == ["0-1.ply"]


def test_stray_files_of_uncommitted_revisions_are_swept_when_a_writer_opens(tmp_path):
    with MapStore(tmp_path / "map.db") as st:
        st.save_refit([_map().objects[0]])
    (tmp_path / "map.points" / "0-2.ply").write_bytes(b"ply\nhalf")
    (tmp_path / "map.points" / "5-1.ply.tmp").write_bytes(b"x")
    with MapStore(tmp_path / "map.db", readonly=True) as ro:   # readers leave them alone
        assert len(ro.load_map().objects) == 1
    assert (tmp_path / "map.points" / "0-2.ply").exists()
    MapStore(tmp_path / "map.db").close()
    assert sorted(p.name for p in (tmp_path / "map.points").iterdir()) == ["0-1.ply"]


def test_observation_history_and_merges(tmp_path):
    amap = _map()
    a, b = amap.objects[0], amap.objects[2]
    rng = np.random.default_rng(1)
    with MapStore(tmp_path / "map.db") as st:
        st.save_refit([a])
        o1 = Observation("chair", 20.0, 7, (3, 4, 50, 60), rng.uniform(size=(30, 3)), score=0.8)
        st.record_observation(a.id, o1)
        st.record_observations([(b.id, Observation("bottle", 21.0, 8, (0, 0, 5, 5), rng.uniform(size=(9, 3))))])
        hist = st.observation_history(a.id)
        assert len(hist) == 1 and hist[0]["box2d"] == (3, 4, 50, 60) and hist[0]["num_points"] == 30
        assert hist[0]["frame_index"] == 7 and hist[0]["score"] == pytest.approx(0.8)
        np.testing.assert_allclose(hist[0]["box"].center, o1.box.center)
        # the bottle got a tentative row for its history
        assert [o.id for o in st.load_map(include_tentative=True).objects] == [0, 2]
        st.save_refit([a], merges=[(a.id, b.id, 22.0)])
        assert st.merges() == [(0, 2, 22.0)]
        assert [h["time"] for h in st.observation_history(a.id)] == [20.0, 21.0]  # history moved
        assert [o.id for o in st.load_map(include_tentative=True).objects] == [0]
        assert st.check() == []


def test_record_merge_deletes_the_absorbed_objects_points(tmp_path):
    amap = _map()
    a, b = amap.objects[0], amap.objects[0]
    with MapStore(tmp_path / "map.db") as st:
        st.save_object(a)
        other = AttributedObjectMap(attribute_names=NAMES).new_object("chair")
        other.id = 7
        other.model.points = np.ones((3, 3))
        other.modeled = True
        st.save_object(other)
        assert (tmp_path / "map.points" / "7-1.ply").exists()
        st.record_merge(a.id, 7, 5.0)
        assert not (tmp_path / "map.points" / "7-1.ply").exists()
        assert st.load_map().next_id == 8


def test_a_second_session_extends_the_first(tmp_path):
    amap = _map()
    with MapStore(tmp_path / "map.db") as st:
        st.save_map(amap)
    with MapStore(tmp_path / "map.db") as st:
        again = st.load_map()
        new = again.new_object("sofa")
        new.model.points = np.zeros((2, 3))
        new.modeled = True
        assert new.id == 3
        st.save_refit([new])
    with MapStore(tmp_path / "map.db") as st:
        assert [o.id for o in st.load_map().objects] == [0, 1, 3]


def test_export_json_writes_the_design_schema(tmp_path):
    with MapStore(tmp_path / "map.db") as st:
        st.save_map(_map())
        path = st.export_json()
    data = json.loads(path.read_text())
    chair, stairs = data["objects"]
    assert chair["points"] == "objects/0.ply" and (tmp_path / "objects" / "0.ply").is_file()
    assert chair["attributes"] == {"wood": 0.7, "metal": 0.2, "shiny": 0.4} and chair["observations"] == 2
    assert stairs["box"]["yaw_deg"] == pytest.approx(12.0) and stairs["traversable"] is False
    back = AttributedObjectMap.load_json(path)
    assert [o.id for o in back.objects] == [0, 1]


def test_corrupt_or_foreign_files_give_a_one_line_error_naming_the_file(tmp_path):
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"this is not a database at all" * 10)
    with pytest.raises(InputError, match="junk.db: not a map database") as e:
        MapStore(junk)
    assert "\n" not in str(e.value)
    foreign = tmp_path / "foreign.db"
    db = sqlite3.connect(foreign)
    db.execute("CREATE TABLE t (x)")
    db.commit()
    db.close()
    with pytest.raises(InputError, match="foreign.db: .*another application"):
        MapStore(foreign)
    newer = tmp_path / "newer.db"
    MapStore(newer).close()
    db = sqlite3.connect(newer)
    db.execute(f"PRAGMA user_version = {STORE_VERSION + 1}")
    db.commit()
    db.close()
    with pytest.raises(InputError, match="newer.db: .*newer than"):
        MapStore(newer)
    broken = tmp_path / "broken.db"
    with MapStore(broken) as st:
        st.save_map(_map())
    raw = bytearray(broken.read_bytes())
    raw[100:4096] = b"\xff" * (4096 - 100)    # smash the first page past the header
    broken.write_bytes(bytes(raw))
    with pytest.raises(InputError, match="broken.db: ") as e:
        MapStore(broken).load_map()
    assert "\n" not in str(e.value)
    with pytest.raises(InputError, match="missing"):
        MapStore(tmp_path / "nope.db", readonly=True)


def test_a_point_path_leading_outside_the_folder_is_refused(tmp_path):
    with MapStore(tmp_path / "map.db") as st:
        st.save_map(_map())
    db = sqlite3.connect(tmp_path / "map.db")
    db.execute("UPDATE objects SET points = ? WHERE id = 0", ("../../etc/passwd",))
    db.commit()
    db.close()
    with MapStore(tmp_path / "map.db", readonly=True) as st:
        with pytest.raises(InputError, match="outside the map's folder"):
            st.load_map()


def test_read_only_store_refuses_writes(tmp_path):
    MapStore(tmp_path / "map.db").close()
    with MapStore(tmp_path / "map.db", readonly=True) as st:
        with pytest.raises(InputError, match="read-only"):
            st.save_map(_map())
