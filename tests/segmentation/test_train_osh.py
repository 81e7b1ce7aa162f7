"""OSH training from a labelled folder and from a simulator sequence (smoke tests, tiny sizes)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aom_torch.io.images import write_depth, write_mask, write_rgb
from aom_torch.segmentation.osh import load_osh
from training.train_osh import main, parse_seeds, read_labelled_folder, read_sim_sequence, train_osh


def _folder(tmp_path, scene_maker, n=3):
    rng = np.random.default_rng(40)
    for sub in ("rgb", "depth", "mask"):
        (tmp_path / sub).mkdir()
    lines = []
    for i in range(n):
        s = scene_maker(rng)
        write_rgb(tmp_path / "rgb" / f"f{i}.png", s.frame.rgb)
        write_depth(tmp_path / "depth" / f"f{i}.png", s.frame.depth)
        write_mask(tmp_path / "mask" / f"f{i}.png", (s.object_mask * 7).astype(np.uint16))
        lines.append(json.dumps({"image": f"f{i}", "class": "chair", "box": list(map(int, s.box)), "instance": 7}))
    (tmp_path / "boxes.jsonl").write_text("\n".join(lines) + "\n")
    return tmp_path


def test_training_from_a_labelled_folder_writes_a_loadable_model(tmp_path, scene_maker):
    (tmp_path / "data").mkdir()
    d = _folder(tmp_path / "data", scene_maker)
    assert main(["--folder", str(d), "--bins", "10", "--out", str(tmp_path / "m" / "osh.npz")]) == 0
    osh = load_osh(tmp_path / "m" / "osh.npz")
    assert osh.classes == ("chair",) and osh.bins == 10 and osh.training["boxes"] == {"chair": 3}
    assert osh.counts[0, 0].sum() > 0 and osh.counts[0, 1].sum() > 0


def test_the_labelled_folder_reader_names_the_bad_line(tmp_path, scene_maker):
    d = tmp_path / "data"
    d.mkdir()
    _folder(d, scene_maker, n=1)
    with open(d / "boxes.jsonl", "a") as f:
        f.write('{"image": "f0", "class": "giraffe", "box": [0, 0, 5, 5]}\n')
    with pytest.raises(ValueError, match=r"boxes.jsonl:2: unknown class 'giraffe'"):
        list(read_labelled_folder(d))
    assert main(["--folder", str(d), "--out", str(tmp_path / "x.npz")]) == 2


def test_seed_ranges_parse():
    assert parse_seeds("0-3,7, 10-11") == [0, 1, 2, 3, 7, 10, 11]
    with pytest.raises(ValueError, match="seeds must look like"):
        parse_seeds("a-b")


def test_training_from_a_written_simulator_sequence(tmp_path):
    writer = pytest.importorskip("aom_torch.sim.writer")
    seq = writer.generate_sequence(tmp_path / "seq", scene="office", seed=3, num_frames=2, width=80, height=60,
                                   progress=False, workers=1)
    images = list(read_sim_sequence(seq))
    assert len(images) == 2 and images[0].rgb.shape == (60, 80, 3) and images[0].intrinsics.width == 80
    osh = train_osh(images, bins=8, min_object_pixels=1)
    assert len(osh.classes) >= 1
