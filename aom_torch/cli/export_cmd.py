"""``aom export``: export tensor stages to ONNX for the robot runtime, and maps for other tools.

``aom export onnx --out attributes.onnx [--model MODEL_DIR] [--size 480x640]`` writes one graph
from (uint8 RGB image, boxes) to attribute probabilities, then checks it with onnxruntime
against PyTorch on a synthetic frame.

``aom export attributes [--model MODEL_DIR] [--out FILE] [--size 480x640]`` writes the box-stage
graph of the model for ``attributes.backend: onnxruntime`` (the torch-free scorer
:class:`aom_torch.attributes.onnx_scorer.OnnxAttributeScorer`; default ``--out``: ``attributes.onnx``
of the configuration, else ``attributes_box_stage.onnx`` in the model folder), then checks the
onnxruntime scorer against the torch scorer on a synthetic frame with masks. The export code lives in the source checkout's
``export/`` folder and needs the ``onnx`` extra (``pip install aom-torch[onnx]``).

``aom export markers --map DIR --out objects_bag [--frame-id map] [--storage mcap|sqlite3]`` writes
the map as a ``visualization_msgs/MarkerArray`` on ``/aom/objects`` into a new ROS 2 bag folder
for rviz2 (:mod:`aom_torch.ros.markers`, docs/ros.md).

``aom export scene-graph --map DIR --out graph.json`` writes the scene graph (objects, stairways,
rooms; on / near / in) as networkx node-link JSON (:mod:`aom_torch.mapping.scene_graph`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aom_torch.cli.common import NotBuiltError, add_config_arg


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("export", help="export tensor stages to ONNX, a map to rviz2 markers or a scene graph",
                       description="formats:\n"
                                   "  attributes   the attribute box stage as an ONNX graph for\n"
                                   "               attributes.backend: onnxruntime (torch-free scoring), checked\n"
                                   "               against the torch scorer\n"
                                   "  onnx         the attribute stage (features -> attribute probabilities) as one\n"
                                   "               ONNX graph, checked against PyTorch with onnxruntime\n"
                                   "  markers      a map (--map DIR) as visualization_msgs/MarkerArray (a box, a\n"
                                   "               label and the model points per object) in a new ROS 2 bag\n"
                                   "               folder --out,\n"
                                   "               for `ros2 bag play` + rviz2 (docs/ros.md)\n"
                                   "  scene-graph  a map's scene graph (objects, stairways, rooms; on / near / in\n"
                                   "               relations) as networkx node-link JSON",
                       epilog="examples:\n  aom export attributes --out box_stage.onnx\n"
                              "  aom export onnx --out attributes.onnx\n"
                              "  aom export markers --map out_map --out objects_bag --frame-id map\n"
                              "  aom export scene-graph --map out_map --out graph.json",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("format", choices=["attributes", "onnx", "markers", "scene-graph"], help="export format")
    p.add_argument("--out", metavar="FILE",
                   help="output: .onnx file (attributes, onnx), new ROS 2 bag folder (markers), .json file "
                        "(scene-graph); attributes: default attributes.onnx of the config, else "
                        "attributes_box_stage.onnx in the model folder")
    g = p.add_argument_group("markers and scene-graph")
    g.add_argument("--map", metavar="DIR", help="map folder of `aom map` (its map.json, else map.db), or the file")
    g.add_argument("--all", action="store_true", help="also export tentative (not yet modeled) objects")
    g.add_argument("--frame-id", default="map", metavar="FRAME",
                   help="markers: header.frame_id, the rviz2 fixed frame (default map)")
    g.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap",
                   help="markers: ROS 2 bag storage (default mcap; an --out ending in .mcap or .db3 is written as that "
                        "one storage file)")
    g.add_argument("--distro", default="humble", metavar="NAME",
                   help="markers: ROS 2 distribution whose message definitions are written (default humble)")
    g.add_argument("--no-points", action="store_true", help="markers: no POINTS marker of the object models")
    g.add_argument("--max-points", type=int, default=5000, metavar="N",
                   help="markers: at most N model points per object (default 5000)")
    g.add_argument("--overwrite", action="store_true", help="markers: replace --out if it exists")
    g.add_argument("--near", type=float, default=1.0, metavar="M",
                   help="scene-graph: 'near' when box centres are closer than M metres (default 1.0)")
    g.add_argument("--on-tolerance", type=float, default=0.05, metavar="M",
                   help="scene-graph: 'on' when a bottom face is within M of a top face (default 0.05)")
    p.add_argument("--model", metavar="MODEL_DIR",
                   help="attribute model folder (default: attributes.model, else the shipped simulator model)")
    p.add_argument("--size", default="480x640", metavar="HxW",
                   help="image size of the tracing example, rows x columns (default 480x640; the graph "
                        "takes any size, but HOG pyramid levels too small at this size are left out)")
    p.add_argument("--no-check", action="store_true", help="skip the onnxruntime check")
    add_config_arg(p)
    p.set_defaults(func=run)
    return p


def _parse_size(text: str) -> tuple[int, int]:
    from aom_torch.core.errors import InputError

    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size: expected HxW such as 480x640, got {text!r}") from None
    if h < 16 or w < 16:
        raise InputError(f"--size: the graph needs at least 16x16 pixels, got {text}")
    return h, w


def _import_export():
    try:
        import export.attributes_onnx  # noqa: F401
        return
    except ModuleNotFoundError as exc:
        err = exc
    root = Path(__file__).resolve().parents[2]
    if (root / "export" / "attributes_onnx.py").is_file() and str(root) not in sys.path:
        sys.path.insert(0, str(root))
        try:
            import export.attributes_onnx  # noqa: F401,F811
            return
        except ModuleNotFoundError as exc2:
            err = exc2
    missing = (err.name or "export").split(".")[0]
    if missing in ("onnx", "onnxruntime"):
        raise NotBuiltError(f"ONNX export needs the 'onnx' extra ({missing} is missing): "
                            "pip install aom-torch[onnx]") from None
    raise NotBuiltError("export code not found: run `aom export` from a source checkout "
                        "(it lives in the repository's export/ folder)") from None


def _load_map(path: str | None, include_tentative: bool):
    """The map of ``--map``: ``DIR/map.json`` (with its PLY points), else ``DIR/map.db`` opened read-only."""
    from aom_torch.core.errors import InputError
    from aom_torch.mapping.objects import AttributedObjectMap

    if path is None:
        raise InputError("--map DIR is required for this format (the folder `aom map` wrote)")
    p = Path(path)
    if p.is_dir():
        p = next((p / n for n in ("map.json", "map.db") if (p / n).is_file()), p)
        if p.is_dir():
            raise InputError("--map: folder holds no map.json or map.db", p)
    if not p.is_file():
        raise InputError("--map: map is missing", p)
    if p.suffix == ".json":
        return AttributedObjectMap.load_json(p)
    from aom_torch.mapping.store import MapStore

    with MapStore(p, readonly=True) as store:
        return store.load_map(include_tentative=include_tentative)


def _run_markers(args: argparse.Namespace) -> int:
    from aom_torch.core.errors import InputError
    from aom_torch.ros.markers import write_markers_bag

    if args.max_points < 1:
        raise InputError(f"--max-points must be >= 1, got {args.max_points}")
    amap = _load_map(args.map, args.all)
    if Path(args.out).suffix.lower() in (".mcap", ".db3"):  # the file's suffix names the storage
        args.storage = "mcap" if Path(args.out).suffix.lower() == ".mcap" else "sqlite3"
    out = write_markers_bag(amap, args.out, storage=args.storage, frame_id=args.frame_id,
                            points=not args.no_points, max_points=args.max_points, include_tentative=args.all,
                            distro=args.distro, overwrite=args.overwrite)
    n = sum(1 for o in amap.objects if (o.modeled or args.all) and o.current_box() is not None)
    print(f"wrote {out}: MarkerArray of {n} objects on /aom/objects, frame {args.frame_id!r} "
          f"({args.storage}); play with `ros2 bag play {out}` and show in rviz2 (docs/ros.md)")
    return 0


def _run_scene_graph(args: argparse.Namespace) -> int:
    from aom_torch.mapping.scene_graph import GraphSettings, build_scene_graph, objects_from_map, write_scene_graph

    settings = GraphSettings(on_tolerance=args.on_tolerance, near_distance=args.near)
    amap = _load_map(args.map, args.all)
    g = build_scene_graph(objects_from_map(amap, include_tentative=args.all), settings)
    g.graph["frame"] = amap.frame
    out = write_scene_graph(g, args.out)
    rel: dict[str, int] = {}
    for _, _, k in g.edges(keys=True):
        rel[k] = rel.get(k, 0) + 1
    print(f"wrote {out}: {g.number_of_nodes()} nodes, " +
          ", ".join(f"{rel.get(k, 0)} {k}" for k in ("on", "near", "in")) + " edges")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.out is None and args.format != "attributes":
        from aom_torch.core.errors import InputError

        raise InputError(f"--out FILE is required for format {args.format}")
    if args.format == "attributes":
        return _run_attributes(args)
    if args.format == "markers":
        return _run_markers(args)
    if args.format == "scene-graph":
        return _run_scene_graph(args)
    return _run_onnx(args)


def _run_onnx(args: argparse.Namespace) -> int:
    import numpy as np

    from aom_torch.attributes.model import load_attribute_model
    from aom_torch.attributes.testing import random_image
    from aom_torch.config import load_config

    cfg = load_config(args.config)
    size = _parse_size(args.size)
    out = Path(args.out)
    if out.exists() and out.is_dir():
        from aom_torch.core.errors import InputError

        raise InputError("--out must be a file, not a folder", out)
    model = load_attribute_model(args.model or cfg.attributes.model)
    _import_export()
    from export.attributes_onnx import OnnxAttributeRunner, export_attributes_onnx

    export_attributes_onnx(model, out, size)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB, {len(model.names)} attributes, traced at "
          f"{size[0]}x{size[1]})")
    if not args.no_check:
        h, w = size
        img = random_image(h, w, seed=1)
        boxes = [[0, 0, w // 2, h // 2], [w // 4, h // 4, w, h]]
        got = OnnxAttributeRunner(out)(img, boxes)
        ref = model.predict(img, boxes).numpy()
        diff = float(np.abs(got - ref).max())
        print(f"onnxruntime vs PyTorch on a {h}x{w} test frame: max |difference| {diff:.2e}")
    return 0


def _run_attributes(args: argparse.Namespace) -> int:
    import numpy as np

    from aom_torch.attributes.files import ONNX_FILE, default_model_dir
    from aom_torch.attributes.model import load_attribute_model
    from aom_torch.config import load_config
    from aom_torch.core.errors import InputError

    cfg = load_config(args.config)
    size = _parse_size(args.size)
    folder = Path(args.model or cfg.attributes.model or default_model_dir())
    out = Path(args.out or (cfg.attributes.onnx if not args.model and cfg.attributes.onnx else folder / ONNX_FILE))
    if out.is_dir():
        raise InputError("--out must be a file, not a folder", out)
    model = load_attribute_model(folder)
    _import_export()
    from export.attributes_onnx import export_box_stage_onnx

    export_box_stage_onnx(model, out, size)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB, box stage of {folder}, {len(model.names)} attributes, "
          f"traced at {size[0]}x{size[1]}); use it with attributes.backend: onnxruntime, attributes.onnx: {out}")
    if not args.no_check:
        from aom_torch.attributes.onnx_scorer import OnnxAttributeScorer
        from aom_torch.attributes.scorer import AttributeScorer
        from aom_torch.attributes.testing import random_image
        from aom_torch.core.types import CameraIntrinsics, Detection, Frame

        h, w = size
        img = random_image(h, w, seed=1)
        frame = Frame(img, np.full((h, w), 1.5, np.float32), CameraIntrinsics.kinect_default(w, h), np.eye(4), 0.0)
        dets = [Detection("chair", (0, 0, w // 2, h // 2)), Detection("bottle", (w // 4, h // 4, w, h))]
        mask = np.zeros((h, w), bool)
        mask[h // 3:2 * h // 3, w // 3:2 * w // 3] = True
        got = OnnxAttributeScorer(folder, out)(frame, dets, [mask, None])
        ref = AttributeScorer(folder)(frame, dets, [mask, None])
        print(f"onnxruntime scorer vs torch scorer on a {h}x{w} test frame: max |difference| "
              f"{float(np.abs(got - ref).max()):.2e}")
    return 0
