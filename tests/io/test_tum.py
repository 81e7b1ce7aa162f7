"""TumSequence: association, pose interpolation, laziness, and every bad-input case."""

from __future__ import annotations

import gc
import math
import random
import re
import weakref
from pathlib import Path

import numpy as np
import pytest

import aom_torch.io.tum as tum
from aom_torch.core.errors import InputError
from aom_torch.core.types import CameraIntrinsics, Frame
from aom_torch.io.images import write_rgb
from aom_torch.io.intrinsics import write_ros_camera_info
from aom_torch.io.tum import TumSequence, associate, read_file_list, read_groundtruth

IDENTITY_Q = [0.0, 0.0, 0.0, 1.0]
YAW90_Q = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]


def where(path: Path, line: int) -> str:
    """Regex for the ``file:line:`` prefix of an InputError message."""
    return re.escape(f"{path}:{line}:")


def associate_py(first: dict, second: dict, offset: float, max_difference: float) -> list:
    """TUM's associate.py ``associate`` (all N x M pairs), kept literal as the reference."""
    first_keys = list(first)
    second_keys = list(second)
    potential_matches = [(abs(a - (b + offset)), a, b) for a in first_keys for b in second_keys
                         if abs(a - (b + offset)) < max_difference]
    potential_matches.sort()
    matches = []
    for diff, a, b in potential_matches:
        if a in first_keys and b in second_keys:
            first_keys.remove(a)
            second_keys.remove(b)
            matches.append((a, b))
    matches.sort()
    return matches


# ----------------------------------------------------------------------------- association


def test_greedy_association_takes_the_closest_pair_first_and_uses_each_stamp_once():
    # rgb 0.000 and 0.010 both have depth 0.008 nearest; greedy gives it to 0.010 (|dt| 0.002),
    # then 0.000 has nothing left, and 0.010 may not take 0.025 as well.
    assert associate([0.000, 0.010], [0.008, 0.025], 0.02) == [(1, 0)]
    # a pair exactly max_dt apart is not a candidate (strict <, as associate.py)
    assert associate([0.0], [0.5], 0.5) == []
    assert associate([], [1.0]) == [] and associate([1.0], []) == []


def test_sequence_frames_are_the_greedy_pairs(make_tum):
    seq = TumSequence(make_tum([0.000, 0.010, 0.100], [0.008, 0.025, 0.105]))
    assert len(seq) == 2
    pairs = [(seq.frame_info(i).rgb.timestamp, seq.frame_info(i).depth.timestamp) for i in range(2)]
    assert pairs == [(0.010, 0.008), (0.100, 0.105)]
    assert seq.timestamps.tolist() == [0.010, 0.100]
    # frame 0 is rgb line 5 (the 2nd data line) with depth line 4 (value 1 / 10 m)
    f = seq[0]
    assert f.rgb[0, 0, 0] == 1 and np.allclose(f.depth, 0.1)


@pytest.mark.parametrize("seed", range(30))
def test_association_equals_tum_associate_py_on_random_stamps(seed):
    rng = random.Random(seed)
    base = 1305031102.0
    a = sorted({round(base + rng.uniform(0, 1), rng.choice([2, 3, 6])) for _ in range(rng.randint(0, 40))})
    b = sorted({round(base + rng.uniform(0, 1), rng.choice([2, 3, 6])) for _ in range(rng.randint(0, 40))})
    max_dt = rng.choice([0.005, 0.01, 0.02, 0.05])
    ours = [(a[i], b[j]) for i, j in associate(a, b, max_dt)]
    assert ours == associate_py(dict.fromkeys(a), dict.fromkeys(b), 0.0, max_dt)


# ----------------------------------------------------------------------------- poses


def _yaw(rot: np.ndarray) -> float:
    return math.degrees(math.atan2(rot[1, 0], rot[0, 0]))


