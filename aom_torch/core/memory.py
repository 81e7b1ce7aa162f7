"""Process memory: resident set size, and glibc allocator settings for long mapping runs.

A mapping run allocates large temporary arrays every frame (images, potentials, point clouds)
between long-lived small ones (object models, Python objects). glibc's ``malloc`` raises its
mmap threshold dynamically up to 32 MB once a large mmapped block has been freed; from then on
the frame's large temporaries come from the heap, where the long-lived blocks between them keep
the freed memory from going back to the system, and the resident set grows for hours although
the live memory is flat (``docs/hardening/README.md``: tracemalloc flat, RSS +23 % over 10,000
frames; ``malloc_trim`` brought it back). :func:`tune_allocator` fixes the threshold, so large
blocks are always mmapped and returned when freed, and caps the number of arenas (each thread
of torch, Open3D and the frame loop would otherwise keep its own). It is a no-op where the C
library is not glibc.

Example:
    >>> rss_mb() > 0
    True
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
from typing import Optional

__all__ = ["rss_mb", "tune_allocator", "release_free_memory", "DEFAULT_MMAP_THRESHOLD", "DEFAULT_ARENA_MAX"]

# mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
_M_ARENA_MAX = -8

DEFAULT_MMAP_THRESHOLD = 4 * 1024 * 1024
"""Blocks of this size and more are mmapped (and unmapped when freed); glibc's start value is 128 kB.
At 256 kB every mid-sized temporary of a frame was a fresh mmap whose pages fault in zeroed: the
demo sequence spent 30 s of 103 s CPU in the kernel and took 252 ms a frame; at 4 MB, 10 s and
189 ms (the frame-sized images and potentials are still mmapped and go back when freed)."""
DEFAULT_ARENA_MAX = 2
"""Allocation arenas (glibc's default is 8 per core)."""

_libc: Optional[ctypes.CDLL] = None
_tuned: Optional[dict] = None


def _glibc() -> Optional[ctypes.CDLL]:
    global _libc
    if _libc is None and sys.platform.startswith("linux"):
        try:
            lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            lib.gnu_get_libc_version  # only glibc has it (musl does not)
            _libc = lib
        except (OSError, AttributeError):
            return None
    return _libc


def rss_mb() -> float:
    """Resident set size of this process in MB (``/proc/self/statm``; peak RSS elsewhere)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / (2**20 if sys.platform == "darwin" else 2**10)


def tune_allocator(mmap_threshold: int = DEFAULT_MMAP_THRESHOLD, arena_max: int = DEFAULT_ARENA_MAX) -> dict:
    """Fix glibc's mmap threshold and cap its arenas for this process (idempotent).

    Environment variables the user set (``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_ARENA_MAX``) win.

    Args:
        mmap_threshold: bytes; allocations of at least this size are mmapped. A fixed value also
            fixes the trim threshold at twice it (glibc's rule), so freed heap tops go back too.
        arena_max: most allocation arenas (0 leaves glibc's default).

    Returns:
        what was set, e.g. ``{"mmap_threshold": 4194304, "arena_max": 2}``; empty without glibc.
    """
    global _tuned
    if _tuned is not None:
        return dict(_tuned)
    lib = _glibc()
    done: dict = {}
    if lib is not None:
        if mmap_threshold > 0 and "MALLOC_MMAP_THRESHOLD_" not in os.environ:
            if lib.mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold)) == 1:
                done["mmap_threshold"] = int(mmap_threshold)
            if "MALLOC_TRIM_THRESHOLD_" not in os.environ and lib.mallopt(_M_TRIM_THRESHOLD,
                                                                           2 * int(mmap_threshold)) == 1:
                done["trim_threshold"] = 2 * int(mmap_threshold)
        if arena_max > 0 and "MALLOC_ARENA_MAX" not in os.environ:
            if lib.mallopt(_M_ARENA_MAX, int(arena_max)) == 1:
                done["arena_max"] = int(arena_max)
    _tuned = done
    return dict(done)


def release_free_memory() -> bool:
    """Give freed heap memory back to the system now (glibc ``malloc_trim(0)``); False without glibc."""
    lib = _glibc()
    if lib is None:
        return False
    lib.malloc_trim(0)
    return True
