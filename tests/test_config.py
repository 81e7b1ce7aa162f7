from pathlib import Path

import pytest

from aom_torch.config import Config, config_from_dict, default_yaml, load_config
from aom_torch.core.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_shipped_default_yaml_is_the_generated_one_and_loads_to_the_defaults():
    text = (ROOT / "configs" / "default.yaml").read_text()
    assert text == default_yaml(), "regenerate configs/default.yaml with aom_torch.config.default_yaml()"
    assert load_config(ROOT / "configs" / "default.yaml") == Config()


def test_dissertation_parameters_are_the_defaults():
    c = Config()
    s = c.segmentation
    assert (s.alpha, s.beta, s.gamma, s.kappa) == (500, 0.5, 2000, 250)
    assert c.mapping.modeling_period == 10 and c.reconstruction.voxel_size == 0.005
    assert len(c.general.attributes) == 30 and c.general.attributes[:2] == ["metal", "plastic"]


def test_partial_config_keeps_the_other_defaults(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("segmentation:\n  alpha: 100\n")
    c = load_config(p)
    assert c.segmentation.alpha == 100.0 and c.segmentation.kappa == 250.0


@pytest.mark.parametrize("text,match", [
    ("segmentation:\n  alpah: 1\n", r"c.yaml: segmentation.alpah: unknown key; did you mean 'alpha'"),
    ("segmentation:\n  alpha: -1\n", r"segmentation.alpha: must be > 0"),
    ("segmentation:\n  method: foo\n", r"segmentation.method: must be one of"),
    ("mapping:\n  modeling_period: 2.5\n", r"mapping.modeling_period: must be an integer"),
    ("mapping:\n  view_part_fraction: 1.5\n", r"mapping.view_part_fraction: must be in \[0, 1\], got 1.5"),
    ("general:\n  classes: [chair, giraffe]\n", r"general.classes: unknown class"),
    ("general:\n  up_axis: w\n", r"general.up_axis: must be one of"),
    ("robot: 3\n", r"robot: must be a mapping"),
    ("[1, 2", r"c.yaml: not valid YAML"),
    ("- a\n- b\n", r"config: must be a mapping"),
])
def test_malformed_config_names_the_file_and_key(tmp_path, text, match):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(p)


def test_config_round_trips_through_its_yaml(tmp_path):
    c = config_from_dict({"robot": {"max_pitch_deg": 30}})
    p = tmp_path / "r.yaml"
    p.write_text(c.to_yaml())
    assert load_config(p) == c


def test_yaml_tags_that_would_run_code_are_refused(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("robot: !!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(p)
