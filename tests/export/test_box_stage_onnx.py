"""The box-stage ONNX graph and the torch-free scorer on it: onnxruntime + numpy against the torch
scorer (the reference), at two small sizes and on real 640x480 frames with HCS masks."""

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from aom_torch.attributes import pooling as P  # noqa: E402
from aom_torch.attributes.onnx_scorer import BOX_STAGE_OUTPUTS, OnnxAttributeScorer  # noqa: E402
from aom_torch.attributes.scorer import AttributeScorer  # noqa: E402
from aom_torch.attributes.testing import random_image, random_model  # noqa: E402
from aom_torch.core.errors import ConfigError, InputError, ModelFileError  # noqa: E402
from aom_torch.core.types import CameraIntrinsics, Detection, Frame  # noqa: E402
from export import attributes_onnx as X  # noqa: E402

NAMES = ("metal", "wood", "red", "shiny", "blue")
REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
if not REAL.is_dir():
    REAL = Path("/work/shared/data/real")


def _head_for(model, use, seed=0, classes=("chair", "bottle")):
    g = torch.Generator().manual_seed(seed)
    fb, fm = model.features.feature_size, P.mask_feature_size(model.features)
    f = fb + fm + len(classes)
    w = torch.randn(len(model.names), f, generator=g) * (torch.rand(len(model.names), f, generator=g) < 0.1) * 3
    return P.MaskAttributeHead(w, torch.randn(len(model.names), generator=g), model.names, use, fb, fm,
                               classes=classes)


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A model folder with a mask head and its box-stage graph (300 HOG centres: the graph's grouped
    search, padded to groups of 32, runs)."""
    root = tmp_path_factory.mktemp("box_stage")
    model = random_model((16, 32, 300), names=NAMES, density=0.3)
    model.save(root / "model")
    _head_for(model, ["wood", "shiny", "metal"]).save(root / "model")
    X.export_box_stage_onnx(model, root / "model" / "attributes_box_stage.onnx", (48, 64))
    return root / "model"


def _frame(img, depth=1.5):
    h, w = img.shape[:2]
    d = np.full((h, w), depth, np.float32)
    d[: h // 4] = 0.0                                                   # holes, as real depth has
    return Frame(img, d, CameraIntrinsics.kinect_default(w, h), np.eye(4), 0.0)


def _masks(h, w, boxes, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for x0, y0, x1, y1 in boxes:
        m = np.zeros((h, w), bool)
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        yy, xx = np.mgrid[0:h, 0:w]
        m[((xx - cx) / max(x1 - x0, 1)) ** 2 + ((yy - cy) / max(y1 - y0, 1)) ** 2 < 0.2] = True
        m &= rng.random((h, w)) < 0.9
        out.append(m)
    return out


def test_output_names_of_the_export_and_of_the_runtime_agree():
    assert X.BOX_STAGE_OUTPUTS == BOX_STAGE_OUTPUTS


@pytest.mark.parametrize("size", [(48, 64), (61, 83)])
def test_graph_gives_the_codes_centres_and_box_features_of_box_stage(folder, size):
    from aom_torch.attributes.model import AttributeModel

    model = AttributeModel.load(folder)
    s = OnnxAttributeScorer(folder, threads=1)
    h, w = size
    img = random_image(h, w, seed=2)
    boxes = [[3, 4, w - 10, h - 5], [10.4, 20, 60, 70.6], [w // 2, h // 3, w, h], [0, 0, 1, 1]]
    dets = [Detection("chair", b) for b in boxes]
    got = s.prepare(_frame(img), dets)
    ref = P.box_stage(model.features, img, boxes)
    for a, b in zip(got.codes, ref.codes):
        np.testing.assert_array_equal(a, b.numpy())
    np.testing.assert_array_equal(got.pixel_xy, ref.samples.pixel_xy.numpy())
    np.testing.assert_array_equal(got.hog_xy, ref.samples.hog_xy.numpy())
    np.testing.assert_allclose(got.box, ref.box.numpy(), atol=1e-6, rtol=0)
    np.testing.assert_allclose(got.probabilities, model.predict(img, boxes).numpy(), atol=1e-6, rtol=0)


@pytest.mark.parametrize("hue,head", [("hsv", "auto"), ("learned", "auto"), ("hsv", "off")])
def test_onnx_scorer_equals_the_torch_scorer_within_1e_5(folder, hue, head):
    names = ("blue", "shiny", "wood", "metal", "red")                   # another order than the model's
    ours = OnnxAttributeScorer(folder, names=names, hue_attributes=hue, mask_head=head, threads=1)
    ref = AttributeScorer(folder, names=names, hue_attributes=hue, mask_head=head)
    assert (ours.head is None) == (ref.head is None) == (head == "off")
    for size, seed in (((48, 64), 0), ((61, 83), 1)):
        h, w = size
        img = random_image(h, w, seed=seed)
        boxes = [(3, 4, w - 10, h - 5), (10.4, 20, 60, 60.6), (w // 2, h // 3, w, h)]
        dets = [Detection(c, b) for c, b in zip(("chair", "bottle", "sofa"), boxes)]
        fr = _frame(img)
        masks = _masks(h, w, [[int(v) for v in b] for b in boxes], seed)
        beyond = np.ones((h, w), bool)                                  # a mask reaching out of its box
        for m in (masks, [masks[0], None, masks[2]], [None, masks[1]], None, [np.zeros((h, w), bool)] * 3,
                  [beyond, masks[1], beyond]):
            a, b = ours(fr, dets, m), ref(fr, dets, m)
            assert a.shape == (3, 5) and a.dtype == np.float64
            np.testing.assert_allclose(a, b, atol=1e-5, rtol=0)
        np.testing.assert_array_equal(ours.finish(ours.prepare(fr, dets), fr, dets, masks), ours(fr, dets, masks))
    assert ours(fr, [], None) is None and ours.prepare(fr, []) is None


def test_onnx_scorer_equals_the_torch_scorer_on_real_frames_with_hcs_masks(tmp_path):
    from aom_torch.config import Config
    from aom_torch.io.depth_codecs import load_nyu_frame
    from aom_torch.io.sequence import open_sequence
    from aom_torch.mapping.pipeline import make_segmenter

    if not (REAL / "redwood").is_dir():
        pytest.skip("no real frames in ../shared/data/real")
    onnx = X.export_box_stage_onnx(X.AttributeModel.load(_shipped()), tmp_path / "g.onnx", (480, 640))
    cfg = Config()
    ours = OnnxAttributeScorer(onnx=onnx, names=cfg.general.attributes, threads=1)
    ref = AttributeScorer.from_config(cfg)
    seg = make_segmenter("hcs", cfg)
    boxes = [(100, 120, 300, 400), (250, 60, 520, 300), (10.5, 300.2, 200, 479), (400, 200, 640, 480),
             (300, 150, 360, 240)]
    dets = [Detection(c, b) for c, b in zip(("chair", "sofa", "bottle", "diningtable", "tvmonitor"), boxes)]
    frames = [next(iter(open_sequence(REAL / "redwood"))),
              load_nyu_frame(REAL / "single" / "NYU_color.ppm", REAL / "single" / "NYU_depth.pgm")]
    for fr in frames:
        assert fr.rgb.shape == (480, 640, 3)
        got, want = ours.prepare(fr, dets), P.box_stage(ref.model.features, fr.rgb, boxes)
        for a, b in zip(got.codes, want.codes):
            np.testing.assert_array_equal(a, b.numpy())                   # codes identical
        np.testing.assert_allclose(got.box, want.box.numpy(), atol=1e-6, rtol=0)
        masks = [m if m.any() else None for m in seg.segment(fr, dets)]
        masks[1] = None                                                   # a detection without a mask
        assert sum(m is not None for m in masks) >= 2
        np.testing.assert_allclose(ours(fr, dets, masks), ref(fr, dets, masks), atol=1e-5, rtol=0)


def _shipped():
    from aom_torch.attributes.files import default_model_dir

    return default_model_dir()


def test_missing_foreign_and_mismatched_graphs_are_one_line_model_file_errors(folder, tmp_path):
    with pytest.raises(ModelFileError, match="aom export attributes") as e:
        OnnxAttributeScorer(folder, tmp_path / "none.onnx")
    assert "none.onnx" in str(e.value) and "\n" not in str(e.value)
    # a graph of another model: other codebook sizes (feature size), then the same sizes, other weights
    other = random_model((8, 32, 300), names=NAMES)
    X.export_box_stage_onnx(other, tmp_path / "other.onnx", (48, 64))
    with pytest.raises(ModelFileError, match="feature size") as e:
        OnnxAttributeScorer(folder, tmp_path / "other.onnx")
    assert "other.onnx" in str(e.value)
    same = random_model((16, 32, 300), names=NAMES, seed=5)
    X.export_box_stage_onnx(same, tmp_path / "same.onnx", (48, 64))
    with pytest.raises(ModelFileError, match="another attribute model"):
        OnnxAttributeScorer(folder, tmp_path / "same.onnx")
    # the probability graph of `aom export onnx` is not a box-stage graph, and the reverse
    X.export_attributes_onnx(random_model((16, 32, 300), names=NAMES, density=0.3), tmp_path / "p.onnx", (48, 64))
    with pytest.raises(ModelFileError, match="not a box-stage graph"):
        OnnxAttributeScorer(folder, tmp_path / "p.onnx")
    with pytest.raises(ModelFileError, match="box_stage graph"):
        X.OnnxAttributeRunner(folder / "attributes_box_stage.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a graph")
    with pytest.raises(ModelFileError, match="cannot load"):
        OnnxAttributeScorer(folder, tmp_path / "junk.onnx")
    with pytest.raises(ModelFileError, match="missing"):
        OnnxAttributeScorer(tmp_path / "no_model", folder / "attributes_box_stage.onnx")
    with pytest.raises(ModelFileError, match="no classifier"):
        OnnxAttributeScorer(folder, names=["furry"])


def test_bad_frames_and_masks_are_one_line_input_errors(folder):
    s = OnnxAttributeScorer(folder, threads=1)
    img = random_image(48, 64, seed=3)
    dets = [Detection("chair", (10, 10, 40, 40))]
    with pytest.raises(InputError, match=r"masks\[0\]"):
        s(_frame(img), dets, [np.ones((10, 10), bool)])
    with pytest.raises(InputError, match="at least 16x16"):
        s(_frame(random_image(12, 12)), [Detection("chair", (0, 0, 5, 5))])
    with pytest.raises(ConfigError, match="hue_attributes"):
        OnnxAttributeScorer(folder, hue_attributes="rgb")


def test_scoring_with_the_onnx_scorer_imports_no_torch(folder):
    # a fresh interpreter that imports only the scorer module, numpy and the frame records
    code = textwrap.dedent(f"""
        import sys
        import numpy as np
        from aom_torch.attributes.onnx_scorer import OnnxAttributeScorer
        from aom_torch.core.types import CameraIntrinsics, Detection, Frame

        s = OnnxAttributeScorer({str(folder)!r}, threads=1)
        rng = np.random.default_rng(0)
        img = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
        fr = Frame(img, np.full((48, 64), 1.5, np.float32), CameraIntrinsics.kinect_default(64, 48), np.eye(4), 0.0)
        mask = np.zeros((48, 64), bool)
        mask[10:30, 10:40] = True
        dets = [Detection("chair", (5, 5, 45, 40)), Detection("bottle", (30, 10, 64, 48))]
        p = s(fr, dets, [mask, None])
        assert p.shape == (2, {len(NAMES)}) and np.isfinite(p).all()
        assert "torch" not in sys.modules, sorted(m for m in sys.modules if m.startswith("torch"))[:5]
        print("ok", p.sum())
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=str(Path(__file__).resolve().parents[2]))
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("ok")


