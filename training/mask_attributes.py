"""Box and mask-pooled features of the simulator's rendered sequences (issue 4).

:func:`sequence_features` reads one folder rendered by
:func:`training.sim_attributes.render_sequence` with ``RenderSettings(save_masks=True)`` (RGB,
instance labels, depth, pose) and returns, for every kept box, the box features of §4.2.1 and
the mask-pooled features of :mod:`aom_torch.attributes.pooling`, computed with the true
instance mask (the segmenter's ideal). :func:`cached_feature_set` keeps them in one
``.safetensors`` file per sequence.

A folder rendered without masks raises :class:`~aom_torch.core.errors.InputError`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from aom_torch.core.errors import InputError, PathLike
from aom_torch.features.extractor import AttributeFeatures
from training.attribute_data import AttributeFeatureSet
from training.sim_attributes import object_group


def sequence_features(folder: PathLike, features: AttributeFeatures, names: Sequence[str],
                      frame_step: int = 1, segmenter=None) -> dict[str, torch.Tensor]:
    """``{"box" (N, F), "mask" (N, M), "labels" (N, K), "known" (N, K), "groups" (N,)}`` of one
    sequence (every ``frame_step``-th kept frame). Masks are the true instance masks, or with
    ``segmenter`` (a :mod:`aom_torch.mapping.pipeline` segmenter, e.g. ``make_segmenter("hcs", cfg)``)
    its masks of the boxes as detections, as ``aom map`` would pass them to the scorer."""
    import cv2

    from aom_torch.attributes.pooling import mask_feature_size, pooled_features
    from aom_torch.io.images import read_depth, read_rgb

    root = Path(folder)
    meta = json.loads((root / "annotations.json").read_text(encoding="utf-8"))
    box, mask, lab, known, groups = [], [], [], [], []
    for fr in meta["frames"][::max(1, int(frame_step))]:
        if "mask" not in fr:
            raise InputError("rendered without masks (RenderSettings(save_masks=True))", root)
        img = read_rgb(root / fr["file"])
        inst = cv2.imread(str(root / fr["mask"]), cv2.IMREAD_UNCHANGED)
        depth = read_depth(root / fr["depth"])
        ids = fr["objects"]
        masks = [inst == i + 1 for i in ids]
        if segmenter is not None:
            from aom_torch.core.types import CameraIntrinsics, Frame, make_detection

            h, w = img.shape[:2]
            frame = Frame(img, depth, CameraIntrinsics(*meta["intrinsics"], w, h), np.asarray(fr["T_world_cam"]), 0.0)
            dets = [make_detection(meta["objects"][str(i)]["class"], b, 1.0, w, h) for i, b in zip(ids, fr["boxes"])]
            masks = list(segmenter.segment(frame, dets))
        xb, xm = pooled_features(features, img, fr["boxes"], masks, depth,
                                 meta["intrinsics"], np.asarray(fr["T_world_cam"]))
        box.append(xb)
        mask.append(xm)
        attrs = [meta["objects"][str(i)]["attributes"] for i in ids]
        lab.append(torch.tensor([[a.get(n, 0) for n in names] for a in attrs], dtype=torch.float32))
        known.append(torch.tensor([[n in a for n in names] for a in attrs], dtype=torch.bool))
        groups.append(torch.tensor([object_group(meta["scene"], int(meta["seed"]), int(i)) for i in ids]))
    if not box:
        k = len(names)
        return {"box": torch.zeros(0, features.feature_size), "mask": torch.zeros(0, mask_feature_size(features)),
                "labels": torch.zeros(0, k), "known": torch.zeros(0, k, dtype=torch.bool),
                "groups": torch.zeros(0, dtype=torch.int64)}
    return {"box": torch.cat(box), "mask": torch.cat(mask), "labels": torch.cat(lab), "known": torch.cat(known),
            "groups": torch.cat(groups).long()}


def cached_features(folder: PathLike, features: AttributeFeatures, names: Sequence[str], cache: PathLike,
                    frame_step: int = 1, segmenter=None) -> dict:
    """:func:`sequence_features`, read from / written to ``cache/<folder name>.safetensors``
    (the file of an earlier call is reused whatever its ``frame_step``; one whose mask features
    are of another length, an older pooling version, is recomputed)."""
    from safetensors.torch import load_file, save_file

    from aom_torch.attributes.pooling import mask_feature_size

    p = Path(cache) / f"{Path(folder).name}.safetensors"
    if p.is_file():
        t = load_file(str(p))
        t["known"] = t["known"].bool()
        if t["mask"].shape[1] == mask_feature_size(features):
            return t                     # otherwise the file is of an older pooling version: recomputed
    t = sequence_features(folder, features, names, frame_step, segmenter)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    save_file({k: v.to(torch.uint8) if k == "known" else v.contiguous() for k, v in t.items()}, str(tmp))
    tmp.replace(p)
    return t


def sequence_classes(folder: PathLike, frame_step: int = 1) -> list[str]:
    """Class name of every box of :func:`sequence_features` (same order)."""
    meta = json.loads((Path(folder) / "annotations.json").read_text(encoding="utf-8"))
    return [meta["objects"][str(i)]["class"] for fr in meta["frames"][::max(1, int(frame_step))] for i in fr["objects"]]


def class_one_hot(labels: Sequence[str], classes: Sequence[str]) -> torch.Tensor:
    """``(N, C)`` float32 one-hot of ``labels`` over ``classes`` (an unknown label: zeros)."""
    out = torch.zeros(len(labels), len(classes))
    index = {c: j for j, c in enumerate(classes)}
    for i, c in enumerate(labels):
        if c in index:
            out[i, index[c]] = 1.0
    return out


def feature_set(parts: Sequence[dict], names: Sequence[str], use: str = "both") -> AttributeFeatureSet:
    """One :class:`AttributeFeatureSet` of several sequences' features: ``use`` = ``box``,
    ``mask`` or ``both`` (box then mask columns)."""
    cols = {"box": ("box",), "mask": ("mask",), "both": ("box", "mask")}[use]
    x = torch.cat([torch.cat([p[c] for c in cols], 1) for p in parts])
    return AttributeFeatureSet(x, torch.cat([p["labels"] for p in parts]), torch.cat([p["known"] for p in parts]),
                               torch.cat([p["groups"] for p in parts]), tuple(names))


def fit_logistic(data: AttributeFeatureSet, alpha: float, max_steps: int = 5000):
    """All attributes' L1 logistic regressions on ``data`` (:func:`training.attributes.fit_attributes`):
    ``(weight (K, F), bias (K,), trained (K,), seconds)``."""
    from training.attribute_data import FeatureSetDataModule
    from training.attributes import fit_attributes

    r = fit_attributes(FeatureSetDataModule(data, val_fraction=0.0, steps_per_epoch=100), alpha, max_steps=max_steps)
    m = r.module
    return m.weight.detach().cpu().clone(), m.bias.detach().cpu().clone(), m.trained.detach().cpu().clone(), r.seconds


def scores(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    return torch.addmm(bias, x.float(), weight.t())


def choose_per_attribute(val_auc: dict[str, torch.Tensor], names: Sequence[str]) -> list[str]:
    """Per attribute the candidate (a key of ``val_auc``) of highest validation AUC (NaN counts
    as worst; ties go to the first key)."""
    keys = list(val_auc)
    table = torch.stack([torch.nan_to_num(val_auc[k].double(), nan=-1.0) for k in keys])      # (C, K)
    return [keys[int(table[:, j].argmax())] for j in range(len(names))]
