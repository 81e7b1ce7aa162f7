"""Boykov-Kolmogorov max-flow on a 4-connected lattice, compiled (numba), without the GIL.

The same algorithm as PyMaxflow's (Boykov & Kolmogorov, PAMI 2004: two search trees grown from
the terminals, augmentation along the path where they meet, adoption of the orphans), written
for the lattice of :func:`~.graphcut.lattice_cut`: a node's four neighbours are found by index
arithmetic on a grid padded by one node on every side (the padding has no capacity, so no tree
ever enters it), and the residual capacities lie in one ``(n, 4)`` array (right, left, down, up;
the reverse of direction ``d`` is ``d ^ 1``). No per-node objects and no pointers, and the
kernel holds no GIL, so the cuts of several boxes can run in threads.

What it returns is what PyMaxflow's ``get_grid_segments`` returns after ``maxflow()``: the
nodes that can still reach the sink in the residual graph are background, all others (the
source tree and the free nodes) foreground. That set does not depend on which maximum flow was
found (it is the complement of the largest source side of a minimum cut), so the two
implementations agree wherever floating-point rounding leaves the same residual capacities
saturated (tests compare them box by box on simulated sequences).

A solved lattice can be solved again with extra t-links (:func:`lattice_recut`): the extra
capacities are added to the residual terminal capacities and the search starts again from
the terminals on the residual graph, which gives a maximum flow of the summed terms (the flow
already found stays valid), as PyMaxflow's ``maxflow(reuse_trees=True)`` does.
"""

from __future__ import annotations

import numpy as np

from aom_torch.core import jit

AVAILABLE = jit.AVAILABLE
"""Whether the compiled max-flow is used (numba installed and not disabled by ``AOM_NUMBA=0``)."""

_KERNELS = ("_build", "_add_t", "_push_back", "_push_front", "_solve", "_segments")

_TERMINAL = 4
_ORPHAN = 5
_NONE = -1


def _compile() -> None:
    jit.compile_kernels(globals(), _KERNELS)


def _build(tlinks, nlinks, rcap, tr):
    """Fill the padded residual capacities ``rcap`` ``(n, 4)`` and terminal capacities ``tr``
    ``(n,)`` (``n = (h + 2) (w + 2)``, zeroed by the caller) from :func:`~.graphcut.lattice_cut`'s
    terms: ``tr = tlinks`` (source minus sink capacity), symmetric n-links."""
    h, w = tlinks.shape
    w2 = w + 2
    for y in range(h):
        base = (y + 1) * w2 + 1
        for x in range(w):
            tr[base + x] = tlinks[y, x]
    nr = h * (w - 1)
    for y in range(h):
        base = (y + 1) * w2 + 1
        for x in range(w - 1):
            c = nlinks[y * (w - 1) + x]
            p = base + x
            rcap[p, 0] = c
            rcap[p + 1, 1] = c
    for y in range(h - 1):
        base = (y + 1) * w2 + 1
        for x in range(w):
            c = nlinks[nr + y * w + x]
            p = base + x
            rcap[p, 2] = c
            rcap[p + w2, 3] = c


def _add_t(extra, tr, w):
    """``tr += extra`` over the lattice's nodes (``extra`` ``(h, w)``)."""
    h = extra.shape[0]
    w2 = w + 2
    for y in range(h):
        base = (y + 1) * w2 + 1
        for x in range(w):
            tr[base + x] += extra[y, x]


def _push_back(buf, tail, size, v):
    """Append ``v`` to the circular buffer ``buf`` (``size`` slots); returns the new tail."""
    buf[tail] = v
    tail += 1
    return 0 if tail == size else tail


def _push_front(buf, head, size, v):
    """Prepend ``v`` to the circular buffer ``buf`` (``size`` slots); returns the new head."""
    head -= 1
    if head < 0:
        head = size - 1
    buf[head] = v
    return head


