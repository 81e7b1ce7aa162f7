"""Statistical outlier removal: Open3D's inliers, PCL's rule, the mode method, weights."""

import numpy as np
import open3d as o3d
import pytest
import torch
from scipy.spatial import cKDTree

from aom_torch.core.errors import InputError
from aom_torch.reconstruction.knn import mean_knn_distance
from aom_torch.reconstruction.outliers import (StatisticalOutlierRemoval, histogram_mode, outlier_stats,
                                               select_inliers, statistical_outlier_removal, weighted_mean_std,
                                               weighted_quantile)


def open3d_inliers(points: np.ndarray, k: int, s: float) -> np.ndarray:
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    return np.asarray(pc.remove_statistical_outlier(nb_neighbors=k, std_ratio=s)[1], dtype=np.int64)


def pcl_inliers(points: np.ndarray, k: int, s: float) -> np.ndarray:
    """PCL StatisticalOutlierRemoval::applyFilterIndices, line by line (k + 1 found, self skipped)."""
    p = np.asarray(points, dtype=np.float64)
    dist, _ = cKDTree(p).query(p, k + 1)
    d = dist[:, 1:].sum(1) / k
    n = len(d)
    mean = d.sum() / n
    var = ((d * d).sum() - d.sum() ** 2 / n) / (n - 1)
    return np.nonzero(d <= mean + s * np.sqrt(var))[0]


def _scene(rng, n):
    """An object surface seen from several views plus sparse background points (Fig. 2.4's shape)."""
    m = int(n * 0.9)
    u = rng.normal(size=(m, 3))
    obj = 0.2 * u / np.linalg.norm(u, axis=1, keepdims=True) + rng.normal(scale=0.003, size=(m, 3))
    return np.concatenate([obj, rng.uniform(-1, 1, size=(n - m, 3))])


