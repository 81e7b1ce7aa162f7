"""Semantic attributes (chapter 4): classifiers over the Alg. 4.1 features, scorer, Object Attribute Descriptor.

The names below are imported on first use (PEP 562), so that the onnxruntime scorer
(:mod:`aom_torch.attributes.onnx_scorer`) and the numpy modules of this package load without torch.
"""

from __future__ import annotations

from aom_torch.core.optional import lazy_exports

_WHERE = {"AttributeModel": "model", "attribute_probabilities": "model", "default_model_dir": "files",
          "load_attribute_model": "model", "ObjectAttributeDescriptor": "oad", "AttributeScorer": "scorer",
          "OnnxAttributeScorer": "onnx_scorer"}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