def _solve(rcap, tr, w):
    """Maximum flow from the source to the sink over the padded lattice (``rcap`` and ``tr`` are
    updated to the residual graph); returns the per-node tree: 1 source, 2 sink, 0 free.

    Per node: ``parent`` the direction of its parent (0-3), 4 a terminal, 5 an orphan, -1 free;
    ``sink`` its tree; ``ts`` / ``dist`` the time stamp and distance to the terminal of BK's
    heuristics. An edge from the source tree's node ``p`` to ``q`` in direction ``d`` has the
    residual ``rcap[p, d]``; the sink tree grows along the edges into it (``rcap[q, d ^ 1]``)."""
    n = tr.size
    w2 = w + 2
    off = np.array([1, -1, w2, -w2], dtype=np.int64)
    parent = np.full(n, -1, dtype=np.int8)
    sink = np.zeros(n, dtype=np.bool_)
    ts = np.zeros(n, dtype=np.int32)
    dist = np.zeros(n, dtype=np.int32)
    inq = np.zeros(n, dtype=np.bool_)
    qn = n + 1
    queue = np.empty(qn, dtype=np.int32)  # circular FIFO of active nodes (each at most once)
    qh = 0
    qt = 0
    orph = np.empty(qn, dtype=np.int32)   # circular deque of orphans (each at most once)
    oh = 0
    ot = 0
    for p in range(n):
        if tr[p] != 0:
            parent[p] = 4
            sink[p] = tr[p] < 0
            dist[p] = 1
            inq[p] = True
            qt = _push_back(queue, qt, qn, p)
    time = 0
    current = -1
    while True:
        # the next active node (the current one again after an augmentation)
        i = -1
        if current >= 0 and parent[current] != -1:
            i = current
        else:
            current = -1
            while qh != qt:
                j = queue[qh]
                qh += 1
                if qh == qn:
                    qh = 0
                inq[j] = False
                if parent[j] != -1:
                    i = j
                    break
            if i < 0:
                break
        # growth of i's tree
        si = sink[i]
        ap = -1  # the meeting edge: from ap (source side) in direction ad to aq (sink side)
        ad = 0
        for d in range(4):
            q = i + off[d]
            c = rcap[q, d ^ 1] if si else rcap[i, d]
            if c > 0:
                if parent[q] == -1:
                    sink[q] = si
                    parent[q] = d ^ 1
                    ts[q] = ts[i]
                    dist[q] = dist[i] + 1
                    if not inq[q]:
                        inq[q] = True
                        qt = _push_back(queue, qt, qn, q)
                elif sink[q] != si:
                    if si:
                        ap = q
                        ad = d ^ 1
                    else:
                        ap = i
                        ad = d
                    break
                elif ts[q] <= ts[i] and dist[q] > dist[i]:
                    parent[q] = d ^ 1
                    ts[q] = ts[i]
                    dist[q] = dist[i] + 1
        time += 1
        if ap < 0:
            current = -1
            continue
        current = i
        aq = ap + off[ad]
        # bottleneck: the meeting edge, the source side up to its root, the sink side down to its
        b = rcap[ap, ad]
        k = ap
        while parent[k] != 4:
            pd = parent[k]
            j = k + off[pd]
            c = rcap[j, pd ^ 1]
            if c < b:
                b = c
            k = j
        if tr[k] < b:
            b = tr[k]
        k = aq
        while parent[k] != 4:
            pd = parent[k]
            c = rcap[k, pd]
            if c < b:
                b = c
            k = k + off[pd]
        if -tr[k] < b:
            b = -tr[k]
        # augmentation; nodes whose edge to their parent (or terminal) saturates become orphans
        rcap[aq, ad ^ 1] += b
        rcap[ap, ad] -= b
        k = ap
        while parent[k] != 4:
            pd = parent[k]
            j = k + off[pd]
            rcap[k, pd] += b
            rcap[j, pd ^ 1] -= b
            if rcap[j, pd ^ 1] == 0:
                parent[k] = 5
                oh = _push_front(orph, oh, qn, k)
            k = j
        tr[k] -= b
        if tr[k] == 0:
            parent[k] = 5
            oh = _push_front(orph, oh, qn, k)
        k = aq
        while parent[k] != 4:
            pd = parent[k]
            j = k + off[pd]
            rcap[j, pd ^ 1] += b
            rcap[k, pd] -= b
            if rcap[k, pd] == 0:
                parent[k] = 5
                oh = _push_front(orph, oh, qn, k)
            k = j
        tr[k] += b
        if tr[k] == 0:
            parent[k] = 5
            oh = _push_front(orph, oh, qn, k)
        # adoption
        time += 1
        while oh != ot:
            o = orph[oh]
            oh += 1
            if oh == qn:
                oh = 0
            s = sink[o]
            dmin = 1 << 30
            best = -1
            for d in range(4):
                j = o + off[d]
                # a residual edge from j into o (source tree) or from o into j (sink tree)
                c = rcap[o, d] if s else rcap[j, d ^ 1]
                if c > 0 and parent[j] != -1 and sink[j] == s:
                    # the origin of j: a terminal (valid) or an orphan (not)
                    dd = 0
                    k = j
                    ok = True
                    while True:
                        if ts[k] == time:
                            dd += dist[k]
                            break
                        a = parent[k]
                        dd += 1
                        if a == 4:
                            ts[k] = time
                            dist[k] = 1
                            break
                        if a == 5:
                            ok = False
                            break
                        k = k + off[a]
                    if ok:
                        if dd < dmin:
                            best = d
                            dmin = dd
                        k = j
                        while ts[k] != time:
                            ts[k] = time
                            dist[k] = dd
                            dd -= 1
                            k = k + off[parent[k]]
            if best >= 0:
                parent[o] = best
                ts[o] = time
                dist[o] = dmin + 1
            else:
                # o becomes free: its tree's neighbours with a residual edge to it become active,
                # its children orphans
                for d in range(4):
                    j = o + off[d]
                    a = parent[j]
                    if a != -1 and sink[j] == s:
                        c = rcap[o, d] if s else rcap[j, d ^ 1]
                        if c > 0 and not inq[j]:
                            inq[j] = True
                            qt = _push_back(queue, qt, qn, j)
                        if a != 4 and a != 5 and j + off[a] == o:
                            parent[j] = 5
                            ot = _push_back(orph, ot, qn, j)
                parent[o] = -1
    tree = np.zeros(n, dtype=np.int8)
    for p in range(n):
        if parent[p] != -1:
            tree[p] = 2 if sink[p] else 1
    return tree


