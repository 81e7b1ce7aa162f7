"""Memory and latency of a long mapping run: RSS and frame time every ``--every`` frames.

Renders a long simulated sequence (default scene, ``--frames`` frames) and maps it with the
full pipeline, printing the resident set size (``/proc/self/statm``), the map size and the
median frame latency of each block of frames: once the objects are modelled, RSS should stop
growing (observations are purged at every refit; only model voxels and view geometry stay).

Usage::

    python benchmarks/bench_map_memory.py --frames 2000 --width 320 --height 240
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aom_torch.core.memory import rss_mb  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--every", type=int, default=200)
    ap.add_argument("--seq", help="an existing simulated sequence")
    args = ap.parse_args(argv)
    from aom_torch.config import load_config
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.pipeline import build_map, load_scorer, make_segmenter
    from aom_torch.sim import generate_sequence

    cfg = load_config(None)
    with tempfile.TemporaryDirectory() as tmp:
        seq_dir = Path(args.seq) if args.seq else generate_sequence(
            Path(tmp) / "long", scene="default", seed=2, num_frames=args.frames, width=args.width,
            height=args.height, progress=False)
        seq = TumSequence(seq_dir)
        k = seq[0].intrinsics
        index = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, k.width, k.height)
        stamps, rows = [], []
        mapper_box = {}

        def frames():
            last = time.perf_counter()
            for i, f in enumerate(seq):
                yield f
                now = time.perf_counter()
                stamps.append(now - last)
                last = now
                if (i + 1) % args.every == 0:
                    m = mapper_box.get("m")
                    pts = sum(len(o.model.points) for o in m.amap.objects) if m else 0
                    rows.append((i + 1, rss_mb(), statistics.median(stamps[-args.every:]) * 1000,
                                 sorted(stamps[-args.every:])[int(0.99 * args.every) - 1] * 1000, pts))
                    print(f"frame {i + 1:6d}  RSS {rows[-1][1]:7.1f} MB  p50 {rows[-1][2]:6.1f} ms  "
                          f"p99 {rows[-1][3]:6.1f} ms  model points {pts}", flush=True)

        from aom_torch.mapping.mapper import Mapper

        mapper = Mapper(cfg)
        mapper_box["m"] = mapper
        build_map(frames(), lambda f: index.for_timestamp(f.timestamp), make_segmenter("hcs", cfg), cfg,
                  mapper=mapper, scorer=load_scorer(cfg), progress=False, stairs=True)
        if len(rows) >= 2:
            print(f"RSS at frame {rows[0][0]}: {rows[0][1]:.1f} MB, at frame {rows[-1][0]}: {rows[-1][1]:.1f} MB "
                  f"({100 * (rows[-1][1] / rows[0][1] - 1):+.1f} %); objects {len(mapper.amap.objects)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
