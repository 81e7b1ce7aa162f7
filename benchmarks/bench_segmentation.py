"""Table 2.1 on a held-out synthetic set: per-class precision / recall of the five MRF variants,
with two baselines on the same boxes in the same run (the whole box; OpenCV GrabCut initialised
with the box, 5 iterations), and Fig. 2.5 (time per box against pixels per box).

Data: simulator sequences with seeds and room types disjoint from the OSH training set (the
shipped model's YAML records its training seeds; the run refuses overlapping seeds). Boxes are
the simulator's ground-truth boxes of visible target objects with at least ``--min-pixels``
visible pixels and sides of at least ``--min-side`` px; the truth is the instance mask.

Scores, as §2.3.2: precision and recall of each box's mask against the truth inside the box,
averaged over the boxes of a class; "overall" is the mean of the class values (as Table 2.2's
note says), and F1 is computed from the overall precision and recall.

Rows: GCS, HS, HC and HCSN as chapter 2 publishes them (``refine_iterations=0``); HCS with the
default configuration, which adds the per-box appearance refinement of
:mod:`aom_torch.segmentation.refine` (``refine_iterations=1``); the extra rows (``--extra``,
overrides on the default configuration) give HCS without refinement (chapter 2), GCS with
refinement and HCS with beta=16.

Usage::

    python benchmarks/bench_segmentation.py                     # the documented run
    python benchmarks/bench_segmentation.py --test-seeds 1000-1003 --frames 6   # quick look

Writes ``docs/segmentation/table_2_1.md``, ``table_2_1.json`` and ``fig_2_5_time_vs_pixels.png``
(``--out`` to change the folder). Timings here are one thread (torch and OpenCV set to 1 thread);
the figure plots the thread's CPU time (``time.thread_time``), which a shared, overloaded machine
distorts less than wall time (both are in the JSON records). ``bench_segmentation_timing.py``
gives the speed figures of the issue.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Iterable, Optional

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from aom_torch.config import SegmentationConfig  # noqa: E402
from aom_torch.core.types import CameraIntrinsics, Detection, Frame  # noqa: E402
from aom_torch.segmentation.baselines import GrabCutSegmenter, WholeBoxSegmenter  # noqa: E402
from aom_torch.segmentation.mrf import MRFSegmenter  # noqa: E402
from aom_torch.segmentation.osh import load_osh  # noqa: E402
from training.train_osh import LabelledImage, parse_seeds, sim_frames  # noqa: E402

VARIANTS = ("gcs", "hs", "hc", "hcs", "hcsn")
BASELINES = ("wholebox", "grabcut")
#: Held-out room types (cycled over the seeds): new seeds of the five training types (new rooms and
#: object instances) and the corridor, a type never seen in training. Stairwells have no
#: non-parametric targets.
TEST_ROOMS = ("lounge", "corridor", "office", "kitchen", "diningroom", "bedroom")
CLASSES = ("bottle", "chair", "sofa", "diningtable", "tvmonitor")


def select_boxes(img: LabelledImage, min_pixels: int, min_side: int):
    for b in img.boxes:
        x0, y0, x1, y1 = b.box
        if b.class_name not in CLASSES or min(x1 - x0, y1 - y0) < min_side:
            continue
        if int(b.mask[y0:y1, x0:x1].sum()) < min_pixels:
            continue
        yield b


def precision_recall(mask: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    tp = float((mask & truth).sum())
    p = tp / mask.sum() if mask.sum() else 0.0
    r = tp / truth.sum() if truth.sum() else 0.0
    return p, r


def evaluate(images: Iterable[LabelledImage], segmenters: dict, min_pixels: int, min_side: int,
             progress: bool = True) -> list[dict]:
    """One record per (box, method): class, pixels, precision, recall, seconds."""
    records: list[dict] = []
    n_img = 0
    warm: set[str] = set()
    for img in images:
        n_img += 1
        k = img.intrinsics or CameraIntrinsics.kinect_default(img.depth.shape[1], img.depth.shape[0])
        frame = Frame(img.rgb, img.depth, k, np.eye(4), 0.0, name=img.name)
        for bi, b in enumerate(select_boxes(img, min_pixels, min_side)):
            x0, y0, x1, y1 = b.box
            truth = b.mask[y0:y1, x0:x1]
            det = Detection(b.class_name, b.box)
            for name, seg in segmenters.items():
                if name not in warm:  # the first call pays for lazy initialisation
                    seg.segment(frame, [det])
                    warm.add(name)
                t0, c0 = time.perf_counter(), time.thread_time()
                m = seg.segment(frame, [det])[0]
                dc = time.thread_time() - c0
                dt = time.perf_counter() - t0
                p, r = precision_recall(m[y0:y1, x0:x1], truth)
                records.append({"image": img.name, "box": bi, "class": b.class_name, "method": name,
                                "pixels": (x1 - x0) * (y1 - y0), "precision": p, "recall": r, "seconds": dt,
                                "cpu_seconds": dc})
        if progress and n_img % 10 == 0:
            print(f"  {n_img} images, {len(records) // max(len(segmenters), 1)} boxes", file=sys.stderr, flush=True)
    return records


def summarise(records: list[dict], methods: Iterable[str]) -> dict:
    """``{method: {class: (P, R, n), "overall": (P, R, F1)}}``."""
    acc: dict = defaultdict(lambda: defaultdict(list))
    for r in records:
        acc[r["method"]][r["class"]].append((r["precision"], r["recall"]))
    out: dict = {}
    for m in methods:
        per = {c: (float(np.mean([v[0] for v in acc[m][c]])), float(np.mean([v[1] for v in acc[m][c]])),
                   len(acc[m][c])) for c in CLASSES if acc[m][c]}
        if not per:
            continue
        p = float(np.mean([v[0] for v in per.values()]))
        r = float(np.mean([v[1] for v in per.values()]))
        per["overall"] = (p, r, 2 * p * r / (p + r) if p + r else 0.0)
        out[m] = per
    return out


def table_markdown(summary: dict, methods: Iterable[str]) -> str:
    classes = [c for c in CLASSES if any(c in summary[m] for m in summary)]
    counts = {c: next(summary[m][c][2] for m in summary if c in summary[m]) for c in classes}
    head = "| Method | " + " | ".join(f"{c} (n={counts[c]})" for c in classes) + " | Overall P/R | Overall F1 |"
    lines = [head, "|" + " --- |" * (len(classes) + 3)]
    for m in methods:
        if m not in summary:
            continue
        s = summary[m]
        cells = [f"{100 * s[c][0]:.1f}/{100 * s[c][1]:.1f}" if c in s else "-" for c in classes]
        label = ("HCS + refinement (default)" if m == "hcs" and SegmentationConfig().refine_iterations else
                 m.upper() if m in VARIANTS else (m.split(":")[0].upper() + f" ({m.split(':')[1]})" if ":" in m else m))
        lines.append(f"| {label} | " + " | ".join(cells)
                     + f" | {100 * s['overall'][0]:.1f}/{100 * s['overall'][1]:.1f} | {100 * s['overall'][2]:.1f} |")
    return "\n".join(lines)


PUBLISHED = Path("/work/shared/reference/seed-tables.json")


def published_markdown(path: Path = PUBLISHED) -> str:
    """Table 2.1 of the dissertation (RGB-D Object Dataset classes), from the transcribed tables."""
    if not path.is_file():
        return f"(published table not found: {path})"
    t = json.loads(path.read_text(encoding="utf-8"))["table_2_1_foreground_segmentation_precision_recall_percent"]
    classes = t["classes"]
    head = "| Method (published) | " + " | ".join(c if c != "overall" else "Overall P/R" for c in classes) + " | Overall F1 |"
    lines = [head, "|" + " --- |" * (len(classes) + 2)]
    for m in ("GCS", "HS", "HC", "HCS", "HCSN"):
        cells = [f"{pr[0]:.1f}/{pr[1]:.1f}" for pr in t[m]]
        p_, r_ = t[m][-1]
        lines.append(f"| {m} | " + " | ".join(cells) + f" | {2 * p_ * r_ / (p_ + r_):.1f} |")
    return "\n".join(lines)


def goals_markdown(summary: dict) -> str:
    """The issue's accuracy goals, checked on this run."""
    if not all(m in summary for m in ("hcs", "gcs", "wholebox", "grabcut")):
        return ""
    f1 = {m: summary[m]["overall"][2] for m in ("hcs", "wholebox", "grabcut")}
    rows = [("HCS overall F1 >= 0.85", f"{f1['hcs']:.3f}", f1["hcs"] >= 0.85),
            ("HCS F1 > GrabCut F1", f"{f1['hcs']:.3f} vs {f1['grabcut']:.3f}", f1["hcs"] > f1["grabcut"]),
            ("HCS F1 > whole-box F1", f"{f1['hcs']:.3f} vs {f1['wholebox']:.3f}", f1["hcs"] > f1["wholebox"]),
            ("HCS precision > GCS precision", f"{summary['hcs']['overall'][0]:.3f} vs {summary['gcs']['overall'][0]:.3f}",
             summary["hcs"]["overall"][0] > summary["gcs"]["overall"][0])]
    lines = ["| goal | measured | met |", "| --- | --- | --- |"]
    lines += [f"| {g} | {v} | {'yes' if ok else 'NO'} |" for g, v, ok in rows]
    return "\n".join(lines)


