"""Stairway benchmark (chapter 3): Tables 3.1 / 3.2 on synthetic replicas of the five trials,
full-line width against the dissertation's overlap window, negative scenes, timings, and the
figures 3.2 / 3.3 / 3.6 analogues.

Replicas: each trial's flight (ground truth of Table 3.1) stands in a stairwell built by
:mod:`aom_torch.sim` (walls, landing, railings, door, clutter) when the simulator is importable,
else in a plain scene of :mod:`aom_torch.stairs.scenes`. Depth is ray cast with Kinect-like
effects (correlated disparity noise, 1/8-pixel disparity steps, projector shadow, range cut);
the robot drives a teleoperated-looking path (approach with weaving and heading jitter, a pan
at the end, backing off) with odometry-like pose drift on the poses the modeller sees.
"Front" and "Rear" trials of one stairway differ in approach: head-on vs. from the side.

Usage::

    python benchmarks/bench_stairs.py            # everything (about 5-10 min on 2 cores)
    python benchmarks/bench_stairs.py --quick    # fewer frames, no negatives from the simulator
    python benchmarks/bench_stairs.py --hook 40  # StairwayHook ms/frame on the default scene
    python benchmarks/bench_stairs.py --hook 150 --scene stairwell  # ... and its model there
    python benchmarks/bench_stairs.py --tables-only   # rewrite tables.md from results.json
    python benchmarks/bench_stairs.py --timings-only  # detector and refit timings only

Writes ``docs/stairs/``: ``results.json``, ``tables.md``, ``fig_3_6_convergence.png``,
``fig_3_3_model.png``, ``fig_3_2_detection.png``, ``fig_width.png``.
"""

from __future__ import annotations

import os

# one core: OpenMP (Open3D's k-NN), BLAS and OpenCV / torch (set in run_timings) use one thread
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aom_torch.config import Config, config_from_dict  # noqa: E402
from aom_torch.core.types import CameraIntrinsics, Frame  # noqa: E402
from aom_torch.mapping.mapper import Mapper  # noqa: E402
from aom_torch.stairs.detector import detect_stair_edges  # noqa: E402
from aom_torch.stairs.mapping import StairwayFitter, StairwayObserver, install_stairways  # noqa: E402
from aom_torch.stairs.scenes import (NEGATIVE_SCENES, Scene, StairSpec, add_pose_drift, box_mesh,  # noqa: E402
                                     camera_pose, kinect_depth, level_pose, negative_scene, robot_path)

K = CameraIntrinsics.kinect_default()
RGB = np.zeros((480, 640, 3), np.uint8)
SEED_TABLES = Path("/work/shared/reference/seed-tables.json")


@dataclass(frozen=True)
class Trial:
    """One of the five trials of Table 3.1 (ground truth in metres) and how it is driven."""

    name: str
    step_height: float
    step_depth: float
    width: float
    num_steps: int
    approach_deg: float  # bearing of the robot from the flight, 0 = head-on
    camera_height: float
    room_width: float
    seed: int

    @property
    def pitch_deg(self) -> float:
        return math.degrees(math.atan2(self.step_height, self.step_depth))


TRIALS = [
    Trial("B.1 Front", 0.196, 0.254, 0.965, 6, 0.0, 0.50, 4.5, 11),
    Trial("B.1 Rear", 0.196, 0.254, 0.965, 6, 45.0, 0.50, 6.5, 12),
    Trial("B.3", 0.192, 0.263, 1.015, 5, 15.0, 0.50, 4.5, 13),
    Trial("Davis Front", 0.181, 0.305, 1.226, 11, 0.0, 0.42, 4.5, 14),
    Trial("Davis Rear", 0.165, 0.292, 1.175, 12, -30.0, 0.42, 5.5, 15),
]
PARAMS = ("step_height", "step_depth", "width", "pitch_deg")


# ----------------------------------------------------------------------------- scenes
def _scene_from_sim(trial: Trial, rng: np.random.Generator):
    """A stairwell of :mod:`aom_torch.sim` around the trial's flight, as a ray-casting Scene.

    The simulator places the flight (ascending +y towards the north wall, onto a landing,
    along a side wall or free-standing, with railings on open sides); the room is long enough
    for 5.5 m of approach.
    """
    from aom_torch.sim.furnish import furnish_room
    from aom_torch.sim.materials import MaterialLibrary
    from aom_torch.sim.world import build_world_arrays

    lib = MaterialLibrary()
    run = trial.num_steps * trial.step_depth
    size = (trial.room_width, 5.5 + run + 1.7, max(3.0, trial.num_steps * trial.step_height + 2.6))
    stairs = dict(step_height=trial.step_height, step_depth=trial.step_depth, width=trial.width,
                  num_steps=trial.num_steps, nosing=0.02, style="solid")
    room = furnish_room(rng, lib, "stairwell", size=size, stairs=stairs, ceiling=True)
    world = build_world_arrays(room, lib, rng, sample_density=50.0)
    (target,) = [o for o in world.targets if o.category == "stairway"]
    T = target.obj.T_world_obj
    scene = Scene()
    scene.add((world.vertices.astype(np.float32), world.triangles.astype(np.uint32)))
    yaw = math.atan2(T[1, 0], T[0, 0])
    rect = (0.0, 0.0, float(room.size[0]), float(room.size[1]))
    return scene, T[:3, 3][:2].copy(), yaw, rect, "aom_torch.sim stairwell"


