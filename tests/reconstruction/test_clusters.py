"""Main connected component of a view: the 26-connectivity and the size rule on known clouds."""

import numpy as np

from aom_torch.reconstruction.clusters import main_component


def test_two_touching_blocks_are_one_component_and_a_far_one_is_dropped():
    g = np.stack(np.meshgrid(*[np.arange(10) * 0.01] * 3, indexing="ij"), -1).reshape(-1, 3)
    a, b = g, g + [0.1, 0.1, 0.1]          # diagonal neighbours on the 4 cm grid: 26-connected
    far = g[:100] + [2.0, 0, 0]            # 100 points: under a quarter of the 2000 above
    keep = main_component(np.concatenate([a, b, far]), 0.04, 2)
    assert keep[:2000].all() and not keep[2000:].any()
    assert main_component(np.zeros((0, 3))).shape == (0,)
    assert main_component(np.array([[0.0, 0, 0]]), 0.04, 2).all()   # too sparse to judge: all kept
