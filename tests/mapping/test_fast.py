"""The compiled box vote of the refits (``mapping/_fast.py``, numba) against the numpy code it
replaces in :func:`aom_torch.mapping.objects.box_consistency`: the same counts of views that see
each point and of views whose grown box holds it."""

import numpy as np
import pytest

from aom_torch.core.geometry import invert_rigid, look_at
from aom_torch.core.jit import both_paths
from aom_torch.mapping import _fast
from aom_torch.mapping.objects import ViewGeometry, box_consistency

pytestmark = pytest.mark.skipif(not _fast.AVAILABLE, reason="numba not installed (pip install aom-torch[fast])")


def _views(rng, n, centre):
    K = np.array([[525.0, 0, 319.5], [0, 525.0, 239.5], [0, 0, 1]])
    views = []
    for _ in range(n):
        a = rng.uniform(0, 2 * np.pi)
        eye = centre + [rng.uniform(0.3, 3.0) * np.cos(a), rng.uniform(0.3, 3.0) * np.sin(a), rng.uniform(-0.5, 1.5)]
        Tcw = invert_rigid(look_at(eye, centre + rng.normal(0, 0.3, 3)))
        x0, y0 = rng.integers(-50, 600), rng.integers(-50, 440)        # boxes partly outside the image too
        box = (int(x0), int(y0), int(x0 + rng.integers(0, 400)), int(y0 + rng.integers(0, 300)))
        views.append(ViewGeometry(Tcw, K, 640, 480, box))
    return views


@pytest.mark.parametrize("n,nviews,margin", [(5000, 60, 0.05), (3001, 7, 0.0), (1, 3, 0.2), (0, 4, 0.05), (100, 0, 0.05)])
def test_box_votes_equal_the_numpy_code(n, nviews, margin):
    rng = np.random.default_rng(n + nviews)
    centre = np.array([1.0, -2.0, 0.5])
    pts = centre + rng.normal(0, 0.6, (n, 3))
    views = _views(rng, nviews, centre)
    (seen, inside), (seen0, inside0) = both_paths(lambda: box_consistency(pts, views, margin), _fast)
    assert seen.dtype == seen0.dtype == np.int32 and seen.shape == (n,)
    assert np.array_equal(seen, seen0) and np.array_equal(inside, inside0)
    if n > 1000 and nviews > 5:
        # the views see some points but not all, and the boxes hold fewer than the views see
        assert 0 < seen.mean() < nviews and inside.sum() < seen.sum()


def test_points_behind_and_at_the_camera_are_not_seen():
    v = ViewGeometry(np.eye(4), np.array([[100.0, 0, 50], [0, 100, 50], [0, 0, 1]]), 100, 100, (40, 40, 60, 60))
    pts = np.array([[0.0, 0, 1], [0.3, 0, 1], [0, 0, -1], [0, 0, 0.0], [0, 0, 0.1], [0.001, 0, 0.10001]])
    (seen, inside), ref = both_paths(lambda: box_consistency(pts, [v, v], 0.05), _fast)
    assert seen.tolist() == [2, 2, 0, 0, 0, 2] and inside.tolist() == [2, 0, 0, 0, 0, 2]
    assert np.array_equal(seen, ref[0]) and np.array_equal(inside, ref[1])


def test_mask_votes_equal_the_numpy_code():
    from aom_torch.mapping.objects import ViewCrop, ViewGeometry, mask_votes

    rng = np.random.default_rng(4)
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    views = []
    for i in range(7):
        T = np.eye(4)
        T[:3, 3] = rng.uniform(-0.3, 0.3, 3)
        box = tuple(int(b) for b in (rng.integers(0, 100), rng.integers(0, 80), rng.integers(150, 320), rng.integers(130, 240)))
        depth = rng.uniform(1.5, 2.5, (240, 320)).astype(np.float32)
        depth[rng.random((240, 320)) < 0.1] = 0
        crop = None if i == 3 else ViewCrop.from_view(depth, rng.random((240, 320)) < 0.6, box, step=1 + i % 3)
        views.append(ViewGeometry(T, K, 320, 240, box, crop))
    # points on the views' depth (so many are seen) and random ones
    pts = np.concatenate([rng.uniform([-1, -1, 1.5], [1, 1, 2.5], (3000, 3)), rng.uniform(-3, 3, (500, 3))])
    (seen, inside), (seen0, inside0) = both_paths(lambda: mask_votes(pts, views, tol=0.2, tol_z2=0.05), _fast)
    assert seen0.sum() > 500 and 0 < inside0.sum() < seen0.sum()
    assert np.array_equal(seen, seen0) and np.array_equal(inside, inside0)


@pytest.mark.parametrize("seed", range(3))
def test_occluded_box_votes_equal_the_numpy_code(seed):
    from aom_torch.mapping.objects import ViewDepth

    rng = np.random.default_rng(seed)
    centre = np.array([1.0, -2.0, 0.5])
    pts = centre + rng.normal(0, 0.6, (4000, 3))
    views = _views(rng, 9, centre)
    for i, v in enumerate(views):          # depths near the points' (many are hidden), one view without
        depth = rng.uniform(0.5, 4.0, (480, 640)).astype(np.float32)
        depth[rng.random((480, 640)) < 0.2] = 0
        v.depth = None if i == 4 else ViewDepth.from_frame(depth, 1 + i % 4)
    (seen, inside), (seen0, inside0) = both_paths(
        lambda: box_consistency(pts, views, 0.05, occlusion=0.03, occlusion_z2=0.01), _fast)
    assert np.array_equal(seen, seen0) and np.array_equal(inside, inside0)
    plain, _ = box_consistency(pts, views, 0.05)
    assert (seen <= plain).all() and seen.sum() < plain.sum()       # hidden points are not seen
    assert (inside <= seen).all()