def test_pose_is_interpolated_linearly_and_by_slerp_at_midpoint_and_quarter(make_tum):
    gt = [[0.0, 0.0, 0.0, 0.0] + IDENTITY_Q, [1.0, 2.0, 4.0, -2.0] + YAW90_Q]
    seq = TumSequence(make_tum([0.25, 0.5], groundtruth=gt), max_pose_gap=2.0)
    quarter, mid = seq[0].T_world_cam, seq[1].T_world_cam
    np.testing.assert_allclose(quarter[:3, 3], [0.5, 1.0, -0.5], atol=1e-12)
    np.testing.assert_allclose(mid[:3, 3], [1.0, 2.0, -1.0], atol=1e-12)
    c, s = math.cos(math.radians(22.5)), math.sin(math.radians(22.5))
    np.testing.assert_allclose(quarter[:3, :3], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-12)
    assert _yaw(mid[:3, :3]) == pytest.approx(45.0, abs=1e-9)
    np.testing.assert_allclose(quarter[3], [0, 0, 0, 1])


def test_pose_at_a_groundtruth_stamp_is_that_pose_and_the_quaternion_is_normalised(make_tum):
    gt = [[0.0, 1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 2.0], [0.01, 1.0, 2.0, 3.0] + YAW90_Q]
    seq = TumSequence(make_tum([0.0], groundtruth=gt))
    np.testing.assert_allclose(seq[0].T_world_cam[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(seq[0].T_world_cam[:3, 3], [1, 2, 3])


def test_poses_outside_the_groundtruth_span_by_more_than_max_dt_are_none(make_tum):
    gt = [[1.0, 0.0, 0.0, 0.0] + IDENTITY_Q, [1.01, 1.0, 0.0, 0.0] + IDENTITY_Q]
    stamps = [0.90, 0.99, 1.005, 1.025, 1.2]
    seq = TumSequence(make_tum(stamps, groundtruth=gt))
    poses = [seq.frame_info(i).pose for i in range(len(seq))]
    assert poses[0] is None                        # 0.10 s before the first pose
    np.testing.assert_allclose(poses[1][:3], [0.0, 0.0, 0.0])   # 0.01 s before: first pose
    np.testing.assert_allclose(poses[2][:3], [0.5, 0.0, 0.0])   # between: interpolated
    np.testing.assert_allclose(poses[3][:3], [1.0, 0.0, 0.0])   # 0.015 s after: last pose
    assert poses[4] is None and seq[4].T_world_cam is None


def test_no_pose_inside_a_groundtruth_gap_longer_than_max_pose_gap(make_tum):
    gt = [[0.0, 0.0, 0.0, 0.0] + IDENTITY_Q, [2.0, 2.0, 0.0, 0.0] + IDENTITY_Q]
    seq = TumSequence(make_tum([0.01, 1.0, 1.99], groundtruth=gt), max_pose_gap=0.5)
    assert seq.frame_info(1).pose is None
    np.testing.assert_allclose(seq.frame_info(0).pose[:3], [0.01, 0, 0])  # near an end: interpolated
    np.testing.assert_allclose(seq.frame_info(2).pose[:3], [1.99, 0, 0])
    seq = TumSequence(seq.path, max_pose_gap=5.0)
    np.testing.assert_allclose(seq.frame_info(1).pose[:3], [1.0, 0, 0])


def test_without_groundtruth_poses_are_none_unless_required(make_tum):
    path = make_tum([0.0, 0.1])
    assert TumSequence(path)[0].T_world_cam is None
    with pytest.raises(InputError, match=re.escape(str(path / "groundtruth.txt")) + ".*missing"):
        TumSequence(path, require_poses=True)


def test_require_poses_names_the_first_frame_without_pose(make_tum):
    gt = [[0.0, 0.0, 0.0, 0.0] + IDENTITY_Q, [0.01, 0.0, 0.0, 0.0] + IDENTITY_Q]
    path = make_tum([0.0, 0.5], groundtruth=gt)
    with pytest.raises(InputError, match=where(path / "rgb.txt", 5) + ".*no ground-truth pose"):
        TumSequence(path, require_poses=True)


# ----------------------------------------------------------------------------- frames


def test_frames_have_metric_depth_rgb_and_kinect_default_scaled_to_the_image(make_tum):
    seq = TumSequence(make_tum([1.0, 2.0], size=(8, 6)))
    frames = list(seq)
    assert [f.index for f in frames] == [0, 1] and [f.timestamp for f in frames] == [1.0, 2.0]
    f = frames[1]
    assert isinstance(f, Frame) and f.rgb.shape == (6, 8, 3) and f.depth.dtype == np.float32
    np.testing.assert_allclose(f.depth, 0.2)
    assert f.intrinsics == CameraIntrinsics.kinect_default(8, 6)
    assert f.name == "rgb/2.000000.png"
    assert seq[-1].timestamp == 2.0
    with pytest.raises(IndexError):
        seq[2]


def test_depth_scale_is_applied(make_tum):
    seq = TumSequence(make_tum([1.0]), depth_scale=1000.0)
    np.testing.assert_allclose(seq[0].depth, 0.1 * 5000 / 1000)


def test_camera_yaml_in_the_folder_is_used(make_tum):
    path = make_tum([1.0])
    write_ros_camera_info(path / "camera.yaml", CameraIntrinsics(10.0, 11.0, 3.5, 2.5, 8, 6))
    assert TumSequence(path)[0].intrinsics == CameraIntrinsics(10.0, 11.0, 3.5, 2.5, 8, 6)


# ----------------------------------------------------------------------------- laziness


def test_construction_reads_no_image_and_iteration_keeps_no_frame_alive(make_tum, monkeypatch):
    calls = {"rgb": 0, "depth": 0}
    real_rgb, real_depth = tum.read_rgb, tum.read_depth

    def count_rgb(p):
        calls["rgb"] += 1
        return real_rgb(p)

    def count_depth(p, s):
        calls["depth"] += 1
        return real_depth(p, s)

    monkeypatch.setattr(tum, "read_rgb", count_rgb)
    monkeypatch.setattr(tum, "read_depth", count_depth)
    seq = TumSequence(make_tum([0.1 * k for k in range(6)]))
    assert calls == {"rgb": 0, "depth": 0} and len(seq) == 6
    refs = []
    k = 0  # (no enumerate: its reused result tuple would keep the last frame alive)
    for frame in seq:
        k += 1
        assert calls == {"rgb": k, "depth": k}  # one frame read per step, not ahead
        refs.append(weakref.ref(frame))
        del frame
        gc.collect()
        assert all(r() is None for r in refs)  # the sequence holds no frame


def test_ten_thousand_frame_listing_is_parsed_without_touching_images(tmp_path, monkeypatch):
    root = tmp_path / "long"
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    write_rgb(root / "rgb" / "a.png", np.zeros((6, 8, 3), np.uint8))
    from aom_torch.io.images import write_depth
    write_depth(root / "depth" / "a.png", np.ones((6, 8), np.float32))
    n = 10_000
    t = 1305031102.0 + np.arange(n) / 30.0
    (root / "rgb.txt").write_text("".join(f"{s:.6f} rgb/a.png\n" for s in t))
    (root / "depth.txt").write_text("".join(f"{s + 0.003:.6f} depth/a.png\n" for s in t))
    g = 1305031102.0 + np.arange(n * 4) / 100.0  # 100 Hz over the 333 s of frames
    (root / "groundtruth.txt").write_text("".join(f"{s:.4f} {s - 1305031102.0:.4f} 0 0 0 0 0 1\n" for s in g))

    def no_images(*a, **k):
        raise AssertionError("an image was read at construction")

    monkeypatch.setattr(tum, "read_rgb", no_images)
    monkeypatch.setattr(tum, "read_depth", no_images)
    seq = TumSequence(root)
    assert len(seq) == n
    info = seq.frame_info(n - 1)
    assert info.pose is not None and info.pose[0] == pytest.approx((n - 1) / 30.0, abs=1e-6)


# ----------------------------------------------------------------------------- bad input


def test_missing_rgb_file_raises_when_read_and_in_validate(make_tum):
    path = make_tum([0.0, 0.1, 0.2])
    (path / "rgb" / "0.100000.png").unlink()
    seq = TumSequence(path)  # construction does not look at images
    seq[0]
    with pytest.raises(InputError, match=where(path / "rgb.txt", 5) + r" rgb image 'rgb/0\.100000\.png' is missing"):
        seq[1]
    with pytest.raises(InputError, match=where(path / "rgb.txt", 5) + ".*missing"):
        seq.validate()
    with pytest.raises(InputError, match=where(path / "rgb.txt", 5)):
        seq.validate(check_headers=False)


def test_missing_depth_file_names_depth_txt(make_tum):
    path = make_tum([0.0, 0.1])
    (path / "depth" / "0.000000.png").unlink()
    with pytest.raises(InputError, match=where(path / "depth.txt", 4) + ".*missing"):
        TumSequence(path)[0]


def test_unreadable_png_names_list_file_line_and_image(make_tum):
    path = make_tum([0.0, 0.1])
    (path / "rgb" / "0.100000.png").write_bytes(b"\x89PNG\r\n\x1a\n this is not really a png")
    seq = TumSequence(path)
    with pytest.raises(InputError, match=where(path / "rgb.txt", 5) + r".*0\.100000\.png.*unreadable"):
        seq[1]
    with pytest.raises(InputError, match=where(path / "rgb.txt", 5) + ".*not a valid PNG"):
        seq.validate()


def test_eight_bit_depth_is_rejected(make_tum):
    path = make_tum([0.0, 0.1])
    write_rgb(path / "depth" / "0.100000.png", np.zeros((6, 8, 3), np.uint8))  # 8-bit colour as depth
    seq = TumSequence(path)
    with pytest.raises(InputError, match=where(path / "depth.txt", 5) + ".*depth image"):
        seq[1]
    from aom_torch.io.images import write_mask
    write_mask(path / "depth" / "0.100000.png", np.zeros((6, 8), np.uint8))  # 8-bit grey
    with pytest.raises(InputError, match=where(path / "depth.txt", 5) + ".*16-bit"):
        seq[1]
    with pytest.raises(InputError, match=where(path / "depth.txt", 5) + ".*16-bit"):
        seq.validate()


@pytest.mark.parametrize("name", ["rgb.txt", "depth.txt"])
def test_non_increasing_timestamps_in_image_lists(make_tum, name):
    path = make_tum([0.0, 0.1, 0.2])
    lines = (path / name).read_text().splitlines()
    lines[5] = lines[5].replace("0.200000", "0.050000", 1)
    (path / name).write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=where(path / name, 6) + " timestamps must increase"):
        TumSequence(path)
    lines[5] = lines[5].replace("0.050000", "0.100000", 1)  # equal is not increasing either
    (path / name).write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=where(path / name, 6) + " timestamps must increase"):
        TumSequence(path)


