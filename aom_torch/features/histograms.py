"""Region histograms of quantised features (Alg. 4.1, lines 5-9; Fig. 4.1).

Every box gets 7 histograms per feature type: region 1 is the whole box, regions 2-7 its
3 x 2 sub-grid (3 rows, 2 columns) in row-major order (top-left, top-right, middle-left, ...).
A sample (a pixel or a HOG block) belongs to a region when its centre, in continuous pixel
coordinates (pixel ``(r, c)`` is the square ``[c, c + 1) x [r, r + 1)``), lies in it. Each
histogram is normalised to sum 1; a region without samples gives zeros.

All boxes of a frame are done at once: one ``scatter_add`` per feature type, no loop over
boxes or samples.
"""

from __future__ import annotations

import torch

from aom_torch.features._checks import check_shape

GRID_ROWS = 3
GRID_COLS = 2
NUM_REGIONS = 1 + GRID_ROWS * GRID_COLS


def inside_boxes(points: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """``(D, N)`` bool: sample ``n`` (centre ``points[n] = (x, y)``) lies in half-open box ``d``."""
    check_shape(points, "N,2", "points")
    check_shape(boxes, "D,4", "boxes")
    x, y = points[:, 0][None], points[:, 1][None]
    return (x >= boxes[:, 0:1]) & (x < boxes[:, 2:3]) & (y >= boxes[:, 1:2]) & (y < boxes[:, 3:4])


def union_index(points: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Indices ``(M,)`` of the samples that lie in at least one box."""
    return inside_boxes(points, boxes).any(0).nonzero()[:, 0]


def region_histograms(codes: torch.Tensor, points: torch.Tensor, boxes: torch.Tensor, num_codes: int) -> torch.Tensor:
    """Normalised code histograms of every box and of its 3 x 2 sub-grid.

    Args:
        codes: ``(N,)`` int64 codeword of each sample, in ``[0, num_codes)``.
        points: ``(N, 2)`` sample centres ``(x, y)``, pixels.
        boxes: ``(D, 4)`` float ``[x0, y0, x1, y1]``, half-open, non-empty.
        num_codes: K, the codebook size.
    Returns:
        ``(D, 7, K)`` float32; ``[:, 0]`` the whole box, ``[:, 1:]`` the sub-grid row-major.

    >>> pts = torch.tensor([[0.5, 0.5], [1.5, 0.5], [0.5, 2.5]])
    >>> h = region_histograms(torch.tensor([0, 1, 1]), pts, torch.tensor([[0.0, 0.0, 2.0, 3.0]]), 2)
    >>> [[round(v, 3) for v in h[0, r].tolist()] for r in (0, 1, 5)]
    [[0.333, 0.667], [1.0, 0.0], [0.0, 1.0]]
    """
    check_shape(codes, "N", "codes")
    return _code_histograms(codes, *_sample_cells(points, boxes), boxes, num_codes)


def region_histograms_shared(codes: tuple[torch.Tensor, ...], points: torch.Tensor, boxes: torch.Tensor,
                             num_codes: tuple[int, ...]) -> list[torch.Tensor]:
    """:func:`region_histograms` of several codings of the same samples (colour and texture words
    of the same pixels): the samples' boxes and cells are found once. Same values."""
    for c in codes:
        check_shape(c, "N", "codes")
    inside, cell = _sample_cells(points, boxes)
    return [_code_histograms(c, inside, cell, boxes, k) for c, k in zip(codes, num_codes)]


def _sample_cells(points: torch.Tensor, boxes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(D, N)`` bool: sample in box; ``(D, N)`` int64: its cell of the box's 3 x 2 grid."""
    inside = inside_boxes(points, boxes)
    x, y = points[:, 0][None], points[:, 1][None]
    w = (boxes[:, 2:3] - boxes[:, 0:1])
    h = (boxes[:, 3:4] - boxes[:, 1:2])
    col = torch.floor((x - boxes[:, 0:1]) * GRID_COLS / w).clamp(0, GRID_COLS - 1)
    row = torch.floor((y - boxes[:, 1:2]) * GRID_ROWS / h).clamp(0, GRID_ROWS - 1)
    return inside, (row * GRID_COLS + col).to(torch.int64)


def _code_histograms(codes: torch.Tensor, inside: torch.Tensor, cell: torch.Tensor, boxes: torch.Tensor,
                     num_codes: int) -> torch.Tensor:
    index = cell * num_codes + codes[None].to(torch.int64)
    cells = GRID_ROWS * GRID_COLS
    hist = torch.zeros_like(boxes[:, :1], dtype=torch.float32).repeat(1, cells * num_codes)
    hist = hist.scatter_add(1, index, inside.to(torch.float32)).view(-1, cells, num_codes)
    hist = torch.cat([hist.sum(1, keepdim=True), hist], 1)
    return hist / hist.sum(-1, keepdim=True).clamp(min=1.0)


def region_histograms_loop(codes: torch.Tensor, points: torch.Tensor, boxes: torch.Tensor, num_codes: int) -> torch.Tensor:
    """Slow reference of :func:`region_histograms`: loops over boxes, regions and samples (tests)."""
    out = torch.zeros(boxes.shape[0], NUM_REGIONS, num_codes)
    for d, (x0, y0, x1, y1) in enumerate(boxes.tolist()):
        for (px, py), c in zip(points.tolist(), codes.tolist()):
            if not (x0 <= px < x1 and y0 <= py < y1):
                continue
            col = min(GRID_COLS - 1, int((px - x0) * GRID_COLS // (x1 - x0)))
            row = min(GRID_ROWS - 1, int((py - y0) * GRID_ROWS // (y1 - y0)))
            out[d, 0, c] += 1
            out[d, 1 + row * GRID_COLS + col, c] += 1
    sums = out.sum(-1, keepdim=True)
    return torch.where(sums > 0, out / sums.clamp(min=1), out)
