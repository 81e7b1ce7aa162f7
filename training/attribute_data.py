"""Attribute datasets: feature sets, full-batch loaders and LightningDataModules.

A :class:`AttributeFeatureSet` is what training needs: the ``(N, F)`` feature matrix of N boxes,
their ``(N, K)`` 0/1 labels, which labels are known, and a group id per box (the object
instance, image or sequence) so that train/validation splits never share an object.

Data modules (heavy work only in ``setup``, seeded splits by group):

* :class:`FeatureSetDataModule` — a feature set in memory or in a ``.safetensors`` file;
* :class:`APascalDataModule` — the aPascal / aYahoo annotation format (Farhadi et al. 2009):
  one line per object ``image class x0 y0 x1 y1 a_1 ... a_64`` with 1-based inclusive VOC
  boxes and the 64 attributes of :data:`APASCAL_ATTRIBUTES`; images looked up in the given
  folders. The 20 attributes of Table 1.1 are all among the 64; the colour attributes are
  not, so they stay unknown (and untrained) with this data;
* :class:`~training.sim_attributes.SimAttributeDataModule` — the simulator's scenes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator, Optional, Sequence

import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from aom_torch.core.errors import InputError, PathLike
from aom_torch.features.extractor import AttributeFeatures

APASCAL_ATTRIBUTES: tuple[str, ...] = (
    "2D Boxy", "3D Boxy", "Round", "Vert Cyl", "Horiz Cyl", "Occluded", "Tail", "Beak", "Head", "Ear", "Snout",
    "Nose", "Mouth", "Hair", "Face", "Eye", "Torso", "Hand", "Arm", "Leg", "Foot/Shoe", "Wing", "Propeller",
    "Jet engine", "Window", "Row Wind", "Wheel", "Door", "Headlight", "Taillight", "Side mirror", "Exhaust",
    "Pedal", "Handlebars", "Engine", "Sail", "Mast", "Text", "Label", "Furn. Leg", "Furn. Back", "Furn. Seat",
    "Furn. Arm", "Horn", "Rein", "Saddle", "Leaf", "Flower", "Stem/Trunk", "Pot", "Screen", "Skin", "Metal",
    "Plastic", "Wood", "Cloth", "Furry", "Glass", "Feather", "Wool", "Clear", "Shiny", "Vegetation", "Leather",
)
"""The 64 attribute names of aPascal/aYahoo, in the column order of the annotation files."""

APASCAL_TO_OURS: dict[str, str] = {
    "Metal": "metal", "Plastic": "plastic", "Cloth": "cloth", "Glass": "glass", "Wood": "wood", "Wool": "wool",
    "Leather": "leather", "2D Boxy": "2d_boxy", "3D Boxy": "3d_boxy", "Round": "round",
    "Vert Cyl": "vertical_cylinder", "Horiz Cyl": "horizontal_cylinder", "Clear": "clear", "Shiny": "shiny",
    "Text": "text", "Furn. Arm": "furniture_arm", "Furn. Leg": "furniture_leg", "Furn. Back": "furniture_back",
    "Furn. Seat": "furniture_seat", "Screen": "screen",
}
"""aPascal names of the 20 attributes of Table 1.1."""


@dataclass
class AttributeFeatureSet:
    """Features and labels of N boxes.

    Attributes:
        features: ``(N, F)`` float32.
        labels: ``(N, K)`` float32 0/1.
        known: ``(N, K)`` bool, which labels exist.
        groups: ``(N,)`` int64 group of each box (object instance / image).
        names: the K attribute names.
    """

    features: torch.Tensor
    labels: torch.Tensor
    known: torch.Tensor
    groups: torch.Tensor
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        n, k = self.labels.shape
        if self.features.shape[0] != n or self.known.shape != (n, k) or self.groups.shape != (n,) or len(self.names) != k:
            raise InputError(f"feature set: inconsistent shapes features {tuple(self.features.shape)}, labels "
                             f"{tuple(self.labels.shape)}, known {tuple(self.known.shape)}, groups "
                             f"{tuple(self.groups.shape)}, {len(self.names)} names")

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def subset(self, index: torch.Tensor) -> "AttributeFeatureSet":
        return AttributeFeatureSet(self.features[index], self.labels[index], self.known[index], self.groups[index],
                                   self.names)

    def save(self, path: PathLike) -> None:
        """One ``.safetensors`` file (names in its metadata)."""
        from safetensors.torch import save_file

        save_file({"features": self.features.contiguous(), "labels": self.labels.contiguous(),
                   "known": self.known.to(torch.uint8).contiguous(), "groups": self.groups.contiguous()},
                  str(path), metadata={"names": "\n".join(self.names)})

    @classmethod
    def load(cls, path: PathLike) -> "AttributeFeatureSet":
        from safetensors import safe_open

        p = Path(path)
        if not p.is_file():
            raise InputError("feature set file is missing", p)
        with safe_open(str(p), "pt") as f:
            names = tuple((f.metadata() or {}).get("names", "").split("\n"))
            t = {k: f.get_tensor(k) for k in f.keys()}
        return cls(t["features"].float(), t["labels"].float(), t["known"].bool(), t["groups"].long(), names)

    @classmethod
    def concat(cls, sets: Sequence["AttributeFeatureSet"]) -> "AttributeFeatureSet":
        if not sets:
            raise InputError("no feature sets to concatenate")
        names = sets[0].names
        if any(s.names != names for s in sets):
            raise InputError("feature sets over different attribute lists")
        return cls(torch.cat([s.features for s in sets]), torch.cat([s.labels for s in sets]),
                   torch.cat([s.known for s in sets]), torch.cat([s.groups for s in sets]), names)


class FullBatch(Dataset):
    """The whole set as one batch ``(features, labels, known)``, ``repeats`` times (full-batch
    optimisation: one training step per item)."""

    def __init__(self, data: AttributeFeatureSet, repeats: int = 1) -> None:
        self.batch = (data.features, data.labels, data.known)
        self.repeats = repeats

    def __len__(self) -> int:
        return self.repeats

    def __getitem__(self, i: int):
        return self.batch


def group_split(groups: torch.Tensor, val_fraction: float, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Indices of a seeded train/validation split that keeps each group on one side."""
    uniq = torch.unique(groups)
    g = torch.Generator().manual_seed(seed)
    perm = uniq[torch.randperm(len(uniq), generator=g)]
    n_val = int(round(val_fraction * len(uniq)))
    if val_fraction > 0 and len(uniq) > 1:
        n_val = min(max(n_val, 1), len(uniq) - 1)
    val_groups = perm[:n_val]
    is_val = torch.isin(groups, val_groups)
    return (~is_val).nonzero()[:, 0], is_val.nonzero()[:, 0]