def _scene_plain(trial: Trial):
    run = trial.num_steps * trial.step_depth
    W, L = trial.room_width, 5.5 + run + 1.7
    x0, y0 = W / 2, 5.5
    spec = StairSpec(trial.step_height, trial.step_depth, trial.width, trial.num_steps, position=(x0, y0),
                     yaw=math.pi / 2, landing_depth=L - y0 - (trial.num_steps - 1) * trial.step_depth)
    s = Scene.with_floor()
    s.add_stairway(spec)
    for lo, hi in (([-0.1, 0, 0], [0, L, 4]), ([W, 0, 0], [W + 0.1, L, 4]), ([0, L, 0], [W, L + 0.1, 4]),
                   ([0, -0.1, 0], [W, 0, 4])):
        s.add(box_mesh(lo, hi))
    return s, np.array([x0, y0]), math.pi / 2, (0.0, 0.0, W, L), "aom_torch.stairs.scenes"


def sensor_depth(scene: Scene, T: np.ndarray, rng: np.random.Generator, sensor: str) -> np.ndarray:
    """Depth as the Kinect would see it: the simulator's sensor model (``aom_torch.sim.noise``:
    axial and lateral noise, disparity steps, projector shadow, edge and grazing dropouts, 4.5 m
    range) on the ray-cast depth, or the simpler model of :mod:`aom_torch.stairs.scenes`."""
    if sensor == "sim":
        try:
            from aom_torch.sim.noise import kinect_depth as sim_kinect
            from aom_torch.sim.render import projector_shadow
        except ImportError:  # pragma: no cover - the simulator is optional here
            sensor = "simple"
        else:
            depth, cos = scene.render_incidence(T, K)
            return sim_kinect(depth, cos, rng, ir_shadow=projector_shadow(depth, K.fx * 0.075))
    return kinect_depth(scene, T, K, rng)


def trial_scene(trial: Trial, rng: np.random.Generator):
    try:
        return _scene_from_sim(trial, rng)
    except Exception as exc:  # the simulator is optional here (and still moving)
        print(f"  ({trial.name}: simulator scene unavailable: {type(exc).__name__}: {exc}; plain scene)")
        return _scene_plain(trial)


def teleop_path(trial: Trial, base_xy: np.ndarray, yaw: float, rect, n: int, rng: np.random.Generator):
    """A teleoperated-looking path inside the room: approach from ``trial.approach_deg`` with
    weaving and heading jitter, a pan left and right at the end, backing off; the robot stays
    0.35 m from the walls and 0.5 m in front of the first riser."""
    run = trial.num_steps * trial.step_depth
    r = np.array([math.cos(yaw), math.sin(yaw)])
    centre = base_xy + r * run / 2
    n_app, n_pan = int(n * 0.68), int(n * 0.14)
    n_back = n - n_app - n_pan
    start, end = run / 2 + 4.8, run / 2 + 1.2
    x0, y0, x1, y1 = rect

    def room_left(b: float) -> float:  # how far the start point of a bearing stays inside the room
        q = centre + start * np.array([math.cos(b), math.sin(b)])
        return min(q[0] - x0, x1 - q[0], q[1] - y0, y1 - q[1])

    # an oblique approach comes from the side with more room (the simulator may put the flight
    # against a side wall)
    bearing = max((yaw + math.pi + sgn * math.radians(trial.approach_deg) for sgn in (1, -1)), key=room_left)
    axis = np.array([math.cos(bearing), math.sin(bearing)])
    perp = np.array([-axis[1], axis[0]])

    def clamp(xy):
        q = np.array([min(max(xy[0], x0 + 0.35), x1 - 0.35), min(max(xy[1], y0 + 0.35), y1 - 0.35)])
        ahead = (q - base_xy) @ r  # stay in front of the first riser
        if ahead > -0.5:
            q = q - r * (ahead + 0.5)
        return q

    ph = rng.uniform(0, 2 * np.pi, 4)
    poses = []
    h = trial.camera_height
    for k in range(n_app):
        u = k / max(n_app - 1, 1)
        dist = start + (end - start) * (1 - math.cos(math.pi * u)) / 2
        lat = 0.5 * math.sin(2 * math.pi * 1.2 * u + ph[0]) * math.sin(math.pi * u) ** 0.5
        q = clamp(centre + axis * dist + perp * lat)
        look = math.atan2(centre[1] - q[1], centre[0] - q[0]) + 0.2 * math.sin(2 * math.pi * 0.9 * u + ph[1])
        poses.append(camera_pose([q[0], q[1], h], look, math.radians(12) + 0.03 * math.sin(19 * u + ph[2]),
                                 0.02 * math.sin(13 * u + ph[3])))
    q = clamp(centre + axis * end)
    look = math.atan2(centre[1] - q[1], centre[0] - q[0])
    for k in range(n_pan):
        a = look + math.radians(40) * math.sin(2 * math.pi * k / max(n_pan, 1))
        poses.append(camera_pose([q[0], q[1], h], a, math.radians(14)))
    side = axis * math.cos(0.5) + perp * math.sin(0.5)  # back off along another line
    for k in range(n_back):
        u = (k + 1) / n_back
        dist = end + (start - 1.0 - end) * u
        q = clamp(centre + side * dist)
        look = math.atan2(centre[1] - q[1], centre[0] - q[0]) + 0.25 * math.sin(2 * math.pi * 0.7 * u + ph[1])
        poses.append(camera_pose([q[0], q[1], h], look, math.radians(10)))
    return poses


# ----------------------------------------------------------------------------- running
def base_config(extent: str = "full", k: int = 5) -> Config:
    return config_from_dict({"mapping": {"modeling_period": k}, "stairs": {"extent": extent}})


