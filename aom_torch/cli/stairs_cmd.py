"""``aom stairs``: detect and model stairways only (chapter 3).

Every frame goes through the stair edge detector (Alg. 3.1); accepted detections become
stairway observations, which join the stairway model within ``mapping.stair_join_distance``
of their centroid (§3.2.3) or start a new one; every ``mapping.modeling_period`` observations
a model is refit (Alg. 3.2) and judged against the robot profile (``robot`` section).

Writes ``OUT/map.json`` (stairways with box, parameters, uncertainty, traversability),
``OUT/config.yaml`` (the resolved configuration) and ``OUT/stairs/<id>.ply`` (each stairway's
voxelised edge cloud with weights, read back when a later run extends the map). An existing
``OUT/map.json`` is extended (its other objects are kept) unless ``--fresh``. Nothing is written
before the whole sequence has been processed.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from aom_torch.cli.common import add_config_arg, add_intrinsics_arg, prepare_out_dir

STAIRS_DIR = "stairs"


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "stairs", help="detect and model stairways in a sequence",
        description="Detect stairways from depth edges (Alg. 3.1), model them over many views "
        "(Alg. 3.2) and judge traversability for the robot profile of the configuration. "
        "Writes OUT/map.json, OUT/config.yaml and OUT/stairs/<id>.ply; an existing OUT/map.json "
        "is extended unless --fresh.")
    p.add_argument("seq", metavar="SEQ", help="sequence folder (TUM layout, or Redwood color/ depth/)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (map.json, config.yaml)")
    add_intrinsics_arg(p)
    add_config_arg(p)
    p.add_argument("--fresh", action="store_true", help="start a new map instead of extending OUT/map.json")
    p.add_argument("--all", action="store_true",
                   help="also export tentative stairways (seen in fewer than mapping.modeling_period frames, or not yet a plausible flight)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def _open(args: argparse.Namespace, cfg):
    from aom_torch.io.sequence import open_sequence, sequence_layout

    kwargs = {"intrinsics_file": args.intrinsics}
    if sequence_layout(args.seq) == "tum":
        kwargs.update(depth_scale=cfg.general.depth_scale, max_dt=cfg.general.max_dt)
    return open_sequence(args.seq, **kwargs)


def load_stair_clouds(amap, out: Path) -> int:
    """Give the stairways of a map read from ``out/map.json`` their edge clouds back."""
    from aom_torch.io.ply import read_ply

    n = 0
    for o in amap.objects:
        f = out / STAIRS_DIR / f"{o.id}.ply"
        if o.class_name == "stairway" and f.is_file():
            pts, props = read_ply(f)
            o.model.points = pts.astype("float64")
            o.model.weights = props.get("weight", pts[:, 0] * 0 + 1).astype("float64")
            n += 1
    return n


def format_stairs_table(amap) -> str:
    """One line per stairway: id, observations, step height / depth, width, pitch, verdict."""
    rows = [("id", "obs", "step h (cm)", "step d (cm)", "width (cm)", "pitch (deg)", "steps", "traversable")]
    for o in amap.objects:
        if o.class_name != "stairway":
            continue
        p, u = o.model.parameters, o.model.uncertainty

        def cell(key: str, scale: float, fmt: str = "{:.1f}") -> str:
            if key not in p:
                return "-"
            s = fmt.format(p[key] * scale)
            if key in u and math.isfinite(u[key]):
                s += " ± " + fmt.format(u[key] * scale)
            return s

        verdict = "-" if o.model.traversable is None else ("yes" if o.model.traversable else "no")
        if o.model.traversable is False and o.model.traversable_reason:
            verdict += f" ({o.model.traversable_reason})"
        rows.append((str(o.id), str(o.number_of_observations), cell("step_height", 100), cell("step_depth", 100),
                     cell("width", 100), cell("pitch_deg", 1.0), str(p.get("num_steps", "-")),
                     verdict if o.modeled else "tentative"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from aom_torch.config import load_config, save_config
    from aom_torch.io.ply import write_ply
    from aom_torch.mapping.mapper import Mapper
    from aom_torch.mapping.objects import AttributedObjectMap
    from aom_torch.stairs.mapping import StairwayObserver, install_stairways

    cfg = load_config(args.config)
    seq = _open(args, cfg)
    out = prepare_out_dir(args.out)
    mapper = Mapper(cfg)
    install_stairways(mapper)
    if (out / "map.json").is_file() and not args.fresh:
        mapper.amap = AttributedObjectMap.load_json(out / "map.json", attribute_names=cfg.general.attributes)
        load_stair_clouds(mapper.amap, out)
    before = {o.id for o in mapper.amap.objects}
    observer = StairwayObserver(cfg)
    for frame in tqdm(seq, total=len(seq), desc="stairs", unit="frame", disable=args.quiet, leave=False):
        obs = observer(frame)
        if obs is not None:
            mapper.add(obs)
    mapper.finish()
    # everything computed: now write (a failure above leaves OUT as it was)
    if args.fresh:
        out = prepare_out_dir(args.out, fresh=True)
    stairs = [o for o in mapper.amap.objects if o.class_name == "stairway"]
    if stairs:
        (out / STAIRS_DIR).mkdir(exist_ok=True)
    for o in stairs:
        if len(o.model.points):
            write_ply(out / STAIRS_DIR / f"{o.id}.ply", o.model.points, weights=o.model.weights)
    mapper.amap.save_json(out, include_tentative=args.all)
    save_config(cfg, out / "config.yaml")
    print(format_stairs_table(mapper.amap))
    modeled = sum(o.modeled for o in stairs)
    tentative = len(stairs) - modeled
    new = sum(o.id not in before for o in stairs)
    msg = (f"{observer.frames} frames ({observer.without_pose} without pose), {observer.detections} stair "
           f"detections -> {modeled} stairway(s) ({new} new)")
    if tentative:
        msg += (f"; {tentative} candidate(s) not modelled (seen in fewer than {cfg.mapping.modeling_period} "
                f"frames, or not yet a plausible flight)"
                + ("" if args.all else " (--all exports them)"))
    print(f"{msg}; map: {out / 'map.json'}", file=sys.stderr)
    return 0
