"""Input and output: image files, sequences (TUM, Redwood), detections, intrinsics."""
