"""Mean-method outlier removal against Open3D: same inliers? how fast?

For each cloud and size, runs ``open3d ... remove_statistical_outlier(k, s)`` and
``aom_torch.reconstruction.statistical_outlier_removal(points, k, s, backend="torch")`` (the
tensor k-NN: the form that runs on CUDA and exports to ONNX) interleaved, ``--repeats`` times each
(after one warm-up), and reports the median times, their ratio (ours / Open3D) and the agreement
of the inlier sets; with numba installed also the CPU path of the refits,
``remove_statistical_outliers(..., backend="grid")`` on float64 points (the compiled grid k-NN,
column ``grid``; ``statistical_outlier_removal``'s default ``backend="auto"`` runs it for CPU
tensors). Clouds:

* ``object``: an assembled multi-view object cloud as in Fig. 2.4 — a 30 cm sphere's surface
  with 2 mm noise, 95% of the points, and 5% sparse background points in a 2 m cube;
* ``uniform``: points uniform in a 2 m cube (a volume, the k-NN's worst case).

Usage::

    python benchmarks/bench_reconstruction.py                       # 10k and 100k, k=30, s=1
    python benchmarks/bench_reconstruction.py --sizes 100000 --repeats 9 --threads 1
    python benchmarks/bench_reconstruction.py --json out.json --device cuda

Timings on a shared machine are noisy: the medians of interleaved runs keep the ratio fair;
``--threads`` sets torch's intra-op threads (Open3D uses its own pool).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np


def make_cloud(kind: str, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "uniform":
        return rng.uniform(-1, 1, size=(n, 3))
    if kind == "object":
        m = int(n * 0.95)
        u = rng.normal(size=(m, 3))
        u = 0.3 * u / np.linalg.norm(u, axis=1, keepdims=True) + rng.normal(scale=0.002, size=(m, 3))
        return np.concatenate([u, rng.uniform(-1, 1, size=(n - m, 3))])
    raise SystemExit(f"unknown cloud {kind!r}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="10000,100000", help="comma-separated point counts")
    ap.add_argument("--clouds", default="object,uniform", help="comma-separated: object, uniform")
    ap.add_argument("--k", type=int, default=30, help="nb_neighbors")
    ap.add_argument("--std", type=float, default=1.0, help="std_ratio")
    ap.add_argument("--repeats", type=int, default=7, help="timed runs of each (median reported)")
    ap.add_argument("--threads", type=int, default=0, help="torch intra-op threads (0: leave as is)")
    ap.add_argument("--dtype", choices=["float32", "float64"], default="float32",
                    help="dtype of our input (Open3D always computes in float64 on the same values)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args(argv)

    try:
        import open3d as o3d
    except ImportError:  # pragma: no cover
        raise SystemExit("this benchmark needs open3d (pip install open3d)")
    import torch

    from aom_torch.reconstruction import knn_grid
    from aom_torch.reconstruction.outliers import statistical_outlier_removal
    from aom_torch.reconstruction.outliers_numpy import remove_statistical_outliers

    with_grid = knn_grid.AVAILABLE and args.device == "cpu"

    if args.threads:
        torch.set_num_threads(args.threads)
    dtype = getattr(torch, args.dtype)
    statistical_outlier_removal(torch.rand(5000, 3, device=args.device), args.k, args.std)  # warm-up
    rows = []
    for kind in args.clouds.split(","):
        for n in (int(s) for s in args.sizes.split(",")):
            pts = make_cloud(kind, n)
            t = torch.from_numpy(pts).to(dtype)
            same = t.double().numpy()  # Open3D sees exactly our (possibly float32-rounded) values
            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(same))
            t = t.to(args.device)

            def ours():
                r = statistical_outlier_removal(t, args.k, args.std, backend="torch")
                if t.is_cuda:
                    torch.cuda.synchronize()
                return r

            def grid():
                return remove_statistical_outliers(same, args.k, args.std, backend="grid")

            ref = np.asarray(pc.remove_statistical_outlier(args.k, args.std)[1])
            got = ours().cpu().numpy()
            got_grid = grid() if with_grid else None
            t_o3d, t_ours, t_grid = [], [], []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                pc.remove_statistical_outlier(args.k, args.std)
                t_o3d.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                ours()
                t_ours.append(time.perf_counter() - t0)
                if with_grid:
                    t0 = time.perf_counter()
                    grid()
                    t_grid.append(time.perf_counter() - t0)
            mo, mu = statistics.median(t_o3d), statistics.median(t_ours)
            row = {"cloud": kind, "n": n, "k": args.k, "std_ratio": args.std, "open3d_s": mo, "ours_s": mu,
                   "ratio": mu / mo, "open3d_inliers": int(len(ref)), "ours_inliers": int(len(got)),
                   "symmetric_difference": int(len(np.setxor1d(ref, got))), "identical": bool(np.array_equal(ref, got))}
            line = ""
            if with_grid:
                mg = statistics.median(t_grid)
                row.update(grid_s=mg, grid_ratio=mg / mo, grid_identical=bool(np.array_equal(ref, got_grid)))
                line = f"  grid {mg:7.3f} s  ratio {mg / mo:5.2f}  identical={row['grid_identical']}"
            rows.append(row)
            print(f"{kind:8s} n={n:>7d}  open3d {mo:7.3f} s  ours {mu:7.3f} s  ratio {mu / mo:5.2f}  "
                  f"inliers {len(ref)} / {len(got)}  identical={row['identical']}{line}", flush=True)
    info = {"torch": torch.__version__, "open3d": o3d.__version__, "threads": torch.get_num_threads(),
            "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
            "dtype": args.dtype, "device": args.device, "repeats": args.repeats,
            "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None}
    print(json.dumps(info))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"info": info, "results": rows}, fh, indent=1)
    return 0 if all(r["identical"] and r.get("grid_identical", True) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
