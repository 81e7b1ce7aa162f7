"""ONNX export of the attribute stage: onnxruntime against eager PyTorch (agreement and CPU latency).

Exports the model (shipped one by default) at 480x640, then on simulator frames (or synthetic
ones) at 480x640 and at a second size compares the probabilities of 5 boxes, and times both
(median of the repeats, same thread count).

Usage: ``python benchmarks/bench_attributes_onnx.py [--threads 2] [--repeats 15] [--model DIR]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_attributes_features import BOXES, test_image  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--model", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (before), {os.cpu_count()} CPUs")

    from aom_torch.attributes.model import AttributeModel, default_model_dir
    from aom_torch.attributes.testing import random_model
    from export.attributes_onnx import OnnxAttributeRunner, export_attributes_onnx

    path = Path(args.model) if args.model else default_model_dir()
    if (path / "attributes.safetensors").is_file():
        model, what = AttributeModel.load(path), str(path)
    else:
        model, what = random_model((128, 256, 1000), names=[f"a{i}" for i in range(30)], density=0.01), "random codebooks"
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = Path(tmp) / "attributes.onnx"
        t = time.perf_counter()
        export_attributes_onnx(model, onnx_path, (480, 640))
        print(f"exported {what} in {time.perf_counter() - t:.1f} s ({onnx_path.stat().st_size / 1e6:.2f} MB)")
        runner = OnnxAttributeRunner(onnx_path, threads=args.threads)
        for size in ((480, 640), (360, 500)):
            worst = 0.0
            for seed in range(4):
                img = test_image(seed)
                if img.shape[:2] != size:
                    import cv2

                    img = cv2.resize(img, (size[1], size[0]), interpolation=cv2.INTER_AREA)
                sy, sx = size[0] / 480, size[1] / 640
                boxes = [[b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy] for b in BOXES]
                worst = max(worst, float(np.abs(runner(img, boxes) - model.predict(img, boxes).numpy()).max()))
            # interleaved, so that both see the same load
            ts_ort, ts_eager = [], []
            runner(img, boxes), model.predict(img, boxes)
            for _ in range(args.repeats):
                ts_ort.append(_seconds(lambda: runner(img, boxes)))
                ts_eager.append(_seconds(lambda: model.predict(img, boxes)))
            t_ort, t_eager = 1000 * statistics.median(ts_ort), 1000 * statistics.median(ts_eager)
            ratio = statistics.median(a / b for a, b in zip(ts_ort, ts_eager))
            print(f"{size[0]}x{size[1]}, 5 boxes: max |onnxruntime - torch| {worst:.1e} over 4 frames; "
                  f"latency onnxruntime {t_ort:.1f} ms, torch eager {t_eager:.1f} ms "
                  f"({args.threads} threads, medians of {args.repeats} interleaved runs) -> ratio of medians "
                  f"{t_ort / t_eager:.2f}, median of per-pair ratios {ratio:.2f}")
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (after)")
    return 0


def _seconds(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


if __name__ == "__main__":
    sys.exit(main())