def test_non_increasing_groundtruth_timestamps(make_tum):
    gt = [[0.0, 0, 0, 0] + IDENTITY_Q, [0.2, 0, 0, 0] + IDENTITY_Q, [0.1, 0, 0, 0] + IDENTITY_Q]
    path = make_tum([0.0], groundtruth=gt)
    with pytest.raises(InputError, match=where(path / "groundtruth.txt", 6) + " timestamps must increase"):
        TumSequence(path)


@pytest.mark.parametrize("bad, message", [
    ("nan", "must be finite"), ("inf", "must be finite"), ("-inf", "must be finite"), ("x1", "must be a number"),
])
def test_nan_inf_or_text_in_a_pose(make_tum, bad, message):
    path = make_tum([0.0])
    (path / "groundtruth.txt").write_text(f"0.0 0 0 0 0 0 0 1\n0.1 1 {bad} 0 0 0 0 1\n")
    with pytest.raises(InputError, match=where(path / "groundtruth.txt", 2) + f" ty {message}"):
        TumSequence(path)


def test_zero_quaternion(make_tum):
    path = make_tum([0.0])
    (path / "groundtruth.txt").write_text("# gt\n\n0.0 0 0 0 0 0 0 0\n")
    with pytest.raises(InputError, match=where(path / "groundtruth.txt", 3) + " quaternion .* is zero"):
        TumSequence(path)


