"""Grouped 4-fold cross-validated per-attribute choice over the training seeds (fit on true masks,
validate on the HCS masks of the left-out fold), refit on all training seeds, held-out table.

``--train-seeds 100-127`` takes more seeds (rendered by ``render_extract.py``); default 100-111."""
import argparse, os, sys, time
os.environ.setdefault("OMP_NUM_THREADS", "1")
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import numpy as np, torch
from aom_torch.attributes.colour import COLOUR_NAMES, fractions_to_probabilities
from aom_torch.attributes.model import load_attribute_model
from aom_torch.config import Config
from aom_torch.core.classes import CLASSES
from training.attribute_data import AttributeFeatureSet
from training.mask_attributes import class_one_hot, fit_logistic, scores, sequence_classes
from training.metrics import roc_auc
from training.sim_attributes import HELD_OUT_SCENES, TRAIN_SCENES
from benchmarks.attributes_cv.common import W4, W6, cached_sequences, seed_range

ap = argparse.ArgumentParser()
ap.add_argument("--mat", default=None, help="material feature tag (folder /tmp/aom_attr_h6/<tag>_true|hcs)")
ap.add_argument("--alphas", type=float, nargs="+", default=[3e-4, 1e-4])
ap.add_argument("--cands", nargs="+", default=["box", "class", "classmat"])
ap.add_argument("--folds", type=int, default=4)
ap.add_argument("--fold-seed", type=int, default=0, help="generator seed of the fold assignment")
ap.add_argument("--max-steps", type=int, default=3000)
ap.add_argument("--out", type=Path, required=True)
ap.add_argument("--threads", type=int, default=1, help="torch threads")
ap.add_argument("--train-seeds", default="100-111", help="A-B (inclusive)")
ap.add_argument("--held-out-seeds", default="9000-9001", help="A-B (inclusive), reporting only")
args = ap.parse_args()
torch.set_num_threads(args.threads)
names = tuple(Config().general.attributes)
base = load_attribute_model("/tmp/aom_attr_h4/old_shipped")
fb = base.features.feature_size
at = sum(base.features.sizes)
hue = [names.index(n) for n in COLOUR_NAMES[:6] if n in names]

def load(scenes, seeds, cache, src):
    X, L, K, G, C, M = [], [], [], [], [], []
    for name, t in cached_sequences(scenes, seeds, cache):
        X.append(np.concatenate([t["box"], t["mask"]], 1)); L.append(t["labels"]); K.append(t["known"].astype(bool))
        G.append(t["groups"]); C += sequence_classes(W4 / "sim" / name)
        if args.mat:
            M.append(np.load(W6 / f"{args.mat}_{src}" / f"{name}.npy"))
    X = np.concatenate(X)
    parts = [torch.from_numpy(X)]
    if args.mat:
        parts.append(torch.from_numpy(np.concatenate(M)))
    parts.append(class_one_hot(C, CLASSES))
    return AttributeFeatureSet(torch.cat(parts, 1).float(), torch.from_numpy(np.concatenate(L)).float(),
                               torch.from_numpy(np.concatenate(K)), torch.from_numpy(np.concatenate(G)).long(), names)

seeds = seed_range(args.train_seeds)
tr_true = load(TRAIN_SCENES, seeds, "feat", "true")
tr_hcs = load(TRAIN_SCENES, seeds, "feat_hcs_s1", "hcs")
ho = seed_range(args.held_out_seeds)
te = {"true": load(HELD_OUT_SCENES, ho, "feat", "true"), "hcs": load(HELD_OUT_SCENES, ho, "feat_hcs", "hcs")}
assert torch.equal(tr_true.groups, tr_hcs.groups) and torch.equal(tr_true.labels, tr_hcs.labels)
fm = 1439  # the cached mask features (version-1 pooling: histograms, appearance, shape)
fmat = tr_true.features.shape[1] - fb - fm - len(CLASSES)
F = tr_true.features.shape[1]
# columns: [box fb | mask fm | mat fmat | class]
box_c = torch.arange(fb); mask_c = torch.arange(fb, fb + fm); mat_c = torch.arange(fb + fm, fb + fm + fmat)
cls_c = torch.arange(F - len(CLASSES), F)
colsets = {"box": box_c, "head": torch.cat([box_c, mask_c]), "class": torch.cat([box_c, mask_c, cls_c]),
           "classmat": torch.cat([box_c, mask_c, mat_c, cls_c]), "mat": torch.cat([box_c, mask_c, mat_c])}
print(f"train {len(tr_true)} boxes, F={F} (box {fb}, mask {fm}, mat {fmat}, classes {len(CLASSES)})", flush=True)

# folds: per training scene type, its seeds permuted (fixed rng) and dealt to the folds
rng = np.random.default_rng(args.fold_seed)
# group ids encode scene and seed (object_group); fold by (seed, scene) sequence
grp = tr_true.groups.numpy()
seqkey = grp // 1000
uniq = np.unique(seqkey)
fold_of_seq = {}
perm = {}
for sc_key in np.unique(uniq % 1000):
    seqs = [u for u in uniq if u % 1000 == sc_key]
    seqs = [seqs[i] for i in rng.permutation(len(seqs))]
    for i, u in enumerate(seqs):
        fold_of_seq[u] = i % args.folds
