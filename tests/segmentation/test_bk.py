"""The compiled Boykov-Kolmogorov max-flow (segmentation.bk) against PyMaxflow and a brute force."""

from __future__ import annotations

import itertools
import threading

import numpy as np
import pytest

from aom_torch.segmentation import bk
from aom_torch.segmentation.graphcut import lattice_cut, lattice_recut, pymaxflow_cut

pytestmark = pytest.mark.skipif(not bk.AVAILABLE, reason="needs numba (AOM_NUMBA not 0)")


def _energy(fg, tl, nl):
    h, w = tl.shape
    nr = h * (w - 1)
    r, d = nl[:nr].reshape(h, w - 1), nl[nr:].reshape(h - 1, w)
    return float(np.where(fg, 0.0, tl).sum() + (r * (fg[:, 1:] != fg[:, :-1])).sum()
                 + (d * (fg[1:] != fg[:-1])).sum())


def _lattice(rng, h, w, integer):
    m = h * (w - 1) + (h - 1) * w
    if integer:  # exact arithmetic: many ties, one answer
        return rng.integers(-6, 7, (h, w)).astype(np.float64), rng.integers(0, 4, m).astype(np.float64)
    return rng.normal(0, 3, (h, w)), rng.uniform(0, 3, m)


@pytest.mark.parametrize("integer", [True, False])
def test_cut_and_recut_equal_pymaxflow_on_random_lattices(integer):
    rng = np.random.default_rng(7 if integer else 8)
    sizes = [(1, 1), (1, 9), (9, 1), (2, 2)] + [tuple(int(v) for v in rng.integers(1, 40, 2)) for _ in range(60)]
    for h, w in sizes:
        tl, nl = _lattice(rng, h, w, integer)
        fa, sa = pymaxflow_cut(tl, nl, keep_graph=True)
        fb, sb = bk.lattice_cut(tl, nl, keep_graph=True)
        np.testing.assert_array_equal(fb, fa, err_msg=f"{h}x{w}")
        extra = (rng.integers(-5, 6, (h, w)).astype(np.float64) if integer else rng.normal(0, 3, (h, w)))
        ra = lattice_recut(sa, extra)
        rb = lattice_recut(sb, extra)  # dispatches on the state's type
        assert isinstance(sb, bk.LatticeState)
        np.testing.assert_array_equal(rb, ra, err_msg=f"{h}x{w} recut")
        np.testing.assert_array_equal(rb, pymaxflow_cut(tl + extra, nl), err_msg=f"{h}x{w} recut vs fresh")


@pytest.mark.parametrize("seed", range(15))
def test_cut_reaches_the_brute_force_minimum(seed):
    rng = np.random.default_rng(300 + seed)
    h, w = int(rng.integers(1, 4)), int(rng.integers(1, 5))
    tl, nl = _lattice(rng, h, w, integer=False)
    fg = bk.lattice_cut(tl, nl)
    best = min(_energy(np.array(b).reshape(h, w), tl, nl) for b in itertools.product([False, True], repeat=h * w))
    assert _energy(fg, tl, nl) == pytest.approx(best, rel=1e-12, abs=1e-12)


def test_free_nodes_are_foreground_as_in_pymaxflow():
    tl = np.array([[1.0, 0.0, -1.0, 0.0]])
    nl = np.array([0.0, 0.0, 0.0])  # no edges: the zero-capacity nodes stay free
    np.testing.assert_array_equal(bk.lattice_cut(tl, nl), pymaxflow_cut(tl, nl))
    assert bk.lattice_cut(tl, nl).tolist() == [[True, True, False, True]]


def test_real_box_terms_give_pymaxflows_masks(hand_scene_terms):
    for tl, nl in hand_scene_terms:
        fa, sa = pymaxflow_cut(tl, nl, keep_graph=True)
        fb, sb = lattice_cut(tl, nl, keep_graph=True)
        assert 0 < fb.sum() < fb.size
        np.testing.assert_array_equal(fb, fa)
        extra = np.where(fa, 40.0, -40.0)[::-1].copy()  # a refinement-like change of the t-links
        np.testing.assert_array_equal(lattice_recut(sb, extra), lattice_recut(sa, extra))


def test_cuts_in_threads_give_the_masks_of_one_thread(hand_scene_terms):
    want = [bk.lattice_cut(tl, nl) for tl, nl in hand_scene_terms]
    got: list = [None] * len(want)

    def run(k):
        got[k] = bk.lattice_cut(*hand_scene_terms[k])

    threads = [threading.Thread(target=run, args=(k,)) for k in range(len(want))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(want, got):
        np.testing.assert_array_equal(a, b)


@pytest.fixture(scope="module")
def hand_scene_terms(tiny_osh):
    """The t-links and n-links of the MRF segmenter (CPU terms) on hand-made RGB-D scenes, half
    of them with an occluder across the object."""
    from aom_torch.segmentation.mrf import MRFSegmenter

    from .conftest import make_scene

    rng = np.random.default_rng(11)
    seg = MRFSegmenter(tiny_osh)
    out = []
    for k in range(6):
        s = make_scene(rng, occluder=bool(k % 2))
        _, _, tl, nl = seg.box_terms_of(s.frame, s.box, seg.class_index("chair"))
        out.append((np.asarray(tl, np.float64), np.asarray(nl, np.float64)))
    return out
