"""Appendix A's HSV colour attributes on mask pixels, against the simulator's ground-truth rule."""

import numpy as np
import pytest

from aom_torch.attributes import colour as C
from aom_torch.core.types import Detection


def test_constants_and_names_are_the_simulators():
    from aom_torch.config import COLOUR_ATTRIBUTES
    from aom_torch.sim import attributes as S
    assert C.COLOUR_NAMES == tuple(COLOUR_ATTRIBUTES)
    assert (C.HUE_MIN_FRACTION, C.VALUE_MIN_FRACTION, C.HUE_MIN_SATURATION, C.HUE_MIN_VALUE) == (
        S.HUE_MIN_FRACTION, S.VALUE_MIN_FRACTION, S.HUE_MIN_SATURATION, S.HUE_MIN_VALUE)


@pytest.mark.parametrize("seed", range(5))
def test_hard_thresholds_of_the_fractions_equal_the_ground_truth_labels(seed):
    from aom_torch.sim.attributes import colour_attributes
    rng = np.random.default_rng(seed)
    thr = np.array([C.HUE_MIN_FRACTION] * 6 + [C.VALUE_MIN_FRACTION] * 4)
    for _ in range(100):
        px = rng.random((int(rng.integers(1, 60)), 3)) ** rng.uniform(0.3, 3.0)
        gt = colour_attributes(px)
        f = C.colour_fractions(px)
        assert {n: int(f[i] > thr[i]) for i, n in enumerate(C.COLOUR_NAMES)} == gt


def test_probabilities_are_a_half_at_the_threshold_and_monotonic():
    f = np.linspace(0, 1, 101)
    p = C.fractions_to_probabilities(np.repeat(f[:, None], 10, axis=1))
    assert np.all(np.diff(p, axis=0) >= 0)
    at = C.fractions_to_probabilities(np.array([0.25] * 6 + [0.30] * 4))
    np.testing.assert_allclose(at, 0.5)


def test_mask_pixels_decide_not_the_box_background():
    rgb = np.zeros((40, 40, 3), np.uint8)
    rgb[:] = (40, 60, 230)                     # blue background filling most of the box
    rgb[15:25, 15:25] = (240, 220, 20)          # a small yellow object
    mask = np.zeros((40, 40), bool)
    mask[15:25, 15:25] = True
    p = C.hsv_colour_probabilities(rgb, [mask, np.zeros((40, 40), bool)], boxes=[(0, 0, 40, 40), (0, 0, 40, 40)])
    names = C.COLOUR_NAMES
    assert p[0, names.index("yellow")] > 0.99 and p[0, names.index("blue")] < 0.01
    # an empty mask falls back to the box: mostly blue
    assert p[1, names.index("blue")] > 0.99


def test_the_scorer_takes_hues_from_masks_and_the_rest_from_the_model():
    from aom_torch.attributes.scorer import AttributeScorer
    from aom_torch.core.types import CameraIntrinsics, Frame
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    rgb[30:90, 40:120] = (230, 30, 30)
    frame = Frame(rgb, np.ones((120, 160), np.float32), CameraIntrinsics.kinect_default(160, 120), np.eye(4), 0.0)
    dets = [Detection("chair", (30, 20, 130, 100))]
    mask = np.zeros((120, 160), bool)
    mask[30:90, 40:120] = True
    hsv = AttributeScorer()
    learned = AttributeScorer(hue_attributes="learned")
    a, b = hsv(frame, dets, [mask]), learned(frame, dets, [mask])
    names = list(hsv.names)
    hue = [names.index(n) for n in C.COLOUR_NAMES[:6]]
    rest = [i for i in range(len(names)) if i not in hue]
    np.testing.assert_allclose(a[:, rest], b[:, rest])
    assert a[0, names.index("red")] > 0.99 and a[0, names.index("green")] < 0.01
    np.testing.assert_allclose(hsv(frame, dets)[:, hue], b[:, hue])  # without masks: the model's
