import numpy as np
import pytest

from aom_torch.attributes.oad import ObjectAttributeDescriptor as OAD
from aom_torch.core.errors import InputError


def test_update_is_the_cumulative_moving_average_of_eq_4_8():
    rng = np.random.default_rng(0)
    obs = rng.uniform(size=(25, 4))
    d = OAD(("a", "b", "c", "d"))
    for o in obs:
        d.update(o)
    np.testing.assert_allclose(d.values, obs.mean(axis=0))
    assert d.count == 25


def test_merge_of_eq_4_9_equals_the_mean_over_both_observation_sets():
    rng = np.random.default_rng(1)
    g, h = rng.uniform(size=(7, 3)), rng.uniform(size=(12, 3))
    a, b = OAD(("x", "y", "z")), OAD(("x", "y", "z"))
    a.update_batch(g)
    b.update_batch(h)
    a.merge(b)
    np.testing.assert_allclose(a.values, np.concatenate([g, h]).mean(axis=0))
    assert a.count == 19


def test_bad_probabilities_and_mismatched_names_are_rejected():
    d = OAD(("x", "y"))
    with pytest.raises(InputError, match="has 3 attribute probabilities"):
        d.update([0.1, 0.2, 0.3])
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        d.update([0.1, 1.5])
    with pytest.raises(InputError, match="different attribute lists"):
        d.merge(OAD(("x", "z")))


def test_top_lists_the_most_probable_attributes_first():
    d = OAD(("wood", "metal", "shiny"), np.array([0.2, 0.9, 0.5]), 3)
    assert [n for n, _ in d.top(2)] == ["metal", "shiny"]
