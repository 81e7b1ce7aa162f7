import numpy as np
import open3d as o3d

from aom_torch.reconstruction.voxel import voxel_downsample_weighted


def test_unweighted_voxel_centroids_equal_open3d_voxel_down_sample():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, size=(5000, 3))
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    ref = np.asarray(pc.voxel_down_sample(0.1).points)
    # Open3D puts its grid origin half a voxel below the minimum bound
    ours, w, _ = voxel_downsample_weighted(pts, 0.1, origin=pts.min(axis=0) - 0.05)
    key = lambda a: a[np.lexsort(np.round(a, 9).T)]
    np.testing.assert_allclose(key(ours), key(ref), atol=1e-9)
    assert w.sum() == 5000


def test_weights_pull_the_centroid_and_add_up():
    pts = np.array([[0.01, 0, 0], [0.03, 0, 0], [0.5, 0, 0]])
    cen, w, inv = voxel_downsample_weighted(pts, 0.1, weights=[1, 3, 2], origin=np.zeros(3))
    np.testing.assert_allclose(cen[inv[0]], [0.025, 0, 0])
    np.testing.assert_allclose(sorted(w), [2, 4])