def run_modeller(depths, poses, cfg: Config):
    """Detector + mapper over a trial; the parameters after every refit of the main model."""
    mapper = Mapper(cfg)
    fitter = install_stairways(mapper)
    history: list[dict] = []

    def on_refit(obj):
        history.append({"id": obj.id, "observations": obj.number_of_observations,
                        **{k: obj.model.parameters.get(k) for k in PARAMS + ("num_steps", "height", "depth")},
                        "unc": dict(obj.model.uncertainty)})

    mapper.on_refit = on_refit
    observer = StairwayObserver(cfg)
    for i, (d, T) in enumerate(zip(depths, poses)):
        obs = observer(Frame(RGB, d, K, T, i / 10.0, i))
        if obs is not None:
            mapper.add(obs)
    mapper.finish()
    return mapper, fitter, observer, history


def estimate_at(history: list[dict], main_id: int, n_max: int = 100) -> Optional[dict]:
    """The main model's parameters after its last refit with at most ``n_max`` observations."""
    rows = [h for h in history if h["id"] == main_id and h["observations"] <= n_max and h["step_height"] is not None]
    return rows[-1] if rows else None


def run_trial(trial: Trial, n_frames: int, sensor: str = "sim"):
    rng = np.random.default_rng(trial.seed)
    scene, base, yaw, rect, source = trial_scene(trial, rng)
    true_poses = teleop_path(trial, base, yaw, rect, n_frames, rng)
    drift = add_pose_drift(true_poses, rng, trans_per_sqrt_m=0.02, yaw_deg_per_sqrt_m=0.5, tilt_deg_per_sqrt_m=0.05)
    t0 = time.perf_counter()
    depths = [sensor_depth(scene, T, rng, sensor) for T in true_poses]
    t_render = time.perf_counter() - t0
    out = {"trial": trial.name, "scene": source, "sensor": sensor, "frames": len(depths),
           "render_s": round(t_render, 1),
           "truth": {"step_height": trial.step_height, "step_depth": trial.step_depth, "width": trial.width,
                     "pitch_deg": trial.pitch_deg, "num_steps": trial.num_steps},
           "drift_end_m": float(np.linalg.norm(drift[-1][:3, 3] - true_poses[-1][:3, 3])),
           "drift_end_yaw_deg": float(np.degrees(abs(math.atan2(
               (drift[-1][:3, :3] @ true_poses[-1][:3, :3].T)[1, 0], (drift[-1][:3, :3] @ true_poses[-1][:3, :3].T)[0, 0]))))}
    models = {}
    for extent in ("full", "overlap"):
        mapper, fitter, observer, history = run_modeller(depths, drift, base_config(extent))
        stairs = [o for o in mapper.amap.objects if o.class_name == "stairway"]
        main = max(stairs, key=lambda o: o.number_of_observations) if stairs else None
        est = estimate_at(history, main.id) if main is not None else None
        models[extent] = {
            "detections": observer.detections, "rejections": observer.rejections,
            "models": len([o for o in stairs if o.modeled]),
            "main_observations": None if main is None else main.number_of_observations,
            "estimate_100": est,
            "final": None if main is None else {**main.model.parameters, "unc": main.model.uncertainty,
                                                "traversable": main.model.traversable,
                                                "reason": main.model.traversable_reason},
            "history": [h for h in history if main is not None and h["id"] == main.id],
        }
        if extent == "full":
            keep = (mapper, fitter, main, depths, drift, true_poses, scene)
    out["runs"] = models
    return out, keep


def run_negatives(n_frames: int, use_sim: bool, sensor: str = "sim"):
    """Stairway detections and models in scenes without stairs."""
    cfg = base_config("full", k=10)
    rows = []
    scenes = [(name, *negative_scene(name)) for name in NEGATIVE_SCENES]
    if use_sim:
        try:
            from aom_torch.sim.furnish import furnish_room
            from aom_torch.sim.materials import MaterialLibrary
            from aom_torch.sim.world import build_world_arrays

            for i, rtype in enumerate(("corridor", "office", "lounge", "kitchen", "bedroom", "diningroom")):
                rng = np.random.default_rng(200 + i)
                lib = MaterialLibrary()
                room = furnish_room(rng, lib, rtype)
                w = build_world_arrays(room, lib, rng, sample_density=50.0)
                s = Scene()
                s.add((w.vertices.astype(np.float32), w.triangles.astype(np.uint32)))
                W, L, _ = room.size
                rows_c = [o.category for o in room.objects]
                scenes.append((f"sim {rtype} ({', '.join(sorted(set(rows_c)))[:60]})", s,
                               np.array([W / 2, L - 0.5]), (W, L)))
        except Exception as exc:
            print(f"  (simulator rooms unavailable: {type(exc).__name__}: {exc})")
    for entry in scenes:
        name, scene, poi = entry[0], entry[1], entry[2]
        rng = np.random.default_rng(zlib.crc32(name.encode()))  # str hash() is salted per process
        if len(entry) == 4:  # a simulator room: drive from its south end towards the north wall
            W, L = entry[3]
            poses = [camera_pose([W / 2 + 0.4 * math.sin(k / 7), 0.4 + (L - 1.6) * k / n_frames, 0.45],
                                 math.pi / 2 + 0.6 * math.sin(k / 9), math.radians(10)) for k in range(n_frames)]
        else:
            poses = robot_path(poi, n_frames, rng, start_distance=4.5, end_distance=1.0, approach_yaw=math.pi)
        depths = [sensor_depth(scene, T, rng, sensor) for T in poses]
        mapper, _, observer, _ = run_modeller(depths, poses, cfg)
        n_models = sum(o.modeled for o in mapper.amap.objects)
        rows.append({"scene": name, "frames": len(poses), "detections": observer.detections,
                     "models": n_models, "rejections": observer.rejections})
        print(f"  {name:60s} frames {len(poses):4d}  detections {observer.detections:3d}  models {n_models}")
    return rows


