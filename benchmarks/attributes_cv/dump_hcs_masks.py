"""HCS masks (make_segmenter("hcs", Config()), as aom map) of every box of the training (100-111) and
held-out (9000-9001) sequences, cached as packed bits per sequence (same box order as cached_features)."""
import json, os, sys, time
os.environ.setdefault("OMP_NUM_THREADS", "1")
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import numpy as np
import torch; torch.set_num_threads(1)
from aom_torch.config import Config
from aom_torch.mapping.pipeline import make_segmenter
from aom_torch.core.types import CameraIntrinsics, Frame, make_detection
from aom_torch.io.images import read_depth, read_rgb
from training.sim_attributes import HELD_OUT_SCENES, TRAIN_SCENES
seg = make_segmenter("hcs", Config())
root = Path("/tmp/aom_attr_h4/sim"); out = Path("/tmp/aom_attr_h6/hcs_masks"); out.mkdir(exist_ok=True)
jobs = [f"{s}_{d}" for d in (9000, 9001) for s in HELD_OUT_SCENES] + [f"{s}_{d}" for d in range(100, 112) for s in TRAIN_SCENES]
for name in jobs:
    f = root / name
    p = out / f"{name}.npz"
    if not (f / "annotations.json").is_file() or p.exists():
        continue
    t = time.perf_counter()
    meta = json.loads((f / "annotations.json").read_text())
    ms = []
    for fr in meta["frames"]:
        img = read_rgb(f / fr["file"]); depth = read_depth(f / fr["depth"])
        h, w = img.shape[:2]
        frame = Frame(img, depth, CameraIntrinsics(*meta["intrinsics"], w, h), np.asarray(fr["T_world_cam"]), 0.0)
        dets = [make_detection(meta["objects"][str(i)]["class"], b, 1.0, w, h) for i, b in zip(fr["objects"], fr["boxes"])]
        for m in seg.segment(frame, dets):
            ms.append(np.packbits(np.asarray(m, bool)))
    np.savez_compressed(p, masks=np.array(ms) if ms else np.zeros((0, 0), np.uint8), shape=np.array([h, w]))
    print(f"{name} {len(ms)} boxes {time.perf_counter()-t:.1f}s", flush=True)
