"""Binary MRF energy minimisation on a 4-connected lattice: Boykov-Kolmogorov max-flow, compiled
(:mod:`.bk`, numba, no GIL held) where numba is available, else PyMaxflow's grid API.

Both return the same segments (the nodes that can reach the sink in the residual graph are
background; that set does not depend on the maximum flow found): identical on every box of
the simulated sequences the tests and benchmarks segment. The PyMaxflow path:

The energy (eq. 2.2) of a labelling ``y`` (True = foreground) is::

    E(y) = sum_i unary[y_i, i] + sum_{i -> right(i)} w_right_i [y_i != y_right(i)]
                               + sum_{i -> down(i)}  w_down_i  [y_i != y_down(i)]

It is built in one call per array (``add_grid_nodes``; ``add_edges`` with the node pairs of
:func:`lattice_edges`, cached per lattice size, and the flat weight vector; ``add_grid_tedges``)
and solved by Boykov-Kolmogorov max-flow: no Python loop over pixels. :func:`lattice_cut` takes
the terms in that form directly (the fast path of :mod:`.cpu_terms`); :func:`grid_cut` takes
the ``(2, h, w)`` unary and ``(h, w)`` right / lower weight arrays and reshapes them.

Construction: the source side is foreground. A node that ends on the sink side (background)
cuts its source link, so the source capacity is the cost of the background label and the sink
capacity the cost of the foreground label (both minus their minimum, which changes E by a
constant only).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from aom_torch.core.errors import InputError
from aom_torch.segmentation import bk


def _maxflow():
    try:
        import maxflow
    except ImportError:  # pragma: no cover - depends on the installation
        raise ImportError("the graph cut needs PyMaxflow: pip install 'aom-torch[seg]'") from None
    return maxflow


def _check(unary: np.ndarray, w_right: np.ndarray, w_down: np.ndarray) -> tuple[int, int]:
    if unary.ndim != 3 or unary.shape[0] != 2:
        raise InputError(f"unary must have shape (2, h, w), got {unary.shape}")
    h, w = unary.shape[1:]
    if w_right.shape != (h, w) or w_down.shape != (h, w):
        raise InputError(f"w_right and w_down must have shape ({h}, {w}), got {w_right.shape} and {w_down.shape}")
    if h == 0 or w == 0:
        raise InputError(f"the lattice is empty ({w}x{h})")
    return h, w


@lru_cache(maxsize=16)
def _zeros(shape: tuple[int, int]) -> np.ndarray:
    """Read-only float64 zeros: the sink capacities when the t-links are given signed."""
    z = np.zeros(shape, dtype=np.float64)
    z.flags.writeable = False
    return z


@lru_cache(maxsize=16)
def lattice_edges(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Node pairs of the 4-lattice of an ``h x w`` grid (node id ``r * w + c``): the ``h (w - 1)``
    right edges in row-major order, then the ``(h - 1) w`` lower edges. Read-only int32 arrays."""
    ids = np.arange(h * w, dtype=np.int32).reshape(h, w)
    i = np.concatenate([ids[:, :-1].reshape(-1), ids[:-1].reshape(-1)])
    j = np.concatenate([ids[:, 1:].reshape(-1), ids[1:].reshape(-1)])
    i.flags.writeable = j.flags.writeable = False
    return i, j


