import numpy as np
import pytest

from aom_torch.core.classes import canonical_class
from aom_torch.core.errors import InputError
from aom_torch.core.types import CameraIntrinsics, Frame, clamp_box, make_detection


def test_box_is_floored_ceiled_and_clamped_to_the_image():
    assert clamp_box([-3.2, 1.7, 10.2, 500.0], 640, 480) == (0, 1, 11, 480)


@pytest.mark.parametrize("box", [[700, 10, 800, 20], [10, 10, 10, 20], [5, 5, 2, 9]])
def test_box_outside_the_image_or_empty_is_rejected_with_its_line(box):
    with pytest.raises(InputError, match=r"dets.jsonl:7: box .* empty"):
        clamp_box(box, 640, 480, source="dets.jsonl", line=7)


def test_nan_box_is_rejected():
    with pytest.raises(InputError, match="finite"):
        clamp_box([0, 0, float("nan"), 3], 10, 10)


def test_unknown_class_is_rejected_and_coco_aliases_are_accepted():
    assert canonical_class("dining table") == "diningtable"
    assert canonical_class("TV") == "tvmonitor"
    with pytest.raises(InputError, match=r"x.jsonl:3: unknown class 'giraffe'"):
        make_detection("giraffe", [0, 0, 5, 5], 0.5, 10, 10, source="x.jsonl", line=3)


def test_score_outside_unit_interval_is_rejected():
    with pytest.raises(InputError, match="score"):
        make_detection("chair", [0, 0, 5, 5], 1.5, 10, 10)


def test_frame_turns_nan_and_negative_depth_into_invalid_zero():
    d = np.array([[1.0, np.nan], [-2.0, np.inf]], dtype=np.float32)
    f = Frame(np.zeros((2, 2, 3), np.uint8), d, CameraIntrinsics(1, 1, 1, 1, 2, 2), np.eye(4), 0.0)
    np.testing.assert_array_equal(f.depth, [[1, 0], [0, 0]])


def test_frame_with_mismatched_image_sizes_names_both_sizes():
    with pytest.raises(InputError, match="rgb is 3x2 but depth is 2x2"):
        Frame(np.zeros((2, 3, 3), np.uint8), np.zeros((2, 2), np.float32), CameraIntrinsics(1, 1, 1, 1, 3, 2), None, 0.0)


def test_frame_tensors_have_the_design_layout():
    rgb = np.full((4, 5, 3), 255, np.uint8)
    f = Frame(rgb, np.ones((4, 5), np.float32), CameraIntrinsics(1, 1, 1, 1, 5, 4), None, 0.0)
    t_rgb, t_d = f.to_tensors()
    assert tuple(t_rgb.shape) == (1, 3, 4, 5) and float(t_rgb.max()) == 1.0
    assert tuple(t_d.shape) == (1, 1, 4, 5)


def test_kinect_default_scales_to_half_resolution():
    k = CameraIntrinsics.kinect_default(320, 240)
    assert (k.fx, k.cx, k.cy) == (262.5, 159.5, 119.5)
