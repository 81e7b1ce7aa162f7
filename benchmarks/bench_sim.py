"""Benchmark of the synthetic scene generator (aom_torch.sim).

Measures, for a named scene at a given image size:

1. setup: building the world (furnishing, textures, baked lighting) and planning the camera path;
2. per-frame time of in-memory rendering (``Simulator.frame``: ray casting, shading, Kinect
   depth model, colour sensor, ground truth) - median over ``--runs`` runs of ``--sample`` frames,
   single-threaded;
3. total wall time of writing a ``--frames`` sequence to disk with ``generate_sequence`` (setup,
   rendering with ``--workers`` threads, PNG encoding, ground truth, object point clouds).

The target (issue): 300 frames at 640x480 in under 60 s on a 2-core machine.

Usage::

    python benchmarks/bench_sim.py                      # default scene, 640x480, 300 frames
    python benchmarks/bench_sim.py --frames 100 --runs 5 --scene office
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--frames", type=int, default=300, help="frames of the sequence written to disk")
    ap.add_argument("--sample", type=int, default=20, help="frames per in-memory timing run")
    ap.add_argument("--runs", type=int, default=3, help="in-memory timing runs (the median is reported)")
    ap.add_argument("--workers", type=int, default=2, help="render threads when writing")
    ap.add_argument("--skip-write", action="store_true", help="only the in-memory timing")
    args = ap.parse_args(argv)

    from aom_torch.sim import Simulator, generate_sequence

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"aom_torch.sim benchmark: scene={args.scene} seed={args.seed} {args.width}x{args.height}, "
          f"{os.cpu_count()} CPUs, load average {load:.2f}")
    t0 = time.perf_counter()
    sim = Simulator(args.scene, seed=args.seed, width=args.width, height=args.height, num_frames=args.frames)
    setup = time.perf_counter() - t0
    print(f"setup (world, bake, path): {setup:.2f} s; {len(sim.world.triangles)} triangles, "
          f"{len(sim.world.objects)} objects, {len(sim.world.lights)} lights")
    sim.frame(0)
    per_run, per_cpu = [], []
    n = min(args.sample, len(sim))
    for r in range(args.runs):
        start = (r * n) % max(1, len(sim) - n + 1)
        t, c = time.perf_counter(), time.process_time()
        for i in range(start, start + n):
            sim.frame(i)
        per_run.append((time.perf_counter() - t) / n)
        per_cpu.append((time.process_time() - c) / n)
    med = statistics.median(per_run)
    cpu = statistics.median(per_cpu)
    print(f"per-frame render (in memory, 1 process): median {med * 1000:.1f} ms wall over {args.runs} runs of {n} "
          f"frames (runs: {', '.join(f'{x * 1000:.1f}' for x in per_run)} ms); CPU time {cpu * 1000:.1f} ms/frame; "
          f"{args.frames} frames would take {med * args.frames:.1f} s in one process")
    if args.skip_write:
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        ru0, ch0 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        out = generate_sequence(Path(tmp) / "seq", scene=args.scene, seed=args.seed, num_frames=args.frames,
                                width=args.width, height=args.height, progress=False, workers=args.workers)
        total = time.perf_counter() - t
        ru1, ch1 = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file()) / 1e6
    cpu_total = sum(b.ru_utime + b.ru_stime - a.ru_utime - a.ru_stime for a, b in ((ru0, ru1), (ch0, ch1)))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    verdict = "OK" if total < 60.0 else "SLOW"
    print(f"total for {args.frames} frames written to disk ({args.workers} workers, incl. setup): {total:.1f} s wall "
          f"= {total / args.frames * 1000:.1f} ms/frame, {size:.0f} MB  [{verdict}: target < 60 s for 300 frames]")
    print(f"CPU time of that run (all processes): {cpu_total:.1f} s; on an otherwise idle machine with "
          f"{args.workers} cores: about {cpu_total / max(1, min(args.workers, os.cpu_count() or 1)):.1f} s "
          f"(load average now {load:.2f}; other processes slow every wall-clock figure down)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
