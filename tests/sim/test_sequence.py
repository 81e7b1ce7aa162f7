"""Determinism, file layout, CLI, trajectories."""

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.io.images import read_depth, read_rgb
from aom_torch.sim import generate_sequence, get_scene, list_scenes
from aom_torch.sim.sequence import Simulator


def _hash_dir(p: Path) -> dict:
    return {str(f.relative_to(p)): hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(p.rglob("*")) if f.is_file()}


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("seq")
    kw = dict(scene="random", num_frames=3, width=96, height=72, progress=False)
    a = generate_sequence(root / "a", seed=11, **kw)
    b = generate_sequence(root / "b", seed=11, **kw)
    c = generate_sequence(root / "c", seed=12, **kw)
    return a, b, c


def test_same_seed_gives_byte_identical_files_and_another_seed_differs(two_runs):
    a, b, c = two_runs
    ha, hb, hc = _hash_dir(a), _hash_dir(b), _hash_dir(c)
    assert ha == hb and len(ha) > 20
    assert ha != hc


def test_folder_is_a_tum_sequence_with_ground_truth(two_runs):
    seq = two_runs[0]
    for name in ("rgb.txt", "depth.txt", "groundtruth.txt", "camera.yaml", "detections.jsonl", "groundtruth.json"):
        assert (seq / name).is_file(), name
    doc = json.loads((seq / "groundtruth.json").read_text())
    assert doc["num_frames"] == 3 and len(doc["frames"]) == 3 and doc["depth_scale"] == 5000.0
    assert doc["intrinsics"]["width"] == 96 and doc["attributes"][0] == "metal"
    for fr in doc["frames"]:
        for key in ("rgb", "depth", "mask", "parts"):
            assert (seq / fr[key]).is_file()
        assert len(fr["pose"]) == 7
    for obj in doc["objects"]:
        assert (seq / obj["points"]).is_file() and len(obj["attributes"]) == 30
        assert obj["class"] in ("bottle", "chair", "sofa", "diningtable", "tvmonitor", "stairway")
    rgb = read_rgb(seq / doc["frames"][0]["rgb"])
    dep = read_depth(seq / doc["frames"][0]["depth"])
    assert rgb.shape == (72, 96, 3) and dep.shape == (72, 96)
    for line in (seq / "detections.jsonl").read_text().splitlines():
        d = json.loads(line)
        assert set(d) == {"timestamp", "class", "box", "score"}
    assert not any(p.name.startswith(".") for p in seq.parent.iterdir())


def test_tum_reader_loads_the_written_sequence(two_runs):
    from aom_torch.io.tum import TumSequence

    s = TumSequence(two_runs[0])
    assert len(s) == 3
    f = s[1]
    assert f.rgb.shape == (72, 96, 3) and f.T_world_cam is not None and f.intrinsics.fx == pytest.approx(525 * 96 / 640)


def _cli(argv):
    from aom_torch.cli import sim_cmd

    p = argparse.ArgumentParser(prog="aom")
    sub = p.add_subparsers()
    sim_cmd.register(sub)
    args = p.parse_args(["sim"] + argv)
    return args.func(args)


def test_cli_writes_every_listed_file(tmp_path, capsys):
    out = tmp_path / "seq"
    assert _cli(["--out", str(out), "--scene", "stairs", "--frames", "4", "--width", "80", "--height", "60",
                 "--seed", "2", "--no-progress", "--drift"]) == 0
    for lst in ("rgb.txt", "depth.txt"):
        lines = [l for l in (out / lst).read_text().splitlines() if l and not l.startswith("#")]
        assert len(lines) == 4
        for l in lines:
            assert (out / l.split()[1]).is_file()
    gt = [l for l in (out / "groundtruth.txt").read_text().splitlines() if l and not l.startswith("#")]
    assert len(gt) == 4 and all(len(l.split()) == 8 for l in gt)
    od = [l for l in (out / "odometry.txt").read_text().splitlines() if l and not l.startswith("#")]
    assert len(od) == 4
    doc = json.loads((out / "groundtruth.json").read_text())
    st = [o for o in doc["objects"] if o["class"] == "stairway"]
    assert st and set(st[0]["parameters"]) >= {"step_height", "step_depth", "width", "height", "depth", "pitch_deg",
                                                "num_steps"}
    assert "yaw_deg" in st[0]["box"]
    assert "wrote" in capsys.readouterr().out


