"""Per-view depth smoothing (``mapping.view_depth_smoothing``): how close a view's points lie to the
object's true surface, with and without it, and what it does to real sensor frames.

Prints
  * for a simulated sequence (ground-truth masks, every ``--step``-th frame, objects with at least
    200 mask pixels): per class the fraction of the lifted points within 1 cm / 2 cm of the
    ground-truth surface (``gt/objects/<id>.ply``), from the raw depth and from the smoothed depth
    for each (radius, rel) setting;
  * for the real frames of ``../shared/data/real/single`` (NYU Depth v2, SUN RGB-D): the RMS
    residual of the dominant plane's RANSAC inliers (5 cm) over the whole valid image, raw and smoothed.

Usage: ``python benchmarks/bench_depth_smoothing.py --seq SEQ [--step 10]`` (SEQ: an ``aom sim`` folder).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SETTINGS = (None, (1, 0.03), (2, 0.01), (2, 0.03), (2, 0.05), (3, 0.03))


def simulated(seq_dir: Path, step: int) -> None:
    from scipy.spatial import cKDTree

    from aom_torch.core.geometry import backproject, transform_points
    from aom_torch.io.images import read_depth_raw
    from aom_torch.io.ply import read_ply
    from aom_torch.io.tum import TumSequence
    from aom_torch.reconstruction.depth_smoothing import smooth_view_depth

    seq = TumSequence(seq_dir)
    gt = json.loads((seq_dir / "groundtruth.json").read_text())
    trees = {o["id"]: (o["class"], cKDTree(read_ply(seq_dir / o["points"])[0]))
             for o in gt["objects"] if o["class"] != "stairway"}
    mask_files = {round(float(fr["timestamp"]), 6): fr["mask"] for fr in gt["frames"]}   # instance labels, id + 1
    res: dict = {s: {} for s in SETTINGS}
    for i in range(0, len(seq), step):
        f = seq[i]
        lab = read_depth_raw(seq_dir / mask_files[round(f.timestamp, 6)]).astype(np.int64) - 1
        for oid, (cls, tree) in trees.items():
            m = (lab == oid) & (f.depth > 0)
            if m.sum() < 200:
                continue
            for s in SETTINGS:
                d = f.depth if s is None else smooth_view_depth(f.depth, m, *s)
                dist = tree.query(transform_points(f.T_world_cam, backproject(d, f.intrinsics.K, m)[0]))[0]
                r = res[s].setdefault(cls, [0, 0, 0])
                r[0] += len(dist)
                r[1] += int((dist <= 0.01).sum())
                r[2] += int((dist <= 0.02).sum())
    print(f"{seq_dir}: lifted points within 1 cm / 2 cm of the true surface (ground-truth masks, every {step}th frame)")
    for s, per in res.items():
        name = "raw depth" if s is None else f"radius {s[0]}, rel {s[1]:g}"
        print(f"  {name:20s}" + "  ".join(f"{c} {100 * r[1] / r[0]:.1f}/{100 * r[2] / r[0]:.1f}%" for c, r in sorted(per.items())))


def real() -> None:
    import open3d as o3d

    from aom_torch.core.geometry import backproject
    from aom_torch.io.depth_codecs import load_nyu_frame, load_sun_frame
    from aom_torch.reconstruction.depth_smoothing import smooth_view_depth

    base = ROOT.parent / "shared" / "data" / "real" / "single"
    if not base.is_dir():
        print(f"no real frames at {base}")
        return
    print("real frames: dominant plane (RANSAC, 5 cm), RMS residual of its inliers")
    for name, fr in (("NYU", load_nyu_frame(base / "NYU_color.ppm", base / "NYU_depth.pgm")),
                     ("SUN", load_sun_frame(base / "SUN_color.jpg", base / "SUN_depth.png"))):
        m = fr.depth > 0
        for label, d in (("raw", fr.depth), ("radius 2, rel 0.03", smooth_view_depth(fr.depth, m, 2, 0.03))):
            p, _ = backproject(d, fr.intrinsics.K, m)
            o3d.utility.random.seed(0)
            plane, idx = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)).segment_plane(0.05, 3, 2000)
            n = np.asarray(plane[:3])
            res = (p[idx] @ n + plane[3]) / np.linalg.norm(n)
            print(f"  {name} {label:20s} inliers {len(idx)} of {len(p)}, RMS {1000 * np.sqrt(np.mean(res ** 2)):.1f} mm, "
                  f"within 1 cm {100 * np.mean(np.abs(res) < 0.01):.1f}%")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seq", type=Path, help="an aom sim sequence with gt/masks and gt/objects")
    ap.add_argument("--step", type=int, default=10)
    args = ap.parse_args(argv)
    if args.seq:
        simulated(args.seq, args.step)
    real()
    return 0


if __name__ == "__main__":
    sys.exit(main())
