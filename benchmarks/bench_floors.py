"""Physical floors of the attribute frame's tensor stages (issue 9): measured time next to
FLOPs / measured matrix-product rate and bytes / measured memory bandwidth.

For the 640x480 frame with 5 boxes of ``bench_attributes_features.py`` (same image and boxes),
each stage's work is counted from the frame's own sizes (samples, HOG blocks, MR8 crop, HOG
windows), and its floor is ``max(FLOPs / sgemm rate, bytes / copy bandwidth)`` on this machine
with the same thread count: the time no implementation of that stage's arithmetic and unavoidable
memory traffic can beat. The ratio is measured / floor; the last column says why a stage is far
from it.

Usage: ``python benchmarks/bench_floors.py [--threads 2] [--repeats 15] [--json FILE]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_attributes_features import BOXES, median_ms, test_image  # noqa: E402


def _median_s(fn, repeats: int) -> float:
    return median_ms(fn, repeats) / 1000.0


def machine_rates(repeats: int = 5) -> tuple[float, float]:
    """(sgemm FLOP/s on 2048 x 2048 float32, copy bandwidth in bytes/s on 256 MB, read + write)."""
    a = torch.rand(2048, 2048)
    flops = 2 * 2048 ** 3 / _median_s(lambda: a @ a, repeats)
    src = torch.empty(64 * 2 ** 20)                       # 256 MB of float32
    src.fill_(1.0)
    dst = torch.empty_like(src)
    bw = 2 * src.numel() * 4 / _median_s(lambda: dst.copy_(src), repeats)
    return flops, bw


def stage_work(model, img, boxes) -> dict:
    """FLOPs and bytes of each stage, counted from this frame's sizes (useful work only)."""
    from aom_torch.features._checks import as_boxes, as_image
    from aom_torch.features.extractor import frame_samples
    from aom_torch.features.hog import HOG_BLOCK_CELLS, box_groups
    from aom_torch.features.texton import gaussian_derivative_kernels

    f = model.features
    st = f.settings
    rgb = as_image(img)
    h, w = rgb.shape[-2:]
    b = as_boxes(boxes, w, h)
    s = frame_samples(rgb, b, st)
    n, m, d = int(s.lab.shape[0]), int(s.hog.shape[0]), int(b.shape[0])
    kc, kt, kh = f.sizes
    # MR8 crop on the 2x2 grid: the union's rectangle plus the filters' reach
    sig = [x / st.pixel_stride for x in st.texton_sigmas]
    iso = st.texton_iso_sigma / st.pixel_stride
    taps = [gaussian_derivative_kernels(x).shape[1] for x in (*sig, iso)]
    reach = max((t - 1) // 2 for t in taps)
    x0, y0 = float(b[:, 0].min()) / st.pixel_stride, float(b[:, 1].min()) / st.pixel_stride
    x1, y1 = float(b[:, 2].max()) / st.pixel_stride, float(b[:, 3].max()) / st.pixel_stride
    gh, gw = h // st.pixel_stride, w // st.pixel_stride
    crop = (min(gh, y1 + reach) - max(0.0, y0 - reach)) * (min(gw, x1 + reach) - max(0.0, x0 - reach))
    # per scale: 3 (edge/bar) or 2 (iso) vertical rows, 5 or 3 horizontal outputs, each 2 flops a tap
    macs = sum(t * (3 + 5) for t in taps[:-1]) + taps[-1] * (2 + 3)
    steer = 30 * len(sig) + 10                          # |grad|, Hessian eigenvalue, scale factors
    # HOG: the pixels of each level's windows (one per group of boxes)
    hog_px = 0.0
    for scale in st.hog_scales:
        for g in box_groups(b.tolist(), margin=HOG_BLOCK_CELLS * st.hog_cell / 2 / scale):
            gb = b[g]
            bw_ = (float(gb[:, 2].max() - gb[:, 0].min()) + 2 * HOG_BLOCK_CELLS * st.hog_cell / 2 / scale) * scale
            bh_ = (float(gb[:, 3].max() - gb[:, 1].min()) + 2 * HOG_BLOCK_CELLS * st.hog_cell / 2 / scale) * scale
            hog_px += max(bw_, 0.0) * max(bh_, 0.0)
    dims = (3, st.texton_dim, st.hog_dim)
    return {
        "grid": (3 * h * w, 4 * 3 * h * w * 1.25),                                  # 2x2 means: read all, write 1/4
        "lab": (60 * n, 4 * 6 * n),                                                 # sRGB->XYZ->LAB per sample
        "texton": (crop * (2 * macs + steer), 4 * crop * (1 + 8)),
        "hog": (hog_px * (3 * 12 + 24 + 9), 4 * hog_px * 3 + 4 * m * dims[2]),     # grads, bins, votes, blocks
        "quantise": (2 * (n * dims[0] * kc + n * dims[1] * kt + m * dims[2] * kh),
                     4 * (n * (dims[0] + dims[1]) + m * dims[2]) + 8 * (2 * n + m)),  # rows in, codes out
        "histograms": (10 * d * (2 * n + m), 24 * (2 * n + m) + 4 * f.feature_size * d),
        "scores": (2 * d * f.feature_size * len(model.names), 4 * f.feature_size * len(model.names)),
    }


REASONS_KERNELS = {
    "texton": "MR8 in a compiled kernel at the sampled pixels, but its basis passes cover the boxes' rectangle "
              "and the reach of sigma 5 (31 taps); float32 FMAs, not vectorised across the 5 responses",
    "hog": "compiled window kernel: three channels' float64 magnitudes and float64 orientation tests per "
           "pixel (exact ties with skimage), scalar tile sums and divisions per block; plus the windows' "
           "bookkeeping in Python",
    "quantise": "compiled best/runner-up pass over each (K, 2048) score block after the matrix product; "
                "the scores are written once and read once (the floor counts the product alone)",
}
"""Reasons where the compiled CPU kernels (numba, features/_fast.py) run the stage."""

REASONS = {
    "grid": "one avg-pool over the whole image (only the boxes' union is needed)",
    "lab": "a handful of element-wise passes over the samples (pow, matrix, cube root)",
    "texton": "2 convolutions, then about 40 element-wise passes (steering) over the 9-channel crop",
    "hog": "8 windows (2 levels x 4 groups) of ~60 small ops each: op overhead; float64 ties",
    "quantise": "eager ops write and re-read the (rows, K) score matrices (80 MB a frame) and scan "
                "them twice (argmax, runner-up); a fused kernel would keep them in registers",
    "histograms": "(boxes, samples) index arithmetic in several passes, then a scatter-add",
    "scores": "one small matrix product: call overhead",
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--json", default=None, help="also write the table to this JSON file")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    from aom_torch.attributes.model import AttributeModel, default_model_dir

    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}, {args.threads} threads")
    flops, bw = machine_rates()
    print(f"machine: sgemm {flops / 1e9:.0f} GFLOP/s (2048^3), copy {bw / 1e9:.1f} GB/s (256 MB, read + write)")
    model = AttributeModel.load(default_model_dir())
    img = test_image()
    with torch.no_grad():
        work = stage_work(model, img, BOXES)
        model.predict(img, BOXES)
        profiles = []
        for _ in range(args.repeats):
            prof: dict = {}
            model.predict(img, BOXES, prof)
            profiles.append(prof)
    from aom_torch.features import _fast

    reasons = {**REASONS, **(REASONS_KERNELS if _fast.AVAILABLE else {})}
    print(f"compiled CPU kernels: {'on' if _fast.AVAILABLE else 'off (AOM_NUMBA=0 or no numba)'}")
    rows = []
    print(f"{'stage':11s} {'measured':>9s} {'MFLOP':>8s} {'MB':>7s} {'floor':>8s} {'ratio':>6s}  why")
    for k, (fl, by) in work.items():
        t = statistics.median(p[k] for p in profiles)
        floor = max(fl / flops, by / bw)
        ratio = t / floor
        rows.append({"stage": k, "ms": 1e3 * t, "mflop": fl / 1e6, "mbytes": by / 1e6, "floor_ms": 1e3 * floor,
                     "ratio": ratio, "within_3x": ratio <= 3.0, "why": "" if ratio <= 3 else reasons[k]})
        print(f"{k:11s} {1e3 * t:8.2f}ms {fl / 1e6:8.1f} {by / 1e6:7.1f} {1e3 * floor:7.3f}ms {ratio:6.0f}  "
              f"{rows[-1]['why']}")
    if args.json:
        Path(args.json).write_text(json.dumps({"threads": args.threads, "compiled_kernels": _fast.AVAILABLE,
                                               "sgemm_gflops": flops / 1e9,
                                               "copy_gbs": bw / 1e9, "stages": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