@lru_cache(maxsize=16)
def _lattice_edges_u32(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`lattice_edges` as the contiguous uint32 vectors PyMaxflow's edge loop reads (read-only;
    the PyMaxflow path, which runs where numba, and so :mod:`.bk`, is missing).

    Built straight in uint32 (boxes rarely repeat a size, so the cache seldom hits): the right
    edges start at every node but the last column's and end one further, the lower edges start
    at the first ``(h - 1) w`` nodes and end ``w`` further.
    """
    nr = h * (w - 1)
    i = np.empty(nr + (h - 1) * w, dtype=np.uint32)
    if nr:
        i[:nr].reshape(h, w - 1)[...] = np.arange(h * w, dtype=np.uint32).reshape(h, w)[:, :-1]
    i[nr:] = np.arange((h - 1) * w, dtype=np.uint32)
    j = i + np.uint32(1)
    j[nr:] += np.uint32(w - 1)
    i.flags.writeable = j.flags.writeable = False
    return i, j


def _add_edges(g, h: int, w: int, nlinks: np.ndarray) -> None:
    """``g.add_edges`` of the lattice's edges with symmetric weights ``nlinks``, in that order.

    ``Graph.add_edges`` converts its four arguments (``astype`` + ``flatten``: four copies per
    call) and hands them to ``_add_edges``; the node pairs are the same for every box of a size,
    so they are converted once (:func:`_lattice_edges_u32`) and the weights are passed as they
    are (float64, contiguous). Same edges, same order, so the same graph.
    """
    add = getattr(g, "_add_edges", None)
    if add is None or nlinks.dtype != np.float64 or not nlinks.flags.c_contiguous:  # pragma: no cover - other PyMaxflow
        i, j = lattice_edges(h, w)
        g.add_edges(i, j, nlinks, nlinks)
        return
    i, j = _lattice_edges_u32(h, w)
    try:
        add(i, j, nlinks, nlinks)
    except (TypeError, ValueError):  # pragma: no cover - a PyMaxflow whose private loop takes other types
        i, j = lattice_edges(h, w)
        g.add_edges(i, j, nlinks, nlinks)


def lattice_cut(tlinks: np.ndarray, nlinks: np.ndarray, keep_graph: bool = False):
    """Minimum cut of a lattice given as t-links and a flat n-link vector (the fast form).

    Args:
        tlinks: ``(h, w)`` float64, ``cost(background) - cost(foreground)`` of each site.
        nlinks: ``(h (w - 1) + (h - 1) w,)`` float64 >= 0, the weights of the edges of
            :func:`lattice_edges`, in that order.
        keep_graph: also return the solved graph, for :func:`grid_recut`.
    Returns:
        ``(h, w)`` bool, True = foreground (and the graph state with ``keep_graph``).

    >>> lattice_cut(np.array([[5.0, -0.5, -5.0]]), np.array([1.0, 1.0])).astype(int).tolist()
    [[1, 0, 0]]
    """
    if tlinks.ndim != 2 or tlinks.size == 0:
        raise InputError(f"tlinks must be a non-empty (h, w) array, got shape {tlinks.shape}")
    h, w = tlinks.shape
    m = h * (w - 1) + (h - 1) * w
    if nlinks.shape != (m,):
        raise InputError(f"nlinks of a {w}x{h} lattice must have shape ({m},), got {nlinks.shape}")
    # a sum is finite iff every term is (inf - inf and NaN give NaN): two reductions, no masks
    if not np.isfinite(float(tlinks.sum()) + float(nlinks.sum())):
        raise InputError("MRF terms must be finite")
    if m and nlinks.min() < 0:
        raise InputError("pairwise weights must be >= 0")
    if bk.AVAILABLE:  # the compiled max-flow: the same segments, no GIL held
        return bk.lattice_cut(tlinks, nlinks, keep_graph)
    return pymaxflow_cut(tlinks, nlinks, keep_graph)


def pymaxflow_cut(tlinks: np.ndarray, nlinks: np.ndarray, keep_graph: bool = False):
    """:func:`lattice_cut` by PyMaxflow (inputs checked by the caller): the path without numba,
    and the reference of :mod:`.bk`'s tests."""
    h, w = tlinks.shape
    m = nlinks.size
    g = _maxflow().Graph[float](h * w, m)
    ids = g.add_grid_nodes((h, w))
    if m:
        _add_edges(g, h, w, nlinks)
    # t-link weights may be negative (Boykov-Kolmogorov: source minus sink capacity is what counts)
    g.add_grid_tedges(ids, tlinks, _zeros((h, w)))
    g.maxflow()
    fg = ~g.get_grid_segments(ids)
    return (fg, (g, ids)) if keep_graph else fg


