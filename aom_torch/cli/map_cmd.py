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
        "extended (a later run of the same place) unless --fresh. A raw recording maps too: without "
        "groundtruth.txt the poses come from Open3D RGB-D odometry (--poses), without a detections file "
        "--detector runs an ONNX object detector; OUT/run.json records the sequence, the detections and "
        "the pose source (and OUT/trajectory.txt the odometry poses).")
    from aom_torch.ros.cli import SEQ_HELP, add_bag_args

    p.add_argument("seq", metavar="SEQ", help=SEQ_HELP)
    add_bag_args(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--detections", metavar="FILE",
                     help="detections JSON Lines (default SEQ/detections.jsonl)")
    src.add_argument("--detector", metavar="MODEL.onnx",
                     help="run this ONNX object detector (YOLO-style output; COCO classes by default) on every "
                          "frame instead of reading a detections file (README: 'Raw RGB-D')")
    p.add_argument("--detector-classes", metavar="FILE",
                   help="the detector's class names in id order: one a line, or a YAML 'names' list/mapping "
                        "(default: the model's 'names' metadata, else the 80 COCO classes)")
    p.add_argument("--score-threshold", type=float, default=0.25, metavar="S",
                   help="with --detector: drop detections scored below S (default 0.25)")
    p.add_argument("--poses", choices=("auto", "groundtruth", "odometry"), default="auto",
                   help="camera poses: groundtruth (SEQ/groundtruth.txt, or the bag's tf/pose topic), odometry "
                        "(Open3D RGB-D odometry; the world frame is then the first camera's: x right, y down, "
                        "z forward), or auto (default): groundtruth when the sequence has poses, else odometry")
    add_intrinsics_arg(p)
    add_config_arg(p)
    p.add_argument("--segmentation", choices=SEGMENTERS, default=None,
                   help="segmenter: an MRF variant of Table 2.1 (default: segmentation.method of the "
                        "config, hcs) or a baseline: box (valid-depth pixels of the box), wholebox, grabcut")
    p.add_argument("--backend", choices=("torch", "onnxruntime"), default=None,
                   help="runtime of the tensor stages (default: attributes.backend of the config, torch). "
                        "onnxruntime: the robot runtime, no torch needed (docs/robot.md): the attribute box "
                        "stage runs the exported ONNX graph (attributes.onnx), the MRF terms numpy + PyMaxflow, "
                        "the k-NN of the refits SciPy (or Open3D) on the CPU; sets attributes.backend")
    p.add_argument("--no-attributes", action="store_true", help="skip the attribute stage")
    p.add_argument("--no-stairs", action="store_true", help="skip stairway detection and modelling")
    p.add_argument("--all", action="store_true", help="also export tentative (not yet modeled) objects")
    p.add_argument("--fresh", action="store_true", help="start a new map instead of extending OUT/map.db")
    p.add_argument("--strict", action="store_true",
                   help="stop at the first unreadable frame (truncated image) or non-increasing timestamp "
                        "instead of skipping it with a warning and counting it")
    p.add_argument("--frame-log", metavar="FILE",
                   help="write one CSV row per frame: index, timestamp, latency (ms), resident memory (MB), "
                        "objects, model points (soak tests, profiling)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from aom_torch.config import load_config, save_config
    from aom_torch.ros.cli import open_sequence_arg
    from aom_torch.mapping.mapper import Mapper
    from aom_torch.mapping.pipeline import (StageTimer, build_map, check_backends, format_map_table, load_scorer,
                                            make_segmenter)
    from aom_torch.mapping.store import MapStore

    cfg = load_config(args.config)
    if args.backend:
        apply_backend(cfg, args.backend, args.segmentation or cfg.segmentation.method)
    check_backends(cfg)
    seq = open_sequence_arg(args, cfg, args.intrinsics)  # a TUM folder or a ROS bag (docs/ros.md)
    poses = choose_poses(args.poses, seq)
    detections_for, det_source = open_detections(args, cfg, seq)
    if poses == "odometry":
        odometry_world(cfg, args.config)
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
        frames = seq
        if poses == "odometry":
            from aom_torch.io.odometry import OdometryPoses

            frames = OdometryPoses(seq, timer=timer)
            if resumed.objects:
                print("note: odometry poses start at this run's first camera frame; the extended map must come "
                      "from the same start (else use --fresh)", file=sys.stderr)
        mapper, stats = build_map(frames, detections_for, segmenter, cfg,
                                  mapper=mapper, scorer=scorer, progress=not args.quiet, total=len(seq),
                                  stairs=not args.no_stairs, store=store, timer=timer, strict=args.strict,
                                  frame_log=args.frame_log)
    mapper.amap.save_json(out, include_tentative=args.all)
    save_config(cfg, out / "config.yaml")
    write_run_json(out, args.seq, det_source, poses, frames if poses == "odometry" else None)
    print(format_map_table(mapper))
    print(f"{stats.frames} frames, {stats.observations} observations -> "
          f"{sum(o.modeled for o in mapper.amap.objects)} objects; {timer.summary(stats.frames)}; "
          f"map: {out / 'map.db'}, {out / 'map.json'}", file=sys.stderr)
    if stats.faults():
        print(stats.faults(), file=sys.stderr)
    return 0


def apply_backend(cfg, backend: str, segmentation: str) -> None:
    """``--backend``: set ``attributes.backend``; with ``onnxruntime`` (no torch) check first that
    no other setting asks for torch (``reconstruction.knn_backend: torch``, HCSN segmentation, a
    CUDA device).

    Raises:
        ConfigError: naming the conflicting key and what to set instead.
    """
    from aom_torch.core.errors import ConfigError

    cfg.attributes.backend = backend
    if backend != "onnxruntime":
        return
    if cfg.reconstruction.knn_backend == "torch":
        raise ConfigError("--backend onnxruntime runs the k-NN on the CPU without torch, but "
                          "reconstruction.knn_backend is torch; set it to auto, scipy or open3d")
    if segmentation == "hcsn":
        raise ConfigError("--backend onnxruntime: segmentation hcsn needs torch (its normal term has no numpy "
                          "path); use hcs, hc, hs or gcs")
    if cfg.attributes.device != "cpu":
        raise ConfigError(f"--backend onnxruntime runs on the CPU, but attributes.device is {cfg.attributes.device!r}; "
                          "set attributes.device: cpu")


# ---------------------------------------------------------------------- poses and detections of a raw sequence

def choose_poses(choice: str, seq) -> str:
    """``groundtruth`` or ``odometry`` for ``--poses auto|groundtruth|odometry``.

    Raises:
        InputError: ``groundtruth`` asked for a sequence without poses.
    """
    if choice == "odometry":
        return "odometry"
    if hasattr(seq, "groundtruth"):  # a TUM folder: poses iff groundtruth.txt
        has = seq.groundtruth is not None
    else:
        has = len(seq) > 0 and seq[0].T_world_cam is not None
    if has:
        return "groundtruth"
    if choice == "groundtruth":
        where = getattr(seq, "groundtruth_file", None) or getattr(seq, "path", "SEQ")
        raise InputError("the sequence has no camera poses (--poses groundtruth); use --poses odometry", where)
    return "odometry"


def odometry_world(cfg, config_path) -> None:
    """With odometry the world is the first camera's frame (y down): unless the configuration sets
    ``general.up_axis``, up is -y and the floor height is unknown, so floor clearance is off."""
    import yaml

    user = {}
    if config_path:
        try:
            user = yaml.safe_load(Path(config_path).read_text(encoding="utf-8")) or {}
        except (OSError, yaml.YAMLError):
            user = {}  # load_config has read it already; this only looks for a key
    general = user.get("general") if isinstance(user, dict) else None
    if isinstance(general, dict) and "up_axis" in general:
        return
    cfg.general.up_axis = "-y"
    cfg.mapping.floor_clearance = 0.0
    print("odometry poses: the world frame is the first camera's (x right, y down, z forward); "
          "general.up_axis -y, mapping.floor_clearance 0", file=sys.stderr)


def open_detections(args: argparse.Namespace, cfg, seq):
    """The detections of each frame (``Frame -> list[Detection]``) and a description of where they come from."""
    if args.detector:
        from aom_torch.detectors import OnnxDetector, read_class_names

        names = read_class_names(args.detector_classes) if args.detector_classes else None
        detector = OnnxDetector(args.detector, class_names=names, score_threshold=args.score_threshold,
                                threads=cfg.general.threads)
        print(f"detector: {detector.describe()}", file=sys.stderr)
        return detector, {"detections": str(Path(args.detector).resolve()), "detector": "onnx",
                          "detector_classes": list(detector.class_names) if names else None,
                          "score_threshold": args.score_threshold}
    if args.detector_classes:
        raise InputError("--detector-classes needs --detector MODEL.onnx", args.detector_classes)
    from aom_torch.io.detections import DetectionIndex

    det_path = Path(args.detections) if args.detections else Path(args.seq) / "detections.jsonl"
    if not det_path.is_file():
        raise InputError("no detections file: pass --detections FILE or --detector MODEL.onnx", det_path)
    k = seq[0].intrinsics
    index = DetectionIndex.from_file(det_path, seq.timestamps, k.width, k.height, max_dt=cfg.general.max_dt)
    return (lambda f: index.for_timestamp(f.timestamp)), {"detections": str(det_path.resolve()), "detector": None}


def write_run_json(out: Path, seq_path: str, det_source: dict, poses: str, odometry=None) -> None:
    """``OUT/run.json``: what this run read (``aom report`` reads ``sequence``); with odometry also
    ``OUT/trajectory.txt`` (TUM format, the poses used)."""
    import json

    from aom_torch.io._text import atomic_write_text

    run = {"sequence": str(Path(seq_path).resolve()), **det_source, "poses": poses, "config": "config.yaml",
           "world_frame": "groundtruth world" if poses == "groundtruth" else
           "first camera frame (OpenCV: x right, y down, z forward)"}
    if odometry is not None:
        from aom_torch.io.odometry import write_tum_trajectory

        write_tum_trajectory(out / "trajectory.txt", odometry.timestamps, odometry.poses,
                             "Open3D RGB-D odometry (aom map --poses odometry)")
        run["trajectory"] = "trajectory.txt"
        run["odometry_failures"] = int(odometry.failures)
        if odometry.failures:
            print(f"odometry: {odometry.failures} of {len(odometry.poses)} frames failed and kept the last pose",
                  file=sys.stderr)
    atomic_write_text(out / "run.json", json.dumps(run, indent=2) + "\n")