@pytest.mark.parametrize("name, line, message", [
    ("rgb.txt", "0.5 rgb/a.png extra", "expected 2 columns"),
    ("rgb.txt", "0.5", "expected 2 columns"),
    ("depth.txt", "abc depth/a.png", "timestamp must be a number"),
    ("depth.txt", "nan depth/a.png", "timestamp must be finite"),
    ("groundtruth.txt", "0.5 0 0 0 0 0 1", "expected 8 columns"),
    ("groundtruth.txt", "0.5 0 0 0 0 0 0 1 9", "expected 8 columns"),
    ("groundtruth.txt", "0.5 0 0 0 0 0 0 one", "qw must be a number"),
])
def test_malformed_lines(make_tum, name, line, message):
    path = make_tum([0.0], groundtruth=[[0.0, 0, 0, 0] + IDENTITY_Q])
    text = (path / name).read_text()
    (path / name).write_text(text + line + "\n")
    lineno = len(text.splitlines()) + 1
    with pytest.raises(InputError, match=where(path / name, lineno) + " " + message):
        TumSequence(path)


def test_invalid_utf8_line(make_tum):
    path = make_tum([0.0])
    (path / "rgb.txt").write_bytes(b"# c\n0.0 rgb/\xff.png\n")
    with pytest.raises(InputError, match=where(path / "rgb.txt", 2) + " line is not valid UTF-8"):
        TumSequence(path)


