"""One-core time per box of the chapter-2 segmenter (prior + pairwise + cut) against GrabCut.

Boxes of exactly 100x100 and 200x200 px centred on objects of held-out simulator frames (the
seeds / rooms of ``bench_segmentation.py``, so its frame cache is reused). Each method segments
each box ``--repeats`` times; a method's figure is the median over all calls of one run, and the
script makes ``--runs`` runs, interleaving the methods, and reports the median of the runs with
their spread. torch and OpenCV run on one thread.

Two clocks: wall time (``perf_counter``) and the thread's CPU time (``thread_time``; on a shared,
overloaded machine the CPU time is the better estimate of what a quiet core would give).

What is timed:

- ``core`` (the figure of the issue, prior + pairwise + cut): ``MRFSegmenter.box_mask`` for one
  box: crop, the terms (on the CPU the numpy terms of :mod:`aom_torch.segmentation.cpu_terms`)
  and the graph cut, plus, for the default HCS on boxes of at least ``refine_min_pixels``, the
  appearance refinement; ``hcs0`` is HCS without refinement (chapter 2), the peer the refined
  default is compared with (ratio printed); ``hcs_tensor`` is the default HCS with the tensor
  terms of :class:`MRFPotentials` (the path CUDA takes; on the CPU the previous implementation),
  for the speed-up of the numpy terms; the other variants run as chapter 2 (HCSN always takes
  the tensor terms);
- ``e2e``: ``MRFSegmenter.segment_frame`` end to end (adds the image-sized mask and the 3D
  points in camera and world frames);
- GrabCut: ``GrabCutSegmenter.segment`` (5 iterations, on the box grown by 10 %);
- ``frame``: the mapping pipeline's call, ``MRFSegmenter.segment`` on a 640x480 frame with 5
  boxes of 300x300 px (HCS).

Usage::

    python benchmarks/bench_segmentation_timing.py            # writes docs/segmentation/timing.md/.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Optional

for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):  # one core, before numpy loads
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from aom_torch.config import SegmentationConfig  # noqa: E402
from aom_torch.core.types import CameraIntrinsics, Detection, Frame  # noqa: E402
from aom_torch.segmentation.baselines import GrabCutSegmenter  # noqa: E402
from aom_torch.segmentation.mrf import MRFSegmenter  # noqa: E402
from aom_torch.segmentation.osh import load_osh  # noqa: E402

METHODS = ("hcs", "hcs0", "hcs_tensor", "hc", "hs", "gcs", "hcsn", "grabcut")
#: hcs0: HCS as chapter 2 publishes it (``refine_iterations=0``), the peer of the default HCS;
#: hcs_tensor: the default HCS with the tensor terms (``box_terms = None``).
LABELS = {"grabcut": "GrabCut (5 it.)", "hcs0": "HCS, no refinement", "hcs_tensor": "HCS, tensor terms"}
SIZES = (100, 200)
ROOMS = ("lounge", "corridor", "office", "kitchen", "diningroom", "bedroom")


def frames_and_boxes(seeds: list[int], frames: int, size: int):
    """(frame, class, box) with a ``size`` x ``size`` box centred on a visible target object."""
    from training.train_osh import sim_frames

    out = []
    for img in sim_frames(seeds, ROOMS, frames, 640, 480):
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


def core_call(seg: MRFSegmenter, frame: Frame, cls: str, box):
    """Prior + pairwise + cut for one box: what the speed goal of the issue counts."""
    return seg.box_mask(frame, box, seg.class_index(cls))


def timed(fn, repeats: int) -> tuple[list[float], list[float]]:
    fn()  # warm-up
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    return wall, cpu


def one_run(cases: dict, segs: dict, repeats: int, frame_case) -> dict:
    res: dict = {}
    for m, seg in segs.items():
        for size, items in cases.items():
            acc = {"e2e": ([], []), "core": ([], [])}
            for f, cls, box in items:
                det = [Detection(cls, box)]
                r = repeats if m != "grabcut" else max(1, repeats // 3)
                w, c = timed(lambda: seg.segment(f, det), r)
                acc["e2e"][0].extend(w)
                acc["e2e"][1].extend(c)
                if m != "grabcut":
                    w, c = timed(lambda: core_call(seg, f, cls, box), r)
                    acc["core"][0].extend(w)
                    acc["core"][1].extend(c)
            for kind, (w, c) in acc.items():
                if w:
                    res[(m, kind, size)] = (float(np.median(w)), float(np.median(c)))
    f, dets = frame_case
    w, c = timed(lambda: segs["hcs"].segment(f, dets), max(3, repeats // 3))
    res[("hcs", "frame", 0)] = (float(np.median(w)), float(np.median(c)))
    return res


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", default="1000-1003", help="held-out simulator seeds for the boxes")
    p.add_argument("--frames", type=int, default=10, help="frames per sequence (10 = the cache of bench_segmentation)")
    p.add_argument("--boxes", type=int, default=8, help="boxes per size")
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--osh", default=None)
    p.add_argument("--methods", default=",".join(METHODS),
                   help="subset of " + ",".join(METHODS) + " (hcs and grabcut are needed)")
    p.add_argument("--out", default=str(ROOT / "docs" / "segmentation"))
    args = p.parse_args(argv)

    import cv2
    import torch

    from training.train_osh import parse_seeds

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    osh = load_osh(args.osh)
    seeds = parse_seeds(args.seeds)
    cases = {s: frames_and_boxes(seeds, args.frames, s)[: args.boxes] for s in SIZES}
    f0 = cases[200][0][0]
    frame_case = (f0, [Detection(c, (x, y, x + 300, y + 300)) for c, x, y in
                       [("chair", 0, 0), ("sofa", 340, 0), ("diningtable", 170, 90), ("tvmonitor", 340, 180),
                        ("bottle", 0, 180)]])
    methods = [m for m in METHODS if m in args.methods.split(",")]

    def make(m):
        if m == "grabcut":
            return GrabCutSegmenter(5)
        if m == "hcs_tensor":
            seg = MRFSegmenter(osh, method="hcs")
            seg.box_terms = None
            return seg
        if m == "hcs0":
            return MRFSegmenter(osh, SegmentationConfig(refine_iterations=0), method="hcs")
        if m != "hcs":  # the other variants as chapter 2 (Fig. 2.5)
            return MRFSegmenter(osh, SegmentationConfig(refine_iterations=0), method=m)
        return MRFSegmenter(osh, method=m)

    segs = {m: make(m) for m in methods}
    load0 = os.getloadavg()
    runs = [one_run(cases, segs, args.repeats, frame_case) for _ in range(args.runs)]
    load1 = os.getloadavg()

    def stat(key, clock):
        v = np.array([r[key][clock] for r in runs]) * 1e3
        return float(np.median(v)), v

    lines = ["| method | clock | 100x100 core ms (min-max) | GrabCut / core | 100x100 e2e ms | "
             "200x200 core ms (min-max) | GrabCut / core | 200x200 e2e ms |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    table: dict = {}
    for m in methods:
        for clock, cname in ((0, "wall"), (1, "cpu")):
            row = [LABELS.get(m, m.upper()), cname]
            for s in SIZES:
                g, _ = stat(("grabcut", "e2e", s), clock)
                e, ev = stat((m, "e2e", s), clock)
                if m == "grabcut":
                    row += [f"{e:.2f} ({ev.min():.2f}-{ev.max():.2f})", "1.0x", f"{e:.2f}"]
                    table[f"{m}@{s}:{cname}"] = {"median_ms": e, "runs_ms": ev.tolist()}
                    continue
                c, cv = stat((m, "core", s), clock)
                table[f"{m}@{s}:{cname}"] = {"core_median_ms": c, "core_runs_ms": cv.tolist(), "e2e_median_ms": e,
                                             "grabcut_ms": g, "grabcut_over_core": g / c}
                row += [f"{c:.2f} ({cv.min():.2f}-{cv.max():.2f})", f"{g / c:.1f}x", f"{e:.2f}"]
            lines.append("| " + " | ".join(row) + " |")
    ratio_line = ""
    if "hcs0" in segs:
        rs = [f"{s}x{s}: {stat(('hcs', 'core', s), 1)[0] / stat(('hcs0', 'core', s), 1)[0]:.2f}x" for s in SIZES]
        ratio_line = ("Default HCS (refine_iterations=%d) over HCS without refinement, core CPU time: %s."
                      % (segs["hcs"].config.refine_iterations, ", ".join(rs)))
        table["hcs_over_hcs0_core_cpu"] = {s: stat(("hcs", "core", s), 1)[0] / stat(("hcs0", "core", s), 1)[0]
                                           for s in SIZES}
    if "hcs_tensor" in segs:
        rs = [f"{s}x{s}: {stat(('hcs_tensor', 'core', s), 1)[0] / stat(('hcs', 'core', s), 1)[0]:.2f}x" for s in SIZES]
        ratio_line += ("\n\n" if ratio_line else "") + (
            "HCS with the tensor terms over HCS with the numpy terms (the CPU default), core CPU time: %s."
            % ", ".join(rs))
        table["hcs_tensor_over_hcs_core_cpu"] = {
            s: stat(("hcs_tensor", "core", s), 1)[0] / stat(("hcs", "core", s), 1)[0] for s in SIZES}
    fw, _ = stat(("hcs", "frame", 0), 0)
    fc, _ = stat(("hcs", "frame", 0), 1)
    table["hcs_frame_5x300"] = {"wall_ms": fw, "cpu_ms": fc}
    table["loadavg"] = [load0, load1]
    md = "\n".join(lines)
    frame_line = (f"HCS on a 640x480 frame with 5 boxes of 300x300 (`MRFSegmenter.segment`): "
                  f"{fw:.1f} ms wall, {fc:.1f} ms CPU per frame.")
    load_line = f"Load average at start {load0[0]:.2f}, at end {load1[0]:.2f} (1-min)."
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cpu = platform.processor() or platform.machine()
    (out / "timing.md").write_text(
        f"One-core time per box (torch and OpenCV on 1 thread; {cpu}, {os.cpu_count()} cores; "
        f"{len(cases[100])} and {len(cases[200])} boxes of held-out frames x {args.repeats} repeats, "
        f"{args.runs} runs; median of runs). core = crop + prior + pairwise + cut; e2e = "
        "`segment_frame` with mask and 3D points. Reproduce: `python benchmarks/bench_segmentation_timing.py`.\n\n"
        + md + "\n\n" + (ratio_line + "\n\n" if ratio_line else "") + frame_line + "\n\n" + load_line + "\n")
    (out / "timing.json").write_text(json.dumps(table, indent=1))
    print(md)
    if ratio_line:
        print(ratio_line)
    print(frame_line)
    print(load_line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
