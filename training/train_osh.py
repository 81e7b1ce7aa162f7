"""Train Object Scale Histograms (§2.2.1) from labelled RGB-D boxes.

Sources (any mix, all counted into one model):

- ``--folder DIR``: a labelled folder::

      DIR/rgb/<name>.png      8-bit colour (not needed for the OSH, read when present for checks)
      DIR/depth/<name>.png    16-bit, metres = value / --depth-scale
      DIR/mask/<name>.png     8-bit binary (non-zero = object) or 16-bit instance labels
      DIR/boxes.jsonl         {"image": "<name>", "class": "chair", "box": [x0, y0, x1, y1],
                               "instance": 3}     # optional: the mask value of this object

  Without ``"instance"`` the object is ``mask > 0``; a line may also name its own
  ``"depth"`` / ``"mask"`` file (relative to DIR).
- ``--sim-seq SEQ``: a simulator sequence written by ``aom sim`` / ``aom_torch.sim.writer``
  (TUM folder with ``gt/masks/<t>.png`` 16-bit instance labels, value = id + 1, and
  ``groundtruth.json`` with the per-frame visible objects and their boxes).
- ``--sim-seeds 0-39 --rooms office,lounge``: generate simulator sequences on the fly (see
  :func:`sim_frames`), the training split of the segmentation benchmark.

Example::

    python -m training.train_osh --sim-seeds 0-59 --out aom_torch/models/osh.npz

The model is written as ``OUT.npz`` + ``OUT.yaml`` (format in :mod:`aom_torch.segmentation.osh`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator, Optional, Sequence

import numpy as np

from aom_torch.core.classes import NONPARAMETRIC_CLASSES, canonical_class
from aom_torch.core.errors import AomError, InputError, PathLike
from aom_torch.core.types import CameraIntrinsics, clamp_box
from aom_torch.io.images import read_depth, read_depth_raw
from aom_torch.segmentation.osh import DEFAULT_SCALE_MAX, ObjectScaleHistograms, OSHAccumulator, save_osh


@dataclass
class LabelledBox:
    """One training box: class, integer box inside the image, and the object's pixels."""

    class_name: str
    box: tuple[int, int, int, int]
    mask: np.ndarray  # (H, W) bool


@dataclass
class LabelledImage:
    """Depth of one image and its labelled boxes (RGB is not needed by the OSH)."""

    depth: np.ndarray  # (H, W) float32 metres
    boxes: list[LabelledBox]
    name: str = ""
    rgb: Optional[np.ndarray] = None  # (H, W, 3) uint8
    intrinsics: Optional[CameraIntrinsics] = None


