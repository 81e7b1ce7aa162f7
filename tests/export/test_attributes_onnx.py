"""ONNX export of the attribute stage: onnxruntime against eager PyTorch at two image sizes."""

import numpy as np
import pytest
import torch

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from aom_torch.attributes.testing import random_image, random_model  # noqa: E402
from aom_torch.core.errors import InputError, ModelFileError  # noqa: E402
from export.attributes_onnx import OnnxAttributeRunner, export_attributes_onnx  # noqa: E402


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    # 300 HOG centres: the graph's grouped search (padded to groups of 32) runs; 16 and 32: one group
    model = random_model((16, 32, 300), names=("metal", "wood", "red", "shiny"), density=0.3)
    path = export_attributes_onnx(model, tmp_path_factory.mktemp("onnx") / "attributes.onnx", (48, 64))
    return model, OnnxAttributeRunner(path, threads=1)


@pytest.mark.parametrize("size", [(48, 64), (61, 83)])
def test_onnxruntime_equals_eager_torch_within_1e_5(exported, size):
    model, runner = exported
    h, w = size
    for seed in range(2):
        img = random_image(h, w, seed=seed)
        boxes = [[3, 4, w - 10, h - 5], [10.4, 20, 60, 70.6], [w // 2, h // 3, w, h], [0, 0, 17, 19]]
        ours = runner(img, boxes)
        ref = model.predict(img, boxes).numpy()
        assert ours.shape == (4, 4)
        np.testing.assert_allclose(ours, ref, atol=1e-5, rtol=0)


@pytest.mark.parametrize("size,boxes", [((120, 160), [[50, 40, 90, 80]]),
                                        ((97, 131), [[100, 70, 131, 97], [0, 0, 1, 1]]),
                                        ((61, 83), [[30, 2, 45, 20], [60, 40, 83, 61]])])
def test_onnxruntime_equals_eager_torch_for_small_boxes_inside_the_image(exported, size, boxes):
    # the graph filters and computes HOG only on the boxes' window: interior windows, windows at
    # the image's corner and a box without samples (1x1 at the origin) must give eager's numbers
    model, runner = exported
    img = random_image(*size, seed=3)
    np.testing.assert_allclose(runner(img, boxes), model.predict(img, boxes).numpy(), atol=1e-5, rtol=0)


def test_runner_knows_the_attribute_names_and_handles_no_boxes(exported):
    _, runner = exported
    assert runner.names == ("metal", "wood", "red", "shiny")
    assert runner(random_image(48, 64), np.zeros((0, 4))).shape == (0, 4)


@pytest.mark.parametrize("img,boxes,match", [
    (np.zeros((48, 64), np.uint8), [[0, 0, 10, 10]], "grayscale"),
    (np.zeros((48, 64, 4), np.uint8), [[0, 0, 10, 10]], "RGBA"),
    (np.zeros((8, 8, 3), np.uint8), [[0, 0, 4, 4]], "at least 16x16"),
    (np.zeros((48, 64, 3), np.uint8), [[200, 0, 300, 10]], "empty after clamping"),
    (np.full((48, 64, 3), 2.0, np.float32), [[0, 0, 10, 10]], r"\[0, 1\]"),
])
def test_runner_rejects_bad_input(exported, img, boxes, match):
    with pytest.raises(InputError, match=match):
        exported[1](img, boxes)


def test_missing_or_foreign_graph_is_a_model_file_error(tmp_path):
    with pytest.raises(ModelFileError, match="missing"):
        OnnxAttributeRunner(tmp_path / "none.onnx")
    import onnx
    from onnx import helper, TensorProto

    node = helper.make_node("Identity", ["x"], ["y"])
    g = helper.make_graph([node], "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    onnx.save(helper.make_model(g), str(tmp_path / "other.onnx"))
    with pytest.raises(ModelFileError, match="not an aom_torch attribute graph"):
        OnnxAttributeRunner(tmp_path / "other.onnx")


def test_aom_export_onnx_writes_and_checks_a_graph(tmp_path, capsys):
    from aom_torch.cli.main import main

    random_model((8, 8, 16)).save(tmp_path / "model")
    out = tmp_path / "a.onnx"
    assert main(["export", "onnx", "--model", str(tmp_path / "model"), "--out", str(out), "--size", "48x64"]) == 0
    text = capsys.readouterr().out
    assert out.is_file() and "max |difference|" in text
    assert OnnxAttributeRunner(out).names == ("metal", "wood", "red")


def test_aom_export_onnx_reports_bad_arguments(tmp_path, capsys):
    from aom_torch.cli.main import main

    assert main(["export", "onnx", "--model", str(tmp_path / "none"), "--out", str(tmp_path / "a.onnx")]) == 2
    assert "missing" in capsys.readouterr().err
    assert main(["export", "onnx", "--out", str(tmp_path / "a.onnx"), "--size", "10x10"]) == 2
