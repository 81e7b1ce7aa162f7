"""Features pooled over each detection's segmentation mask, beside the box features of §4.2.1.

The box histograms (:class:`~aom_torch.features.extractor.AttributeFeatures`) mix an object's
colour, texture and edges with the background inside its box. For the attributes of the
object's own surface (material, colour, shininess) and its shape, this module adds, per
detection, features of the pixels of its mask only:

* the colour, texton and HOG code histograms of the samples whose centre lies in the mask
  (the same samples and codes as the box histograms, one region: ``Kc + Kt + Kh`` values);
* appearance statistics of the mask's full-resolution pixels (:func:`appearance_statistics`):
  appendix A's HSV fractions (:func:`aom_torch.attributes.colour.colour_fractions`), value and
  saturation histograms, the value histogram relative to the frame's median brightness (the
  albedo-based truth of black / gray / light / bright is seen through shading), a highlight
  fraction, and the fraction of the box the mask fills;
* material statistics of the mask's pixels (:func:`material_statistics`): value percentiles,
  highlights against the surface's own median (how many, how sharp, how saturated against the
  body: the simulator tints metal highlights by the albedo and leaves plastic ones white), the
  texture energy of neighbour differences, and the brightness against the box's background;
* shape statistics of the mask's 3D points (:func:`shape_statistics`, with depth and pose):
  principal extents and their ratios, the verticality of the principal axes and the residuals
  of a line and of a circle fitted to the points' horizontal footprint (boxes have straight
  sides, cylinders and discs round ones).

Every value lies in [0, 1], so one L1 strength suits all (as for the normalised histograms).
A detection without a mask is pooled over its box; one without depth gets zero shape values
and a zero "has depth" flag.

>>> import numpy as np
>>> appearance_statistics(np.full((4, 4, 3), 200, np.uint8), [np.ones((4, 4), bool)], [[0, 0, 4, 4]]).shape
(1, 40)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import torch

from aom_torch.attributes.mask_features import (APPEARANCE_SIZE, EXTENT_SCALE, HEAD_FORMAT, HEAD_KEY,  # noqa: F401
                                                HEAD_TENSOR_NAMES, HEAD_VERSION, MATERIAL_SIZE, MAX_POINTS,
                                                RELATIVE_BINS, RELATIVE_MAX, SATURATION_BINS, SHAPE_SIZE, VALUE_BINS,
                                                appearance_statistics, check_masks, mask_code_histograms,
                                                material_statistics, pixel_statistics, read_mask_head,
                                                shape_statistics)
from aom_torch.core.errors import InputError, PathLike
from aom_torch.features.extractor import AttributeFeatures, FrameSamples


def mask_membership(points: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """``(D, N)`` bool: the pixel under sample centre ``points[n] = (x, y)`` is in mask ``d``.

    Args:
        points: ``(N, 2)`` sample centres in continuous pixel coordinates.
        masks: ``(D, H, W)`` bool.
    """
    if masks.dim() != 3:
        raise InputError(f"masks: expected (D, H, W), got {tuple(masks.shape)}")
    h, w = masks.shape[-2:]
    xi = torch.floor(points[:, 0]).long().clamp(0, w - 1)
    yi = torch.floor(points[:, 1]).long().clamp(0, h - 1)
    return masks[:, yi, xi]


def mask_histograms(codes: torch.Tensor, member: torch.Tensor, num_codes: int) -> torch.Tensor:
    """``(D, K)`` normalised histograms of ``codes (N,)`` over the samples with ``member[d]``
    (an empty mask gives zeros)."""
    d = member.shape[0]
    hist = torch.zeros(d, num_codes, dtype=torch.float32, device=codes.device)
    if codes.numel():
        hist = hist.scatter_add(1, codes[None].expand(d, -1).long(), member.to(torch.float32))
    return hist / hist.sum(1, keepdim=True).clamp(min=1.0)




def mask_feature_size(features: AttributeFeatures) -> int:
    """Length of the mask-pooled vector: ``Kc + Kt + Kh + APPEARANCE_SIZE + SHAPE_SIZE + MATERIAL_SIZE``."""
    return sum(features.sizes) + APPEARANCE_SIZE + SHAPE_SIZE + MATERIAL_SIZE


def _mask_tensor(masks: Optional[Sequence[Optional[np.ndarray]]], boxes: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """``(D, H, W)`` bool: each detection's mask cut to its box (its box where the mask is None)."""
    d = boxes.shape[0]
    if masks is not None and len(masks) != d:
        raise InputError(f"masks: {len(masks)} masks for {d} boxes")
    out = torch.zeros(d, h, w, dtype=torch.bool)
    for i, (x0, y0, x1, y1) in enumerate(boxes.round().long().tolist()):
        m = None if masks is None else masks[i]
        if m is None:
            out[i, y0:y1, x0:x1] = True
            continue
        a = np.asarray(m)
        if a.shape != (h, w):
            raise InputError(f"masks[{i}]: expected shape ({h}, {w}) like the image, got {a.shape}")
        out[i, y0:y1, x0:x1] = torch.from_numpy(np.ascontiguousarray(a[y0:y1, x0:x1] != 0))
    return out


