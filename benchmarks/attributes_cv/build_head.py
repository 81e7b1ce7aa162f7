"""Write the model folder: the shipped box model unchanged + the mask head of cv_mask_head.py's variant.

    python benchmarks/attributes_cv/build_head.py CV_DIR all BASE_MODEL_FOLDER OUT [HELD_OUT_SEEDS]
"""
import shutil, sys
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.attributes_cv.common import seed_range
import torch
from aom_torch.attributes.pooling import MaskAttributeHead, mask_feature_size
from aom_torch.attributes.model import load_attribute_model
from aom_torch.config import Config
from aom_torch.core.classes import CLASSES
res, variant, base, out = Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3]), Path(sys.argv[4])
r = torch.load(res / "result.pt", weights_only=False)
v = r["variants"][variant]
names = tuple(Config().general.attributes)
m = load_attribute_model(base)
fb, fm = m.features.feature_size, mask_feature_size(m.features)
assert r["fb"] == fb and r["fm"] + r["fmat"] == fm, (r["fb"], r["fm"], r["fmat"], fm)
out.mkdir(parents=True, exist_ok=True)
for f in ("attributes.safetensors", "attributes.yaml", "attributes_box_stage.onnx"):
    if (base / f).is_file():
        shutil.copyfile(base / f, out / f)
use = v["use"]
seeds = r.get("train_seeds", "100-111")
held = sys.argv[5] if len(sys.argv) > 5 else r.get("held_out_seeds", "9000-9001")   # of cv_mask_head.py
cmd = (f"python benchmarks/attributes_cv/cv_mask_head.py --mat mat --train-seeds {seeds} --out <dir> (4 grouped folds over seeds {seeds}, "
       "fit on true masks, validate on HCS masks); benchmarks/attributes_cv/build_head.py <dir> all <base> <out>")
ok = torch.tensor(m.trained) & ~torch.isnan(v["res"]["true"]) & ~torch.isnan(v["res"]["hcs"])
head = MaskAttributeHead(v["w_head"], v["b_head"], names, use, fb, fm, classes=CLASSES, meta={
    "training": {"l1_strength": {n: float(v["best_head"][j][1]) for j, n in enumerate(names) if n in use},
                 "features": {n: v["best_head"][j][0] for j, n in enumerate(names) if n in use},
                 "selection": f"per attribute: mean ROC-AUC over 4 folds of the training seeds {seeds} (per room type "
                              f"the {len(seed_range(seeds))} seeds dealt to the folds), fitted on the simulator's masks, validated on the HCS "
                              "segmenter's masks of the left-out fold; refitted on all training boxes (true masks)",
                 "cv_auc": {n: round(float(r["mean_cv"][v["best_head"][j]][j]), 4) for j, n in enumerate(names) if n in use},
                 "command": cmd},
    "metrics": {"held_out_auc_scorer": {n: (None if torch.isnan(v["res"]["true"][j]) else round(float(v["res"]["true"][j]), 4)) for j, n in enumerate(names)},
                "held_out_mean_auc_scorer": round(float(v["res"]["true"][ok].mean()), 4),
                "held_out_mean_auc_scorer_hcs_masks": round(float(v["res"]["hcs"][ok].mean()), 4),
                "held_out_mean_auc_definition": f"scorer as aom map uses it (box model, mask head for {len(use)} attributes, "
                                                f"HSV hues), {int(ok.sum())} attributes with support, seeds {held}",
                "held_out_auc_scorer_hcs_masks": {n: (None if torch.isnan(v["res"]["hcs"][j]) else round(float(v["res"]["hcs"][j]), 4)) for j, n in enumerate(names)}}})
head.save(out)
print("saved", out, "use", len(use), "nonzero", int((v["w_head"] != 0).sum()))