fold = np.array([fold_of_seq[u] for u in seqkey])
print("fold sizes", np.bincount(fold), flush=True)

def sub(data, idx, cols):
    return AttributeFeatureSet(data.features[idx][:, cols], data.labels[idx], data.known[idx], data.groups[idx], names)

cv = {}
t0 = time.perf_counter()
for k in range(args.folds):
    fi = torch.from_numpy(np.flatnonzero(fold != k)); vi = torch.from_numpy(np.flatnonzero(fold == k))
    for a in args.alphas:
        for c in args.cands:
            w, b, _, sec = fit_logistic(sub(tr_true, fi, colsets[c]), a, args.max_steps)
            v = sub(tr_hcs, vi, colsets[c])
            cv.setdefault((c, a), []).append(roc_auc(scores(v.features, w, b), v.labels, v.known).double())
            print(f"fold {k} {c} {a:g}: val AUC {np.nanmean(cv[(c, a)][-1].numpy()):.4f} ({sec:.0f} s, {time.perf_counter()-t0:.0f} s)", flush=True)
mean_cv = {key: torch.from_numpy(np.nanmean(torch.stack(v).numpy(), 0)) for key, v in cv.items()}
for key, v in mean_cv.items():
    print(f"CV mean {key}: {np.nanmean(v.numpy()):.4f}")
allkeys = list(mean_cv)
variants = {"nomat": [k for k in allkeys if k[0] != "classmat"], "all": allkeys}
saved = {}
for vname, keys in variants.items():
    print(f"\n=== variant {vname}: candidates {keys}")
    tab = torch.stack([torch.nan_to_num(mean_cv[k], nan=-1) for k in keys])
    best_box = [max([k for k in keys if k[0] == "box"], key=lambda kk: float(torch.nan_to_num(mean_cv[kk][j], nan=-1))) for j in range(len(names))]
    best_head = [max([k for k in keys if k[0] != "box"], key=lambda kk: float(torch.nan_to_num(mean_cv[kk][j], nan=-1))) for j in range(len(names))]
    use = [n for j, n in enumerate(names) if j not in hue and float(torch.nan_to_num(mean_cv[best_head[j]][j], nan=-1)) > float(torch.nan_to_num(mean_cv[best_box[j]][j], nan=-1))]
    print("use", use)
    for j, n in enumerate(names):
        print(f"  {n:20s} " + " ".join(f"{k[0]}{k[1]:g}={float(mean_cv[k][j]):.3f}" for k in keys) + f"  -> {best_head[j] if n in use else 'box'}")
    # refit the chosen head candidates on all training boxes (true masks)
    fits = {}
    for key in sorted(set(best_head[j] for j, n in enumerate(names) if n in use)):
        fits[key] = fit_logistic(sub(tr_true, torch.arange(len(tr_true)), colsets[key[0]]), key[1], args.max_steps)
        print(f"refit {key}: {fits[key][3]:.0f} s", flush=True)
    w_head, b_head = torch.zeros(len(names), F), torch.zeros(len(names))
    for j, n in enumerate(names):
        if n in use:
            w, b, _, _ = fits[best_head[j]]
            w_head[j, colsets[best_head[j][0]]] = w[j]; b_head[j] = b[j]
    res = {}
    for src, t in te.items():
        z = scores(t.features[:, :fb], base.weight, base.bias).double()
        zh = scores(t.features, w_head, b_head).double()
        for j, n in enumerate(names):
            if n in use:
                z[:, j] = zh[:, j]
        hsv = torch.from_numpy(fractions_to_probabilities(t.features[:, fb + at:fb + at + 10].double().numpy()))
        for j in hue:
            z[:, j] = hsv[:, COLOUR_NAMES.index(names[j])]
        res[src] = roc_auc(z, t.labels, t.known)
    ok = torch.tensor(base.trained) & ~torch.isnan(res["true"]) & ~torch.isnan(res["hcs"])
    print(f"{'attribute':20s} {'true':>6s} {'hcs':>6s} choice")
    for j, n in enumerate(names):
        if ok[j]:
            print(f"{n:20s} {float(res['true'][j]):6.3f} {float(res['hcs'][j]):6.3f} {best_head[j] if n in use else 'box'}")
    print(f"held-out mean over {int(ok.sum())}: true {float(res['true'][ok].mean()):.4f}, hcs {float(res['hcs'][ok].mean()):.4f}")
    cvsel = [float(mean_cv[best_head[j] if n in use else best_box[j]][j]) for j, n in enumerate(names) if j not in hue and not torch.isnan(mean_cv[best_box[j]][j])]
    print(f"CV mean of the per-attribute choice (non-hue attributes): {np.mean(cvsel):.4f}")
    saved[vname] = {"w_head": w_head.clone(), "b_head": b_head.clone(), "use": use, "best_head": best_head, "best_box": best_box, "res": res}
args.out.mkdir(parents=True, exist_ok=True)
torch.save({"variants": saved, "mean_cv": mean_cv, "cv": cv, "fb": fb, "fm": fm, "fmat": fmat,
            "train_seeds": args.train_seeds, "held_out_seeds": args.held_out_seeds, "train_boxes": len(tr_true)}, args.out / "result.pt")
