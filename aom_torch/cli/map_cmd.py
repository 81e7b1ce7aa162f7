"""``aom map``: build (or extend) the attributed object map of a sequence."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aom_torch.cli.common import add_config_arg, add_intrinsics_arg, clear_previous_map, prepare_out_dir
from aom_torch.core.errors import InputError

def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    from aom_torch.mapping.pipeline import SEGMENTERS

    p = sub.add_parser(
        "map", help="build (or extend) the attributed object map of an RGB-D sequence",
        description="Build the attributed object map of an RGB-D sequence with camera poses and "
        "2D detections: every detection is segmented (chapter-2 MRF, HCS by default), scored for "
        "attributes (chapter 4), lifted to world points and assigned to an object model (Alg. 5.1); "
        "models are refit every k observations (Alg. 5.3) and merged when they intersect "
        "(Alg. 5.2); stairways are detected from depth and fitted (chapter 3). Every refit is "
        "committed to OUT/map.db (SQLite; a killed run keeps everything up to its last refit); "
        "OUT/map.json and OUT/objects/<id>.ply are written at the end. An existing OUT/map.db is "
        "extended (a later run of the same place) unless --fresh.")
    p.add_argument("seq", metavar="SEQ", help="sequence folder (TUM layout, see DESIGN.md)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--detections", metavar="FILE",
                   help="detections JSON Lines (default SEQ/detections.jsonl)")
    add_intrinsics_arg(p)
    add_config_arg(p)
    p.add_argument("--segmentation", choices=SEGMENTERS, default=None,
                   help="segmenter: an MRF variant of Table 2.1 (default: segmentation.method of the "
                        "config, hcs) or a baseline: box (valid-depth pixels of the box), wholebox, grabcut")
    p.add_argument("--no-attributes", action="store_true", help="skip the attribute stage")
    p.add_argument("--no-stairs", action="store_true", help="skip stairway detection and modelling")
    p.add_argument("--all", action="store_true", help="also export tentative (not yet modeled) objects")
    p.add_argument("--fresh", action="store_true", help="start a new map instead of extending OUT/map.db")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from aom_torch.config import load_config, save_config
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.mapper import Mapper
    from aom_torch.mapping.pipeline import StageTimer, build_map, format_map_table, load_scorer, make_segmenter
    from aom_torch.mapping.store import MapStore

    cfg = load_config(args.config)
    seq = TumSequence(args.seq, depth_scale=cfg.general.depth_scale, intrinsics_file=args.intrinsics,
                      max_dt=cfg.general.max_dt)
    det_path = Path(args.detections) if args.detections else Path(args.seq) / "detections.jsonl"
    if not det_path.is_file():
        raise InputError("no detections file: pass --detections FILE", det_path)
    k = seq[0].intrinsics
    index = DetectionIndex.from_file(det_path, seq.timestamps, k.width, k.height, max_dt=cfg.general.max_dt)
    segmenter = make_segmenter(args.segmentation or cfg.segmentation.method, cfg)
    scorer = None if args.no_attributes else load_scorer(cfg)
    out = prepare_out_dir(args.out)
    if args.fresh:
        clear_previous_map(out)
    mapper = Mapper(cfg)
    timer = StageTimer()
    with MapStore(out / "map.db") as store:
        resumed = store.load_map()
        if resumed.objects:
            if tuple(resumed.attribute_names) not in ((), tuple(cfg.general.attributes)):
                raise InputError("the map has other attributes than the configuration "
                                 f"({len(resumed.attribute_names)} vs {len(cfg.general.attributes)}); "
                                 "use --fresh or the map's config", out / "map.db")
            mapper.amap = resumed
            mapper.amap.attribute_names = tuple(cfg.general.attributes)
            print(f"extending {out / 'map.db'}: {len(resumed.objects)} objects", file=sys.stderr)
        mapper, stats = build_map(seq, lambda f: index.for_timestamp(f.timestamp), segmenter, cfg,
                                  mapper=mapper, scorer=scorer, progress=not args.quiet, total=len(seq),
                                  stairs=not args.no_stairs, store=store, timer=timer)
    mapper.amap.save_json(out, include_tentative=args.all)
    save_config(cfg, out / "config.yaml")
    print(format_map_table(mapper))
    print(f"{stats.frames} frames, {stats.observations} observations -> "
          f"{sum(o.modeled for o in mapper.amap.objects)} objects; {timer.summary(stats.frames)}; "
          f"map: {out / 'map.db'}, {out / 'map.json'}", file=sys.stderr)
    return 0
