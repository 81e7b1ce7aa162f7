import pytest

from aom_torch.config import RobotConfig, config_from_dict
from aom_torch.core.errors import ConfigError
from aom_torch.stairs.traversability import assess_traversability

GOOD = {"step_height": 0.18, "pitch_deg": 33.0, "width": 1.0}


def test_a_stairway_within_every_limit_is_traversable():
    v = assess_traversability(GOOD, RobotConfig())
    assert v.traversable and v.reason == "" and v.failed == ()


@pytest.mark.parametrize("key,value,limit,text", [
    ("step_height", 0.21, "max_step_height", "step height 0.210 m > max_step_height 0.200 m"),
    ("pitch_deg", 41.0, "max_pitch_deg", "pitch 41.0 deg > max_pitch_deg 40.0 deg"),
    ("width", 0.5, "min_width", "width 0.500 m < min_width 0.550 m"),
])
def test_each_failed_limit_is_named(key, value, limit, text):
    v = assess_traversability({**GOOD, key: value}, RobotConfig())
    assert not v.traversable and v.failed == (limit,) and v.reason == text


def test_several_failures_are_all_reported():
    v = assess_traversability({"step_height": 0.3, "pitch_deg": 50.0, "width": 0.3}, RobotConfig())
    assert v.failed == ("max_step_height", "max_pitch_deg", "min_width") and v.reason.count(";") == 2


def test_safety_sigma_moves_the_estimate_to_the_unsafe_side():
    unc = {"step_height": 0.01, "pitch_deg": 1.0, "width": 0.05}
    assert assess_traversability({**GOOD, "step_height": 0.195}, RobotConfig(), unc).traversable
    v = assess_traversability({**GOOD, "step_height": 0.195}, RobotConfig(safety_sigma=1.0), unc)
    assert not v.traversable and "(1 sigma)" in v.reason


def test_missing_step_dimensions_are_not_traversable():
    v = assess_traversability({"pitch_deg": 30.0}, RobotConfig())
    assert not v.traversable and v.failed == ("unknown",) and "not estimated" in v.reason


def test_the_robot_profile_is_validated_with_the_key_named():
    with pytest.raises(ConfigError, match="robot.max_pitch_deg: must lie in"):
        config_from_dict({"robot": {"max_pitch_deg": 95}})
    with pytest.raises(ConfigError, match="robot.safety_sigma: must be >= 0"):
        config_from_dict({"robot": {"safety_sigma": -1}})
    with pytest.raises(ConfigError, match="stairs.max_pitch_deg"):
        config_from_dict({"stairs": {"max_pitch_deg": 5.0}})
    with pytest.raises(ConfigError, match="stairs.extent: must be one of"):
        config_from_dict({"stairs": {"extent": "window"}})
