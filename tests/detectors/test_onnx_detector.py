"""The ONNX detector adapter, on tiny detectors built here with the same output layouts as real YOLO exports.

References: boxes, scores and classes written into the models by hand, mapped through the
letterbox by hand (scale and padding computed in each test), and a rectangle drawn at known
pixels for a model that really looks at the image.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402

from aom_torch.core.errors import InputError  # noqa: E402
from aom_torch.detectors import COCO80, OnnxDetector, letterbox, nms, read_class_names  # noqa: E402

BOTTLE, CHAIR, COUCH, DINING, TV, PERSON = (COCO80.index(n) for n in
                                            ("bottle", "chair", "couch", "dining table", "tv", "person"))


def _save(path: Path, nodes, inits, outputs, in_shape=(1, 3, 64, 64), metadata=None) -> Path:
    graph = helper.make_graph(nodes, "tiny_detector",
                              [helper.make_tensor_value_info("images", TensorProto.FLOAT, list(in_shape))],
                              outputs, initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_operatorsetid("", 13)])
    model.ir_version = 8
    for k, v in (metadata or {}).items():
        helper.set_model_props(model, {k: v})
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def const_model(path: Path, values: dict, in_shape=(1, 3, 64, 64), declared: dict | None = None,
                metadata=None) -> Path:
    """A model whose outputs are fixed tensors (plus 0 x mean(image), so the image is a real input)."""
    nodes = [helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0)]
    inits, outs = [], []
    for name, arr in values.items():
        arr = np.asarray(arr)
        inits.append(numpy_helper.from_array(arr, f"{name}_const"))
        inits.append(numpy_helper.from_array(np.zeros((), arr.dtype), f"{name}_zero"))
        if arr.dtype == np.float32:
            nodes += [helper.make_node("Mul", ["m", f"{name}_zero"], [f"{name}_z"]),
                      helper.make_node("Add", [f"{name}_const", f"{name}_z"], [name])]
        else:
            nodes.append(helper.make_node("Identity", [f"{name}_const"], [name]))
        etype = helper.np_dtype_to_tensor_dtype(arr.dtype)
        shape = (declared or {}).get(name, list(arr.shape))
        outs.append(helper.make_tensor_value_info(name, etype, shape))
    return _save(path, nodes, inits, outs, in_shape, metadata)


def _v8(rows, num_classes=80):
    """Raw YOLOv8 output (1, 4 + C, N) from rows (cx, cy, w, h, class, score)."""
    out = np.zeros((1, 4 + num_classes, len(rows)), np.float32)
    for j, (cx, cy, w, h, c, s) in enumerate(rows):
        out[0, :4, j] = (cx, cy, w, h)
        out[0, 4 + c, j] = s
    return out


# ---------------------------------------------------------------------- raw layouts

def test_raw_yolov8_output_is_thresholded_suppressed_and_mapped_to_our_classes(tmp_path):
    rows = [(20, 20, 10, 20, CHAIR, 0.9),     # kept
            (21, 20, 10, 20, CHAIR, 0.8),     # IoU with the first 0.82 -> suppressed
            (21, 20, 10, 20, BOTTLE, 0.7),    # same place, other class -> kept (per-class NMS)
            (40, 40, 8, 8, PERSON, 0.95),     # not one of our classes -> dropped
            (50, 10, 6, 6, TV, 0.1)]          # under the threshold -> dropped
    det = OnnxDetector(const_model(tmp_path / "v8.onnx", {"output0": _v8(rows)}), score_threshold=0.25)
    img = np.zeros((64, 64, 3), np.uint8)  # same size as the model input: no letterbox change
    out = det.detect(img, timestamp=3.0)
    assert [(d.class_name, round(d.score, 3)) for d in out] == [("chair", 0.9), ("bottle", 0.7)]
    assert out[0].box == (15, 10, 25, 30)  # cx +- w/2, cy +- h/2
    assert out[1].box == (16, 10, 26, 30)
    assert out[0].timestamp == 3.0


def test_boxes_are_mapped_back_through_the_letterbox(tmp_path):
    # image 128x96 into a 64x64 input: r = 0.5, resized 64x48, padded 8 rows on top
    det = OnnxDetector(const_model(tmp_path / "v8.onnx", {"output0": _v8([(32, 32, 16, 8, CHAIR, 0.9)])}))
    x, r, left, top = letterbox(np.zeros((96, 128, 3), np.uint8), 64, 64)
    assert (x.shape, r, left, top) == ((1, 3, 64, 64), 0.5, 0.0, 8.0)
    assert np.allclose(x[0, :, :8], 114 / 255) and np.allclose(x[0, :, 8:56], 0.0)
    (d,) = det.detect(np.zeros((96, 128, 3), np.uint8))
    # input box x 24..40, y 28..36 -> image x 48..80, y (28-8)/0.5=40 .. (36-8)/0.5=56
    assert d.box == (48, 40, 80, 56)


def test_raw_yolov8_untransposed_and_yolov5_layouts(tmp_path):
    v8 = _v8([(20, 20, 10, 10, COUCH, 0.8)]).transpose(0, 2, 1).copy()  # (1, N, 84)
    (d,) = OnnxDetector(const_model(tmp_path / "v8n.onnx", {"output0": v8})).detect(np.zeros((64, 64, 3), np.uint8))
    assert (d.class_name, d.box) == ("sofa", (15, 15, 25, 25))
    v5 = np.zeros((1, 3, 85), np.float32)  # cx cy w h objectness, 80 class scores
    v5[0, 0, :5] = (30, 30, 20, 20, 0.5)
    v5[0, 0, 5 + DINING] = 0.8                       # 0.5 x 0.8 = 0.4 >= 0.25 -> kept
    v5[0, 1, :5] = (10, 10, 4, 4, 0.3)
    v5[0, 1, 5 + TV] = 0.9                           # 0.27 -> kept
    v5[0, 2, :5] = (50, 50, 4, 4, 0.2)
    v5[0, 2, 5 + BOTTLE] = 1.0                       # 0.2 -> dropped
    out = OnnxDetector(const_model(tmp_path / "v5.onnx", {"output0": v5})).detect(np.zeros((64, 64, 3), np.uint8))
    assert [(d.class_name, round(d.score, 3), d.box) for d in out] == [
        ("diningtable", 0.4, (20, 20, 40, 40)), ("tvmonitor", 0.27, (8, 8, 12, 12))]


def test_nms_keeps_the_best_of_overlapping_boxes():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [20, 20, 30, 30], [0, 0, 10, 5]], float)
    scores = np.array([0.5, 0.9, 0.8, 0.7])
    # 1 suppresses 0 (IoU 9/11); 3 overlaps 1 with IoU 45/105 < 0.45 -> kept
    assert nms(boxes, scores, 0.45).tolist() == [1, 2, 3]
    assert nms(boxes, scores, 0.4).tolist() == [1, 2]


# ---------------------------------------------------------------------- end-to-end layouts

def test_three_output_end_to_end_model_with_num_dets(tmp_path):
    boxes = np.array([[[5, 6, 20, 30], [30, 30, 40, 40], [0, 0, 1, 1]]], np.float32)
    values = {"num_dets": np.array([[2]], np.int32), "det_boxes": boxes,
              "det_scores": np.array([[0.6, 0.9, 0.99]], np.float32),
              "det_classes": np.array([[TV, DINING, CHAIR]], np.int32)}
    out = OnnxDetector(const_model(tmp_path / "e2e.onnx", values)).detect(np.zeros((64, 64, 3), np.uint8))
    # the third row is past num_dets and is not a detection
    assert [(d.class_name, d.box) for d in out] == [("diningtable", (30, 30, 40, 40)), ("tvmonitor", (5, 6, 20, 30))]


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # torch's legacy (TorchScript) ONNX exporter
def test_end_to_end_model_finds_a_drawn_rectangle_in_image_pixels(tmp_path):
    torch = pytest.importorskip("torch")

    class BrightBox(torch.nn.Module):
        """Box of the pixels brighter than 0.9 in all channels; a 'bottle' with score 0.8."""

        def forward(self, images):
            m = (images > 0.9).all(dim=1)[0]  # (H, W)
            h, w = m.shape
            xs = torch.arange(w, dtype=torch.float32)[None, :].expand(h, w)
            ys = torch.arange(h, dtype=torch.float32)[:, None].expand(h, w)
            big = images.new_full((), 1e6)
            x0 = torch.where(m, xs, big).min()
            y0 = torch.where(m, ys, big).min()
            x1 = torch.where(m, xs + 1, -big).max()
            y1 = torch.where(m, ys + 1, -big).max()
            boxes = torch.stack([x0, y0, x1, y1])[None]
            return boxes, torch.full((1,), 0.8), torch.full((1,), BOTTLE, dtype=torch.int64)

    path = tmp_path / "bright.onnx"
    torch.onnx.export(BrightBox(), torch.zeros(1, 3, 96, 96), str(path), dynamo=False, opset_version=17,
                      input_names=["images"], output_names=["boxes", "scores", "class_ids"])
    det = OnnxDetector(path)
    assert (det.input_width, det.input_height) == (96, 96)
    img = np.zeros((60, 80, 3), np.uint8)  # r = 1.2: 96x72, 12 rows of padding on top
    img[20:35, 30:50] = 255
    (d,) = det.detect(img)
    assert d.class_name == "bottle" and abs(d.score - 0.8) < 1e-6
    assert np.abs(np.array(d.box) - np.array([30, 20, 50, 35])).max() <= 1


def test_class_names_come_from_the_ultralytics_metadata(tmp_path):
    # a two-class custom model: 0 'couch', 1 'person'
    v8 = np.zeros((1, 6, 2), np.float32)
    v8[0, :, 0] = (10, 10, 4, 4, 0.9, 0.0)
    v8[0, :, 1] = (40, 40, 4, 4, 0.0, 0.9)
    path = const_model(tmp_path / "m.onnx", {"output0": v8}, metadata={"names": "{0: 'couch', 1: 'person'}"})
    det = OnnxDetector(path)
    assert det.class_names == ("couch", "person")
    assert [d.class_name for d in det.detect(np.zeros((64, 64, 3), np.uint8))] == ["sofa"]


def test_read_class_names_text_and_yaml(tmp_path):
    (tmp_path / "c.txt").write_text("# my classes\nchair\n\ncouch\n")
    assert read_class_names(tmp_path / "c.txt") == ["chair", "couch"]
    (tmp_path / "c.yaml").write_text("names:\n  0: bottle\n  1: tv\n")
    assert read_class_names(tmp_path / "c.yaml") == ["bottle", "tv"]
    (tmp_path / "bad.yaml").write_text("names: 3\n")
    with pytest.raises(InputError, match="bad.yaml"):
        read_class_names(tmp_path / "bad.yaml")


# ---------------------------------------------------------------------- bad models

def test_an_output_of_unexpected_shape_is_refused_naming_the_tensor(tmp_path):
    path = const_model(tmp_path / "odd.onnx", {"output0": np.zeros((1, 7, 100), np.float32)})
    with pytest.raises(InputError, match=r"output 'output0' has shape \(1, 7, 100\); with 80 classes expected") as e:
        OnnxDetector(path)
    assert "\n" not in str(e.value) and "odd.onnx" in str(e.value)


def test_a_dynamic_output_with_a_wrong_shape_at_run_time_is_refused_naming_the_tensor(tmp_path):
    # dynamic input (1, 3, h, w) -> output (1, h, w): its shape is only known when the model runs
    nodes = [helper.make_node("ReduceMean", ["images"], ["preds"], axes=[1], keepdims=0)]
    outs = [helper.make_tensor_value_info("preds", TensorProto.FLOAT, [1, "h", "w"])]
    det = OnnxDetector(_save(tmp_path / "dyn.onnx", nodes, [], outs, in_shape=(1, 3, "h", "w")), input_size=(30, 9))
    assert (det.input_width, det.input_height) == (30, 9)
    with pytest.raises(InputError, match=r"output 'preds' has shape \(1, 9, 30\); with 80 classes expected"):
        det.detect(np.zeros((64, 64, 3), np.uint8))


def test_end_to_end_tensors_of_mismatched_lengths_are_refused_naming_the_tensor(tmp_path):
    values = {"boxes": np.zeros((3, 4), np.float32), "scores": np.ones((2,), np.float32),
              "labels": np.zeros((3,), np.int64)}
    det = OnnxDetector(const_model(tmp_path / "e2e.onnx", values))
    with pytest.raises(InputError, match=r"output 'scores' has shape \(2,\); expected scores \(3,\)"):
        det.detect(np.zeros((64, 64, 3), np.uint8))
    values = {"boxes": np.zeros((3, 5), np.float32), "scores": np.ones((3,), np.float32),
              "labels": np.zeros((3,), np.int64)}
    det = OnnxDetector(const_model(tmp_path / "e2e5.onnx", values))
    with pytest.raises(InputError, match=r"output 'boxes' has shape \(3, 5\); expected boxes \(N, 4\)"):
        det.detect(np.zeros((64, 64, 3), np.uint8))


def test_a_class_id_beyond_the_class_names_is_refused(tmp_path):
    values = {"boxes": np.array([[0, 0, 5, 5]], np.float32), "scores": np.ones((1,), np.float32),
              "labels": np.array([91], np.int64)}
    det = OnnxDetector(const_model(tmp_path / "e2e.onnx", values))
    with pytest.raises(InputError, match=r"output 'labels' has class id 91, but the detector has 80 class names"):
        det.detect(np.zeros((64, 64, 3), np.uint8))


def test_an_input_that_is_not_an_image_batch_is_refused_naming_it(tmp_path):
    path = const_model(tmp_path / "gray.onnx", {"output0": _v8([])}, in_shape=(1, 1, 64, 64))
    with pytest.raises(InputError, match=r"input 'images' has shape \(1, 1, 64, 64\); expected \(1, 3, H, W\)"):
        OnnxDetector(path)


def test_missing_or_corrupt_model_files_are_one_line_errors(tmp_path):
    with pytest.raises(InputError, match="detector model is missing"):
        OnnxDetector(tmp_path / "none.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(InputError, match="not a usable ONNX model") as e:
        OnnxDetector(tmp_path / "junk.onnx")
    assert "\n" not in str(e.value)


def test_a_model_without_any_of_our_classes_is_refused(tmp_path):
    path = const_model(tmp_path / "m.onnx", {"output0": _v8([], num_classes=2)})
    with pytest.raises(InputError, match="none of the model's 2 classes"):
        OnnxDetector(path, class_names=["person", "car"])


# ---------------------------------------------------------------------- aom map on raw RGB-D

@pytest.fixture(scope="module")
def sim_seq(tmp_path_factory):
    """A simulated office, 10 frames at 160x120, with poses and detections."""
    from aom_torch.sim import generate_sequence

    return generate_sequence(tmp_path_factory.mktemp("sim") / "s", scene="office", seed=1, num_frames=10,
                             width=160, height=120, progress=False, workers=1)


@pytest.fixture(scope="module")
def raw_seq(sim_seq, tmp_path_factory):
    """The same sequence with only its RGB-D left (no groundtruth.txt, no detections.jsonl)."""
    import shutil

    root = tmp_path_factory.mktemp("raw")
    seq = root / "s"
    shutil.copytree(sim_seq, seq, ignore=shutil.ignore_patterns("groundtruth.*", "detections.jsonl", "gt"))
    # a 'detector' that reports one chair in the middle of every image (a box in the 64x64 input)
    model = const_model(root / "chair.onnx", {"output0": _v8([(40, 32, 16, 20, CHAIR, 0.9)])})
    cfg = root / "c.yaml"
    cfg.write_text("general:\n  threads: 1\nmapping:\n  modeling_period: 3\n")
    return seq, sim_seq / "groundtruth.txt", model, cfg


def _map(args, capsys):
    from aom_torch.cli.main import main

    rc = main(["map", *map(str, args), "--quiet", "--no-attributes", "--no-stairs", "--segmentation", "box"])
    return rc, capsys.readouterr()


def test_aom_map_maps_a_sequence_from_rgbd_alone(raw_seq, tmp_path, capsys):
    from aom_torch.core.geometry import invert_rigid, pose_from_tum
    from aom_torch.io.tum import read_groundtruth

    seq, gt_file, model, cfg = raw_seq
    out = tmp_path / "out"
    rc, cap = _map([seq, "--out", out, "--detector", model, "--config", cfg], capsys)
    assert rc == 0, cap.err
    run = json.loads((out / "run.json").read_text())
    assert run["sequence"] == str(seq.resolve()) and run["poses"] == "odometry"
    assert run["detections"] == str(model.resolve()) and run["detector"] == "onnx"
    assert run["world_frame"].startswith("first camera frame") and run["odometry_failures"] == 0
    amap = json.loads((out / "map.json").read_text())
    assert [o["class"] for o in amap["objects"]] == ["chair"]
    # the poses used are the simulator's, expressed in the first camera's frame
    est, gt = read_groundtruth(out / run["trajectory"]), read_groundtruth(gt_file)
    assert len(est.timestamps) == 10 and est.timestamps == pytest.approx(gt.timestamps, abs=1e-6)
    g0 = invert_rigid(pose_from_tum(gt.poses[0]))
    for e, g in zip(est.poses, gt.poses):
        assert np.linalg.norm(e[:3] - (g0 @ pose_from_tum(g))[:3, 3]) < 0.01
    assert "up_axis -y" in cap.err


def test_aom_map_with_poses_takes_them_and_reads_the_detections_file(sim_seq, raw_seq, tmp_path, capsys):
    _, _, _, cfg = raw_seq
    rc, cap = _map([sim_seq, "--out", tmp_path / "o", "--config", cfg], capsys)
    assert rc == 0, cap.err
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["poses"] == "groundtruth" and run["detector"] is None
    assert run["detections"] == str((sim_seq / "detections.jsonl").resolve()) and "trajectory" not in run
    assert run["world_frame"] == "groundtruth world"


def test_aom_map_refuses_groundtruth_poses_for_a_raw_sequence_in_one_line(raw_seq, tmp_path, capsys):
    seq, _, model, cfg = raw_seq
    rc, cap = _map([seq, "--out", tmp_path / "o", "--detector", model, "--poses", "groundtruth"], capsys)
    assert rc == 2 and "groundtruth.txt" in cap.err and "--poses odometry" in cap.err
    assert cap.err.count("\n") == 1


def test_aom_map_with_a_detector_of_wrong_output_shape_names_the_tensor(raw_seq, tmp_path, capsys):
    seq, _, _, cfg = raw_seq
    bad = const_model(tmp_path / "bad.onnx", {"logits": np.zeros((1, 10, 3), np.float32)})
    rc, cap = _map([seq, "--out", tmp_path / "o", "--detector", bad, "--config", cfg], capsys)
    assert rc == 2 and "output 'logits' has shape (1, 10, 3)" in cap.err and cap.err.count("\n") == 1


def test_aom_map_takes_either_a_detections_file_or_a_detector(raw_seq, tmp_path, capsys):
    seq, _, model, _ = raw_seq
    with pytest.raises(SystemExit) as e:
        _map([seq, "--out", tmp_path / "o", "--detector", model, "--detections", tmp_path / "d.jsonl"], capsys)
    assert e.value.code == 2
    rc, cap = _map([seq, "--out", tmp_path / "o"], capsys)  # no file, no detector
    assert rc == 2 and "--detector MODEL.onnx" in cap.err
