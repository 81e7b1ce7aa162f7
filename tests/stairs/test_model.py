"""Alg. 3.2 on analytic edge clouds: sampled nosing lines of a known flight."""

import math

import numpy as np
import pytest

from aom_torch.config import StairsConfig
from aom_torch.stairs.frames import to_z_up
from aom_torch.stairs.model import fit_stairway, flight_implausibility
from aom_torch.stairs.scenes import StairSpec


def edge_cloud(spec, steps=None, per_m=400, noise=0.003, seed=0, repeats=3):
    """Points along the chosen nosings (1-based step numbers), as several noisy views."""
    rng = np.random.default_rng(seed)
    ends = spec.nosings()
    steps = range(1, spec.num_steps + 1) if steps is None else steps
    out = []
    for _ in range(repeats):
        for i in steps:
            a, b = ends[i - 1]
            t = rng.uniform(0, 1, int(per_m * spec.width))
            out.append(a + t[:, None] * (b - a) + rng.normal(0, noise, (len(t), 3)))
    return np.concatenate(out)


SPEC = StairSpec(0.181, 0.305, 1.226, 7, position=(1.0, -2.0), yaw=math.radians(35))


def test_fit_recovers_the_flight_parameters_and_box():
    fit = fit_stairway(edge_cloud(SPEC), None, StairsConfig(), observations=12)
    p = fit.parameters
    assert fit.ok and fit.complete and fit.reason == ""
    assert p["step_height"] == pytest.approx(0.181, abs=0.002)
    assert p["step_depth"] == pytest.approx(0.305, abs=0.002)
    assert p["width"] == pytest.approx(1.226, abs=0.01)
    assert p["pitch_deg"] == pytest.approx(SPEC.pitch_deg, abs=0.3)
    assert p["num_steps"] == 7
    assert p["height"] == pytest.approx(SPEC.rise, abs=0.01) and p["depth"] == pytest.approx(SPEC.run, abs=0.02)
    c, size, yaw = SPEC.box()
    np.testing.assert_allclose(fit.box.center, c, atol=0.015)
    np.testing.assert_allclose(fit.box.size, size, atol=0.02)
    assert fit.box.yaw == pytest.approx(yaw, abs=0.01)
    assert len(fit.steps) == 7 and fit.uncertainty["observations"] == 12 and fit.uncertainty["steps"] == 7
    assert 0 < fit.uncertainty["step_height"] < 0.005


def test_uncertainty_is_the_spread_of_the_per_step_values():
    spec = StairSpec(0.2, 0.3, 1.0, 4)
    fit = fit_stairway(edge_cloud(spec, noise=0.0), None, StairsConfig())
    z = np.array([s.centre[2] for s in fit.steps])
    assert fit.uncertainty["step_height"] == pytest.approx(np.std(np.diff(z), ddof=1), abs=1e-9)


def test_missing_lower_and_middle_steps_count_as_whole_steps():
    # nosings 1-2 below the sensor never seen, nosing 5 missed: gaps of two steps are two steps
    fit = fit_stairway(edge_cloud(SPEC, steps=[3, 4, 6, 7]), None, StairsConfig())
    assert fit.parameters["step_height"] == pytest.approx(0.181, abs=0.002)
    assert fit.parameters["step_depth"] == pytest.approx(0.305, abs=0.003)
    assert fit.parameters["num_steps"] == 7  # down to the floor by whole steps
    assert fit.box.min[2] == pytest.approx(0.0, abs=0.01)


def test_the_cluster_support_threshold_decides_which_edges_count():
    cloud = edge_cloud(SPEC, repeats=1, per_m=150)
    assert fit_stairway(cloud, None, StairsConfig(cluster_support=100)).complete
    few = fit_stairway(cloud, None, StairsConfig(cluster_support=250))
    assert few.ok and not few.complete and "fewer than 2 step edges" in few.reason
    # weights count as observed points: the same cloud seen twice is supported
    assert fit_stairway(cloud, np.full(len(cloud), 2.0), StairsConfig(cluster_support=250)).complete


def test_outliers_and_a_far_false_detection_do_not_change_the_fit():
    rng = np.random.default_rng(4)
    junk = np.concatenate([rng.uniform(-3, 3, (300, 3)) + [1, -2, 1], rng.normal([6, 6, 1.0], 0.01, (400, 3))])
    fit = fit_stairway(np.concatenate([edge_cloud(SPEC), junk]), None, StairsConfig())
    assert fit.parameters["step_height"] == pytest.approx(0.181, abs=0.003)
    assert fit.parameters["width"] == pytest.approx(1.226, abs=0.02)


