"""Per-view cleaning of lift_observation on analytic scenes: plates at known depths seen by a
horizontal camera 0.6 m above the floor, with leaky masks that cover the neighbours too."""

import numpy as np

from aom_torch.config import Config
from aom_torch.core.types import CameraIntrinsics, Detection, Frame
from aom_torch.mapping.pipeline import lift_observation

H, W, F, CX, CY, HEIGHT = 480, 640, 525.0, 319.5, 239.5, 0.6
# camera x right, y down, z forward -> world x forward, y left, z up; camera 0.6 m above the floor
T = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, HEIGHT], [0, 0, 0, 1]], dtype=float)


def _scene(plates):
    """Depth of the floor (z = 0) with fronto-parallel plates ``(x0, x1, v0, z)`` standing on it:
    columns x0..x1, from row v0 down to the floor line at depth z."""
    v = np.arange(H, dtype=float)[:, None] * np.ones((1, W))
    floor = np.where(v > CY + 1, F * HEIGHT / np.maximum(v - CY, 1e-9), 0.0)
    depth = np.where((floor > 0.5) & (floor < 4.5), floor, 0.0)
    for x0, x1, v0, z in sorted(plates, key=lambda p: -p[3]):      # far first, near ones overwrite
        v1 = int(CY + F * HEIGHT / z)                              # the plate's foot on the floor
        depth[v0:v1, x0:x1] = z
    return depth.astype(np.float32)


def _frame(depth):
    k = CameraIntrinsics(F, F, CX, CY, W, H)
    return Frame(np.zeros((H, W, 3), np.uint8), depth, k, T, 0.0)


def _box_mask(box):
    m = np.zeros((H, W), bool)
    m[box[1]:box[3], box[0]:box[2]] = True
    return m


def _lateral(points):
    """World y of the points as image columns at their depth (x forward = depth)."""
    return CX - points[:, 1] * F / points[:, 0]


def test_object_behind_and_floor_joined_by_the_mask_are_dropped():
    # the chair: a plate at 2.0 m, columns 200-300; 0.3 m behind it and beside it a second one
    # (columns 300-460, beyond the box); the floor joins both feet in 3D without a gap
    depth = _scene([(200, 300, 150, 2.0), (300, 460, 100, 2.3)])
    box = (190, 140, 350, 420)
    obs = lift_observation(_frame(depth), Detection("chair", box), _box_mask(box), 10, cfg=Config())
    assert obs is not None
    assert np.allclose(obs.points[:, 0], 2.0, atol=0.01)            # no point of the plate behind
    assert obs.points[:, 2].min() > 0.02                               # nor of the floor
    u = _lateral(obs.points)
    assert u.min() > 199 and u.max() < 301
    size = obs.box.size if obs.box is not None else obs.points.max(0) - obs.points.min(0)
    assert size[1] < 100 * 2.0 / F + 0.02                               # the plate's width, 0.38 m


def test_occluder_is_left_to_its_own_detection():
    # a chair at 2.8 m half hidden behind another one at 1.7 m whose surface fills most of its box
    depth = _scene([(250, 380, 110, 2.8), (220, 360, 100, 1.7)])
    far_box, near_box = (245, 105, 385, 330), (215, 95, 365, 480)
    near_mask = _box_mask(near_box) & (np.abs(depth - 1.7) < 0.01)
    far_mask = _box_mask(far_box)                                    # leaky: mostly the near chair
    frame = _frame(depth)
    obs = lift_observation(frame, Detection("chair", far_box), far_mask, 10, cfg=Config(), others=[near_mask])
    assert obs is not None
    assert np.allclose(obs.points[:, 0], 2.8, atol=0.01)
    near = lift_observation(frame, Detection("chair", near_box), near_mask, 10, cfg=Config(), others=[far_mask])
    assert near is not None and np.allclose(near.points[:, 0], 1.7, atol=0.01)


