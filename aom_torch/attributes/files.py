"""Names of the attribute model's two files and where the shipped model lives (no torch needed).

The box model (:mod:`aom_torch.attributes.model`) and the mask head
(:mod:`aom_torch.attributes.pooling`) share the two files; the onnxruntime scorer
(:mod:`aom_torch.attributes.onnx_scorer`) reads them with numpy only.
"""

from __future__ import annotations

from pathlib import Path

MODEL_FORMAT = "aom_torch.attributes"
MODEL_VERSION = 1
TENSORS_FILE = "attributes.safetensors"
META_FILE = "attributes.yaml"
ONNX_FILE = "attributes_box_stage.onnx"
"""Default name of the box stage's ONNX graph (``aom export attributes``) inside a model folder."""


def default_model_dir() -> Path:
    """The simulator-trained model shipped inside the package."""
    return Path(__file__).resolve().parent.parent / "models" / "attributes_sim"
