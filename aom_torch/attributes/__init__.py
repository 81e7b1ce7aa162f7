"""Semantic attributes (chapter 4): features, codebooks, scoring, Object Attribute Descriptor."""

from aom_torch.attributes.oad import ObjectAttributeDescriptor

__all__ = ["ObjectAttributeDescriptor"]
