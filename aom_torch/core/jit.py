"""Optional numba compilation of a module's CPU kernels, on first use.

A module writes its kernels as plain Python functions (numba's subset), lists their names and
calls :func:`compile_kernels` with its ``globals()`` before the first kernel call: numba is
imported then (about 0.4 s), each kernel replaced by its jitted dispatcher (compiled on its first
call, cached on disk), so kernels may call one another. No fast-math: the kernels do the
arithmetic in the order written. Modules fall back to their torch / numpy code where
:data:`AVAILABLE` is False (numba not installed, or ``AOM_NUMBA=0`` in the environment).
"""

from __future__ import annotations

import importlib.util
import os
import threading
from typing import Iterable

AVAILABLE = importlib.util.find_spec("numba") is not None and os.environ.get("AOM_NUMBA", "1") != "0"
"""Whether compiled kernels are used (numba installed and not disabled by ``AOM_NUMBA=0``)."""

_lock = threading.Lock()


def compile_kernels(namespace: dict, names: Iterable[str], fma_name: str | None = None,
                    error_model: str = "python") -> None:
    """Jit the functions ``names`` of ``namespace`` (a module's ``globals()``) once.

    ``fma_name``: a name in ``namespace`` to bind to a float32 fused multiply-add intrinsic
    (``a * b + c`` rounded once, as CPU convolution kernels accumulate) before compiling.
    ``error_model``: numba's; ``"numpy"`` lets a division by zero give inf/nan instead of raising,
    so that loops with divisions have no branch and vectorise (the kernel must not rely on the error).
    """
    if namespace.get("_jit_compiled"):
        return
    with _lock:
        if namespace.get("_jit_compiled"):
            return
        import numba

        if fma_name is not None:
            namespace[fma_name] = _fma32_intrinsic()
        for name in names:
            namespace[name] = numba.njit(cache=True, nogil=True, boundscheck=False, fastmath=False,
                                         error_model=error_model)(namespace[name])
        namespace["_jit_compiled"] = True


def _fma32_intrinsic():
    from numba.core import types
    from numba.extending import intrinsic

    @intrinsic
    def fma32(typingctx, a, b, c):
        sig = types.float32(types.float32, types.float32, types.float32)

        def codegen(context, builder, signature, args):
            return builder.fma(*args)

        return sig, codegen

    return fma32


def both_paths(fn, *modules):
    """``(fn(), fn())``: first with the compiled kernels, then with those of ``modules`` switched off
    (their ``AVAILABLE`` flag, restored afterwards), i.e. the numpy code they replace; for checking
    that the two agree (the tests do it for every kernel module)."""
    fast = fn()
    saved = [m.AVAILABLE for m in modules]
    try:
        for m in modules:
            m.AVAILABLE = False
        slow = fn()
    finally:
        for m, v in zip(modules, saved):
            m.AVAILABLE = v
    return fast, slow


def warm_up() -> float:
    """Compile (or load from the disk cache) every kernel of the package on a tiny workload, so that
    the first frame does not pay for it; returns the seconds it took (``python -m aom_torch.core.jit``,
    which the set-up script runs). No-op where :data:`AVAILABLE` is False."""
    import time

    t = time.perf_counter()
    if not AVAILABLE:
        return 0.0
    import numpy as np

    from aom_torch.mapping._fast import box_votes
    from aom_torch.reconstruction.knn_grid import knn_distances, knn_mean_distances
    from aom_torch.segmentation import _fast as segmentation_kernels

    rng = np.random.default_rng(0)
    knn_distances(rng.random((600, 3)), 8, threads=1)
    knn_mean_distances(rng.random((600, 3)), 8, threads=1)
    box_votes(rng.random((50, 3)), rng.random((2, 22)), 0.1)
    segmentation_kernels.warm_up()
    from aom_torch.segmentation import bk

    bk.warm_up()
    try:
        from aom_torch.stairs import _fast as stairs_kernels
    except ImportError:         # no OpenCV
        stairs_kernels = None
    if stairs_kernels is not None:
        stairs_kernels.warm_up()
    from aom_torch.attributes import _fast as attribute_kernels   # no torch: the robot runtime's too

    attribute_kernels.warm_up()
    _warm_up_lifting(rng)
    try:
        import torch
    except ImportError:         # the robot runtime: only the torch-free kernels above
        return time.perf_counter() - t
    from aom_torch.attributes.testing import random_image, random_model

    model = random_model((16, 16, 32), names=["a", "b"], density=0.1)
    img = random_image(64, 80, 0)
    with torch.no_grad():
        model.predict(img, [[2, 3, 60, 50], [30, 10, 78, 62]])
    return time.perf_counter() - t


def _warm_up_lifting(rng) -> None:
    """The kernels of a view's lifting (depth segments, view cleaning, backprojection, main
    component, voxel grid) on a 64 x 80 float32 depth image, as the mapping loop calls them."""
    import numpy as np

    from aom_torch.core.geometry import backproject
    from aom_torch.reconstruction.clusters import depth_segments, main_component, view_pixels
    from aom_torch.reconstruction.voxel import voxel_downsample_weighted

    depth = rng.uniform(1.0, 1.05, (64, 80)).astype(np.float32)
    depth[:, 50:] += 0.5
    mask = np.zeros((64, 80), dtype=bool)
    mask[10:50, 20:60] = True
    for d, m in ((depth[:, :72], mask[:, :72]), (depth[:, :75], mask[:, :75]), (depth[:, :75].copy(), mask[:, :75])):
        depth_segments(d, m)                    # window and frame layouts, 8-pixel words or bytes
    keep = view_pixels(depth, mask, [mask[::-1].copy()], exclude=np.zeros_like(mask), box=(20, 10, 61, 50), focal=60.0)
    k = np.array([[60.0, 0.0, 40.0], [0.0, 60.0, 32.0], [0.0, 0.0, 1.0]])
    pts, _ = backproject(depth, k, keep)
    pts = pts[main_component(pts, 0.04, 2)]
    voxel_downsample_weighted(pts, 0.005, np.ones(len(pts)), origin=np.zeros(3))
    voxel_downsample_weighted(pts, 0.005, np.ones(len(pts)))


if __name__ == "__main__":
    if AVAILABLE:
        print(f"[setup] compiled CPU kernels ready ({warm_up():.1f} s)")
    else:
        print("[setup] numba not installed or AOM_NUMBA=0: the torch / SciPy code runs instead of compiled kernels")
