"""Writing a simulated sequence as a TUM RGB-D folder (DESIGN.md "Sequence folder") plus ground truth.

Layout::

    SEQ/rgb/<t>.png  SEQ/depth/<t>.png       8-bit RGB; 16-bit depth, metres = value / 5000
    SEQ/rgb.txt  SEQ/depth.txt  SEQ/groundtruth.txt   TUM lists; camera-to-world poses
    SEQ/odometry.txt                          drifted poses (only when drift is enabled)
    SEQ/camera.yaml                           ROS camera_info
    SEQ/sim.yaml                              resolved scene specification, seed, size (plain YAML)
    SEQ/detections.jsonl                      {"timestamp", "class", "box", "score"} per line
    SEQ/gt/masks/<t>.png                      16-bit instance labels, 0 = none, id + 1
    SEQ/gt/parts/<t>.png                      16-bit part labels, 0 = none, part + 1
    SEQ/gt/depth_clean/<t>.png                16-bit noise-free depth (only with ``clean_depth``)
    SEQ/gt/objects/<id>.ply                   world surface samples of each target object
    SEQ/groundtruth.json                      everything else (see :func:`groundtruth_document`)

The folder is written as ``.<name>.tmp-<pid>`` next to the target and renamed when complete, so
an interrupted run never leaves a folder that looks finished; ``groundtruth.json`` is the last
file written inside it.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from dataclasses import asdict
from pathlib import Path
from typing import Optional, Union

import numpy as np

from aom_torch.core.errors import InputError, PathLike
from aom_torch.core.geometry import pose_to_tum
from aom_torch.io.images import write_depth, write_mask, write_rgb
from aom_torch.io.intrinsics import write_ros_camera_info
from aom_torch.io.ply import write_ply
from aom_torch.sim.attributes import ATTRIBUTES
from aom_torch.sim.scenes import SceneSpec
from aom_torch.sim.sequence import SimFrame, Simulator
from aom_torch.sim.stairs import StairParameters, stair_box, step_edges
from aom_torch.sim.world import World, sample_surface

__all__ = ["generate_sequence", "write_sequence", "groundtruth_document", "DEPTH_SCALE", "FORMAT"]

DEPTH_SCALE = 5000.0
FORMAT = "aom_torch.sim/1"
#: Surface samples per square metre written to an object's PLY (bounded to 2000 - 40000 points).
PLY_DENSITY = 20000.0


def _r(x, nd: int = 6):
    """Round floats (and containers of floats) for JSON."""
    if isinstance(x, dict):
        return {k: _r(v, nd) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_r(v, nd) for v in x]
    if isinstance(x, np.ndarray):
        return _r(x.tolist(), nd)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return round(v, nd) if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _stamp(t: float) -> str:
    return f"{t:.6f}"


def _object_record(w: World, info, rng: np.random.Generator, ply_dir: Optional[Path]) -> dict:
    lo, hi = info.aabb
    rec = {"id": info.id, "class": info.category,
           "box": {"center": _r((lo + hi) / 2), "size": _r(hi - lo)},
           "yaw": _r(info.obj.yaw), "yaw_deg": _r(math.degrees(info.obj.yaw)),
           "pose": _r(info.obj.T_world_obj), "centroid": _r(info.centroid), "surface_area": _r(info.area),
           "attributes": dict(info.attributes),
           "attribute_names": [a for a in ATTRIBUTES if info.attributes.get(a)],
           "parts": info.parts,
           "materials": sorted({w.materials[w.parts[p].material].name for p in info.parts}),
           "variant": info.obj.meta.get("variant")}
    for k in ("placement", "screen_on", "lying", "diagonal_in"):
        if k in info.obj.meta:
            rec[k] = _r(info.obj.meta[k])
    if info.category == "stairway":
        p = StairParameters(**info.obj.meta["request"])
        rec["parameters"] = _r(p.ground_truth())
        rec["aabb"] = rec["box"]
        rec["box"] = _r(stair_box(p))
        rec["step_edges"] = _r(step_edges(p))
    if ply_dir is not None:
        n = int(np.clip(info.area * PLY_DENSITY, 2000, 40000))
        pts, _, cols, _ = sample_surface(w, info.id, n, rng)
        write_ply(ply_dir / f"{info.id}.ply", pts, colors=np.clip(np.rint(cols * 255), 0, 255).astype(np.uint8))
        rec["points"] = f"gt/objects/{info.id}.ply"
        rec["num_points"] = n
    return rec


def groundtruth_document(sim: Simulator, frames: list[dict], objects: list[dict]) -> dict:
    """The ``groundtruth.json`` document.

    Top-level keys: ``format``, ``scene``, ``description``, ``seed``, ``room_type``, ``room``
    (size, ceiling, floor/wall materials), ``intrinsics``, ``depth_scale``, ``fps``,
    ``num_frames``, ``camera`` (height, path style and length, drift), ``attributes`` (names in
    order), ``objects`` (targets: id, class, world axis-aligned ``box`` - for a stairway the
    yawed flight box of DESIGN.md with ``parameters``, ``step_edges`` and ``aabb`` -, ``yaw``,
    ``pose``, ``attributes`` 0/1, ``parts``, ``materials``, ``points``), ``clutter`` (id, class,
    box, yaw), ``parts`` (id, object, name, role, material, attributes), ``materials``,
    ``lights``, ``sensor`` (depth noise, rgb, detections settings) and ``frames`` (index,
    timestamp, file names, ``pose`` TUM, ``pose_drifted``, visible objects with box, pixels,
    visible and in-image fractions, and the frame's detections with their object ids).
    """
    w, K, spec = sim.world, sim.K, sim.spec
    tr = sim.trajectory
    room = w.room
    shell = room.structure[0].meta if room.structure else {}
    doc = {
        "format": FORMAT,
        "scene": spec.name,
        "description": spec.description,
        "seed": sim.seed,
        **({"noise_seed": sim.noise_seed} if getattr(sim, "noise_seed", None) is not None else {}),
        **({"edits": _r(room.edits)} if getattr(room, "edits", None) else {}),
        "room_type": room.room_type,
        "room": {"size": _r(list(room.size)), "ceiling": room.has_ceiling, "floor": shell.get("floor"),
                 "walls": shell.get("walls")},
        "intrinsics": {"width": K.width, "height": K.height, "fx": _r(K.fx), "fy": _r(K.fy), "cx": _r(K.cx),
                       "cy": _r(K.cy)},
        "depth_scale": DEPTH_SCALE,
        "fps": spec.fps,
        "num_frames": len(frames),
        "camera": {"height": _r(tr.height), "trajectory": tr.style, "path_length": _r(tr.length),
                   "drift": tr.poses_drifted is not None, "foci": tr.foci},
        "attributes": list(ATTRIBUTES),
        "objects": objects,
        "clutter": [{"id": o.id, "class": o.category,
                     "box": {"center": _r((o.aabb[0] + o.aabb[1]) / 2), "size": _r(o.aabb[1] - o.aabb[0])},
                     "yaw": _r(o.obj.yaw)} for o in w.clutter],
        "parts": [{"id": i, "object": p.object_id if p.object_id >= 0 else None, "category": p.object_category,
                   "name": p.name, "role": p.role, "material": p.material, "attributes": p.attributes}
                  for i, p in enumerate(w.parts)],
        "materials": [_r(m.describe()) for m in w.materials.materials],
        "lights": [_r(l.describe()) for l in w.lights],
        "sensor": {"depth_noise": _r(asdict(spec.depth_noise)), "rgb": _r(asdict(spec.rgb)),
                   "detections": _r(asdict(spec.detections))},
        "frames": frames,
    }
    return doc


def _write_frame(tmp: Path, f: SimFrame, drifted: bool, clean_depth: bool) -> dict:
    name = _stamp(f.timestamp) + ".png"
    write_rgb(tmp / "rgb" / name, f.rgb)
    write_depth(tmp / "depth" / name, f.depth, DEPTH_SCALE)
    write_mask(tmp / "gt" / "masks" / name, f.mask)
    write_mask(tmp / "gt" / "parts" / name, (f.parts + 1).astype(np.uint16))
    rec = {"index": f.index, "timestamp": _r(f.timestamp), "rgb": f"rgb/{name}", "depth": f"depth/{name}",
           "mask": f"gt/masks/{name}", "parts": f"gt/parts/{name}",
           "pose": _r(pose_to_tum(f.T_world_cam), 7),
           "objects": [v.as_dict() for v in f.views],
           "detections": [_r(d) for d in f.detections]}
    if drifted and f.T_world_cam_drifted is not None:
        rec["pose_drifted"] = _r(pose_to_tum(f.T_world_cam_drifted), 7)
    if clean_depth:
        write_depth(tmp / "gt" / "depth_clean" / name, f.depth_clean, DEPTH_SCALE)
        rec["depth_clean"] = f"gt/depth_clean/{name}"
    return rec


def _prepare(out: Path, overwrite: bool, clean_depth: bool = False) -> Path:
    if out.exists() and not out.is_dir():
        raise InputError("output path exists and is not a folder", out)
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise InputError("output folder exists and is not empty (use --overwrite to replace it)", out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the parent folder ({exc.strerror})", out.parent) from None
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        for sub in ("rgb", "depth", "gt/masks", "gt/parts", "gt/objects") + (("gt/depth_clean",) if clean_depth else ()):
            (tmp / sub).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"output folder is not writable ({exc.strerror})", out.parent) from None
    return tmp


_WORKER: dict = {}


def _init_worker(spec: SceneSpec, seed: int, intrinsics, tmp: str, drifted: bool, clean_depth: bool,
                 noise_seed=None, edits=None) -> None:
    """Worker process: rebuild the (deterministic, hence identical) simulator once."""
    sim = Simulator(spec, seed, intrinsics=intrinsics, noise_seed=noise_seed, edits=edits)
    sim.renderer.cast_threads = 1
    _WORKER.update(sim=sim, tmp=Path(tmp), drifted=drifted, clean=clean_depth)


def _ready() -> bool:
    return "sim" in _WORKER


def _render_chunk(indices: list[int]) -> list[dict]:
    w = _WORKER
    return [_write_frame(w["tmp"], w["sim"].frame(i), w["drifted"], w["clean"]) for i in indices]


#: Sequences at least this long are rendered in worker processes when ``workers > 1``.
PROCESS_MIN_FRAMES = 60
CHUNK = 6
#: The parent process renders chunks too (tests switch it off to exercise the workers).
PARENT_RENDERS = True
#: Chunks the worker processes rendered in the last parallel run (for tests and benchmarks).
LAST_WORKER_CHUNKS = 0


def _render_all(sim: Simulator, tmp: Path, drifted: bool, clean_depth: bool, workers: int, bar) -> list[dict]:
    n = len(sim)
    done: dict[int, list[dict]] = {}

    def tick(k: int) -> None:
        if bar is not None:
            bar.update(k)

    from collections import deque

    chunks = deque(list(range(i, min(n, i + CHUNK))) for i in range(0, n, CHUNK))

    def local(c: list[int]) -> None:
        done[c[0]] = [_write_frame(tmp, sim.frame(i), drifted, clean_depth) for i in c]
        tick(len(c))

    if workers > 1 and n >= PROCESS_MIN_FRAMES and _spawn_ok():
        _render_parallel(sim, tmp, drifted, clean_depth, workers, chunks, done, local, tick)
    while chunks:
        local(chunks.popleft())
    return [r for i in sorted(done) for r in done[i]]


def _spawn_ok() -> bool:
    """Whether worker processes can be spawned (the main module must be importable again)."""
    import sys

    f = getattr(sys.modules.get("__main__"), "__file__", None)
    return f is None or os.path.isfile(f)


def _render_parallel(sim, tmp, drifted, clean_depth, workers, chunks, done, local, tick) -> None:
    """Chunks go to ``workers - 1`` spawned processes and to this one; if the pool breaks, the
    remaining chunks are left in ``chunks`` for the caller."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    global LAST_WORKER_CHUNKS
    LAST_WORKER_CHUNKS = 0
    n_proc = workers - 1
    old_threads = sim.renderer.cast_threads
    sim.renderer.cast_threads = 1
    inflight: dict = {}
    try:
        with ProcessPoolExecutor(n_proc, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                                 initargs=(sim.spec, sim.seed, sim.K, str(tmp), drifted, clean_depth,
                                           sim.noise_seed, getattr(sim, "edits", None))) as ex:
            # the workers first rebuild the world (seconds); until they report ready the parent
            # renders alone, so that it never waits for a chunk a worker has not started
            pings = [ex.submit(_ready) for _ in range(n_proc)]
            while chunks or inflight:
                if all(p.done() for p in pings):
                    for p in pings:
                        p.result()
                    while chunks and len(inflight) < 2 * n_proc:
                        c = chunks.popleft()
                        inflight[ex.submit(_render_chunk, c)] = c
                elif not chunks or not PARENT_RENDERS:
                    wait(pings)
                    continue
                if chunks and PARENT_RENDERS:
                    local(chunks.pop())
                    finished = [f for f in inflight if f.done()]
                else:
                    finished, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
                for f in finished:
                    c = inflight.pop(f)
                    done[c[0]] = f.result()
                    LAST_WORKER_CHUNKS += 1
                    tick(len(c))
    except BrokenProcessPool:
        chunks.extend(c for c in inflight.values() if c[0] not in done)
    finally:
        sim.renderer.cast_threads = old_threads


def write_sequence(sim: Simulator, out_dir: PathLike, progress: bool = True, overwrite: bool = False,
                   workers: int = 2, clean_depth: bool = False) -> Path:
    """Render every frame of ``sim`` and write the sequence folder; returns its path.

    Args:
        workers: processes rendering frames (the parent is one of them); each worker rebuilds the
            same world from the seed, so the files do not depend on this number.
        clean_depth: also write the noise-free depth under ``gt/depth_clean/``.
    """
    out = Path(out_dir)
    tmp = _prepare(out, overwrite, clean_depth)
    try:
        write_ros_camera_info(tmp / "camera.yaml", sim.K, camera_name=f"sim_{sim.spec.name}")
        _write_config(tmp / "sim.yaml", sim)
        rng = np.random.default_rng(np.random.SeedSequence([sim.seed, 0x91A]))
        objects = [_object_record(sim.world, o, rng, tmp / "gt" / "objects") for o in sim.world.targets]
        drifted = sim.trajectory.poses_drifted is not None
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=len(sim), desc=f"sim {sim.spec.name}", unit="frame", leave=False)
        try:
            records = _render_all(sim, tmp, drifted, clean_depth, workers, bar)
        finally:
            if bar is not None:
                bar.close()
        _write_lists(tmp, sim, records, drifted)
        doc = groundtruth_document(sim, records, objects)
        text = json.dumps(doc, indent=1, allow_nan=False)
        (tmp / "groundtruth.json").write_text(text + "\n", encoding="utf-8")
        _commit(tmp, out, overwrite)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write_config(path: Path, sim: Simulator) -> None:
    """The resolved scene specification, seed and image size as plain YAML (re-run the same sequence)."""
    import yaml

    spec = _r(asdict(sim.spec))
    doc = {"scene": spec, "seed": sim.seed, "width": sim.K.width, "height": sim.K.height,
           "generator": "aom_torch.sim.generate_sequence", "format": FORMAT}
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))


