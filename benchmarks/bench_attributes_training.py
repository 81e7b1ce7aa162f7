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

``--masks`` (:func:`mask_study`) evaluates the scorer as ``aom map`` uses it instead: sequences
rendered with masks, depth and poses (``RenderSettings(save_masks=True)``, default work folder
``/tmp/aom_attr_h4``), box features plus features pooled over each object's mask
(:mod:`aom_torch.attributes.pooling`), HSV hues on the mask, and per attribute the model (box
model, mask head, mask head with the class one-hot) and alpha chosen by validation on the last
quarter of the training seeds; ``--baseline-only`` prints the held-out table of the shipped model;
``--held-out-masks hcs`` takes the held-out masks from the chapter-2 segmenter instead of the
simulator; ``--train-masks true hcs`` trains the head on the training boxes with both the
simulator's masks and the segmenter's (every ``--train-mask-step``-th frame, cached in
``feat_<segmenter>_s<step>``), ``--val-masks hcs`` validates on the segmenter's masks of the
validation seeds, ``--fit-masks true`` fits (and refits) on the simulator's masks only (the shipped
head: fitted on true masks, chosen per attribute on HCS masks); ``--save`` writes the box model and
``mask_head.*`` into one folder.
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


def _draw_oad(meta: dict, oid: int, folder: Path, crop, oad, names, out: Path) -> None:
    """The Fig. 4.2 picture: the object's first crop and its OAD bars (green: true attributes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth = meta["objects"][str(oid)]["attributes"]
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [1, 3.2]})
    a0.imshow(crop)
    a0.set_axis_off()
    a0.set_title(f"{meta['objects'][str(oid)]['class']} ({folder.name}, object {oid})")
    colours = ["tab:green" if truth.get(n) else "tab:gray" for n in names]
    a1.bar(range(len(names)), oad.values, color=colours)
    a1.set_xticks(range(len(names)))
    a1.set_xticklabels(names, rotation=70, ha="right", fontsize=8)
    a1.set_ylim(0, 1)
    a1.set_ylabel("attribute probability (OAD)")
    a1.set_title(f"Object Attribute Descriptor after {oad.count} observations (green: true attributes)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def most_seen_held_out_chair(work: Path):
    """(sequence folder, annotations, object id) of the held-out chair seen in most frames, or None."""
    import json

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
    return None if best is None else (best[0], best[1], best[3])


def plot_oad(model, work: Path, out: Path) -> None:
    """Fig. 4.2: the OAD of one held-out object, accumulated over all its views."""
    from aom_torch.attributes.oad import ObjectAttributeDescriptor
    from aom_torch.io.images import read_rgb

    best = most_seen_held_out_chair(work)
    if best is None:
        return
    folder, meta, oid = best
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
    _draw_oad(meta, oid, folder, crop, oad, model.names, out)
    print(f"OAD plot: {out}")


def mask_study(argv=None) -> int:
    """``--masks``: the scorer as ``aom map`` uses it (box model, HSV hues on the mask, optional
    mask head), per-attribute choice of model and alpha by validation on training seeds only,
    the held-out table, and (``--save``) the shipped model folder with its mask head."""
    ap = argparse.ArgumentParser(description="mask-pooled attribute study")
    ap.add_argument("--masks", action="store_true")
    ap.add_argument("--work", type=Path, default=Path("/tmp/aom_attr_h4"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--train-seeds", default="100-111", help="training seeds")
    ap.add_argument("--train-frames", type=int, default=20, help="frames per training sequence")
    ap.add_argument("--extra-seeds", default=None, help="more training seeds, rendered with --extra-frames")
    ap.add_argument("--extra-frames", type=int, default=20)
    ap.add_argument("--frame-step", type=int, default=1, help="use every n-th frame of training sequences")
    ap.add_argument("--held-out-seeds", default="9000-9001")
    ap.add_argument("--sweep", type=float, nargs="+", default=[1e-3, 3e-4, 1e-4])
    ap.add_argument("--no-render", action="store_true")
    ap.add_argument("--base-model", type=Path, default=None, help="codebooks and the baseline (default: shipped)")
    ap.add_argument("--save", type=Path, default=None)
    ap.add_argument("--plot", type=Path, default=None)
    ap.add_argument("--max-steps", type=int, default=5000)
    ap.add_argument("--baseline-only", action="store_true", help="only the held-out table of --base-model")
    ap.add_argument("--held-out-masks", default="true",
                    help="masks of the held-out boxes: 'true' (the simulator's instance masks) or a segmenter of "
                         "`aom map` (hcs, box, grabcut...) run on the boxes as detections")
    ap.add_argument("--also-held-out-masks", nargs="*", default=[],
                    help="evaluate the new model also with these segmenters' masks on the held-out boxes")
    ap.add_argument("--keep-box-model", action="store_true",
                    help="ship the --base-model's box classifiers unchanged (for detections without a mask and the "
                         "attributes the head does not take) and add only the mask head")
    ap.add_argument("--classes", action="store_true",
                    help="also a candidate with the detection's class one-hot in the mask head (class-conditional)")
    ap.add_argument("--train-masks", nargs="+", default=["true"],
                    help="masks of the training boxes: 'true' and/or segmenters of `aom map` (hcs, ...) run on the "
                         "boxes as detections; several = the boxes once with each")
    ap.add_argument("--train-mask-step", type=int, default=1,
                    help="every n-th frame of the training sequences for the segmenters' masks")
    ap.add_argument("--val-masks", nargs="+", default=None,
                    help="mask sources of the validation rows (default: all of --train-masks)")
    ap.add_argument("--fit-masks", nargs="+", default=None,
                    help="mask sources of the rows the models are fitted (and refitted) on (default: all of "
                         "--train-masks); e.g. fit on 'true', validate on 'hcs'")
    args = ap.parse_args(argv)
    args.val_masks = args.val_masks or args.train_masks
    args.fit_masks = args.fit_masks or args.train_masks
    for opt, got in (("--val-masks", args.val_masks), ("--fit-masks", args.fit_masks)):
        if not set(got) <= set(args.train_masks):
            raise SystemExit(f"{opt} {got} must be among --train-masks {args.train_masks}")
    torch.set_num_threads(args.threads)

    from aom_torch.attributes.colour import COLOUR_NAMES, fractions_to_probabilities
    from aom_torch.attributes.model import AttributeModel, load_attribute_model
    from aom_torch.attributes.pooling import MaskAttributeHead
    from aom_torch.cli.train_cmd import parse_seeds
    from aom_torch.config import Config
    from aom_torch.core.errors import InputError
    from aom_torch.core.classes import CLASSES
    from training.mask_attributes import (cached_features, choose_per_attribute, class_one_hot, feature_set,
                                          fit_logistic, scores, sequence_classes)
    from training.metrics import roc_auc
    from training.sim_attributes import HELD_OUT_SCENES, TRAIN_SCENES, RenderSettings, render_sequence

    names = tuple(Config().general.attributes)
    base = load_attribute_model(args.base_model)
    fb = base.features.feature_size
    hsv_at = fb + sum(base.features.sizes)               # the 10 HSV fractions in the mask features
    train_seeds = list(parse_seeds(args.train_seeds))
    extra = list(parse_seeds(args.extra_seeds)) if args.extra_seeds else []
    held = list(parse_seeds(args.held_out_seeds))
    if set(train_seeds + extra) & set(held):
        raise SystemExit(f"training and held-out seeds overlap: {sorted(set(train_seeds + extra) & set(held))}")

    def load(scenes, seeds, frames, step, cache="feat", segmenter=None):
        parts, classes = [], []
        for d in seeds:
            for sc in scenes:
                f = args.work / "sim" / f"{sc}_{d}"
                if not (f / "annotations.json").is_file():
                    if args.no_render:
                        continue
                    try:
                        render_sequence(args.work / "sim", sc, d, RenderSettings(frames=frames, save_masks=True))
                    except InputError:
                        continue
                p = cached_features(f, base.features, names, args.work / cache, step, segmenter)
                if len(p["box"]):
                    parts.append(p)
                    classes += sequence_classes(f, step)
                    if len(classes) != sum(len(q["box"]) for q in parts):
                        raise SystemExit(f"{f}: cached features do not match its annotations (frame step?)")
        data = feature_set(parts, names)
        if args.classes:
            data.features = torch.cat([data.features, class_one_hot(classes, CLASSES)], 1)
        return data

    if args.held_out_masks == "true":
        test = load(HELD_OUT_SCENES, held, HELD_OUT_FRAMES, 1)
    else:
        from aom_torch.mapping.pipeline import make_segmenter

        test = load(HELD_OUT_SCENES, held, HELD_OUT_FRAMES, 1, f"feat_{args.held_out_masks}",
                    make_segmenter(args.held_out_masks, Config()))
    hue = [names.index(n) for n in COLOUR_NAMES[:6] if n in names]
    if args.baseline_only:
        z = scores(test.features[:, :fb], base.weight, base.bias)
        a_box = roc_auc(z, test.labels, test.known)
        a_hsv = a_box.clone()
        p = torch.from_numpy(fractions_to_probabilities(test.features[:, hsv_at:hsv_at + 10].double().numpy()))
        zz = z.double().clone()
        for j in hue:
            zz[:, j] = p[:, COLOUR_NAMES.index(names[j])]
        a_hsv = roc_auc(zz, test.labels, test.known)
        trained = torch.tensor(base.trained)
        pos = (test.labels * test.known).sum(0)
        print(f"{len(test)} held-out boxes ({len(torch.unique(test.groups))} objects); model {args.base_model or 'shipped'}")
        print(f"{'attribute':20s} {'test +':>6s} {'box':>6s} {'scorer':>6s}")
        for j, n in enumerate(names):
            f = lambda v: "-" if torch.isnan(v) else f"{float(v):.3f}"   # noqa: E731
            print(f"{n:20s} {int(pos[j]):6d} {f(a_box[j]):>6s} {f(a_hsv[j]):>6s}")
        ok = trained & ~torch.isnan(a_hsv) & ~torch.isnan(a_box)
        print(f"mean over the {int(ok.sum())} trained attributes with held-out support: box model "
              f"{float(a_box[ok].mean()):.3f}; scorer (hues: HSV on the {args.held_out_masks} mask) "
              f"{float(a_hsv[ok].mean()):.3f}")
        return 0
    def cat(sets):
        return type(sets[0])(torch.cat([t.features for t in sets]), torch.cat([t.labels for t in sets]),
                             torch.cat([t.known for t in sets]), torch.cat([t.groups for t in sets]), names)

    def load_train(source, seeds, frames):
        if source == "true":
            return load(TRAIN_SCENES, seeds, frames, args.frame_step)
        from aom_torch.mapping.pipeline import make_segmenter

        step = args.train_mask_step
        return load(TRAIN_SCENES, seeds, frames, step, f"feat_{source}_s{step}", make_segmenter(source, Config()))

    parts, source_of = [], []
    for k, source in enumerate(args.train_masks):
        t = load_train(source, train_seeds, args.train_frames)
        if extra:
            t = cat([t, load_train(source, extra, args.extra_frames)])
        parts.append(t)
        source_of.append(torch.full((len(t),), k))
        print(f"training masks {source}: {len(t)} boxes")
    train, source_of = cat(parts), torch.cat(source_of)
    val_source = torch.tensor([k for k, s in enumerate(args.train_masks) if s in args.val_masks])
    fit_source = torch.tensor([k for k, s in enumerate(args.train_masks) if s in args.fit_masks])
    full = train                                       # every source: the validation rows come from it
    train = full.subset(torch.isin(source_of, fit_source).nonzero()[:, 0])       # what the models are fitted on
    fit_of_full = torch.isin(source_of, fit_source)
    print(f"data: {len(train)} training boxes ({len(torch.unique(train.groups))} objects, seeds {args.train_seeds}"
          f"{' + ' + args.extra_seeds if extra else ''}; masks {args.train_masks}), {len(test)} held-out boxes "
          f"({len(torch.unique(test.groups))} objects, seeds {args.held_out_seeds}); {fb} box + "
          f"{train.features.shape[1] - fb} mask features")

    def hsv_scores(data):
        p = torch.from_numpy(fractions_to_probabilities(data.features[:, hsv_at:hsv_at + 10].double().numpy()))
        z = torch.full((len(data), len(names)), float("nan"), dtype=torch.float64)
        for j in hue:
            z[:, j] = p[:, COLOUR_NAMES.index(names[j])]
        return z

    def auc(z, data):
        return roc_auc(z, data.labels, data.known)

    # ---- the shipped model as the scorer uses it ------------------------------------------------
    a_box = auc(scores(test.features[:, :fb], base.weight, base.bias), test)
    a_hsv = auc(hsv_scores(test), test)
    a_ship = a_box.clone()
    a_ship[hue] = a_hsv[hue]

    # ---- per-attribute model and alpha by validation on training seeds ---------------------------
    all_seeds = sorted(set(train_seeds + extra))
    cut = all_seeds[-max(1, len(all_seeds) // 4)]
    full_seeds = full.groups // 10 ** 6
    fit_i = ((full_seeds < cut) & fit_of_full).nonzero()[:, 0]
    val_i = ((full_seeds >= cut) & torch.isin(source_of, val_source)).nonzero()[:, 0]
    fit, val = full.subset(fit_i), full.subset(val_i)
    print(f"validation: fit on training seeds < {cut} ({len(fit)} boxes), validate on {cut}-{all_seeds[-1]} "
          f"({len(val)} boxes, masks {args.val_masks}); fitted on masks {args.fit_masks}; "
          "the held-out seeds take no part")
    fc = len(CLASSES) if args.classes else 0
    fm = train.features.shape[1] - fb - fc
    cands = [("box", slice(0, fb)), ("mask", slice(0, fb + fm))] + ([("class", slice(None))] if fc else [])
    colmap = dict(cands)
    val_auc = {}
    for a in args.sweep:
        for kind, cols in cands:
            sub = type(fit)(fit.features[:, cols], fit.labels, fit.known, fit.groups, names)
            w, b, _, sec = fit_logistic(sub, a, args.max_steps)
            val_auc[(kind, a)] = auc(scores(val.features[:, cols], w, b), val)
            print(f"  {kind:4s} alpha {a:g}: mean validation AUC {float(np.nanmean(val_auc[(kind, a)].numpy())):.4f} "
                  f"({sec:.0f} s)")
    hsv_val = auc(hsv_scores(val), val)
    best_box = choose_per_attribute({k: v for k, v in val_auc.items() if k[0] == "box"}, names)
    best_mask = choose_per_attribute({k: v for k, v in val_auc.items() if k[0] != "box"}, names)
    def better(cand, j):
        return float(torch.nan_to_num(val_auc[cand[j]][j], nan=-1)) > float(torch.nan_to_num(val_auc[best_box[j]][j], nan=-1))

    use = [n for j, n in enumerate(names) if j not in hue and better(best_mask, j)]
    # the same choice without the class one-hot (an ablation: attributes from appearance and shape only)
    best_nc = choose_per_attribute({k: v for k, v in val_auc.items() if k[0] == "mask"}, names)
    use_nc = [n for j, n in enumerate(names) if j not in hue and better(best_nc, j)]

    # ---- refit the chosen candidates on all training seeds -------------------------------------
    fits = {}
    for key in sorted(set(best_box) | set(best_mask[j] for j, n in enumerate(names) if n in use)
                      | set(best_nc[j] for j, n in enumerate(names) if n in use_nc)):
        cols = colmap[key[0]]
        sub = type(train)(train.features[:, cols], train.labels, train.known, train.groups, names)
        fits[key] = fit_logistic(sub, key[1], args.max_steps)
        print(f"  refit {key[0]} alpha {key[1]:g} on all training boxes: {fits[key][3]:.0f} s")
    w_box, b_box = torch.zeros(len(names), fb), torch.zeros(len(names))
    w_head, b_head = torch.zeros(len(names), fb + fm + fc), torch.zeros(len(names))
    trained = torch.zeros(len(names), dtype=torch.bool)
    for j in range(len(names)):
        w, b, t, _ = fits[best_box[j]]
        w_box[j], b_box[j], trained[j] = w[j], b[j], t[j]
        if names[j] in use:
            w, b, _, _ = fits[best_mask[j]]
            w_head[j, :w.shape[1]], b_head[j] = w[j], b[j]
    a_new_box = auc(scores(test.features[:, :fb], w_box, b_box), test)        # the retrained box model alone
    if args.keep_box_model:
        w_box, b_box, trained = base.weight.clone(), base.bias.clone(), torch.tensor(base.trained)
    z_box = scores(test.features[:, :fb], w_box, b_box)
    z_head = scores(test.features, w_head, b_head)
    z = z_box.double().clone()
    for j, n in enumerate(names):
        if n in use:
            z[:, j] = z_head[:, j]
    a_new = auc(z, test)
    a_new[hue] = a_hsv[hue]
    z_nc = z_box.double().clone()
    for j, n in enumerate(names):
        if n in use_nc:
            w, b, _, _ = fits[best_nc[j]]
            z_nc[:, j] = scores(test.features[:, :w.shape[1]], w[j:j + 1], b[j:j + 1])[:, 0]
    a_nc = auc(z_nc, test)
    a_nc[hue] = a_hsv[hue]

    pos_tr = (train.labels * train.known).sum(0)
    neg_tr = ((1 - train.labels) * train.known).sum(0)
    pos_te = (test.labels * test.known).sum(0)
    print(f"\nheld-out ROC-AUC ({len(test)} boxes of unseen objects in unseen rooms), scorer as `aom map` uses it "
          f"(hues: HSV on the mask; masks: {args.held_out_masks}):")
    print(f"{'attribute':20s} {'train +/-':>11s} {'test +':>6s} {'shipped':>8s} {'box':>6s} {'hsv':>6s} {'no cls':>6s} "
          f"{'new':>6s}  choice")
    sup = []
    for j, n in enumerate(names):
        ok = pos_tr[j] > 0 and neg_tr[j] > 0 and not torch.isnan(a_new[j]) and not torch.isnan(a_ship[j])
        if ok:
            sup.append(j)
        f = lambda v: "-" if torch.isnan(v) else f"{float(v):.3f}"   # noqa: E731
        ch = "hsv" if j in hue else (f"{best_mask[j][0]} {best_mask[j][1]:g}" if n in use else f"box {best_box[j][1]:g}")
        print(f"{n:20s} {int(pos_tr[j]):5d}/{int(neg_tr[j]):<5d} {int(pos_te[j]):6d} {f(a_ship[j]):>8s} "
              f"{f(a_new_box[j]):>6s} {f(a_hsv[j]):>6s} {f(a_nc[j]):>6s} {f(a_new[j]):>6s}  {ch}")
    m_ship, m_new = float(a_ship[sup].mean()), float(a_new[sup].mean())
    m_box = float(torch.nan_to_num(a_new_box, nan=0)[sup].mean())
    print(f"mean over the {len(sup)} attributes with support: shipped model + HSV hues {m_ship:.3f}; "
          f"shipped box model alone {float(a_box[sup].mean()):.3f}; retrained box model {m_box:.3f}; "
          f"new without the class one-hot (mask head for {len(use_nc)}) {float(a_nc[sup].mean()):.3f}; "
          f"new (box + mask head for {len(use)} attributes, HSV hues) {m_new:.3f}")
    print(f"mask head used for: {use}" + ("; the other attributes and mask-less detections: the --base-model's "
                                          "box classifiers" if args.keep_box_model else ""))
    extra_metrics = {}
    for extra_masks in args.also_held_out_masks:
        from aom_torch.mapping.pipeline import make_segmenter

        t2 = load(HELD_OUT_SCENES, held, HELD_OUT_FRAMES, 1, f"feat_{extra_masks}", make_segmenter(extra_masks, Config()))
        h2 = auc(hsv_scores(t2), t2)
        s2 = auc(scores(t2.features[:, :fb], base.weight, base.bias), t2)
        s2[hue] = h2[hue]
        zb2 = scores(t2.features[:, :fb], w_box, b_box).double()
        zh2 = scores(t2.features, w_head, b_head).double()
        n2, nc2 = zb2.clone(), zb2.clone()
        for j, n in enumerate(names):
            if n in use:
                n2[:, j] = zh2[:, j]
            if n in use_nc:
                w, b, _, _ = fits[best_nc[j]]
                nc2[:, j] = scores(t2.features[:, :w.shape[1]], w[j:j + 1], b[j:j + 1])[:, 0].double()
        a2, anc2 = auc(n2, t2), auc(nc2, t2)
        a2[hue], anc2[hue] = h2[hue], h2[hue]
        print(f"\nthe same held-out boxes with {extra_masks} masks (segmenter run on the boxes as detections):")
        print(f"{'attribute':20s} {'shipped':>8s} {'no cls':>6s} {'new':>6s}")
        for j in sup:
            print(f"{names[j]:20s} {float(s2[j]):8.3f} {float(anc2[j]):6.3f} {float(a2[j]):6.3f}")
        extra_metrics[f"held_out_mean_auc_scorer_{extra_masks}_masks"] = round(float(a2[sup].mean()), 4)
        print(f"mean over the same {len(sup)} attributes ({extra_masks} masks): shipped + HSV hues "
              f"{float(s2[sup].mean()):.3f}; new without the class one-hot {float(anc2[sup].mean()):.3f}; "
              f"new {float(a2[sup].mean()):.3f}")
    nz_box = float((w_box[trained] != 0).float().mean())
    print(f"non-zero weights: box {nz_box:.3%}, head {int((w_head != 0).sum())} values")

    if args.save:
        cmd = "python benchmarks/bench_attributes_training.py " + " ".join(argv or sys.argv[1:])
        meta = {"training": {"source": {"kind": "simulator", "scenes": list(TRAIN_SCENES), "train_seeds": args.train_seeds,
                                        "extra_seeds": args.extra_seeds, "frames_per_sequence": args.train_frames,
                                        "extra_frames": args.extra_frames, "frame_step": args.frame_step,
                                        "masks": list(args.train_masks), "segmenter_frame_step": args.train_mask_step,
                                        "validation_masks": list(args.val_masks), "fit_masks": list(args.fit_masks),
                                        "held_out_seeds": args.held_out_seeds, "boxes": len(train),
                                        "objects": int(len(torch.unique(train.groups))), "command": cmd},
                             "l1_strength": {n: best_box[j][1] for j, n in enumerate(names)},
                             "selection": f"per attribute, validation on training seeds >= {cut}",
                             "codebooks": "of the previous shipped model (training seeds 100-103)"},
                "metrics": {"held_out_auc_box": {n: (None if torch.isnan(a_new_box[j]) else round(float(a_new_box[j]), 4))
                                                 for j, n in enumerate(names)}}}
        meta["metrics"]["held_out_mean_auc"] = round(m_new, 4)
        meta["metrics"]["held_out_mean_auc_definition"] = ("scorer as aom map uses it: true masks, HSV hues, mask head "
                                                           f"for {len(use)} attributes")
        meta["metrics"]["held_out_mean_auc_box_alone"] = round(m_box, 4)
        model = AttributeModel(base.features, w_box, b_box, names, trained.tolist(), meta)
        head = MaskAttributeHead(w_head, b_head, names, use, fb, fm, classes=CLASSES if fc else (), meta={
            "training": {"l1_strength": {n: best_mask[j][1] for j, n in enumerate(names) if n in use},
                         "features": {n: best_mask[j][0] for j, n in enumerate(names) if n in use},
                         "command": cmd},
            "metrics": {"held_out_auc_scorer": {n: (None if torch.isnan(a_new[j]) else round(float(a_new[j]), 4))
                                                for j, n in enumerate(names)},
                        "held_out_mean_auc_scorer": round(m_new, 4), **extra_metrics}})
        if args.keep_box_model:                       # the base model's files as they are, plus the head
            import shutil

            from aom_torch.attributes.model import META_FILE, TENSORS_FILE, default_model_dir

            src = Path(args.base_model or default_model_dir()).resolve()
            Path(args.save).mkdir(parents=True, exist_ok=True)
            if src != Path(args.save).resolve():
                for name in (TENSORS_FILE, META_FILE):
                    shutil.copyfile(src / name, Path(args.save) / name)
        else:
            model.save(args.save)
        head.save(args.save)
        size = sum(f.stat().st_size for f in Path(args.save).iterdir())
        print(f"saved {args.save} ({size / 1e3:.0f} kB)")
        if args.plot:
            plot_oad_scorer(args.save, args.work, args.plot)
    return 0


def plot_oad_scorer(model_dir: Path, work: Path, out: Path) -> None:
    """Fig. 4.2 with the scorer as ``aom map`` uses it (true masks, depth and pose of the held-out
    sequence): the OAD of the most-seen held-out chair."""
    import cv2

    from aom_torch.attributes.oad import ObjectAttributeDescriptor
    from aom_torch.attributes.scorer import AttributeScorer
    from aom_torch.core.types import CameraIntrinsics, Detection, Frame
    from aom_torch.io.images import read_depth, read_rgb

    best = most_seen_held_out_chair(work)
    if best is None:
        return
    folder, meta, oid = best
    scorer = AttributeScorer(model_dir)
    oad = ObjectAttributeDescriptor(scorer.names)
    crop = None
    fx, fy, cx, cy = meta["intrinsics"]
    for fr in meta["frames"]:
        if oid not in fr["objects"]:
            continue
        img = read_rgb(folder / fr["file"])
        inst = cv2.imread(str(folder / fr["mask"]), cv2.IMREAD_UNCHANGED)
        box = fr["boxes"][fr["objects"].index(oid)]
        frame = Frame(img, read_depth(folder / fr["depth"]), CameraIntrinsics(fx, fy, cx, cy, img.shape[1], img.shape[0]),
                      np.asarray(fr["T_world_cam"]), 0.0)
        oad.update(scorer(frame, [Detection(meta["objects"][str(oid)]["class"], tuple(box))], [inst == oid + 1])[0])
        if crop is None:
            x0, y0, x1, y1 = (int(round(v)) for v in box)
            crop = img[y0:y1, x0:x1]
    _draw_oad(meta, oid, folder, crop, oad, scorer.names, out)
    print(f"OAD plot: {out}; " + ", ".join(f"{n} {v:.2f}" for n, v in zip(scorer.names, oad.values)))


if __name__ == "__main__":
    sys.exit(mask_study() if "--masks" in sys.argv[1:] else main())
