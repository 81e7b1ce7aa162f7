"""Alg. 3.1 on synthetic depth (known geometry) and on the real frames of shared/data/real."""

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.core.types import CameraIntrinsics, Frame
from aom_torch.stairs.detector import (StairDetector, depth_edges, detect_stair_edges, line_jumps, snap_to_lines,
                                       INVERSE_DEPTH_SCALE)
from aom_torch.stairs.scenes import NEGATIVE_SCENES, StairSpec, camera_pose, kinect_depth, level_pose, negative_scene, robot_path

K640 = CameraIntrinsics.kinect_default()
SPEC = StairSpec(0.196, 0.254, 0.965, 6, position=(3.0, 0.0), yaw=0.0)  # as in conftest
REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
if not REAL.is_dir():
    K640 = CameraIntrinsics.kinect_default()
SPEC = StairSpec(0.196, 0.254, 0.965, 6, position=(3.0, 0.0), yaw=0.0)  # as in conftest
REAL = Path("/work/shared/data/real")


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / (ab @ ab), 0, 1)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def test_canny_runs_on_the_sobel_gradient_of_inverse_depth(cfg):
    # a wall at 2 m with a box at 1.5 m: the jump is a single closed edge, the planes have none
    d = np.full((120, 160), 2.0, np.float32)
    d[40:80, 50:110] = 1.5
    plain = dataclasses.replace(cfg.stairs, gradient_excess=0.0)
    edges, valid, inv = depth_edges(d, plain)
    assert valid.all() and inv[0, 0] == pytest.approx(INVERSE_DEPTH_SCALE / 2.0)
    inv32 = (INVERSE_DEPTH_SCALE / d).astype(np.float32)
    gx = cv2.Sobel(inv32, cv2.CV_32F, 1, 0, borderType=cv2.BORDER_REPLICATE).astype(np.int16)
    gy = cv2.Sobel(inv32, cv2.CV_32F, 0, 1, borderType=cv2.BORDER_REPLICATE).astype(np.int16)
    ref = cv2.Canny(gx, gy, plain.canny_low, plain.canny_high, L2gradient=True)
    assert np.array_equal(edges, ref)  # OpenCV Canny with our gradients, nothing else
    ys, xs = np.nonzero(edges)
    assert len(ys) > 100 and ys.min() >= 38 and ys.max() <= 81 and xs.min() >= 48 and xs.max() <= 111
    # the excess step keeps a thin jump
    with_excess, _, _ = depth_edges(d, cfg.stairs)
    assert (with_excess > 0).sum() > 0.8 * len(ys)


def test_the_excess_step_removes_a_noisy_oblique_plane_but_not_a_jump(cfg):
    rng = np.random.default_rng(0)
    u, v = np.meshgrid(np.arange(160), np.arange(120))
    inv = 0.5 + 0.006 * v  # a floor close below the camera: a steep ramp in inverse depth (48 per pixel)
    d = (1.0 / inv).astype(np.float32)
    d *= (1 + 0.004 * rng.standard_normal(d.shape)).astype(np.float32)  # sensor noise
    d[:30] = 3.5  # a far wall above, with a step down to the floor
    plain, _, _ = depth_edges(d, dataclasses.replace(cfg.stairs, gradient_excess=0.0))
    excess, _, _ = depth_edges(d, cfg.stairs)
    assert plain[40:-3].sum() / 255 > 500  # a carpet of edges on the floor
    assert excess[40:-3].sum() / 255 < 20
    assert excess[28:32].sum() / 255 > 120  # the step stays


def test_a_tilted_floor_plane_gives_no_edges(cfg):
    # a plane is linear in inverse depth: constant gradient, no Canny maxima
    u, v = np.meshgrid(np.arange(160), np.arange(120))
    inv = 0.2 + 0.004 * v + 0.001 * u  # 1/z, z from 5 m down to ~1.2 m
    edges, _, _ = depth_edges((1.0 / inv).astype(np.float32), cfg.stairs)
    assert edges[3:-3, 3:-3].sum() == 0


def test_edges_bordering_invalid_depth_are_removed(cfg):
    d = np.full((120, 160), 2.0, np.float32)
    d[40:80, 50:110] = 0.0  # a hole
    d[10:20, 10:150] = 1.2  # and a real jump
    edges, valid, _ = depth_edges(d, cfg.stairs)
    near_hole = np.zeros_like(valid)
    near_hole[40 - 3:80 + 3, 50 - 3:110 + 3] = True
    assert not edges[near_hole].any() and edges[5:25].any()
    assert not valid[40:80, 50:110].any()


