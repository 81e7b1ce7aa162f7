"""Point-cloud steps against Open3D (voxel grid, statistical outlier removal, RANSAC plane,
DBSCAN with min_points=1 as Euclidean clustering) and against loop versions."""

import numpy as np
import open3d as o3d
import pytest

from aom_torch.core.errors import InputError
from aom_torch.stairs.cloud import euclidean_clusters, ransac_plane, statistical_outliers, voxel_grid


def _pcd(p):
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(p, dtype=np.float64)))


def _sorted_rows(a):
    return a[np.lexsort(a.T[::-1])]


@pytest.mark.parametrize("voxel", [0.01, 0.05])
def test_voxel_grid_equals_open3d_voxel_down_sample(voxel):
    p = np.random.default_rng(0).uniform(-0.5, 0.5, (3000, 3))
    ours, w, inv = voxel_grid(p, voxel)
    ref = np.asarray(_pcd(p).voxel_down_sample(voxel).points)
    assert ours.shape == ref.shape
    np.testing.assert_allclose(_sorted_rows(ours), _sorted_rows(ref), atol=1e-9)
    assert w.sum() == len(p) and inv.shape == (len(p),)


def test_voxel_grid_weights_give_the_weighted_centroid_and_sum():
    p = np.array([[0.001, 0, 0], [0.003, 0, 0], [0.2, 0, 0]])
    c, w, inv = voxel_grid(p, 0.01, np.array([1.0, 3.0, 2.0]))
    np.testing.assert_allclose(c[0], [0.0025, 0, 0])
    np.testing.assert_allclose(w, [4.0, 2.0])
    assert inv.tolist() == [0, 0, 1]


def test_voxel_grid_rejects_bad_arguments():
    with pytest.raises(InputError, match="voxel size"):
        voxel_grid(np.zeros((2, 3)), 0.0)
    with pytest.raises(InputError, match="2 points but 3 weights"):
        voxel_grid(np.zeros((2, 3)), 0.01, np.ones(3))
    assert voxel_grid(np.zeros((0, 3)), 0.01)[0].shape == (0, 3)


@pytest.mark.parametrize("k,std", [(30, 1.0), (10, 2.0)])
def test_statistical_outliers_keep_the_same_points_as_open3d(k, std):
    rng = np.random.default_rng(1)
    p = np.concatenate([rng.normal(size=(1500, 3)) * [1, 1, 0.01], rng.uniform(-3, 3, (150, 3))])
    _, ref = _pcd(p).remove_statistical_outlier(nb_neighbors=k, std_ratio=std)
    ours = statistical_outliers(p, k, std, backend="scipy")
    assert set(ours.tolist()) == set(ref)
    assert statistical_outliers(p, k, std).tolist() == ours.tolist()


def test_statistical_outliers_on_tiny_clouds_keep_everything():
    assert statistical_outliers(np.zeros((5, 3)), 30, 1.0).tolist() == [0, 1, 2, 3, 4]


def test_ransac_plane_agrees_with_open3d_segment_plane():
    rng = np.random.default_rng(2)
    n_true = np.array([0.0, -0.6, 0.8])
    a = rng.uniform(-1, 1, (2000, 2))
    u, v = np.array([1.0, 0, 0]), np.cross(n_true, [1.0, 0, 0])
    on = a[:, :1] * u + a[:, 1:] * v + 0.3 * n_true + rng.normal(0, 0.004, (2000, 1)) * n_true
    p = np.concatenate([on, rng.uniform(-1, 1, (500, 3))])
    model, ref = _pcd(p).segment_plane(0.02, 3, 500)
    fit = ransac_plane(p, 0.02, 500, refine=False)
    ref_n = np.asarray(model[:3]) * np.sign(model[2])
    assert abs(abs(fit.normal @ ref_n) - 1) < 1e-3
    assert len(set(fit.inliers.tolist()) ^ set(ref)) < 0.05 * len(ref)
    refined = ransac_plane(p, 0.02, 500)
    assert abs(refined.normal @ n_true) > 0.99995 and refined.offset == pytest.approx(0.3, abs=2e-3)


def test_ransac_plane_pitch_range_skips_the_bigger_vertical_plane():
    rng = np.random.default_rng(3)
    wall = np.c_[np.zeros(3000), rng.uniform(-1, 1, (3000, 2))]  # x = 0, pitch 90
    x = rng.uniform(0.5, 1.5, 1000)
    ramp = np.c_[x, rng.uniform(-1, 1, 1000), 0.75 * x]  # pitch atan(0.75) = 36.9 deg
    fit = ransac_plane(np.concatenate([wall, ramp]), 0.01, 300, up=np.array([0, 0, 1.0]), pitch_range_deg=(15, 60))
    pitch = np.degrees(np.arccos(fit.normal[2]))
    assert pitch == pytest.approx(36.87, abs=0.2) and fit.normal[2] > 0
    with pytest.raises(InputError, match="pitch range"):
        ransac_plane(wall, 0.01, 50, up=np.array([0, 0, 1.0]), pitch_range_deg=(15, 60))
    with pytest.raises(InputError, match="at least 3"):
        ransac_plane(np.zeros((2, 3)), 0.01)


def _slow_clusters(p, tol):
    n = len(p)
    lab = -np.ones(n, dtype=int)
    c = 0
    for i in range(n):
        if lab[i] >= 0:
            continue
        stack, lab[i] = [i], c
        while stack:
            j = stack.pop()
            for k in range(n):
                if lab[k] < 0 and np.linalg.norm(p[k] - p[j]) < tol:
                    lab[k] = c
                    stack.append(k)
        c += 1
    return lab


@pytest.mark.parametrize("seed", range(15))
def test_euclidean_clusters_match_a_loop_version(seed):
    rng = np.random.default_rng(seed)
    p = rng.uniform(0, 1, (int(rng.integers(1, 80)), 2))
    assert euclidean_clusters(p, 0.1).tolist() == _slow_clusters(p, 0.1).tolist()


def test_euclidean_clusters_match_open3d_dbscan_with_one_point_minimum():
    p = np.random.default_rng(5).uniform(0, 1, (2000, 3)) * [1, 1, 0]
    ref = np.asarray(_pcd(p).cluster_dbscan(0.02, 1))
    ours = euclidean_clusters(p, 0.02)
    pairs = set(zip(ref.tolist(), ours.tolist()))
    assert len(pairs) == ref.max() + 1 == ours.max() + 1