def _segments(tree, h, w, fg):
    """``fg[y, x]`` = not in the sink tree (PyMaxflow: free nodes are on the source side)."""
    w2 = w + 2
    for y in range(h):
        base = (y + 1) * w2 + 1
        for x in range(w):
            fg[y, x] = tree[base + x] != 2


class LatticeState:
    """A solved lattice (residual capacities), for :func:`lattice_recut`."""

    __slots__ = ("h", "w", "rcap", "tr")

    def __init__(self, h: int, w: int, rcap: np.ndarray, tr: np.ndarray) -> None:
        self.h, self.w, self.rcap, self.tr = h, w, rcap, tr

    @property
    def shape(self) -> tuple[int, int]:
        return (self.h, self.w)


def lattice_cut(tlinks: np.ndarray, nlinks: np.ndarray, keep_graph: bool = False):
    """:func:`~.graphcut.lattice_cut` by the compiled max-flow (checked inputs: the caller's).

    Returns the ``(h, w)`` bool foreground, and with ``keep_graph`` a :class:`LatticeState`."""
    _compile()
    h, w = tlinks.shape
    n = (h + 2) * (w + 2)
    rcap = np.zeros((n, 4), dtype=np.float64)
    tr = np.zeros(n, dtype=np.float64)
    _build(np.ascontiguousarray(tlinks, dtype=np.float64), np.ascontiguousarray(nlinks, dtype=np.float64), rcap, tr)
    tree = _solve(rcap, tr, w)
    fg = np.empty((h, w), dtype=bool)
    _segments(tree, h, w, fg)
    return (fg, LatticeState(h, w, rcap, tr)) if keep_graph else fg


def lattice_recut(state: LatticeState, extra_tlinks: np.ndarray) -> np.ndarray:
    """:func:`~.graphcut.lattice_recut` on a :class:`LatticeState` (updated in place)."""
    _compile()
    _add_t(np.ascontiguousarray(extra_tlinks, dtype=np.float64), state.tr, state.w)
    tree = _solve(state.rcap, state.tr, state.w)
    fg = np.empty((state.h, state.w), dtype=bool)
    _segments(tree, state.h, state.w, fg)
    return fg


def warm_up() -> None:
    """Compile (or load from numba's cache) and run the kernels once on a tiny lattice."""
    if not AVAILABLE:
        return
    fg, st = lattice_cut(np.array([[5.0, -0.5, -5.0]]), np.array([1.0, 1.0]), keep_graph=True)
    lattice_recut(st, np.array([[0.0, 9.0, 0.0]]))
