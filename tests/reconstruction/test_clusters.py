"""Main connected component of a view: the 26-connectivity and the size rule on known clouds."""

import numpy as np
import pytest

from aom_torch.reconstruction.clusters import depth_segments, main_component


def test_two_touching_blocks_are_one_component_and_a_far_one_is_dropped():
    g = np.stack(np.meshgrid(*[np.arange(10) * 0.01] * 3, indexing="ij"), -1).reshape(-1, 3)
    a, b = g, g + [0.1, 0.1, 0.1]          # diagonal neighbours on the 4 cm grid: 26-connected
    far = g[:100] + [2.0, 0, 0]            # 100 points: under a quarter of the 2000 above
    keep = main_component(np.concatenate([a, b, far]), 0.04, 2)
    assert keep[:2000].all() and not keep[2000:].any()
    assert main_component(np.zeros((0, 3))).shape == (0,)
    assert main_component(np.array([[0.0, 0, 0]]), 0.04, 2).all()   # too sparse to judge: all kept


def test_depth_segments_follow_a_slanted_surface_and_cut_at_a_step():
    from aom_torch.reconstruction.clusters import depth_segments

    h, w = 60, 80
    z = np.tile(1.5 + 0.004 * np.arange(w), (h, 1))      # oblique plane: 4 mm a pixel at 1.5-1.8 m
    z[:, 50:] += 0.25                                     # a step of 25 cm: another surface
    z[10, 5] = 0.0                                        # invalid pixels connect nothing
    mask = np.ones((h, w), bool)
    labels, num = depth_segments(z, mask)
    assert num == 2 and labels[10, 5] == -1
    left, right = labels[:, :50][labels[:, :50] >= 0], labels[:, 50:]
    assert len(np.unique(left)) == 1 and len(np.unique(right)) == 1
    assert labels[0, 0] != labels[0, 79]
    # the threshold grows with z^2 (Kinect noise): the same 6 cm step is an edge at 1 m, not at 3 m
    for base, split in ((1.0, True), (3.0, False)):
        zz = np.full((h, w), base)
        zz[:, 40:] += 0.06
        assert (depth_segments(zz, mask)[1] == 2) == split


def test_view_pixels_keeps_the_near_object_not_the_wall_behind_it():
    from aom_torch.reconstruction.clusters import view_pixels

    depth = np.full((100, 100), 3.0)                      # a wall filling the view ...
    depth[30:90, 30:70] = 2.5                             # ... and an object 0.5 m in front of it
    mask = np.zeros((100, 100), bool)
    mask[20:95, 20:80] = True                             # the mask of its box: 2400 + 2100 wall pixels
    keep = view_pixels(depth, mask, box=(20, 20, 80, 95), focal=525.0)
    assert keep.sum() == 2400 and (depth[keep] == 2.5).all()
    assert view_pixels(depth, mask).sum() == 4500         # without the box: both (in parts past an occluder)


def _glass_bottle_view():
    """A glass bottle's box before a wall: the glass has no depth but where the wall shows through
    it (the upper third), and the label is a 3 x 4 px patch 0.5 m in front of the wall."""
    depth = np.full((60, 60), 3.0)                        # the wall, running on around the box
    box = (25, 10, 35, 40)                                # 10 x 30 px
    depth[20:40, 25:35] = 0.0                             # the glass: no depth ...
    depth[26:29, 28:32] = 2.5                             # ... but at the label
    mask = np.zeros((60, 60), bool)
    mask[10:40, 25:35] = True
    return depth, mask, box


def test_view_pixels_drops_the_wall_seen_through_a_glass_bottle():
    from aom_torch.reconstruction.clusters import view_pixels

    depth, mask, box = _glass_bottle_view()
    keep = view_pixels(depth, mask, box=box, focal=262.0)
    assert keep.sum() == 12 and (depth[keep] == 2.5).all()   # the label, not the 100 wall pixels
    # rule 5 off: rule 2 takes the wall (the largest segment), rules 3-4 drop the label
    old = view_pixels(depth, mask, box=box, focal=262.0, through=0.0)
    assert old.sum() == 100 and (depth[old] == 3.0).all()


def test_view_pixels_keeps_a_large_object_behind_a_small_occluder_far_in_front():
    from aom_torch.reconstruction.clusters import view_pixels

    depth = np.full((100, 120), 4.0)                      # the wall
    depth[20:80, 20:90] = 3.0                             # a sofa, its surface running on past the box's right edge
    depth[40:50, 40:50] = 1.5                             # a small undetected occluder 1.5 m in front of it
    mask = np.zeros((100, 120), bool)
    mask[20:80, 20:80] = True
    box = (20, 20, 80, 80)
    keep = view_pixels(depth, mask, box=box, focal=525.0)
    # the sofa runs on into the band over less than its own pixels: not background, kept as before
    assert keep.sum() == 3500 and (depth[keep] == 3.0).all()
    assert (keep == view_pixels(depth, mask, box=box, focal=525.0, through=0.0)).all()