class AttributeDataModule(pl.LightningDataModule):
    """Base: :meth:`build` makes the feature set (in ``setup``), split by group.

    Args:
        val_fraction: share of groups held out for validation (0: none).
        seed: seed of the split.
        steps_per_epoch: full-batch steps per epoch (validation runs after each epoch).
    """

    def __init__(self, val_fraction: float = 0.2, seed: int = 0, steps_per_epoch: int = 25) -> None:
        super().__init__()
        self.val_fraction, self.seed, self.steps_per_epoch = val_fraction, seed, steps_per_epoch
        self.data: Optional[AttributeFeatureSet] = None
        self.train_set: Optional[AttributeFeatureSet] = None
        self.val_set: Optional[AttributeFeatureSet] = None

    def build(self) -> AttributeFeatureSet:  # pragma: no cover - abstract
        raise NotImplementedError

    def setup(self, stage: Optional[str] = None) -> None:
        if self.data is None:
            self.data = self.build()
            tr, va = group_split(self.data.groups, self.val_fraction, self.seed)
            self.train_set = self.data.subset(tr)
            self.val_set = self.data.subset(va) if len(va) else None

    def train_dataloader(self) -> DataLoader:
        return DataLoader(FullBatch(self.train_set, self.steps_per_epoch), batch_size=None)

    def val_dataloader(self) -> DataLoader:
        data = self.val_set if self.val_set is not None else self.train_set
        return DataLoader(FullBatch(data, 1), batch_size=None)


