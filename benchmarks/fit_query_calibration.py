"""Fit the per-attribute OAD calibration of ``aom query --calibration`` on simulated maps.

For each scene ``name:seed`` the sequence is simulated (320x240, ``--frames``) and mapped with
``aom map`` exactly as ``benchmarks/bench_query.py`` does (its :func:`build_pair`, cached in
``--work``); map objects are associated with ground-truth targets as there (nearest target of
the object's class, centre within ``--gate`` m; stairways are left out). Every associated object
gives, per attribute, a pair (OAD value, 0/1 ground truth). Per attribute,
:func:`aom_torch.apps.query_calibration.fit_platt` fits ``sigmoid(alpha logit q + beta)`` with a
Gaussian prior centred on the identity; the prior precision is chosen from ``--priors`` by
leave-one-map-out log loss over all attributes (the identity's log loss is printed beside it).

The scenes must differ from those ``bench_query.py`` evaluates (the demo, default seed 0, and
diningroom:1, kitchen:3, office:2): the script refuses those.

Usage::

    python benchmarks/fit_query_calibration.py --scenes diningroom:11,office:12,... \\
        --out aom_torch/apps/query_calibration_sim.yaml
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_query import build_pair, load_pair  # noqa: E402

from aom_torch.apps.query_calibration import Calibration, _logit, _sigmoid, fit_platt  # noqa: E402

EVALUATED = {("default", 0), ("diningroom", 1), ("kitchen", 3), ("office", 2)}


def samples(pairs, gate):
    """Per map: (names, Q [objects x attributes], Y [objects x attributes])."""
    out = []
    for mp, gp in pairs:
        amap, targets, assoc = load_pair(mp, gp, gate)
        by_id = {t.gt_id: t for t in targets}
        names = list(amap.attribute_names)
        qs, ys = [], []
        for o in amap.objects:
            if o.id not in assoc or o.model.oad is None or o.model.oad.count == 0 or o.class_name == "stairway":
                continue
            vals = o.model.oad.as_dict()
            t = by_id[assoc[o.id]]
            qs.append([float(vals[n]) for n in names])
            ys.append([float(bool(t.attrs.get(n, 0))) for n in names])
        out.append((names, np.array(qs).reshape(-1, len(names)), np.array(ys).reshape(-1, len(names))))
    return out


def logloss(p, y):
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", required=True, help="name:seed,... to simulate and map (not the evaluated ones)")
    ap.add_argument("--work", default="/tmp/aom_calib", help="cache: one folder per scene:seed")
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--gate", type=float, default=1.0)
    ap.add_argument("--priors", default="0.3,1,3,10,30,100", help="prior precisions tried by leave-one-map-out")
    ap.add_argument("--out", required=True, help="YAML to write")
    args = ap.parse_args(argv)
    items = []
    for item in filter(None, (x.strip() for x in args.scenes.split(","))):
        name, _, seed = item.partition(":")
        if (name, int(seed or 0)) in EVALUATED:
            print(f"{item} is a scene that bench_query.py evaluates: fit on others", file=sys.stderr)
            return 2
        items.append((name, int(seed or 0)))
    pairs = [build_pair(Path(args.work) / f"{n}_{s}", n, s, args.frames) for n, s in items]
    data = samples(pairs, args.gate)
    names = data[0][0]
    if any(d[0] != names for d in data):
        print("maps differ in their attribute vocabulary", file=sys.stderr)
        return 2
    Q = np.concatenate([d[1] for d in data])
    Y = np.concatenate([d[2] for d in data])
    print(f"{len(data)} maps, {len(Q)} associated objects, {len(names)} attributes")

    # leave one map out: log loss of the held-out map's (q, y) pairs, all attributes pooled
    priors = [float(x) for x in args.priors.split(",")]
    cv = {}
    for prior in priors:
        losses, ident = [], []
        for k in range(len(data)):
            if len(data[k][1]) == 0:
                continue
            Qtr = np.concatenate([d[1] for i, d in enumerate(data) if i != k])
            Ytr = np.concatenate([d[2] for i, d in enumerate(data) if i != k])
            for j in range(len(names)):
                a, b = fit_platt(Qtr[:, j], Ytr[:, j], prior=prior)
                p = _sigmoid(a * _logit(data[k][1][:, j]) + b)
                losses.append(logloss(p, data[k][2][:, j]) * len(p))
                ident.append(logloss(data[k][1][:, j], data[k][2][:, j]) * len(p))
        cv[prior] = sum(losses) / sum(ident) if ident else float("nan")
        print(f"prior {prior:g}: leave-one-map-out log loss {sum(losses) / len(Q) / len(names):.4f} per pair "
              f"(identity {sum(ident) / len(Q) / len(names):.4f}), ratio {cv[prior]:.3f}")
    best = min(cv, key=cv.get)
    print(f"chosen prior precision: {best:g}")

    params, extra = {}, {}
    print("\n| attribute | n | positives | alpha | beta | log loss, identity | log loss, fitted (in-sample) |")
    print("|---|---|---|---|---|---|---|")
    for j, n in enumerate(names):
        a, b = fit_platt(Q[:, j], Y[:, j], prior=best)
        params[n] = (a, b)
        extra[n] = {"n": int(len(Q)), "positives": int(Y[:, j].sum())}
        print(f"| {n} | {len(Q)} | {int(Y[:, j].sum())} | {a:.3f} | {b:.3f} | {logloss(Q[:, j], Y[:, j]):.3f} | "
              f"{logloss(_sigmoid(a * _logit(Q[:, j]) + b), Y[:, j]):.3f} |")
    meta = {"fitted_on": [f"{n}:{s}" for n, s in items], "frames": args.frames, "size": "320x240",
            "objects": int(len(Q)), "prior_precision": best,
            "note": "benchmarks/fit_query_calibration.py; Platt scaling on logit(OAD), MAP with a Gaussian "
                    "prior on (alpha - 1, beta), precision chosen by leave-one-map-out log loss"}
    Calibration(params, meta).to_yaml(args.out, extra)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