def _bfs_segments(depth, mask, jump, jump_z2):
    """Reference: breadth-first search over 8-neighbours, one pixel at a time."""
    h, w = depth.shape
    lab = np.full((h, w), -1)
    n = 0
    for sy in range(h):
        for sx in range(w):
            if lab[sy, sx] >= 0 or not mask[sy, sx] or depth[sy, sx] <= 0:
                continue
            lab[sy, sx] = n
            todo = [(sy, sx)]
            while todo:
                y, x = todo.pop()
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        yy, xx = y + dy, x + dx
                        if not (0 <= yy < h and 0 <= xx < w) or lab[yy, xx] >= 0 or not mask[yy, xx]:
                            continue
                        z1, z2 = depth[y, x], depth[yy, xx]
                        if z2 > 0 and abs(z1 - z2) <= jump + jump_z2 * min(z1, z2) ** 2:
                            lab[yy, xx] = n
                            todo.append((yy, xx))
            n += 1
    return lab, n


def test_depth_segments_equal_a_breadth_first_search():
    rng = np.random.default_rng(0)
    for _ in range(60):
        h, w = rng.integers(1, 25, 2)
        q = rng.choice([2.0, 10.0, 50.0])                  # coarse depths: many steps near the threshold
        depth = np.round(rng.uniform(0.5, 4.0, (h, w)) * q) / q
        depth[rng.random((h, w)) < 0.2] = 0.0
        mask = rng.random((h, w)) < rng.uniform(0.3, 1.0)
        labels, num = depth_segments(depth, mask, 0.05, 0.01)
        ref, ref_num = _bfs_segments(depth, mask, 0.05, 0.01)
        assert num == ref_num
        assert ((labels >= 0) == (ref >= 0)).all()
        # the same partition: a one-to-one map between the two labelings
        pairs = np.unique(np.stack([labels[ref >= 0], ref[ref >= 0]]), axis=1)
        assert pairs.shape[1] == num


def _claimed_by_loop(labels, olabels, contested, osizes, sizes):
    """Rule 1 of view_pixels as it was written: one pass over the shared pixels per contested segment."""
    out = np.zeros(len(sizes), dtype=bool)
    for c in np.flatnonzero(contested):
        held = olabels[labels == c]
        held = held[held >= 0]
        if len(held) and osizes[np.bincount(held).argmax()] > sizes[c]:
            out[c] = True
    return out


