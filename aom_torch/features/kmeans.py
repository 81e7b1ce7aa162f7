"""k-means codebooks in torch: k-means++ seeding, mini-batch updates, CPU or GPU.

Stages:
    1. k-means++ seeding (Arthur & Vassilvitskii 2007) on a random subset of the points;
    2. mini-batch k-means (Sculley 2010): each batch is assigned to its nearest centres and
       every centre moves towards the mean of its points with rate ``n_batch / n_total``;
       centres that attract no point for a while are re-seeded on far points of a batch;
    3. a few full Lloyd iterations on (a subset of) all points to settle the centres.

The codebooks of Alg. 4.1 are 128 (colour), 256 (texton) and 1000 (HOG) centres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch

from aom_torch.core.errors import InputError
from aom_torch.features.quantize import nearest_centre


@dataclass
class KMeansResult:
    """``centres (K, D)``, the mean squared distance of the points to them, the batches run."""

    centres: torch.Tensor
    inertia: float
    batches: int


def _sq_dist(x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
    return ((x - c) ** 2).sum(1)


def kmeans_plus_plus(x: torch.Tensor, k: int, generator: Optional[torch.Generator] = None) -> torch.Tensor:
    """k-means++ seeds: ``(N, D)`` points -> ``(k, D)`` centres (distinct points of ``x``)."""
    n = x.shape[0]
    first = int(torch.randint(n, (1,), generator=generator, device="cpu"))
    centres = [x[first]]
    d2 = _sq_dist(x, x[first])
    for _ in range(1, k):
        total = float(d2.sum())
        if total <= 0:  # fewer distinct points than centres: repeat points
            idx = int(torch.randint(n, (1,), generator=generator, device="cpu"))
        else:
            idx = int(torch.multinomial((d2 / total).cpu(), 1, generator=generator))
        centres.append(x[idx])
        d2 = torch.minimum(d2, _sq_dist(x, x[idx]))
    return torch.stack(centres)


def kmeans(x: torch.Tensor, k: int, batch_size: int = 4096, max_batches: int = 200, init_size: Optional[int] = None,
           lloyd_iterations: int = 2, lloyd_size: int = 200_000, seed: int = 0, tol: float = 1e-5) -> KMeansResult:
    """Mini-batch k-means with k-means++ seeding.

    Args:
        x: ``(N, D)`` float points, on any device (the work stays there).
        k: number of centres (N >= k).
        batch_size: points per mini-batch.
        max_batches: most mini-batch updates.
        init_size: points used for seeding (default ``max(3 k, 10000)``).
        lloyd_iterations: full Lloyd iterations at the end, on at most ``lloyd_size`` points.
        seed: seed of the sampling (runs are repeatable).
        tol: stop when centres move less than this (mean squared shift / mean variance).
    Returns:
        :class:`KMeansResult`.

    >>> pts = torch.cat([torch.randn(200, 2) * 0.05, torch.randn(200, 2) * 0.05 + 3])
    >>> c = kmeans(pts, 2, batch_size=64, max_batches=20).centres
    >>> sorted(round(float(v)) for v in c[:, 0])
    [0, 3]
    """
    if x.dim() != 2:
        raise InputError(f"kmeans: expected (N, D) points, got {tuple(x.shape)}")
    n = x.shape[0]
    if n < k or k < 1:
        raise InputError(f"kmeans: need at least k = {k} points, got {n}")
    x = x.float()
    gen = torch.Generator(device="cpu").manual_seed(seed)
    init_n = min(n, init_size or max(3 * k, 10_000))
    init_idx = torch.randperm(n, generator=gen)[:init_n].to(x.device)
    centres = kmeans_plus_plus(x[init_idx], k, gen).clone()
    counts = torch.zeros(k, device=x.device)
    idle = torch.zeros(k, device=x.device)
    scale = float(x.var(0).sum()) + 1e-12
    done = 0
    for done in range(1, max_batches + 1):
        idx = torch.randint(n, (min(batch_size, n),), generator=gen).to(x.device)
        batch = x[idx]
        codes = nearest_centre(batch, centres)
        nb = torch.bincount(codes, minlength=k).to(x.dtype)
        sums = torch.zeros_like(centres).index_add_(0, codes, batch)
        counts += nb
        hit = nb > 0
        rate = torch.where(hit, nb / counts.clamp(min=1), torch.zeros_like(nb))
        means = sums / nb.clamp(min=1)[:, None]
        old = centres.clone()
        centres += rate[:, None] * (means - centres)
        idle = torch.where(hit, torch.zeros_like(idle), idle + 1)
        dead = idle >= 10
        if dead.any():  # re-seed centres that attract nothing on the batch's farthest points
            far = _sq_dist_to_nearest(batch, centres).argsort(descending=True)
            m = int(dead.sum())
            centres[dead] = batch[far[:m]]
            counts[dead] = 0
            idle[dead] = 0
        shift = float(((centres - old) ** 2).sum(1).mean()) / scale
        if done > 20 and shift < tol:
            break
    if lloyd_iterations:
        sub = x if n <= lloyd_size else x[torch.randperm(n, generator=gen)[:lloyd_size].to(x.device)]
        for _ in range(lloyd_iterations):
            codes = nearest_centre(sub, centres)
            nb = torch.bincount(codes, minlength=k).to(x.dtype)
            sums = torch.zeros_like(centres).index_add_(0, codes, sub)
            hit = nb > 0
            centres[hit] = sums[hit] / nb[hit][:, None]
    inertia = float(_sq_dist_to_nearest(x[: min(n, lloyd_size)], centres).mean())
    return KMeansResult(centres, inertia, done)


def _sq_dist_to_nearest(x: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    codes = nearest_centre(x, centres)
    return _sq_dist(x, centres[codes])
