"""ROS bags as sequences: the same frames, poses and map as the TUM folder they were written from.

References: the TUM folder read by :class:`~aom_torch.io.tum.TumSequence` (images, ground-truth
poses, camera.yaml), the simulator's ground truth, and OpenCV's grey conversion for mono8.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags")

from aom_torch.cli.main import main  # noqa: E402
from aom_torch.core.errors import InputError  # noqa: E402
from aom_torch.core.geometry import pose_from_tum  # noqa: E402
from aom_torch.io.rosbag import BagSequence, is_bag_path  # noqa: E402
from aom_torch.io.tum import TumSequence  # noqa: E402
from aom_torch.ros.bag_writer import BagTopics, _Msgs, stamp_to_ns, write_tum_bag  # noqa: E402

FRAMES = 6
RGB, DEPTH, INFO = BagTopics().rgb, BagTopics().depth, BagTopics().info


@pytest.fixture(scope="module")
def sim_seq(tmp_path_factory) -> Path:
    from aom_torch.sim.writer import generate_sequence

    root = tmp_path_factory.mktemp("bagsim")
    return generate_sequence(root / "seq", scene="default", seed=0, num_frames=FRAMES, width=160, height=120,
                             progress=False, workers=1)


@pytest.fixture(scope="module")
def tum(sim_seq) -> TumSequence:
    return TumSequence(sim_seq)


def _bag(sim_seq: Path, tmp_path: Path, fmt: str = "mcap", name: str = "bag", **kw) -> Path:
    out = tmp_path / (name + (".bag" if fmt == "ros1" else ""))
    return write_tum_bag(sim_seq, out, fmt, **kw)


def _custom_bag(path: Path, fmt: str, messages: list[tuple[str, str, int, object]]) -> Path:
    """A bag of hand-made messages ``(topic, msgtype, ns, msg)``."""
    m = _Msgs(fmt)
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer
        w = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    conns: dict[str, object] = {}
    with w:
        for topic, typ, ns, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=m.ts)
            w.write(conns[topic], ns, m.serialize(msg, typ))
    return path


# ---------------------------------------------------------------------------------------- same frames


@pytest.mark.parametrize("fmt", ["ros1", "sqlite3", "mcap"])
def test_bag_frames_equal_the_tum_frames_bit_for_bit(sim_seq, tum, tmp_path, fmt):
    bag = _bag(sim_seq, tmp_path, fmt)
    assert is_bag_path(bag)
    seq = BagSequence(bag)
    assert seq.topics == {"rgb": RGB, "depth": DEPTH, "info": INFO, "poses": "/tf"}
    assert (seq.world_frame, seq.camera_frame) == ("world", "camera_color_optical_frame")
    assert len(seq) == len(tum) == FRAMES
    np.testing.assert_array_equal(seq.timestamps, tum.timestamps)
    for f, g in zip(seq, tum):
        np.testing.assert_array_equal(f.rgb, g.rgb)
        np.testing.assert_array_equal(f.depth, g.depth)
        np.testing.assert_array_equal(f.T_world_cam, g.T_world_cam)
        assert f.intrinsics == g.intrinsics
    seq.validate()


def test_a_bare_mcap_file_and_a_bare_db3_file_open_too(sim_seq, tum, tmp_path):
    for fmt, suffix in (("mcap", ".mcap"), ("sqlite3", ".db3")):
        folder = _bag(sim_seq, tmp_path, fmt, name=f"b_{fmt}")
        seq = BagSequence(folder / f"b_{fmt}{suffix}")
        np.testing.assert_array_equal(seq[-1].rgb, tum[-1].rgb)


def test_stamps_survive_the_nanosecond_round_trip():
    for t in (1305031102.175304, 1000.2, 0.000001, 1e9 + 0.1):
        ns = stamp_to_ns(t)
        assert ns / 1_000_000_000 == t


@pytest.mark.parametrize("encoding", ["bgr8", "rgba8", "bgra8", "mono8"])
def test_colour_encodings_decode_to_the_rgb_of_the_tum_frame(sim_seq, tum, tmp_path, encoding):
    seq = BagSequence(_bag(sim_seq, tmp_path, rgb_encoding=encoding, max_frames=2))
    got, ref = seq[1].rgb, tum[1].rgb
    if encoding == "mono8":
        grey = cv2.cvtColor(ref, cv2.COLOR_RGB2GRAY)
        np.testing.assert_array_equal(got, np.repeat(grey[..., None], 3, axis=2))
    else:
        np.testing.assert_array_equal(got, ref)


def test_16uc1_millimetre_depth_is_the_tum_depth_to_half_a_millimetre(sim_seq, tum, tmp_path):
    seq = BagSequence(_bag(sim_seq, tmp_path, depth_encoding="16UC1", max_frames=2))
    got, ref = seq[1].depth, tum[1].depth
    np.testing.assert_array_equal(got > 0, ref > 0)
    assert np.abs(got - ref).max() <= 0.0005 + 1e-6


def test_tf_chain_through_a_static_mount_gives_the_groundtruth_pose(sim_seq, tum, tmp_path):
    mount = pose_from_tum([0.1, -0.05, 0.3, 0.5, -0.5, 0.5, -0.5])  # base_link -> optical frame
    seq = BagSequence(_bag(sim_seq, tmp_path, mount=mount))
    assert seq.world_frame == "world" and len(seq._chain) == 2
    for i in range(len(seq)):
        np.testing.assert_allclose(seq.frame_info(i).pose, tum[i].T_world_cam, atol=1e-12)
    # the chain may also stop below the root, and the camera frame can be named
    seq = BagSequence(_bag(sim_seq, tmp_path, name="b2", mount=mount), world_frame="base_link",
                      camera_frame="camera_color_optical_frame")
    np.testing.assert_allclose(seq.frame_info(0).pose, mount, atol=1e-15)


@pytest.mark.parametrize("pose_type", ["odometry", "pose"])
def test_a_pose_topic_gives_the_groundtruth_pose(sim_seq, tum, tmp_path, pose_type):
    bag = _bag(sim_seq, tmp_path, pose_topic="/camera/odom", pose_type=pose_type)
    seq = BagSequence(bag)  # found from the message type: there is no /tf
    assert seq.topics["poses"] == "/camera/odom" and seq.world_frame == "world"
    for i in range(len(seq)):
        np.testing.assert_array_equal(seq.frame_info(i).pose, tum[i].T_world_cam)


def test_a_bag_without_poses_gives_frames_without_poses(sim_seq, tmp_path):
    seq = BagSequence(_bag(sim_seq, tmp_path, omit=["poses"], max_frames=2))
    assert seq.topics["poses"] is None and seq[0].T_world_cam is None
    with pytest.raises(InputError, match="no pose"):
        BagSequence(_bag(sim_seq, tmp_path, name="b2", omit=["poses"], max_frames=2), require_poses=True)


def test_without_camera_info_an_intrinsics_file_or_the_kinect_default_applies(sim_seq, tum, tmp_path):
    bag = _bag(sim_seq, tmp_path, omit=["info"], max_frames=2)
    assert BagSequence(bag, intrinsics_file=sim_seq / "camera.yaml")[0].intrinsics == tum[0].intrinsics
    k = BagSequence(bag)[0].intrinsics
    assert (k.fx, k.width) == (525.0 / 4, 160)


# ---------------------------------------------------------------------------------------- aom map


def test_aom_map_on_a_bag_writes_the_same_map_json_as_on_the_tum_folder(sim_seq, tmp_path, capsys):
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("general:\n  threads: 1\n")
    bag = _bag(sim_seq, tmp_path, "mcap")
    common = ["--no-attributes", "--no-stairs", "--all", "--quiet", "--config", str(cfg)]
    assert main(["map", str(sim_seq), "--out", str(tmp_path / "m_tum")] + common) == 0
    assert main(["map", str(bag), "--detections", str(sim_seq / "detections.jsonl"),
                 "--out", str(tmp_path / "m_bag")] + common) == 0
    a = json.loads((tmp_path / "m_tum" / "map.json").read_text())
    b = json.loads((tmp_path / "m_bag" / "map.json").read_text())
    assert a["objects"], "the TUM run found no object: the comparison would be empty"
    assert a == b


def test_aom_map_on_a_bag_without_detections_is_a_one_line_error(sim_seq, tmp_path, capsys):
    bag = _bag(sim_seq, tmp_path, max_frames=2)
    assert main(["map", str(bag), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--detections" in err and "\n" not in err


def test_aom_map_names_a_missing_topic_in_one_line(sim_seq, tmp_path, capsys):
    bag = _bag(sim_seq, tmp_path, max_frames=2)
    assert main(["map", str(bag), "--rgb-topic", "/nope", "--detections", str(sim_seq / "detections.jsonl"),
                 "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err.strip()
    assert "/nope: no such topic" in err and RGB in err and "\n" not in err


# ---------------------------------------------------------------------------------------- bad input


def _one_line(exc: pytest.ExceptionInfo, *parts: str) -> None:
    msg = str(exc.value)
    assert "\n" not in msg, msg
    for p in parts:
        assert p in msg, msg


@pytest.mark.parametrize("omit, what", [(["depth"], "no depth image topic"), (["rgb"], "no colour image topic")])
def test_a_bag_without_an_image_topic_lists_the_topics(sim_seq, tmp_path, omit, what):
    with pytest.raises(InputError) as exc:
        BagSequence(_bag(sim_seq, tmp_path, omit=omit, max_frames=2))
    _one_line(exc, what, "/tf (tf2_msgs/msg/TFMessage)", INFO, "sensor_msgs/msg/Image, ")


def test_32fc1_label_on_16_bit_data_names_the_depth_topic(sim_seq, tmp_path):
    m = _Msgs("mcap")
    img = m.image(1, "cam", np.full((4, 6), 1000, dtype=np.uint16), "32FC1")  # step 12 = 16-bit data
    rgb = m.image(1, "cam", np.zeros((4, 6, 3), np.uint8), "rgb8")
    bag = _custom_bag(tmp_path / "b", "mcap", [(RGB, "sensor_msgs/msg/Image", 1, rgb),
                                                ("/depth", "sensor_msgs/msg/Image", 1, img)])
    with pytest.raises(InputError) as exc:
        BagSequence(bag)
    _one_line(exc, "/depth:", "'32FC1' needs step >= 6 x 4 = 24", "looks like 16UC1")


def test_millimetres_labelled_32fc1_name_the_depth_topic(sim_seq, tmp_path):
    with pytest.raises(InputError) as exc:
        BagSequence(_bag(sim_seq, tmp_path, depth_encoding="32FC1", depth_units=1000.0, max_frames=2))
    _one_line(exc, DEPTH, "32FC1 depth must be metres")


def test_metres_stored_as_16uc1_integers_name_the_depth_topic(sim_seq, tmp_path):
    with pytest.raises(InputError) as exc:
        BagSequence(_bag(sim_seq, tmp_path, depth_encoding="16UC1", depth_units=1.0, max_frames=2))
    _one_line(exc, DEPTH, "16UC1 depth values", "too small")


def test_an_unsupported_colour_encoding_names_the_topic(tmp_path):
    m = _Msgs("ros1")
    rgb = m.image(5, "cam", np.zeros((4, 8, 2), np.uint8), "yuv422")
    depth = m.image(5, "cam", np.ones((4, 8), np.float32), "32FC1")
    bag = _custom_bag(tmp_path / "b.bag", "ros1", [("/rgb", "sensor_msgs/msg/Image", 5, rgb),
                                                    ("/depth", "sensor_msgs/msg/Image", 5, depth)])
    with pytest.raises(InputError) as exc:
        BagSequence(bag, rgb_topic="/rgb")
    _one_line(exc, "/rgb:", "colour encoding 'yuv422' is not supported", "bgr8")


def test_a_topic_that_switches_from_rgb8_to_bgr8_is_an_error(tmp_path):
    m = _Msgs("mcap")
    msgs = []
    for k, enc in enumerate(["rgb8", "bgr8"]):
        ns = (k + 1) * 100_000_000
        msgs.append(("/rgb", "sensor_msgs/msg/Image", ns, m.image(ns, "cam", np.zeros((4, 8, 3), np.uint8), enc)))
        msgs.append(("/depth", "sensor_msgs/msg/Image", ns, m.image(ns, "cam", np.ones((4, 8), np.float32), "32FC1")))
    with pytest.raises(InputError) as exc:
        BagSequence(_custom_bag(tmp_path / "b", "mcap", msgs))
    _one_line(exc, "/rgb:", "encoding 'bgr8' but the first image has 'rgb8'")


def test_depth_on_the_colour_topic_is_named(sim_seq, tmp_path):
    with pytest.raises(InputError) as exc:
        BagSequence(_bag(sim_seq, tmp_path, max_frames=2), rgb_topic=DEPTH)
    _one_line(exc, DEPTH, "is depth, not colour")


def test_camera_info_for_another_image_size_names_the_info_topic(sim_seq, tmp_path):
    with pytest.raises(InputError) as exc:
        BagSequence(_bag(sim_seq, tmp_path, info_size=(640, 480), max_frames=2))
    _one_line(exc, INFO, "CameraInfo is for 640x480", "160x120")


def test_two_colour_topics_need_a_choice(tmp_path):
    m = _Msgs("mcap")
    rgb = m.image(1, "cam", np.zeros((4, 8, 3), np.uint8), "rgb8")
    depth = m.image(1, "cam", np.ones((4, 8), np.float32), "32FC1")
    bag = _custom_bag(tmp_path / "b", "mcap", [("/a/rgb", "sensor_msgs/msg/Image", 1, rgb),
                                                ("/b/rgb", "sensor_msgs/msg/Image", 1, rgb),
                                                ("/depth", "sensor_msgs/msg/Image", 1, depth)])
    with pytest.raises(InputError) as exc:
        BagSequence(bag)
    _one_line(exc, "several colour image topics: /a/rgb, /b/rgb", "--rgb-topic")
    assert BagSequence(bag, rgb_topic="/b/rgb").topics["rgb"] == "/b/rgb"


def test_a_world_frame_outside_the_tf_chain_names_tf(sim_seq, tmp_path):
    with pytest.raises(InputError) as exc:
        BagSequence(_bag(sim_seq, tmp_path, max_frames=2), world_frame="odom")
    _one_line(exc, "/tf:", "'odom' is not above the camera frame", "--world-frame")
    with pytest.raises(InputError) as exc:
        BagSequence(_bag(sim_seq, tmp_path, name="b2", max_frames=2), camera_frame="camera_link")
    _one_line(exc, "/tf:", "'camera_link' is not in the tf tree", "world")


@pytest.mark.parametrize("name, content, what", [("x.bag", b"not a bag", "cannot read the bag"),
                                                  ("x.txt", b"", "not a bag"),
                                                  ("missing.mcap", None, "bag is missing")])
def test_not_a_bag_is_a_one_line_error(tmp_path, name, content, what):
    p = tmp_path / name
    if content is not None:
        p.write_bytes(content)
    with pytest.raises(InputError) as exc:
        BagSequence(p)
    _one_line(exc, what)


def test_compressed_png_colour_and_compressed_depth_decode_losslessly(tmp_path):
    m = _Msgs("mcap")
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, size=(6, 10, 3), dtype=np.uint8)
    mm = rng.integers(300, 5000, size=(6, 10), dtype=np.uint16)
    C = m.T["sensor_msgs/msg/CompressedImage"]
    png_bgr = cv2.imencode(".png", rgb[..., ::-1])[1].reshape(-1)
    png_depth = np.concatenate([np.zeros(12, np.uint8), cv2.imencode(".png", mm)[1].reshape(-1)])
    ns = 2_000_000_000
    bag = _custom_bag(tmp_path / "b", "mcap", [
        ("/rgb/compressed", "sensor_msgs/msg/CompressedImage", ns,
         C(header=m.header(ns, "cam"), format="rgb8; png compressed bgr8", data=png_bgr)),
        ("/depth/compressedDepth", "sensor_msgs/msg/CompressedImage", ns,
         C(header=m.header(ns, "cam"), format="16UC1; compressedDepth png", data=png_depth))])
    seq = BagSequence(bag)
    assert seq.topics["rgb"] == "/rgb/compressed" and seq.topics["depth"] == "/depth/compressedDepth"
    f = seq[0]
    np.testing.assert_array_equal(f.rgb, rgb)
    np.testing.assert_array_equal(f.depth, mm.astype(np.float32) / np.float32(1000.0))
    assert f.timestamp == 2.0


def test_the_writer_refuses_a_wrong_name_or_an_existing_bag(sim_seq, tmp_path):
    with pytest.raises(InputError, match="a ROS 1 bag is a .bag file"):
        write_tum_bag(sim_seq, tmp_path / "x", "ros1")
    with pytest.raises(InputError, match="a ROS 1 bag is a .bag file"):
        write_tum_bag(sim_seq, tmp_path / "x.bag", "mcap")
    bag = _bag(sim_seq, tmp_path, max_frames=1)
    with pytest.raises(InputError, match="bag exists already"):
        write_tum_bag(sim_seq, bag, "mcap")
    assert len(BagSequence(write_tum_bag(sim_seq, bag, "mcap", max_frames=2, overwrite=True))) == 2
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left behind


@pytest.mark.parametrize("fmt, suffix", [("ros1", ""), ("mcap", ".mcap"), ("sqlite3", ".db3")])
def test_a_truncated_bag_is_a_one_line_error(sim_seq, tmp_path, fmt, suffix):
    bag = _bag(sim_seq, tmp_path, fmt, max_frames=3)
    f = bag if fmt == "ros1" else bag / f"{bag.name}{suffix}"
    cut = tmp_path / f"cut{f.suffix}"
    cut.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(InputError) as exc:
        BagSequence(cut)
    _one_line(exc, "cannot read the bag")
