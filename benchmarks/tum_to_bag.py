"""Write a TUM folder (e.g. from ``aom sim``) as a ROS 1 / ROS 2 bag, and check that it maps the same.

Usage::

    python benchmarks/tum_to_bag.py SEQ OUT [--format mcap|sqlite3|ros1] [--rgb-encoding bgr8]
        [--depth-encoding 32FC1|16UC1] [--frames N] [--check-frames] [--check-map DIR [--map-args ...]]

``--check-frames`` reads the bag back with :class:`aom_torch.io.rosbag.BagSequence` and reports the
largest colour / depth / pose / stamp difference to the TUM folder (all 0 with the defaults).
``--check-map DIR`` runs ``aom map`` on the folder and on the bag (into ``DIR/tum`` and ``DIR/bag``,
passing ``--map-args``) and reports whether the two ``map.json`` are equal, and the largest box
difference.

Example (the figure in docs/ros.md)::

    aom sim --out seq40 --frames 40 --width 320 --height 240
    python benchmarks/tum_to_bag.py seq40 seq40_bag --format mcap --check-frames \\
        --check-map maps40 --map-args "--no-attributes --no-stairs --all"
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np


def _box_diff(a: dict, b: dict) -> float:
    worst = 0.0
    for oa, ob in zip(a["objects"], b["objects"]):
        for key in ("center", "size"):
            worst = max(worst, float(np.max(np.abs(np.subtract(oa["box"][key], ob["box"][key])))))
    return worst


def main(argv=None) -> int:
    from aom_torch.core.errors import AomError
    from aom_torch.ros.bag_writer import write_tum_bag

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("seq", help="TUM folder")
    p.add_argument("out", help="bag to write: a .bag file (ros1) or a ROS 2 bag folder")
    p.add_argument("--format", choices=["mcap", "sqlite3", "ros1"], default="mcap")
    p.add_argument("--rgb-encoding", default="rgb8", choices=["rgb8", "bgr8", "rgba8", "bgra8", "mono8"])
    p.add_argument("--depth-encoding", default="32FC1", choices=["32FC1", "16UC1"])
    p.add_argument("--frames", type=int, default=None, help="only the first N frames")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--check-frames", action="store_true", help="compare the bag's frames with the folder's")
    p.add_argument("--check-map", metavar="DIR", help="run aom map on both and compare map.json")
    p.add_argument("--map-args", default="", help="extra aom map arguments (one quoted string)")
    args = p.parse_args(argv)
    if args.check_map and args.frames is not None:
        p.error("--check-map compares with the whole TUM folder: leave out --frames")
    try:
        bag = write_tum_bag(args.seq, args.out, args.format, rgb_encoding=args.rgb_encoding,
                            depth_encoding=args.depth_encoding, max_frames=args.frames, overwrite=args.overwrite)
        print(f"wrote {bag} ({args.format}, {args.rgb_encoding}, {args.depth_encoding})")
        if args.check_frames:
            from aom_torch.io.rosbag import BagSequence
            from aom_torch.io.tum import TumSequence

            tum, seq = TumSequence(args.seq), BagSequence(bag)
            d = {"rgb": 0.0, "depth_m": 0.0, "pose": 0.0, "stamp_s": 0.0}
            for f in seq:
                g = tum[f.index]
                d["rgb"] = max(d["rgb"], float(np.abs(f.rgb.astype(int) - g.rgb).max()))
                d["depth_m"] = max(d["depth_m"], float(np.abs(f.depth - g.depth).max()))
                if f.T_world_cam is not None and g.T_world_cam is not None:
                    d["pose"] = max(d["pose"], float(np.abs(f.T_world_cam - g.T_world_cam).max()))
                d["stamp_s"] = max(d["stamp_s"], abs(f.timestamp - g.timestamp))
            print(f"{len(seq)} frames; largest |bag - tum|: " + ", ".join(f"{k} {v:.3g}" for k, v in d.items()))
        if args.check_map:
            from aom_torch.cli.main import main as aom

            root = Path(args.check_map)
            extra = shlex.split(args.map_args)
            det = str(Path(args.seq) / "detections.jsonl")
            if aom(["map", args.seq, "--out", str(root / "tum"), "--fresh", "--quiet"] + extra) != 0:
                return 2
            if aom(["map", str(bag), "--detections", det, "--out", str(root / "bag"), "--fresh", "--quiet"]
                   + extra) != 0:
                return 2
            a = json.loads((root / "tum" / "map.json").read_text())
            b = json.loads((root / "bag" / "map.json").read_text())
            same = a == b
            ids = [o["id"] for o in a["objects"]] == [o["id"] for o in b["objects"]]
            print(f"map.json equal: {same}; objects {len(a['objects'])} vs {len(b['objects'])}"
                  + (f"; largest box difference {_box_diff(a, b):.3g} m" if ids else "; object lists differ"))
            return 0 if same else 1
    except AomError as exc:
        print(f"tum_to_bag: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
