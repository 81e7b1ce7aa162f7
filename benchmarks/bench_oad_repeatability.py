"""Table 5.1 and Fig. 5.9 analogs: repeatability and stability of an object's OAD.

The same simulated room and camera path is rendered ``--trials`` times with different noise
seeds (sensor noise, detector jitter, misses and false positives: ``noise_seed``), and each
trial is mapped with the full pipeline (HCS segmentation, the shipped attribute model, the
mapper). For the ground-truth object ``--object`` (default: the chair seen most often) the
map object nearest its centre is taken; its OAD after at most ``--observations`` observations
is compared across trials: mean and standard deviation per attribute (Table 5.1; the
dissertation's largest standard deviation was 0.025 over 5 trials of 100 observations).
Fig. 5.9 analog: the running OAD (eq. 4.8) of that object over its observations in every
trial, saved as ``docs/mapping/fig_5_9_oad_stability.png``.

Usage::

    python benchmarks/bench_oad_repeatability.py                 # 5 trials, 120 frames, 640x480
    python benchmarks/bench_oad_repeatability.py --trials 3 --frames 60
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def run_trial(seq_dir: Path, cfg):
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.mapper import Mapper
    from aom_torch.mapping.pipeline import build_map, load_scorer, make_segmenter

    seq = TumSequence(seq_dir)
    k = seq[0].intrinsics
    index = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, k.width, k.height)
    mapper = Mapper(cfg)
    history: list[tuple[object, np.ndarray]] = []
    add = mapper.add

    def recording_add(obs):
        obj = add(obs)
        if obs.attributes is not None:
            history.append((obj, np.asarray(obs.attributes, dtype=float)))
        return obj

    mapper.add = recording_add  # type: ignore[method-assign]
    build_map(seq, lambda f: index.for_timestamp(f.timestamp), make_segmenter("hcs", cfg), cfg, mapper=mapper,
              scorer=load_scorer(cfg, required=True), progress=False)
    return mapper, history


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="default")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--object", type=int, default=None, help="ground-truth object id (default: most detected chair)")
    ap.add_argument("--observations", type=int, default=100)
    ap.add_argument("--png", default=str(ROOT / "docs" / "mapping" / "fig_5_9_oad_stability.png"))
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)

    from aom_torch.config import load_config
    from aom_torch.sim import generate_sequence

    cfg = load_config(None)
    names = list(cfg.general.attributes)
    finals, curves = [], []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        target = None
        for trial in range(args.trials):
            seq_dir = generate_sequence(Path(tmp) / f"t{trial}", scene=args.scene, seed=args.seed,
                                        num_frames=args.frames, width=args.width, height=args.height,
                                        progress=False, noise_seed=trial)
            gt = json.loads((seq_dir / "groundtruth.json").read_text())
            if target is None:
                if args.object is not None:
                    target = next(o for o in gt["objects"] if o["id"] == args.object)
                else:
                    counts: dict[int, int] = {}
                    for f in gt["frames"]:
                        for d in f["detections"]:
                            if d.get("object") is not None and d["class"] == "chair":
                                counts[d["object"]] = counts.get(d["object"], 0) + 1
                    oid = max(counts, key=counts.get)
                    target = next(o for o in gt["objects"] if o["id"] == oid)
            centre = np.asarray(target["box"]["center"])
            mapper, history = run_trial(seq_dir, cfg)
            cands = [o for o in mapper.amap.objects if o.class_name == target["class"] and o.current_box() is not None]
            obj = min(cands, key=lambda o: float(np.linalg.norm(o.current_box().center - centre)))
            # observations of the objects merged into `obj` count too: follow the merge log
            members = {obj.id} | {m.absorbed for m in mapper.merges if m.kept == obj.id}
            seq_p = np.array([p for o, p in history if o.id in members])[: args.observations]
            running = np.cumsum(seq_p, 0) / np.arange(1, len(seq_p) + 1)[:, None]   # eq. 4.8
            finals.append(running[-1])
            curves.append(running)
            err = float(np.linalg.norm(obj.current_box().center - centre))
            print(f"trial {trial}: object {obj.id} ({len(seq_p)} observations used, {obj.number_of_observations} "
                  f"in the map), centre error {err:.3f} m")
    finals = np.array(finals)
    mean, std = finals.mean(0), finals.std(0)
    print(f"\nTable 5.1 analog: OAD of ground-truth {target['class']} #{target['id']} over {args.trials} trials "
          f"(noise seeds 0..{args.trials - 1}), at most {args.observations} observations each")
    print(f"{'attribute':<20}{'mean':>8}{'std':>8}")
    for n, m, s in zip(names, mean, std):
        print(f"{n:<20}{m:>8.4f}{s:>8.4f}")
    worst = int(np.argmax(std))
    print(f"largest std: {std[worst]:.4f} ({names[worst]}); goal <= 0.025 (dissertation's Table 5.1: <= 0.025)")
    print(f"wall time {time.perf_counter() - t0:.0f} s")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        top = np.argsort(-mean)[:6]
        fig, ax = plt.subplots(figsize=(7, 4.5))
        colours = plt.cm.tab10(np.arange(len(top)))
        for c, j in zip(colours, top):
            for t, cur in enumerate(curves):
                ax.plot(np.arange(1, len(cur) + 1), cur[:, j], color=c, alpha=0.6, lw=1,
                        label=names[j] if t == 0 else None)
        ax.set_xlabel("observations")
        ax.set_ylabel("OAD value (running mean, eq. 4.8)")
        ax.set_ylim(0, 1)
        ax.set_title(f"Fig. 5.9 analog: OAD of {target['class']} #{target['id']}, {args.trials} trials")
        ax.legend(fontsize=8, ncol=2)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        Path(args.png).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.png, dpi=110)
        print(f"figure: {args.png}")
    if args.json:
        Path(args.json).write_text(json.dumps({"names": names, "mean": mean.tolist(), "std": std.tolist()}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
