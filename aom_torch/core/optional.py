"""Optional heavy packages, imported where they are used, with an error that names the fix.

The robot runtime (docs/robot.md) runs ``aom map`` without torch: every module on that path
imports torch inside the tensor branches only. A setting that needs torch in such an environment
(``attributes.backend: torch``, ``reconstruction.knn_backend: torch``, HCSN segmentation,
training, export) raises :class:`MissingDependencyError`, which the CLI prints as one line.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Optional

from aom_torch.core.errors import AomError

FULL_INSTALL = "pip install aom-torch (the full library, with torch)"


class MissingDependencyError(AomError, ImportError):
    """A setting needs a package this environment does not have; the message names the setting,
    the package, the install command and, where there is one, the setting that works without it."""


def require(module: str, needed_for: str, install: str = FULL_INSTALL, instead: str = "") -> ModuleType:
    """``importlib.import_module(module)``, or :class:`MissingDependencyError` naming ``needed_for``
    (the setting or feature that wants it), ``install`` and the alternative ``instead``.

    >>> require("math", "a doctest").pi > 3
    True
    >>> require("no_such_package_aom", "reconstruction.knn_backend: torch", instead="knn_backend: scipy")
    Traceback (most recent call last):
    ...
    aom_torch.core.optional.MissingDependencyError: reconstruction.knn_backend: torch needs the no_such_package_aom package, which is not installed: pip install aom-torch (the full library, with torch), or use knn_backend: scipy
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        or_else = f", or use {instead}" if instead else ""
        raise MissingDependencyError(f"{needed_for} needs the {module} package, which is not installed: "
                                     f"{install}{or_else}") from None


#: optional packages and how to install them (the distribution names of pyproject.toml's extras)
INSTALL_HINTS = {
    "torch": FULL_INSTALL, "kornia": FULL_INSTALL, "torchvision": FULL_INSTALL,
    "lightning": "pip install aom-torch[train]", "sklearn": "pip install aom-torch[train]",
    "onnx": "pip install aom-torch[onnx]", "onnxruntime": "pip install onnxruntime",
    "maxflow": "pip install PyMaxflow", "open3d": "pip install open3d", "rosbags": "pip install aom-torch[ros]",
    "matplotlib": "pip install aom-torch[viz]", "networkx": "pip install aom-torch[viz]",
}


def missing_package_message(exc: BaseException) -> Optional[str]:
    """One line for a :class:`ModuleNotFoundError` of an optional package (:data:`INSTALL_HINTS`),
    e.g. ``aom train`` in the robot runtime; None for any other error (a bug, not a missing extra).

    >>> missing_package_message(ModuleNotFoundError("No module named 'torch'", name="torch"))
    'needs the torch package, which is not installed: pip install aom-torch (the full library, with torch)'
    >>> missing_package_message(ModuleNotFoundError("No module named 'aom_torch.nope'", name="aom_torch.nope")) is None
    True
    """
    if not isinstance(exc, ModuleNotFoundError) or not exc.name:
        return None
    root = exc.name.split(".")[0]
    if root not in INSTALL_HINTS:
        return None
    return f"needs the {root} package, which is not installed: {INSTALL_HINTS[root]}"


def have(module: str) -> bool:
    """Whether ``module`` can be imported (it is imported if so)."""
    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True


def lazy_exports(package: str, where: dict[str, str], namespace: dict):
    """``(__getattr__, __dir__)`` for a package whose names load their submodule on first use
    (PEP 562): ``where`` maps each exported name to its submodule of ``package``. So importing
    the package loads none of its submodules (and none of torch).

    >>> getattr_, dir_ = lazy_exports("aom_torch.core", {"InputError": "errors"}, {})
    >>> getattr_("InputError").__name__, dir_()
    ('InputError', ['InputError'])
    """
    def __getattr__(name: str):
        if name in where:
            return getattr(importlib.import_module(f"{package}.{where[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(where))

    return __getattr__, __dir__