def test_empty_sequences(make_tum, tmp_path):
    path = make_tum([0.0])
    (path / "rgb.txt").write_text("# nothing but comments\n\n   \n")
    with pytest.raises(InputError, match=re.escape(str(path / "rgb.txt")) + ": empty sequence"):
        TumSequence(path)
    path = make_tum([0.0], [1.0], name="apart")  # stamps 1 s apart: nothing associates
    with pytest.raises(InputError, match=re.escape(str(path / "rgb.txt")) + ": empty sequence.*depth.txt"):
        TumSequence(path)
    (path / "depth.txt").unlink()
    with pytest.raises(InputError, match=re.escape(str(path / "depth.txt")) + ": image list is missing"):
        TumSequence(path)
    with pytest.raises(InputError, match="sequence folder is missing"):
        TumSequence(tmp_path / "nowhere")


def test_rgb_and_depth_of_different_sizes(make_tum):
    path = make_tum([0.0], size=(8, 6), depth_size=(4, 3))
    seq = TumSequence(path)
    with pytest.raises(InputError, match=where(path / "rgb.txt", 4) + r" rgb image .* is 8x6 but its depth image .* is 4x3"):
        seq[0]
    with pytest.raises(InputError, match=where(path / "rgb.txt", 4) + " .* is 8x6 but its depth"):
        seq.validate()


def test_image_size_other_than_the_intrinsics(make_tum):
    path = make_tum([0.0], size=(8, 6))
    write_ros_camera_info(path / "camera.yaml", CameraIntrinsics.kinect_default())
    seq = TumSequence(path)
    msg = where(path / "rgb.txt", 4) + r" .*camera\.yaml: intrinsics are for 640x480 images but the images are 8x6"
    with pytest.raises(InputError, match=msg):
        seq[0]
    with pytest.raises(InputError, match=msg):
        seq.validate()


def test_bad_arguments():
    with pytest.raises(InputError, match="depth_scale"):
        TumSequence(Path(__file__).parent, depth_scale=0)


def test_parsers_accept_tabs_commas_and_crlf(tmp_path):
    p = tmp_path / "rgb.txt"
    p.write_bytes(b"# c\r\n1.0\trgb/a.png\r\n  2.0,rgb/b.png\r\n\r\n")
    assert [tuple(e) for e in read_file_list(p)] == [(1.0, "rgb/a.png", 2), (2.0, "rgb/b.png", 3)]
    g = tmp_path / "gt.txt"
    g.write_text("1.0 1 2 3 0 0 0 1\n")
    track = read_groundtruth(g)
    assert track.timestamps.tolist() == [1.0] and track.lines.tolist() == [1]