@pytest.mark.parametrize("backend", ["auto", "torch"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_mean_method_keeps_exactly_open3ds_inliers(dtype, backend):
    rng = np.random.default_rng(0)
    for n, k, s in ((60, 30, 1.0), (900, 10, 0.5), (5000, 30, 1.0), (20000, 20, 2.0), (3000, 1, 1.0), (400, 500, 1.0)):
        pts = _scene(rng, n).astype(dtype)
        ref = open3d_inliers(pts, k, s)
        ours = statistical_outlier_removal(torch.from_numpy(pts), k, s, backend=backend).numpy()
        np.testing.assert_array_equal(ours, ref, err_msg=f"n={n} k={k} s={s}")


def test_open3d_edge_cases_single_point_duplicates_and_k_one():
    assert statistical_outlier_removal(torch.zeros(1, 3), 5, 1.0).numel() == 0  # std is NaN in Open3D
    rng = np.random.default_rng(1)
    pts = np.concatenate([np.zeros((6, 3)), rng.normal(size=(80, 3))])  # 6 coincident points: mean 0 -> dropped
    ref = open3d_inliers(pts, 4, 2.0)
    assert not set(range(6)) & set(ref.tolist())
    np.testing.assert_array_equal(statistical_outlier_removal(torch.from_numpy(pts), 4, 2.0).numpy(), ref)
    assert statistical_outlier_removal(torch.from_numpy(pts), 1, 1.0).numel() == open3d_inliers(pts, 1, 1.0).size == 0
    assert statistical_outlier_removal(torch.zeros(0, 3), 5, 1.0).numel() == 0


def test_pcl_convention_matches_pcls_rule():
    rng = np.random.default_rng(2)
    for n, k, s in ((300, 8, 1.0), (4000, 30, 0.7)):
        pts = _scene(rng, n)
        ours = statistical_outlier_removal(torch.from_numpy(pts), k, s, convention="pcl").numpy()
        np.testing.assert_array_equal(ours, pcl_inliers(pts, k, s))


def test_weights_count_as_repeated_values():
    rng = np.random.default_rng(3)
    d = torch.from_numpy(np.concatenate([rng.gamma(4.0, 0.002, size=400), rng.uniform(0.05, 1.0, size=40)]))
    w = torch.from_numpy(rng.integers(1, 6, size=len(d)).astype(np.float64))
    rep = torch.repeat_interleave(d, w.long())
    src = torch.repeat_interleave(torch.arange(len(d)), w.long())
    for method in ("mean", "mode"):
        for convention in ("open3d", "pcl"):
            a = outlier_stats(d, 1.0, w, method=method, convention=convention)
            b = outlier_stats(rep, 1.0, None, method=method, convention=convention)
            np.testing.assert_allclose(a, b, rtol=1e-12)
            kept_w = select_inliers(d, 1.0, w, method=method, convention=convention)
            kept_r = select_inliers(rep, 1.0, None, method=method, convention=convention)
            assert kept_w.tolist() == torch.unique(src[kept_r]).tolist()
    h_w, h_r = histogram_mode(d, w), histogram_mode(rep)
    assert h_w.mode == h_r.mode and torch.equal(h_w.counts, h_r.counts)
    for q in (0.0, 0.25, 0.3, 0.75, 1.0):
        assert float(weighted_quantile(d, w, q)) == float(np.quantile(rep.numpy(), q, method="inverted_cdf"))
    m, s = weighted_mean_std(d, w)
    assert m == pytest.approx(float(rep.mean())) and s == pytest.approx(float(rep.std()))


def test_weighted_points_count_like_duplicated_points_in_the_statistics():
    rng = np.random.default_rng(4)
    pts = torch.from_numpy(_scene(rng, 3000))
    w = torch.from_numpy(rng.integers(1, 4, size=3000).astype(np.float64))
    md = mean_knn_distance(pts, 10).double()
    keep = statistical_outlier_removal(pts, 10, 1.0, w, method="mode")
    assert keep.tolist() == select_inliers(md, 1.0, w, method="mode").tolist()
    heavy = w.clone()
    heavy[:2700] *= 50   # the object's points carry big voxel populations: the tail stands out more
    assert len(statistical_outlier_removal(pts, 10, 1.0, heavy)) <= len(statistical_outlier_removal(pts, 10, 1.0))


def test_mode_sits_at_the_peak_and_the_mode_method_cuts_more_of_a_heavy_tail():
    rng = np.random.default_rng(5)
    d = torch.from_numpy(np.concatenate([rng.normal(0.004, 0.0005, size=5000), rng.uniform(0.01, 1.0, size=800)]))
    h = histogram_mode(d)
    assert abs(h.mode - 0.004) < 0.0005
    assert h.counts.sum() <= len(d) and len(h.edges) == len(h.counts) + 1
    mean_st = outlier_stats(d, 0.1, method="mean")
    mode_st = outlier_stats(d, 0.1, method="mode")
    assert mode_st.centre < mean_st.centre and mode_st.std == mean_st.std
    assert len(select_inliers(d, 0.1, method="mode")) < len(select_inliers(d, 0.1, method="mean"))
    # the tail is sparse background: the mode method keeps the peak and drops it
    kept = select_inliers(d, 0.5, method="mode")
    assert (kept < 5000).sum() == 5000 and (kept >= 5000).sum() < 0.15 * 800


def test_histogram_mode_known_values_and_bins():
    h = histogram_mode(torch.tensor([1.0, 1.0, 1.0, 2.0, 3.0, 3.5]), bins=5)
    assert h.edges.tolist() == pytest.approx([1.0, 1.5, 2.0, 2.5, 3.0, 3.5])
    assert h.counts.tolist() == [3.0, 0.0, 1.0, 0.0, 2.0] and h.mode == pytest.approx(1.25)
    assert histogram_mode(torch.tensor([2.0, 2.0])).mode == 2.0
    assert histogram_mode(torch.tensor([1.0, 2.0, 2.0, 9.0]), torch.tensor([5.0, 1.0, 1.0, 0.0]), bins=2).mode == 1.25


def test_two_sided_also_drops_the_densest_points():
    rng = np.random.default_rng(6)
    d = torch.from_numpy(rng.normal(1.0, 0.1, size=2000))
    one = select_inliers(d, 1.0)
    two = select_inliers(d, 1.0, two_sided=True)
    assert set(two.tolist()) < set(one.tolist())
    st = outlier_stats(d, 1.0, two_sided=True)
    assert (d[two] > st.low).all() and (d[two] < st.high).all()


def test_bad_input_raises_with_a_message():
    pts = torch.rand(50, 3)
    with pytest.raises(InputError, match="std_ratio must be"):
        statistical_outlier_removal(pts, 5, 0.0)
    with pytest.raises(InputError, match="method must be"):
        statistical_outlier_removal(pts, 5, 1.0, method="median")
    with pytest.raises(InputError, match="convention must be"):
        statistical_outlier_removal(pts, 5, 1.0, convention="x")
    with pytest.raises(InputError, match=r"weights must be \(50,\)"):
        statistical_outlier_removal(pts, 5, 1.0, torch.ones(3))
    with pytest.raises(InputError, match="weights must be finite"):
        statistical_outlier_removal(pts, 5, 1.0, -torch.ones(50))
    with pytest.raises(InputError, match=r"\(N, 3\) tensor"):
        statistical_outlier_removal(torch.rand(5, 3, 1), 5, 1.0)
    with pytest.raises(InputError, match="k must be"):
        statistical_outlier_removal(pts, 0, 1.0)
    with pytest.raises(InputError, match="bins must be"):
        histogram_mode(torch.rand(10), bins=0)


def test_module_equals_function():
    rng = np.random.default_rng(7)
    pts = torch.from_numpy(_scene(rng, 2000)).float()
    w = torch.rand(2000, dtype=torch.float64) * 3
    mod = StatisticalOutlierRemoval(12, 0.8, method="mode")
    assert torch.equal(mod(pts, w), statistical_outlier_removal(pts, 12, 0.8, w, method="mode"))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_keeps_the_same_points():
    rng = np.random.default_rng(8)
    pts = torch.from_numpy(_scene(rng, 20000))
    assert torch.equal(statistical_outlier_removal(pts.cuda(), 30, 1.0).cpu(),
                       statistical_outlier_removal(pts, 30, 1.0, backend="torch"))


@pytest.mark.parametrize("method", ["mean", "mode"])
def test_open3d_backend_selects_the_same_inliers_as_the_torch_knn(method):
    rng = np.random.default_rng(3)
    pts = np.concatenate([rng.normal(scale=0.05, size=(3000, 3)), rng.uniform(-1, 1, size=(100, 3))])
    w = torch.from_numpy(rng.uniform(1, 5, size=len(pts)))
    t = torch.from_numpy(pts)
    a = statistical_outlier_removal(t, 20, 1.0, w, method=method, backend="torch")
    b = statistical_outlier_removal(t, 20, 1.0, w, method=method, backend="open3d")
    assert torch.equal(a, b) and 0 < len(a) < len(pts)


@pytest.mark.parametrize("convention", ["open3d", "pcl"])
def test_scipy_backend_keeps_open3ds_and_pcls_inliers(convention):
    """The cKDTree backend (it releases the GIL, for refits in a worker thread) against the references."""
    rng = np.random.default_rng(4)
    cases = ((60, 30, 1.0), (5000, 30, 1.0), (3000, 1, 1.0)) + (((400, 500, 1.0),) if convention == "open3d" else ())
    for n, k, s in cases:   # (pcl_inliers above has no rule for k >= n)
        pts = _scene(rng, n)
        ref = open3d_inliers(pts, k, s) if convention == "open3d" else pcl_inliers(pts, k, s)
        ours = statistical_outlier_removal(torch.from_numpy(pts), k, s, convention=convention, backend="scipy")
        np.testing.assert_array_equal(ours.numpy(), ref, err_msg=f"n={n} k={k} s={s}")
        from aom_torch.reconstruction import knn_grid

        if knn_grid.AVAILABLE:      # the compiled grid search: the same inliers
            grid = statistical_outlier_removal(torch.from_numpy(pts), k, s, convention=convention, backend="grid")
            np.testing.assert_array_equal(grid.numpy(), ref, err_msg=f"grid n={n} k={k} s={s}")
    with pytest.raises(InputError, match="'torch', 'open3d', 'scipy' or 'grid'"):
        statistical_outlier_removal(torch.from_numpy(pts), 5, 1.0, backend="flann")


def test_auto_backend_is_the_grid_on_cpu_and_the_tensor_k_nn_under_autograd():
    from aom_torch.reconstruction import knn_grid
    from aom_torch.reconstruction.outliers import _auto_backend

    pts = torch.rand(100, 3)
    assert _auto_backend(pts) == ("grid" if knn_grid.AVAILABLE else "torch")
    assert _auto_backend(pts.requires_grad_()) == "torch"
    rng = np.random.default_rng(3)
    p = torch.from_numpy(_scene(rng, 3000))
    assert torch.equal(statistical_outlier_removal(p, 20, 1.0, method="mode"),
                       statistical_outlier_removal(p, 20, 1.0, method="mode", backend="torch"))
