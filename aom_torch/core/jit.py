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


def compile_kernels(namespace: dict, names: Iterable[str], fma_name: str | None = None) -> None:
    """Jit the functions ``names`` of ``namespace`` (a module's ``globals()``) once.

    ``fma_name``: a name in ``namespace`` to bind to a float32 fused multiply-add intrinsic
    (``a * b + c`` rounded once, as CPU convolution kernels accumulate) before compiling.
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
            namespace[name] = numba.njit(cache=True, nogil=True, boundscheck=False, fastmath=False)(namespace[name])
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
