"""Property tests: random garbage in any text input raises InputError and nothing else."""

from __future__ import annotations

import json
import os
import tempfile
import warnings
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aom_torch.core.errors import InputError
from aom_torch.io.detections import read_detections
from aom_torch.io.intrinsics import load_open3d_intrinsics, load_ros_camera_info
from aom_torch.io.redwood import RedwoodSequence, read_log
from aom_torch.io.tum import TumSequence, read_file_list, read_groundtruth

SETTINGS = settings(max_examples=int(os.environ.get("AOM_FUZZ_EXAMPLES", "100")), deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

TOKENS = st.sampled_from(["0", "1", "-1", "1.5", "-3e2", "1e999", "nan", "inf", "-inf", "NaN", "#", "rgb/a.png",
                          "1305031102.175", "1305031102.175", "x", "1_0", "0x10", "+", ".", "1.5.2", "\x00", "é"])
LINE = st.one_of(
    st.lists(st.one_of(TOKENS, st.text(max_size=6)), max_size=10).map(lambda t: " ".join(t)),
    st.lists(TOKENS, max_size=9).map(lambda t: "\t".join(t)),
    st.lists(TOKENS, max_size=9).map(lambda t: ",".join(t)),
    st.text(max_size=40),
)
TEXT = st.one_of(st.lists(LINE, max_size=12).map(lambda ls: "\n".join(ls).encode("utf-8", "surrogatepass")),
                 st.binary(max_size=200))


def only_input_error(fn, data: bytes, name: str = "f.txt") -> None:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / name
        try:
            p.write_bytes(data)
        except UnicodeEncodeError:
            return
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                fn(p)
            except InputError as exc:
                assert "\n" not in str(exc) and str(exc).startswith(str(p))  # one line, naming the file


def _encode(s: str) -> bytes:
    return s.encode("utf-8", "replace")


@SETTINGS
@given(TEXT)
def test_file_list_parser_raises_only_input_error(data):
    only_input_error(read_file_list, data)


@SETTINGS
@given(TEXT)
def test_groundtruth_parser_raises_only_input_error(data):
    only_input_error(read_groundtruth, data)


@SETTINGS
@given(TEXT)
def test_log_parser_raises_only_input_error(data):
    only_input_error(read_log, data)


JSON_VALUE = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                          lambda c: st.lists(c, max_size=5) | st.dictionaries(st.text(max_size=8), c, max_size=5),
                          max_leaves=12)
DET_OBJ = st.fixed_dictionaries({}, optional={
    "timestamp": JSON_VALUE | st.floats(), "class": JSON_VALUE | st.sampled_from(["chair", "tv", "x"]),
    "box": JSON_VALUE | st.lists(st.floats() | st.integers(), min_size=4, max_size=4), "score": JSON_VALUE | st.floats(0, 1)})
DET_LINE = st.one_of(DET_OBJ.map(json.dumps), JSON_VALUE.map(json.dumps), LINE)


@SETTINGS
@given(st.lists(DET_LINE, max_size=6))
def test_detections_parser_raises_only_input_error(lines):
    only_input_error(lambda p: read_detections(p, 64, 48), _encode("\n".join(lines)), "d.jsonl")


CAM_KEYS = ["image_width", "image_height", "width", "height", "camera_matrix", "data", "rows", "cols", "K", "k",
            "D", "distortion_coefficients", "intrinsic_matrix"]
CAM_VALUE = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                         lambda c: st.lists(c, max_size=10) | st.dictionaries(st.sampled_from(CAM_KEYS), c, max_size=5),
                         max_leaves=20)
CAM_DOC = st.dictionaries(st.sampled_from(CAM_KEYS), CAM_VALUE | st.lists(st.floats() | st.integers(), min_size=9,
                                                                          max_size=9), max_size=6)


@SETTINGS
@given(st.one_of(CAM_DOC.map(lambda d: yaml.safe_dump(d)), st.text(max_size=80)).map(_encode))
def test_ros_yaml_reader_raises_only_input_error(data):
    only_input_error(load_ros_camera_info, data, "c.yaml")


@SETTINGS
@given(st.one_of(CAM_DOC.map(json.dumps), st.text(max_size=80)).map(_encode))
def test_open3d_json_reader_raises_only_input_error(data):
    only_input_error(load_open3d_intrinsics, data, "c.json")


@SETTINGS
@given(TEXT, TEXT, st.one_of(st.none(), TEXT))
def test_tum_sequence_construction_raises_only_input_error(rgb, depth, gt):
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        (root / "rgb.txt").write_bytes(rgb)
        (root / "depth.txt").write_bytes(depth)
        if gt is not None:
            (root / "groundtruth.txt").write_bytes(gt)
        try:
            seq = TumSequence(root)
            seq.validate()  # the listed images do not exist: InputError
        except InputError as exc:
            assert "\n" not in str(exc) and str(exc).startswith(str(root))


@SETTINGS
@given(TEXT)
def test_redwood_match_and_trajectory_raise_only_input_error(data):
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        (root / "color").mkdir()
        (root / "depth").mkdir()
        (root / "rgbd.match").write_bytes(data)
        (root / "trajectory.log").write_bytes(data)
        try:
            RedwoodSequence(root).validate()
        except InputError as exc:
            assert "\n" not in str(exc) and str(exc).startswith(str(root))
