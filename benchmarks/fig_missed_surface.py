"""Which observed true surface the mapper's view cleaning loses (Table 2.2 analog, recall of "HCS+Clean").

For objects of a simulated sequence (default: the first chair and the dining table with at least
5 views), the true surface observed by the perfect masks of up to 30 evenly spaced views (as in
``bench_mapping.py``) is split into: covered (within 2 cm) by the cleaned HCS views
(``clean_view_mask``), lost by the cleaning (covered by the raw HCS masks only), and missed by
HCS too. Prints the recall per height band of the object's frame and draws side and top views.

Usage::

    python benchmarks/fig_missed_surface.py --seq SEQ --out docs/mapping/missed_surface.png [--ids 4,3]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seq", required=True, help="a simulated sequence (aom sim)")
    ap.add_argument("--out", required=True, help="png to write")
    ap.add_argument("--ids", help="object ids (default: the first chair and the dining table)")
    ap.add_argument("--tol", type=float, default=0.02)
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.spatial import cKDTree

    from aom_torch.io.ply import read_ply
    from bench_mapping import _views

    seq = Path(args.seq)
    gt, views, _ = _views(seq, ["hcs"])
    objs = {o["id"]: o for o in gt["objects"]}
    ok_ids = [i for i, per in sorted(views.items()) if sum(len(v) > 0 for v in per["gt"]) >= 5]
    if args.ids:
        ids = [int(x) for x in args.ids.split(",")]
    else:
        ids = [next(i for i in ok_ids if objs[i]["class"] == c) for c in ("chair", "diningtable")
               if any(objs[i]["class"] == c for i in ok_ids)]
    fig, axes = plt.subplots(len(ids), 2, figsize=(10, 4.2 * len(ids)), squeeze=False)
    tol = args.tol
    for row, oid in zip(axes, ids):
        per = views[oid]
        if len(per["gt"]) > 30:
            pick = np.linspace(0, len(per["gt"]) - 1, 30).round().astype(int)
            per = {m: [v[i] for i in pick] if len(v) == len(per["gt"]) else v for m, v in per.items()}
        surf, _ = read_ply(seq / "gt" / "objects" / f"{oid}.ply")
        d, _ = cKDTree(np.concatenate(per["gt"])).query(surf, distance_upper_bound=tol)
        obs = surf[np.isfinite(d)]
        cov = {m: np.isfinite(cKDTree(np.concatenate(per[m])).query(obs, distance_upper_bound=tol)[0])
               for m in ("hcs", "hcsclean")}
        nseen = np.zeros(len(obs), int)
        nclean = np.zeros(len(obs), int)
        for g, c in zip(per["gt"], per["hcsclean"]):
            if len(g):
                nseen += np.isfinite(cKDTree(g).query(obs, distance_upper_bound=tol)[0])
            if len(c):
                nclean += np.isfinite(cKDTree(c).query(obs, distance_upper_bound=tol)[0])
        T = np.array(objs[oid]["pose"])
        loc = (obs - T[:3, 3]) @ T[:3, :3]
        ok, lost, neither = cov["hcsclean"], cov["hcs"] & ~cov["hcsclean"], ~cov["hcs"]
        cls = objs[oid]["class"]
        print(f"{cls} #{oid}: {len(obs)} observed surface samples; recall HCS {cov['hcs'].mean():.3f}, "
              f"HCS+Clean {ok.mean():.3f} (lost by the cleaning {lost.mean():.3f})")
        for lo, hi in ((0, 0.03), (0.03, 0.15), (0.15, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 3)):
            b = (loc[:, 2] >= lo) & (loc[:, 2] < hi)
            if b.any():
                print(f"  height {lo:.2f}-{hi:.2f} m: {b.mean():5.1%} of the samples, recall HCS+Clean {ok[b].mean():.3f}, "
                      f"lost {lost[b].mean():.3f}; median views with it in the perfect mask {np.median(nseen[b]):.0f}, "
                      f"in the cleaned mask {np.median(nclean[b]):.0f}")
        for ax, (a, b, lab) in zip(row, ((0, 2, "object x / z (side)"), (0, 1, "object x / y (top)"))):
            for mask, col, name in ((ok, "0.7", "covered by HCS+Clean"), (lost, "tab:red", "lost by the cleaning"),
                                    (neither, "tab:blue", "missed by HCS too")):
                ax.scatter(loc[mask, a], loc[mask, b], s=1, c=col, label=f"{name} ({mask.mean():.0%})", rasterized=True)
            ax.set_aspect("equal")
            ax.set_title(f"{cls} #{oid}: {lab}", fontsize=9)
            ax.legend(fontsize=7, markerscale=6, loc="upper right")
    fig.suptitle(f"{seq.name}: observed true surface of up to 30 views, {100 * tol:.0f} cm tolerance", fontsize=10)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=100)
    print(f"figure: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
