"""The numpy outlier removal (:mod:`aom_torch.reconstruction.outliers_numpy`) against the tensor one."""

import numpy as np
import pytest
import torch

from aom_torch.core.errors import InputError
from aom_torch.reconstruction.outliers import histogram_mode, statistical_outlier_removal, weighted_quantile
from aom_torch.reconstruction.outliers_numpy import (cpu_knn_backend, mean_knn_distance_cpu, remove_statistical_outliers,
                                                     select_inliers_numpy, weighted_quantile_numpy, _histogram_mode)


@pytest.mark.parametrize("method", ["mean", "mode"])
@pytest.mark.parametrize("convention", ["open3d", "pcl"])
def test_numpy_outlier_removal_keeps_the_indices_of_the_tensor_version(method, convention):
    rng = np.random.default_rng(7)
    for trial in range(40):
        n = int(rng.integers(1, 1500))
        pts = np.concatenate([rng.normal(size=(n, 3)) * rng.uniform(0.01, 1.0),
                              rng.uniform(-3, 3, size=(int(rng.integers(0, 40)), 3))])
        w = [None, rng.integers(1, 20, size=len(pts)).astype(float), rng.random(len(pts)) * 5][trial % 3]
        k = int(rng.integers(1, 40))
        ref = statistical_outlier_removal(torch.from_numpy(pts), k, 1.0, None if w is None else torch.from_numpy(w),
                                          method=method, convention=convention, two_sided=bool(trial % 2),
                                          backend="scipy").numpy()
        got = remove_statistical_outliers(pts, k, 1.0, w, method=method, convention=convention,
                                          two_sided=bool(trial % 2), backend="scipy")
        np.testing.assert_array_equal(got, ref, err_msg=f"trial {trial}")
        assert got.dtype == np.int64


def test_numpy_statistics_match_the_tensor_ones_on_known_values():
    v, w = np.array([3.0, 1.0, 2.0]), np.array([1.0, 1.0, 2.0])
    assert weighted_quantile_numpy(v, w, 0.5) == float(weighted_quantile(torch.from_numpy(v), torch.from_numpy(w), 0.5))
    vals = np.array([0.1, 0.11, 0.12, 0.5, 2.0])
    assert _histogram_mode(vals, np.ones(5), 4) == histogram_mode(torch.from_numpy(vals), bins=4).mode
    # a point whose k neighbours coincide with it (d = 0) is dropped, as Open3D does
    assert 0 not in select_inliers_numpy(np.array([0.0, 1.0, 1.1, 0.9, 1.0]), 1.0)


def test_both_cpu_knn_backends_give_the_same_mean_distances():
    pts = np.random.default_rng(1).random((300, 3))
    for include_self in (True, False):
        np.testing.assert_allclose(mean_knn_distance_cpu(pts, 8, include_self, "open3d"),
                                   mean_knn_distance_cpu(pts, 8, include_self, "scipy"), rtol=1e-12)


def test_bad_input_of_the_numpy_outlier_removal_raises_with_a_message():
    with pytest.raises(InputError, match=r"\(N, 3\)"):
        remove_statistical_outliers(np.zeros((4, 2)))
    with pytest.raises(InputError, match="k must be"):
        remove_statistical_outliers(np.zeros((4, 3)), k=0)
    with pytest.raises(InputError, match="weights must be"):
        remove_statistical_outliers(np.zeros((4, 3)), weights=np.array([1.0, -1, 1, 1]))
    with pytest.raises(InputError, match="backend"):
        mean_knn_distance_cpu(np.zeros((4, 3)), 2, True, "torch")
    assert remove_statistical_outliers(np.zeros((0, 3))).shape == (0,)
    assert cpu_knn_backend("scipy") == "scipy"
