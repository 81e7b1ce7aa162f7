"""``aom report``: a self-contained HTML page of a mapping run (aom_torch.viz.report)."""

from __future__ import annotations

import argparse
import sys
import textwrap


def _wrap(text: str) -> str:
    return "\n\n".join(textwrap.fill(par, 88) for par in text.split("\n\n"))


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "report", help="write a self-contained HTML report of a mapping run (tables, maps, plots, crops)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_wrap("Write a self-contained HTML report of a mapping run: the objects table, a top-down "
        "map with the object boxes on an occupancy grid built from the sequence's depth and poses "
        "(Fig. 5.6; also written as ROS map_server files FILE_occupancy.pgm + .yaml), a camera view, and "
        "per object a crop of its best view, its OAD bar plot (Fig. 4.2) and attribute convergence "
        "(Fig. 5.9; the per-observation probabilities are recomputed by the attribute model on the stored "
        "observation boxes), and per stairway its side and top views (Fig. 3.3). Images are embedded: the "
        "page needs no other file.\n\n"
        "The sequence is --seq, else the one named by DIR/run.json, else DIR/sequence (aom demo); without "
        "one the page has no grid, crops or convergence, and a warning says so."),
        epilog="examples:\n  aom demo --out demo_out && aom report demo_out\n"
               "  aom report map_out --seq seq_default --out map_out/report.html --no-convergence")
    p.add_argument("dir", metavar="DIR", help="an `aom map` / `aom demo` output folder (map.db, config.yaml)")
    p.add_argument("--seq", metavar="SEQ", help="the sequence the map was built from (TUM folder)")
    p.add_argument("--out", metavar="FILE.html", help="the page to write (default DIR/report.html)")
    p.add_argument("--no-convergence", action="store_true",
                   help="skip the convergence plots (they rescore every stored observation: the slow part)")
    p.add_argument("--resolution", type=float, default=0.05, metavar="M",
                   help="occupancy grid cell size in metres (default 0.05)")
    p.add_argument("--all", action="store_true", help="also list tentative (not yet modeled) objects")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from aom_torch.config import load_config
    from aom_torch.core.errors import InputError
    from aom_torch.viz.occupancy import OccupancyConfig
    from aom_torch.viz.report import write_report

    if not (args.resolution > 0):
        raise InputError(f"--resolution must be > 0, got {args.resolution}")
    occ = None
    if args.resolution != 0.05:
        cfg_file = Path(args.dir) / "config.yaml"
        cfg = load_config(cfg_file if cfg_file.is_file() else None)
        occ = OccupancyConfig(resolution=args.resolution, up_axis=cfg.general.up_axis,
                              floor_height=cfg.general.floor_height)
    res = write_report(args.dir, args.out, args.seq, convergence=not args.no_convergence, occupancy_cfg=occ,
                       progress=not args.quiet, include_tentative=args.all)
    for w in res.warnings:
        print(f"aom report: warning: {w}", file=sys.stderr)
    extra = f"; occupancy grid: {res.occupancy[0]}, {res.occupancy[1]}" if res.occupancy else ""
    print(f"report of {res.objects} objects: {res.html}{extra}")
    return 0
