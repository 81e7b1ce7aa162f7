"""``aom demo``: the built-in synthetic scene through every stage that exists."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from aom_torch.cli.common import add_config_arg, clear_previous_map, prepare_out_dir


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from aom_torch.mapping.pipeline import SEGMENTERS

    p = sub.add_parser(
        "demo", help="run the full pipeline on the built-in synthetic scene (no downloads)",
        description="Render the built-in synthetic scene (a lounge with bottles, chairs, a sofa, "
        "a dining table, a TV monitor and a stairway, seen on a robot-like tour), then map it with "
        "every stage: chapter-2 MRF segmentation (HCS), chapter-4 attributes, chapter-3 stairways, "
        "Alg. 5.1-5.3 mapping into OUT/map.db and OUT/map.json, compare the map with the "
        "scene's ground truth, search it ('shiny clear bottle') and write OUT/report.html "
        "(top-down occupancy map, OAD plots, convergence, stairway views).")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (an earlier demo's map in it is replaced)")
    p.add_argument("--scene", default="default", help="simulator scene (default: default)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument("--frames", type=int, default=None, help="number of frames (default: the scene's)")
    p.add_argument("--width", type=int, default=640, help="image width (default 640)")
    p.add_argument("--height", type=int, default=480, help="image height (default 480)")
    p.add_argument("--segmentation", choices=SEGMENTERS + ("gt",), default="hcs",
                   help="segmenter (default hcs, the chapter-2 MRF; gt: the simulator's instance masks)")
    p.add_argument("--no-attributes", action="store_true", help="skip the attribute stage")
    p.add_argument("--no-stairs", action="store_true", help="skip stairway detection and modelling")
    p.add_argument("--no-report", action="store_true", help="skip the HTML report (OUT/report.html)")
    add_config_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from aom_torch.config import load_config, save_config
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.pipeline import StageTimer, build_map, format_map_table, load_scorer, make_segmenter
    from aom_torch.mapping.store import MapStore
    from aom_torch.sim import generate_sequence

    cfg = load_config(args.config)
    out = prepare_out_dir(args.out)
    clear_previous_map(out)
    seq_dir = out / "sequence"
    t0 = time.perf_counter()
    generate_sequence(seq_dir, scene=args.scene, seed=args.seed, num_frames=args.frames,
                      width=args.width, height=args.height, progress=not args.quiet, overwrite=True)
    t_sim = time.perf_counter() - t0
    gt = json.loads((seq_dir / "groundtruth.json").read_text())

    seq = TumSequence(seq_dir, depth_scale=cfg.general.depth_scale, max_dt=cfg.general.max_dt)
    k = seq[0].intrinsics
    index = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, k.width, k.height,
                                     max_dt=cfg.general.max_dt)
    segmenter = (GroundTruthSegmenter(seq_dir, gt) if args.segmentation == "gt"
                 else make_segmenter(args.segmentation, cfg))
    scorer = None if args.no_attributes else load_scorer(cfg)
    timer = StageTimer()
    t0 = time.perf_counter()
    with MapStore(out / "map.db") as store:
        mapper, stats = build_map(seq, lambda f: index.for_timestamp(f.timestamp), segmenter, cfg,
                                  scorer=scorer, progress=not args.quiet, total=len(seq),
                                  stairs=not args.no_stairs, store=store, timer=timer)
    t_map = time.perf_counter() - t0
    map_path = mapper.amap.save_json(out)
    save_config(cfg, out / "config.yaml")

    print(format_map_table(mapper))
    print()
    print(compare_with_ground_truth(mapper.amap, gt, cfg.mapping.modeling_period))
    print()
    stages = ["simulator", "TUM reader", "detections",
              "segmentation (" + ("ground-truth masks" if args.segmentation == "gt" else args.segmentation.upper()) + ")",
              "attributes (" + ("off" if scorer is None else "chapter 4") + ")",
              "stairways (" + ("off" if args.no_stairs else "chapter 3") + ")",
              "mapper (Alg. 5.1-5.3)", "SQLite store"]
    print("stages: " + " -> ".join(stages))
    print(f"{stats.frames} frames rendered in {t_sim:.1f} s, mapped in {t_map:.1f} s "
          f"({stats.frames / max(t_map, 1e-9):.1f} frames/s), {stats.observations} observations, "
          f"{stats.stair_observations} stairway observations, {len(mapper.merges)} merges")
    print(timer.summary(stats.frames))
    (out / "run.json").write_text(json.dumps({"sequence": str(seq_dir.resolve()), "detections":
                                              str((seq_dir / "detections.jsonl").resolve()),
                                              "poses": "groundtruth", "config": "config.yaml"}, indent=1) + "\n")
    if scorer is not None:
        from aom_torch.apps.query import format_table, search

        print()
        # the stored map, as `aom query OUT/map.db` reads it (modeled objects only; the mapper's
        # in-memory map also holds tentative objects with too few observations)
        print(format_table(*search(out / "map.db", "shiny clear bottle", top=3)))
    report = None
    if not args.no_report:
        from aom_torch.viz.report import write_report

        t0 = time.perf_counter()
        report = write_report(out, seq=seq_dir, progress=not args.quiet)
        print(f"\nreport:   {report.html} ({time.perf_counter() - t0:.1f} s)")
    print(f"sequence: {seq_dir}\nmap:      {map_path}\n          {out / 'map.db'}")
    return 0


class GroundTruthSegmenter:
    """The simulator's instance mask of the object each detection was made for.

    A false-positive detection (no object) gets an empty mask and is dropped by the mapper.
    """

    def __init__(self, seq_dir: Path, gt: dict):
        from aom_torch.core.types import clamp_box

        self.seq_dir = seq_dir
        self.by_time: dict[float, tuple[str, dict]] = {}
        w, h = int(gt["intrinsics"]["width"]), int(gt["intrinsics"]["height"])
        for f in gt["frames"]:
            owners = {}
            for d in f.get("detections", []):
                if d.get("object") is not None:
                    owners[(d["class"], clamp_box(d["box"], w, h))] = int(d["object"])
            self.by_time[round(float(f["timestamp"]), 6)] = (f["mask"], owners)

    def segment(self, frame, detections):
        import numpy as np

        from aom_torch.io.images import read_depth_raw

        mask_file, owners = self.by_time.get(round(frame.timestamp, 6), (None, {}))
        labels = read_depth_raw(self.seq_dir / mask_file) if mask_file else None
        out = []
        for d in detections:
            oid = owners.get((d.class_name, d.box))
            m = np.zeros(frame.depth.shape, dtype=bool)
            if labels is not None and oid is not None:
                x0, y0, x1, y1 = d.box
                m[y0:y1, x0:x1] = (labels[y0:y1, x0:x1] == oid + 1) & (frame.depth[y0:y1, x0:x1] > 0)
            out.append(m)
        return out


def compare_with_ground_truth(amap, gt: dict, min_detections: int = 10) -> str:
    """Per ground-truth object: its true detections and the modeled object matched to it (one to
    one, same class, intersecting boxes) with the centre error; then the counts, where objects
    detected fewer than ``min_detections`` (``mapping.modeling_period``) times are not expected
    (see :mod:`aom_torch.mapping.evaluation`)."""
    from aom_torch.mapping.evaluation import evaluate_map

    return evaluate_map(amap.objects, gt, min_detections).format()