def test_depth_beyond_the_range_is_far_not_missing(cfg):
    d = np.full((120, 160), 9.0, np.float32)
    d[60:, :] = 2.0
    edges, valid, inv = depth_edges(d, cfg.stairs)
    assert valid.all() and edges[55:65].any()
    assert inv[0, 0] == pytest.approx(INVERSE_DEPTH_SCALE / cfg.stairs.max_depth)


def _slow_snap(points, index, min_points=10, trim=3.0):
    """Loop version of snap_to_lines: each line on its own."""
    out, kept = [], []
    for g in np.unique(index):
        sel = np.flatnonzero(index == g)
        p = points[sel]
        keep = np.ones(len(p), bool)
        for it in range(2):
            c = p[keep].mean(0)
            u = np.linalg.svd(p[keep] - c)[2][0]
            along = (p - c) @ u
            dist = np.linalg.norm(p - c - along[:, None] * u, axis=1)
            if it == 0:
                keep = dist <= max(trim * 1.4826 * np.median(dist[keep]), 0.01)
        if keep.sum() >= min_points:
            out.append(c + along[keep, None] * u)
            kept.append(sel[keep])
    idx = np.concatenate(kept)
    order = np.argsort(idx)
    return np.concatenate(out)[order], idx[order]


@pytest.mark.parametrize("seed", range(8))
def test_snapping_to_3d_lines_matches_a_per_line_loop(seed):
    rng = np.random.default_rng(seed)
    pts, idx = [], []
    for g in range(int(rng.integers(1, 6))):
        n = int(rng.integers(5, 80))
        a, d = rng.normal(size=3), rng.normal(size=3)
        t = rng.uniform(0, 1, n)
        p = a + t[:, None] * d / np.linalg.norm(d) + rng.normal(0, 0.004, (n, 3))
        p[: n // 10] += rng.normal(0, 0.1, (n // 10, 3))  # outliers
        pts.append(p)
        idx.append(np.full(n, g))
    pts, idx = np.concatenate(pts), np.concatenate(idx)
    perm = rng.permutation(len(pts))
    pts, idx = pts[perm], idx[perm]
    got, gi = snap_to_lines(pts, idx)
    ref, ri = _slow_snap(pts, idx)
    np.testing.assert_array_equal(gi, ri)
    np.testing.assert_allclose(got, ref, atol=1e-9)


def test_occlusion_test_separates_a_depth_step_from_a_crease():
    h, w = 100, 100
    v = np.arange(h, dtype=np.float64)[:, None] * np.ones((1, w))
    step = np.where(v < 50, 1000 / 3.25, 1000 / 3.0).astype(np.float32)  # 3 m -> 3.25 m
    crease = np.where(v < 50, 300 + 4 * (v - 50), 300 + 1 * (v - 50)).astype(np.float32)
    line = np.array([[10, 49.5, 90, 49.5]])
    assert line_jumps(crease, np.array([[10, 50.0, 90, 50.0]]))[0] < 1e-6
    assert line_jumps(step, line)[0] == pytest.approx(0.25 / 3.25, rel=1e-3)
    assert line_jumps(crease, line)[0] < 0.006  # the kink sits half a pixel off this line
    assert line_jumps(np.zeros_like(step), line)[0] == 0.0


def test_the_flight_is_detected_with_points_on_its_nosings(cfg, front_view):
    T, ideal, noisy = front_view
    nosings = SPEC.nosings()
    # Kinect-like noise at 3-4.3 m: sigma 1.4-3 cm, disparity steps of 3-5 cm
    for depth, tol in ((ideal, 0.012), (noisy, 0.08)):
        det = detect_stair_edges(depth, K640, T, cfg.stairs, 40.0, keep_images=True)
        assert det.accepted, det.reason
        assert len(det.selected) >= 4 and det.edges.shape == depth.shape
        dist = np.min([_segment_distance(det.points, a, b) for a, b in nosings], axis=0)
        assert np.median(dist) < min(tol / 2, 0.025) and np.quantile(dist, 0.95) < tol
        assert det.pitch_deg == pytest.approx(SPEC.pitch_deg, abs=0.6)
        assert det.normal[2] > 0 and det.points.shape == det.points_cam.shape
        x0, y0, x1, y1 = det.box2d
        assert np.all((det.pixels[:, 0] >= x0) & (det.pixels[:, 0] < x1) & (det.pixels[:, 1] < y1))


def test_full_line_extent_is_wider_than_the_dissertations_overlap_window(cfg, scene):
    T = camera_pose([0.8, -0.9, 0.5], math.radians(20), math.radians(12))  # oblique: lines differ in length
    depth = scene.render(T, K640)
    full = detect_stair_edges(depth, K640, T, cfg.stairs, 40.0)
    window = detect_stair_edges(depth, K640, T, dataclasses.replace(cfg.stairs, extent="overlap"), 40.0)
    assert full.accepted and window.accepted

    def line_width(det):  # median over the lines of each line's extent across the flight
        return np.median([np.ptp(det.points[det.line_index == i, 1]) for i in np.unique(det.line_index)])

    assert line_width(full) == pytest.approx(SPEC.width, abs=0.04)
    assert line_width(window) < line_width(full) - 0.1
    assert window.pixels[:, 0].min() >= window.window[0] and window.pixels[:, 0].max() <= window.window[1]


def test_a_too_steep_plane_is_rejected_with_the_robot_limit(cfg, front_view):
    T, ideal, _ = front_view
    det = detect_stair_edges(ideal, K640, T, cfg.stairs, 30.0)
    assert not det.accepted and det.reason.startswith("edge plane pitch 37.") and "> 30.0 deg" in det.reason
    assert len(det.points)  # still reported, for inspection


def test_the_detector_module_matches_the_function_and_uses_the_robot_pitch(cfg, front_view):
    T, ideal, _ = front_view
    f = Frame(np.zeros((480, 640, 3), np.uint8), ideal, K640, T, 1.0, 3)
    det = StairDetector(cfg)
    assert det.max_pitch_deg == cfg.robot.max_pitch_deg
    a, b = det(f), detect_stair_edges(ideal, K640, T, cfg.stairs, cfg.robot.max_pitch_deg)
    np.testing.assert_array_equal(a.points, b.points)
    obs = det.observe(f)
    assert obs.class_name == "stairway" and obs.frame_index == 3 and len(obs.points) == len(a.points)
    f.T_world_cam = None
    assert det.observe(f) is None


def test_frames_without_valid_depth_and_bad_input(cfg):
    k = CameraIntrinsics.kinect_default(64, 48)
    for d in (np.zeros((48, 64), np.float32), np.full((48, 64), np.nan, np.float32),
              np.full((48, 64), 0.1, np.float32)):  # all nearer than min_depth
        det = detect_stair_edges(d, k, None, cfg.stairs, 40.0)
        assert not det.accepted and det.reason == "no valid depth"
    with pytest.raises(InputError, match=r"depth must be \(48, 64\)"):
        detect_stair_edges(np.zeros((10, 10), np.float32), k, None, cfg.stairs, 40.0)
    shear = np.eye(4)
    shear[0, 1] = 0.3
    with pytest.raises(InputError, match="not a rigid transform"):
        detect_stair_edges(np.ones((48, 64), np.float32), k, shear, cfg.stairs, 40.0, source="frame 7")
    with pytest.raises(InputError, match="frame 7: camera pose"):
        detect_stair_edges(np.ones((48, 64), np.float32), k, np.full((4, 4), np.nan), cfg.stairs, 40.0,
                           source="frame 7")
    with pytest.raises(InputError, match="cannot|rejected"):
        detect_stair_edges(np.zeros((48, 64), np.float32), k, None, cfg.stairs, 40.0).observation(0.0, 0)


@pytest.mark.parametrize("name", NEGATIVE_SCENES)
def test_no_stairway_in_the_negative_scenes(cfg, name):
    scene, poi = negative_scene(name)
    rng = np.random.default_rng(1)
    for T in robot_path(poi, 8, rng, start_distance=4.0, end_distance=1.2, approach_yaw=math.pi):
        det = detect_stair_edges(kinect_depth(scene, T, K640, rng), K640, T, cfg.stairs, cfg.robot.max_pitch_deg)
        assert not det.accepted, f"{name}: {len(det.selected)} lines, pitch {det.pitch_deg:.1f}"


def _real_frames():
    from aom_torch.io.depth_codecs import load_nyu_frame, load_sun_frame
    from aom_torch.io.redwood import RedwoodSequence

    frames = list(RedwoodSequence(REAL / "redwood"))
    frames.append(load_nyu_frame(REAL / "single" / "NYU_color.ppm", REAL / "single" / "NYU_depth.pgm"))
    frames.append(load_sun_frame(REAL / "single" / "SUN_color.jpg", REAL / "single" / "SUN_depth.png"))
    return frames


@pytest.mark.skipif(not (REAL / "redwood").is_dir(), reason="shared/data/real not present")
def test_no_stairway_in_any_real_frame(cfg):
    frames = _real_frames()
    assert len(frames) == 7
    for f in frames:
        # NYU and SUN frames come with an identity pose (camera axes = world axes); give them a level one
        T = f.T_world_cam if "redwood" in str(f.name) else level_pose()
        det = detect_stair_edges(f.depth, f.intrinsics, T, cfg.stairs, cfg.robot.max_pitch_deg)
        assert not det.accepted, f"{f.name}: {det.reason or 'accepted'}"
