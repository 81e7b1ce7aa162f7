"""Material statistics (material.py) of every cached box, true and HCS masks; checks the HCS masks
against the cached features' fill fraction."""
import json, os, sys, time
os.environ.setdefault("OMP_NUM_THREADS", "1")
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import numpy as np, cv2
from safetensors.numpy import load_file
from aom_torch.io.images import read_rgb
from aom_torch.attributes.onnx_scorer import clamp_boxes
from training.sim_attributes import HELD_OUT_SCENES, TRAIN_SCENES
from aom_torch.attributes import mask_features as mat
tag = sys.argv[1] if len(sys.argv) > 1 else "mat"
root = Path("/tmp/aom_attr_h4/sim"); W = Path("/tmp/aom_attr_h6")
FILL = 128 + 256 + 1000 + 31
jobs = [(f"{s}_{d}", "feat", "feat_hcs") for d in (9000, 9001) for s in HELD_OUT_SCENES] + \
       [(f"{s}_{d}", "feat", "feat_hcs_s1") for d in range(100, 112) for s in TRAIN_SCENES]
t0 = time.perf_counter()
for name, ct, ch in jobs:
    f = root / name
    hp = W / "hcs_masks" / f"{name}.npz"
    if not (f / "annotations.json").is_file() or not hp.exists():
        continue
    meta = json.loads((f / "annotations.json").read_text())
    hz = np.load(hp); hm = hz["masks"]; hh, hw = hz["shape"]
    res = {"true": [], "hcs": []}
    k = 0
    for fr in meta["frames"]:
        img = read_rgb(f / fr["file"]); h, w = img.shape[:2]
        inst = cv2.imread(str(f / fr["mask"]), cv2.IMREAD_UNCHANGED)
        boxes = clamp_boxes(fr["boxes"], w, h).tolist() if fr["boxes"] else []
        tm = [inst == i + 1 for i in fr["objects"]]
        n = len(fr["objects"])
        sm = [np.unpackbits(hm[k + j])[:h * w].reshape(h, w).astype(bool) for j in range(n)]
        k += n
        if n:
            res["true"].append(mat.material_statistics(img, tm, boxes))
            res["hcs"].append(mat.material_statistics(img, sm, boxes))
            if "fills" not in res: res["fills"] = []
            res["fills"].append([float(m[int(b[1]):int(b[3]), int(b[0]):int(b[2])].mean()) for m, b in zip(sm, boxes)])
    if k == 0:
        continue
    for src, cache in (("true", ct), ("hcs", ch)):
        x = np.concatenate(res[src]); (W / f"{tag}_{src}").mkdir(exist_ok=True)
        np.save(W / f"{tag}_{src}" / f"{name}.npy", x.astype(np.float32))
    cf = load_file(str(Path("/tmp/aom_attr_h4") / ch / f"{name}.safetensors"))["mask"][:, FILL]
    fills = np.concatenate(res["fills"])
    print(f"{name} {k} boxes; hcs fill max|diff| vs cache {np.abs(cf - fills).max():.2e}; {time.perf_counter()-t0:.0f}s", flush=True)
