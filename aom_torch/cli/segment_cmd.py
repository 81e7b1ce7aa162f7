"""``aom segment``: foreground mask of one detection box (chapter 2)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aom_torch.cli.common import add_config_arg, add_intrinsics_arg, parse_box

DEPTH_FORMATS = ("png", "nyu", "sun")


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "segment", help="foreground mask of an object inside a detection box",
        description="Segment the object inside a detection box from an RGB-D frame with the "
        "RGB-D MRF of chapter 2 (Object Scale Histograms + graph cut) and write an image-sized "
        "8-bit PNG mask (255 foreground, 0 background).")
    p.add_argument("--rgb", required=True, metavar="F", help="8-bit colour image")
    p.add_argument("--depth", required=True, metavar="F", help="16-bit depth image")
    p.add_argument("--box", required=True, type=parse_box, metavar="X0,Y0,X1,Y1",
                   help="pixel box, half-open; clamped to the image")
    p.add_argument("--class", dest="class_name", required=True, metavar="NAME", help="object class")
    p.add_argument("--out", required=True, metavar="MASK.png", help="output mask")
    add_intrinsics_arg(p)
    add_config_arg(p)
    p.add_argument("--depth-scale", type=float, default=5000.0,
                   help="raw depth units per metre of a png depth image (default 5000; Redwood: 1000)")
    p.add_argument("--depth-format", choices=DEPTH_FORMATS, default="png",
                   help="depth encoding: png = value / depth-scale (TUM, Redwood), nyu = NYU Depth v2 "
                        "raw PGM, sun = SUN RGB-D PNG (default png)")
    p.add_argument("--method", choices=["hcs", "hc", "hs", "gcs", "hcsn"], default=None,
                   help="MRF variant of Table 2.1 (default: segmentation.method of the config, hcs)")
    p.add_argument("--osh", metavar="FILE", help="OSH model .npz (default: the shipped model)")
    p.add_argument("--overlay", metavar="FILE", help="also write a picture of the mask over the image")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    import warnings

    from aom_torch.config import load_config
    from aom_torch.core.errors import InputError
    from aom_torch.core.types import Frame, make_detection
    from aom_torch.io.depth_codecs import decode_nyu_depth, decode_sun_depth
    from aom_torch.io.images import read_depth, read_depth_raw, read_rgb, write_mask, write_rgb
    from aom_torch.io.intrinsics import resolve_intrinsics
    from aom_torch.segmentation.mrf import MRFSegmenter
    from aom_torch.segmentation.overlay import draw_overlay

    cfg = load_config(args.config)
    for out in [args.out] + ([args.overlay] if args.overlay else []):
        parent = Path(out).resolve().parent
        if not parent.is_dir():
            raise InputError("the folder of the output file does not exist", out)
    rgb = read_rgb(args.rgb)
    if args.depth_format == "png":
        depth = read_depth(args.depth, args.depth_scale)
    else:
        raw = read_depth_raw(args.depth)
        depth = decode_nyu_depth(raw) if args.depth_format == "nyu" else decode_sun_depth(raw)
    h, w = rgb.shape[:2]
    if depth.shape != (h, w):
        raise InputError(f"colour image is {w}x{h} but the depth image is {depth.shape[1]}x{depth.shape[0]}",
                         args.depth)
    intr = resolve_intrinsics(None, args.intrinsics, width=w, height=h)
    frame = Frame(rgb, depth, intr, None, 0.0, name=str(args.rgb))
    det = make_detection(args.class_name, args.box, 1.0, w, h, source="--box")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        seg = MRFSegmenter(args.osh, cfg.segmentation, method=args.method, strict=True)
        res = seg.segment_frame(frame, [det])[0]
    for wmsg in caught:
        print(f"aom segment: warning: {wmsg.message}", file=sys.stderr)
    if res.status == "no_depth":
        print("aom segment: warning: no pixel of the box has depth; the mask comes from the box "
              "prior and colour only, and has no 3D points", file=sys.stderr)
    write_mask(args.out, res.mask)
    if args.overlay:
        write_rgb(args.overlay, draw_overlay(rgb, [res.mask], [res.box], [f"{det.class_name} ({seg.method})"]))
    x0, y0, x1, y1 = res.box  # type: ignore[misc]
    print(f"{args.out}: {int(res.mask.sum())} of {(x1 - x0) * (y1 - y0)} box pixels foreground, "
          f"{len(res.points_cam)} 3D points ({seg.method}, box {list(res.box)})")  # type: ignore[arg-type]
    return 0
