"""Attribute model: eqs. 4.6-4.7, model files (safetensors + YAML), the pipeline scorer."""

import numpy as np
import pytest
import torch
import yaml

from aom_torch.attributes import AttributeModel, AttributeScorer, attribute_probabilities
from aom_torch.attributes.model import META_FILE, TENSORS_FILE
from aom_torch.attributes.testing import random_image, random_model
from aom_torch.core.errors import InputError, ModelFileError
from aom_torch.core.types import CameraIntrinsics, Detection, Frame
from aom_torch.features import AttributeFeatures


def test_probabilities_are_the_logistic_of_one_matrix_product():
    x = torch.rand(5, 7)
    w = torch.randn(3, 7)
    b = torch.randn(3)
    p = attribute_probabilities(x, w, b)
    ref = torch.stack([torch.sigmoid(w[k] @ x[d] + b[k]) for d in range(5) for k in range(3)]).view(5, 3)
    assert torch.allclose(p, ref, atol=1e-6)


def test_predict_gives_one_row_of_probabilities_per_box():
    m = random_model()
    p = m.predict(random_image(), [[0, 0, 50, 60], [40, 30, 160, 120]])
    assert p.shape == (2, 3) and bool(((p > 0) & (p < 1)).all())
    assert m.predict(random_image(), []).shape == (0, 3)


def test_save_and_load_round_trip_keeps_predictions(tmp_path):
    m = random_model(density=0.05)
    m.save(tmp_path / "m")
    assert (tmp_path / "m" / TENSORS_FILE).is_file() and (tmp_path / "m" / META_FILE).is_file()
    back = AttributeModel.load(tmp_path / "m")
    assert back.names == m.names
    assert torch.equal(back.weight, m.weight)
    img, boxes = random_image(), [[5, 5, 100, 90]]
    assert torch.allclose(back.predict(img, boxes), m.predict(img, boxes))
    meta = yaml.safe_load((tmp_path / "m" / META_FILE).read_text())
    assert meta["format"] == "aom_torch.attributes" and meta["nonzero_weights"] == int((m.weight != 0).sum())


def test_feature_size_that_does_not_match_the_codebooks_is_refused(tmp_path):
    m = random_model()
    with pytest.raises(ModelFileError, match=r"7 x \(8 \+ 16 \+ 32\) = 392"):
        AttributeModel(m.features, torch.zeros(3, 400), torch.zeros(3), m.names)
    m.save(tmp_path / "m")
    meta = yaml.safe_load((tmp_path / "m" / META_FILE).read_text())
    meta["feature_size"] = 9688
    (tmp_path / "m" / META_FILE).write_text(yaml.safe_dump(meta))
    with pytest.raises(ModelFileError, match="feature_size is 9688 but the codebooks give"):
        AttributeModel.load(tmp_path / "m")


def test_model_files_that_are_missing_foreign_or_corrupt_are_refused(tmp_path):
    with pytest.raises(ModelFileError, match="missing"):
        AttributeModel.load(tmp_path / "none")
    m = random_model()
    m.save(tmp_path / "m")
    (tmp_path / "m" / META_FILE).write_text("format: something_else\n")
    with pytest.raises(ModelFileError, match="not an attribute model"):
        AttributeModel.load(tmp_path / "m")
    m.save(tmp_path / "n")
    (tmp_path / "n" / TENSORS_FILE).write_bytes(b"not safetensors")
    with pytest.raises(ModelFileError, match="cannot read safetensors"):
        AttributeModel.load(tmp_path / "n")


def test_codebooks_of_other_settings_are_refused_on_load(tmp_path):
    m = random_model()
    m.save(tmp_path / "m")
    meta = yaml.safe_load((tmp_path / "m" / META_FILE).read_text())
    meta["settings"]["texton_sigmas"] = [1.0, 2.0]          # 6-d texture vectors, codebook is 8-d
    (tmp_path / "m" / META_FILE).write_text(yaml.safe_dump(meta))
    with pytest.raises(ModelFileError, match=r"texton codebook: expected \(K, 6\)"):
        AttributeModel.load(tmp_path / "m")


