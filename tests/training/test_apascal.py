"""The aPascal/aYahoo annotation format, on a small fixture written here."""

import numpy as np
import pytest

from aom_torch.attributes.testing import random_image, random_model
from aom_torch.core.errors import InputError
from aom_torch.io.images import write_rgb
from training.attribute_data import APASCAL_ATTRIBUTES, APascalDataModule, read_apascal
from training.attributes import fit_attributes


def _line(image, cls, box, on):
    attrs = ["1" if a in on else "0" for a in APASCAL_ATTRIBUTES]
    return " ".join([image, cls, *map(str, box), *attrs])


@pytest.fixture
def fixture(tmp_path):
    imgs = tmp_path / "JPEGImages"
    imgs.mkdir()
    lines = []
    for i in range(6):
        write_rgb(imgs / f"2008_{i:06d}.png", random_image(96, 128, seed=i))
        lines.append(_line(f"2008_{i:06d}.png", "chair", (5, 6, 60, 90), {"Wood", "Furn. Leg", "Furn. Back"} if i % 2 else {"Metal", "Shiny"}))
        lines.append(_line(f"2008_{i:06d}.png", "bottle", (70, 10, 120, 80), {"Plastic", "Text"} if i % 3 else {"Glass", "Clear"}))
    ann = tmp_path / "apascal_train.txt"
    ann.write_text("\n".join(lines) + "\n")
    return ann, imgs


def test_reader_turns_1_based_inclusive_boxes_into_half_open_0_based(fixture):
    ann, _ = fixture
    recs = read_apascal(ann)
    assert len(recs) == 12 and recs[0].box == (4.0, 5.0, 60.0, 90.0) and recs[0].class_name == "chair"
    assert recs[0].attributes[APASCAL_ATTRIBUTES.index("Metal")] == 1


def test_datamodule_maps_the_20_attributes_and_leaves_colours_unknown(fixture):
    ann, imgs = fixture
    dm = APascalDataModule(ann, imgs, random_model().features, val_fraction=0.34, seed=0)
    dm.setup("fit")
    data = dm.data
    assert len(data) == 12
    names = list(data.names)
    assert bool(data.known[:, names.index("wood")].all()) and not bool(data.known[:, names.index("red")].any())
    assert data.labels[:, names.index("metal")].sum() == 3
    # groups are images: both boxes of an image fall on one side of the split
    assert set(dm.train_set.groups.tolist()).isdisjoint(dm.val_set.groups.tolist())
    res = fit_attributes(dm, fast_dev_run=True)
    assert res.module.weight.shape == (30, dm.features.feature_size)


def test_bad_lines_and_missing_images_name_the_file(fixture, tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("img.png chair 1 2 3\n")
    with pytest.raises(InputError, match=r"bad.txt:1: expected 'image class x0 y0 x1 y1'"):
        read_apascal(bad)
    ann, _ = fixture
    dm = APascalDataModule(ann, tmp_path / "nowhere", random_model().features)
    with pytest.raises(InputError, match="not found"):
        dm.setup("fit")
