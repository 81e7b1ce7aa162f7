"""The compiled grid k-NN against SciPy's cKDTree: the same sorted distances, bit for bit, on
object-like surfaces, volumes, planes, lines, duplicates, clusters and tiny clouds; the same
inliers through the outlier removal; no torch imported."""

import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from aom_torch.reconstruction import knn_grid

pytestmark = pytest.mark.skipif(not knn_grid.AVAILABLE, reason="numba not installed (pip install aom-torch[fast])")


def _surface(n, seed):
    """A box-shaped object's surface sampled like a 5 mm voxel model, with sensor-like noise."""
    rng = np.random.default_rng(seed)
    face = rng.integers(0, 6, n)
    uv = rng.random((n, 2)) * [0.4, 0.8]
    p = np.zeros((n, 3))
    axis, side = face // 2, face % 2
    for a in range(3):
        sel = axis == a
        others = [b for b in range(3) if b != a]
        p[sel, a] = side[sel] * [0.4, 0.8, 0.6][a]
        p[np.ix_(sel, others)] = uv[sel]
    return p + rng.normal(0, 0.002, p.shape) + [2.0, -1.0, 0.5]


def _clouds():
    rng = np.random.default_rng(0)
    yield "surface 30k", _surface(30000, 1)
    yield "surface 3k", _surface(3000, 2)
    yield "volume", rng.random((4000, 3))
    yield "plane", np.c_[rng.random((2500, 2)), np.zeros(2500)]
    yield "line", np.c_[np.linspace(0, 1, 800), np.zeros((800, 2))]
    yield "duplicates", np.repeat(rng.random((40, 3)), 25, 0)
    yield "clusters", np.concatenate([rng.normal(c, 0.01, (1500, 3)) for c in rng.random((4, 3)) * 10])
    yield "two points", np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    yield "one point", np.array([[0.5, 0.5, 0.5]])
    yield "all equal", np.ones((300, 3))


@pytest.mark.parametrize("name,points", list(_clouds()), ids=[n for n, _ in _clouds()])
@pytest.mark.parametrize("k", [1, 7, 31])
def test_sorted_distances_equal_ckdtree_bit_for_bit(name, points, k):
    got = knn_grid.knn_distances(points, k)
    kk = min(len(points), k)
    ref, _ = cKDTree(points).query(points, kk)
    ref = ref.reshape(len(points), kk)
    assert got.shape == ref.shape
    assert np.array_equal(got, ref)


@pytest.mark.parametrize("name,points", list(_clouds()), ids=[n for n, _ in _clouds()])
@pytest.mark.parametrize("k", [1, 2, 8, 30, 31, 140])
def test_mean_distances_equal_the_matrix_mean_bit_for_bit(name, points, k):
    """The kernel's pairwise sum is numpy's (8 running sums, then the remainder): the same means,
    with and without the point itself, for row lengths below 8, multiples of 8, between and above 128."""
    d = knn_grid.knn_distances(points, k)
    for skip in (0, 1):
        got = knn_grid.knn_mean_distances(points, k, skip=skip)
        ref = d[:, skip:].mean(1) if d.shape[1] > skip else np.zeros(len(points))
        assert got.shape == (len(points),)
        assert np.array_equal(got, ref)


def test_mean_distances_with_two_threads_and_bad_skip():
    from aom_torch.core.errors import InputError

    p = _surface(25000, 6)
    assert np.array_equal(knn_grid.knn_mean_distances(p, 30, 1, threads=1), knn_grid.knn_mean_distances(p, 30, 1, threads=2))
    with pytest.raises(InputError, match="skip"):
        knn_grid.knn_mean_distances(p, 30, skip=2)


@pytest.mark.parametrize("threads", [1, 2])
def test_sparse_points_far_from_the_surface_go_to_the_tree_with_the_same_result(threads):
    """A surface with 5 % of its points spread through a 2 m cube (as flying pixels): the cells are
    sized for the surface, the sparse points' rings do not settle within _MAX_RINGS and a k-d tree
    answers them; the distances and means are still cKDTree's."""
    rng = np.random.default_rng(7)
    p = np.concatenate([_surface(24000, 8), rng.uniform(0, 2, (1200, 3)) + [1.0, -2.0, -0.5]])
    grid = knn_grid._plan(p, 30)
    far = knn_grid._run_cells(grid, 30, 0, True, threads, np.empty(len(p)), np.empty((0, 30)))
    assert 0 < len(far) <= 1200 + 500 and len(np.unique(far)) == len(far)
    ref, _ = cKDTree(p).query(p, 30)
    assert np.array_equal(knn_grid.knn_distances(p, 30, threads=threads), ref)
    for skip in (0, 1):
        assert np.array_equal(knn_grid.knn_mean_distances(p, 30, skip, threads=threads), ref[:, skip:].mean(1))


def test_one_and_two_threads_agree():
    p = _surface(25000, 3)
    assert np.array_equal(knn_grid.knn_distances(p, 31, threads=1), knn_grid.knn_distances(p, 31, threads=2))


def test_outlier_removal_keeps_the_same_points_as_with_scipy():
    from aom_torch.reconstruction.outliers_numpy import mean_knn_distance_cpu, remove_statistical_outliers

    rng = np.random.default_rng(4)
    p = np.concatenate([_surface(20000, 5), rng.random((400, 3)) * 3])          # surface + clutter
    w = rng.random(len(p)) + 0.5
    for include_self in (True, False):
        assert np.array_equal(mean_knn_distance_cpu(p, 30, include_self, "grid"),
                              mean_knn_distance_cpu(p, 30, include_self, "scipy"))
    for method in ("mean", "mode"):
        keep = remove_statistical_outliers(p, 30, 1.0, w, method=method, backend="grid")
        assert np.array_equal(keep, remove_statistical_outliers(p, 30, 1.0, w, method=method, backend="scipy"))
        assert 0 < len(keep) < len(p)


def test_auto_backend_is_the_grid_with_numba():
    from aom_torch.reconstruction.outliers_numpy import cpu_knn_backend

    assert cpu_knn_backend("auto") == "grid"
    assert cpu_knn_backend("scipy") == "scipy"


def test_non_finite_points_are_refused():
    from aom_torch.core.errors import InputError

    with pytest.raises(InputError, match="finite"):
        knn_grid.knn_distances(np.array([[0.0, 0.0, 0.0], [np.nan, 1.0, 1.0]]), 2)


def test_the_grid_search_imports_no_torch():
    code = ("import sys, numpy as np; from aom_torch.reconstruction.knn_grid import knn_distances; "
            "knn_distances(np.random.rand(300, 3), 5); print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
