"""Mini-batch k-means with k-means++ seeding."""

import pytest
import torch

from aom_torch.core.errors import InputError
from aom_torch.features import kmeans, nearest_centre
from aom_torch.features.kmeans import kmeans_plus_plus


def _blobs(k, per, d, seed=0):
    g = torch.Generator().manual_seed(seed)
    centres = torch.randn(k, d, generator=g) * 10
    pts = (centres[:, None] + 0.1 * torch.randn(k, per, d, generator=g)).reshape(-1, d)
    return pts, centres


def test_recovers_well_separated_blobs():
    pts, truth = _blobs(12, 100, 5)
    res = kmeans(pts, 12, batch_size=256, max_batches=100, seed=1)
    # every true centre has a found centre nearby and vice versa
    d = torch.cdist(truth, res.centres)
    assert float(d.min(1).values.max()) < 0.2
    assert float(d.min(0).values.max()) < 0.2
    assert res.inertia < 0.1


def test_same_seed_same_centres():
    pts, _ = _blobs(4, 50, 3)
    a = kmeans(pts, 4, batch_size=64, max_batches=30, seed=3).centres
    b = kmeans(pts, 4, batch_size=64, max_batches=30, seed=3).centres
    assert torch.equal(a, b)


def test_kmeans_plus_plus_picks_distinct_points_of_the_data():
    pts, _ = _blobs(6, 20, 2)
    seeds = kmeans_plus_plus(pts, 6, torch.Generator().manual_seed(0))
    assert seeds.shape == (6, 2)
    assert len(set(nearest_centre(seeds, pts).tolist())) == 6
    # one seed per blob with overwhelming probability
    assert len(set((nearest_centre(seeds, pts) // 20).tolist())) == 6


def test_too_few_points_raise():
    with pytest.raises(InputError, match="at least k = 5 points"):
        kmeans(torch.rand(3, 2), 5)
