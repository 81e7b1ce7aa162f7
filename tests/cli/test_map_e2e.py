"""End to end: a small simulated sequence through ``aom map`` and ``aom demo``."""

import json

import pytest

from aom_torch.cli.main import main
from aom_torch.sim import generate_sequence


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    return generate_sequence(tmp_path_factory.mktemp("seq") / "s", scene="default", seed=3, num_frames=12,
                             width=160, height=120, progress=False)


def test_aom_map_writes_map_json_and_a_second_run_extends_it(seq, tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("mapping:\n  modeling_period: 3\n")
    out = tmp_path / "out"
    assert main(["map", str(seq), "--out", str(out), "--config", str(cfg), "--quiet"]) == 0
    first = json.loads((out / "map.json").read_text())
    assert first["frame"] == "world" and first["objects"], "no object was modeled"
    for o in first["objects"]:
        assert (out / o["points"]).is_file() and len(o["box"]["size"]) == 3
    assert (out / "config.yaml").is_file()
    n1 = sum(o["observations"] for o in first["objects"])
    assert main(["map", str(seq), "--out", str(out), "--config", str(cfg), "--quiet"]) == 0
    second = json.loads((out / "map.json").read_text())
    assert sum(o["observations"] for o in second["objects"]) > n1
    assert main(["map", str(seq), "--out", str(out), "--config", str(cfg), "--quiet", "--fresh"]) == 0
    fresh = json.loads((out / "map.json").read_text())
    assert sum(o["observations"] for o in fresh["objects"]) == n1
    from aom_torch.mapping.store import MapStore

    with MapStore(out / "map.db", readonly=True) as st:
        assert st.check() == [] and len(st.load_map().objects) == len(fresh["objects"])


def test_aom_map_without_detections_names_the_missing_file(seq, tmp_path, capsys):
    rc = main(["map", str(seq), "--out", str(tmp_path / "o"), "--detections", str(tmp_path / "none.jsonl")])
    assert rc == 2 and "none.jsonl" in capsys.readouterr().err


def test_aom_demo_runs_end_to_end_on_a_small_scene(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "d"), "--frames", "12", "--width", "160", "--height", "120",
                 "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "modeled objects for" in out
    data = json.loads((tmp_path / "d" / "map.json").read_text())
    assert data["objects"]
    from aom_torch.mapping.store import MapStore

    with MapStore(tmp_path / "d" / "map.db", readonly=True) as st:
        stored = st.load_map()
    assert sorted(o.id for o in stored.objects) == sorted(o["id"] for o in data["objects"])
    # the demo's search ranks the stored map's objects (not the mapper's tentative ones)
    lines = out.split("query: ", 1)[1].splitlines()[2:] if "query: " in out else []
    ranked = [int(ln.split()[1]) for ln in lines if ln.split() and ln.split()[0].isdigit()]
    assert ranked and set(ranked) <= {o["id"] for o in data["objects"]}


@pytest.mark.parametrize("option", ["prefetch_attributes", "prefetch_segmentation"])
def test_prefetching_threads_give_the_same_map_as_the_plain_loop(seq, tmp_path, option):
    """``mapping.prefetch_attributes`` computes the next frame's descriptors in a worker thread,
    ``mapping.prefetch_segmentation`` its masks and stair detection in another: the map (boxes,
    points, OADs) must be the one the plain frame loop builds, byte for byte."""
    maps = {}
    for flag in ("true", "false"):
        cfg = tmp_path / f"{flag}.yaml"
        cfg.write_text(f"mapping:\n  modeling_period: 3\n  {option}: {flag}\n")
        out = tmp_path / flag
        assert main(["map", str(seq), "--out", str(out), "--config", str(cfg), "--quiet"]) == 0
        maps[flag] = (out / "map.json").read_bytes()
        objects = json.loads(maps[flag])["objects"]
        assert any(o.get("attributes") for o in objects), "no object got attributes"
        maps[flag + "_points"] = [(out / o["points"]).read_bytes() for o in objects]
    assert maps["true"] == maps["false"] and maps["true_points"] == maps["false_points"]