def _frame(img):
    h, w = img.shape[:2]
    return Frame(img, np.ones((h, w), np.float32), CameraIntrinsics.kinect_default(w, h), np.eye(4), 0.0)


def test_scorer_returns_probabilities_in_the_requested_attribute_order():
    m = random_model()
    img = random_image()
    dets = [Detection("chair", (10, 10, 80, 90)), Detection("bottle", (90, 20, 120, 100))]
    s = AttributeScorer(m, names=("red", "metal"))
    p = s(_frame(img), dets, [None, None])
    ref = m.predict(img, [d.box for d in dets]).numpy()
    assert p.shape == (2, 2) and p.dtype == np.float64
    np.testing.assert_allclose(p, ref[:, [2, 0]], atol=1e-6)
    assert s(_frame(img), [], []) is None


def test_scorer_refuses_attributes_the_model_does_not_have():
    with pytest.raises(ModelFileError, match="no classifier for"):
        AttributeScorer(random_model(), names=("metal", "furry"))


def test_bad_image_reaches_the_user_as_input_error():
    with pytest.raises(InputError, match="RGBA"):
        random_model().predict(np.zeros((20, 20, 4), np.uint8), [[0, 0, 5, 5]])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_and_cpu_agree():
    m = random_model()
    img, boxes = random_image(), [[0, 0, 80, 90], [30, 20, 160, 120]]
    cpu = m.predict(img, boxes)
    gpu = m.to("cuda").predict(img, boxes).cpu()
    assert torch.allclose(cpu, gpu, atol=1e-5)


# ---- the shipped simulator model ------------------------------------------------------------
def test_shipped_simulator_model_is_small_and_covers_the_configured_attributes():
    from aom_torch.attributes.model import default_model_dir, load_attribute_model
    from aom_torch.config import Config

    from aom_torch.attributes.files import ONNX_FILE

    folder = default_model_dir()
    # the two shipped files; `aom export attributes` may have added its (git-ignored) graph beside them
    shipped = sorted(p.name for p in folder.iterdir() if p.name != ONNX_FILE)
    assert shipped == [TENSORS_FILE, META_FILE]
    assert sum((folder / n).stat().st_size for n in shipped) < 5e6
    m = load_attribute_model()
    assert m.names == tuple(Config().general.attributes)
    assert m.features.sizes == (128, 256, 1000) and m.features.feature_size == 9688
    assert sum(m.trained) >= 28                                      # wool has no positive in the simulator
    assert 0 < m.sparsity() < 0.1                                    # truly sparse L1 weights
    record = m.meta["metrics"]
    # measured on unseen seeds (docs/attributes/RESULTS.md); the goal is 0.90, not yet reached
    assert record["held_out_mean_auc"] >= 0.78
    src = m.meta["training"]["source"]
    assert src["kind"] == "simulator" and src["held_out_seeds"] != src["train_seeds"]


def test_scorer_from_the_default_config_uses_the_shipped_model_and_sees_red():
    from aom_torch.config import Config

    scorer = AttributeScorer.from_config(Config())
    rng = np.random.default_rng(0)
    img = np.full((240, 320, 3), 0.5) + rng.normal(0, 0.02, (240, 320, 3))
    img[40:200, 20:140] = (0.8, 0.08, 0.06) + rng.normal(0, 0.02, (160, 120, 3))     # red patch
    img[40:200, 180:300] = (0.06, 0.15, 0.8) + rng.normal(0, 0.02, (160, 120, 3))    # blue patch
    img = (np.clip(img, 0, 1) * 255).astype(np.uint8)
    dets = [Detection("chair", (20, 40, 140, 200)), Detection("chair", (180, 40, 300, 200))]
    p = scorer(_frame(img), dets, [None, None])
    names = list(scorer.names)
    assert p.shape == (2, len(names)) and bool(((p >= 0) & (p <= 1)).all())
    red = names.index("red")
    assert p[0, red] > 0.5 > p[1, red]
