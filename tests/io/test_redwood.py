"""Redwood .log trajectories and RedwoodSequence, on the real folder and on bad files."""

from __future__ import annotations

import re
import shutil

import numpy as np
import open3d as o3d
import pytest

from aom_torch.core.errors import InputError
from aom_torch.core.types import CameraIntrinsics
from aom_torch.io.redwood import LogEntry, RedwoodSequence, read_log, read_log_lines, write_log


def where(path, line=None) -> str:
    return re.escape(f"{path}:{line}:" if line is not None else f"{path}:")


def test_real_trajectory_matches_open3d_reader(real_dir):
    entries = read_log(real_dir / "redwood" / "trajectory.log")
    ref = o3d.io.read_pinhole_camera_trajectory(str(real_dir / "redwood" / "trajectory.log"))
    assert len(entries) == len(ref.parameters) == 5
    assert [e.ids for e in entries] == [(i, i, i + 1) for i in range(5)]
    assert [line for _, line in read_log_lines(real_dir / "redwood" / "trajectory.log")] == [1, 6, 11, 16, 21]
    for e, p in zip(entries, ref.parameters):  # Open3D keeps world-to-camera extrinsics
        np.testing.assert_allclose(np.linalg.inv(p.extrinsic), e.matrix, atol=1e-12)


def test_write_then_read_is_exact_and_open3d_reads_it(tmp_path, real_dir):
    entries = read_log(real_dir / "redwood" / "trajectory.log")
    out = tmp_path / "t.log"
    write_log(out, [(e.ids, e.matrix) for e in entries])
    again = read_log(out)
    assert [e.ids for e in again] == [e.ids for e in entries]
    for a, b in zip(again, entries):
        assert np.array_equal(a.matrix, b.matrix)
    ref = o3d.io.read_pinhole_camera_trajectory(str(out))
    np.testing.assert_allclose(np.linalg.inv(ref.parameters[2].extrinsic), entries[2].matrix, atol=1e-12)


def test_odometry_log_reads(real_dir):
    odo = read_log(real_dir / "redwood" / "odometry.log")
    assert len(odo) == 5 and odo[0].ids == (0, 0, 1)
    np.testing.assert_allclose(odo[0].matrix[:3, 3], [2.0, 2.0, -0.3])


GOOD = "0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n"


@pytest.mark.parametrize("text, line, message", [
    ("0 0\n" + GOOD[6:], 1, "expected a metadata line of 3 integers"),
    ("0 0 1.5\n" + GOOD[6:], 1, "metadata must be 3 integers"),
    (GOOD + "1 1 2\n1 0 0 0\n0 1 0\n0 0 1 0\n0 0 0 1\n", 8, "expected a matrix row of 4 numbers"),
    (GOOD.replace("0 1 0 0", "0 1 zero 0"), 3, "matrix value must be a number"),
    (GOOD.replace("0 1 0 0", "0 1 nan 0"), 3, "matrix value must be finite"),
    (GOOD + "1 1 2\n1 0 0 0\n0 1 0 0\n", 6, r"incomplete item: .* got 2 lines"),
    (GOOD.replace("1 0 0 0", "2 0 0 0"), 1, "matrix is not a rigid transform"),
    (GOOD.replace("0 0 0 1", "0 0 1 1"), 1, "matrix is not a rigid transform"),
    (GOOD.replace("0 0 1 0\n", "0 0 -1 0\n"), 1, "matrix is not a rigid transform"),  # a reflection
])
def test_bad_log_files_name_file_and_line(tmp_path, text, line, message):
    p = tmp_path / "bad.log"
    p.write_text(text)
    with pytest.raises(InputError, match=where(p, line) + " " + message):
        read_log(p)


def test_blank_lines_are_skipped_and_empty_log_is_empty(tmp_path):
    p = tmp_path / "a.log"
    p.write_text("\n" + GOOD.replace("\n", "\n\n"))
    assert len(read_log(p)) == 1 and read_log_lines(p)[0][1] == 2
    p.write_text("")
    assert read_log(p) == []


# ----------------------------------------------------------------------------- sequence


def test_real_redwood_sequence(real_dir):
    seq = RedwoodSequence(real_dir / "redwood")
    traj = read_log(real_dir / "redwood" / "trajectory.log")
    assert len(seq) == 5
    frames = list(seq)
    for i, f in enumerate(frames):
        assert f.rgb.shape == (480, 640, 3) and f.depth.dtype == np.float32
        assert f.intrinsics == CameraIntrinsics.kinect_default()
        np.testing.assert_array_equal(f.T_world_cam, traj[i].matrix)
        assert f.timestamp == pytest.approx(i / 30.0) and f.name == f"color/{i:05d}.jpg"
    assert 0.0 < frames[0].depth.max() < 3.0
    seq.validate()


def test_without_rgbd_match_files_pair_by_rank_and_without_trajectory_no_poses(tmp_path, real_dir):
    root = tmp_path / "rw"
    shutil.copytree(real_dir / "redwood" / "color", root / "color")
    shutil.copytree(real_dir / "redwood" / "depth", root / "depth")
    seq = RedwoodSequence(root)
    assert len(seq) == 5 and seq.frame_info(3).depth.name == "00003.png"
    assert seq[0].T_world_cam is None
    (root / "depth" / "00004.png").unlink()
    with pytest.raises(InputError, match=where(root) + " 5 colour images but 4 depth images"):
        RedwoodSequence(root)


def test_redwood_missing_image_and_bad_trajectory(tmp_path, real_dir):
    root = tmp_path / "rw"
    shutil.copytree(real_dir / "redwood", root)
    (root / "color" / "00002.jpg").unlink()
    seq = RedwoodSequence(root)
    with pytest.raises(InputError, match=where(root / "rgbd.match", 3) + " image file is missing"):
        seq[2]
    with pytest.raises(InputError, match=where(root / "rgbd.match", 3) + " image .*00002.jpg.* is missing"):
        seq.validate()
    text = (root / "trajectory.log").read_text().replace("4 4 5", "4 4 9")
    (root / "trajectory.log").write_text(text)
    with pytest.raises(InputError, match=where(root / "trajectory.log", 21) + " frame number 9 .* outside 1..5"):
        RedwoodSequence(root)
    (root / "trajectory.log").write_text(text.replace("4 4 9", "4 4 1"))
    with pytest.raises(InputError, match=where(root / "trajectory.log", 21) + r" frame number 1 already has a pose \(line 1\)"):
        RedwoodSequence(root)
    with pytest.raises(InputError, match="not a Redwood folder"):
        RedwoodSequence(tmp_path)


def test_redwood_construction_reads_no_image(real_dir, monkeypatch):
    import aom_torch.io.redwood as rw

    def boom(*a, **k):
        raise AssertionError("image read")

    monkeypatch.setattr(rw, "read_rgb", boom)
    monkeypatch.setattr(rw, "read_depth", boom)
    assert len(RedwoodSequence(real_dir / "redwood")) == 5


def test_log_entry_is_a_plain_pair():
    ids, m = LogEntry((0, 0, 1), np.eye(4))
    assert ids == (0, 0, 1) and m.shape == (4, 4)
