"""Foreground segmentation inside detection boxes (chapter 2)."""
