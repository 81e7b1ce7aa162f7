"""Intrinsics files: ROS YAML and Open3D JSON readers/writers, precedence, bad files."""

from __future__ import annotations

import json
import re

import numpy as np
import open3d as o3d
import pytest

from aom_torch.core.errors import InputError
from aom_torch.core.types import CameraIntrinsics
from aom_torch.io.intrinsics import (
    load_intrinsics,
    load_open3d_intrinsics,
    load_ros_camera_info,
    resolve_intrinsics,
    write_open3d_intrinsics,
    write_ros_camera_info,
)

CAM = CameraIntrinsics(517.3, 516.5, 318.6, 255.3, 640, 480)  # TUM freiburg1

ROS1_CALIB = """\
image_width: 640
image_height: 480
camera_name: rgb_PS1080
camera_matrix:
  rows: 3
  cols: 3
  data: [517.3, 0, 318.6, 0, 516.5, 255.3, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0, 0, 0, 0, 0]
"""

ROS2_DUMP = """\
header:
  stamp: {sec: 0, nanosec: 0}
  frame_id: camera
height: 480
width: 640
distortion_model: plumb_bob
d: []
k: [517.3, 0.0, 318.6, 0.0, 516.5, 255.3, 0.0, 0.0, 1.0]
r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
"""


def where(path, line=None) -> str:
    return re.escape(f"{path}:{line}:" if line is not None else f"{path}:")


def test_ros_calibration_yaml_is_read(tmp_path):
    p = tmp_path / "camera.yaml"
    p.write_text(ROS1_CALIB)
    assert load_ros_camera_info(p) == CAM
    np.testing.assert_allclose(CAM.K, [[517.3, 0, 318.6], [0, 516.5, 255.3], [0, 0, 1]])


@pytest.mark.parametrize("text", [ROS2_DUMP, ROS2_DUMP.replace("\nk:", "\nK:").replace("\nd:", "\nD:")])
def test_ros_camera_info_message_dumps_with_flat_k_are_read(tmp_path, text):
    p = tmp_path / "info.yaml"
    p.write_text(text)
    assert load_intrinsics(p) == CAM


def test_ros_yaml_round_trip(tmp_path):
    p = tmp_path / "cam.yaml"
    write_ros_camera_info(p, CAM)
    assert load_ros_camera_info(p) == CAM
    assert not list(tmp_path.glob("*.tmp"))


def test_open3d_json_round_trip_and_agreement_with_open3d(tmp_path):
    ours = tmp_path / "ours.json"
    write_open3d_intrinsics(ours, CAM)
    assert load_open3d_intrinsics(ours) == CAM
    ref = o3d.io.read_pinhole_camera_intrinsic(str(ours))  # Open3D reads what we write
    assert (ref.width, ref.height) == (640, 480)
    np.testing.assert_allclose(ref.intrinsic_matrix, CAM.K)
    theirs = tmp_path / "theirs.json"  # and we read what Open3D writes (column-major matrix)
    o3d.io.write_pinhole_camera_intrinsic(str(theirs), o3d.camera.PinholeCameraIntrinsic(320, 240, 300.0, 310.0, 160.5, 120.5))
    assert load_intrinsics(theirs) == CameraIntrinsics(300.0, 310.0, 160.5, 120.5, 320, 240)


def test_suffix_less_file_is_sniffed(tmp_path):
    p = tmp_path / "camera"
    write_open3d_intrinsics(p, CAM)
    assert load_intrinsics(p) == CAM
    p.write_text(ROS1_CALIB)
    assert load_intrinsics(p) == CAM