@dataclass
class BoxStage:
    """What :func:`box_stage` computes for a frame's detections before their masks are known: the
    image, the clamped boxes, the descriptors, their codes and the box features (§4.2.1)."""

    rgb: torch.Tensor
    boxes: torch.Tensor
    samples: Optional[FrameSamples]
    codes: tuple
    box: torch.Tensor
    """``(D, features.feature_size)`` float32 box features (CPU)."""


def box_stage(features: AttributeFeatures, image, boxes) -> BoxStage:
    """The mask-free part of :func:`pooled_features`: one pass of the descriptors, one
    quantisation and the box histograms. It reads neither masks nor depth, so a frame loop can
    run it in a worker thread while the frame is segmented (:mod:`aom_torch.mapping.pipeline`)."""
    from aom_torch.features._checks import as_boxes, as_image

    dev = features.colour_centres.device
    rgb = as_image(image, device=dev)
    h, w = int(rgb.shape[-2]), int(rgb.shape[-1])
    b = as_boxes(boxes, w, h, device=dev)
    d = b.shape[0]
    if d == 0:
        return BoxStage(rgb, b, None, (), torch.zeros(0, features.feature_size))
    with torch.no_grad():
        s, codes = features.samples_and_codes(rgb, b)
        box = features.histograms(s, codes, b)
    return BoxStage(rgb, b, s, codes, box.cpu().float())


