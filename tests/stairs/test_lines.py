import itertools

import numpy as np
import pytest

from aom_torch.stairs.lines import dominant_slope, merge_collinear, segment_angles, vertical_overlap_set


def test_angles_of_horizontal_vertical_and_diagonal_segments():
    a = segment_angles(np.array([[0, 0, 10, 0], [10, 0, 0, 0], [0, 0, 0, 10], [0, 10, 10, 0]]))
    np.testing.assert_allclose(a, [0, 0, 90, 135])


def test_collinear_pieces_with_a_small_gap_become_one_segment():
    out = merge_collinear(np.array([[0, 100, 50, 100], [60, 101, 120, 101], [130, 100, 200, 100.5]]),
                          max_gap=15)
    assert out.shape == (1, 4)
    xs = sorted([out[0, 0], out[0, 2]])
    assert xs[0] == pytest.approx(0, abs=0.6) and xs[1] == pytest.approx(200, abs=0.6)
    assert abs(out[0, 1] - 100.5) < 1.5 and abs(out[0, 3] - 100.5) < 1.5


def test_parallel_lines_a_step_apart_and_far_gaps_stay_apart():
    lines = np.array([[0, 100, 100, 100], [0, 110, 100, 110], [300, 100, 400, 100]])
    assert len(merge_collinear(lines, max_distance=3, max_gap=40)) == 3
    assert len(merge_collinear(lines[:1])) == 1 and merge_collinear(np.zeros((0, 4))).shape == (0, 4)


def _slow_merge_groups(seg, max_angle, max_dist, max_gap):
    """Loop version of the pairwise test of merge_collinear and its transitive closure."""
    n = len(seg)
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            i = parent[i]
        return i

    def test(i, j):
        p, q = seg[i, :2], seg[i, 2:]
        L = np.linalg.norm(q - p)
        u = (q - p) / L
        nrm = np.array([-u[1], u[0]])
        ai = np.degrees(np.arctan2(u[1], u[0])) % 180
        pj, qj = seg[j, :2], seg[j, 2:]
        aj = np.degrees(np.arctan2(*(qj - pj)[::-1])) % 180
        da = abs((ai - aj + 90) % 180 - 90)
        dist = max(abs(nrm @ (pj - p)), abs(nrm @ (qj - p)))
        t = sorted([u @ (pj - p), u @ (qj - p)])
        gap = max(t[0] - L, -t[1])
        return da <= max_angle, dist <= max_dist, gap <= max_gap

    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            a1, d1, g1 = test(i, j)
            a2, d2, g2 = test(j, i)
            if a1 and d1 and d2 and g1 and g2:
                parent[find(i)] = find(j)
    return len({find(i) for i in range(n)})


@pytest.mark.parametrize("seed", range(25))
def test_merge_matches_a_loop_version_on_random_segment_sets(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    y = rng.choice([50.0, 52.0, 80.0], n) + rng.normal(0, 0.7, n)
    x0 = rng.uniform(0, 200, n)
    seg = np.stack([x0, y, x0 + rng.uniform(20, 80, n), y + rng.normal(0, 1.0, n)], 1)
    got = merge_collinear(seg, 3.0, 3.0, 20.0)
    assert len(got) == _slow_merge_groups(seg, 3.0, 3.0, 20.0)


def test_dominant_slope_picks_the_parallel_family_even_across_the_0_180_wrap():
    lines = np.array([[0, 0, 100, -3], [0, 20, 100, 23], [0, 40, 100, 38], [0, 60, 100, 61],  # ~ +-2 deg
                      [10, 0, 10, 100], [30, 0, 31, 100], [50, 0, 150, 100]])
    mask, centre = dominant_slope(lines, 10.0)
    assert mask.tolist() == [True] * 4 + [False] * 3
    assert centre in (0.0,) or centre > 175 or centre < 5


def test_dominant_slope_of_nothing():
    mask, centre = dominant_slope(np.zeros((0, 4)))
    assert mask.shape == (0,) and np.isnan(centre)


@pytest.mark.parametrize("seed", range(20))
def test_vertical_overlap_set_is_the_largest_set_with_a_common_column(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 9))
    x0 = rng.integers(0, 100, n).astype(float)
    x1 = x0 + rng.integers(1, 60, n)
    seg = np.stack([x0, np.arange(n) * 10.0, x1, np.arange(n) * 10.0], 1)
    best = 0
    for k in range(n, 0, -1):
        if any(max(x0[list(c)]) <= min(x1[list(c)]) for c in itertools.combinations(range(n), k)):
            best = k
            break
    s = vertical_overlap_set(seg)
    assert s.mask.sum() == best
    assert s.window[0] <= s.window[1]
    sel = seg[s.mask]
    assert np.all(sel[:, 0] <= s.window[0]) and np.all(sel[:, 2] >= s.window[1])
