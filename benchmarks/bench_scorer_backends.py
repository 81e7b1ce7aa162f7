"""The attribute scorer on its two backends, same run: torch (``AttributeScorer``) against onnxruntime +
numpy (``OnnxAttributeScorer``), agreement and CPU latency on 640x480 frames with 5 boxes and masks.

Frames: the real RGB-D frames of ``../shared/data/real`` (Redwood, NYU, SUN; HCS masks of the
chapter-2 segmenter, made once before the timing), else synthetic frames with elliptic masks.
The box-stage graph is exported from the model (the shipped one by default) at 480x640 into a
temporary folder. Each repeat scores every frame with both scorers, alternating which goes first;
the latency is ``prepare`` + ``finish`` (what one frame of ``aom map`` costs), also shown split.
Where numba is installed, torch runs twice: with the compiled kernels (``features/_fast.py``, the
default) and with PyTorch ops only. Printed: medians over all (frame, repeat) runs, the ratio of
the medians and the median of the per-frame ratios onnxruntime / torch (the same-load figure),
and the load average.

Usage: ``python benchmarks/bench_scorer_backends.py [--threads 1] [--repeats 7] [--model DIR] [--ort-spin]``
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

BOXES = [(100, 120, 300, 400), (250, 60, 520, 300), (10.5, 300.2, 200, 479), (400, 200, 640, 480), (300, 150, 360, 240)]
CLASSES = ("chair", "sofa", "bottle", "diningtable", "tvmonitor")


def real_frames():
    """``[(name, Frame)]`` of the shared real frames at 640x480 (empty if there are none)."""
    from aom_torch.io.depth_codecs import load_nyu_frame, load_sun_frame
    from aom_torch.io.sequence import open_sequence

    real = ROOT.parent / "shared" / "data" / "real"
    if not real.is_dir():
        real = Path("/work/shared/data/real")
    if not (real / "redwood").is_dir():
        return []
    out = [(f"redwood/{i}", f) for i, f in enumerate(open_sequence(real / "redwood"))][:3]
    out.append(("nyu", load_nyu_frame(real / "single" / "NYU_color.ppm", real / "single" / "NYU_depth.pgm")))
    out.append(("sun", load_sun_frame(real / "single" / "SUN_color.jpg", real / "single" / "SUN_depth.png")))
    return [(n, f) for n, f in out if f.rgb.shape == (480, 640, 3)]


def synthetic_frames(n: int = 3):
    from aom_torch.attributes.testing import random_image
    from aom_torch.core.types import CameraIntrinsics, Frame

    return [(f"synthetic/{s}", Frame(random_image(480, 640, s), np.full((480, 640), 1.5, np.float32),
                                     CameraIntrinsics.kinect_default(640, 480), np.eye(4), 0.0)) for s in range(n)]


def ellipse_masks(h: int, w: int, boxes):
    yy, xx = np.mgrid[0:h, 0:w]
    out = []
    for x0, y0, x1, y1 in boxes:
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        out.append(((xx - cx) / (x1 - x0)) ** 2 + ((yy - cy) / (y1 - y0)) ** 2 < 0.2)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1, help="torch threads and onnxruntime intra-op threads")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--model", default=None, help="model folder (default: the shipped one)")
    ap.add_argument("--ort-spin", action="store_true",
                    help="onnxruntime's idle threads spin between ops (its default, as PyTorch's OpenMP threads "
                         "do; aom map turns it off)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (before), {os.cpu_count()} CPUs")

    from aom_torch.attributes.files import default_model_dir
    from aom_torch.attributes.model import AttributeModel
    from aom_torch.attributes.onnx_scorer import OnnxAttributeScorer
    from aom_torch.attributes.scorer import AttributeScorer
    from aom_torch.config import Config
    from aom_torch.core.types import Detection
    from aom_torch.features import _fast
    from export.attributes_onnx import export_box_stage_onnx

    folder = Path(args.model) if args.model else default_model_dir()
    fast = _fast.AVAILABLE
    cfg = Config()
    frames = real_frames()
    dets = [Detection(c, b) for c, b in zip(CLASSES, BOXES)]
    if frames:
        from aom_torch.mapping.pipeline import make_segmenter

        seg = make_segmenter("hcs", cfg)
        masks = [[m if m.any() else None for m in seg.segment(f, dets)] for _, f in frames]
        what = "real frames, HCS masks"
    else:
        frames = synthetic_frames()
        masks = [ellipse_masks(480, 640, BOXES) for _ in frames]
        what = "synthetic frames, elliptic masks"
    with tempfile.TemporaryDirectory() as tmp:
        onnx = export_box_stage_onnx(AttributeModel.load(folder), Path(tmp) / "box_stage.onnx", (480, 640))
        ort_s = OnnxAttributeScorer(folder, onnx, cfg.general.attributes, threads=args.threads, spin=args.ort_spin)
        torch_s = AttributeScorer(folder, cfg.general.attributes)
        worst = 0.0
        for (_, f), m in zip(frames, masks):
            worst = max(worst, float(np.abs(ort_s(f, dets, m) - torch_s(f, dets, m)).max()))
        n_masks = sum(x is not None for m in masks for x in m)
        print(f"{len(frames)} {what} ({n_masks} masks for {5 * len(frames)} boxes), 640x480, 5 boxes: "
              f"max |onnxruntime - torch| {worst:.1e}")
        # torch = eager PyTorch with the compiled kernels where numba is installed; torch_pure =
        # eager PyTorch ops only (AOM_NUMBA=0 behaviour); ort = the onnxruntime + numpy scorer
        names = ["torch", "ort"] + (["torch_pure"] if _fast.AVAILABLE else [])
        t = {k + part: [] for k in names for part in ("", "_prepare", "_finish")}
        scorer = {"torch": torch_s, "torch_pure": torch_s, "ort": ort_s}
        for r in range(args.repeats):
            for (_, f), m in zip(frames, masks):
                for name in names[r % len(names):] + names[:r % len(names)]:   # rotate who goes first
                    _fast.AVAILABLE = name != "torch_pure" and fast
                    s = scorer[name]
                    a = time.perf_counter()
                    p = s.prepare(f, dets)
                    b = time.perf_counter()
                    s.finish(p, f, dets, m)
                    c = time.perf_counter()
                    t[name].append(c - a)
                    t[name + "_prepare"].append(b - a)
                    t[name + "_finish"].append(c - b)
        _fast.AVAILABLE = fast
    med = {k: 1000 * statistics.median(v) for k, v in t.items()}
    label = {"torch": "torch" + (" (compiled kernels)" if fast else ""), "torch_pure": "torch (PyTorch ops only)",
             "ort": "onnxruntime"}
    print(f"latency per frame (prepare + finish; {args.threads} thread(s){', onnxruntime spinning' if args.ort_spin else ''}, medians of {len(t['ort'])} interleaved "
          "runs): " + ", ".join(f"{label[k]} {med[k]:.1f} ms (prepare {med[k + '_prepare']:.1f} + finish "
                               f"{med[k + '_finish']:.1f})" for k in names))
    for ref in [k for k in names if k != "ort"]:
        pair = statistics.median(a / b for a, b in zip(t["ort"], t[ref]))
        print(f"ratio onnxruntime / {label[ref]}: of the medians {med['ort'] / med[ref]:.2f}, median of per-frame "
              f"ratios {pair:.2f}; prepare {med['ort_prepare'] / med[ref + '_prepare']:.2f}, finish "
              f"{med['ort_finish'] / med[ref + '_finish']:.2f}")
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (after)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
