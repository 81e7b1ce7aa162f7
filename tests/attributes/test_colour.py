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


def test_hue_probabilities_reuse_the_appearance_fractions_bit_for_bit():
    """Both scorers take the hues from the mask head's appearance statistics where a mask lies in its
    box; masks reaching outside the box, and empty masks, must give what the plain function gives."""
    from aom_torch.attributes.colour import hsv_colour_probabilities, hue_probabilities
    from aom_torch.attributes.mask_features import appearance_statistics

    rng = np.random.default_rng(7)
    img = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    boxes = [[5, 5, 40, 50], [30, 10, 80, 60], [0, 0, 20, 20]]
    inside = np.zeros((60, 80), bool)
    inside[10:45, 8:35] = rng.random((35, 27)) < 0.7
    outside = np.zeros((60, 80), bool)
    outside[5:60, 20:70] = True                      # starts left of its box
    empty = np.zeros((60, 80), bool)
    masks = [inside, outside, empty]
    cut = [m.copy() for m in masks]
    for m, (x0, y0, x1, y1) in zip(cut, boxes):      # the head's statistics see the mask cut to its box
        keep = np.zeros_like(m)
        keep[y0:y1, x0:x1] = True
        m &= keep
    fractions = appearance_statistics(img.astype(np.float32) / 255.0, cut, boxes)[:, :10]
    np.testing.assert_array_equal(hue_probabilities(img, masks, boxes, fractions),
                                  hsv_colour_probabilities(img, masks, boxes))
    # the reused fractions really are used: wrong ones change the rows whose mask lies in its box
    wrong = hue_probabilities(img, masks, boxes, np.zeros_like(fractions))
    assert not np.array_equal(wrong[0], hsv_colour_probabilities(img, masks, boxes)[0])
    np.testing.assert_array_equal(wrong[1], hsv_colour_probabilities(img, masks, boxes)[1])