@pytest.mark.parametrize("seed", range(20))
def test_claimed_equals_the_per_segment_loop(seed):
    from aom_torch.reconstruction.clusters import _claimed

    rng = np.random.default_rng(seed)
    num, onum, n = int(rng.integers(1, 40)), int(rng.integers(1, 30)), int(rng.integers(0, 3000))
    labels = rng.integers(0, num, n).astype(np.int32)
    olabels = rng.integers(-1, min(onum, int(rng.integers(1, 6)) if seed % 3 == 0 else onum), n).astype(np.int32)
    sizes = np.bincount(labels, minlength=num) + rng.integers(0, 5, num)
    osizes = rng.integers(0, 2 * max(1, n // max(num, 1)) + 3, onum)       # ties with sizes too
    for contested in (rng.random(num) < 0.5, np.ones(num, bool), np.zeros(num, bool)):
        got = _claimed(labels, olabels, contested, osizes, sizes)
        assert got.dtype == bool and np.array_equal(got, _claimed_by_loop(labels, olabels, contested, osizes, sizes))


def test_view_pixels_with_extent_takes_the_segment_that_spans_the_box_not_a_piece_in_front():
    """A chair (a tall block at 3.4 m spanning its box) behind the corner of an undetected
    occluder at 2.7 m (a third of the chair's pixels, a corner of the box): rule 2's nearest large
    segment is the occluder; with ``extent`` it is the chair, whose rectangle is the largest."""
    from aom_torch.reconstruction.clusters import view_pixels

    depth = np.full((120, 100), 6.0)                      # far wall
    depth[10:110, 30:70] = 3.4                            # the chair: 100 x 40 = 4000 px
    depth[10:50, 45:100] = 2.7                            # the occluder's corner (over the chair's top right)
    mask = np.zeros((120, 100), bool)
    mask[10:110, 30:75] = True                            # the HCS mask: chair + the occluder's piece
    box = (28, 8, 75, 112)
    occluder = int(((depth == 2.7) & mask).sum())
    chair = int(((depth == 3.4) & mask).sum())
    assert occluder >= 0.25 * chair                       # "large": rule 2 picks the nearer one
    plain = view_pixels(depth, mask, box=box, focal=525.0)
    assert (depth[plain] == 2.7).all()
    keep = view_pixels(depth, mask, box=box, focal=525.0, extent=0.5)
    assert keep.sum() == chair and (depth[keep] == 3.4).all()


def test_segment_extents_equal_the_numpy_rectangles():
    from aom_torch.reconstruction import clusters

    rng = np.random.default_rng(4)
    for _ in range(20):
        num = int(rng.integers(1, 12))
        labels = rng.integers(-1, num + 2, size=(int(rng.integers(1, 40)), int(rng.integers(1, 40)))).astype(np.int64)
        labels[labels >= num] = -1                        # some labels without pixels
        want = np.zeros(num)
        for i in range(num):
            ys, xs = np.nonzero(labels == i)
            if len(ys):
                want[i] = (ys.max() - ys.min() + 1) * (xs.max() - xs.min() + 1)
        np.testing.assert_array_equal(clusters.segment_extents(labels, num), want)
        if clusters.AVAILABLE:                            # the numpy path too
            saved = clusters.AVAILABLE
            try:
                clusters.AVAILABLE = False
                np.testing.assert_array_equal(clusters.segment_extents(labels, num), want)
            finally:
                clusters.AVAILABLE = saved


def test_view_pixels_claim_kept_leaves_a_surface_to_the_detection_when_the_claimer_drops_it():
    """Rule 1 with ``claim_kept``: a chair's mask (a chair at 1 m and, behind it, a strip of the
    table top at 2 m that is larger in the chair's mask than in the table's) claims the table's
    top only when the chair's own cleaning keeps it. It does not (a small segment far behind the
    chair), so the table keeps its top; without the check, the top goes to nobody."""
    from aom_torch.reconstruction.clusters import SegmentCache, view_pixels

    depth = np.full((100, 140), 0.0)
    depth[20:60, 10:130] = 2.0                            # the table top, 40 x 120 px
    depth[40:100, 60:120] = 1.0                           # the chair in front of its right part
    table = np.zeros(depth.shape, bool)
    table[20:40, 30:70] = True                            # the table's mask: 800 px of the top
    chair = np.zeros(depth.shape, bool)
    chair[20:100, 25:125] = True                          # the chair's mask: the chair and 2,800 px of the top
    tbox, cbox = (10, 18, 130, 62), (60, 40, 120, 100)
    cache = SegmentCache(depth, 0.01, 0.01)
    cache.set_box(chair, cbox)
    cache.set_box(table, tbox)
    args = dict(box=tbox, focal=525.0, cache=cache)
    top = view_pixels(depth, table, [chair], claim_kept=True, **args)
    assert top.sum() == 800 and (depth[top] == 2.0).all()
    assert view_pixels(depth, table, [chair], **args).sum() == 0               # claimed, as before
    # the chair keeps the chair, not the top (what the check looked at)
    kept = view_pixels(depth, chair, [table], box=cbox, focal=525.0, cache=cache, claim_kept=True)
    assert kept.sum() == 3600 and (depth[kept] == 1.0).all()
    # without a box for the chair the check cannot run: rule 1 as without it
    bare = SegmentCache(depth, 0.01, 0.01)
    assert view_pixels(depth, table, [chair], box=tbox, focal=525.0, cache=bare, claim_kept=True).sum() == 0


def _grazing_plane(h=40, w=30, f=525.0, cam_height=0.3, zmin=1.5):
    """Depth of a horizontal plane ``cam_height`` below a level camera, rows seen from ``zmin`` on:
    on a plane the inverse depth is linear in the row, z = f * cam_height / (row offset)."""
    v0 = f * cam_height / zmin                        # row offset of the nearest row
    rows = v0 - np.arange(h)[::-1] * (v0 - f * cam_height / 4.0) / (h - 1)
    return np.repeat((f * cam_height / rows)[:, None], w, axis=1)   # top row the farthest (4 m)


def test_depth_segments_slope_joins_a_plane_at_a_grazing_angle_and_cuts_an_occluding_edge():
    z = _grazing_plane()
    steps = np.abs(np.diff(z[:, 0]))
    zm = np.minimum(z[1:, 0], z[:-1, 0])
    assert (steps > 0.01 + 0.01 * zm ** 2).sum() >= 5          # the far rows step beyond the threshold
    mask = np.ones(z.shape, bool)
    assert depth_segments(z, mask)[1] > 1                        # without the slope rule: slivers
    labels, num = depth_segments(z, mask, slope=True)
    assert num == 1 and (labels == 0).all()
    # an object standing on the plane, 0.5 m in front of it, stays apart: its edge breaks the linearity
    zz = z.copy()
    zz[5:15, 10:20] = zz[5:15, 10:20] - 0.5
    labels, num = depth_segments(zz, mask, slope=True)
    assert num == 2 and len(np.unique(labels[5:15, 10:20])) == 1 and labels[5, 10] != labels[0, 0]
    # the rule needs a third valid pixel in line: two rows alone are not joined by it
    two = np.zeros(z.shape, bool)
    two[:2] = True
    assert depth_segments(z, two, slope=True)[1] == depth_segments(z, two)[1] == 2


def test_view_pixels_part_fraction_zero_keeps_a_grazing_tops_scattered_pixels():
    """A table seen from about its height: its front edge is one segment at 2 m (rows 60-79); its
    top above it, at a grazing angle, lost all but every 7th pixel of every 3rd row (2.2-2.5 m,
    each pixel alone among invalid ones, so its own one-pixel segment). Rule 4's default share of
    the main segment drops them; with ``part_fraction`` 0 they are kept, within the box's depth
    spread. A patch of the wall at 4 m, behind the table and beyond the spread, is dropped either
    way."""
    from aom_torch.reconstruction.clusters import view_pixels

    h, w = 100, 240
    depth = np.zeros((h, w))
    depth[60:80, 20:220] = 2.0                            # the front edge: 4000 px
    top = np.zeros((h, w), bool)
    top[30:58:3, 20:220:7] = True                         # 10 rows x 29 columns of scattered pixels
    rows = np.nonzero(top)[0]
    depth[top] = 2.2 + 0.3 * (58 - rows) / 28.0
    depth[32:36, 100:110] = 4.0                           # the wall, seen in a 4 x 10 px gap
    top[32:36, 100:110] = False
    mask = np.zeros((h, w), bool)
    mask[28:82, 18:222] = True
    box = (18, 28, 222, 82)                               # 204 px wide: 0.78 m at 2 m (f = 525)
    keep = view_pixels(depth, mask, box=box, focal=525.0)
    assert keep.sum() == 4000 and not keep[top].any()
    keep0 = view_pixels(depth, mask, box=box, focal=525.0, part_fraction=0.0)
    assert keep0[top].all() and keep0[60:80, 20:220].all()
    assert keep0.sum() == 4000 + top.sum() and not keep0[32:36, 100:110].any()
    # the default share is keep_fraction's, and part_fraction does not move rule 2's main segment
    assert np.array_equal(view_pixels(depth, mask, box=box, focal=525.0, part_fraction=0.25), keep)


def test_view_pixels_rule_3_skips_the_growing_only_where_no_segment_behind_touches_the_band(monkeypatch):
    """A chair at 2 m fills the middle of its box, the wall 0.15 m behind it the box's border rows and
    runs on beyond the box; a 3 x 3 patch at 2.1 m sits inside the chair. With ``part_fraction`` 0
    rule 3 drops the wall (it runs on into the band) and keeps the patch (inside the box, it cannot);
    the same masks as when the band is grown for every segment behind the main one."""
    from aom_torch.reconstruction import clusters

    depth = np.full((120, 120), 2.15)                     # the wall, also around the box
    depth[30:90, 30:90] = 2.0                             # the chair
    depth[50:53, 50:53] = 2.1                             # a patch behind its surface, inside it
    depth[29, :] = 0.0                                    # no depth between the wall's rows and the chair
    depth[90, :] = 0.0
    depth[:, 29] = 0.0
    depth[:, 90] = 0.0
    mask = np.zeros((120, 120), bool)
    mask[25:95, 25:95] = True
    box = (25, 25, 95, 95)
    keep = clusters.view_pixels(depth, mask, box=box, focal=525.0, part_fraction=0.0)
    assert keep[50:53, 50:53].all() and keep[30:90, 30:90].all()
    assert not keep[25:29, 25:95].any()                   # the wall rule 3 drops
    near = clusters._near_band(np.where(mask, 0, -1).astype(np.int32), 1, box, (slice(0, 120), slice(0, 120)))
    assert near.tolist() == [True]
    # without the wall inside the box only the patch lies behind the chair: no growing at all
    inner = depth.copy()
    inner[25:30, 25:95] = inner[90:95, 25:95] = 0.0
    inner[25:95, 25:30] = inner[25:95, 90:95] = 0.0
    calls = []
    spill_of = clusters._spill_of
    monkeypatch.setattr(clusters, "_spill_of", lambda *a, **k: calls.append(1) or spill_of(*a, **k))
    keep_inner = clusters.view_pixels(inner, mask, box=box, focal=525.0, part_fraction=0.0)
    assert not calls and keep_inner.sum() == 3600
    monkeypatch.setattr(clusters, "_near_band", lambda labels, num, box, win: np.ones(num, dtype=bool))
    assert np.array_equal(clusters.view_pixels(depth, mask, box=box, focal=525.0, part_fraction=0.0), keep)
    assert np.array_equal(clusters.view_pixels(inner, mask, box=box, focal=525.0, part_fraction=0.0), keep_inner)
    assert calls
