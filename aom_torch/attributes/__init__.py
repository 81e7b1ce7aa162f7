"""Semantic attributes (chapter 4): classifiers over the Alg. 4.1 features, scorer, Object Attribute Descriptor.

The names below are imported on first use (PEP 562), so that the onnxruntime scorer
(:mod:`aom_torch.attributes.onnx_scorer`) and the numpy modules of this package load without torch.
"""

from __future__ import annotations

import importlib

_WHERE = {"AttributeModel": "model", "attribute_probabilities": "model", "default_model_dir": "files",
          "load_attribute_model": "model", "ObjectAttributeDescriptor": "oad", "AttributeScorer": "scorer",
          "OnnxAttributeScorer": "onnx_scorer"}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
