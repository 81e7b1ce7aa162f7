"""Soak: a long simulated sequence through ``aom map``, with RSS, per-frame latency and map size logged.

A base sequence of the default scene is rendered once (cached under ``benchmarks/.cache``) and
played back and forth (ping-pong, so that the camera moves continuously) with increasing
timestamps until ``--frames`` frames: a real TUM folder whose lists point at the base images,
with ``groundtruth.txt`` and ``detections.jsonl`` extended the same way. ``aom map`` runs on it
as a separate process with ``--frame-log``; this script samples the size of ``map.db`` (with its
WAL and point files) while it runs, then prints RSS at frame 1k and at the end, p50/p99 frame
latency in windows at both, and writes a plot and a Markdown table to ``docs/hardening/``.

Usage::

    python benchmarks/bench_soak.py --frames 10000 --width 320 --height 240
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
CACHE = ROOT / "benchmarks" / ".cache"


def base_sequence(scene: str, n: int, w: int, h: int, seed: int) -> Path:
    from aom_torch.sim import generate_sequence

    d = CACHE / f"soak_{scene}_{n}_{w}x{h}_s{seed}"
    if not (d / "rgb.txt").is_file():
        generate_sequence(d, scene=scene, seed=seed, num_frames=n, width=w, height=h, progress=True, overwrite=True)
    return d


def _lines(p: Path) -> list[str]:
    return [ln for ln in p.read_text().splitlines() if ln.strip() and not ln.startswith("#")]


def looped(base: Path, out: Path, frames: int) -> Path:
    """A TUM folder of ``frames`` frames playing ``base`` back and forth."""
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    for sub in ("rgb", "depth"):
        os.symlink(base / sub, out / sub)
    for f in base.iterdir():
        if f.suffix in (".yaml", ".json") and f.name != "groundtruth.json":
            shutil.copy(f, out / f.name)
    rgb = [ln.split() for ln in _lines(base / "rgb.txt")]
    dep = [ln.split() for ln in _lines(base / "depth.txt")]
    gt = [ln.split() for ln in _lines(base / "groundtruth.txt")]
    dets = [json.loads(ln) for ln in _lines(base / "detections.jsonl")]
    t = np.array([float(r[0]) for r in rgb])
    dt = float(np.median(np.diff(t)))
    n = len(rgb)
    order, k = [], 0
    while len(order) < frames:
        seg = list(range(n)) if k % 2 == 0 else list(range(n - 1, -1, -1))
        order += seg[1:] if k else seg
        k += 1
    order = order[:frames]
    t0 = t[0]
    by_t = {}
    for d in dets:
        by_t.setdefault(round(float(d["timestamp"]), 6), []).append(d)
    gt_t = np.array([float(g[0]) for g in gt])
    with open(out / "rgb.txt", "w") as fr, open(out / "depth.txt", "w") as fd, \
            open(out / "groundtruth.txt", "w") as fg, open(out / "detections.jsonl", "w") as fj:
        for j, i in enumerate(order):
            ts = t0 + j * dt
            fr.write(f"{ts:.6f} {rgb[i][1]}\n")
            # depth stamp offset as in the base
            fd.write(f"{ts + float(dep[i][0]) - t[i]:.6f} {dep[i][1]}\n")
            g = gt[int(np.argmin(np.abs(gt_t - t[i])))]
            fg.write(f"{ts + float(g[0]) - t[i]:.6f} {' '.join(g[1:])}\n")
            for d in by_t.get(round(float(t[i]), 6), []):
                fj.write(json.dumps(dict(d, timestamp=round(ts, 6))) + "\n")
    return out


def dir_size(out: Path) -> int:
    total = 0
    for p in [out / "map.db", out / "map.db-wal", out / "map.db-shm"]:
        if p.exists():
            total += p.stat().st_size
    pts = out / "map.points"
    if pts.is_dir():
        total += sum(f.stat().st_size for f in pts.iterdir() if f.is_file())
    return total


def window(rows, lo, hi, key):
    v = np.array([float(r[key]) for r in rows[lo:hi]])
    return v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=10000)
    ap.add_argument("--base-frames", type=int, default=400)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--scene", default="default")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--work", default="/tmp/aom_soak", help="folder for the looped sequence and the map")
    ap.add_argument("--window", type=int, default=0,
                    help="frames per RSS/latency window (default: one back-and-forth of the base sequence, "
                         "2 x --base-frames, so that both windows see the whole path and not two different parts of it)")
    ap.add_argument("--from-log", action="store_true",
                    help="do not run aom map: recompute the figures and the plot from WORK/frames.csv of an earlier run")
    ap.add_argument("--docs", default=str(ROOT / "docs" / "hardening"), help="where the plot and table go")
    ap.add_argument("--map-args", default="", help="extra arguments for aom map")
    args = ap.parse_args(argv)

    work = Path(args.work)
    out = work / "out"
    log = work / "frames.csv"
    sizes: list = []
    se = ""
    if args.from_log:
        if not log.is_file():
            print(f"bench_soak: {log}: no frame log of an earlier run", file=sys.stderr)
            return 2
        wall = float("nan")
    else:
        base = base_sequence(args.scene, args.base_frames, args.width, args.height, args.seed)
        seq = looped(base, work / "seq", args.frames)
        if out.exists():
            shutil.rmtree(out)
        cmd = [sys.executable, "-m", "aom_torch.cli.main", "map", str(seq), "--out", str(out), "--quiet",
               "--frame-log", str(log), *args.map_args.split()]
        print(" ".join(cmd), flush=True)
        t0 = time.time()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while proc.poll() is None:
            time.sleep(2.0)
            sizes.append((time.time() - t0, dir_size(out)))
        so, se = proc.communicate()
        wall = time.time() - t0
        if proc.returncode != 0:
            print(se[-3000:])
            return 1
    rows = list(csv.DictReader(open(log)))
    n = len(rows)
    w = min(args.window or 2 * args.base_frames, n // 2)
    k1 = min(1000, n) - w // 2
    res = {"frames": n, "wall_s": None if wall != wall else round(wall, 1), "base_frames": args.base_frames,
           "size": f"{args.width}x{args.height}", "scene": args.scene}
    for name, lo in (("1k", max(k1, 0)), ("end", n - w)):
        lat = window(rows, lo, lo + w, "latency_ms")
        rss = window(rows, lo, lo + w, "rss_mb")
        res[name] = {"frames": f"{lo}-{lo + w}", "rss_mb": round(float(np.median(rss)), 1),
                     "p50_ms": round(float(np.percentile(lat, 50)), 1),
                     "p99_ms": round(float(np.percentile(lat, 99)), 1),
                     "objects": int(rows[lo + w - 1]["objects"]), "model_points": int(rows[lo + w - 1]["model_points"])}
    res["rss_change_pct"] = round(100 * (res["end"]["rss_mb"] / res["1k"]["rss_mb"] - 1), 2)
    res["window"] = w
    res["map_bytes_end"] = dir_size(out) if out.exists() else None
    res["peak_rss_mb"] = round(max(float(r["rss_mb"]) for r in rows), 1)
    print(json.dumps(res, indent=1))
    print(se.strip().splitlines()[-1] if se.strip() else "")
    docs = Path(args.docs)
    docs.mkdir(parents=True, exist_ok=True)
    (docs / "soak.json").write_text(json.dumps(res, indent=1) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    idx = np.arange(n)
    lat = np.array([float(r["latency_ms"]) for r in rows])
    rss = np.array([float(r["rss_mb"]) for r in rows])
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=False)
    ax[0].plot(idx, rss, lw=1)
    ax[0].set_ylabel("RSS (MB)")
    ax[0].set_title(f"aom map soak: {n} frames {args.width}x{args.height}, {args.scene} scene played back and forth")
    k = max(n // 200, 1)
    med = [np.median(lat[i:i + k * 5]) for i in range(0, n, k)]
    p99 = [np.percentile(lat[i:i + k * 5], 99) for i in range(0, n, k)]
    ax[1].plot(idx, lat, ".", ms=1, alpha=0.3, label="frame")
    ax[1].plot(np.arange(0, n, k), med, label="median")
    ax[1].plot(np.arange(0, n, k), p99, label="p99")
    ax[1].set_ylabel("latency (ms)")
    ax[1].set_ylim(0, np.percentile(lat, 99.9) * 1.2)
    ax[1].legend(loc="upper right")
    ax[1].set_xlabel("frame")
    if sizes:
        ts, bs = zip(*sizes)
        ax[2].plot(ts, np.array(bs) / 2 ** 20)
    ax[2].set_xlabel("wall time (s)")
    ax[2].set_ylabel("map.db + points (MB)")
    fig.tight_layout()
    fig.savefig(docs / "soak.png", dpi=110)
    print(f"wrote {docs / 'soak.png'}, {docs / 'soak.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