def mask_stage(features: AttributeFeatures, st: BoxStage, masks: Optional[Sequence[Optional[np.ndarray]]] = None,
               depth: Optional[np.ndarray] = None, intrinsics: Optional[Sequence[float]] = None,
               T_world_cam: Optional[np.ndarray] = None, fractions: bool = False, pixels: Optional[np.ndarray] = None):
    """The rest of :func:`pooled_features` once the masks are known: ``(box, pooled)`` features;
    with ``fractions`` also the masks' HSV fractions ``(D, 10)`` float64 (the appearance
    statistics' first columns, :func:`~aom_torch.attributes.colour.hue_probabilities` reuses them).
    ``pixels``: the ``(H, W, 3)`` uint8 image ``st.rgb`` was made from (``/ 255``, the same float32
    values), read by the pixel statistics instead of ``st.rgb`` (their compiled kernels take uint8)."""
    b, rgb = st.boxes, st.rgb
    d = b.shape[0]
    if d == 0:
        empty = (st.box, torch.zeros(0, mask_feature_size(features)))
        return empty + (np.zeros((0, 10)),) if fractions else empty
    h, w = int(rgb.shape[-2]), int(rgb.shape[-1])
    kc, kt, kh = features.sizes
    s, codes = st.samples, st.codes
    if b.device.type == "cpu":      # numpy's membership and histograms: the same values, without the (D, H, W) masks
        check_masks(masks, d, h, w)
        ml = [None] * d if masks is None else list(masks)
        pooled = torch.from_numpy(mask_code_histograms(s.pixel_xy.numpy(), s.hog_xy.numpy(),
                                                       [c.numpy() for c in codes], b.numpy(), ml, (kc, kt, kh), h, w))
    else:
        with torch.no_grad():
            mt = _mask_tensor(masks, b.cpu(), h, w).to(b.device)
            px = mask_membership(s.pixel_xy, mt)
            hb = mask_membership(s.hog_xy, mt)
            pooled = torch.cat([mask_histograms(codes[0], px, kc), mask_histograms(codes[1], px, kt),
                                mask_histograms(codes[2], hb, kh)], 1).cpu()
        ml = [m.numpy() for m in mt.cpu()]     # the masks cut to their boxes
    if pixels is not None and (pixels.dtype != np.uint8 or pixels.shape != (h, w, 3)):
        raise InputError(f"pixels: expected the ({h}, {w}, 3) uint8 image, got {pixels.shape} {pixels.dtype}")
    img = rgb[0].permute(1, 2, 0).cpu().numpy() if pixels is None else pixels
    bl = b.cpu().tolist()
    app, mat = pixel_statistics(img, ml, bl)  # appearance and material statistics in one pass over the pixels
    shp = shape_statistics(depth, ml, bl, intrinsics, T_world_cam)
    extra = torch.from_numpy(np.concatenate([app, shp, mat], 1)).float()
    out = (st.box, torch.cat([pooled, extra], 1))
    return out + (app[:, :10],) if fractions else out


