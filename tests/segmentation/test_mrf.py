"""The chapter-2 segmenter: frame API, Segmenter protocol, fallbacks on bad input, baselines."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from aom_torch.config import SegmentationConfig
from aom_torch.core.errors import InputError, ModelFileError
from aom_torch.core.geometry import transform_points
from aom_torch.core.types import Detection, Frame
from aom_torch.segmentation.baselines import BoxSegmenter, GrabCutSegmenter, WholeBoxSegmenter
from aom_torch.segmentation.mrf import MRFSegmenter, Segmentation, segment_frame
from aom_torch.segmentation.osh import ObjectScaleHistograms


def _f1(mask, truth):
    tp = (mask & truth).sum()
    return 2 * tp / max(mask.sum() + truth.sum(), 1)


@pytest.mark.parametrize("method", ["hcs", "hc", "hs", "gcs", "hcsn"])
def test_every_variant_finds_the_object_of_a_simple_scene(method, scene_maker, tiny_osh):
    rng = np.random.default_rng(10)
    seg = MRFSegmenter(tiny_osh, method=method)
    f1 = [_f1(seg.segment_frame(s.frame, [Detection("chair", s.box)])[0].mask, s.object_mask)
          for s in (scene_maker(rng) for _ in range(4))]
    assert np.mean(f1) > 0.8


def test_hcs_cuts_out_an_occluder_that_the_whole_box_keeps(scene_maker, tiny_osh):
    rng = np.random.default_rng(11)
    s = scene_maker(rng, occluder=True)
    det = Detection("chair", s.box)
    hcs = MRFSegmenter(tiny_osh).segment_frame(s.frame, [det])[0].mask
    box = WholeBoxSegmenter().segment(s.frame, [det])[0]
    assert _f1(hcs, s.object_mask) > _f1(box, s.object_mask) + 0.2


def test_one_call_segments_every_detection_like_one_call_each(scene_maker, tiny_osh):
    rng = np.random.default_rng(12)
    s = scene_maker(rng)
    dets = [Detection("chair", s.box), Detection("chair", (5, 5, 40, 30)), Detection("chair", (100, 60, 160, 120))]
    seg = MRFSegmenter(tiny_osh)
    together = seg.segment_frame(s.frame, dets)
    assert len(together) == 3 and all(isinstance(r, Segmentation) for r in together)
    for d, r in zip(dets, together):
        alone = seg.segment_frame(s.frame, [d])[0]
        np.testing.assert_array_equal(r.mask, alone.mask)
    masks = seg.segment(s.frame, dets)  # the Segmenter protocol
    assert all(m.shape == (s.frame.height, s.frame.width) and m.dtype == bool for m in masks)
    for m, r in zip(masks, together):
        np.testing.assert_array_equal(m, r.mask)
    bare = seg.segment_frame(s.frame, dets, points=False)      # what segment() builds on: no back-projection
    assert all(len(r.points_cam) == 0 and len(r.pixel_indices) == 0 for r in bare)
    assert sum(len(r.points_cam) for r in together) > 0
    assert seg.per_detection


def test_a_frame_segmented_in_parts_in_a_pool_gives_the_masks_of_one_call(scene_maker, tiny_osh):
    """The frame loop's split of a frame's cuts over its worker pool (largest boxes first, each to
    the lighter part): the same masks in the detections' order."""
    from concurrent.futures import ThreadPoolExecutor

    from aom_torch.mapping.pipeline import _JoinedMasks, _submit_segmentation

    rng = np.random.default_rng(13)
    s = scene_maker(rng)
    dets = [Detection("chair", (5, 5, 40, 30)), Detection("chair", s.box), Detection("chair", (100, 60, 160, 120)),
            Detection("chair", (20, 70, 50, 110))]
    seg = MRFSegmenter(tiny_osh)
    one = seg.segment(s.frame, dets)
    with ThreadPoolExecutor(2) as pool:
        joined = _submit_segmentation(pool, seg, s.frame, dets, 2)
        assert isinstance(joined, _JoinedMasks) and len(joined.futures) == 2
        assert sorted(i for g in joined.groups for i in g) == [0, 1, 2, 3]
        areas = [(d.box[2] - d.box[0]) * (d.box[3] - d.box[1]) for d in dets]
        assert int(np.argmax(areas)) in joined.groups[0]                 # the largest box opens a part
        parts = joined.result()
        whole = _submit_segmentation(pool, seg, s.frame, dets, 1).result()
    assert len(parts) == len(dets)
    for a, b, c in zip(parts, one, whole):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(c, b)


def test_points_equal_the_core_backprojection_of_the_mask(scene_maker, tiny_osh):
    from aom_torch.core.geometry import backproject

    s = scene_maker(np.random.default_rng(14))
    for r in MRFSegmenter(tiny_osh).segment_frame(s.frame, [Detection("chair", s.box), Detection("chair", (0, 0, 50, 40))]):
        pts, idx = backproject(s.frame.depth, s.frame.intrinsics.K, r.mask)
        np.testing.assert_array_equal(r.pixel_indices, idx)
        np.testing.assert_allclose(r.points_cam, pts, rtol=0, atol=1e-12)


