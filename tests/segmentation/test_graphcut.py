"""Graph cut on the lattice (PyMaxflow grid API) against a brute-force minimum."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.segmentation.graphcut import grid_cut, lattice_cut, lattice_edges, mrf_energy


def _brute_force_minimum(unary, wr, wd):
    h, w = unary.shape[1:]
    best = np.inf
    for bits in itertools.product([False, True], repeat=h * w):
        best = min(best, mrf_energy(np.array(bits).reshape(h, w), unary, wr, wd))
    return best


@pytest.mark.parametrize("seed", range(25))
def test_cut_reaches_the_brute_force_minimum_energy_on_tiny_grids(seed):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 4)), int(rng.integers(1, 5))
    unary = rng.random((2, h, w)) * 10
    wr, wd = rng.random((h, w)) * 6, rng.random((h, w)) * 6
    if seed % 5 == 0:
        wr[:] = 0.0  # disconnected columns
    y = grid_cut(unary, wr, wd)
    assert y.shape == (h, w) and y.dtype == bool
    assert mrf_energy(y, unary, wr, wd) == pytest.approx(_brute_force_minimum(unary, wr, wd), rel=1e-9, abs=1e-9)


def test_weights_on_the_last_column_and_row_are_ignored():
    rng = np.random.default_rng(0)
    unary = rng.random((2, 3, 3))
    wr, wd = rng.random((3, 3)), rng.random((3, 3))
    wr2, wd2 = wr.copy(), wd.copy()
    wr2[:, -1] = 1e6
    wd2[-1, :] = 1e6
    np.testing.assert_array_equal(grid_cut(unary, wr, wd), grid_cut(unary, wr2, wd2))


def test_strong_smoothness_gives_one_label_and_none_gives_the_unary_argmin():
    rng = np.random.default_rng(1)
    unary = rng.random((2, 6, 7))
    y = grid_cut(unary, np.full((6, 7), 1e4), np.full((6, 7), 1e4))
    assert y.all() or not y.any()
    np.testing.assert_array_equal(grid_cut(unary, np.zeros((6, 7)), np.zeros((6, 7))), unary[0] < unary[1])


def test_a_single_pixel_takes_its_cheaper_label():
    assert grid_cut(np.array([[[1.0]], [[2.0]]]), np.zeros((1, 1)), np.zeros((1, 1))).tolist() == [[True]]


@pytest.mark.parametrize("args, message", [
    ((np.zeros((3, 2, 2)), np.zeros((2, 2)), np.zeros((2, 2))), r"unary must have shape \(2, h, w\)"),
    ((np.zeros((2, 2, 2)), np.zeros((2, 3)), np.zeros((2, 2))), r"w_right and w_down must have shape \(2, 2\)"),
    ((np.zeros((2, 2, 2)), -np.ones((2, 2)), np.zeros((2, 2))), r"pairwise weights must be >= 0"),
    ((np.full((2, 2, 2), np.nan), np.zeros((2, 2)), np.zeros((2, 2))), r"MRF terms must be finite"),
    ((np.zeros((2, 0, 2)), np.zeros((0, 2)), np.zeros((0, 2))), r"the lattice is empty"),
])
def test_bad_terms_are_rejected_with_a_clear_message(args, message):
    with pytest.raises(InputError, match=message):
        grid_cut(*args)


def test_lattice_edges_are_the_right_then_the_lower_neighbours_in_row_major_order():
    h, w = 3, 4
    want = [(r * w + c, r * w + c + 1) for r in range(h) for c in range(w - 1)] + \
        [(r * w + c, (r + 1) * w + c) for r in range(h - 1) for c in range(w)]
    i, j = lattice_edges(h, w)
    assert list(zip(i.tolist(), j.tolist())) == want
    assert lattice_edges(1, 1)[0].size == 0


def test_the_uint32_edges_handed_to_pymaxflow_are_the_lattice_edges():
    from aom_torch.segmentation.graphcut import _lattice_edges_u32

    for h, w in [(1, 1), (1, 6), (6, 1), (2, 2), (7, 13), (64, 33)]:
        for a, b in zip(lattice_edges(h, w), _lattice_edges_u32(h, w)):
            assert b.dtype == np.uint32 and b.flags.c_contiguous and not b.flags.writeable
            np.testing.assert_array_equal(a.astype(np.int64), b.astype(np.int64))


def test_the_direct_edge_loop_builds_the_graph_of_the_public_one():
    import maxflow

    from aom_torch.segmentation.graphcut import _add_edges

    rng = np.random.default_rng(5)
    h, w = 9, 11
    tl = rng.normal(0, 3, (h, w))
    nl = rng.random(h * (w - 1) + (h - 1) * w) * 2
    fgs, flows = [], []
    for direct in (True, False):
        g = maxflow.Graph[float](h * w, nl.size)
        ids = g.add_grid_nodes((h, w))
        if direct:
            _add_edges(g, h, w, nl)
        else:
            g.add_edges(*lattice_edges(h, w), nl, nl)
        g.add_grid_tedges(ids, tl, np.zeros((h, w)))
        flows.append(g.maxflow())
        fgs.append(~g.get_grid_segments(ids))
    assert flows[0] == flows[1] and 0 < fgs[0].sum() < h * w
    np.testing.assert_array_equal(fgs[0], fgs[1])
    np.testing.assert_array_equal(lattice_cut(tl, nl), fgs[1])


@pytest.mark.parametrize("seed", range(10))
def test_lattice_cut_reaches_the_brute_force_minimum_and_equals_grid_cut(seed):
    rng = np.random.default_rng(100 + seed)
    h, w = int(rng.integers(1, 4)), int(rng.integers(1, 5))
    unary = rng.random((2, h, w)) * 10
    wr, wd = rng.random((h, w)) * 6, rng.random((h, w)) * 6
    wr[:, -1] = 0.0
    wd[-1, :] = 0.0
    nlinks = np.concatenate([wr[:, :-1].reshape(-1), wd[:-1].reshape(-1)])
    y = lattice_cut(unary[1] - unary[0], nlinks)
    assert mrf_energy(y, unary, wr, wd) == pytest.approx(_brute_force_minimum(unary, wr, wd), rel=1e-9, abs=1e-9)
    np.testing.assert_array_equal(y, grid_cut(unary, wr, wd))


@pytest.mark.parametrize("args, message", [
    ((np.zeros((2, 3)), np.zeros(6)), r"nlinks of a 3x2 lattice must have shape \(7,\)"),
    ((np.zeros(3), np.zeros(2)), r"tlinks must be a non-empty \(h, w\) array"),
    ((np.zeros((2, 2)), -np.ones(4)), r"pairwise weights must be >= 0"),
    ((np.array([[np.inf, 0.0]]), np.ones(1)), r"MRF terms must be finite"),
])
def test_lattice_cut_rejects_bad_terms_with_a_clear_message(args, message):
    with pytest.raises(InputError, match=message):
        lattice_cut(*args)


def test_without_numba_the_cut_is_pymaxflows(monkeypatch):
    """``AOM_NUMBA=0`` (or no numba): ``lattice_cut`` builds PyMaxflow's graph, and its state
    recuts through PyMaxflow; the same segments as the compiled max-flow."""
    from aom_torch.segmentation import bk
    from aom_torch.segmentation.graphcut import lattice_recut

    rng = np.random.default_rng(12)
    h, w = 14, 17
    tl = rng.normal(0, 3, (h, w))
    nl = rng.random(h * (w - 1) + (h - 1) * w) * 2
    want = bk.lattice_cut(tl, nl) if bk.AVAILABLE else None
    monkeypatch.setattr(bk, "AVAILABLE", False)
    fg, state = lattice_cut(tl, nl, keep_graph=True)
    assert not isinstance(state, bk.LatticeState) and 0 < fg.sum() < fg.size
    if want is not None:
        np.testing.assert_array_equal(fg, want)
    extra = rng.normal(0, 3, (h, w))
    np.testing.assert_array_equal(lattice_recut(state, extra), lattice_cut(tl + extra, nl))
