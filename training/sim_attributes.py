"""The simulator's attribute dataset: rendered frames, object boxes, per-object attribute labels.

Sequences written by ``aom sim`` (TUM folders with ``groundtruth.json``) are read as they are;
this module can also render its own lighter folders (RGB and boxes only):

Rendering is the slow part (about 0.3 s a 640x480 frame), so frames are rendered once into a
folder and reused.

``ROOT/<scene>_<seed>/annotations.json``
    ``{"scene", "seed", "width", "height", "objects": {id: {"class", "attributes": {name: 0/1}}},
    "frames": [{"file", "boxes": [[x0, y0, x1, y1], ...], "objects": [id, ...]}]}``
``ROOT/<scene>_<seed>/<index>.png``
    the sensor RGB of each kept frame.
``ROOT/<scene>_<seed>/<index>.mask.png``, ``<index>.depth.png``
    with ``RenderSettings(save_masks=True)``: the instance labels (16-bit, object id + 1, 0 = none;
    the frame's ``"mask"`` entry) and the sensor depth (16-bit, metres x 5000, TUM; ``"depth"``;
    ``"T_world_cam"`` the true pose, ``"intrinsics"`` fx, fy, cx, cy in the header),
    so that mask-pooled features, the HSV colour rule on masks and 3D cues can be evaluated.

Boxes are the objects' true boxes (from the instance mask) with a small seeded jitter, as a
detector's would be; an object is kept in a frame when at least ``min_visible`` of it is
visible and its box is at least ``min_side`` pixels on each side. Groups are object instances
(:func:`object_group`), so a split never puts views of one object on both sides.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional, Sequence

import numpy as np
import torch

from aom_torch.config import GeneralConfig
from aom_torch.core.errors import InputError, PathLike
from aom_torch.features.extractor import AttributeFeatures, FeatureSettings, frame_samples
from aom_torch.features._checks import as_boxes, as_image
from aom_torch.features.kmeans import kmeans
from aom_torch.io.images import read_rgb, write_rgb
from training.attribute_data import (AttributeDataModule, AttributeFeatureSet, LabelledImage, extract_feature_set,
                                     load_codebooks, save_codebooks)

TRAIN_SCENES: tuple[str, ...] = ("office", "lounge", "kitchen", "bedroom", "diningroom", "random")
"""Room types of the training split."""
HELD_OUT_SCENES: tuple[str, ...] = ("office", "lounge", "kitchen", "bedroom", "diningroom", "corridor", "random")
"""Room types of the held-out split (other seeds: other rooms and object instances)."""


@dataclass(frozen=True)
class RenderSettings:
    """How frames of one sequence are rendered and which boxes are kept."""

    frames: int = 30
    width: int = 640
    height: int = 480
    min_visible: float = 0.5
    min_side: int = 20
    jitter: float = 0.04
    save_masks: bool = False


def sequence_dir(root: PathLike, scene: str, seed: int) -> Path:
    return Path(root) / f"{scene}_{seed}"


def render_sequence(root: PathLike, scene: str, seed: int, settings: RenderSettings = RenderSettings()) -> Path:
    """Render one simulated sequence into ``ROOT/<scene>_<seed>`` (skipped if already there)."""
    from aom_torch.sim.sequence import Simulator

    out = sequence_dir(root, scene, seed)
    if (out / "annotations.json").is_file():
        return out
    sim = Simulator(scene, seed=seed, width=settings.width, height=settings.height, num_frames=settings.frames)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xA77]))
    objects = {str(o.id): {"class": o.category, "attributes": {k: int(v) for k, v in o.attributes.items()}}
               for o in sim.world.targets}
    frames = []
    for i in range(len(sim)):
        f = sim.frame(i)
        boxes, ids = [], []
        for v in f.views:
            if v.box is None or v.visible_fraction < settings.min_visible:
                continue
            x0, y0, x1, y1 = v.box
            w, h = x1 - x0, y1 - y0
            if min(w, h) < settings.min_side:
                continue
            j = rng.normal(0.0, settings.jitter, 4) * np.array([w, h, w, h])
            b = np.clip(np.array([x0, y0, x1, y1], float) + j, 0, [settings.width, settings.height] * 2)
            if b[2] - b[0] < settings.min_side / 2 or b[3] - b[1] < settings.min_side / 2:
                continue
            boxes.append([round(float(x), 2) for x in b])
            ids.append(int(v.id))
        if not boxes:
            continue
        name = f"{i:04d}.png"
        write_rgb(out / name, f.rgb)
        entry = {"file": name, "boxes": boxes, "objects": ids}
        if settings.save_masks:
            from aom_torch.io.images import write_depth, write_mask

            entry["mask"], entry["depth"] = f"{i:04d}.mask.png", f"{i:04d}.depth.png"
            entry["T_world_cam"] = [[round(float(v), 6) for v in row] for row in f.T_world_cam]
            write_mask(out / entry["mask"], f.mask)
            write_depth(out / entry["depth"], f.depth)
        frames.append(entry)
    meta = {"scene": scene, "seed": int(seed), "width": settings.width, "height": settings.height,
            "objects": objects, "frames": frames}
    if settings.save_masks:
        k = sim.K
        meta["intrinsics"] = [float(k.fx), float(k.fy), float(k.cx), float(k.cy)]
    tmp = out / "annotations.json.tmp"
    tmp.write_text(json.dumps(meta), encoding="utf-8")
    tmp.replace(out / "annotations.json")
    return out


def read_sequence(folder: PathLike, settings: RenderSettings = RenderSettings()) -> dict:
    """The annotations of a rendered folder, or of a TUM folder written by ``aom sim``
    (``groundtruth.json``: visible objects' true boxes, kept as in :func:`render_sequence`,
    without jitter)."""
    root = Path(folder)
    p = root / "annotations.json"
    if p.is_file():
        return json.loads(p.read_text(encoding="utf-8"))
    g = root / "groundtruth.json"
    if not g.is_file():
        raise InputError("not a simulated sequence: no annotations.json or groundtruth.json", root)
    doc = json.loads(g.read_text(encoding="utf-8"))
    objects = {str(o["id"]): {"class": o["class"], "attributes": dict(o.get("attributes", {}))}
               for o in doc.get("objects", []) if o.get("class") != "stairway"}
    frames = []
    for fr in doc.get("frames", []):
        boxes, ids = [], []
        for v in fr.get("objects", []):
            b = v.get("box")
            if b is None or str(v["id"]) not in objects or v.get("visible_fraction", 1.0) < settings.min_visible:
                continue
            if min(b[2] - b[0], b[3] - b[1]) < settings.min_side:
                continue
            boxes.append([float(x) for x in b])
            ids.append(int(v["id"]))
        if boxes:
            frames.append({"file": fr["rgb"], "boxes": boxes, "objects": ids})
    return {"scene": doc.get("scene"), "seed": int(doc.get("seed", 0)), "objects": objects, "frames": frames}


def labelled_images(folders: Sequence[PathLike], names: Sequence[str]) -> Iterator[LabelledImage]:
    """Every kept frame of the rendered sequences as a :class:`LabelledImage`."""
    for folder in folders:
        meta = read_sequence(folder)
        seed = int(meta["seed"])
        for fr in meta["frames"]:
            ids = fr["objects"]
            lab = np.array([[meta["objects"][str(i)]["attributes"].get(n, 0) for n in names] for i in ids], np.float32)
            known = np.array([[n in meta["objects"][str(i)]["attributes"] for n in names] for i in ids], bool)
            groups = np.array([object_group(meta.get("scene") or Path(folder).name, seed, int(i)) for i in ids], np.int64)
            path = Path(folder) / fr["file"]
            yield LabelledImage(lambda p=path: read_rgb(p), np.array(fr["boxes"], np.float64), lab, known, groups)


def object_group(scene: str, seed: int, object_id: int) -> int:
    """Group id of one object instance: ``seed * 10**6 + (crc32(scene) % 1000) * 1000 + id``
    (objects of different scenes with the same seed are different instances).

    >>> object_group("office", 100, 3) // 10**6
    100
    """
    import zlib

    return int(seed) * 10 ** 6 + (zlib.crc32(str(scene).encode()) % 1000) * 1000 + int(object_id) % 1000


def find_sequences(root: PathLike) -> list[Path]:
    """Sub-folders of ``root`` that hold a simulated sequence (rendered here or by ``aom sim``)."""
    r = Path(root)
    if not r.is_dir():
        return []
    return sorted(d for d in r.iterdir() if d.is_dir() and ((d / "annotations.json").is_file()
                                                            or (d / "groundtruth.json").is_file()))


def count_frames(folders: Sequence[PathLike]) -> int:
    return sum(len(read_sequence(f)["frames"]) for f in folders)


def train_codebooks(items: Sequence[LabelledImage] | Iterator[LabelledImage], sizes: tuple[int, int, int] = (128, 256, 1000),
                    settings: FeatureSettings = FeatureSettings(), pixels_per_image: int = 400,
                    blocks_per_image: int = 200, seed: int = 0, device: str = "cpu",
                    progress: bool = False, total: Optional[int] = None) -> AttributeFeatures:
    """k-means codebooks from descriptors sampled inside the boxes of ``items``."""
    from tqdm import tqdm

    g = torch.Generator().manual_seed(seed)
    lab, tex, hog = [], [], []
    for item in tqdm(items, total=total, desc="codebook samples", unit="image", disable=not progress, leave=False):
        rgb = as_image(item.image())
        boxes = as_boxes(item.boxes, rgb.shape[-1], rgb.shape[-2])
        s = frame_samples(rgb, boxes, settings)
        if s.lab.shape[0]:
            i = torch.randperm(s.lab.shape[0], generator=g)[:pixels_per_image]
            lab.append(s.lab[i].float())
            tex.append(s.texton[i].float())
        if s.hog.shape[0]:
            i = torch.randperm(s.hog.shape[0], generator=g)[:blocks_per_image]
            hog.append(s.hog[i].float())
    if not lab or not hog:
        raise InputError("no descriptors to train codebooks from (no boxes?)")
    kc, kt, kh = sizes
    centres = [kmeans(torch.cat(x).to(device), k, seed=seed + j).centres.cpu()
               for j, (x, k) in enumerate(((lab, kc), (tex, kt), (hog, kh)))]
    return AttributeFeatures(*centres, settings)


class SimAttributeDataModule(AttributeDataModule):
    """The simulator's attribute dataset as a LightningDataModule.

    Args:
        root: folder of rendered sequences (rendered on demand in ``setup``).
        scenes, seeds: sequences ``(scene, seed)`` for every pair (``zip`` if ``pairs``).
        features: extractor with codebooks; None = train codebooks on these sequences first
            (then available as ``self.features``).
        codebook_sizes: ``(Kc, Kt, Kh)`` when codebooks are trained here.
        settings: descriptor settings when codebooks are trained here.
        names: attribute order (default: the configuration's 30).
        render: rendering settings.
        cache: optional ``.safetensors`` feature-set file (loaded if present, else written); the
            codebooks trained here go beside it (``<cache>.codebooks.safetensors``).
        folders: use these sequence folders (rendered or ``aom sim`` ones) instead of rendering
            ``scenes x seeds``.
    """

    def __init__(self, root: PathLike, scenes: Sequence[str] = TRAIN_SCENES, seeds: Sequence[int] = (0,),
                 features: Optional[AttributeFeatures] = None, codebook_sizes: tuple[int, int, int] = (128, 256, 1000),
                 settings: FeatureSettings = FeatureSettings(), names: Optional[Sequence[str]] = None,
                 render: RenderSettings = RenderSettings(), pairs: bool = False, cache: Optional[PathLike] = None,
                 progress: bool = False, folders: Optional[Sequence[PathLike]] = None, **kw) -> None:
        super().__init__(**kw)
        self.root = Path(root)
        self.sequences = list(zip(scenes, seeds)) if pairs else [(s, int(d)) for d in seeds for s in scenes]
        self.features = features
        self.codebook_sizes = tuple(codebook_sizes)
        self.settings = settings
        self.names = tuple(names) if names is not None else tuple(GeneralConfig().attributes)
        self.render = render
        self.cache = None if cache is None else Path(cache)
        self.progress = progress
        self.given = None if folders is None else [Path(f) for f in folders]
        self.folders: list[Path] = []

    def prepare(self) -> list[Path]:
        """Render the sequences that are not on disk yet; sequences the simulator cannot build
        (no camera path for that seed) are skipped with a warning."""
        import logging

        from tqdm import tqdm

        if self.given is not None:
            self.folders = list(self.given)
            return self.folders
        folders = []
        for scene, seed in tqdm(self.sequences, desc="render", unit="seq", disable=not self.progress, leave=False):
            try:
                folders.append(render_sequence(self.root, scene, seed, self.render))
            except InputError as exc:
                logging.getLogger(__name__).warning("skipping %s seed %d: %s", scene, seed, exc)
        self.folders = folders
        return folders

    def _codebook_file(self) -> Optional[Path]:
        return None if self.cache is None else self.cache.with_name(self.cache.stem + ".codebooks.safetensors")

    def build(self) -> AttributeFeatureSet:
        cb = self._codebook_file()
        if self.cache is not None and self.cache.is_file() and (self.features is not None or cb.is_file()):
            if self.features is None:
                self.features = load_codebooks(cb)
            return AttributeFeatureSet.load(self.cache)
        folders = self.prepare()
        if self.features is None:
            self.features = train_codebooks(labelled_images(folders, self.names), self.codebook_sizes, self.settings,
                                            progress=self.progress, total=count_frames(folders))
            if cb is not None:
                save_codebooks(self.features, cb)
        data = extract_feature_set(labelled_images(folders, self.names), self.features, self.names,
                                   progress=self.progress, total=count_frames(folders))
        if self.cache is not None:
            data.save(self.cache)
        return data
