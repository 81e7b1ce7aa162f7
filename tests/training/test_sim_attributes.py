"""The simulator's attribute dataset: render, read, codebooks, features, a smoke fit, the CLI."""

import json

import numpy as np
import pytest
import torch

from training.sim_attributes import (RenderSettings, SimAttributeDataModule, find_sequences, read_sequence,
                                     render_sequence)
from training.attributes import fit_attributes

TINY = RenderSettings(frames=2, width=160, height=120, min_side=8)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    root = tmp_path_factory.mktemp("sim")
    folder = render_sequence(root, "kitchen", 3, TINY)
    return root, folder


def test_rendered_sequence_has_boxes_and_labels_of_all_30_attributes(rendered):
    root, folder = rendered
    meta = read_sequence(folder)
    assert meta["frames"] and all(len(f["boxes"]) == len(f["objects"]) for f in meta["frames"])
    some = next(iter(meta["objects"].values()))
    assert len(some["attributes"]) == 30
    assert find_sequences(root) == [folder]


def test_datamodule_trains_codebooks_extracts_features_and_fits(rendered, tmp_path):
    root, _ = rendered
    dm = SimAttributeDataModule(root, ("kitchen",), (3,), codebook_sizes=(4, 4, 8), render=TINY,
                                val_fraction=0.0, cache=tmp_path / "f.safetensors")
    dm.setup("fit")
    assert dm.features.sizes == (4, 4, 8)
    assert dm.data.features.shape[1] == 7 * 16 and len(dm.data) >= 1
    assert bool(dm.data.known.all())
    res = fit_attributes(dm, fast_dev_run=True)
    assert res.module.weight.shape == (30, 112)
    # the cache and its codebooks are reused
    again = SimAttributeDataModule(root, ("kitchen",), (3,), render=TINY, cache=tmp_path / "f.safetensors")
    again.setup("fit")
    assert torch.equal(again.data.features, dm.data.features)
    assert torch.equal(again.features.hog_centres, dm.features.hog_centres)


def test_aom_sim_groundtruth_folders_are_read_as_they_are(tmp_path):
    seq = tmp_path / "seq"
    seq.mkdir()
    doc = {"scene": "x", "seed": 4,
           "objects": [{"id": 0, "class": "chair", "attributes": {"wood": 1, "metal": 0}},
                       {"id": 1, "class": "stairway", "attributes": {}}],
           "frames": [{"rgb": "rgb/1.png", "objects": [{"id": 0, "box": [1, 2, 60, 70], "visible_fraction": 0.9},
                                                        {"id": 1, "box": [0, 0, 50, 50], "visible_fraction": 1.0}]},
                      {"rgb": "rgb/2.png", "objects": [{"id": 0, "box": [1, 2, 60, 70], "visible_fraction": 0.1}]}]}
    (seq / "groundtruth.json").write_text(json.dumps(doc))
    meta = read_sequence(seq)
    assert meta["frames"] == [{"file": "rgb/1.png", "boxes": [[1.0, 2.0, 60.0, 70.0]], "objects": [0]}]
    assert find_sequences(tmp_path) == [seq]


def test_cli_trains_a_tiny_model_end_to_end(rendered, tmp_path):
    from aom_torch.attributes import AttributeModel
    from aom_torch.cli.main import main

    root, _ = rendered
    out = tmp_path / "model"
    rc = main(["train", "attributes", "--data", str(root), "--out", str(out), "--codebooks", "4,4,8",
               "--fast-dev-run", "--quiet", "--val-fraction", "0"])
    assert rc == 0
    m = AttributeModel.load(out)
    assert len(m.names) == 30 and m.features.sizes == (4, 4, 8)
    assert (out / "config.yaml").is_file()


def test_cli_reports_bad_arguments_in_one_line(capsys, tmp_path):
    from aom_torch.cli.main import main

    assert main(["train", "attributes", "--out", str(tmp_path / "m"), "--seeds", "7-3"]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert main(["train", "attributes"]) == 2
    assert main(["train", "attributes", "--out", str(tmp_path / "m"), "--codebooks", "1,2"]) == 2


def test_cli_with_data_and_seeds_uses_only_the_requested_sequences(rendered, tmp_path):
    """Held-out sequences lying in the same --data folder must stay out of training."""
    import shutil

    import yaml

    from aom_torch.cli.main import main

    root, folder = rendered
    data = tmp_path / "data"
    shutil.copytree(folder, data / folder.name)
    held = data / "kitchen_9000"
    shutil.copytree(folder, held)
    meta = json.loads((held / "annotations.json").read_text())
    meta["seed"] = 9000
    (held / "annotations.json").write_text(json.dumps(meta))
    out = tmp_path / "model"
    assert main(["train", "attributes", "--data", str(data), "--out", str(out), "--scene", "kitchen", "--seeds", "3",
                 "--codebooks", "4,4,8", "--fast-dev-run", "--quiet", "--val-fraction", "0"]) == 0
    record = yaml.safe_load((out / "attributes.yaml").read_text())["training"]
    assert record["source"]["sequences"] == [folder.name]
    assert record["boxes"] == sum(len(f["boxes"]) for f in read_sequence(folder)["frames"])
