"""``aom map``: build (or extend) the attributed object map of a sequence."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aom_torch.cli.common import add_config_arg, add_intrinsics_arg, prepare_out_dir
from aom_torch.core.errors import InputError

SEGMENTERS = ("box",)


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "map", help="build the attributed object map of an RGB-D sequence",
        description="Build the attributed object map of an RGB-D sequence with camera poses and "
        "2D detections: every detection is segmented, lifted to world points, assigned to an "
        "object model (Alg. 5.1), models are refit every k observations and merged when they "
        "intersect (Alg. 5.2). Writes OUT/map.json and OUT/objects/<id>.ply; an existing "
        "OUT/map.json is extended unless --fresh.")
    p.add_argument("seq", metavar="SEQ", help="sequence folder (TUM layout, see DESIGN.md)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--detections", metavar="FILE",
                   help="detections JSON Lines (default SEQ/detections.jsonl)")
    add_intrinsics_arg(p)
    add_config_arg(p)
    p.add_argument("--segmentation", choices=SEGMENTERS, default="box",
                   help="segmenter: 'box' keeps every valid-depth pixel of the box (the DetOnly "
                        "baseline; the chapter-2 MRF is not in this version yet)")
    p.add_argument("--all", action="store_true", help="also export tentative (not yet modeled) objects")
    p.add_argument("--fresh", action="store_true", help="start a new map instead of extending OUT/map.json")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from aom_torch.config import load_config, save_config
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.mapper import Mapper
    from aom_torch.mapping.objects import AttributedObjectMap
    from aom_torch.mapping.pipeline import build_map, format_map_table
    from aom_torch.segmentation.baselines import BoxSegmenter

    cfg = load_config(args.config)
    seq = TumSequence(args.seq, depth_scale=cfg.general.depth_scale, intrinsics_file=args.intrinsics,
                      max_dt=cfg.general.max_dt)
    det_path = Path(args.detections) if args.detections else Path(args.seq) / "detections.jsonl"
    if not det_path.is_file():
        raise InputError("no detections file: pass --detections FILE", det_path)
    k = seq[0].intrinsics
    index = DetectionIndex.from_file(det_path, seq.timestamps, k.width, k.height, max_dt=cfg.general.max_dt)
    out = prepare_out_dir(args.out, fresh=args.fresh)
    mapper = Mapper(cfg)
    if (out / "map.json").is_file():
        mapper.amap = AttributedObjectMap.load_json(out / "map.json", attribute_names=cfg.general.attributes)
    mapper, stats = build_map(seq, lambda f: index.for_timestamp(f.timestamp), BoxSegmenter(), cfg,
                              mapper=mapper, progress=not args.quiet, total=len(seq))
    mapper.amap.save_json(out, include_tentative=args.all)
    save_config(cfg, out / "config.yaml")
    print(format_map_table(mapper))
    print(f"{stats.frames} frames, {stats.observations} observations -> "
          f"{sum(o.modeled for o in mapper.amap.objects)} objects; map: {out / 'map.json'}", file=sys.stderr)
    return 0
