"""Names of the attribute model's two files and where the shipped model lives (no torch needed).

The box model (:mod:`aom_torch.attributes.model`) and the mask head
(:mod:`aom_torch.attributes.pooling`) share the two files; the onnxruntime scorer
(:mod:`aom_torch.attributes.onnx_scorer`) reads them with numpy only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

MODEL_FORMAT = "aom_torch.attributes"
MODEL_VERSION = 1
TENSORS_FILE = "attributes.safetensors"
META_FILE = "attributes.yaml"
ONNX_FILE = "attributes_box_stage.onnx"
"""Default name of the box stage's ONNX graph (``aom export attributes``) inside a model folder."""


def default_model_dir() -> Path:
    """The simulator-trained model shipped inside the package."""
    return Path(__file__).resolve().parent.parent / "models" / "attributes_sim"


def read_model_meta(folder) -> tuple[Path, dict[str, Any]]:
    """The tensors file and the parsed YAML of the model in ``folder``, after the checks both
    loaders share: both files present, valid YAML, this format, a version this code reads.

    Raises:
        ModelFileError: naming the file at fault.
    """
    import yaml

    from aom_torch.core.errors import ModelFileError

    root = Path(folder)
    tfile, mfile = root / TENSORS_FILE, root / META_FILE
    for f in (tfile, mfile):
        if not f.is_file():
            raise ModelFileError(f"attribute model file is missing (expected {TENSORS_FILE} and {META_FILE}; "
                                 "train one with `aom train attributes`)", f)
    try:
        meta = yaml.safe_load(mfile.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"not valid YAML ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})",
                             mfile) from None
    if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise ModelFileError(f"not an attribute model: format is {got!r}, expected {MODEL_FORMAT!r}", mfile)
    try:
        version = int(meta.get("version", -1))
    except (TypeError, ValueError):
        raise ModelFileError(f"malformed attribute model (version {meta.get('version')!r})", mfile) from None
    if version > MODEL_VERSION:
        raise ModelFileError(f"model version {meta.get('version')} is newer than this aom_torch "
                             f"reads ({MODEL_VERSION})", mfile)
    return tfile, meta
