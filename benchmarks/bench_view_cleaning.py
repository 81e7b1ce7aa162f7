"""Which rule of the view cleaning costs which class its true pixels (Table 2.2 diagnosis).

Every ``--step``-th frame of a simulated sequence is segmented by HCS (the masks ``aom map``
lifts), and each true-positive detection's mask is cleaned by ``clean_view_mask`` under the
default settings and under variants that turn one rule off or move one threshold. Against the
simulator's instance masks (``gt`` label images), per class and overall (mean over classes):

* recall = the object's own pixels kept / the object's own pixels in the HCS mask (what the
  cleaning loses of what the segmentation found);
* precision = the object's own pixels kept / all pixels kept.

These are per-view pixel figures, not Table 2.2's 1 cm voxels of the fused model, but they say
which rule drops what. Variants (``mapping`` settings, docs/mapping/view_cleaning.md): rule 1
``view_claim`` / ``view_claim_kept``, rule 3 ``view_box_spill`` / ``view_box_margin``, rule 4 ``view_depth_spread``,
rule 5 ``view_through_spill``, the floor ``view_floor_clearance``, the depth step
``view_depth_jump*`` / ``view_depth_slope``; rule 2's size threshold (``keep_fraction`` of ``view_pixels``, 0.25), rule 4's
(``view_part_fraction``, 0 since the seventeenth session);
rule 2's extent (``view_main_extent``).

Usage::

    python benchmarks/bench_view_cleaning.py --seq /tmp/cd/default_s21 --step 2
    python benchmarks/bench_view_cleaning.py --seq SEQ --json out.json
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

VARIANTS: dict[str, dict] = {
    "default": {},
    "rule 1 off (claim 1)": dict(view_claim=1.0),
    "rule 1 with the kept check": dict(view_claim_kept=True),
    "rule 2 keep_fraction 0.05": {},             # view_pixels' keep_fraction, set below
    "rule 3 off (spill 0)": dict(view_box_spill=0.0),
    "rule 3 spill 1.0": dict(view_box_spill=1.0),
    "rule 3 margin 0.2": dict(view_box_margin=0.2),
    "rule 4 off (spread 100)": dict(view_depth_spread=100.0),
    "rule 4 part fraction 0.25 (the earlier default)": dict(view_part_fraction=0.25),
    "rule 5 off (through 0)": dict(view_through_spill=0.0),
    "floor rule off": dict(view_floor_clearance=0.0),
    "depth step x2": dict(view_depth_jump=0.02, view_depth_jump_z2=0.02),   # the defaults 0.01 and 0.01
    "depth step slope rule": dict(view_depth_slope=True),
    "rule 2 extent 0.3": dict(view_main_extent=0.3),
    "rule 2 extent 0.5": dict(view_main_extent=0.5),
    "rule 2 extent 0.7": dict(view_main_extent=0.7),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seq", required=True, help="a simulated sequence (aom sim) with gt/ label images")
    ap.add_argument("--step", type=int, default=2, help="every step-th frame")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)

    from tqdm import tqdm

    import aom_torch.mapping.pipeline as pipeline
    from aom_torch.config import load_config
    from aom_torch.core.types import clamp_box
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.images import read_depth_raw
    from aom_torch.io.tum import TumSequence
    from aom_torch.reconstruction.clusters import view_pixels

    seq_dir = Path(args.seq)
    gt = json.loads((seq_dir / "groundtruth.json").read_text())
    seq = TumSequence(seq_dir)
    cfg = load_config(None)
    f0 = seq[0]
    w, h = f0.width, f0.height
    idx = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, w, h)
    seg = pipeline.make_segmenter("hcs", cfg)
    by_time = {round(float(f["timestamp"]), 6): f for f in gt["frames"]}
    cfgs = {name: dataclasses.replace(cfg, mapping=dataclasses.replace(cfg.mapping, **change))
            for name, change in VARIANTS.items()}
    counts: dict[tuple[str, str], np.ndarray] = {}   # (class, variant) -> own kept, own in HCS, all kept
    try:
        for i in tqdm(range(0, len(seq), args.step), desc="frames", unit="frame"):
            frame, dets = seq[i], idx.for_frame(i)
            g = by_time.get(round(frame.timestamp, 6))
            if not dets or g is None or not g.get("mask"):
                continue
            owners = {(d["class"], tuple(clamp_box(d["box"], w, h))): d.get("object") for d in g.get("detections", [])}
            labels = read_depth_raw(seq_dir / g["mask"])
            masks = seg.segment(frame, dets)
            for name, c in cfgs.items():
                pipeline.view_pixels = (functools.partial(view_pixels, keep_fraction=0.05)
                                        if "keep_fraction" in name else view_pixels)
                cache = pipeline.frame_segments(frame, masks, c, [d.box for d in dets])
                for k, (d, mask) in enumerate(zip(dets, masks)):
                    oid = owners.get((d.class_name, tuple(clamp_box(d.box, w, h))))
                    if oid is None:          # a false positive: no object to score against
                        continue
                    own = (labels == oid + 1) & (frame.depth > 0)
                    kept = pipeline.clean_view_mask(frame, d, mask, [mk for j, mk in enumerate(masks) if j != k], c,
                                                    cache)
                    counts.setdefault((d.class_name, name), np.zeros(3, np.int64))[:] += (
                        int((kept & own).sum()), int((mask & own).sum()), int(kept.sum()))
    finally:
        pipeline.view_pixels = view_pixels
    classes = sorted({c for c, _ in counts})
    table: dict = {}
    for name in cfgs:
        per = {}
        for cls in classes:
            a, b, n = counts.get((cls, name), np.zeros(3))
            per[cls] = (float(a / b) if b else float("nan"), float(a / n) if n else float("nan"))
        rec = float(np.nanmean([v[0] for v in per.values()]))
        pre = float(np.nanmean([v[1] for v in per.values()]))
        table[name] = {"classes": per, "recall": rec, "precision": pre}
    print(f"\n{seq_dir} (every {args.step}. frame): recall / precision of the HCS masks' true pixels after the cleaning\n")
    print("| variant | " + " | ".join(classes) + " | mean |")
    print("| --- |" + " --- |" * (len(classes) + 1))
    for name, row in table.items():
        cells = [f"{row['classes'][c][0]:.3f} / {row['classes'][c][1]:.3f}" for c in classes]
        print(f"| {name} | " + " | ".join(cells) + f" | {row['recall']:.3f} / {row['precision']:.3f} |")
    if args.json:
        Path(args.json).write_text(json.dumps({"seq": str(seq_dir), "step": args.step, "variants": table}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
