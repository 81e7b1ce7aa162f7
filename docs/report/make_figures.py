"""Rebuild the pictures of docs/report/ from a finished demo map.

    .venv/bin/aom demo --out demo_out                  # or any aom map / aom demo output folder
    .venv/bin/python docs/report/make_figures.py demo_out [--seq SEQ] [--out docs/report]

Writes: report.html (the page of ``aom report``), report_occupancy.pgm/.yaml (ROS map_server),
screenshot_top.png (1280x2000) and screenshot_full.png (1280x9000) (headless Chromium),
fig_5_6_top_down.png, fig_4_2_oad_<class>_<id>.png, fig_5_9_convergence_<class>_<id>.png and
fig_3_3_stairway_<id>.png, and figures.json (what was drawn and the OAD reconstruction check).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np


def occupancy_vs_ground_truth(seq_dir: Path, pixel_stride: int, tol: float = 0.1) -> dict:
    """Per grid mode: occupied cells, the fraction of them within ``tol`` of a wall or of a ground-truth
    object's / clutter item's footprint, and known cells farther than ``tol`` outside the walls."""
    from aom_torch.viz.occupancy import OccupancyConfig, occupancy_from_sequence

    gt = json.loads((seq_dir / "groundtruth.json").read_text())
    W, L, _ = gt["room"]["size"]                  # the simulator's room spans [0, W] x [0, L]
    out = {}
    for mode in ("scan", "rays"):
        g = occupancy_from_sequence(seq_dir, OccupancyConfig(pixel_stride=pixel_stride, mode=mode))
        tri = g.trinary()
        X, Y = g.cell_centers()
        ok = np.minimum.reduce([np.abs(X), np.abs(Y), np.abs(X - W), np.abs(Y - L)]) < tol
        for o in gt["objects"] + gt["clutter"]:
            c, sz = np.asarray(o["box"]["center"]), np.asarray(o["box"]["size"])
            yaw = float(o["box"].get("yaw", 0.0)) if o["class"] == "stairway" else 0.0
            hx = abs(np.cos(yaw)) * sz[0] / 2 + abs(np.sin(yaw)) * sz[1] / 2
            hy = abs(np.sin(yaw)) * sz[0] / 2 + abs(np.cos(yaw)) * sz[1] / 2
            ok |= (np.abs(X - c[0]) < hx + tol) & (np.abs(Y - c[1]) < hy + tol)
        occ = tri == 100
        outside = (X < -tol) | (Y < -tol) | (X > W + tol) | (Y > L + tol)
        out[mode] = {"occupied": int(occ.sum()), "free": int((tri == 0).sum()),
                     "occupied_on_wall_or_object": float(ok[occ].mean()),
                     "occupied_outside_walls": int((occ & outside).sum()),
                     "free_outside_walls": int(((tri == 0) & outside).sum())}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("map_dir")
    ap.add_argument("--seq", default=None)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent))
    ap.add_argument("--occupancy-only", action="store_true",
                    help="only compare the occupancy grid with the simulator's ground truth")
    args = ap.parse_args(argv)
    if args.occupancy_only:
        from aom_torch.io.tum import TumSequence
        from aom_torch.viz.report import find_sequence

        seq_dir = find_sequence(Path(args.map_dir), args.seq)
        w0 = TumSequence(seq_dir)[0].intrinsics.width
        print(json.dumps(occupancy_vs_ground_truth(seq_dir, max(1, round(w0 / 160))), indent=1))
        return 0
    import torch

    torch.set_num_threads(1)      # a shared machine

    from aom_torch.config import load_config
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.store import MapStore
    from aom_torch.viz import plots
    from aom_torch.viz.occupancy import OccupancyConfig, grid_summary, occupancy_from_sequence
    from aom_torch.viz.report import find_sequence, write_report

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    d = Path(args.map_dir)
    res = write_report(d, out / "report.html", args.seq, progress=True)
    cfg = load_config(d / "config.yaml")
    seq_dir = find_sequence(d, args.seq)
    with MapStore(d / "map.db", readonly=True) as store:
        amap = store.load_map()
    w0 = TumSequence(seq_dir)[0].intrinsics.width
    grid = occupancy_from_sequence(seq_dir, OccupancyConfig(up_axis=cfg.general.up_axis,
                                                            floor_height=cfg.general.floor_height,
                                                            pixel_stride=max(1, round(w0 / 160))))
    (out / "fig_5_6_top_down.png").write_bytes(plots.figure_png(plots.plot_top_down(amap, grid), dpi=110))
    info = {"map": str(d), "sequence": str(seq_dir), "grid": grid_summary(grid), "objects": [],
            "oad_check_max_abs": res.oad_check}
    names = tuple(amap.attribute_names)
    done_classes = set()
    for o in amap.objects:
        rec = {"id": o.id, "class": o.class_name, "observations": o.number_of_observations}
        if o.parametric:
            (out / f"fig_3_3_stairway_{o.id}.png").write_bytes(plots.figure_png(plots.plot_stairway(o)))
            rec["parameters"] = o.model.parameters
        elif o.model.oad is not None and o.class_name not in done_classes:
            done_classes.add(o.class_name)
            (out / f"fig_4_2_oad_{o.class_name}_{o.id}.png").write_bytes(plots.figure_png(plots.plot_oad(
                names, o.model.oad.values, f"OAD of {o.class_name} #{o.id}", o.model.oad.count)))
            h = res.convergence[o.id]          # the report's reconstruction (see aom_torch.viz.report)
            (out / f"fig_5_9_convergence_{o.class_name}_{o.id}.png").write_bytes(plots.figure_png(
                plots.plot_convergence(names, h, f"Convergence of {o.class_name} #{o.id}",
                                       refit_every=cfg.mapping.modeling_period)))
            rec["oad_reconstruction_max_abs"] = float(np.abs(h[-1] - o.model.oad.values).max())
        info["objects"].append(rec)
    if (seq_dir / "groundtruth.json").is_file():
        info["occupancy_vs_ground_truth"] = occupancy_vs_ground_truth(seq_dir, max(1, round(w0 / 160)))
    chromium = shutil.which("chromium")
    if chromium:
        for name, size in (("screenshot_top.png", "1280,2000"), ("screenshot_full.png", "1280,12000")):
            subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                            f"--screenshot={out / name}", f"--window-size={size}",
                            (out / "report.html").resolve().as_uri()], check=True, capture_output=True, timeout=180)
    else:
        print("chromium not found: no screenshots", file=sys.stderr)
    (out / "figures.json").write_text(json.dumps(info, indent=1, default=float))
    print(json.dumps(info, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
