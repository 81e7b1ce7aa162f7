"""Object Scale Histograms: counting, normalisation, compact npz + YAML files."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from aom_torch.core.errors import InputError, ModelFileError
from aom_torch.segmentation.osh import (ObjectScaleHistograms, OSHAccumulator, load_osh, merge_osh,
                                        osh_bins_numpy, save_osh)


def test_counts_land_in_the_bins_of_eq_2_1():
    # a 4x2 box in a 40x30 image (diagonal 50): d_n = d * sqrt(20) / 50; 4 bins, scale_max 1
    acc = OSHAccumulator(bins=4, scale_max=1.0, classes=["bottle"])
    depth = np.zeros((30, 40), np.float32)
    depth[10:12, 20:24] = 5.0  # d_n = 0.447 -> bin 1
    depth[11, 23] = 0.0  # no depth: not counted
    fg = np.zeros((30, 40), bool)
    fg[10:12, 20:22] = True  # left half of the box is the object
    assert acc.add("bottle", depth, fg, (20, 10, 24, 12), (40, 30))
    c = acc.result().counts[0]
    # u bins of the 4 columns: 0, 1, 2, 3; v bins of the 2 rows: 1, 3
    expect_fg = np.zeros((4, 4, 4))
    expect_fg[[0, 1, 0, 1], [1, 1, 3, 3], 1] = 1
    expect_bg = np.zeros((4, 4, 4))
    expect_bg[[2, 3, 2], [1, 1, 3], 1] = 1
    np.testing.assert_array_equal(c[0], expect_fg)
    np.testing.assert_array_equal(c[1], expect_bg)


def test_boxes_of_untrained_classes_are_skipped():
    acc = OSHAccumulator(bins=4, classes=["chair"])
    assert not acc.add("sofa", np.ones((5, 5), np.float32), np.ones((5, 5), bool), (0, 0, 5, 5), (5, 5))
    assert acc.result().classes == ()


def test_pixels_without_depth_are_counted_in_the_no_depth_layer():
    acc = OSHAccumulator(bins=4, scale_max=1.0, classes=["chair"])
    depth = np.zeros((4, 4), np.float32)
    depth[:, :2] = 1.0
    fg = np.zeros((4, 4), bool)
    fg[:2] = True
    assert acc.add("chair", depth, fg, (0, 0, 4, 4), (4, 4))
    osh = acc.result()
    assert osh.counts[0, 0].sum() == 4 and osh.counts[0, 1].sum() == 4
    # no-depth pixels: columns 2, 3 (u bins 2, 3); rows 0, 1 fg (v bins 0, 1), rows 2, 3 bg
    expect = np.zeros((2, 4, 4))
    expect[0, 2:, :2] = 1
    expect[1, 2:, 2:] = 1
    np.testing.assert_array_equal(osh.nodepth[0], expect)
    np.testing.assert_array_equal(osh.totals(), [[8, 8]])
    t3, t2 = osh.neg_log_tables(1e-6)
    assert t2[0, 0, 2 * 4 + 0] == pytest.approx(-np.log(1 / 8))  # normalised with the depth pixels
    _, marg = osh.neg_log_tables(1e-6, use_nodepth=False)
    assert marg[0, 0, 2 * 4 + 0] == pytest.approx(-np.log(1e-6))  # the 3D marginal is empty there


def test_numpy_binning_rejects_a_crop_of_another_size():
    with pytest.raises(InputError, match="depth crop is 3x2 but the box is 4x2"):
        osh_bins_numpy(np.zeros((2, 3)), (0, 0, 4, 2), (10, 10), 4, 1.0)


def test_neg_log_tables_are_normalised_and_floored():
    counts = np.zeros((1, 2, 3, 3, 3))
    counts[0, 0, 1, 1, 1] = 3
    counts[0, 0, 0, 0, 0] = 1
    osh = ObjectScaleHistograms(("chair",), counts)
    t3, t2 = osh.neg_log_tables(floor=1e-4)
    assert t3.shape == (1, 2, 27) and t2.shape == (1, 2, 9) and t3.dtype == np.float32
    assert t3[0, 0, 13] == pytest.approx(-np.log(0.75)) and t3[0, 0, 0] == pytest.approx(-np.log(0.25))
    assert t3[0, 0, 5] == pytest.approx(-np.log(1e-4))
    np.testing.assert_allclose(t3[0, 1], -np.log(1e-4), rtol=1e-6)  # empty background: flat
    assert t2[0, 0, 4] == pytest.approx(-np.log(0.75))  # (u, v) marginal


def test_smoothing_keeps_the_mass_and_fills_neighbouring_bins():
    counts = np.zeros((1, 2, 9, 9, 9))
    counts[0, :, 4, 4, 4] = 100
    t_raw, _ = ObjectScaleHistograms(("chair",), counts).neg_log_tables(1e-9)
    t_s, _ = ObjectScaleHistograms(("chair",), counts).neg_log_tables(1e-9, smoothing=1.0)
    idx = (4 * 9 + 4) * 9 + 5
    assert t_raw[0, 0, idx] == pytest.approx(-np.log(1e-9)) and t_s[0, 0, idx] < 5
    assert np.exp(-t_s[0, 0]).sum() == pytest.approx(1.0, abs=1e-3)


def _random_osh(rng, classes=("bottle", "chair"), bins=30):
    counts = np.zeros((len(classes), 2, bins ** 3))
    for c in range(len(classes)):
        for lab in range(2):
            idx = rng.choice(bins ** 3, 2000, replace=False)
            counts[c, lab, idx] = rng.integers(1, 5000, 2000)
    nodepth = np.zeros((len(classes), 2, bins * bins))
    nodepth[..., rng.choice(bins * bins, 50, replace=False)] = rng.integers(1, 100, 50)
    return ObjectScaleHistograms(classes, counts.reshape(len(classes), 2, bins, bins, bins), 2.5,
                                 {"source": "test", "seeds": [1, 2]}, nodepth.reshape(len(classes), 2, bins, bins))


def test_save_and_load_round_trip_exactly_without_pickle(tmp_path):
    osh = _random_osh(np.random.default_rng(0))
    npz, yml = save_osh(osh, tmp_path / "m.npz")
    back = load_osh(npz)
    assert back.classes == osh.classes and back.bins == 30 and back.scale_max == 2.5
    np.testing.assert_array_equal(back.counts, osh.counts)
    np.testing.assert_array_equal(back.nodepth, osh.nodepth)
    assert back.training["seeds"] == [1, 2]
    meta = yaml.safe_load(yml.read_text())
    assert meta["format"] == "aom_torch.osh" and meta["labels"] == ["foreground", "background"]
    with np.load(npz, allow_pickle=False) as z:
        assert {z[k].dtype.kind for k in z.files} == {"u"}
    assert npz.stat().st_size < 60_000  # 8000 non-empty bins: a few bytes each
    assert not list(tmp_path.glob("*.tmp*"))


def test_merged_shards_equal_one_model():
    rng = np.random.default_rng(1)
    a, b = _random_osh(rng), _random_osh(rng, classes=("chair", "sofa"))
    m = merge_osh([a, b])
    assert m.classes == ("bottle", "chair", "sofa")
    np.testing.assert_array_equal(m.counts[1], a.counts[1] + b.counts[0])
    np.testing.assert_array_equal(m.nodepth[1], a.nodepth[1] + b.nodepth[0])


def test_class_index_accepts_aliases_and_gives_minus_one_for_missing_classes():
    osh = _random_osh(np.random.default_rng(2), classes=("sofa", "diningtable"))
    assert osh.class_index("couch") == 0 and osh.class_index("dining table") == 1
    assert osh.class_index("bottle") == -1


def test_missing_corrupt_and_foreign_model_files_raise_model_file_errors(tmp_path):
    with pytest.raises(ModelFileError, match=r"nope.npz: OSH model file is missing"):
        load_osh(tmp_path / "nope.npz")
    npz, yml = save_osh(_random_osh(np.random.default_rng(3)), tmp_path / "m.npz")
    yml.write_text("format: something.else\nversion: 1\n")
    with pytest.raises(ModelFileError, match=r"m.yaml: not an OSH model: expected format 'aom_torch.osh'"):
        load_osh(npz)
    save_osh(_random_osh(np.random.default_rng(3)), tmp_path / "m.npz")
    npz.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(ModelFileError, match=r"m.npz: OSH model file is unreadable"):
        load_osh(npz)
    with pytest.raises(ModelFileError, match=r"must end in .npz"):
        load_osh(tmp_path / "m.pkl")


def test_a_model_missing_a_class_array_names_the_key(tmp_path):
    npz, yml = save_osh(_random_osh(np.random.default_rng(4)), tmp_path / "m.npz")
    meta = yaml.safe_load(yml.read_text())
    meta["classes"].append("sofa")
    yml.write_text(yaml.safe_dump(meta))
    with pytest.raises(ModelFileError, match=r"arrays sofa/fg/delta and sofa/fg/count are missing"):
        load_osh(npz)


def test_the_shipped_model_loads_and_is_small():
    from aom_torch.segmentation.osh import DEFAULT_OSH_PATH

    if not DEFAULT_OSH_PATH.is_file():
        pytest.skip("no shipped OSH model in this checkout")
    osh = load_osh()
    size = DEFAULT_OSH_PATH.stat().st_size + DEFAULT_OSH_PATH.with_suffix(".yaml").stat().st_size
    assert size < 8_000_000 and {"bottle", "chair"} <= set(osh.classes)
