"""Open3D RGB-D odometry as a pose source, and the absolute trajectory error (TUM's evaluate_ate).

References: trajectory errors worked out by hand, SciPy's Kabsch solver
(``Rotation.align_vectors``) for the rigid alignment, and the simulator's ground-truth poses.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.core.geometry import invert_rigid
from aom_torch.io.odometry import (OdometryConfig, OdometryPoses, RgbdOdometry, absolute_trajectory_error,
                                   align_rigid, write_tum_trajectory)
from aom_torch.io.tum import read_groundtruth


def _rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


# ---------------------------------------------------------------------- ATE by hand

def test_ate_of_a_segment_of_other_length_and_direction_is_half_the_length_difference():
    # ground truth 0 -> (2, 0, 0); estimate 0 -> (0, 3, 0). The best rigid fit centres both
    # (at (1, 0, 0)) and turns the estimate onto the x axis: its ends at +-1.5 against +-1,
    # so both errors are 0.5 and the RMSE is 0.5.
    gt = np.array([[0.0, 0, 0], [2, 0, 0]])
    est = np.array([[0.0, 0, 0], [0, 3, 0]])
    res = absolute_trajectory_error(est, gt)
    assert res.rmse == pytest.approx(0.5, abs=1e-12)
    assert res.errors == pytest.approx([0.5, 0.5], abs=1e-12)
    assert res.rotation @ np.array([0, 1.0, 0]) == pytest.approx([1, 0, 0], abs=1e-12) or \
        res.rotation @ np.array([0, 1.0, 0]) == pytest.approx([-1, 0, 0], abs=1e-12)


def test_ate_of_a_square_pushed_outwards_is_the_push():
    # every corner 0.1 further from the centre: by symmetry the fit is the identity and each
    # error is 0.1; the mean, median and max are 0.1 too
    gt = np.array([[1.0, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]])
    res = absolute_trajectory_error(gt * 1.1, gt)
    assert (res.rmse, res.mean, res.median, res.max) == pytest.approx((0.1, 0.1, 0.1, 0.1), abs=1e-12)
    assert res.rotation == pytest.approx(np.eye(3), abs=1e-12)


def test_ate_is_zero_for_a_rigidly_moved_trajectory_and_undoes_the_motion():
    rng = np.random.default_rng(0)
    gt = rng.normal(size=(30, 3))
    r, t = _rot_z(70.0) @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]]), np.array([3.0, -1, 2])
    est = (gt - t) @ r  # est = R^T (gt - t): gt = R est + t
    res = absolute_trajectory_error(est, gt)
    assert res.rmse < 1e-12
    assert res.rotation == pytest.approx(r, abs=1e-10) and res.translation == pytest.approx(t, abs=1e-10)
    poses = np.tile(np.eye(4), (30, 1, 1))
    poses[:, :3, 3] = est
    assert absolute_trajectory_error(poses, gt).rmse < 1e-12  # (N, 4, 4) poses take their positions


def test_rigid_alignment_agrees_with_scipy_kabsch_on_noisy_points():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    for _ in range(20):
        n = int(rng.integers(3, 40))
        src = rng.normal(size=(n, 3))
        true = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        dst = src @ true.T + rng.normal(size=3) + rng.normal(scale=0.05, size=(n, 3))
        r, t = align_rigid(src, dst)
        ref, _ = Rotation.align_vectors(dst - dst.mean(0), src - src.mean(0))
        assert r == pytest.approx(ref.as_matrix(), abs=1e-8)
        assert t == pytest.approx(dst.mean(0) - r @ src.mean(0), abs=1e-10)
        assert np.linalg.det(r) == pytest.approx(1.0)


def test_rigid_alignment_never_returns_a_reflection():
    src = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0]])
    dst = src * np.array([1, 1, -1.0])  # a mirror image: the best rotation, not the reflection
    r, _ = align_rigid(src, dst)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_ate_rejects_inputs_of_the_wrong_shape():
    with pytest.raises(InputError, match=r"estimate must be \(N, 3\) positions or \(N, 4, 4\) poses"):
        absolute_trajectory_error(np.zeros((4, 2)), np.zeros((4, 3)))
    with pytest.raises(InputError, match="same shape"):
        absolute_trajectory_error(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(InputError, match="not finite"):
        absolute_trajectory_error(np.full((2, 3), np.nan), np.zeros((2, 3)))


# ---------------------------------------------------------------------- odometry on simulated frames

@pytest.fixture(scope="module")
def office():
    """12 frames of the simulated office at 160x120 (ground-truth poses and the camera)."""
    from aom_torch.sim import Simulator

    sim = Simulator("office", seed=1, width=160, height=120, num_frames=12)
    frames = [sim.frame(i) for i in range(len(sim))]
    return frames, sim.K


def test_odometry_follows_the_simulated_camera_within_a_centimetre(office):
    frames, k = office
    odo = RgbdOdometry(k)
    poses = [odo.track(f.rgb, f.depth).pose for f in frames]
    gt = np.array([invert_rigid(frames[0].T_world_cam) @ f.T_world_cam for f in frames])
    assert odo.failures == 0 and odo.frames == len(frames)
    assert poses[0] == pytest.approx(np.eye(4))  # the world is the first camera's frame
    travelled = np.linalg.norm(gt[-1, :3, 3])
    assert travelled > 0.2  # the camera really moves
    err = np.linalg.norm(np.array(poses)[:, :3, 3] - gt[:, :3, 3], axis=1)
    assert err.max() < 0.01, err
    assert absolute_trajectory_error(np.array(poses), gt).rmse < 0.005
    for p in poses:  # chained poses stay rigid
        assert p[:3, :3].T @ p[:3, :3] == pytest.approx(np.eye(3), abs=1e-9)


def test_odometry_with_an_initial_pose_gives_world_poses(office):
    frames, k = office
    odo = RgbdOdometry(k, initial_pose=frames[0].T_world_cam)
    poses = [odo.track(f.rgb, f.depth).pose for f in frames[:4]]
    for p, f in zip(poses, frames[:4]):
        assert np.linalg.norm(p[:3, 3] - f.T_world_cam[:3, 3]) < 0.01


def test_a_frame_without_depth_keeps_the_last_pose_is_counted_and_warned(office, caplog):
    frames, k = office
    odo = RgbdOdometry(k)
    odo.track(frames[0].rgb, frames[0].depth)
    p1 = odo.track(frames[1].rgb, frames[1].depth).pose
    with caplog.at_level(logging.WARNING, logger="aom_torch.io.odometry"):
        step = odo.track(frames[2].rgb, np.zeros_like(frames[2].depth))
    assert not step.success and odo.failures == 1
    assert step.pose == pytest.approx(p1)
    assert "odometry failed at frame 2" in caplog.text
    # the frame without depth is skipped: the next frame is tracked against the last good one
    # and lands on its true pose
    nxt = odo.track(frames[3].rgb, frames[3].depth)
    assert nxt.success and odo.failures == 1
    true3 = invert_rigid(frames[0].T_world_cam) @ frames[3].T_world_cam
    assert np.linalg.norm(nxt.pose[:3, 3] - true3[:3, 3]) < 0.01


def test_after_a_real_loss_tracking_restarts_from_the_lost_frame(office):
    frames, k = office
    odo = RgbdOdometry(k)
    odo.track(frames[0].rgb, frames[0].depth)
    p0 = odo.track(frames[1].rgb, frames[1].depth).pose
    # a view that shares nothing with the keyframe (the image flipped upside down): lost
    lost = odo.track(np.ascontiguousarray(frames[6].rgb[::-1, ::-1]), np.ascontiguousarray(frames[6].depth[::-1, ::-1]))
    assert not lost.success and lost.keyframe and lost.pose == pytest.approx(p0)
    assert odo.failures == 1


def test_odometry_poses_replace_the_frames_poses_and_write_a_tum_trajectory(office, tmp_path):
    from aom_torch.core.types import Frame

    frames, k = office
    seq = [Frame(f.rgb, f.depth, k, None, f.timestamp, f.index) for f in frames[:5]]
    src = OdometryPoses(seq)
    assert len(src) == 5
    out = list(src)
    assert all(f.T_world_cam is not None for f in out) and src.failures == 0
    assert out[0].T_world_cam == pytest.approx(np.eye(4))
    path = write_tum_trajectory(tmp_path / "trajectory.txt", src.timestamps, src.poses, "odometry")
    track = read_groundtruth(path)  # the TUM reader reads it back
    assert track.timestamps == pytest.approx([f.timestamp for f in frames[:5]], abs=1e-6)
    assert track.poses[:, :3] == pytest.approx(np.array(src.poses)[:, :3, 3], abs=1e-6)


def test_odometry_settings_and_frames_are_checked():
    from aom_torch.core.types import CameraIntrinsics

    with pytest.raises(InputError, match="depth_min < depth_max"):
        OdometryConfig(depth_min=5.0, depth_max=4.0)
    with pytest.raises(InputError, match="keyframe_translation must be a finite number > 0"):
        OdometryConfig(keyframe_translation=0.0)
    odo = RgbdOdometry(CameraIntrinsics.kinect_default(160, 120))
    with pytest.raises(InputError, match="frame is 80x60"):
        odo.track(np.zeros((60, 80, 3), np.uint8), np.zeros((60, 80), np.float32))
    with pytest.raises(InputError, match="initial_pose must be a finite 4x4"):
        RgbdOdometry(CameraIntrinsics.kinect_default(160, 120), initial_pose=np.eye(3))
