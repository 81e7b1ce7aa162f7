import math

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.core.geometry import (backproject, interpolate_pose, invert_rigid, look_at, matrix_to_quat,
                                     pose_from_tum, pose_to_tum, quat_to_matrix, slerp)


def rot_z(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def quat_z(deg):
    a = math.radians(deg) / 2
    return np.array([0, 0, math.sin(a), math.cos(a)])


def test_quaternion_of_a_rotation_about_z_is_the_hand_computed_matrix():
    np.testing.assert_allclose(quat_to_matrix(quat_z(30)), rot_z(30), atol=1e-12)


def test_matrix_to_quat_inverts_quat_to_matrix_for_random_rotations():
    rng = np.random.default_rng(0)
    for q in rng.normal(size=(200, 4)):
        q /= np.linalg.norm(q)
        r = quat_to_matrix(q)
        np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(r)), r, atol=1e-9)


def test_slerp_quarter_way_from_0_to_90_degrees_is_22_5_degrees():
    q = slerp(quat_z(0), quat_z(90), 0.25)
    np.testing.assert_allclose(quat_to_matrix(q), rot_z(22.5), atol=1e-12)


def test_slerp_takes_the_short_arc_for_opposite_sign_quaternions():
    q = slerp(quat_z(10), -quat_z(30), 0.5)
    np.testing.assert_allclose(quat_to_matrix(q), rot_z(20), atol=1e-12)


def test_interpolate_pose_midpoint_translation_and_rotation():
    p0 = np.concatenate([[0, 0, 0], quat_z(0)])
    p1 = np.concatenate([[2, 4, -2], quat_z(90)])
    p = interpolate_pose(10.0, p0, 11.0, p1, 10.5)
    np.testing.assert_allclose(p[:3], [1, 2, -1])
    np.testing.assert_allclose(quat_to_matrix(p[3:]), rot_z(45), atol=1e-12)


def test_pose_tum_round_trip_and_inverse():
    t = pose_from_tum(np.array([1, 2, 3, *quat_z(40)]))
    np.testing.assert_allclose(pose_from_tum(pose_to_tum(t)), t, atol=1e-12)
    np.testing.assert_allclose(invert_rigid(t) @ t, np.eye(4), atol=1e-12)


def test_zero_or_nan_quaternion_is_rejected():
    with pytest.raises(InputError, match="quaternion"):
        quat_to_matrix([0, 0, 0, 0])
    with pytest.raises(InputError, match="quaternion"):
        quat_to_matrix([np.nan, 0, 0, 1])


def test_look_at_points_the_optical_axis_at_the_target_with_image_down_along_gravity():
    t = look_at([0, 0, 1], [3, 0, 1])
    np.testing.assert_allclose(t[:3, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(t[:3, 1], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(t[:3, :3]), 1.0)


def test_backproject_matches_a_per_pixel_loop():
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.5, 3, size=(7, 9)).astype(np.float32)
    depth[2, 3] = 0
    k = np.array([[50.0, 0, 4.2], [0, 55.0, 3.1], [0, 0, 1]])
    pts, idx = backproject(depth, k)
    ref = [((u - 4.2) * depth[v, u] / 50.0, (v - 3.1) * depth[v, u] / 55.0, depth[v, u])
           for v in range(7) for u in range(9) if depth[v, u] > 0]
    np.testing.assert_allclose(pts, np.array(ref), rtol=1e-6)
    assert len(idx) == 62