def test_nonzero_distortion_warns(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(ROS1_CALIB.replace("data: [0, 0, 0, 0, 0]", "data: [0.26, -0.95, 0, 0, 1.16]"))
    with pytest.warns(UserWarning, match="distortion"):
        assert load_ros_camera_info(p) == CAM


# ----------------------------------------------------------------------------- precedence


def test_precedence_explicit_file_then_camera_yaml_then_kinect_default(tmp_path):
    seq = tmp_path / "seq"
    seq.mkdir()
    assert resolve_intrinsics(seq) == CameraIntrinsics.kinect_default()
    assert resolve_intrinsics(seq, width=320, height=240) == CameraIntrinsics(262.5, 262.5, 159.5, 119.5, 320, 240)
    write_ros_camera_info(seq / "camera.yaml", CAM)
    assert resolve_intrinsics(seq) == CAM
    explicit = tmp_path / "better.json"
    other = CameraIntrinsics(520.0, 520.0, 320.0, 240.0, 640, 480)
    write_open3d_intrinsics(explicit, other)
    assert resolve_intrinsics(seq, explicit) == other  # the user's file wins over camera.yaml
    assert resolve_intrinsics(None, explicit) == other


def test_explicit_file_that_is_missing_is_an_error_not_a_fallback(tmp_path):
    with pytest.raises(InputError, match=where(tmp_path / "nope.yaml") + " intrinsics file given with --intrinsics is missing"):
        resolve_intrinsics(tmp_path, tmp_path / "nope.yaml")


def test_intrinsics_for_another_image_size_is_an_error(tmp_path):
    write_ros_camera_info(tmp_path / "camera.yaml", CAM)
    with pytest.raises(InputError, match=where(tmp_path / "camera.yaml") + " intrinsics are for 640x480 images but the images are 320x240"):
        resolve_intrinsics(tmp_path, width=320, height=240)


# ----------------------------------------------------------------------------- bad files


@pytest.mark.parametrize("text, line, message", [
    (ROS1_CALIB.replace("image_width: 640", "image_width: -640"), 1, "key 'image_width' must be a positive integer"),
    (ROS1_CALIB.replace("image_height: 480", "image_height: 480.5"), 2, "key 'image_height' must be a positive integer"),
    (ROS1_CALIB.replace("image_width: 640\n", ""), None, "key 'image_width' is missing"),
    (ROS1_CALIB.replace("  data: [517.3, 0, 318.6, 0, 516.5, 255.3, 0, 0, 1]\n", ""), 4, "key 'camera_matrix.data' is missing"),
    (ROS1_CALIB.replace("[517.3, 0, 318.6,", "[517.3, 318.6,"), 7, r"key 'camera_matrix.data' must be a list of 9 numbers .*got 8 values"),
    (ROS1_CALIB.replace("[517.3,", "[fx,"), 7, r"key 'camera_matrix.data\[0\]' must be a number, got 'fx'"),
    (ROS1_CALIB.replace("[517.3,", "[.nan,"), 7, r"key 'camera_matrix.data\[0\]' must be finite"),
    (ROS1_CALIB.replace("[517.3,", "[true,"), 7, r"must be a number, got True"),
    (ROS1_CALIB.replace("[517.3, 0,", "[517.3, 0.5,"), 7, "non-zero skew"),
    (ROS1_CALIB.replace("0, 0, 1]", "0, 1, 1]"), 7, "not a pinhole camera matrix"),
    (ROS1_CALIB.replace("[517.3,", "[-517.3,"), 7, "key 'camera_matrix.data': intrinsics need finite fx, fy > 0"),
    (ROS1_CALIB.replace("rows: 3", "rows: 4", 1), 5, "key 'camera_matrix.rows' must be 3"),
    (ROS1_CALIB.replace("camera_matrix:", "camera_matrix: [1"), 5, "not valid YAML"),  # where the parser stops
    ("- 1\n- 2\n", None, "expected a ROS camera_info mapping, got list"),
    ("width: 640\nheight: 480\n", None, "no camera matrix"),
    ("a: !!python/object/apply:os.system ['true']\n", 1, "not valid YAML"),
])
def test_bad_ros_yaml_names_file_key_and_line(tmp_path, text, line, message):
    p = tmp_path / "camera.yaml"
    p.write_text(text)
    with pytest.raises(InputError, match=where(p, line) + " .*" + message):
        load_ros_camera_info(p)


@pytest.mark.parametrize("obj, message", [
    ({"height": 480, "intrinsic_matrix": [525, 0, 0, 0, 525, 0, 319.5, 239.5, 1]}, "key 'width' is missing"),
    ({"width": 640, "height": 480}, "key 'intrinsic_matrix' is missing"),
    ({"width": 640, "height": 480, "intrinsic_matrix": [525, 0, 0]}, "key 'intrinsic_matrix' must be a list of 9"),
    ({"width": 640, "height": 480, "intrinsic_matrix": [525, 0, 0, 0, 525, 0, 319.5, 239.5, "1"]},
     r"key 'intrinsic_matrix\[8\]' must be a number"),
    ({"width": 0, "height": 480, "intrinsic_matrix": [525, 0, 0, 0, 525, 0, 319.5, 239.5, 1]},
     "key 'width' must be a positive integer"),
    ({"width": 640, "height": 480, "intrinsic_matrix": [525, 0, 319.5, 0, 525, 239.5, 0, 0, 1]},
     "not a pinhole camera matrix"),  # row-major by mistake
    ([1, 2], "expected an Open3D camera JSON object"),
])
def test_bad_open3d_json_names_file_and_key(tmp_path, obj, message):
    p = tmp_path / "cam.json"
    p.write_text(json.dumps(obj))
    with pytest.raises(InputError, match=where(p) + " .*" + message):
        load_open3d_intrinsics(p)


def test_json_syntax_error_names_the_line(tmp_path):
    p = tmp_path / "cam.json"
    p.write_text('{\n "width": 640,\n "height": 480,,\n}')
    with pytest.raises(InputError, match=where(p, 3) + " not valid JSON"):
        load_intrinsics(p)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=where(tmp_path / "x.yaml") + " intrinsics file is missing"):
        load_intrinsics(tmp_path / "x.yaml")