def run_real(cfg: Config):
    from aom_torch.io.depth_codecs import load_nyu_frame, load_sun_frame
    from aom_torch.io.redwood import RedwoodSequence

    real = Path("/work/shared/data/real")
    rows = []
    if not real.is_dir():
        return rows
    frames = [(f.name, f, f.T_world_cam) for f in RedwoodSequence(real / "redwood")]
    frames.append(("NYU", load_nyu_frame(real / "single" / "NYU_color.ppm", real / "single" / "NYU_depth.pgm"), level_pose()))
    frames.append(("SUN", load_sun_frame(real / "single" / "SUN_color.jpg", real / "single" / "SUN_depth.png"), level_pose()))
    for name, f, T in frames:
        det = detect_stair_edges(f.depth, f.intrinsics, T, cfg.stairs, cfg.robot.max_pitch_deg)
        rows.append({"frame": name, "accepted": det.accepted, "reason": det.reason})
    return rows


def run_timings(depths, poses, repeats: int = 5):
    """One-core detector rate on 640x480 frames and refit time over 100 observations (medians)."""
    import torch

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    cfg = base_config("full", k=10)
    frames = [Frame(RGB, d, K, T, 0.0, i) for i, (d, T) in enumerate(zip(depths, poses))]
    det_ms, det_cpu, cv_ms = [], [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        for f in frames:
            detect_stair_edges(f.depth, K, f.T_world_cam, cfg.stairs, cfg.robot.max_pitch_deg)
        det_ms.append((time.perf_counter() - t) / len(frames) * 1e3)
        det_cpu.append((time.process_time() - c) / len(frames) * 1e3)
        t = time.perf_counter()
        for f in frames:
            img = cv2.convertScaleAbs(f.depth, alpha=255 / 5.0)
            e = cv2.Canny(img, 50, 150)
            cv2.HoughLinesP(e, 1, np.pi / 180, 30, minLineLength=30, maxLineGap=10)
        cv_ms.append((time.perf_counter() - t) / len(frames) * 1e3)
    observer = StairwayObserver(cfg)
    obs = [o for o in (observer(f) for f in frames) if o is not None][:100]
    mapper = Mapper(cfg)
    install_stairways(mapper)
    fit_ms, fit_cpu, inc_ms = [], [], []
    for _ in range(repeats):
        obj = mapper.amap.new_object("stairway")
        for o in obs:
            obj.add_observation(o)
        t, c = time.perf_counter(), time.process_time()
        StairwayFitter().fit(obj, cfg)
        fit_ms.append((time.perf_counter() - t) * 1e3)
        fit_cpu.append((time.process_time() - c) * 1e3)
        for o in obs[:10]:  # the routine case: the model so far plus k = 10 new observations
            obj.add_observation(o)
        t = time.perf_counter()
        StairwayFitter().fit(obj, cfg)
        inc_ms.append((time.perf_counter() - t) * 1e3)
        mapper.amap.objects.clear()
    return {"detector_ms_median": float(np.median(det_ms)), "detector_fps": 1e3 / float(np.median(det_ms)),
            "detector_ms_runs": [round(v, 2) for v in det_ms],
            "detector_cpu_ms_median": float(np.median(det_cpu)), "detector_cpu_fps": 1e3 / float(np.median(det_cpu)),
            "refit_100_obs_cpu_ms_median": float(np.median(fit_cpu)),
            "load_average_1min": os.getloadavg()[0], "cores": os.cpu_count(),
            "opencv_canny_hough_ms_median": float(np.median(cv_ms)),
            "refit_100_obs_ms_median": float(np.median(fit_ms)), "refit_100_obs_ms_runs": [round(v, 1) for v in fit_ms],
            "refit_model_plus_10_ms_median": float(np.median(inc_ms)),
            "refit_observations": len(obs), "refit_points": int(sum(len(o.points) for o in obs)),
            "frames_timed": len(frames)}


# ----------------------------------------------------------------------------- tables
def _cm(v):
    return "-" if v is None else f"{100 * v:.1f}"


def tables(results: list[dict], neg: list[dict], real: list[dict], timings: dict) -> tuple[str, dict]:
    seed = json.loads(SEED_TABLES.read_text()) if SEED_TABLES.is_file() else None
    lines = ["# Stairway benchmark (chapter 3)", "",
             "Synthetic replicas of the five trials; estimates after the last refit within 100 observations "
             "(k = 5). `full`: each line's full extent (default); `overlap`: edge points only in the window where "
             "all lines overlap (the dissertation).", "",
             "## Table 3.1 analogue (cm, degrees)", "",
             "| Trial | Height | Depth | Width (full) | Width (overlap) | Pitch | obs | models |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    errs = {k: [] for k in PARAMS}
    errs_w_overlap = []
    summary = {}
    for r in results:
        e = r["runs"]["full"]["estimate_100"]
        eo = r["runs"]["overlap"]["estimate_100"]
        t = r["truth"]
        if e is None:
            lines.append(f"| {r['trial']} | - | - | - | - | - | 0 | {r['runs']['full']['models']} |")
            continue
        lines.append(f"| {r['trial']} | {_cm(e['step_height'])} | {_cm(e['step_depth'])} | {_cm(e['width'])} | "
                     f"{_cm(eo['width']) if eo else '-'} | {e['pitch_deg']:.1f} | {e['observations']} | "
                     f"{r['runs']['full']['models']} |")
        lines.append(f"| GT | {_cm(t['step_height'])} | {_cm(t['step_depth'])} | {_cm(t['width'])} | "
                     f"{_cm(t['width'])} | {t['pitch_deg']:.1f} | | |")
        pub = (seed or {}).get("table_3_1_stairway_estimates_cm_deg", {}).get("trials", {}).get(r["trial"])
        if pub:  # the dissertation's estimate on the real trial (its width: overlap window)
            ph, pd, pw, pp = pub["estimate"]
            lines.append(f"| dissertation | {ph} | {pd} | | {pw} | {pp} | < 100 | |")
        for k in PARAMS:
            scale = 1.0 if k == "pitch_deg" else 100.0
            errs[k].append(abs(e[k] - t[k]) * scale)
        if eo:
            errs_w_overlap.append(abs(eo["width"] - t["width"]) * 100)
    mae = {k: float(np.mean(v)) if v else float("nan") for k, v in errs.items()}
    sd = {k: float(np.std(v, ddof=1)) if len(v) > 1 else float("nan") for k, v in errs.items()}
    if seed and "table_3_1_stairway_estimates_cm_deg" in seed:
        t31 = seed["table_3_1_stairway_estimates_cm_deg"]
        m, s_ = t31["mean_abs_error"], t31["std_dev"]
        pub_rows = [f"| Mean Error, dissertation | {m[0]} | {m[1]} | | {m[2]} | {m[3]} | | |",
                    f"| Std. Dev., dissertation | {s_[0]} | {s_[1]} | | {s_[2]} | {s_[3]} | | |"]
    else:
        pub_rows = []
    mae_wo = float(np.mean(errs_w_overlap)) if errs_w_overlap else float("nan")
    sd_wo = float(np.std(errs_w_overlap, ddof=1)) if len(errs_w_overlap) > 1 else float("nan")
    lines.append(f"| Mean Error | {mae['step_height']:.2f} | {mae['step_depth']:.2f} | {mae['width']:.1f} | "
                 f"{mae_wo:.1f} | {mae['pitch_deg']:.2f} | | |")
    lines.append(f"| Std. Dev. | {sd['step_height']:.2f} | {sd['step_depth']:.2f} | {sd['width']:.1f} | "
                 f"{sd_wo:.1f} | {sd['pitch_deg']:.2f} | | |")
    lines += pub_rows
    lines += ["", "Goals (mean absolute error within 100 observations): step height <= 1.0 cm, step depth <= 1.0 cm, "
              "width <= 5 cm, pitch <= 1.5 deg. Dissertation: 1.7 cm, 1.2 cm, 17.3 cm, 2.3 deg.", ""]
    goals = {"step_height": 1.0, "step_depth": 1.0, "width": 5.0, "pitch_deg": 1.5}
    lines.append("| | height | depth | width | pitch |")
    lines.append("| --- | --- | --- | --- | --- |")
    lines.append("| met | " + " | ".join("yes" if mae[k] <= goals[k] else "NO" for k in PARAMS) + " |")
    # Table 3.2 analogue
    pct = {}
    for k in ("step_height", "step_depth", "width"):
        vals = [abs(r["runs"]["full"]["estimate_100"][k] - r["truth"][k]) / r["truth"][k] * 100
                for r in results if r["runs"]["full"]["estimate_100"]]
        pct[k] = float(np.mean(vals)) if vals else float("nan")
    lines += ["", "## Table 3.2 analogue (mean ± std over the trials)", "",
              "| Quantity | This implementation | Dissertation | SLG [91] | TPRS [91] |", "| --- | --- | --- | --- | --- |"]
    ref = seed["table_3_2_step_modelling_error_comparison"] if seed else None

    def refcell(name, key, pctkey=None):
        if not ref:
            return "-"
        v = ref[name].get(key)
        return "-" if v is None else f"{v[0]} ± {v[1]}"

    rows = [("Height Error (cm)", "step_height", "height_cm", "height_pct"),
            ("Depth Error (cm)", "step_depth", "depth_cm", "depth_pct"),
            ("Width Error (cm)", "width", "width_cm", "width_pct")]
    for label, k, rk, pk in rows:
        lines.append(f"| {label} | {mae[k]:.2f} ± {sd[k]:.2f} | {refcell('this_method', rk)} | "
                     f"{refcell('Osswald SLG', rk)} | {refcell('Osswald TPRS', rk)} |")
        lines.append(f"| Percent | {pct[k]:.1f} | {ref['this_method'][pk] if ref else '-'} | "
                     f"{ref['Osswald SLG'][pk] if ref else '-'} | {ref['Osswald TPRS'][pk] if ref else '-'} |")
    lines.append(f"| Pitch Error (deg) | {mae['pitch_deg']:.2f} ± {sd['pitch_deg']:.2f} | "
                 f"{refcell('this_method', 'pitch_deg')} | | |")
    lines.append(f"| Width Error, overlap window (cm) | {mae_wo:.1f} ± {sd_wo:.1f} | | | |")
    lines.append(f"| Rate | detector {timings.get('detector_fps', float('nan')):.0f} Hz wall, "
                 f"{timings.get('detector_cpu_fps', float('nan')):.0f} Hz CPU, one core, load "
                 f"{timings.get('load_average_1min', float('nan')):.1f} | 20 Hz | "
                 f"40 Hz | 0.32 Hz |")
    # negatives
    lines += ["", "## Negative scenes", "", "| Scene | frames | accepted detections | stairway models |",
              "| --- | --- | --- | --- |"]
    for n in neg:
        lines.append(f"| {n['scene']} | {n['frames']} | {n['detections']} | {n['models']} |")
    for r in real:
        lines.append(f"| real: {r['frame']} | 1 | {int(r['accepted'])} | - |")
    # timings
    if timings:
        lines += ["", "## Timings (one core, medians)", "",
                  f"Machine: {timings['cores']} cores shared with other work, load average "
                  f"{timings['load_average_1min']:.1f} during the run; wall-clock and process CPU time.", "",
                  f"- detector (Alg. 3.1), 640x480: {timings['detector_ms_median']:.2f} ms/frame wall = "
                  f"{timings['detector_fps']:.0f} frames/s; CPU {timings['detector_cpu_ms_median']:.2f} ms/frame = "
                  f"{timings['detector_cpu_fps']:.0f} frames/s (wall runs: {timings['detector_ms_runs']})",
                  f"- OpenCV Canny + HoughLinesP alone (8-bit depth): {timings['opencv_canny_hough_ms_median']:.2f} ms/frame; "
                  f"detector / that = {timings['detector_ms_median'] / timings['opencv_canny_hough_ms_median']:.2f} "
                  f"(wall, same run)",
                  f"- refit (Alg. 3.2) from {timings['refit_observations']} observations "
                  f"({timings['refit_points']} edge points): {timings['refit_100_obs_ms_median']:.1f} ms wall, "
                  f"{timings['refit_100_obs_cpu_ms_median']:.1f} ms CPU (wall runs: {timings['refit_100_obs_ms_runs']})",
                  f"- refit of a model plus 10 new observations: {timings['refit_model_plus_10_ms_median']:.1f} ms"]
    summary = {"mae": mae, "std": sd, "percent": pct, "mae_width_overlap_cm": mae_wo, "std_width_overlap_cm": sd_wo,
               "goals_met": {k: bool(mae[k] <= goals[k]) for k in PARAMS}}
    return "\n".join(lines) + "\n", summary


# ----------------------------------------------------------------------------- figures
def fig_convergence(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 1, figsize=(7, 2.1 * len(results)), sharex=True)
    labels = {"step_height": "step height", "step_depth": "step depth", "width": "width", "pitch_deg": "pitch"}
    for ax, r in zip(np.atleast_1d(axes), results):
        h = r["runs"]["full"]["history"]
        n = [x["observations"] for x in h]
        for k in PARAMS:
            v = [np.nan if x[k] is None else x[k] / r["truth"][k] for x in h]
            ax.plot(n, v, marker=".", ms=3, label=labels[k])
        ov = r["runs"]["overlap"]["history"]
        ax.plot([x["observations"] for x in ov], [np.nan if x["width"] is None else x["width"] / r["truth"]["width"]
                                                   for x in ov], ls="--", color="gray", label="width (overlap window)")
        ax.axhline(1.0, color="k", lw=0.6)
        ax.axvline(100, color="k", lw=0.4, ls=":")
        ax.set_ylim(0.6, 1.2)
        ax.set_ylabel("est. / truth")
        ax.set_title(r["trial"], fontsize=9, loc="left")
    np.atleast_1d(axes)[0].legend(fontsize=7, ncol=3, loc="lower right")
    np.atleast_1d(axes)[-1].set_xlabel("observations")
    fig.suptitle("Convergence of the normalised model parameters (cf. Fig. 3.6)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _box_corners(box) -> np.ndarray:
    c, s, yaw = box.center, box.size, box.yaw
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]])
    sx, sy, sz = s / 2
    local = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    return local @ R.T + c


