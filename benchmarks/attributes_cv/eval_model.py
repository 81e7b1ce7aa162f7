"""Held-out accuracy of model folders as AttributeScorer uses them (box model, mask head for its `use`,
HSV hues), from the cached features of the held-out sequences: true masks (feat) and HCS masks (feat_hcs).

Per attribute: the box-level ROC-AUC, and two object-level figures closer to what `aom query` needs,
with each object's OAD taken as the mean of its boxes' probabilities (the map's running mean):
the object-level AUC, and the same-class pair accuracy -- over every pair of held-out objects of one
class and one sequence that differ on the attribute, the fraction whose OAD orders them right (a
tie counts a half).

    python benchmarks/attributes_cv/eval_model.py aom_torch/models/attributes_sim [MORE FOLDERS] \
        --held-out-seeds 9000-9005
"""
import argparse, os, sys
os.environ.setdefault("OMP_NUM_THREADS", "1")
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import numpy as np, torch; torch.set_num_threads(1)
from aom_torch.attributes.colour import COLOUR_NAMES, fractions_to_probabilities
from aom_torch.attributes.model import load_attribute_model
from aom_torch.attributes.pooling import MaskAttributeHead
from aom_torch.config import Config
from training.mask_attributes import sequence_classes
from training.metrics import roc_auc
from training.sim_attributes import HELD_OUT_SCENES
from benchmarks.attributes_cv.common import W4, W6, cached_sequences, seed_range

ap = argparse.ArgumentParser()
ap.add_argument("folders", nargs="+", type=Path)
ap.add_argument("--held-out-seeds", default="9000-9001", help="A-B (inclusive)")
args = ap.parse_args()
seeds = seed_range(args.held_out_seeds)
names = tuple(Config().general.attributes)

data = {}
for cache, src in (("feat", "true"), ("feat_hcs", "hcs")):
    xb, xm, lab, kn, cls, grp = [], [], [], [], [], []
    for name, t in cached_sequences(HELD_OUT_SCENES, seeds, cache):
        t = {k: torch.from_numpy(v) for k, v in t.items()}
        xb.append(t["box"]); lab.append(t["labels"]); kn.append(t["known"].bool()); grp.append(t["groups"])
        xm.append(torch.cat([t["mask"], torch.from_numpy(np.load(W6 / f"mat_{src}" / f"{name}.npy"))], 1))
        cls += sequence_classes(W4 / "sim" / name)
    data[src] = (torch.cat(xb), torch.cat(xm), torch.cat(lab), torch.cat(kn), cls, torch.cat(grp))


def probabilities(m, head, xb, xm, cls):
    z = torch.sigmoid(xb @ m.weight.t() + m.bias).double()
    if head is not None:
        ph = head.probabilities(xb, xm, cls).double()
        for n in head.use:
            z[:, names.index(n)] = ph[:, head.names.index(n)]
    at = sum(m.features.sizes)
    hsv = torch.from_numpy(fractions_to_probabilities(xm[:, at:at + 10].double().numpy()))
    for n in COLOUR_NAMES[:6]:
        if n in names:
            z[:, names.index(n)] = hsv[:, COLOUR_NAMES.index(n)]
    return z


def object_level(z, lab, kn, cls, grp):
    """Per object (group): mean probability, label, known, class, sequence key."""
    g = grp.numpy(); ug, inv = np.unique(g, return_inverse=True)
    cnt = np.bincount(inv).astype(float)
    oad = np.stack([np.bincount(inv, weights=z[:, j].numpy()) / cnt for j in range(z.shape[1])], 1)
    first = np.array([np.flatnonzero(inv == i)[0] for i in range(len(ug))])
    return oad, lab.numpy()[first], kn.numpy()[first], [cls[i] for i in first], ug // 1000


def pair_accuracy(oad, y, k, ocls, seq):
    acc = np.full(oad.shape[1], np.nan); npairs = np.zeros(oad.shape[1], int)
    for j in range(oad.shape[1]):
        s, n = 0.0, 0
        for a in range(len(oad)):
            for b in range(len(oad)):
                if (seq[a] == seq[b] and ocls[a] == ocls[b] and k[a, j] and k[b, j] and y[a, j] == 1 and y[b, j] == 0):
                    n += 1
                    s += 1.0 if oad[a, j] > oad[b, j] else 0.5 if oad[a, j] == oad[b, j] else 0.0
        if n:
            acc[j], npairs[j] = s / n, n
    return acc, npairs


for folder in args.folders:
    m = load_attribute_model(folder); head = MaskAttributeHead.load(folder, m.features)
    res = {}
    for src, (xb, xm, lab, kn, cls, grp) in data.items():
        z = probabilities(m, head, xb, xm, cls)
        oad, y, k, ocls, seq = object_level(z, lab, kn, cls, grp)
        res[src] = (roc_auc(z, lab, kn), roc_auc(torch.from_numpy(oad), torch.from_numpy(y), torch.from_numpy(k)),
                    *pair_accuracy(oad, y, k, ocls, seq))
    ok = torch.tensor(m.trained) & ~torch.isnan(res["true"][0]) & ~torch.isnan(res["hcs"][0])
    nb, no = len(data["hcs"][0]), len(np.unique(data["hcs"][5].numpy()))
    print(f"\n{folder}: {nb} held-out boxes, {no} objects (seeds {args.held_out_seeds}); head use: {len(head.use) if head else 0}")
    print(f"{'attribute':20s} {'box true':>8s} {'box hcs':>8s} {'obj hcs':>8s} {'pairs hcs':>9s} {'n':>4s}")
    for j, n in enumerate(names):
        if ok[j]:
            pa, npair = res["hcs"][2][j], res["hcs"][3][j]
            print(f"{n:20s} {float(res['true'][0][j]):8.3f} {float(res['hcs'][0][j]):8.3f} {float(res['hcs'][1][j]):8.3f} "
                  f"{pa:9.3f} {npair:4d}" if npair else f"{n:20s} {float(res['true'][0][j]):8.3f} {float(res['hcs'][0][j]):8.3f} {float(res['hcs'][1][j]):8.3f} {'-':>9s} {0:4d}")
    okn = ok.numpy()
    po = res["hcs"][2][okn]; wpairs = res["hcs"][3][okn]
    sel = wpairs > 0
    print(f"mean over {int(ok.sum())}: box AUC true {float(res['true'][0][ok].mean()):.4f}, hcs {float(res['hcs'][0][ok].mean()):.4f}; "
          f"object AUC hcs {float(np.nanmean(res['hcs'][1][ok].numpy())):.4f}; same-class pairs hcs: mean {po[sel].mean():.4f} "
          f"over {int(sel.sum())} attributes, pooled {float((po[sel] * wpairs[sel]).sum() / wpairs[sel].sum()):.4f} of {int(wpairs.sum())} pairs")