def test_points_are_the_mask_pixels_with_depth_in_camera_and_world_frames(scene_maker, tiny_osh):
    s = scene_maker(np.random.default_rng(13))
    pose = np.eye(4)
    pose[:3, 3] = [1.0, 2.0, 0.5]
    pose[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
    frame = Frame(s.frame.rgb, s.frame.depth, s.frame.intrinsics, pose, 0.0)
    r = MRFSegmenter(tiny_osh).segment_frame(frame, [Detection("chair", s.box)])[0]
    assert len(r.points_cam) == int((r.mask & (frame.depth > 0)).sum())
    np.testing.assert_allclose(r.points_cam[:, 2], frame.depth.reshape(-1)[r.pixel_indices], rtol=1e-6)
    np.testing.assert_allclose(r.points_world, transform_points(pose, r.points_cam))
    frame.T_world_cam = None
    assert MRFSegmenter(tiny_osh).segment_frame(frame, [Detection("chair", s.box)])[0].points_world is None


def test_a_box_partly_outside_the_image_is_clamped(scene_maker, tiny_osh):
    s = scene_maker(np.random.default_rng(14))
    r = MRFSegmenter(tiny_osh).segment_frame(s.frame, [Detection("chair", (-30, -20, 60, 50))])[0]
    assert r.box == (0, 0, 60, 50) and r.status == "ok"
    assert not r.mask[50:].any() and not r.mask[:, 60:].any()


@pytest.mark.parametrize("box", [(10, 10, 11, 40), (10, 10, 40, 11), (500, 10, 600, 40)])
def test_a_box_under_two_pixels_or_outside_gives_an_empty_mask_or_a_clear_error(box, scene_maker, tiny_osh):
    s = scene_maker(np.random.default_rng(15))
    r = MRFSegmenter(tiny_osh).segment_frame(s.frame, [Detection("chair", box), Detection("chair", s.box)])
    assert r[0].status == "too_small" and not r[0].mask.any() and len(r[0].points_cam) == 0
    assert r[1].status == "ok" and r[1].mask.any()
    with pytest.raises(InputError, match=r"(need at least 2x2|empty after clamping)"):
        MRFSegmenter(tiny_osh, strict=True).segment_frame(s.frame, [Detection("chair", box)])


@pytest.mark.parametrize("method", ["hcs", "hcsn", "gcs"])
def test_a_box_without_any_depth_is_segmented_from_the_box_prior_and_colour(method, scene_maker, tiny_osh):
    s = scene_maker(np.random.default_rng(16))
    depth = s.frame.depth.copy()
    x0, y0, x1, y1 = s.box
    depth[y0:y1, x0:x1] = 0.0
    frame = Frame(s.frame.rgb, depth, s.frame.intrinsics, np.eye(4), 0.0)
    r = MRFSegmenter(tiny_osh, method=method).segment_frame(frame, [Detection("chair", s.box)])[0]
    assert r.status == "no_depth" and len(r.points_cam) == 0
    assert _f1(r.mask, s.object_mask) > 0.5


def test_a_class_without_osh_falls_back_to_the_gaussian_prior_with_a_warning(scene_maker, tiny_osh):
    s = scene_maker(np.random.default_rng(17))
    with pytest.warns(UserWarning, match=r"no Object Scale Histogram for class 'sofa'"):
        r = MRFSegmenter(tiny_osh).segment_frame(s.frame, [Detection("sofa", s.box)])[0]
    assert r.status == "no_osh" and r.mask.any()
    gcs = MRFSegmenter(tiny_osh, method="gcs").segment_frame(s.frame, [Detection("sofa", s.box)])[0]
    np.testing.assert_array_equal(r.mask, gcs.mask)


def test_a_class_without_osh_is_an_error_when_configured(scene_maker, tiny_osh):
    s = scene_maker(np.random.default_rng(18))
    seg = MRFSegmenter(tiny_osh, SegmentationConfig(missing_osh="error"))
    with pytest.raises(ModelFileError, match=r"no histograms for class 'sofa' \(it has: chair\)"):
        seg.segment_frame(s.frame, [Detection("sofa", s.box)])


def test_a_missing_model_file_named_by_the_user_is_an_error(tmp_path):
    with pytest.raises(ModelFileError, match=r"osh.npz: OSH model file is missing"):
        MRFSegmenter(tmp_path / "osh.npz")


def test_an_empty_model_segments_with_the_gaussian_prior(scene_maker):
    s = scene_maker(np.random.default_rng(19))
    empty = ObjectScaleHistograms((), np.zeros((0, 2, 4, 4, 4)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no per-class warning for a model without classes
        r = segment_frame(s.frame, [Detection("chair", s.box)], osh=empty)[0]
    assert r.status == "no_osh" and _f1(r.mask, s.object_mask) > 0.5


def test_baselines_share_the_protocol_and_grabcut_handles_tiny_and_edge_boxes(scene_maker):
    s = scene_maker(np.random.default_rng(20))
    dets = [Detection("chair", s.box), Detection("chair", (0, 0, 2, 2)),
            Detection("chair", (0, 0, s.frame.width, s.frame.height))]
    for seg in (GrabCutSegmenter(), WholeBoxSegmenter(), BoxSegmenter()):
        masks = seg.segment(s.frame, dets)
        assert len(masks) == 3 and all(m.shape == s.frame.depth.shape for m in masks)
    gc = GrabCutSegmenter().segment(s.frame, dets[:1])[0]
    assert _f1(gc, s.object_mask) > 0.8
