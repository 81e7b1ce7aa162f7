"""HCS masks on the real frames of ``shared/data/real`` for boxes drawn by hand (no ground truth).

Frames: the NYU Depth v2 basement frame (chairs, the table, bottles) and Redwood frames 0 and 4
(the chair). The boxes below were drawn by looking at the images. For each frame the script
writes ``docs/segmentation/real_<frame>.png``
(and ``real_<frame>_frame.png``, the whole frame with the boxes and the HCS masks): left HCS, right GrabCut (5 iterations) on the same
boxes, for comparison: one row per box with the crop, the HCS mask, the GrabCut mask and the
depth, and the share of each box kept as foreground.

Usage::

    python benchmarks/bench_segmentation_real.py [--data ../shared/data/real] [--method hcs]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from aom_torch.core.types import CameraIntrinsics, Detection, Frame  # noqa: E402
from aom_torch.io.depth_codecs import load_nyu_frame  # noqa: E402
from aom_torch.io.images import read_depth, read_rgb, write_rgb  # noqa: E402
from aom_torch.segmentation.baselines import GrabCutSegmenter  # noqa: E402
from aom_torch.segmentation.mrf import MRFSegmenter  # noqa: E402
from aom_torch.segmentation.overlay import draw_overlay  # noqa: E402

#: Hand-drawn boxes ``[x0, y0, x1, y1]`` per frame.
BOXES: dict[str, list[tuple[str, tuple[int, int, int, int]]]] = {
    "nyu": [("chair", (470, 165, 556, 258)),        # dark wooden chair behind the table
            ("chair", (578, 148, 628, 250)),        # red folding chair
            ("diningtable", (449, 178, 590, 258)),  # the table in the back room
            ("bottle", (388, 277, 413, 330)),       # red-cap bottle on the box
            ("bottle", (410, 282, 431, 336)),       # green-cap bottle
            ("chair", (598, 338, 640, 480))],       # chair cut by the right image border
    "redwood_0": [("chair", (332, 100, 612, 378))],
    "redwood_4": [("chair", (322, 104, 602, 388))],
}


def load_frames(data: Path) -> dict[str, Frame]:
    frames = {"nyu": load_nyu_frame(data / "single" / "NYU_color.ppm", data / "single" / "NYU_depth.pgm")}
    k = CameraIntrinsics.kinect_default()
    for i in (0, 4):
        rgb = read_rgb(data / "redwood" / "color" / f"{i:05d}.jpg")
        depth = read_depth(data / "redwood" / "depth" / f"{i:05d}.png", 1000.0)
        frames[f"redwood_{i}"] = Frame(rgb, depth, k, None, 0.0, name=f"redwood {i}")
    return frames


def _tiles(frame: Frame, dets, masks, gmasks, labels, glabels, method: str, height: int = 220) -> np.ndarray:
    """One row per box: the crop around it, the method's mask, GrabCut's mask, the depth."""
    import cv2

    rows = []
    dmax = float(np.percentile(frame.depth[frame.depth > 0], 99)) if (frame.depth > 0).any() else 1.0
    depth_rgb = cv2.applyColorMap((np.clip(frame.depth / dmax, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_JET)[..., ::-1]
    depth_rgb = np.where((frame.depth > 0)[..., None], depth_rgb, 0).astype(np.uint8)
    for d, m, g, lab, glab in zip(dets, masks, gmasks, labels, glabels):
        x0, y0, x1, y1 = d.box
        pad = max(6, (x1 - x0) // 8)
        cx0, cy0 = max(0, x0 - pad), max(0, y0 - pad)
        cx1, cy1 = min(frame.width, x1 + pad), min(frame.height, y1 + pad)
        local = (x0 - cx0, y0 - cy0, x1 - cx0, y1 - cy0)
        crop = frame.rgb[cy0:cy1, cx0:cx1]
        panels = [draw_overlay(crop, [], None, None, dim=1.0),
                  draw_overlay(crop, [m[cy0:cy1, cx0:cx1]], [local], None),
                  draw_overlay(crop, [g[cy0:cy1, cx0:cx1]], [local], None),
                  depth_rgb[cy0:cy1, cx0:cx1]]
        scale = height / crop.shape[0]
        panels = [cv2.resize(np.ascontiguousarray(q), (max(1, int(q.shape[1] * scale)), height),
                             interpolation=cv2.INTER_NEAREST) for q in panels]
        for q, text in zip(panels, [f"{d.class_name} {list(d.box)}", f"{method.upper()}: {lab}",
                                    f"GrabCut: {glab}", "depth (black = none)"]):
            cv2.putText(q, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(np.concatenate(panels, axis=1))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 4), (0, width - r.shape[1]), (0, 0))) for r in rows]
    return np.concatenate(rows, axis=0)


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "real"))
    p.add_argument("--method", default="hcs")
    p.add_argument("--osh", default=None)
    p.add_argument("--out", default=str(ROOT / "docs" / "segmentation"))
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seg = MRFSegmenter(args.osh, method=args.method)
    gc = GrabCutSegmenter(5)
    for name, frame in load_frames(Path(args.data)).items():
        dets = [Detection(c, b) for c, b in BOXES[name]]
        res = seg.segment_frame(frame, dets)
        masks = [r.mask for r in res]
        gmasks = gc.segment(frame, dets)
        labels, glabels = [], []
        for d, r, g in zip(dets, res, gmasks):
            x0, y0, x1, y1 = d.box
            area = (x1 - x0) * (y1 - y0)
            depth_ok = float((frame.depth[y0:y1, x0:x1] > 0).mean())
            labels.append(f"{d.class_name} {100 * r.mask.sum() / area:.0f}%")
            glabels.append(f"{d.class_name} {100 * g.sum() / area:.0f}%")
            print(f"{name:10s} {d.class_name:11s} box {list(d.box)}: {args.method.upper()} keeps "
                  f"{100 * r.mask.sum() / area:5.1f}% ({len(r.points_cam)} points, status {r.status}), "
                  f"GrabCut {100 * g.sum() / area:5.1f}%, depth valid in box {100 * depth_ok:.0f}%")
        write_rgb(out / f"real_{name}.png", _tiles(frame, dets, masks, gmasks, labels, glabels, args.method))
        write_rgb(out / f"real_{name}_frame.png", draw_overlay(frame.rgb, masks, [d.box for d in dets],
                                                               [d.class_name for d in dets]))
    print(f"wrote {out}/real_*.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
