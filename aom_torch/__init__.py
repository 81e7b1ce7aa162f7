"""aom_torch: attributed object maps from RGB-D streams (Delmerico 2013), in PyTorch."""

__version__ = "0.1.0"