def read_labelled_folder(folder: PathLike, depth_scale: float = 5000.0) -> Iterator[LabelledImage]:
    """Labelled images of a folder in the layout of the module docstring (grouped by image)."""
    root = Path(folder)
    index = root / "boxes.jsonl"
    if not index.is_file():
        raise InputError("labelled folder has no boxes.jsonl", index)
    groups: dict[tuple[str, str], list[tuple[int, dict]]] = {}
    for lineno, line in enumerate(index.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(f"not valid JSON ({exc.msg})", index, lineno) from None
        if not isinstance(rec, dict) or "image" not in rec or "class" not in rec or "box" not in rec:
            raise InputError("each line needs keys 'image', 'class' and 'box'", index, lineno)
        name = str(rec["image"])
        depth = rec.get("depth", f"depth/{name}.png")
        groups.setdefault((name, depth), []).append((lineno, rec))
    for (name, depth_file), recs in groups.items():
        depth = read_depth(root / depth_file, depth_scale)
        h, w = depth.shape
        masks: dict[str, np.ndarray] = {}
        boxes = []
        for lineno, rec in recs:
            mfile = rec.get("mask", f"mask/{name}.png")
            if mfile not in masks:
                masks[mfile] = _read_mask(root / mfile)
            labels = masks[mfile]
            if labels.shape != (h, w):
                raise InputError(f"mask is {labels.shape[1]}x{labels.shape[0]} but the depth is {w}x{h}", root / mfile)
            cls = canonical_class(rec["class"], source=str(index), line=lineno)
            box = clamp_box(rec["box"], w, h, str(index), lineno)
            obj = labels == int(rec["instance"]) if "instance" in rec else labels > 0
            boxes.append(LabelledBox(cls, box, obj))
        yield LabelledImage(depth, boxes, name)


def _read_mask(path: Path) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise InputError("mask file is missing", path)
    m = cv2.imdecode(np.fromfile(str(path), dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if m is None:
        raise InputError("mask file is unreadable", path)
    return m if m.ndim == 2 else m[..., 0]


def train_osh(images: Iterable[LabelledImage], bins: int = 100, scale_max: float = DEFAULT_SCALE_MAX,
              classes: Sequence[str] = NONPARAMETRIC_CLASSES, min_object_pixels: int = 20,
              training: Optional[dict] = None, progress: bool = False) -> ObjectScaleHistograms:
    """Count every labelled box into per-class foreground / background histograms.

    Boxes whose object has fewer than ``min_object_pixels`` pixels (almost fully occluded) are
    skipped: they teach the background histogram that the object's place is background.
    """
    acc = OSHAccumulator(bins, scale_max, classes)
    n_img = 0
    for img in images:
        n_img += 1
        h, w = img.depth.shape
        for b in img.boxes:
            x0, y0, x1, y1 = b.box
            if int(b.mask[y0:y1, x0:x1].sum()) < min_object_pixels:
                continue
            acc.add(b.class_name, img.depth, b.mask, b.box, (w, h))
        if progress and n_img % 50 == 0:
            print(f"  {n_img} images, boxes so far: {dict((k, v) for k, v in acc.boxes.items() if v)}",
                  file=sys.stderr)
    info = dict(training or {})
    info["images"] = n_img
    return acc.result(info)


# --------------------------------------------------------------------------- simulator


#: Room types (= simulator scene names) of the OSH training set; the segmentation benchmark holds
#: out other seeds of these and two room types never seen in training (corridor, stairwell).
TRAIN_ROOMS = ("office", "lounge", "kitchen", "bedroom", "diningroom")
#: Where rendered simulator frames are kept between runs (``AOM_SIM_CACHE`` overrides; "" = off).
SIM_CACHE = Path(os.environ.get("AOM_SIM_CACHE", str(Path(tempfile.gettempdir()) / "aom_seg_sim_cache")))


#: (room, seed) pairs the simulator could not build in this process.
SKIPPED: list[tuple[str, int]] = []


def sim_frames(seeds: Sequence[int], rooms: Sequence[str], num_frames: int = 20, width: int = 640,
               height: int = 480, cache: Optional[PathLike] = SIM_CACHE) -> Iterator[LabelledImage]:
    """Labelled images rendered by the simulator: one sequence per seed, room type cycled.

    Seed ``seeds[i]`` renders scene ``rooms[i % len(rooms)]`` (the registered simulator scene of
    that room type): ``num_frames`` frames spread evenly over the scene's whole camera path. The boxes are the tight boxes of the visible
    target objects (the simulator's ground truth), the masks their instance pixels.

    Args:
        cache: folder for rendered sequences (one compressed npz each), None or "" = no cache.
    """
    for i, seed in enumerate(seeds):
        room = rooms[i % len(rooms)]
        yield from _sim_sequence(int(seed), room, num_frames, width, height, cache)


def _sim_sequence(seed: int, room: str, num_frames: int, width: int, height: int,
                  cache: Optional[PathLike]) -> Iterator[LabelledImage]:
    path = None
    if cache:
        path = Path(cache) / f"{room}_{seed}_{num_frames}of_{width}x{height}.npz"
        if path.is_file():
            try:
                yield from _read_cached(path)
                return
            except (OSError, ValueError, KeyError):
                path.unlink(missing_ok=True)
    from aom_torch.sim.sequence import Simulator

    try:
        sim = Simulator(room, seed=seed, width=width, height=height)
    except InputError as exc:  # a seed whose room cannot be furnished or toured
        print(f"  skipping {room} seed {seed}: {exc}", file=sys.stderr)
        SKIPPED.append((room, seed))
        return
    store: dict[str, np.ndarray] = {"K": np.array([sim.K.fx, sim.K.fy, sim.K.cx, sim.K.cy])}
    rows = []
    images = []
    for index in np.unique(np.linspace(0, len(sim) - 1, num_frames).round().astype(int)):
        f = sim.frame(int(index))
        boxes = []
        for v in f.views:
            if v.box is None or v.category not in NONPARAMETRIC_CLASSES:
                continue
            boxes.append(LabelledBox(v.category, tuple(int(c) for c in v.box), f.instance == v.id))
            rows.append((f.index, v.id, NONPARAMETRIC_CLASSES.index(v.category), *v.box))
        name = f"{room}/{seed}/{f.index}"
        img = LabelledImage(f.depth, boxes, name, f.rgb, sim.K)
        images.append(img)
        store[f"rgb{f.index}"], store[f"depth{f.index}"], store[f"inst{f.index}"] = f.rgb, f.depth, f.instance
        yield img
    if path is not None:
        store["boxes"] = np.array(rows, dtype=np.int64).reshape(-1, 7)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez_compressed(tmp, **store)
        tmp.replace(path)


def _read_cached(path: Path) -> Iterator[LabelledImage]:
    room, seed = path.stem.split("_")[:2]
    with np.load(path, allow_pickle=False) as z:
        fx, fy, cx, cy = z["K"]
        rows = z["boxes"]
        frames = sorted(int(k[3:]) for k in z.files if k.startswith("rgb"))
        data = {i: (z[f"rgb{i}"], z[f"depth{i}"], z[f"inst{i}"]) for i in frames}
    for i in frames:
        rgb, depth, inst = data[i]
        k = CameraIntrinsics(float(fx), float(fy), float(cx), float(cy), rgb.shape[1], rgb.shape[0])
        boxes = [LabelledBox(NONPARAMETRIC_CLASSES[int(r[2])], tuple(int(c) for c in r[3:]), inst == int(r[1]))
                 for r in rows if int(r[0]) == i]
        yield LabelledImage(depth, boxes, f"{room}/{seed}/{i}", rgb, k)


def parse_seeds(text: str) -> list[int]:
    """``"0-9,20,30-31"`` -> ``[0, ..., 9, 20, 30, 31]``."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                a, b = part.split("-", 1)
                out += list(range(int(a), int(b) + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise InputError(f"seeds must look like 0-9,20; got {text!r}") from None
    return out


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m training.train_osh", description=__doc__.split("\n")[0])
    p.add_argument("--folder", action="append", default=[], metavar="DIR", help="labelled folder (repeatable)")
    p.add_argument("--sim-seq", action="append", default=[], metavar="SEQ", help="simulator sequence folder")
    p.add_argument("--sim-seeds", metavar="A-B,C", help="generate simulator sequences with these seeds")
    p.add_argument("--rooms", default=",".join(TRAIN_ROOMS), help="room types for --sim-seeds (cycled)")
    p.add_argument("--frames", type=int, default=8, help="frames per generated sequence")
    p.add_argument("--size", default="640x480", help="image size of generated sequences")
    p.add_argument("--depth-scale", type=float, default=5000.0, help="depth units per metre of --folder")
    p.add_argument("--bins", type=int, default=100, help="bins per axis (default 100)")
    p.add_argument("--scale-max", type=float, default=DEFAULT_SCALE_MAX, help="upper edge of the d_n axis")
    p.add_argument("--out", required=True, help="model file (.npz; the .yaml is written beside it)")
    args = p.parse_args(argv)
    try:
        sources: list[Iterable[LabelledImage]] = [read_labelled_folder(f, args.depth_scale) for f in args.folder]
        sources += [read_sim_sequence(s) for s in args.sim_seq]
        info: dict = {"folders": list(args.folder), "sim_sequences": list(args.sim_seq)}
        if args.sim_seeds:
            w, h = (int(v) for v in args.size.lower().split("x"))
            seeds = parse_seeds(args.sim_seeds)
            rooms = [r.strip() for r in args.rooms.split(",") if r.strip()]
            sources.append(sim_frames(seeds, rooms, args.frames, w, h))
            info.update(sim_seeds=seeds, rooms=rooms, frames_per_sequence=args.frames, size=[w, h])
        if not sources:
            raise InputError("give at least one of --folder, --sim-seq, --sim-seeds")
        osh = train_osh((img for src in sources for img in src), args.bins, args.scale_max, training=info,
                        progress=True)
        if not osh.classes:
            raise InputError("no usable labelled box was found")
        npz, yml = save_osh(osh, args.out)
    except AomError as exc:
        print(f"train_osh: error: {exc}", file=sys.stderr)
        return 2
    size = npz.stat().st_size + yml.stat().st_size
    print(f"wrote {npz} (+ .yaml), {size / 1e6:.2f} MB; boxes per class: {osh.training.get('boxes')}")
    return 0


def read_sim_sequence(seq: PathLike) -> Iterator[LabelledImage]:
    """Labelled images of a simulator sequence written by ``aom_torch.sim.writer`` (TUM layout).

    Reads ``SEQ/groundtruth.json`` (format ``aom_torch.sim/1``): per frame the ``rgb``, ``depth``
    (value / ``depth_scale``) and ``mask`` files (16-bit, object id + 1) and the visible target
    ``objects`` with ``id``, ``class`` and ``box``; the camera from ``intrinsics``.
    """
    from aom_torch.io.images import read_rgb

    root = Path(seq)
    gt_file = root / "groundtruth.json"
    if not gt_file.is_file():
        raise InputError("simulator sequence has no groundtruth.json", gt_file)
    try:
        gt = json.loads(gt_file.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON ({exc.msg})", gt_file, exc.lineno) from None
    if not isinstance(gt, dict) or not str(gt.get("format", "")).startswith("aom_torch.sim/"):
        raise InputError("not a simulator ground-truth file (expected format aom_torch.sim/1)", gt_file)
    scale = float(gt.get("depth_scale", 5000.0))
    k = gt.get("intrinsics") or {}
    try:
        intr = CameraIntrinsics(float(k["fx"]), float(k["fy"]), float(k["cx"]), float(k["cy"]),
                                int(k["width"]), int(k["height"]))
    except (KeyError, TypeError, ValueError):
        intr = None
    for fr in gt.get("frames", []):
        try:
            depth = read_depth(root / fr["depth"], scale)
            rgb = read_rgb(root / fr["rgb"])
            labels = _read_mask(root / fr["mask"]).astype(np.int64) - 1
        except KeyError as exc:
            raise InputError(f"frame {fr.get('index')} has no key {exc}", gt_file) from None
        boxes = []
        for v in fr.get("objects", []):
            if v.get("box") is None or v.get("class") not in NONPARAMETRIC_CLASSES:
                continue
            boxes.append(LabelledBox(v["class"], tuple(int(c) for c in v["box"]), labels == int(v["id"])))
        yield LabelledImage(depth, boxes, f"{root.name}/{fr.get('index')}", rgb, intr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


__all__ = ["LabelledBox", "LabelledImage", "read_labelled_folder", "read_sim_sequence", "sim_frames",
           "train_osh", "parse_seeds", "main", "read_depth_raw"]
