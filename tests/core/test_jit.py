"""aom_torch.core.jit helpers."""

from __future__ import annotations

import types

import pytest

from aom_torch.core.jit import both_paths


def test_both_paths_runs_once_with_the_kernels_and_once_without_and_restores_the_flags():
    a, b = types.SimpleNamespace(AVAILABLE=True), types.SimpleNamespace(AVAILABLE=True)
    seen = []
    fast, slow = both_paths(lambda: seen.append((a.AVAILABLE, b.AVAILABLE)) or len(seen), a, b)
    assert seen == [(True, True), (False, False)] and (fast, slow) == (1, 2)
    assert a.AVAILABLE and b.AVAILABLE

    def fails():
        if not a.AVAILABLE:
            raise ValueError("the numpy path failed")
        return 0

    with pytest.raises(ValueError, match="numpy path"):
        both_paths(fails, a)
    assert a.AVAILABLE                                   # restored after the failure too