def fig_model(fit, trial_name: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7.5, 6))
    ax = fig.add_subplot(111, projection="3d")
    pts = fit.inliers
    if len(fit.steps):
        # colour the edge points by their nearest step edge (rainbow), as Fig. 3.3
        cz = np.array([s.centre[2] for s in fit.steps])
        lab = np.argmin(np.abs(pts[:, 2:3] - cz[None, :]), axis=1)
        ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=lab, cmap="rainbow", s=1, alpha=0.5)
    corners = _box_corners(fit.box)
    for i in range(8):
        for j in range(i + 1, 8):
            if bin(i ^ j).count("1") == 1:
                ax.plot(*zip(corners[i], corners[j]), color="green", lw=1.2)
    for s in fit.steps:
        ax.plot(*fit.steps[0].ends[:0].T, color="red")
        ax.plot(*s.ends.T, color="red", lw=2.5)
    # the plane inside the box (blue)
    n, off = fit.normal, fit.offset
    c = fit.box.center
    yaw = fit.box.yaw
    r = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    t = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    D, W = fit.box.size[0], fit.box.size[1]
    uu, vv = np.meshgrid(np.linspace(-D / 2, D / 2, 2), np.linspace(-W / 2, W / 2, 2))
    P = c[None, None, :] + uu[..., None] * r + vv[..., None] * t
    Z = (off - n[0] * P[..., 0] - n[1] * P[..., 1]) / n[2]
    ax.plot_surface(P[..., 0], P[..., 1], Z, color="blue", alpha=0.25)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    p = fit.parameters
    ax.set_title(f"{trial_name}: model (box green, plane blue, step edges red, edge points rainbow)\n"
                 f"h {100 * p['step_height']:.1f} cm, d {100 * p['step_depth']:.1f} cm, W {100 * p['width']:.1f} cm, "
                 f"pitch {p['pitch_deg']:.1f} deg, {p['num_steps']} steps", fontsize=8)
    lo, hi = corners.min(0), corners.max(0)
    mid, span = (lo + hi) / 2, (hi - lo).max() / 2 + 0.1
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(max(0, mid[2] - span), mid[2] + span)
    ax.view_init(elev=22, azim=-120)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_detection(depth: np.ndarray, T: np.ndarray, path: Path) -> None:
    """Fig. 3.2 analogue: depth, edges, edges without boundary edges, candidate and kept lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cfg = base_config()
    det = detect_stair_edges(depth, K, T, cfg.stairs, cfg.robot.max_pitch_deg, keep_images=True)
    raw_cfg = dataclasses.replace(cfg.stairs, boundary_margin=0)
    raw = detect_stair_edges(depth, K, T, raw_cfg, cfg.robot.max_pitch_deg, keep_images=True).edges
    invalid = depth <= 0
    raw = raw.copy()
    raw[cv2.dilate(invalid.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)] = 255  # show the boundary
    cand = cv2.cvtColor(det.edges // 3, cv2.COLOR_GRAY2RGB)
    for l in det.lines.astype(int):
        cv2.line(cand, tuple(l[:2]), tuple(l[2:]), (255, 0, 0), 2)
    kept = cv2.cvtColor(det.edges // 3, cv2.COLOR_GRAY2RGB)
    for l in det.selected.astype(int):
        cv2.line(kept, tuple(l[:2]), tuple(l[2:]), (255, 0, 0), 2)
    marked = cv2.cvtColor(np.clip(depth / 5 * 255, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2RGB)
    for u, v in det.pixels:
        marked[v, u] = (255, 60, 60)
    x0, y0, x1, y1 = det.box2d
    cv2.rectangle(marked, (x0, y0), (x1, y1), (0, 255, 0), 2)
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.6))
    panels = [(depth, "depth", "viridis"), (raw, "edges (Canny on inverse depth) + invalid", "gray"),
              (det.edges, "edges, boundary edges removed", "gray"),
              (cand, "merged candidate lines (occlusion test passed)", None),
              (kept, "dominant slope, vertically overlapping", None),
              (marked, f"edge points + box ({'accepted' if det.accepted else det.reason}, "
                       f"pitch {det.pitch_deg:.1f} deg)", None)]
    for ax, (img, title, cmap) in zip(axes.ravel(), panels):
        ax.imshow(img, cmap=cmap)
        ax.set_title(title, fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def fig_width(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["trial"] for r in results]
    gt = [100 * r["truth"]["width"] for r in results]
    full = [100 * (r["runs"]["full"]["estimate_100"] or {}).get("width", np.nan) for r in results]
    over = [100 * ((r["runs"]["overlap"]["estimate_100"] or {}).get("width") or np.nan) for r in results]
    seed = json.loads(SEED_TABLES.read_text())["table_3_1_stairway_estimates_cm_deg"]["trials"] if SEED_TABLES.is_file() else {}
    diss = [seed.get(n, {}).get("estimate", [np.nan] * 3)[2] for n in names]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(8, 3.4))
    ax.bar(x - 0.3, gt, 0.2, label="ground truth", color="k")
    ax.bar(x - 0.1, full, 0.2, label="full line extent (this)")
    ax.bar(x + 0.1, over, 0.2, label="overlap window (as the dissertation)")
    ax.bar(x + 0.3, diss, 0.2, label="dissertation, real data", color="gray")
    ax.set_xticks(x, names, fontsize=8)
    ax.set_ylabel("step width (cm)")
    ax.set_ylim(50, 135)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("Width: full line extent vs. the overlap window (§3.3.1)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_hook_cost(n_frames: int, scene: str = "default") -> dict:
    """Per-frame cost of ``StairwayHook`` (what ``aom map`` adds per frame) on 640x480 frames of
    ``aom sim --scene SCENE``, one core, beside OpenCV's Canny + HoughLinesP on the same frames;
    with the stairway models it made and the scene's ground truth."""
    import torch

    from aom_torch.sim.sequence import Simulator
    from aom_torch.stairs.mapping import StairwayHook

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    sim = Simulator(scene, seed=0, width=640, height=480)
    idx = np.linspace(0, len(sim) - 1, min(n_frames, len(sim))).round().astype(int)
    frames = []
    for i in idx:
        f = sim.frame(int(i))
        frames.append(Frame(f.rgb, f.depth, sim.K, f.T_world_cam, f.timestamp, int(i)))
    cfg = Config()
    hook_ms, hook_cpu, cv_ms = [], [], []
    for _ in range(3):
        hook = StairwayHook(Mapper(cfg))
        for f in frames:
            t, c = time.perf_counter(), time.process_time()
            hook(f)
            hook_ms.append((time.perf_counter() - t) * 1e3)
            hook_cpu.append((time.process_time() - c) * 1e3)
            t = time.perf_counter()
            img = cv2.convertScaleAbs(f.depth, alpha=255 / 5.0)
            cv2.HoughLinesP(cv2.Canny(img, 50, 150), 1, np.pi / 180, 30, minLineLength=30, maxLineGap=10)
            cv_ms.append((time.perf_counter() - t) * 1e3)
    out = {"frames": len(frames), "hook_ms_median": float(np.median(hook_ms)), "hook_ms_mean": float(np.mean(hook_ms)),
           "hook_ms_max": float(np.max(hook_ms)), "hook_cpu_ms_median": float(np.median(hook_cpu)),
           "opencv_canny_hough_ms_median": float(np.median(cv_ms)),
           "ratio_hook_to_canny_hough": float(np.median(hook_ms) / np.median(cv_ms)),
           "detections": hook.observer.detections, "rejections": hook.observer.rejections,
           "load_average_1min": os.getloadavg()[0], "scene": scene,
           "truth": [o.obj.meta.get("parameters") for o in sim.world.targets if o.category == "stairway"]}
    hook.mapper.finish()
    out["models"] = [{"observations": o.number_of_observations, "parameters": o.model.parameters,
                      "uncertainty": o.model.uncertainty, "traversable": o.model.traversable}
                     for o in hook.mapper.amap.objects if o.class_name == "stairway" and o.modeled]
    return out


