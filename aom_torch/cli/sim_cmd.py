"""``aom sim``: write a synthetic RGB-D sequence with ground truth (TUM layout)."""

from __future__ import annotations

import argparse

from aom_torch.core.errors import InputError


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "sim", help="write a synthetic RGB-D sequence with ground truth",
        description="Render a simulated indoor scene (rooms with bottles, chairs, sofas, dining tables,\n"
        "TVs, stairways and clutter; Kinect-like depth noise; robot-like camera path) and write it as a\n"
        "TUM RGB-D folder: rgb/, depth/ (16-bit, value/5000 = metres), rgb.txt, depth.txt,\n"
        "groundtruth.txt, camera.yaml, detections.jsonl, and ground truth in groundtruth.json and gt/\n"
        "(instance and part masks, object point clouds, optionally noise-free depth).\n"
        "The same --seed gives byte-identical files.",
        epilog="examples:\n  aom sim --list\n  aom sim --out seq_default\n"
               "  aom sim --out seq_stairs --scene stairs --seed 3 --frames 60 --width 320 --height 240",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", metavar="DIR", help="sequence folder to create (must not exist or be empty)")
    p.add_argument("--scene", default="default", metavar="NAME", help="named scene (see --list); default: default")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="random seed; same seed, same files (default 0)")
    p.add_argument("--frames", type=int, default=None, metavar="N", help="number of frames (default: the scene's)")
    p.add_argument("--width", type=int, default=640, metavar="W", help="image width in pixels (default 640)")
    p.add_argument("--height", type=int, default=480, metavar="H", help="image height in pixels (default 480)")
    p.add_argument("--drift", action="store_true", help="also write drifted odometry (odometry.txt)")
    p.add_argument("--clean-depth", action="store_true", help="also write noise-free depth under gt/depth_clean/")
    p.add_argument("--workers", type=int, default=2, metavar="N", help="processes rendering frames, the main one included (default 2)")
    p.add_argument("--overwrite", action="store_true", help="replace DIR if it exists")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the named scenes and exit")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from aom_torch.sim.scenes import SCENES, get_scene

    if args.list:
        width = max(len(n) for n in SCENES)
        for name, spec in SCENES.items():
            print(f"{name:<{width}}  {spec.num_frames:4d} frames  {spec.room_type:<10}  {spec.description}")
        return 0
    if not args.out:
        raise InputError("--out DIR is required (or --list)")
    get_scene(args.scene)
    if args.frames is not None and args.frames < 1:
        raise InputError(f"--frames must be >= 1, got {args.frames}")
    if args.width < 8 or args.height < 8 or args.width > 4096 or args.height > 4096:
        raise InputError(f"--width/--height must lie in 8..4096, got {args.width}x{args.height}")
    if args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    from aom_torch.sim.writer import generate_sequence

    out = generate_sequence(args.out, scene=args.scene, seed=args.seed, num_frames=args.frames, width=args.width,
                            height=args.height, progress=not args.no_progress, overwrite=args.overwrite,
                            workers=args.workers, drift=args.drift, clean_depth=args.clean_depth)
    print(f"wrote {out}")
    return 0
