"""Poses from RGB-D alone: Open3D RGB-D odometry on simulated sequences, and the maps built from it.

For simulated sequences of different scenes (office, kitchen, dining room at 15 frames/s, and the
default lounge tour at 5 frames/s as a stress case):

1. the trajectory of :class:`~aom_torch.io.odometry.RgbdOdometry` (keyframe-to-frame, hybrid
   term) against the simulator's ground truth: ATE = RMSE of the positions after rigid
   alignment (TUM ``evaluate_ate``), its maximum, the end-point drift when the odometry is
   anchored at the first ground-truth pose (as % of the path length), failed frames;
2. the map of the sequence built twice with the same detections and settings -- from the
   ground-truth poses and from the odometry poses (anchored at the first ground-truth pose so
   both maps are in the same world) -- and their objects' centres compared: odometry-map
   objects matched to ground-truth-pose-map objects by class and nearest centre (greedy,
   within 1 m); and both maps against the simulator's ground-truth objects (nearest object
   of the class, as ``aom demo`` reports).

Maps use HCS segmentation without attributes and without stairways (the comparison is about
poses), ``general.threads: 1``.

Usage::

    python benchmarks/bench_odometry.py                           # 320x240, the scenes' frame counts
    python benchmarks/bench_odometry.py --frames 60 --no-maps     # ATE only, quicker
    python benchmarks/bench_odometry.py --no-maps --frame-to-frame  # keyframes vs plain frame-to-frame
    python benchmarks/bench_odometry.py --root /tmp/odo_seqs --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: (scene, seed): three rooms at 15 frames/s, and the default lounge tour at 5 frames/s (``aom demo``'s
#: keyframe rate: turns of up to ~40 degrees between frames, past what dense odometry converges from).
SEQUENCES = (("office", 1), ("kitchen", 2), ("diningroom", 3), ("default", 0))


def _sequence(root: Path, scene: str, seed: int, frames, width: int, height: int) -> Path:
    from aom_torch.sim import generate_sequence

    name = f"{scene}_s{seed}_{width}x{height}_{frames or 'all'}"
    path = root / name
    if not (path / "groundtruth.txt").is_file():
        generate_sequence(path, scene=scene, seed=seed, num_frames=frames, width=width, height=height,
                          progress=False, workers=1, overwrite=True)
    return path


def _gt_poses(seq) -> np.ndarray:
    from aom_torch.core.geometry import pose_from_tum

    return np.array([pose_from_tum(seq.frame_info(i).pose) for i in range(len(seq))])


def _trajectory(seq, gt: np.ndarray, config=None) -> dict:
    from aom_torch.io.odometry import OdometryPoses, absolute_trajectory_error

    t0 = time.perf_counter()
    src = OdometryPoses(seq, config)
    for _ in src:
        pass
    seconds = time.perf_counter() - t0
    est = np.array(src.poses)
    ate = absolute_trajectory_error(est, gt)
    anchored = gt[0] @ est
    path = float(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1).sum())
    drift = float(np.linalg.norm(anchored[-1, :3, 3] - gt[-1, :3, 3]))
    return {"frames": len(est), "failures": int(src.failures), "path_m": round(path, 3),
            "ate_rmse_m": round(ate.rmse, 4), "ate_max_m": round(ate.max, 4),
            "end_drift_m": round(drift, 4), "end_drift_pct": round(100 * drift / max(path, 1e-9), 2),
            "seconds_per_frame_loaded_machine": round(seconds / len(est), 3)}


def _build(seq, frames, cfg, seq_dir: Path):
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.mapping.pipeline import build_map, make_segmenter

    k = seq[0].intrinsics
    index = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, k.width, k.height)
    mapper, _ = build_map(frames, lambda f: index.for_timestamp(f.timestamp), make_segmenter("hcs", cfg), cfg,
                          progress=False, total=len(seq), stairs=False)
    return [o for o in mapper.amap.objects if o.modeled and o.current_box() is not None]


def _centres(objs) -> list[tuple[str, np.ndarray]]:
    return [(o.class_name, np.asarray(o.current_box().center, dtype=float)) for o in objs]


def match_by_class_nearest(a, b, gate: float = 1.0) -> list[tuple[int, int, float]]:
    """Greedy one-to-one matching of ``(class, centre)`` lists: nearest same-class pairs first, within ``gate`` m."""
    pairs = sorted((float(np.linalg.norm(ca - cb)), i, j) for i, (na, ca) in enumerate(a)
                   for j, (nb, cb) in enumerate(b) if na == nb)
    used_a, used_b, out = set(), set(), []
    for d, i, j in pairs:
        if d <= gate and i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            out.append((i, j, d))
    return out


def _vs_truth(objs, gt_doc) -> list[float]:
    """Per ground-truth object seen in the map: the centre error of the nearest modeled object of its class."""
    errs = []
    for g in gt_doc["objects"]:
        c = np.asarray(g["box"]["center"], dtype=float)
        d = [float(np.linalg.norm(o.current_box().center - c)) for o in objs if o.class_name == g["class"]]
        if d and min(d) < 1.0:
            errs.append(min(d))
    return errs


def _maps(seq, seq_dir: Path, gt: np.ndarray) -> dict:
    from aom_torch.config import load_config
    from aom_torch.io.odometry import OdometryPoses

    cfg = load_config(None)
    cfg.general.threads = 1
    gt_objs = _build(seq, seq, cfg, seq_dir)
    odo_objs = _build(seq, OdometryPoses(seq, initial_pose=gt[0]), cfg, seq_dir)
    m = match_by_class_nearest(_centres(odo_objs), _centres(gt_objs))
    d = np.array([x[2] for x in m]) if m else np.zeros(0)
    doc = json.loads((seq_dir / "groundtruth.json").read_text())
    e_gt, e_odo = _vs_truth(gt_objs, doc), _vs_truth(odo_objs, doc)

    def stats(v):
        return {"n": len(v), "median_m": round(float(np.median(v)), 4) if len(v) else None,
                "max_m": round(float(np.max(v)), 4) if len(v) else None}

    return {"objects_gt_poses": len(gt_objs), "objects_odometry": len(odo_objs), "matched": len(m),
            "odometry_vs_gt_pose_map": stats(d), "gt_pose_map_vs_truth": stats(e_gt),
            "odometry_map_vs_truth": stats(e_odo)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--frames", type=int, default=None, help="frames per sequence (default: the scene's)")
    ap.add_argument("--root", type=Path, default=None, help="folder for the simulated sequences (kept; default a temp dir)")
    ap.add_argument("--scenes", nargs="+", metavar="SCENE", default=None,
                    help=f"only these of {', '.join(s for s, _ in SEQUENCES)}")
    ap.add_argument("--no-maps", action="store_true", help="trajectories only")
    ap.add_argument("--frame-to-frame", action="store_true",
                    help="also track every frame against the previous one (no keyframes), for comparison")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args(argv)

    import torch

    from aom_torch.io.tum import TumSequence

    torch.set_num_threads(1)
    tmp = None
    root = args.root
    if root is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench_odometry_")
        root = Path(tmp.name)
    root.mkdir(parents=True, exist_ok=True)
    results = {}
    for scene, seed in SEQUENCES:
        if args.scenes and scene not in args.scenes:
            continue
        seq_dir = _sequence(root, scene, seed, args.frames, args.width, args.height)
        seq = TumSequence(seq_dir)
        gt = _gt_poses(seq)
        r = {"scene": scene, "seed": seed, **_trajectory(seq, gt)}
        if args.frame_to_frame:
            from aom_torch.io.odometry import OdometryConfig

            f2f = _trajectory(seq, gt, OdometryConfig(keyframe_translation=1e-9, keyframe_rotation_deg=1e-9))
            r["frame_to_frame"] = {k: f2f[k] for k in ("failures", "ate_rmse_m", "ate_max_m", "end_drift_pct")}
        if not args.no_maps:
            r["maps"] = _maps(seq, seq_dir, gt)
        results[f"{scene}/{seed}"] = r
        print(json.dumps(r), flush=True)

    print(f"\n{'sequence':<14}{'frames':>7}{'fail':>5}{'path m':>8}{'ATE cm':>8}{'max cm':>8}{'drift %':>8}"
          + ("" if args.no_maps else f"{'objs gt/odo':>12}{'odo-gt cm':>10}{'truth gt cm':>12}{'truth odo cm':>13}"))
    for name, r in results.items():
        line = (f"{name:<14}{r['frames']:>7}{r['failures']:>5}{r['path_m']:>8.2f}{100 * r['ate_rmse_m']:>8.2f}"
                f"{100 * r['ate_max_m']:>8.2f}{r['end_drift_pct']:>8.2f}")
        if "maps" in r:
            m = r["maps"]

            def cm(s):
                return "-" if s["median_m"] is None else f"{100 * s['median_m']:.1f}"

            line += (f"{m['objects_gt_poses']:>6}/{m['objects_odometry']:<5}{cm(m['odometry_vs_gt_pose_map']):>10}"
                     f"{cm(m['gt_pose_map_vs_truth']):>12}{cm(m['odometry_map_vs_truth']):>13}")
        print(line)
    for name, r in results.items():
        if "frame_to_frame" in r:
            f = r["frame_to_frame"]
            print(f"{name:<14} frame-to-frame: fail {f['failures']}, ATE {100 * f['ate_rmse_m']:.2f} cm, "
                  f"max {100 * f['ate_max_m']:.2f} cm, drift {f['end_drift_pct']:.2f} %")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