def test_config_backend_onnxruntime_gives_the_onnx_scorer_through_load_scorer(folder, tmp_path):
    from aom_torch.config import Config, config_from_dict
    from aom_torch.mapping.pipeline import load_scorer

    base = {"general": {"attributes": list(NAMES)}, "attributes": {"model": str(folder), "backend": "onnxruntime"}}
    s = load_scorer(config_from_dict(base))
    assert isinstance(s, OnnxAttributeScorer) and s.names == NAMES
    assert isinstance(load_scorer(config_from_dict({**base, "attributes": {"model": str(folder)}})), AttributeScorer)
    assert Config().attributes.backend == "torch" and Config().attributes.onnx is None
    missing = {**base, "attributes": {**base["attributes"], "onnx": str(tmp_path / "none.onnx")}}
    with pytest.raises(ModelFileError, match="aom export attributes"):
        load_scorer(config_from_dict(missing))
    for bad, match in (({"backend": "tensorrt"}, "attributes.backend"),
                       ({"backend": "onnxruntime", "device": "cuda"}, "attributes.device")):
        with pytest.raises(ConfigError, match=match):
            config_from_dict({"attributes": bad}).attributes.validate("attributes")


def test_aom_export_attributes_writes_and_checks_a_graph(folder, tmp_path, capsys):
    from aom_torch.cli.main import main

    out = tmp_path / "b.onnx"
    assert main(["export", "attributes", "--model", str(folder), "--out", str(out), "--size", "48x64"]) == 0
    text = capsys.readouterr().out
    assert out.is_file() and "onnxruntime scorer vs torch scorer" in text
    assert float(text.rsplit("max |difference|", 1)[1].split()[0]) < 1e-5
    assert OnnxAttributeScorer(folder, out).names == NAMES
    assert main(["export", "markers"]) == 2
    assert "--out FILE is required" in capsys.readouterr().err


