"""Attribute features (chapter 4): agreement with scikit-image and speed, per-stage frame timing.

Prints
  * HOG: max |difference| of cell histograms and L2-Hys blocks against ``skimage.feature.hog``
    (same parameters) and the time ratio skimage / ours, for the level-0 HOG (4-pixel step) and
    the whole HOG stage (2-scale pyramid);
  * LAB: max |difference| against ``skimage.color.rgb2lab`` and the time ratio;
  * one 640x480 frame with 5 boxes through features + 9688-d histograms + scores, per stage.

Usage: ``python benchmarks/bench_attributes_features.py [--threads 2] [--repeats 15] [--model DIR]``
(medians of the repeats; the default model is the shipped one, else random codebooks of the
default sizes, which time the same).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# 5 boxes of the sizes simulated objects have at 640x480 (chair, sofa, table, TV, bottle)
BOXES = [[40, 180, 190, 410], [300, 250, 630, 420], [200, 300, 420, 440], [380, 60, 540, 160], [250, 120, 275, 190]]


def median_ms(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1000.0 * statistics.median(ts)


def test_image(seed: int = 0) -> np.ndarray:
    """A held-out simulator frame if one is rendered, else a synthetic image."""
    for root in (Path.home() / ".cache" / "aom_torch" / "sim_attributes", Path("/tmp/aomattr/sim")):
        frames = sorted(root.glob("*_900*/*.png"))
        if frames:
            from aom_torch.io.images import read_rgb

            return read_rgb(frames[seed % len(frames)])
    from aom_torch.attributes.testing import random_image

    return random_image(480, 640, seed)


def bench_hog(img: np.ndarray, repeats: int) -> None:
    from skimage.feature import hog

    from aom_torch.features.hog import hog_blocks, hog_cells, hog_pyramid

    x64 = img.astype(np.float64) / 255.0
    ref = hog(x64, orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2), block_norm="L2-Hys",
              channel_axis=-1, feature_vector=False)
    t64 = torch.from_numpy(x64).permute(2, 0, 1)[None]
    ours = hog_blocks(hog_cells(t64, 8, 4), 2)[0, :, ::2, ::2].permute(1, 2, 0).reshape(ref.shape)
    d_blocks = float(np.abs(ours.numpy() - ref).max())
    x32 = torch.from_numpy(img).permute(2, 0, 1)[None].float() / 255.0
    ref32 = hog(x32[0].permute(1, 2, 0).numpy(), orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2),
                block_norm="L2-Hys", channel_axis=-1, feature_vector=False)
    ours32 = hog_blocks(hog_cells(x32, 8, 4), 2)[0, :, ::2, ::2].permute(1, 2, 0).reshape(ref.shape)
    d32 = float(np.abs(ours32.double().numpy() - ref32).max())
    t_sk = median_ms(lambda: hog(x64, orientations=9, pixels_per_cell=(8, 8), cells_per_block=(2, 2),
                                 block_norm="L2-Hys", channel_axis=-1), max(3, repeats // 3))
    t_l0 = median_ms(lambda: hog_blocks(hog_cells(x32, 8, 4), 2), repeats)
    t_pyr = median_ms(lambda: hog_pyramid(x32, 8, 4, (1.0, 2 ** -0.5)), repeats)
    boxes = torch.tensor(BOXES, dtype=torch.float32)
    t_box = median_ms(lambda: hog_pyramid(x32, 8, 4, (1.0, 2 ** -0.5), boxes=boxes), repeats)
    print(f"HOG  blocks vs skimage.feature.hog (8x8 cells, 2x2 blocks, L2-Hys): max |diff| float64 {d_blocks:.1e}, "
          f"float32 {d32:.1e}")
    print(f"HOG  skimage {t_sk:.1f} ms (8-px grid, whole image) | ours level 0 {t_l0:.1f} ms (4-px grid, 4x the "
          f"cells) -> {t_sk / t_l0:.1f}x | ours 2-scale pyramid, whole image {t_pyr:.1f} ms -> {t_sk / t_pyr:.1f}x, "
          f"restricted to the 5 boxes (the frame's HOG stage) {t_box:.1f} ms -> {t_sk / t_box:.1f}x")


def bench_lab(img: np.ndarray, repeats: int) -> None:
    from skimage.color import rgb2lab

    from aom_torch.features.colour import lab_image

    x64 = img.astype(np.float64) / 255.0
    ref = rgb2lab(x64)
    x32 = torch.from_numpy(img).permute(2, 0, 1)[None].float() / 255.0
    d = float(np.abs(lab_image(x32)[0].permute(1, 2, 0).double().numpy() - ref).max())
    t_sk = median_ms(lambda: rgb2lab(x64), max(3, repeats // 3))
    t_ours = median_ms(lambda: lab_image(x32), repeats)
    print(f"LAB  vs skimage.color.rgb2lab: max |diff| {d:.1e} (float32) | skimage {t_sk:.1f} ms, ours {t_ours:.1f} ms "
          f"-> {t_sk / t_ours:.1f}x (whole 640x480 image)")


def bench_frame(img: np.ndarray, repeats: int, model_dir) -> None:
    from aom_torch.attributes.model import AttributeModel, default_model_dir
    from aom_torch.attributes.testing import random_model

    path = Path(model_dir) if model_dir else default_model_dir()
    if (path / "attributes.safetensors").is_file():
        model, what = AttributeModel.load(path), str(path)
    else:
        model, what = random_model((128, 256, 1000), names=[f"a{i}" for i in range(30)], density=0.01), "random codebooks"
    f = model.features
    profiles, totals = [], []
    model.predict(img, BOXES)
    for _ in range(repeats):
        prof: dict = {}
        t = time.perf_counter()
        model.predict(img, BOXES, prof)
        totals.append(time.perf_counter() - t)
        profiles.append(prof)
    print(f"frame 640x480, 5 boxes, {f.feature_size}-d features, {len(model.names)} attributes ({what}), "
          f"{torch.get_num_threads()} threads:")
    for k in profiles[0]:
        print(f"  {k:18s} {1000 * statistics.median(p[k] for p in profiles):6.1f} ms")
    q = sorted(totals)
    print(f"  {'total (wall)':18s} {1000 * statistics.median(totals):6.1f} ms (median of {repeats}; 10th percentile "
          f"{1000 * q[len(q) // 10]:.1f}, min {1000 * q[0]:.1f})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--model", default=None)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (before), {os.cpu_count()} CPUs")
    img = test_image()
    bench_hog(img, args.repeats)
    bench_lab(img, args.repeats)
    bench_frame(img, args.repeats, args.model)
    print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} (after)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
