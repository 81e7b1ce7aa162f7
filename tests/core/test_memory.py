"""glibc allocator settings: freed large temporaries go back to the system (measured RSS)."""

import subprocess
import sys

import pytest

from aom_torch.core import memory

_CHILD = r"""
import ctypes, sys
import numpy as np
from aom_torch.core.memory import rss_mb, tune_allocator
if sys.argv[1] == "tuned":
    print("set", tune_allocator(), file=sys.stderr)
libc = ctypes.CDLL("libc.so.6")
libc.malloc.restype = ctypes.c_void_p
big = np.ones((24 << 20) // 8)      # a 24 MB block, mmapped, then freed: glibc raises its threshold to 24 MB
del big
temps, keep = [], []
for _ in range(25):                  # a frame loop: 8 MB temporaries between long-lived 64 kB blocks
    temps.append(np.ones((8 << 20) // 8))
    keep.append(libc.malloc(64 << 10))
held = rss_mb()
del temps
print(held - rss_mb())               # MB given back when the temporaries were freed
"""


def _returned_mb(mode: str) -> float:
    r = subprocess.run([sys.executable, "-c", _CHILD, mode], capture_output=True, text=True, check=True)
    return float(r.stdout.strip())


@pytest.mark.skipif(memory._glibc() is None, reason="glibc allocator")
def test_tuned_allocator_returns_freed_temporaries_that_glibc_keeps_by_default():
    default = _returned_mb("default")
    tuned = _returned_mb("tuned")
    assert memory.DEFAULT_MMAP_THRESHOLD <= 8 << 20     # the child's temporaries are above the tuned threshold
    assert default < 50, f"glibc's default kept less than expected ({default:.0f} MB returned of 200)"
    assert tuned > 180, f"the tuned allocator returned only {tuned:.0f} MB of 200"


def test_rss_is_positive_and_tune_is_idempotent():
    assert memory.rss_mb() > 1
    first = memory.tune_allocator()
    assert memory.tune_allocator() == first
