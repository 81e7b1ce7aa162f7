"""Held-out AUC of a model folder as AttributeScorer uses it (box model, mask head for its `use`, HSV hues),
from the cached features of the held-out sequences: true masks (feat) and HCS masks (feat_hcs)."""
import sys
sys.path.insert(0, "/work/main")
import torch; torch.set_num_threads(1)
from pathlib import Path
from aom_torch.attributes.colour import COLOUR_NAMES, fractions_to_probabilities
from aom_torch.attributes.model import load_attribute_model
from aom_torch.attributes.pooling import MaskAttributeHead
from aom_torch.config import Config
from training.mask_attributes import cached_features, sequence_classes
from training.metrics import roc_auc
from training.sim_attributes import HELD_OUT_SCENES
folder = Path(sys.argv[1]); work = Path("/tmp/aom_attr_h4")
names = tuple(Config().general.attributes)
m = load_attribute_model(folder); head = MaskAttributeHead.load(folder, m.features)
res = {}
for cache in ("feat", "feat_hcs"):
    xb, xm, lab, kn, cls = [], [], [], [], []
    for d in (9000, 9001):
        for sc in HELD_OUT_SCENES:
            f = work / "sim" / f"{sc}_{d}"
            from safetensors.torch import load_file as _lf; import numpy as _np
            p = _lf(str(work / cache / f"{sc}_{d}.safetensors")); p["known"] = p["known"].bool()
            p["mask"] = torch.cat([p["mask"], torch.from_numpy(_np.load(f"/tmp/aom_attr_h6/mat_{'true' if cache == 'feat' else 'hcs'}/{sc}_{d}.npy"))], 1) if len(p["box"]) else p["mask"]
            if len(p["box"]):
                xb.append(p["box"]); xm.append(p["mask"]); lab.append(p["labels"]); kn.append(p["known"])
                cls += sequence_classes(f)
    xb, xm, lab, kn = map(torch.cat, (xb, xm, lab, kn))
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
    res[cache] = roc_auc(z, lab, kn)
    n_boxes = len(xb)
trained = torch.tensor(m.trained)
ok = trained & ~torch.isnan(res["feat"]) & ~torch.isnan(res["feat_hcs"])
print(f"{folder}: {n_boxes} held-out boxes; head use: {list(head.use) if head else None}")
print(f"{'attribute':20s} {'true':>6s} {'hcs':>6s}")
for j, n in enumerate(names):
    if ok[j]:
        print(f"{n:20s} {float(res['feat'][j]):6.3f} {float(res['feat_hcs'][j]):6.3f}")
print(f"mean over {int(ok.sum())}: true masks {float(res['feat'][ok].mean()):.4f}, hcs masks {float(res['feat_hcs'][ok].mean()):.4f}")