class FeatureSetDataModule(AttributeDataModule):
    """A ready feature set (or the path of one saved with :meth:`AttributeFeatureSet.save`)."""

    def __init__(self, data: AttributeFeatureSet | PathLike, **kw) -> None:
        super().__init__(**kw)
        self._source = data

    def build(self) -> AttributeFeatureSet:
        if isinstance(self._source, AttributeFeatureSet):
            return self._source
        return AttributeFeatureSet.load(self._source)


# ---- extraction over many images ----------------------------------------------------------
@dataclass
class LabelledImage:
    """One image's boxes with labels: ``boxes (D, 4)``, ``labels (D, K)``, ``known (D, K)``, ``groups (D,)``."""

    image: Callable[[], np.ndarray]
    boxes: np.ndarray
    labels: np.ndarray
    known: np.ndarray
    groups: np.ndarray


def extract_feature_set(items: Iterable[LabelledImage], features: AttributeFeatures, names: Sequence[str],
                        progress: bool = False, total: Optional[int] = None) -> AttributeFeatureSet:
    """Features of every labelled box (one batched extraction per image)."""
    from tqdm import tqdm

    xs, ys, ks, gs = [], [], [], []
    for item in tqdm(items, total=total, desc="features", unit="image", disable=not progress, leave=False):
        if len(item.boxes) == 0:
            continue
        xs.append(features.extract(item.image(), item.boxes).cpu())
        ys.append(torch.as_tensor(item.labels, dtype=torch.float32))
        ks.append(torch.as_tensor(item.known, dtype=torch.bool))
        gs.append(torch.as_tensor(item.groups, dtype=torch.int64))
    if not xs:
        raise InputError("no labelled boxes to extract features from")
    return AttributeFeatureSet(torch.cat(xs), torch.cat(ys), torch.cat(ks), torch.cat(gs), tuple(names))


# ---- aPascal / aYahoo -----------------------------------------------------------------------
@dataclass(frozen=True)
class APascalRecord:
    """One annotation line: image file name, class, half-open 0-based box, 64 attribute labels."""

    image: str
    class_name: str
    box: tuple[float, float, float, float]
    attributes: tuple[int, ...]


