"""The traced box stage (attributes.trace_box_stage) against the eager one."""

import numpy as np
import torch

from aom_torch.attributes.pooling import box_stage
from aom_torch.attributes.testing import random_image, random_model
from aom_torch.attributes.traced import TracedBoxStage, traced_box_stage


def _assert_same_stage(a, b):
    for x, y in zip(a.codes, b.codes):
        assert torch.equal(x, y)
    assert torch.equal(a.samples.pixel_xy, b.samples.pixel_xy)
    assert torch.equal(a.samples.hog_xy, b.samples.hog_xy)
    np.testing.assert_allclose(a.box.numpy(), b.box.numpy(), atol=1e-6, rtol=0)
    assert torch.equal(a.boxes, b.boxes) and torch.equal(a.rgb, b.rgb)


def test_traced_box_stage_equals_the_eager_one_for_other_sizes_and_box_counts():
    m = random_model()
    traced = TracedBoxStage(m)
    for (h, w), boxes in (((120, 160), [[10, 12, 70, 80], [40.5, 20.2, 150, 110], [0, 0, 160, 120]]),
                          ((120, 160), [[30, 30, 60, 100]]),                       # the same trace, 1 box
                          ((96, 136), [[5, 5, 90, 60], [50, 20, 136, 96]])):      # a second trace
        img = random_image(h, w, seed=h + len(boxes))
        _assert_same_stage(traced(img, boxes), box_stage(m.features, img, boxes))
    assert sorted(traced._traces) == [(96, 136), (120, 160)]


def test_traced_box_stage_leaves_what_it_cannot_take_to_the_eager_one():
    m = random_model()
    traced = TracedBoxStage(m)
    img = random_image(64, 80)
    assert traced(img.astype(np.float32) / 255.0, [[0, 0, 40, 40]]) is None     # not uint8
    assert traced(img[:12, :12], [[0, 0, 10, 10]]) is None                       # smaller than one HOG block
    assert traced(img, np.zeros((0, 4))) is None                                 # no boxes
    assert traced._traces == {}
    assert traced_box_stage(m) is not None


def test_the_scorer_gives_the_same_probabilities_with_the_traced_stage(monkeypatch):
    from aom_torch.attributes.scorer import AttributeScorer
    from aom_torch.features import _fast

    monkeypatch.setattr(_fast, "AVAILABLE", False)          # the trace is used without numba only
    from aom_torch.core.types import CameraIntrinsics, Detection, Frame

    img = random_image(120, 160, seed=5)
    depth = np.full((120, 160), 2.0, np.float32)
    frame = Frame(rgb=img, depth=depth, intrinsics=CameraIntrinsics(100.0, 100.0, 80.0, 60.0, 160, 120),
                  timestamp=0.0, T_world_cam=np.eye(4))
    dets = [Detection("chair", (10, 10, 90, 100), 0.9), Detection("bottle", (100, 20, 130, 90), 0.8)]
    masks = [np.zeros((120, 160), bool) for _ in dets]
    masks[0][20:90, 20:80] = True
    masks[1][30:80, 105:125] = True
    eager = AttributeScorer(trace_box_stage=False)
    traced = AttributeScorer(trace_box_stage=True)
    assert traced._traced is not None and eager._traced is None
    st = traced.prepare(frame, dets)
    assert st.samples.lab is None                     # the traced stage's samples (centres only)
    np.testing.assert_allclose(traced.finish(st, frame, dets, masks), eager(frame, dets, masks), atol=1e-6, rtol=0)


def test_the_compiled_kernels_replace_the_trace(monkeypatch):
    from aom_torch.attributes.scorer import AttributeScorer
    from aom_torch.features import _fast

    monkeypatch.setattr(_fast, "AVAILABLE", True)
    assert AttributeScorer(trace_box_stage=True)._traced is None
