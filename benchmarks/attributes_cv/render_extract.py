"""Render more training sequences and cache their features in the study's layout (issue 7's search
needed better material OADs; the fourth pass had seeds 100-111 only).

For every (training room type, seed): render 20 frames with masks into ``/tmp/aom_attr_h4/sim``
(``training.sim_attributes.render_sequence``), compute the box and mask-pooled features with the
simulator's masks and with the HCS segmenter's (``pooling.pooled_features``, as ``aom map``), and
write them split as the older study files are: ``feat/`` and ``feat_hcs_s1/`` (box + the first
1439 mask columns, the version-1 pooling) and ``/tmp/aom_attr_h6/mat_true|mat_hcs/`` (the 23
material statistics, the last columns). ``--worker i/n`` takes every n-th job. ``--held-out`` renders held-out sequences instead (every room
type with the corridor, 30 frames, HCS features in ``feat_hcs/``), as the seeds 9000-9001 of the study.

    python benchmarks/attributes_cv/render_extract.py --seeds 112-123 --worker 0/2
"""
import argparse, os, sys, time
os.environ.setdefault("OMP_NUM_THREADS", "1")
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import numpy as np, torch; torch.set_num_threads(1)
from safetensors.torch import save_file
from aom_torch.attributes.mask_features import MATERIAL_SIZE
from aom_torch.attributes.model import load_attribute_model
from aom_torch.config import Config
from aom_torch.core.errors import InputError
from aom_torch.mapping.pipeline import make_segmenter
from training.mask_attributes import sequence_features
from training.sim_attributes import HELD_OUT_SCENES, RenderSettings, TRAIN_SCENES, render_sequence
from benchmarks.attributes_cv.common import W4, W6, seed_range

ap = argparse.ArgumentParser()
ap.add_argument("--seeds", default="112-123", help="A-B (inclusive)")
ap.add_argument("--worker", default="0/1", help="i/n: this process takes jobs i, i+n, ...")
ap.add_argument("--frames", type=int, default=None, help="frames per sequence (20; 30 with --held-out)")
ap.add_argument("--held-out", action="store_true", help="held-out room types and feature folders")
args = ap.parse_args()
i, n = (int(x) for x in args.worker.split("/"))
cfg = Config()
names = tuple(cfg.general.attributes)
feats = load_attribute_model().features
seg = make_segmenter("hcs", cfg)
scenes = HELD_OUT_SCENES if args.held_out else TRAIN_SCENES
frames = args.frames or (30 if args.held_out else 20)
hcs_cache = "feat_hcs" if args.held_out else "feat_hcs_s1"
jobs = [(s, d) for d in seed_range(args.seeds) for s in scenes][i::n]
t0 = time.perf_counter()
for s, d in jobs:
    name = f"{s}_{d}"
    if (W6 / "mat_hcs" / f"{name}.npy").is_file():
        continue
    t = time.perf_counter()
    try:
        f = render_sequence(W4 / "sim", s, d, RenderSettings(frames=frames, save_masks=True))
    except InputError as e:
        print(f"skip {name}: {e}", flush=True)
        continue
    tr = time.perf_counter() - t
    for src, cache, seg_ in (("true", "feat", None), ("hcs", hcs_cache, seg)):
        x = sequence_features(f, feats, names, 1, seg_)
        m = x["mask"]
        out = {k: (v.to(torch.uint8) if k == "known" else v.contiguous()) for k, v in x.items()}
        out["mask"] = m[:, :m.shape[1] - MATERIAL_SIZE].contiguous()
        (W4 / cache).mkdir(exist_ok=True)
        save_file(out, str(W4 / cache / f"{name}.safetensors"))
        (W6 / f"mat_{src}").mkdir(exist_ok=True)
        np.save(W6 / f"mat_{src}" / f"{name}.npy", m[:, m.shape[1] - MATERIAL_SIZE:].numpy().astype(np.float32))
    print(f"{name} {len(x['box'])} boxes render {tr:.0f}s total {time.perf_counter()-t:.0f}s "
          f"({time.perf_counter()-t0:.0f}s)", flush=True)
