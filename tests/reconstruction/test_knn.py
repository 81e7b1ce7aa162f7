"""Exact k-NN with the voxel-cell index, against a slow obviously-correct reference."""

import io

import numpy as np
import pytest
import torch
from scipy.spatial import cKDTree

import aom_torch.reconstruction.knn as knn_mod
from aom_torch.core.errors import InputError
from aom_torch.reconstruction.knn import (CandidateKNN, KnnMeanDistance, choose_cell_size, knn_candidates, knn_grid,
                                          mean_knn_distance)


def slow_knn(points: np.ndarray, k: int, include_self: bool = True) -> np.ndarray:
    """Sorted distances to the k nearest, by a full distance matrix (inf padded when n < k)."""
    p = np.asarray(points, dtype=np.float64)
    n = len(p)
    d = np.sqrt(((p[:, None, :] - p[None, :, :]) ** 2).sum(-1))
    d.sort(axis=1)
    if not include_self:
        d = d[:, 1:]
    out = np.full((n, k), np.inf)
    m = min(k, d.shape[1])
    out[:, :m] = d[:, :m]
    return out


def _cloud(rng, n, kind):
    if kind == "uniform":
        return rng.uniform(-1, 1, size=(n, 3))
    if kind == "surface":
        u = rng.normal(size=(n, 3))
        return 0.3 * u / np.linalg.norm(u, axis=1, keepdims=True) + rng.normal(scale=1e-3, size=(n, 3))
    if kind == "clustered":  # dense blob + sparse outliers: exercises the coarse levels and the descent
        m = max(1, n // 10)
        return np.concatenate([rng.normal(scale=0.01, size=(n - m, 3)), rng.uniform(-2, 2, size=(m, 3))])
    if kind == "line":
        t = rng.uniform(0, 1, size=(n, 1))
        return np.concatenate([t, 2 * t, -t], 1) + rng.normal(scale=1e-4, size=(n, 3))
    if kind == "grid":  # many exact distance ties
        g = np.arange(int(np.ceil(n ** (1 / 3))) + 1) * 0.1
        return np.stack(np.meshgrid(g, g, g), -1).reshape(-1, 3)[:n]
    raise ValueError(kind)


@pytest.fixture
def grid_only(monkeypatch):
    """Small clouds take the brute-force path; make them use the cell index instead."""
    monkeypatch.setattr(knn_mod, "_BRUTE_MAX", 0)


@pytest.mark.parametrize("kind", ["uniform", "surface", "clustered", "line", "grid"])
def test_distances_equal_the_slow_loop_over_many_small_random_sizes(kind, grid_only):
    rng = np.random.default_rng(sum(map(ord, kind)))
    for trial in range(12):
        n = int(rng.integers(1, 300))
        k = int(rng.integers(1, 40))
        pts = _cloud(rng, n, kind)
        for include_self in (True, False):
            r = knn_grid(torch.from_numpy(pts), k, include_self=include_self)
            ref = slow_knn(pts, k, include_self)
            np.testing.assert_allclose(r.dists.numpy(), ref, rtol=1e-9, atol=1e-12, err_msg=f"{kind} n={n} k={k}")
            assert r.counts.tolist() == [min(k, n - (0 if include_self else 1))] * n


def test_small_clouds_by_brute_force_equal_the_slow_loop():
    rng = np.random.default_rng(8)
    for n in (1, 2, 31, 500, 1024):
        pts = _cloud(rng, n, "clustered")
        for include_self in (True, False):
            r = knn_grid(torch.from_numpy(pts), 9, include_self=include_self)
            np.testing.assert_allclose(r.dists.numpy(), slow_knn(pts, 9, include_self), rtol=1e-9, atol=1e-12)


def test_indices_point_at_points_at_the_returned_distances():
    rng = np.random.default_rng(3)
    pts = _cloud(rng, 3000, "clustered")
    r = knn_grid(torch.from_numpy(pts), 12)
    idx = r.idx.numpy()
    assert (idx >= 0).all() and (idx < len(pts)).all()
    d = np.linalg.norm(pts[idx] - pts[:, None, :], axis=-1)
    np.testing.assert_allclose(d, r.dists.numpy(), rtol=1e-9, atol=1e-12)
    assert (idx[:, 0] == np.arange(len(pts))).mean() > 0.99  # self first (ties with duplicates aside)
    assert all(len(set(row)) == len(row) for row in idx)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_larger_clouds_match_a_kd_tree(dtype):
    rng = np.random.default_rng(5)
    for kind in ("uniform", "surface", "clustered"):
        pts = _cloud(rng, 12000, kind)
        t = torch.from_numpy(pts).to(dtype)
        ref, _ = cKDTree(t.double().numpy()).query(t.double().numpy(), 30)
        m = mean_knn_distance(t, 30)
        assert m.dtype == dtype
        tol = 1e-6 if dtype == torch.float32 else 1e-12
        np.testing.assert_allclose(m.double().numpy(), ref.mean(1), rtol=tol, atol=tol)


@pytest.mark.parametrize("brute_max", [0, 100])
def test_batched_clouds_with_lengths_equal_each_cloud_alone(brute_max, monkeypatch):
    monkeypatch.setattr(knn_mod, "_BRUTE_MAX", brute_max)  # all by the index / mixed
    rng = np.random.default_rng(7)
    sizes = [50, 0, 7, 300]
    P = max(sizes)
    clouds = [_cloud(rng, max(n, 1), kind)[:n] for n, kind in zip(sizes, ["uniform", "surface", "clustered", "line"])]
    pad = np.full((len(sizes), P, 3), 99.0)
    for b, c in enumerate(clouds):
        pad[b, :len(c)] = c
    r = knn_grid(torch.from_numpy(pad), 10, lengths=torch.tensor(sizes))
    assert r.dists.shape == (4, P, 10) and r.idx.shape == (4, P, 10) and r.counts.shape == (4, P)
    for b, c in enumerate(clouds):
        n = len(c)
        if n:
            np.testing.assert_allclose(r.dists[b, :n].numpy(), slow_knn(c, 10), rtol=1e-9, atol=1e-12)
            assert (r.idx[b, :n][r.idx[b, :n] >= 0] < n).all()
        assert torch.isinf(r.dists[b, n:]).all() and (r.idx[b, n:] == -1).all() and (r.counts[b, n:] == 0).all()
    m = mean_knn_distance(torch.from_numpy(pad), 10, lengths=torch.tensor(sizes))
    assert m.shape == (4, P) and (m[1] == 0).all()


def test_any_first_cell_size_gives_the_same_answer():
    rng = np.random.default_rng(11)
    pts = torch.from_numpy(_cloud(rng, 2000, "clustered"))
    ref = mean_knn_distance(pts, 16)
    for c in (2e-3, 0.05, 10.0):
        torch.testing.assert_close(mean_knn_distance(pts, 16, cell_size=c), ref, rtol=1e-12, atol=1e-12)
    assert choose_cell_size(pts, 16) > 0


def test_degenerate_clouds(grid_only):
    same = torch.zeros(40, 3, dtype=torch.float64)
    r = knn_grid(same, 5)
    assert (r.dists == 0).all()
    one = knn_grid(torch.tensor([[1.0, 2.0, 3.0]]), 4)
    assert one.dists[0, 0] == 0 and torch.isinf(one.dists[0, 1:]).all() and one.idx.tolist() == [[0, -1, -1, -1]]
    assert mean_knn_distance(torch.tensor([[1.0, 2.0, 3.0]]), 4, include_self=False).tolist() == [0.0]
    empty = knn_grid(torch.zeros(0, 3), 3)
    assert empty.dists.shape == (0, 3)
    far = torch.tensor([[0.0, 0, 0], [1e-4, 0, 0], [1e5, 0, 0], [1e5, 1e-4, 0]], dtype=torch.float64)
    np.testing.assert_allclose(knn_grid(far, 2).dists.numpy(), slow_knn(far.numpy(), 2), rtol=1e-9)


def test_bad_input_raises_with_a_message():
    with pytest.raises(InputError, match="k must be an integer >= 1"):
        knn_grid(torch.zeros(5, 3), 0)
    with pytest.raises(InputError, match=r"points must be \(N, 3\) or \(B, P, 3\)"):
        knn_grid(torch.zeros(5, 2), 3)
    with pytest.raises(InputError, match="finite"):
        knn_grid(torch.tensor([[0.0, float("nan"), 0]]), 1)
    with pytest.raises(InputError, match="lengths must be"):
        knn_grid(torch.zeros(2, 5, 3), 2, lengths=torch.tensor([6, 1]))
    with pytest.raises(InputError, match="torch.Tensor"):
        knn_grid(np.zeros((5, 3)), 2)
    with pytest.raises(InputError, match="cell_size"):
        knn_grid(torch.zeros(5, 3), 2, cell_size=0.0)


def test_modules_equal_functions():
    rng = np.random.default_rng(2)
    pts = torch.from_numpy(_cloud(rng, 500, "surface")).float()
    torch.testing.assert_close(KnnMeanDistance(8)(pts), mean_knn_distance(pts, 8))
    torch.testing.assert_close(KnnMeanDistance(8, include_self=False)(pts), mean_knn_distance(pts, 8, include_self=False))
    q, c, n = torch.rand(6, 3), torch.rand(6, 9, 3), torch.tensor([9, 1, 5, 0, 9, 3])
    for a, b in zip(CandidateKNN(4)(q, c, n), knn_candidates(q, c, n, 4)):
        torch.testing.assert_close(a, b)


def test_candidate_knn_pads_and_masks():
    q = torch.zeros(2, 3)
    c = torch.tensor([[[3.0, 0, 0], [1, 0, 0], [2, 0, 0]], [[5.0, 0, 0], [0, 0, 0], [0, 0, 0]]])
    d, j = knn_candidates(q, c, torch.tensor([3, 1]), 4)
    assert d[0].tolist() == [1.0, 2.0, 3.0, float("inf")] and j[0, :3].tolist() == [1, 2, 0]
    assert d[1, 0] == 5.0 and torch.isinf(d[1, 1:]).all()


def test_candidate_knn_exports_to_onnx_and_runs_in_onnxruntime():
    ort = pytest.importorskip("onnxruntime")
    buf = io.BytesIO()
    q0, c0, n0 = torch.rand(5, 3), torch.rand(5, 40, 3), torch.randint(10, 41, (5,))
    torch.onnx.export(CandidateKNN(8), (q0, c0, n0), buf, dynamo=False, opset_version=17,
                      input_names=["queries", "candidates", "lengths"], output_names=["dists", "index"],
                      dynamic_axes={"queries": {0: "Q"}, "candidates": {0: "Q", 1: "C"}, "lengths": {0: "Q"},
                                    "dists": {0: "Q"}, "index": {0: "Q"}})
    sess = ort.InferenceSession(buf.getvalue(), providers=["CPUExecutionProvider"])
    g = torch.Generator().manual_seed(0)
    for Q, C in ((5, 40), (37, 123)):  # the export size and a second one
        q, c = torch.rand(Q, 3, generator=g), torch.rand(Q, C, 3, generator=g)
        n = torch.randint(8, C + 1, (Q,), generator=g)
        d_ref, j_ref = knn_candidates(q, c, n, 8)
        d, j = sess.run(None, {"queries": q.numpy(), "candidates": c.numpy(), "lengths": n.numpy()})
        np.testing.assert_allclose(d, d_ref.numpy(), rtol=1e-5, atol=1e-6)
        assert (j == j_ref.numpy()).mean() > 0.999  # ties aside


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_equals_cpu():
    rng = np.random.default_rng(4)
    pts = torch.from_numpy(_cloud(rng, 20000, "clustered")).float()
    torch.testing.assert_close(mean_knn_distance(pts.cuda(), 30).cpu(), mean_knn_distance(pts, 30), rtol=1e-5, atol=1e-7)