@pytest.mark.parametrize("axis", ["y", "-y", "x"])
def test_another_up_axis_gives_the_same_parameters_and_the_rotated_box(axis):
    cloud = edge_cloud(SPEC)
    R = to_z_up(axis)  # world(axis up) -> z up
    world = cloud @ R  # the same flight in a world whose up axis is `axis`
    ref = fit_stairway(cloud, None, StairsConfig())
    fit = fit_stairway(world, None, StairsConfig(), up_axis=axis)
    for k in ("step_height", "step_depth", "width", "pitch_deg"):
        assert fit.parameters[k] == pytest.approx(ref.parameters[k], abs=1e-6)
    np.testing.assert_allclose(fit.box.center, ref.box.center @ R, atol=1e-6)


def test_degenerate_clouds_are_reported_not_raised():
    assert "too few edge points" in fit_stairway(np.zeros((2, 3)), None, StairsConfig()).reason
    flat = np.random.default_rng(0).uniform(0, 1, (500, 3)) * [1, 1, 0]
    fit = fit_stairway(flat, None, StairsConfig())
    assert not fit.ok and "pitch range" in fit.reason
    with pytest.raises(ValueError, match="3 points but 2 weights"):
        fit_stairway(np.zeros((3, 3)), np.ones(2), StairsConfig())


def test_steps_seen_only_in_part_give_the_full_width():
    """Each upper step is seen on one side only (image border, railing): the median of the
    per-step extents would be 40 % short; the flight's sides are the steps' extreme ends."""
    rng = np.random.default_rng(4)
    ends = SPEC.nosings()
    parts = []
    for i in range(1, SPEC.num_steps + 1):
        lo, hi = (0.0, 1.0) if i <= 2 else ((0.0, 0.6) if i % 2 else (0.4, 1.0))
        a, b = ends[i - 1]
        t = rng.uniform(lo, hi, int(1200 * (hi - lo)))
        parts.append(a + t[:, None] * (b - a) + rng.normal(0, 0.003, (len(t), 3)))
    fit = fit_stairway(np.concatenate(parts), None, StairsConfig())
    assert fit.parameters["width"] == pytest.approx(SPEC.width, abs=0.02)
    assert np.median([s.width for s in fit.steps]) < 0.7 * SPEC.width
    c, size, _ = SPEC.box()
    np.testing.assert_allclose(fit.box.center, c, atol=0.02)


def test_a_flight_seen_whole_or_with_gaps_is_plausible():
    assert flight_implausibility(fit_stairway(edge_cloud(SPEC), None, StairsConfig())) == ""
    # missing lower and middle nosings (gaps of whole steps) are still an even flight
    fit = fit_stairway(edge_cloud(SPEC, steps=[3, 4, 6, 7]), None, StairsConfig())
    assert flight_implausibility(fit) == ""
    np.testing.assert_allclose(fit.rises, 0.181, atol=0.003)
    np.testing.assert_allclose(fit.runs, 0.305, atol=0.004)


def test_two_edges_are_no_flight_and_uneven_risers_are_none_either():
    two = fit_stairway(edge_cloud(SPEC, steps=[4, 5]), None, StairsConfig())
    assert two.complete and len(two.steps) == 2   # the step dimensions are estimated ...
    assert flight_implausibility(two) == "2 supported step edges, a flight needs 3"   # ... but no flight
    assert flight_implausibility(two, min_steps=2) == ""
    # furniture: edges at 0.45, 0.75 and 0.90 m (a shelf, a desk top, what stands on it), one plane
    spec = StairSpec(0.15, 0.25, 1.0, 6)
    ends = spec.nosings()
    rng = np.random.default_rng(1)
    lines = []
    for i, z in ((1, 0.45), (3, 0.75), (4, 0.90)):
        a, b = ends[i] + [0, 0, z - ends[i][0][2]]
        t = rng.uniform(0, 1, 1200)
        lines.append(a + t[:, None] * (b - a) + rng.normal(0, 0.003, (len(t), 3)))
    fit = fit_stairway(np.concatenate(lines), None, StairsConfig())
    assert fit.complete and len(fit.steps) == 3
    assert flight_implausibility(fit).startswith("uneven risers: 0.30 m")
    assert flight_implausibility(fit, riser_tolerance=0.5) == ""


def test_a_failed_fit_is_no_flight():
    fit = fit_stairway(np.zeros((2, 3)), None, StairsConfig())
    assert not fit.ok and flight_implausibility(fit) == fit.reason
