"""Writes ``reference_features.npz``: the 9688-d features of the implementation of 2026-12-17
(before the speed work of issue 4), kept so that faster code can be checked against them.

Codebooks: those of the shipped model at that date (stored in the file, so that retraining the
shipped model does not change the reference). Frames: two real 640x480 frames of the repository
(docs/segmentation), two synthetic ones (aom_torch.attributes.testing.random_image), one real
frame cropped to 360x500; 5 boxes each (the benchmark's, scaled), plus a frame with one small box.

Run from the repository root: ``.venv/bin/python tests/features/data/make_reference.py``.
Do not rerun it after changing the features: that would make the reference test compare the
code with itself.
"""

from pathlib import Path

import numpy as np
import torch
from PIL import Image

from aom_torch.attributes.model import AttributeModel, default_model_dir
from aom_torch.attributes.testing import random_image

ROOT = Path(__file__).resolve().parents[3]
BOXES = [[40, 180, 190, 410], [300, 250, 630, 420], [200, 300, 420, 440], [380, 60, 540, 160], [250, 120, 275, 190]]


def frames():
    real = [np.asarray(Image.open(ROOT / "docs" / "segmentation" / f).convert("RGB"))
            for f in ("real_redwood_0_frame.png", "real_nyu_frame.png")]
    out = [("real_redwood_0", real[0], BOXES), ("real_nyu", real[1], BOXES),
           ("synthetic_0", random_image(480, 640, 0), BOXES), ("synthetic_1", random_image(480, 640, 1), BOXES)]
    sy, sx = 360 / 480, 500 / 640
    out.append(("real_redwood_0_360x500", np.ascontiguousarray(real[0][60:420, 70:570]),
                [[b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy] for b in BOXES]))
    out.append(("real_nyu_one_small_box", real[1], [[301.5, 207.2, 340.0, 251.9]]))
    return out


def main() -> None:
    torch.set_num_threads(1)
    model = AttributeModel.load(default_model_dir())
    f = model.features
    data = {"colour_centres": f.colour_centres.numpy(), "texton_centres": f.texton_centres.numpy(),
            "hog_centres": f.hog_centres.numpy(), "names": np.array([n for n, _, _ in frames()])}
    for name, img, boxes in frames():
        x = f.extract(img, boxes).numpy()
        data[f"{name}/boxes"] = np.asarray(boxes, np.float64)
        data[f"{name}/shape"] = np.asarray(img.shape[:2])
        rows, cols = np.nonzero(x)
        data[f"{name}/rows"] = rows.astype(np.int16)
        data[f"{name}/cols"] = cols.astype(np.int16)
        data[f"{name}/values"] = x[rows, cols].astype(np.float32)
    np.savez_compressed(Path(__file__).with_name("reference_features.npz"), **data)


if __name__ == "__main__":
    main()
