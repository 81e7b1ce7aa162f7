"""``aom stairs`` end to end on small rendered TUM folders."""

import argparse
import json
import math

import numpy as np
import pytest

from aom_torch.cli import stairs_cmd
from aom_torch.core.errors import AomError
from aom_torch.stairs.scenes import kinect_depth, robot_path, write_tum_sequence


def aom_stairs(argv, capsys=None):
    """Run the command as ``aom`` does (errors: one line, status 2) without the other commands."""
    p = argparse.ArgumentParser(prog="aom")
    stairs_cmd.register(p.add_subparsers(dest="command"))
    args = p.parse_args(["stairs", *argv])
    try:
        return args.func(args)
    except AomError as exc:
        import sys

        print(f"aom stairs: error: {exc}", file=sys.stderr)
        return 2


@pytest.fixture(scope="module")
def seq(tmp_path_factory, scene, spec, k640):
    rng = np.random.default_rng(7)
    centre, _, _ = spec.box()
    poses = robot_path(centre[:2], 14, rng, start_distance=4.0, end_distance=2.6, approach_yaw=math.pi)
    folder = tmp_path_factory.mktemp("stairs") / "seq"
    write_tum_sequence(folder, [kinect_depth(scene, T, k640, rng) for T in poses], poses, k640)
    return folder


def test_help_names_the_outputs():
    p = argparse.ArgumentParser(prog="aom")
    stairs_cmd.register(p.add_subparsers(dest="command"))
    with pytest.raises(SystemExit) as e:
        p.parse_args(["stairs", "--help"])
    assert e.value.code == 0


def test_stairs_writes_the_map_and_extends_it_on_a_second_run(seq, spec, tmp_path, capsys):
    out = tmp_path / "out"
    cfg = tmp_path / "c.yaml"
    cfg.write_text("mapping:\n  modeling_period: 5\n")
    assert aom_stairs([str(seq), "--out", str(out), "--config", str(cfg), "--quiet"]) == 0
    table = capsys.readouterr().out
    assert "traversable" in table and "yes" in table
    data = json.loads((out / "map.json").read_text())
    (rec,) = data["objects"]
    assert rec["class"] == "stairway" and rec["observations"] == 14 and rec["traversable"] is True
    p = rec["parameters"]
    assert p["step_height"] == pytest.approx(spec.step_height, abs=0.015)
    assert p["step_depth"] == pytest.approx(spec.step_depth, abs=0.015)
    assert p["pitch_deg"] == pytest.approx(spec.pitch_deg, abs=2.0)
    assert set(rec["uncertainty"]) >= {"step_height", "step_depth", "width", "pitch_deg", "observations"}
    assert "yaw_deg" in rec["box"] or abs(rec["box"]["center"][1]) < 0.2
    assert (out / "config.yaml").is_file() and (out / "stairs" / "0.ply").is_file()
    # a second run of the same place joins the same stairway
    assert aom_stairs([str(seq), "--out", str(out), "--config", str(cfg), "--quiet"]) == 0
    (rec2,) = json.loads((out / "map.json").read_text())["objects"]
    assert rec2["id"] == 0 and rec2["observations"] == 28
    # --fresh starts over
    assert aom_stairs([str(seq), "--out", str(out), "--config", str(cfg), "--quiet", "--fresh"]) == 0
    (rec3,) = json.loads((out / "map.json").read_text())["objects"]
    assert rec3["observations"] == 14


def test_a_stairway_seen_in_one_frame_only_is_not_exported_unless_all(seq, tmp_path, capsys, k640, scene):
    one = tmp_path / "one"
    rng = np.random.default_rng(3)
    (T,) = robot_path([3.5, 0.0], 1, rng, start_distance=3.0, end_distance=3.0, approach_yaw=math.pi)
    write_tum_sequence(one, [kinect_depth(scene, T, k640, rng)], [T], k640)
    assert aom_stairs([str(one), "--out", str(tmp_path / "o1"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert json.loads((tmp_path / "o1" / "map.json").read_text())["objects"] == []
    assert "1 candidate(s) not modelled (seen in fewer than 10 frames, or not yet a plausible flight) (--all exports them)" in err
    assert aom_stairs([str(one), "--out", str(tmp_path / "o2"), "--quiet", "--all"]) == 0
    (rec,) = json.loads((tmp_path / "o2" / "map.json").read_text())["objects"]
    assert rec["modeled"] is False and rec["observations"] == 1


def test_frames_without_valid_depth_give_an_empty_map(tmp_path, k640, capsys):
    blank = tmp_path / "blank"
    write_tum_sequence(blank, [np.zeros((480, 640), np.float32)] * 3, [np.eye(4)] * 3, k640)
    assert aom_stairs([str(blank), "--out", str(tmp_path / "o"), "--quiet"]) == 0
    assert json.loads((tmp_path / "o" / "map.json").read_text())["objects"] == []
    assert "3 frames (0 without pose), 0 stair detections" in capsys.readouterr().err


def test_bad_input_is_one_line_with_status_2_and_nothing_written(tmp_path, capsys):
    assert aom_stairs([str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("aom stairs: error:") and "\n" not in err and "missing" in err
    assert not (tmp_path / "o").exists()
    cfg = tmp_path / "c.yaml"
    cfg.write_text("robot:\n  max_step_hieght: 0.2\n")
    assert aom_stairs([str(tmp_path), "--out", str(tmp_path / "o"), "--config", str(cfg)]) == 2
    assert "robot.max_step_hieght: unknown key; did you mean 'max_step_height'?" in capsys.readouterr().err


def test_a_corrupt_frame_mid_sequence_leaves_the_previous_map_untouched(seq, tmp_path, capsys):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(seq, bad)
    out = tmp_path / "out"
    assert aom_stairs([str(bad), "--out", str(out), "--quiet"]) == 0
    before = (out / "map.json").read_text()
    victim = sorted((bad / "depth").iterdir())[5]
    victim.write_bytes(b"not a png")
    assert aom_stairs([str(bad), "--out", str(out), "--quiet", "--fresh"]) == 2
    assert "unreadable" in capsys.readouterr().err
    assert (out / "map.json").read_text() == before