# ----------------------------------------------------------------------------- main
def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames; skip the simulator's negative rooms")
    ap.add_argument("--out", default=str(ROOT / "docs" / "stairs"), help="folder for results and figures")
    ap.add_argument("--trials", nargs="*", help="names of trials to run (default all)")
    ap.add_argument("--sensor", choices=("sim", "simple"), default="sim",
                    help="depth sensor model: the simulator's Kinect model (default) or the simple one")
    ap.add_argument("--hook", type=int, default=0, metavar="N",
                    help="only time StairwayHook per frame on N 640x480 frames of the default scene")
    ap.add_argument("--timings-only", action="store_true",
                    help="only the one-core detector and refit timings (on the first trial's frames)")
    ap.add_argument("--scene", default="default", help="simulator scene of --hook (default: default)")
    ap.add_argument("--tables-only", action="store_true", help="rewrite tables.md from OUT/results.json")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.hook:
        print(json.dumps(run_hook_cost(args.hook, args.scene), indent=1, default=float))
        return 0
    if args.timings_only:  # the first trial's frames (as the full run), then only the timings
        trial = TRIALS[0]
        rng = np.random.default_rng(trial.seed)
        scene, base, yaw, rect, _ = trial_scene(trial, rng)
        true_poses = teleop_path(trial, base, yaw, rect, 200, rng)
        drift = add_pose_drift(true_poses, rng, trans_per_sqrt_m=0.02, yaw_deg_per_sqrt_m=0.5, tilt_deg_per_sqrt_m=0.05)
        depths = [sensor_depth(scene, T, rng, args.sensor) for T in true_poses]
        t = run_timings(depths, drift, repeats=5)
        t["detector_over_canny_hough"] = t["detector_ms_median"] / t["opencv_canny_hough_ms_median"]
        print(json.dumps(t, indent=1))
        return 0
    if args.tables_only:
        saved = json.loads((out / "results.json").read_text())
        text, _ = tables(saved["trials"], saved["negatives"], saved["real"], saved["timings"])
        (out / "tables.md").write_text(text)
        print(text)
        return 0
    n_frames = 110 if args.quick else 200
    results, keeps = [], {}
    for trial in TRIALS:
        if args.trials and trial.name not in args.trials:
            continue
        print(f"trial {trial.name}: rendering {n_frames} frames ...", flush=True)
        res, keep = run_trial(trial, n_frames, args.sensor)
        results.append(res)
        keeps[trial.name] = keep
        e = res["runs"]["full"]["estimate_100"]
        if e:
            t = res["truth"]
            print(f"  {res['scene']}; {res['runs']['full']['detections']} detections, models "
                  f"{res['runs']['full']['models']}; at {e['observations']} obs: "
                  f"h {100 * e['step_height']:.1f} ({100 * t['step_height']:.1f})  d {100 * e['step_depth']:.1f} "
                  f"({100 * t['step_depth']:.1f})  W {100 * e['width']:.1f} ({100 * t['width']:.1f})  "
                  f"pitch {e['pitch_deg']:.2f} ({t['pitch_deg']:.2f}); drift {res['drift_end_m']:.2f} m "
                  f"{res['drift_end_yaw_deg']:.1f} deg", flush=True)
        else:
            print(f"  no estimate: {res['runs']['full']}", flush=True)
    print("negative scenes ...", flush=True)
    neg = run_negatives(60 if args.quick else 100, use_sim=not args.quick, sensor=args.sensor)
    real = run_real(base_config())
    print("timings ...", flush=True)
    first = keeps[results[0]["trial"]]
    timings = run_timings(first[3], first[4], repeats=3 if args.quick else 5)
    print(json.dumps({k: v for k, v in timings.items() if not isinstance(v, list)}, indent=1))
    text, summary = tables(results, neg, real, timings)
    (out / "tables.md").write_text(text)
    (out / "results.json").write_text(json.dumps({"trials": results, "negatives": neg, "real": real,
                                                  "timings": timings, "summary": summary}, indent=1, default=float))
    fig_convergence(results, out / "fig_3_6_convergence.png")
    fig_width(results, out / "fig_width.png")
    name = "Davis Front" if "Davis Front" in keeps else results[0]["trial"]
    mapper, fitter, main, depths, drift, true_poses, _ = keeps[name]
    if main is not None and main.id in fitter.last_fit and fitter.last_fit[main.id].complete:
        fig_model(fitter.last_fit[main.id], name, out / "fig_3_3_model.png")
    i = int(len(depths) * 0.45)
    fig_detection(depths[i], drift[i], out / "fig_3_2_detection.png")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