def test_cli_lists_scenes_and_refuses_bad_input(tmp_path, capsys):
    assert _cli(["--list"]) == 0
    text = capsys.readouterr().out
    assert all(n in text for n in ("default", "stairs", "office", "kitchen", "corridor", "bedroom", "stairwell"))
    with pytest.raises(InputError, match="--out"):
        _cli([])
    with pytest.raises(InputError, match="unknown scene 'nowhere'"):
        _cli(["--out", str(tmp_path / "x"), "--scene", "nowhere"])
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("x")
    with pytest.raises(InputError, match="not empty"):
        _cli(["--out", str(tmp_path / "full"), "--frames", "1", "--width", "32", "--height", "24"])
    with pytest.raises(InputError, match="--frames"):
        _cli(["--out", str(tmp_path / "y"), "--frames", "0"])


def test_registry_has_one_scene_per_room_type_and_the_default_requirements():
    names = list_scenes()
    for n in ("default", "office", "lounge", "kitchen", "corridor", "bedroom", "stairwell", "stairs"):
        assert n in names
    d = get_scene("default")
    assert d.room_type == "lounge" and 100 <= d.num_frames <= 300
    assert all(d.required.get(c, 0) >= 1 for c in ("bottle", "chair", "sofa", "diningtable", "tvmonitor", "stairway"))


def test_default_sequence_is_long_enough_for_the_whole_tour():
    """The demo's frames cover the planned tour (not cut off before its last target)."""
    def covered(n):
        P = Simulator("default", seed=0, width=64, height=48, num_frames=n).trajectory.poses[:, :3, 3]
        return float(np.linalg.norm(np.diff(P[:, :2], axis=0), axis=1).sum())

    d = get_scene("default")
    assert covered(d.num_frames) >= 0.9 * covered(4 * d.num_frames)


def test_default_scene_contains_every_class(small_sim):
    cats = {o.category for o in small_sim.world.targets}
    assert cats >= {"bottle", "chair", "sofa", "diningtable", "tvmonitor", "stairway"}


def test_camera_path_is_robot_like_and_never_inside_geometry(small_sim):
    import open3d as o3d

    tr = small_sim.trajectory
    P = tr.poses
    z = P[:, 2, 3]
    assert 0.4 <= z.min() and z.max() <= 1.5 and np.ptp(z) < 0.05
    fwd = P[:, :3, 2]
    pitch = np.degrees(np.arcsin(fwd[:, 2]))
    assert pitch.min() > -35 and pitch.max() < 8
    right = P[:, :3, 0]
    assert np.abs(right[:, 2]).max() < 0.05  # small roll
    d = small_sim.renderer.scene.compute_distance(o3d.core.Tensor(P[:, :3, 3].astype(np.float32))).numpy()
    assert d.min() > 0.14
    step = np.linalg.norm(np.diff(P[:, :3, 3], axis=0), axis=1) * small_sim.spec.fps
    assert step.max() < 1.2
    assert np.allclose(np.diff(tr.timestamps), 1 / small_sim.spec.fps)


def test_simulator_frames_are_reproducible_and_in_memory(small_sim):
    a = small_sim.frame(2)
    b = small_sim.frame(2)
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    assert a.rgb.dtype == np.uint8 and a.depth.dtype == np.float32 and a.depth_clean.dtype == np.float32
    f = a.to_frame(small_sim.K)
    assert f.width == 160 and all(d.class_name in ("bottle", "chair", "sofa", "diningtable", "tvmonitor")
                                  for d in f.detections)
    with pytest.raises(InputError, match="out of range"):
        small_sim.frame(10_000)


def test_frames_rendered_in_worker_processes_are_identical(tmp_path, monkeypatch):
    from aom_torch.sim import writer

    monkeypatch.setattr(writer, "PROCESS_MIN_FRAMES", 1)
    monkeypatch.setattr(writer, "CHUNK", 2)
    monkeypatch.setattr(writer, "PARENT_RENDERS", False)
    kw = dict(scene="random", seed=5, num_frames=6, width=64, height=48, progress=False)
    a = generate_sequence(tmp_path / "serial", workers=1, **kw)
    b = generate_sequence(tmp_path / "parallel", workers=2, **kw)
    assert writer.LAST_WORKER_CHUNKS == 3
    assert _hash_dir(a) == _hash_dir(b)


def test_noise_seed_redraws_noise_and_detections_but_keeps_room_and_path():
    a = Simulator("random", seed=4, width=64, height=48, num_frames=2)
    b = Simulator("random", seed=4, width=64, height=48, num_frames=2, noise_seed=1)
    np.testing.assert_array_equal(a.trajectory.poses, b.trajectory.poses)
    fa, fb = a.frame(1), b.frame(1)
    np.testing.assert_array_equal(fa.depth_clean, fb.depth_clean)
    assert not np.array_equal(fa.depth, fb.depth)