def _write_lists(tmp: Path, sim: Simulator, records: list[dict], drifted: bool) -> None:
    head = f"# simulated by aom_torch.sim: scene '{sim.spec.name}', seed {sim.seed}\n"
    rgb = [head.replace("# ", "# color images, ", 1), "# timestamp filename\n"]
    dep = [head.replace("# ", "# depth images, ", 1), "# timestamp filename\n"]
    gt = ["# ground truth trajectory (camera-to-world)\n", head, "# timestamp tx ty tz qx qy qz qw\n"]
    od = ["# odometry with drift (camera-to-world)\n", head, "# timestamp tx ty tz qx qy qz qw\n"]
    det = []
    for rec in records:
        t = _stamp(rec["timestamp"])
        rgb.append(f"{t} {rec['rgb']}\n")
        dep.append(f"{t} {rec['depth']}\n")
        gt.append(t + " " + " ".join(f"{v:.7f}" for v in rec["pose"]) + "\n")
        if drifted:
            od.append(t + " " + " ".join(f"{v:.7f}" for v in rec["pose_drifted"]) + "\n")
        for d in rec["detections"]:
            det.append(json.dumps({"timestamp": rec["timestamp"], "class": d["class"], "box": d["box"],
                                   "score": d["score"]}) + "\n")
    (tmp / "rgb.txt").write_text("".join(rgb))
    (tmp / "depth.txt").write_text("".join(dep))
    (tmp / "groundtruth.txt").write_text("".join(gt))
    if drifted:
        (tmp / "odometry.txt").write_text("".join(od))
    (tmp / "detections.jsonl").write_text("".join(det))


