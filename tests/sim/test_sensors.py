"""Colour sensor model and synthetic detections."""

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.sim.groundtruth import DetectionConfig, ObjectView, synth_detections
from aom_torch.sim.sensor import RgbSensorConfig, motion_kernel, rgb_sensor, tone_map


def test_rgb_sensor_keeps_colours_and_adds_noise():
    lin = np.zeros((60, 80, 3), np.float32)
    lin[:, :40] = (0.6, 0.05, 0.05)
    lin[:, 40:] = (0.05, 0.05, 0.6)
    out = rgb_sensor(lin, np.random.default_rng(0))
    assert out.shape == (60, 80, 3) and out.dtype == np.uint8
    left, right = out[10:50, 5:30].reshape(-1, 3).mean(0), out[10:50, 50:75].reshape(-1, 3).mean(0)
    assert left[0] > 2 * left[2] and right[2] > 2 * right[0]  # the Bayer pattern is decoded the right way round
    assert out[10:50, 5:30, 0].std() > 0.5  # sensor noise
    clean = rgb_sensor(lin, np.random.default_rng(0), RgbSensorConfig(enabled=False))
    assert clean[10:50, 5:30, 0].std() == 0


def test_same_generator_same_frame():
    lin = np.random.default_rng(1).random((40, 50, 3)).astype(np.float32)
    a = rgb_sensor(lin, np.random.default_rng(5), t=0.3)
    b = rgb_sensor(lin, np.random.default_rng(5), t=0.3)
    assert np.array_equal(a, b)


def test_tone_curve_is_monotonic_and_bounded():
    x = np.linspace(0, 20, 1000, dtype=np.float32)
    y = tone_map(x)
    assert (np.diff(y) >= 0).all() and y[0] == 0 and y[-1] <= 1.0


def test_motion_blur_kernel_follows_the_image_motion():
    assert motion_kernel(0.3, 0.2) is None
    k = motion_kernel(8.0, 0.0)
    assert k.sum() == pytest.approx(1.0) and (k.sum(axis=0) > 0).sum() >= 8 and (k.sum(axis=1) > 0).sum() == 1


def _views(n=200):
    return [ObjectView(i, "chair", [100, 100, 200, 220], 9000, 1.0, 1.0) for i in range(n)]


def test_detections_jitter_miss_and_invent_at_the_configured_rates():
    cfg = DetectionConfig(miss_rate=0.2, box_jitter=0.05, false_positive_rate=0.0)
    dets = synth_detections(_views(), 640, 480, np.random.default_rng(0), cfg)
    assert 0.7 < len(dets) / 200 < 0.9
    err = np.array([np.array(d["box"]) - [100, 100, 200, 220] for d in dets])
    assert err[:, 0].std() == pytest.approx(5.0, rel=0.3) and err[:, 1].std() == pytest.approx(6.0, rel=0.3)
    assert all(d["object"] is not None and 0 < d["score"] < 1 for d in dets)
    fp = [synth_detections([], 640, 480, np.random.default_rng(s), DetectionConfig(false_positive_rate=2.0))
          for s in range(50)]
    n_fp = sum(len(f) for f in fp) / 50
    assert 1.3 < n_fp < 2.7 and all(d["object"] is None for f in fp for d in f)


def test_hidden_small_and_parametric_objects_are_not_detected():
    views = [ObjectView(0, "chair", [10, 10, 60, 80], 2000, 0.1, 1.0),
             ObjectView(1, "bottle", [10, 10, 14, 16], 20, 1.0, 1.0),
             ObjectView(2, "stairway", [0, 0, 300, 300], 50000, 1.0, 1.0)]
    cfg = DetectionConfig(miss_rate=0.0, false_positive_rate=0.0)
    assert synth_detections(views, 640, 480, np.random.default_rng(0), cfg) == []


def test_bad_detection_settings_name_the_key():
    with pytest.raises(InputError, match="miss_rate"):
        DetectionConfig(miss_rate=1.5)