def pooled_features(features: AttributeFeatures, image, boxes, masks: Optional[Sequence[Optional[np.ndarray]]] = None,
                    depth: Optional[np.ndarray] = None, intrinsics: Optional[Sequence[float]] = None,
                    T_world_cam: Optional[np.ndarray] = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Box features (§4.2.1, equal to ``features.extract(image, boxes)``) and mask-pooled
    features of every detection, from one pass of the descriptors and one quantisation
    (:func:`box_stage`, then :func:`mask_stage`).

    Args:
        features: extractor with codebooks.
        image, boxes: as :meth:`AttributeFeatures.extract` (boxes are clamped as there).
        masks: per detection an ``(H, W)`` mask or None (pooled over its box); None = no masks.
        depth, intrinsics, T_world_cam: for :func:`shape_statistics` (optional).
    Returns:
        ``(D, features.feature_size)`` and ``(D, mask_feature_size(features))`` float32 (CPU).
    """
    return mask_stage(features, box_stage(features, image, boxes), masks, depth, intrinsics, T_world_cam)




class MaskAttributeHead:
    """Logistic regressions on ``[box features, mask-pooled features(, class one-hot)]`` for the
    attributes in ``use`` (the others keep the box model): ``P = sigmoid([X_box, X_mask, c] W^T + b)``.

    Stored in the box model's folder, in its two files (:data:`HEAD_KEY`): tensors
    ``mask_head.weight_index`` (int32 flat indices), ``mask_head.weight_value`` (float32) and
    ``mask_head.bias`` in ``attributes.safetensors``; a ``mask_head`` mapping in ``attributes.yaml``
    (``format``, ``version``, ``attributes``, ``use``, ``box_feature_size``, ``mask_feature_size``,
    ``appearance_size``, ``shape_size``, ``material_size`` (version 2), ``classes`` (the one-hot's classes; empty: none) and
    free-form ``training`` / ``metrics``). A folder without them has no head.
    """

    def __init__(self, weight: torch.Tensor, bias: torch.Tensor, names: Sequence[str], use: Sequence[str],
                 box_size: int, mask_size: int, meta: Optional[dict] = None, classes: Sequence[str] = ()) -> None:
        from aom_torch.core.errors import ModelFileError

        self.names = tuple(str(n) for n in names)
        self.use = tuple(str(n) for n in use)
        self.classes = tuple(str(c) for c in classes)
        f = box_size + mask_size + len(self.classes)
        if tuple(weight.shape) != (len(self.names), f) or tuple(bias.shape) != (len(self.names),):
            raise ModelFileError(f"mask head: expected weight ({len(self.names)}, {f}) and bias "
                                 f"({len(self.names)},), got {tuple(weight.shape)} and {tuple(bias.shape)}")
        bad = [n for n in self.use if n not in self.names]
        if bad:
            raise ModelFileError(f"mask head: use lists {bad}, which it has no weights for")
        self.weight, self.bias = weight.float(), bias.float()
        self.box_size, self.mask_size = int(box_size), int(mask_size)
        self.meta = dict(meta or {})

    def probabilities(self, box: torch.Tensor, mask: torch.Tensor, labels: Optional[Sequence[str]] = None) -> torch.Tensor:
        """``(D, K)`` probabilities of all the head's attributes (``labels``: the detections'
        classes, used when the head was trained with a class one-hot; unknown ones give zeros)."""
        parts = [box.float(), mask.float()]
        if self.classes:
            onehot = torch.zeros(box.shape[0], len(self.classes))
            for i, c in enumerate(labels or ()):
                if c in self.classes:
                    onehot[i, self.classes.index(c)] = 1.0
            parts.append(onehot)
        x = torch.cat(parts, 1)
        return torch.sigmoid(torch.addmm(self.bias, x, self.weight.t()))

    def save(self, folder: PathLike) -> Path:
        """Add the head to the box model saved in ``folder`` (its ``attributes.safetensors`` and
        ``attributes.yaml``, rewritten atomically; an earlier head there is replaced)."""
        import os

        import yaml
        from safetensors.torch import load_file, save_file

        from aom_torch.attributes.model import META_FILE, TENSORS_FILE
        from aom_torch.core.errors import ModelFileError

        out = Path(folder)
        tfile, mfile = out / TENSORS_FILE, out / META_FILE
        if not tfile.is_file() or not mfile.is_file():
            raise ModelFileError("save the box model first: the mask head is added to its files", out)
        tensors = {k: v for k, v in load_file(str(tfile)).items() if not k.startswith(HEAD_KEY + ".")}
        flat = self.weight.reshape(-1)
        nz = flat.nonzero()[:, 0]
        tensors.update({HEAD_TENSOR_NAMES[0]: nz.to(torch.int32).contiguous(),
                        HEAD_TENSOR_NAMES[1]: flat[nz].contiguous(), HEAD_TENSOR_NAMES[2]: self.bias.contiguous()})
        meta = yaml.safe_load(mfile.read_text(encoding="utf-8"))
        head = {"format": HEAD_FORMAT, "version": HEAD_VERSION, "attributes": list(self.names), "use": list(self.use),
                "box_feature_size": self.box_size, "mask_feature_size": self.mask_size,
                "appearance_size": APPEARANCE_SIZE, "shape_size": SHAPE_SIZE, "material_size": MATERIAL_SIZE,
                "classes": list(self.classes),
                "nonzero_weights": int(nz.numel())}
        head.update(self.meta)
        meta[HEAD_KEY] = head
        for path, write in ((tfile, lambda p: save_file(tensors, str(p))),
                            (mfile, lambda p: p.write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8"))):
            tmp = path.with_name(path.name + ".tmp")
            write(tmp)
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        return out

    @classmethod
    def load(cls, folder: PathLike, features: AttributeFeatures) -> Optional["MaskAttributeHead"]:
        """The head in the model ``folder``, None if it has none; an inconsistent head raises
        :class:`~aom_torch.core.errors.ModelFileError` naming the file."""
        h = read_mask_head(folder, features.feature_size, mask_feature_size(features))
        if h is None:
            return None
        w = torch.zeros(len(h.names) * h.num_features)
        w[torch.from_numpy(h.index)] = torch.from_numpy(h.value)
        return cls(w.view(len(h.names), h.num_features), torch.from_numpy(h.bias), h.names, h.use, h.box_size,
                   h.mask_size, h.meta, h.classes)
