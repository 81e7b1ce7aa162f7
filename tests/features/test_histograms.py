"""7-region histograms (Fig. 4.1) against the slow loop version over many random sizes."""

import pytest
import torch

from aom_torch.features.histograms import NUM_REGIONS, region_histograms, region_histograms_loop, union_index


@pytest.mark.parametrize("seed", range(8))
def test_scatter_histograms_equal_the_loop_version(seed):
    g = torch.Generator().manual_seed(seed)
    n = int(torch.randint(1, 200, (1,), generator=g))
    k = int(torch.randint(1, 12, (1,), generator=g))
    pts = torch.rand(n, 2, generator=g) * 50
    codes = torch.randint(0, k, (n,), generator=g)
    lo = torch.rand(4, 2, generator=g) * 40
    boxes = torch.cat([lo.floor(), (lo + 1 + torch.rand(4, 2, generator=g) * 30).ceil()], 1)
    got = region_histograms(codes, pts, boxes, k)
    assert got.shape == (4, NUM_REGIONS, k)
    assert torch.allclose(got, region_histograms_loop(codes, pts, boxes, k), atol=1e-6)


def test_each_non_empty_region_sums_to_one_and_the_whole_box_pools_its_six_cells():
    pts = torch.stack(torch.meshgrid(torch.arange(10.0) + 0.5, torch.arange(9.0) + 0.5, indexing="xy"), -1).reshape(-1, 2)
    codes = torch.arange(pts.shape[0]) % 3
    h = region_histograms(codes, pts, torch.tensor([[0.0, 0.0, 10.0, 9.0]]), 3)
    assert torch.allclose(h.sum(-1), torch.ones(1, 7))
    # 10 columns x 9 rows: each cell has 5 x 3 = 15 pixels, so the box's histogram is their mean
    assert torch.allclose(h[0, 0], h[0, 1:].mean(0))


def test_region_without_samples_is_all_zero():
    pts = torch.tensor([[0.5, 0.5]])
    h = region_histograms(torch.tensor([1]), pts, torch.tensor([[0.0, 0.0, 2.0, 3.0]]), 2)
    assert h[0, 0].tolist() == [0.0, 1.0] and h[0, 1].tolist() == [0.0, 1.0]
    assert h[0, 2:].abs().sum() == 0


def test_union_index_keeps_samples_of_any_box():
    pts = torch.tensor([[1.0, 1.0], [5.0, 5.0], [9.0, 9.0]])
    boxes = torch.tensor([[0.0, 0.0, 2.0, 2.0], [8.0, 8.0, 10.0, 10.0]])
    assert union_index(pts, boxes).tolist() == [0, 2]