def read_apascal(path: PathLike) -> list[APascalRecord]:
    """Parse an aPascal/aYahoo annotation file (``apascal_train.txt``, ``ayahoo_test.txt``, ...).

    VOC boxes are 1-based and inclusive; they become half-open 0-based ``[x0 - 1, y0 - 1, x1, y1]``.
    Blank lines and ``#`` comments are skipped; a bad line raises :class:`InputError` naming it.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError("annotation file is missing", p)
    out = []
    for lineno, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) != 6 + len(APASCAL_ATTRIBUTES):
            raise InputError(f"expected 'image class x0 y0 x1 y1' and {len(APASCAL_ATTRIBUTES)} attribute "
                             f"values, got {len(parts)} fields", p, lineno)
        try:
            x0, y0, x1, y1 = (float(v) for v in parts[2:6])
            attrs = tuple(int(v) for v in parts[6:])
        except ValueError:
            raise InputError("box and attribute values must be numbers", p, lineno) from None
        if any(a not in (0, 1) for a in attrs):
            raise InputError("attribute values must be 0 or 1", p, lineno)
        out.append(APascalRecord(parts[0], parts[1], (x0 - 1.0, y0 - 1.0, x1, y1), attrs))
    return out


class APascalDataModule(AttributeDataModule):
    """Attribute data in the aPascal/aYahoo format, for users who have those images.

    Args:
        annotations: annotation file(s).
        image_dirs: folders searched, in order, for each image file name.
        features: the extractor (codebooks) to compute features with.
        names: attribute order of the labels (default: the configuration's 30); names without an
            aPascal column stay unknown.
        classes: keep only these object classes (default: all).
        cache: optional ``.safetensors`` file: loaded if it exists, written after extraction.
    """

    def __init__(self, annotations: PathLike | Sequence[PathLike], image_dirs: PathLike | Sequence[PathLike],
                 features: AttributeFeatures, names: Optional[Sequence[str]] = None,
                 classes: Optional[Sequence[str]] = None, cache: Optional[PathLike] = None, **kw) -> None:
        super().__init__(**kw)
        from aom_torch.config import GeneralConfig

        self.annotations = [Path(a) for a in ([annotations] if isinstance(annotations, (str, Path)) else annotations)]
        self.image_dirs = [Path(d) for d in ([image_dirs] if isinstance(image_dirs, (str, Path)) else image_dirs)]
        self.features = features
        self.names = tuple(names) if names is not None else tuple(GeneralConfig().attributes)
        self.classes = None if classes is None else set(classes)
        self.cache = None if cache is None else Path(cache)

    def _find(self, name: str, source: Path) -> Path:
        for d in self.image_dirs:
            if (d / name).is_file():
                return d / name
        raise InputError(f"image {name!r} not found in {[str(d) for d in self.image_dirs]}", source)

    def items(self) -> Iterator[LabelledImage]:
        from aom_torch.io.images import read_rgb

        ours = {o: APASCAL_ATTRIBUTES.index(a) for a, o in APASCAL_TO_OURS.items()}
        by_image: dict[tuple[Path, str], list[APascalRecord]] = {}
        for ann in self.annotations:
            for r in read_apascal(ann):
                if self.classes is None or r.class_name in self.classes:
                    by_image.setdefault((ann, r.image), []).append(r)
        group_ids = {key: i for i, key in enumerate(sorted(by_image, key=lambda k: (str(k[0]), k[1])))}
        for (ann, name), recs in by_image.items():
            path = self._find(name, ann)
            labels = np.zeros((len(recs), len(self.names)), np.float32)
            known = np.zeros((len(recs), len(self.names)), bool)
            for j, n in enumerate(self.names):
                if n in ours:
                    labels[:, j] = [r.attributes[ours[n]] for r in recs]
                    known[:, j] = True
            yield LabelledImage(lambda p=path: read_rgb(p), np.array([r.box for r in recs], np.float64),
                                labels, known, np.full(len(recs), group_ids[(ann, name)], np.int64))

    def build(self) -> AttributeFeatureSet:
        if self.cache is not None and self.cache.is_file():
            return AttributeFeatureSet.load(self.cache)
        data = extract_feature_set(self.items(), self.features, self.names)
        if self.cache is not None:
            data.save(self.cache)
        return data


def save_codebooks(features: AttributeFeatures, path: PathLike) -> None:
    """The three codebooks and their settings in one ``.safetensors`` file."""
    import json

    from safetensors.torch import save_file

    save_file({"colour_centres": features.colour_centres.cpu().contiguous(),
               "texton_centres": features.texton_centres.cpu().contiguous(),
               "hog_centres": features.hog_centres.cpu().contiguous()},
              str(path), metadata={"settings": json.dumps(features.settings.to_dict())})


def load_codebooks(path: PathLike) -> AttributeFeatures:
    """Inverse of :func:`save_codebooks`."""
    import json

    from safetensors import safe_open

    from aom_torch.features.extractor import FeatureSettings

    p = Path(path)
    if not p.is_file():
        raise InputError("codebook file is missing", p)
    with safe_open(str(p), "pt") as f:
        settings = FeatureSettings.from_dict(json.loads((f.metadata() or {}).get("settings", "{}")))
        t = {k: f.get_tensor(k) for k in f.keys()}
    return AttributeFeatures(t["colour_centres"], t["texton_centres"], t["hog_centres"], settings)


def positive_rate(data: AttributeFeatureSet) -> torch.Tensor:
    """``(K,)`` fraction of positive labels among known ones (NaN where none is known)."""
    n = data.known.sum(0).double()
    pos = (data.labels.double() * data.known).sum(0)
    return torch.where(n > 0, pos / n.clamp(min=1), torch.full_like(n, math.nan))
