"""``aom export``: export tensor stages to ONNX for the robot runtime.

``aom export onnx --out attributes.onnx [--model MODEL_DIR] [--size 480x640]`` writes one graph
from (uint8 RGB image, boxes) to attribute probabilities, then checks it with onnxruntime
against PyTorch on a synthetic frame. The export code lives in the source checkout's
``export/`` folder and needs the ``onnx`` extra (``pip install aom-torch[onnx]``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aom_torch.cli.common import NotBuiltError, add_config_arg


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("export", help="export tensor stages to ONNX",
                       description="Export the attribute stage (features -> attribute probabilities) to one "
                                   "ONNX graph and check it against PyTorch with onnxruntime.")
    p.add_argument("format", choices=["onnx"], help="export format")
    p.add_argument("--out", required=True, metavar="FILE", help="output .onnx file")
    p.add_argument("--model", metavar="MODEL_DIR",
                   help="attribute model folder (default: attributes.model, else the shipped simulator model)")
    p.add_argument("--size", default="480x640", metavar="HxW",
                   help="image size of the tracing example, rows x columns (default 480x640; the graph "
                        "takes any size, but HOG pyramid levels too small at this size are left out)")
    p.add_argument("--no-check", action="store_true", help="skip the onnxruntime check")
    add_config_arg(p)
    p.set_defaults(func=run)
    return p


def _parse_size(text: str) -> tuple[int, int]:
    from aom_torch.core.errors import InputError

    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size: expected HxW such as 480x640, got {text!r}") from None
    if h < 16 or w < 16:
        raise InputError(f"--size: the graph needs at least 16x16 pixels, got {text}")
    return h, w


def _import_export():
    try:
        import export.attributes_onnx  # noqa: F401
        return
    except ModuleNotFoundError as exc:
        err = exc
    root = Path(__file__).resolve().parents[2]
    if (root / "export" / "attributes_onnx.py").is_file() and str(root) not in sys.path:
        sys.path.insert(0, str(root))
        try:
            import export.attributes_onnx  # noqa: F401,F811
            return
        except ModuleNotFoundError as exc2:
            err = exc2
    missing = (err.name or "export").split(".")[0]
    if missing in ("onnx", "onnxruntime"):
        raise NotBuiltError(f"ONNX export needs the 'onnx' extra ({missing} is missing): "
                            "pip install aom-torch[onnx]") from None
    raise NotBuiltError("export code not found: run `aom export` from a source checkout "
                        "(it lives in the repository's export/ folder)") from None


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from aom_torch.attributes.model import load_attribute_model
    from aom_torch.attributes.testing import random_image
    from aom_torch.config import load_config

    cfg = load_config(args.config)
    size = _parse_size(args.size)
    out = Path(args.out)
    if out.exists() and out.is_dir():
        from aom_torch.core.errors import InputError

        raise InputError("--out must be a file, not a folder", out)
    model = load_attribute_model(args.model or cfg.attributes.model)
    _import_export()
    from export.attributes_onnx import OnnxAttributeRunner, export_attributes_onnx

    export_attributes_onnx(model, out, size)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB, {len(model.names)} attributes, traced at "
          f"{size[0]}x{size[1]})")
    if not args.no_check:
        h, w = size
        img = random_image(h, w, seed=1)
        boxes = [[0, 0, w // 2, h // 2], [w // 4, h // 4, w, h]]
        got = OnnxAttributeRunner(out)(img, boxes)
        ref = model.predict(img, boxes).numpy()
        diff = float(np.abs(got - ref).max())
        print(f"onnxruntime vs PyTorch on a {h}x{w} test frame: max |difference| {diff:.2e}")
    return 0
