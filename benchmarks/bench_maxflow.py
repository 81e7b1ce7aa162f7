"""The compiled max-flow (``aom_torch.segmentation.bk``) against PyMaxflow on a sequence's boxes.

Every detection box of every ``--step``-th frame is segmented by the HCS segmenter as ``aom map``
does (terms, cut, refinement recut); each cut and recut is solved by both implementations from the
same terms, the masks are compared pixel for pixel and both are timed (alternating, one process,
one thread). Prints the counts of differing boxes and pixels and the times, all boxes and those
larger than ``--big`` pixels.

Usage::

    python benchmarks/bench_maxflow.py --seq /tmp/dining1 --step 10
    python benchmarks/bench_maxflow.py --seq /tmp/demo/sequence --step 3 --json out.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seq", required=True, help="a TUM sequence with detections.jsonl (aom sim / aom demo output)")
    ap.add_argument("--step", type=int, default=10, help="every step-th frame")
    ap.add_argument("--big", type=int, default=60000, help="pixels of a 'big' box")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args(argv)

    from tqdm import tqdm

    import aom_torch.segmentation.mrf as mrf
    from aom_torch.config import load_config
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.pipeline import make_segmenter
    from aom_torch.segmentation import bk
    from aom_torch.segmentation import graphcut as gc

    if not bk.AVAILABLE:
        raise SystemExit("the compiled max-flow needs numba (and AOM_NUMBA not 0)")
    bk.warm_up()
    seq_dir = Path(args.seq)
    seq = TumSequence(seq_dir)
    f0 = seq[0]
    idx = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, f0.width, f0.height)
    seg = make_segmenter("hcs", load_config(None))
    rows: list[tuple[str, int, float, float, int]] = []
    state: dict = {}

    def cut(tl, nl, keep_graph=False):
        t0 = time.perf_counter()
        a = gc.pymaxflow_cut(tl, nl, keep_graph)
        t1 = time.perf_counter()
        b = bk.lattice_cut(tl, nl, keep_graph)
        t2 = time.perf_counter()
        fa, fb = (a[0], b[0]) if keep_graph else (a, b)
        rows.append(("cut", tl.size, t1 - t0, t2 - t1, int((fa != fb).sum())))
        if keep_graph:
            state["bk"] = b[1]
        return a

    def recut(st, extra):
        t0 = time.perf_counter()
        a = gc.lattice_recut(st, extra)
        t1 = time.perf_counter()
        b = bk.lattice_recut(state["bk"], extra)
        t2 = time.perf_counter()
        rows.append(("recut", extra.size, t1 - t0, t2 - t1, int((a != b).sum())))
        return a

    mrf.lattice_cut, mrf.lattice_recut = cut, recut
    frames = range(0, len(seq), args.step)
    for i in tqdm(frames, desc="frames", unit="frame"):
        dets = idx.for_frame(i)
        if dets:
            seg.segment(seq[i], dets)
    out: dict = {"seq": str(seq_dir), "step": args.step, "frames": len(frames)}
    for kind in ("cut", "recut"):
        r = np.array([x[1:] for x in rows if x[0] == kind], dtype=np.float64).reshape(-1, 4)
        big = r[:, 0] > args.big
        fig = {"boxes": int(len(r)), "boxes_differing": int((r[:, 3] > 0).sum()), "pixels_differing": int(r[:, 3].sum()),
               "pymaxflow_ms_total": 1000 * float(r[:, 1].sum()), "compiled_ms_total": 1000 * float(r[:, 2].sum()),
               "big_boxes": int(big.sum()),
               "pymaxflow_ms_big_mean": 1000 * float(r[big, 1].mean()) if big.any() else None,
               "compiled_ms_big_mean": 1000 * float(r[big, 2].mean()) if big.any() else None}
        out[kind] = fig
        ratio = fig["compiled_ms_total"] / fig["pymaxflow_ms_total"] if fig["pymaxflow_ms_total"] else float("nan")
        print(f"{kind:5}: {fig['boxes']} boxes, {fig['boxes_differing']} differ ({fig['pixels_differing']} pixels); "
              f"PyMaxflow {fig['pymaxflow_ms_total']:.1f} ms, compiled {fig['compiled_ms_total']:.1f} ms "
              f"(ratio {ratio:.2f})", end="")
        if big.any():
            print(f"; {fig['big_boxes']} boxes > {args.big} px: {fig['pymaxflow_ms_big_mean']:.1f} against "
                  f"{fig['compiled_ms_big_mean']:.1f} ms a box")
        else:
            print()
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0 if all(out[k]["boxes_differing"] == 0 for k in ("cut", "recut")) else 1


if __name__ == "__main__":
    sys.exit(main())
