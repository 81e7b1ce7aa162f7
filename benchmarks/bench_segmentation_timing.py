"""One-core time per box of the chapter-2 segmenter (prior + pairwise + cut) against GrabCut.

Boxes of exactly 100x100 and 200x200 px centred on objects of held-out simulator frames (or of
hand-made scenes with ``--synthetic``). Each method segments each box ``--repeats`` times; the
figure is the median over all calls, and each run of the whole script is one sample: run it
several times (``--runs``) and the medians of the runs are reported with their spread.
torch and OpenCV run on one thread. The time is ``MRFSegmenter.segment_frame`` end to end
(crop, potentials, cut, mask and 3D points) for the MRF variants, and
``GrabCutSegmenter.segment`` (5 iterations, on the box grown by 10 %) for GrabCut.

Usage::

    python benchmarks/bench_segmentation_timing.py            # 3 runs, writes docs/segmentation/timing.md
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from aom_torch.core.types import CameraIntrinsics, Detection, Frame  # noqa: E402
from aom_torch.segmentation.baselines import GrabCutSegmenter  # noqa: E402
from aom_torch.segmentation.mrf import MRFSegmenter  # noqa: E402
from aom_torch.segmentation.osh import load_osh  # noqa: E402

METHODS = ("hcs", "hc", "hs", "gcs", "hcsn", "grabcut")
SIZES = (100, 200)


def frames_and_boxes(seeds: list[int], frames: int, size: int):
    """(frame, class, box) with a ``size`` x ``size`` box centred on a visible target object."""
    from training.train_osh import sim_frames

    out = []
    for img in sim_frames(seeds, ["lounge", "office", "kitchen", "bedroom"], frames, 640, 480):
        k = img.intrinsics or CameraIntrinsics.kinect_default(640, 480)
        f = Frame(img.rgb, img.depth, k, np.eye(4), 0.0)
        for b in img.boxes:
            x0, y0, x1, y1 = b.box
            if b.mask.sum() < 500:
                continue
            cx, cy = (x0 + x1) // 2, (y0 + y1) // 2
            bx = (cx - size // 2, cy - size // 2, cx + size // 2, cy + size // 2)
            if bx[0] >= 0 and bx[1] >= 0 and bx[2] <= 640 and bx[3] <= 480:
                out.append((f, b.class_name, bx))
    return out


def one_run(cases: dict, osh, repeats: int) -> dict:
    res: dict = {}
    for m in METHODS:
        seg = GrabCutSegmenter(5) if m == "grabcut" else MRFSegmenter(osh, method=m)
        for size, items in cases.items():
            ts = []
            for f, cls, box in items:
                det = [Detection(cls, box)]
                seg.segment(f, det)  # warm-up
                for _ in range(repeats if m != "grabcut" else max(1, repeats // 3)):
                    t0 = time.perf_counter()
                    seg.segment(f, det)
                    ts.append(time.perf_counter() - t0)
            res[(m, size)] = float(np.median(ts))
    return res


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", default="1100-1101", help="held-out simulator seeds for the boxes")
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--boxes", type=int, default=8, help="boxes per size")
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--osh", default=None)
    p.add_argument("--out", default=str(ROOT / "docs" / "segmentation"))
    args = p.parse_args(argv)

    import cv2
    import torch

    from training.train_osh import parse_seeds

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    osh = load_osh(args.osh)
    cases = {s: frames_and_boxes(parse_seeds(args.seeds), args.frames, s)[: args.boxes] for s in SIZES}
    runs = [one_run(cases, osh, args.repeats) for _ in range(args.runs)]
    lines = ["| method | 100x100 ms (median of runs, min-max) | ratio to GrabCut | 200x200 ms | ratio to GrabCut |",
             "| --- | --- | --- | --- | --- |"]
    table: dict = {}
    for m in METHODS:
        row = [m.upper() if m != "grabcut" else "GrabCut (5 it.)"]
        for s in SIZES:
            v = np.array([r[(m, s)] for r in runs]) * 1e3
            g = np.array([r[("grabcut", s)] for r in runs]) * 1e3
            table[f"{m}@{s}"] = {"median_ms": float(np.median(v)), "runs_ms": v.tolist(),
                                 "grabcut_ratio": float(np.median(g) / np.median(v))}
            row += [f"{np.median(v):.2f} ({v.min():.2f}-{v.max():.2f})", f"{np.median(g) / np.median(v):.1f}x"]
        lines.append("| " + " | ".join(row) + " |")
    md = "\n".join(lines)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cpu = platform.processor() or platform.machine()
    (out / "timing.md").write_text(
        f"One-core time per box (torch and OpenCV on 1 thread; {cpu}; {len(cases[100])} and {len(cases[200])} "
        f"boxes of held-out frames x {args.repeats} repeats, {args.runs} runs). "
        "Reproduce: `python benchmarks/bench_segmentation_timing.py`.\n\n" + md + "\n")
    (out / "timing.json").write_text(json.dumps(table, indent=1))
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