def _commit(tmp: Path, out: Path, overwrite: bool) -> None:
    old = None
    if out.exists():
        if any(out.iterdir()) and not overwrite:
            raise InputError("output folder appeared while writing and is not empty", out)
        old = out.parent / f".{out.name}.old-{os.getpid()}"
        os.replace(out, old)
    os.replace(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def generate_sequence(out_dir: PathLike, scene: Union[str, SceneSpec] = "default", seed: int = 0,
                      num_frames: Optional[int] = None, width: int = 640, height: int = 480, progress: bool = True,
                      overwrite: bool = False, workers: int = 2, drift: bool = False,
                      clean_depth: bool = False, noise_seed: Optional[int] = None, edits: Optional[list] = None) -> Path:
    """Simulate a named scene and write it as a TUM RGB-D folder with ground truth.

    Args:
        out_dir: folder to create (must not exist or be empty, unless ``overwrite``).
        scene: registered scene name (see :func:`aom_torch.sim.scenes.list_scenes`) or a spec.
        seed: random seed; the same seed writes byte-identical files.
        num_frames: override the scene's frame count.
        width, height: image size (intrinsics: the Kinect's scaled).
        progress: show a progress bar.
        overwrite: replace an existing folder.
        workers: processes rendering frames in parallel (the parent included; 1 = no extra process).
        drift: also write drifted odometry poses (``odometry.txt``, ``pose_drifted``).
        clean_depth: also write the noise-free depth (``gt/depth_clean/<t>.png``).
        noise_seed: redraw sensor noise and detections for the same room and path (None: from seed).
        edits: scene edits (:mod:`aom_torch.sim.edits`) applied after the room is furnished.
    Returns:
        The sequence folder.
    """
    from aom_torch.sim.scenes import get_scene

    spec = get_scene(scene)
    if drift and not spec.trajectory.drift.enabled:
        import dataclasses

        spec = spec.replace(trajectory=dataclasses.replace(
            spec.trajectory, drift=dataclasses.replace(spec.trajectory.drift, enabled=True)))
    sim = Simulator(spec, seed, width, height, num_frames, noise_seed=noise_seed, edits=edits)
    return write_sequence(sim, out_dir, progress, overwrite, workers, clean_depth)
