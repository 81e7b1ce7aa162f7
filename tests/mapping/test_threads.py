"""The frame loop's hold on numpy's BLAS thread team (mapping.pipeline._blas_threads)."""
import numpy as np
import pytest

from aom_torch.mapping.pipeline import _blas_threads

threadpoolctl = pytest.importorskip("threadpoolctl")


def _blas_teams() -> list[int]:
    return [p["num_threads"] for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"]


def test_blas_held_to_the_loop_threads_and_restored():
    np.ones((4, 4)) @ np.ones((4, 4))          # numpy's BLAS is loaded
    before = _blas_teams()
    if not before:
        pytest.skip("numpy has no BLAS library that threadpoolctl sees")
    with _blas_threads(1):
        assert _blas_teams() == [1] * len(before)
    assert _blas_teams() == before


def test_no_hold_without_workers():
    np.ones((4, 4)) @ np.ones((4, 4))
    before = _blas_teams()
    with _blas_threads(0):
        assert _blas_teams() == before