def grid_cut(unary: np.ndarray, w_right: np.ndarray, w_down: np.ndarray, keep_graph: bool = False):
    """Minimum-energy binary labelling of a lattice.

    Args:
        unary: ``(2, h, w)`` cost of foreground (0) and background (1) at each site.
        w_right: ``(h, w)`` weight of the edge to the right neighbour (last column ignored).
        w_down: ``(h, w)`` weight of the edge to the lower neighbour (last row ignored).
            Weights must be >= 0 (a submodular energy).
        keep_graph: also return the solved graph, for :func:`grid_recut`.
    Returns:
        ``(h, w)`` bool, True = foreground (and the graph state with ``keep_graph``).

    >>> u = np.zeros((2, 1, 3)); u[1, 0, 0] = 5.0; u[0, 0, 1:] = 0.5, 5.0   # fg left, bg right
    >>> grid_cut(u, np.full((1, 3), 1.0), np.zeros((1, 3))).astype(int).tolist()
    [[1, 0, 0]]
    """
    h, w = _check(unary, w_right, w_down)
    unary = np.asarray(unary)
    wr = np.asarray(w_right)[:, :-1]
    wd = np.asarray(w_down)[:-1, :]
    nlinks = np.concatenate([wr.reshape(-1), wd.reshape(-1)]).astype(np.float64, copy=False)
    # t-links: cost of the other label minus the smaller cost (one of the two is 0)
    return lattice_cut(unary[1].astype(np.float64) - unary[0], nlinks, keep_graph)


def grid_recut(state, extra_unary: np.ndarray) -> np.ndarray:
    """Add ``extra_unary`` (``(2, h, w)``, same layout as ``unary``) to a graph solved by
    :func:`grid_cut` with ``keep_graph=True`` and solve again, reusing its search trees
    (Kohli-Torr dynamic graph cut: only the changed t-links are re-augmented). The result is
    the minimum of the summed energy, as a fresh :func:`grid_cut` of ``unary + extra_unary``.

    >>> u = np.zeros((2, 1, 3)); u[1, 0, 0] = 5.0; u[0, 0, 1:] = 0.5, 5.0
    >>> fg, st = grid_cut(u, np.full((1, 3), 1.0), np.zeros((1, 3)), keep_graph=True)
    >>> e = np.zeros((2, 1, 3)); e[1, 0, 1] = 9.0      # the middle site now prefers foreground
    >>> grid_recut(st, e).astype(int).tolist()
    [[1, 1, 0]]
    """
    shape = _state_shape(state)
    if extra_unary.shape != (2,) + shape:
        raise InputError(f"extra_unary must have shape (2, {shape[0]}, {shape[1]}), got {extra_unary.shape}")
    return lattice_recut(state, extra_unary[1].astype(np.float64) - extra_unary[0])


def _state_shape(state) -> tuple[int, int]:
    """``(h, w)`` of a solved lattice: a :class:`~.bk.LatticeState` or PyMaxflow's ``(graph, ids)``."""
    return state.shape if isinstance(state, bk.LatticeState) else state[1].shape


def lattice_recut(state, extra_tlinks: np.ndarray) -> np.ndarray:
    """:func:`grid_recut` with the extra term in t-link form: ``(h, w)`` float64
    ``extra(background) - extra(foreground)``."""
    shape = _state_shape(state)
    if extra_tlinks.shape != shape:
        raise InputError(f"extra_tlinks must have shape {shape}, got {extra_tlinks.shape}")
    if not np.isfinite(float(extra_tlinks.sum())):
        raise InputError("MRF terms must be finite")
    if isinstance(state, bk.LatticeState):
        return bk.lattice_recut(state, extra_tlinks)
    g, ids = state
    g.add_grid_tedges(ids, extra_tlinks, _zeros(ids.shape))
    g.mark_grid_nodes(ids)
    g.maxflow(reuse_trees=True)
    return ~g.get_grid_segments(ids)


def mrf_energy(labels: np.ndarray, unary: np.ndarray, w_right: np.ndarray, w_down: np.ndarray) -> float:
    """Energy of a labelling (True = foreground) under the terms of :func:`grid_cut`."""
    _check(unary, w_right, w_down)
    y = np.asarray(labels, dtype=bool)
    e = np.where(y, unary[0], unary[1]).sum()
    e += (w_right[:, :-1] * (y[:, :-1] != y[:, 1:])).sum()
    e += (w_down[:-1, :] * (y[:-1, :] != y[1:, :])).sum()
    return float(e)
