"""Semantic attributes (chapter 4): classifiers over the Alg. 4.1 features, scorer, Object Attribute Descriptor."""

from aom_torch.attributes.model import AttributeModel, attribute_probabilities, default_model_dir, load_attribute_model
from aom_torch.attributes.oad import ObjectAttributeDescriptor
from aom_torch.attributes.scorer import AttributeScorer

__all__ = ["AttributeModel", "AttributeScorer", "ObjectAttributeDescriptor", "attribute_probabilities",
           "default_model_dir", "load_attribute_model"]
