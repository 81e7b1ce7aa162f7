"""Attribute training (chapter 4): ours (Lightning, batched FISTA) against scikit-learn's liblinear,
held-out ROC-AUC on unseen simulated objects, and a bar plot of one object's OAD (Fig. 4.2).

Data: simulated sequences rendered by :mod:`training.sim_attributes` (training seeds
100-111 of 6 room types, 40 frames each; held-out seeds 9000-9001 of 7 room types, 30 frames
each: other rooms and other object instances), features with codebooks trained on training
seeds 100-103. Everything is cached under ``--work`` (default
``~/.cache/aom_torch/sim_attributes``); the first run renders about 86 sequences (about 20
minutes with 2 processes on 2 cores; ``--no-render`` uses what is there).

Prints, for the 20 attributes of Table 1.1 on N training boxes (5000 by default):
ROC-AUC of both on the held-out boxes, their difference, the non-zero weight fractions and the
total training times; then the held-out ROC-AUC of the full 30-attribute model per attribute
with support, and its mean. ``--save DIR`` writes that model (the shipped one is made so).

Usage: ``python benchmarks/bench_attributes_training.py [--work DIR] [--n 5000] [--threads 1]
[--save aom_torch/models/attributes_sim] [--plot docs/attributes/oad_example.png]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TRAIN_SEEDS = tuple(range(100, 112))
HELD_OUT_SEEDS = (9000, 9001)
CODEBOOK_SEEDS = (100, 101, 102, 103)
TRAIN_FRAMES, HELD_OUT_FRAMES = 40, 30


def feature_sets(work: Path, names, progress: bool = True, render: bool = True, train_seeds=TRAIN_SEEDS,
                 held_out_seeds=HELD_OUT_SEEDS, codebook_seeds=CODEBOOK_SEEDS):
    """Per-sequence feature files of the training and held-out seeds (made when missing; with
    ``render=False`` only the sequences and feature files already there are used)."""
    from training.attribute_data import AttributeFeatureSet, extract_feature_set, load_codebooks, save_codebooks
    from training.sim_attributes import (HELD_OUT_SCENES, TRAIN_SCENES, RenderSettings, labelled_images,
                                         object_group, render_sequence, train_codebooks)
    from aom_torch.core.errors import InputError

    sim, feat = work / "sim", work / "feat"
    feat.mkdir(parents=True, exist_ok=True)
    folders = {"train": [], "held_out": []}
    if set(train_seeds) & set(held_out_seeds):
        raise SystemExit(f"training and held-out seeds overlap: {sorted(set(train_seeds) & set(held_out_seeds))}")
    for split, scenes, seeds, frames in (("train", TRAIN_SCENES, train_seeds, TRAIN_FRAMES),
                                         ("held_out", HELD_OUT_SCENES, held_out_seeds, HELD_OUT_FRAMES)):
        for seed in seeds:
            for scene in scenes:
                if not render:
                    done = sim / f"{scene}_{seed}"
                    if (done / "annotations.json").is_file():
                        folders[split].append(done)
                    continue
                try:
                    folders[split].append(render_sequence(sim, scene, seed, RenderSettings(frames=frames)))
                except InputError as exc:                 # no camera path for this seed
                    if progress:
                        print(f"  skip {scene} {seed}: {exc}")
    cbf = work / "codebooks.safetensors"
    if not cbf.is_file():
        first = [f for f in folders["train"] if int(f.name.rsplit("_", 1)[1]) in set(codebook_seeds)]
        save_codebooks(train_codebooks(labelled_images(first, names), (128, 256, 1000)), cbf)
    codebooks = load_codebooks(cbf)
    out = {}
    for split, fs in folders.items():
        sets = []
        for f in fs:
            if not json.loads((f / "annotations.json").read_text())["frames"]:
                continue                                  # no object big and visible enough
            p = feat / f"{f.name}.safetensors"
            if not p.is_file():
                extract_feature_set(labelled_images([f], names), codebooks, names).save(p)
            fs_ = AttributeFeatureSet.load(p)
            scene, seed = f.name.rsplit("_", 1)
            # group = object instance (files of older versions grouped by seed * 1000 + id only)
            fs_.groups = torch.tensor([object_group(scene, int(seed), int(g) % 1000) for g in fs_.groups.tolist()])
            sets.append(fs_)
        out[split] = AttributeFeatureSet.concat(sets)
    return codebooks, out["train"], out["held_out"]


def liblinear(train, test, cols, c, intercept_scaling: float = 1.0):
    from sklearn.linear_model import LogisticRegression
    from sklearn.metrics import roc_auc_score

    x, xt = train.features.double().numpy(), test.features.double().numpy()
    aucs, nnz = [], []
    t = time.perf_counter()
    for k in cols:
        if not 0 < int(train.labels[:, k].sum()) < len(train):     # one class only: nothing to fit (ours: untrained)
            aucs.append(float("nan"))
            nnz.append(0.0)
            continue
        clf = LogisticRegression(C=c, l1_ratio=1.0, solver="liblinear", intercept_scaling=intercept_scaling)
        clf.fit(x, train.labels[:, k].numpy())
        y = test.labels[:, k].numpy()
        aucs.append(roc_auc_score(y, clf.decision_function(xt)) if 0 < y.sum() < len(y) else float("nan"))
        nnz.append(float((clf.coef_ != 0).mean()))
    return time.perf_counter() - t, np.array(aucs), np.array(nnz)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=Path.home() / ".cache" / "aom_torch" / "sim_attributes")
    ap.add_argument("--n", type=int, default=5000, help="training boxes for the liblinear comparison")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (liblinear is single-threaded)")
    ap.add_argument("--l1", type=float, default=None, help="alpha (default: attributes.l1_strength)")
    ap.add_argument("--save", type=Path, default=None, help="write the 30-attribute model here")
    ap.add_argument("--plot", type=Path, default=None, help="write a Fig. 4.2-like OAD bar plot here")
    ap.add_argument("--skip-liblinear", action="store_true")
    ap.add_argument("--intercept-scaling", type=float, default=1.0,
                    help="liblinear's intercept_scaling (it penalises the intercept; ours does not; large values "
                         "make both solve the same problem but slow liblinear down)")
    ap.add_argument("--train-seeds", default="100-111", help="training seeds, e.g. 100-111")
    ap.add_argument("--held-out-seeds", default="9000-9001", help="held-out seeds (disjoint from the training ones)")
    ap.add_argument("--codebook-seeds", default="100-103", help="training seeds whose frames train the codebooks")
    ap.add_argument("--no-render", action="store_true", help="use only sequences and features already in --work")
    ap.add_argument("--sweep", type=float, nargs="*", default=None,
                    help="choose alpha for the 30-attribute model among these by validation on training seeds")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)

    from aom_torch.config import ATTRIBUTES_TABLE_1_1, Config
    from training.attribute_data import FeatureSetDataModule
    from training.attributes import assemble_model, evaluate, fit_attributes
    from training.sim_attributes import HELD_OUT_SCENES, TRAIN_SCENES

    cfg = Config()
    names = tuple(cfg.general.attributes)
    lam = cfg.attributes.l1_strength if args.l1 is None else args.l1
    from aom_torch.cli.train_cmd import parse_seeds

    train_seeds, held_seeds = parse_seeds(args.train_seeds), parse_seeds(args.held_out_seeds)
    codebooks, train, test = feature_sets(args.work, names, render=not args.no_render, train_seeds=train_seeds,
                                          held_out_seeds=held_seeds, codebook_seeds=parse_seeds(args.codebook_seeds))
    print(f"data: {len(train)} training boxes ({len(torch.unique(train.groups))} objects), {len(test)} held-out "
          f"boxes ({len(torch.unique(test.groups))} objects), {train.features.shape[1]} features")

    # ---- ours vs liblinear on the 20 attributes of Table 1.1 ------------------------------------
    g = torch.Generator().manual_seed(0)
    sub = train.subset(torch.randperm(len(train), generator=g)[: args.n])
    cols = [names.index(a) for a in ATTRIBUTES_TABLE_1_1]
    sub20 = type(sub)(sub.features, sub.labels[:, cols], sub.known[:, cols], sub.groups, tuple(ATTRIBUTES_TABLE_1_1))
    test20 = type(test)(test.features, test.labels[:, cols], test.known[:, cols], test.groups, tuple(ATTRIBUTES_TABLE_1_1))
    c = 1.0 / (lam * len(sub20))
    dm = FeatureSetDataModule(sub20, val_fraction=0.0, steps_per_epoch=100)
    res = fit_attributes(dm, lam, max_steps=5000)
    ours = evaluate(res.module, test20).numpy()
    ours_nnz = (res.module.weight != 0).float().mean(1).numpy()
    print(f"\nN = {len(sub20)}, D = {sub20.features.shape[1]}, alpha = {lam:g} (liblinear C = {c:.4g}), "
          f"{torch.get_num_threads()} torch thread(s)")
    print(f"ours (Lightning, batched FISTA, working set): {res.seconds:.2f} s for all 20 attributes, {res.steps} steps, "
          f"{res.module.kkt_checks} full-gradient checks")
    if not args.skip_liblinear:
        t_sk, sk, sk_nnz = liblinear(sub20, test20, range(20), c, args.intercept_scaling)
        print(f"scikit-learn liblinear (penalty l1, intercept_scaling {args.intercept_scaling:g}): {t_sk:.2f} s for 20 attributes -> ours / liblinear = "
              f"{res.seconds / t_sk:.2f}")
    else:
        sk = np.full(20, np.nan)
        sk_nnz = np.full(20, np.nan)
    print(f"{'attribute':20s} {'train+':>6s} {'AUC ours':>8s} {'liblin':>7s} {'diff':>7s} {'nz ours':>8s} {'nz lib':>7s}")
    pos = (sub20.labels * sub20.known).sum(0)
    for i, a in enumerate(ATTRIBUTES_TABLE_1_1):
        print(f"{a:20s} {int(pos[i]):6d} {ours[i]:8.3f} {sk[i]:7.3f} {ours[i] - sk[i]:+7.3f} {ours_nnz[i]:8.4f} {sk_nnz[i]:7.4f}")
    ok = ~np.isnan(ours) & ~np.isnan(sk)
    if ok.any():
        print(f"max |AUC difference| {np.abs(ours - sk)[ok].max():.4f}; non-zero weights ours {ours_nnz.mean():.4%}, "
              f"liblinear {np.nanmean(sk_nnz):.4%}")

    # ---- alpha by validation on the training seeds (never on the held-out ones) --------------------
    if args.sweep:
        seeds = train.groups // 10 ** 6
        cut = sorted(set(train_seeds))[-max(1, len(set(train_seeds)) // 4)]
        fit_idx, val_idx = (seeds < cut).nonzero()[:, 0], (seeds >= cut).nonzero()[:, 0]
        best = None
        print(f"\nalpha sweep (fit on training seeds < {cut}, validate on training seeds >= {cut}):")
        for a in args.sweep:
            r = fit_attributes(FeatureSetDataModule(train.subset(fit_idx), val_fraction=0.0, steps_per_epoch=100),
                               a, max_steps=5000)
            v = evaluate(r.module, train.subset(val_idx)).numpy()
            m = float(np.nanmean(v))
            print(f"  alpha {a:g}: mean validation AUC {m:.4f}, {r.seconds:.1f} s, "
                  f"non-zero {float((r.module.weight[r.module.trained] != 0).float().mean()):.3%}")
            if best is None or m > best[1]:
                best = (a, m)
        lam = best[0]
        print(f"  -> alpha = {lam:g}")

    # ---- the full 30-attribute model on all training boxes, held-out AUC ---------------------------
    dm = FeatureSetDataModule(train, val_fraction=0.0, steps_per_epoch=100)
    full = fit_attributes(dm, lam, max_steps=5000)
    auc = evaluate(full.module, test).numpy()
    pos_tr = (train.labels * train.known).sum(0).numpy()
    neg_tr = ((1 - train.labels) * train.known).sum(0).numpy()
    pos_te = (test.labels * test.known).sum(0).numpy()
    print(f"\n30-attribute model on {len(train)} boxes: {full.seconds:.1f} s; held-out ROC-AUC "
          f"({len(test)} boxes of unseen objects in unseen rooms):")
    print(f"{'attribute':20s} {'train +/-':>11s} {'test +':>6s} {'AUC':>6s}")
    supported = []
    for i, a in enumerate(names):
        has = pos_tr[i] > 0 and neg_tr[i] > 0 and not np.isnan(auc[i])
        if has:
            supported.append(auc[i])
        print(f"{a:20s} {int(pos_tr[i]):5d}/{int(neg_tr[i]):<5d} {int(pos_te[i]):6d} "
              f"{'-' if np.isnan(auc[i]) else f'{auc[i]:.3f}':>6s}")
    print(f"mean held-out ROC-AUC over the {len(supported)} attributes with support: {np.mean(supported):.3f}")
    nz = float((full.module.weight[full.module.trained] != 0).float().mean())
    print(f"non-zero weights: {nz:.3%}")

    if args.save:
        meta = {"source": {"kind": "simulator", "scenes": list(TRAIN_SCENES), "train_seeds": args.train_seeds,
                           "frames_per_sequence": TRAIN_FRAMES, "codebook_seeds": args.codebook_seeds,
                           "held_out_scenes": list(HELD_OUT_SCENES), "held_out_seeds": args.held_out_seeds,
                           "boxes": len(train), "objects": int(len(torch.unique(train.groups))),
                           "command": "python benchmarks/bench_attributes_training.py " + " ".join(argv or sys.argv[1:])},
                "l1_strength": lam, "optimiser": "FISTA (proximal gradient) on a KKT-checked working set",
                "steps": full.steps, "fit_seconds": round(full.seconds, 2)}
        metrics = {"held_out_auc": {a: (None if np.isnan(v) else round(float(v), 4)) for a, v in zip(names, auc)},
                   "held_out_mean_auc": round(float(np.mean(supported)), 4), "nonzero_fraction": round(nz, 5)}
        model = assemble_model(codebooks, full.module, names, meta, metrics)
        model.save(args.save)
        size = sum(f.stat().st_size for f in Path(args.save).iterdir())
        print(f"saved {args.save} ({size / 1e3:.0f} kB)")
        if args.plot:
            plot_oad(model, args.work, args.plot)
    return 0


def plot_oad(model, work: Path, out: Path) -> None:
    """Fig. 4.2: the OAD of one held-out object, accumulated over all its views."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aom_torch.attributes.oad import ObjectAttributeDescriptor
    from aom_torch.io.images import read_rgb

    best = None
    for folder in sorted((work / "sim").glob("*_900*")):
        if not (folder / "annotations.json").is_file():
            continue
        meta = json.loads((folder / "annotations.json").read_text())
        counts: dict[int, int] = {}
        for fr in meta["frames"]:
            for o in fr["objects"]:
                counts[o] = counts.get(o, 0) + 1
        for o, n in counts.items():
            if meta["objects"][str(o)]["class"] == "chair" and (best is None or n > best[2]):
                best = (folder, meta, n, o)
    if best is None:
        return
    folder, meta, _, oid = best
    oad = ObjectAttributeDescriptor(model.names)
    crop = None
    for fr in meta["frames"]:
        if oid in fr["objects"]:
            img = read_rgb(folder / fr["file"])
            box = fr["boxes"][fr["objects"].index(oid)]
            oad.update(model.predict(img, [box])[0].double().numpy())
            if crop is None:
                x0, y0, x1, y1 = (int(round(v)) for v in box)
                crop = img[y0:y1, x0:x1]
    truth = meta["objects"][str(oid)]["attributes"]
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [1, 3.2]})
    a0.imshow(crop)
    a0.set_axis_off()
    a0.set_title(f"{meta['objects'][str(oid)]['class']} ({folder.name}, object {oid})")
    colours = ["tab:green" if truth.get(n) else "tab:gray" for n in model.names]
    a1.bar(range(len(model.names)), oad.values, color=colours)
    a1.set_xticks(range(len(model.names)))
    a1.set_xticklabels(model.names, rotation=70, ha="right", fontsize=8)
    a1.set_ylim(0, 1)
    a1.set_ylabel("attribute probability (OAD)")
    a1.set_title(f"Object Attribute Descriptor after {oad.count} observations (green: true attributes)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"OAD plot: {out}")


if __name__ == "__main__":
    sys.exit(main())