def test_the_shipped_graph_is_the_box_stage_of_the_shipped_model():
    """The robot runtime reads aom_torch/models/attributes_sim/attributes_box_stage.onnx as it ships
    (it cannot export one without torch): it must be the export of the shipped model by this code.
    If this fails after retraining or changing a feature stage, re-export it with
    `aom export attributes --model aom_torch/models/attributes_sim`."""
    from aom_torch.attributes.files import ONNX_FILE
    from aom_torch.config import Config

    path = _shipped() / ONNX_FILE
    assert path.is_file(), f"{path} is missing from the package"
    cfg = Config()
    ours = OnnxAttributeScorer(onnx=path, names=cfg.general.attributes, threads=1)
    ref = AttributeScorer.from_config(cfg)
    img = random_image(480, 640, seed=4)
    k = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
    fr = Frame(img, np.full((480, 640), 1.5, np.float32), k, None, 0.0)
    boxes = [(100, 120, 300, 400), (250, 60, 520, 300), (10.5, 300.2, 200, 479), (400, 200, 640, 480)]
    dets = [Detection(c, b) for c, b in zip(("chair", "sofa", "bottle", "tvmonitor"), boxes)]
    got, want = ours.prepare(fr, dets), P.box_stage(ref.model.features, fr.rgb, boxes)
    for a, b in zip(got.codes, want.codes):
        np.testing.assert_array_equal(a, b.numpy())
    np.testing.assert_allclose(ours(fr, dets, None), ref(fr, dets, None), atol=1e-5, rtol=0)
