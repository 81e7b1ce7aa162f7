"""CPU kernel pieces shared by the compiled modules (numba), as plain Python functions.

Each module that calls one lists it in its ``_KERNELS`` and compiles it with its own kernels
(:func:`aom_torch.core.jit.compile_kernels`), so this module imports nothing but numpy.
"""

from __future__ import annotations


def pairwise_leaf(a, lo, n, zero):
    """numpy's pairwise sum of ``a[lo:lo + n]`` for ``n <= 128`` (one leaf of ``pairwise_sum``, the
    loop numpy adds a contiguous run with): under 8 values one after the other from ``zero``, else
    8 interleaved running sums combined pairwise, then the rest in order. ``zero``: numpy's start
    in ``a``'s dtype (``np.float32(-0.0)`` for float32; for non-negative values any zero)."""
    if n < 8:
        res = zero
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    m = n - n % 8
    i = lo + 8
    while i < lo + m:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < lo + n:
        res += a[i]
        i += 1
    return res