def plot_time_vs_pixels(records: list[dict], methods: Iterable[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
    for m in methods:
        rs = [r for r in records if r["method"] == m]
        if not rs:
            continue
        px = np.array([r["pixels"] for r in rs], dtype=float)
        ms = np.array([r.get("cpu_seconds", r["seconds"]) for r in rs]) * 1e3
        order = np.argsort(px)
        # running median over pixel-count bins, plus the raw points
        edges = np.geomspace(max(px.min(), 1), px.max() + 1, 12)
        centres, meds = [], []
        for a, b in zip(edges[:-1], edges[1:]):
            sel = (px >= a) & (px < b)
            if sel.sum() >= 3:
                centres.append(np.sqrt(a * b))
                meds.append(np.median(ms[sel]))
        line, = ax.plot(centres, meds, "-o", ms=3, label=m.upper() if m in VARIANTS else m)
        ax.scatter(px[order], ms[order], s=3, alpha=0.25, color=line.get_color())
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("pixels per box")
    ax.set_ylabel("CPU time per box (ms), one thread")
    ax.set_title("Segmentation time vs box size (cf. Fig. 2.5); line: median per size bin")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(description="Table 2.1 + baselines on held-out simulator data")
    p.add_argument("--test-seeds", default="1000-1023", help="simulator seeds of the held-out set")
    p.add_argument("--rooms", default=",".join(TEST_ROOMS), help="room types of the held-out set (cycled)")
    p.add_argument("--frames", type=int, default=10, help="frames per held-out sequence")
    p.add_argument("--size", default="640x480")
    p.add_argument("--osh", default=None, help="OSH model (default: the shipped one)")
    p.add_argument("--min-pixels", type=int, default=200)
    p.add_argument("--min-side", type=int, default=10)
    p.add_argument("--methods", default=",".join(VARIANTS + BASELINES))
    p.add_argument("--extra", action="append",
                   default=["hcs:refine_iterations=0", "gcs:refine_iterations=1", "hcs:beta=16"],
                   help="extra MRF rows with config overrides, e.g. hcs:beta=16+kappa=100")
    p.add_argument("--out", default=str(ROOT / "docs" / "segmentation"))
    args = p.parse_args(argv)

    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    osh = load_osh(args.osh)
    seeds = parse_seeds(args.test_seeds)
    overlap = set(seeds) & set(osh.training.get("sim_seeds", []))
    if overlap:
        print(f"error: held-out seeds {sorted(overlap)} were used to train the OSH", file=sys.stderr)
        return 2
    methods = [m.strip() for m in args.methods.split(";" if ";" in args.methods else ",") if m.strip()]
    methods += [m.strip() for m in args.extra if m.strip()]
    segs: dict = {}
    for m in methods:
        base, _, over = m.partition(":")
        if base in VARIANTS:
            defaults = SegmentationConfig()
            kw = {k: type(getattr(defaults, k))(float(v))
                  for k, v in (item.split("=") for item in over.split("+") if item)}
            if base != "hcs" and not over:  # the Table 2.1 rows of the other variants: chapter 2 as published
                kw["refine_iterations"] = 0
            segs[m] = MRFSegmenter(osh, SegmentationConfig(**kw), method=base)  # type: ignore[arg-type]
        elif m == "wholebox":
            segs[m] = WholeBoxSegmenter()
        elif m == "grabcut":
            segs[m] = GrabCutSegmenter(iterations=5)
        else:
            print(f"error: unknown method {m!r}", file=sys.stderr)
            return 2
    w, h = (int(v) for v in args.size.split("x"))
    rooms = [r for r in args.rooms.split(",") if r]
    t0 = time.perf_counter()
    records = evaluate(sim_frames(seeds, rooms, args.frames, w, h), segs, args.min_pixels, args.min_side)
    summary = summarise(records, methods)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    md = table_markdown(summary, methods)
    info = {"test_seeds": seeds, "rooms": rooms, "frames_per_sequence": args.frames, "size": [w, h],
            "osh_training": osh.training, "min_pixels": args.min_pixels, "min_side": args.min_side,
            "boxes": len(records) // max(len(methods), 1), "seconds": time.perf_counter() - t0}
    (out / "table_2_1.md").write_text(
        "Precision/recall (%) per class on the held-out synthetic set "
        f"(seeds {args.test_seeds}, rooms {', '.join(rooms)}), "
        f"{info['boxes']} boxes. Reproduce: `python benchmarks/bench_segmentation.py`.\n\n" + md + "\n\n"
        "Goals of issue 3 on this run:\n\n" + goals_markdown(summary) + "\n\n"
        "Published Table 2.1 (dissertation; RGB-D Object Dataset, other classes, so compare the "
        "ordering of the variants, not the numbers):\n\n" + published_markdown() + "\n")
    (out / "table_2_1.json").write_text(json.dumps({"info": info, "summary": summary, "records": records}, indent=0))
    plot_time_vs_pixels(records, [m for m in methods if m != "wholebox"], out / "fig_2_5_time_vs_pixels.png")
    print(md)
    print()
    print(goals_markdown(summary))
    print()
    print(published_markdown())
    print(f"{info['boxes']} boxes, {info['seconds']:.0f} s; wrote {out}/table_2_1.md, .json, fig_2_5_time_vs_pixels.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
