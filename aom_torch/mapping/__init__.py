"""The attributed object map (chapter 5): object models, assignment, merging, persistence."""

from aom_torch.mapping.objects import AttributedObjectMap, Box3D, ObjectData, ObjectModel, Observation

__all__ = ["AttributedObjectMap", "Box3D", "ObjectData", "ObjectModel", "Observation"]