def test_a_thin_strip_along_the_image_border_is_not_lifted():
    # a chair mostly outside the image: 20 of its columns at the right border, in front of a wall
    # at 2.6 m; the same plate inside the image, and a wide part at the border, are lifted
    from aom_torch.config import config_from_dict
    from aom_torch.mapping.pipeline import border_strip

    depth = _scene([(0, W, 0, 2.6), (W - 20, W, 150, 2.0), (300, 320, 150, 2.0), (0, 120, 150, 2.0)])
    frame, cfg = _frame(depth), Config()
    strip, inside, wide = (W - 24, 140, W, 420), (296, 140, 324, 420), (0, 140, 124, 420)
    assert border_strip(strip, W, H, cfg.mapping.view_border_strip)
    assert lift_observation(frame, Detection("chair", strip), _box_mask(strip), 10, cfg=cfg) is None
    for box in (inside, wide):
        obs = lift_observation(frame, Detection("chair", box), _box_mask(box), 10, cfg=cfg)
        assert obs is not None and np.allclose(obs.points[:, 0], 2.0, atol=0.01)
    off = config_from_dict({"mapping": {"view_border_strip": 0.0}})
    obs = lift_observation(frame, Detection("chair", strip), _box_mask(strip), 10, cfg=off)
    assert obs is not None and np.allclose(obs.points[:, 0], 2.0, atol=0.01)
    # without a cfg (no cleaning) nothing is dropped either
    assert lift_observation(frame, Detection("chair", strip), _box_mask(strip), 10) is not None


def test_min_points_is_per_640x480_pixels_and_scales_with_the_frame():
    from aom_torch.mapping.pipeline import scaled_min_points

    assert scaled_min_points(50, 640, 480) == 50
    assert scaled_min_points(50, 320, 240) == 12           # a quarter of the pixels (12.5, rounded)
    assert scaled_min_points(50, 1280, 960) == 200
    assert scaled_min_points(50, 64, 48) == 1              # never below one point
    assert scaled_min_points(0, 640, 480) == 1


def test_the_wall_seen_through_a_glass_bottle_is_not_lifted_unless_rule_5_is_off():
    import dataclasses

    # a wall 3.0 m away filling the image; a glass bottle's box (12 x 36 px) has no depth but
    # where the wall shows through its upper third, and the 4 x 4 px label 0.5 m in front of it
    depth = np.full((H, W), 3.0, np.float32)
    box = (300, 200, 312, 236)
    depth[212:236, 300:312] = 0.0
    depth[218:222, 304:308] = 2.5
    frame, det, mask = _frame(depth), Detection("bottle", box), _box_mask(box)
    cfg = Config()
    assert cfg.mapping.view_through_spill > 0
    # on: the wall is dropped, and the label's 16 points are too few for a view
    assert lift_observation(frame, det, mask, 20, cfg=cfg) is None
    # off: the wall's 144 pixels are lifted as the bottle
    off = dataclasses.replace(cfg, mapping=dataclasses.replace(cfg.mapping, view_through_spill=0.0))
    obs = lift_observation(frame, det, mask, 20, cfg=off)
    assert obs is not None and np.allclose(obs.points[:, 0], 3.0, atol=0.01)


def test_the_views_of_a_frames_detections_share_its_sampled_depth():
    """With the occlusion vote on (the default) each view keeps the frame's depth every 4th pixel;
    the frame loop computes it once (frame_view_depth) and the lifts of its detections share it.
    Without it, a lift samples the same depth itself; with the vote off, views keep none."""
    import dataclasses

    from aom_torch.mapping.pipeline import frame_view_depth

    depth = _scene([(200, 300, 150, 2.0), (360, 460, 150, 2.5)])
    frame, cfg = _frame(depth), Config()
    shared = frame_view_depth(frame, cfg)
    boxes = [(190, 140, 310, 420), (350, 140, 470, 420)]
    obs = [lift_observation(frame, Detection("chair", b), _box_mask(b), 10, cfg=cfg, seen_depth=shared) for b in boxes]
    assert all(o is not None and o.view.depth is shared for o in obs)
    own = lift_observation(frame, Detection("chair", boxes[0]), _box_mask(boxes[0]), 10, cfg=cfg)
    assert own.view.depth is not shared and np.array_equal(own.view.depth.depth, shared.depth)
    assert shared.depth.shape == (120, 160) and float(shared.depth[60, 62]) == 2.0   # pixel (240, 248)
    off = dataclasses.replace(cfg, mapping=dataclasses.replace(cfg.mapping, view_consistency_occlusion=0.0))
    assert frame_view_depth(frame, off) is None
    assert lift_observation(frame, Detection("chair", boxes[0]), _box_mask(boxes[0]), 10, cfg=off).view.depth is None
