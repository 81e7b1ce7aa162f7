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

from aom_torch.attributes.colour import colour_fractions
from aom_torch.core.errors import InputError, PathLike
from aom_torch.features.extractor import AttributeFeatures, FrameSamples, frame_samples
from aom_torch.features.histograms import region_histograms
from aom_torch.features.quantize import nearest_centre

VALUE_BINS = 8
SATURATION_BINS = 4
RELATIVE_BINS = 8
RELATIVE_MAX = 2.0
"""Relative value histogram: ``V / median(V of the frame)`` in ``RELATIVE_BINS`` bins over [0, 2)."""
APPEARANCE_SIZE = 10 + VALUE_BINS + SATURATION_BINS + RELATIVE_BINS + 2 + 8
SHAPE_SIZE = 15
MAX_POINTS = 3000
"""Shape statistics use at most this many of a mask's 3D points (evenly strided)."""
EXTENT_SCALE = 2.0
"""Metres mapped to 1 in the extent features (clipped)."""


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


def _box_slices(box, width: int, height: int) -> tuple[slice, slice]:
    x0, y0 = int(np.clip(np.floor(box[0]), 0, width)), int(np.clip(np.floor(box[1]), 0, height))
    x1, y1 = int(np.clip(np.ceil(box[2]), 0, width)), int(np.clip(np.ceil(box[3]), 0, height))
    return slice(y0, max(y1, y0)), slice(x0, max(x1, x0))


def _hist(v: np.ndarray, bins: int, hi: float) -> np.ndarray:
    if len(v) == 0:
        return np.zeros(bins)
    i = np.clip((v * (bins / hi)).astype(np.int64), 0, bins - 1)
    return np.bincount(i, minlength=bins)[:bins] / len(v)


def appearance_statistics(rgb: np.ndarray, masks: Sequence[Optional[np.ndarray]],
                          boxes: Sequence[Sequence[float]]) -> np.ndarray:
    """``(D, APPEARANCE_SIZE)`` colour statistics of each mask's pixels (the box's if the mask is
    None or empty inside the box), all in [0, 1].

    Columns: 10 HSV fractions (:data:`~aom_torch.attributes.colour.COLOUR_NAMES` order),
    ``VALUE_BINS`` value and ``SATURATION_BINS`` saturation fractions, ``RELATIVE_BINS``
    fractions of value relative to the frame's median value, the highlight fraction (value
    >= 0.9, saturation < 0.2), the fill fraction of the box, and 8 fractions of the
    mask's pixels per octant of the LAB-like opponent plane (hue in coarse octants, any
    saturation above 0.08)."""
    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[2] != 3:
        raise InputError(f"rgb: expected (H, W, 3), got {img.shape}")
    h, w = img.shape[:2]
    f = img.astype(np.float32) / (255.0 if img.dtype == np.uint8 else 1.0)
    vmed = float(np.median(f[::4, ::4].max(axis=2))) if h and w else 0.0
    out = np.zeros((len(boxes), APPEARANCE_SIZE))
    for i, box in enumerate(boxes):
        ys, xs = _box_slices(box, w, h)
        crop = f[ys, xs]
        m = masks[i] if i < len(masks) else None
        mm = np.asarray(m, dtype=bool)[ys, xs] if m is not None else None
        px = crop[mm] if mm is not None and mm.any() else crop.reshape(-1, 3)
        area = max(crop.shape[0] * crop.shape[1], 1)
        fill = float(mm.sum()) / area if mm is not None else 1.0
        if len(px) == 0:
            out[i, -9] = fill
            continue
        mx, mn = px.max(axis=1), px.min(axis=1)
        sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-6), 0.0)
        rel = mx / max(vmed, 1e-3)
        r, g, b = px[:, 0], px[:, 1], px[:, 2]
        ang = np.arctan2(np.sqrt(3.0) * (g - b), 2.0 * r - g - b)
        octant = (np.floor((ang + np.pi) / (np.pi / 4)).astype(np.int64)) % 8
        chroma = sat >= 0.08
        oct_hist = np.bincount(octant[chroma], minlength=8)[:8] / len(px)
        k = 0
        for block in (colour_fractions(px), _hist(mx, VALUE_BINS, 1.0), _hist(sat, SATURATION_BINS, 1.0),
                      _hist(rel, RELATIVE_BINS, RELATIVE_MAX), [float(((mx >= 0.9) & (sat < 0.2)).mean())],
                      [fill], oct_hist):
            block = np.asarray(block, dtype=np.float64)
            out[i, k:k + len(block)] = block
            k += len(block)
    return np.clip(out, 0.0, 1.0)


def _fit_residuals(xy: np.ndarray) -> tuple[float, float]:
    """RMS residuals of a least-squares line and circle (Kasa) through 2D points, relative to
    the points' spread (1 = no better than the spread, 0 = exact)."""
    c = xy - xy.mean(0)
    spread = float(np.sqrt((c ** 2).sum(1).mean()))
    if spread < 1e-6 or len(xy) < 5:
        return 0.0, 0.0
    ev = np.linalg.eigvalsh(c.T @ c / len(c))
    line = float(np.sqrt(max(ev[0], 0.0))) / spread
    a = np.c_[2 * c, np.ones(len(c))]
    sol, *_ = np.linalg.lstsq(a, (c ** 2).sum(1), rcond=None)
    rad = float(np.sqrt(max(sol[2] + sol[0] ** 2 + sol[1] ** 2, 0.0)))
    if rad <= 0:
        return min(line, 1.0), 1.0
    res = np.abs(np.sqrt(((c - sol[:2]) ** 2).sum(1)) - rad)
    return min(line, 1.0), min(float(np.sqrt((res ** 2).mean())) / spread, 1.0)


def shape_statistics(depth: Optional[np.ndarray], masks: Sequence[Optional[np.ndarray]],
                     boxes: Sequence[Sequence[float]], intrinsics: Optional[Sequence[float]] = None,
                     T_world_cam: Optional[np.ndarray] = None) -> np.ndarray:
    """``(D, SHAPE_SIZE)`` shape statistics of each mask's 3D points, in [0, 1].

    Args:
        depth: ``(H, W)`` metres (0 = invalid) or None (all zeros).
        masks, boxes: per detection (a None mask uses its box).
        intrinsics: ``(fx, fy, cx, cy)``.
        T_world_cam: ``(4, 4)`` camera-to-world (world z up); None = camera axes (y down).

    Columns: has-depth flag, the three principal extents (2-sigma, / :data:`EXTENT_SCALE`),
    their ratios s2/s1, s3/s1, s3/s2, the absolute up-component of the first and last
    principal axes, the vertical extent and the horizontal footprint's two extents
    (/ :data:`EXTENT_SCALE`), the line and circle residuals of the footprint, and the
    fraction of the mask with valid depth.
    """
    out = np.zeros((len(boxes), SHAPE_SIZE))
    if depth is None or intrinsics is None:
        return out
    d = np.asarray(depth, dtype=np.float32)
    h, w = d.shape[:2]
    fx, fy, cx, cy = (float(v) for v in intrinsics)
    if T_world_cam is not None:
        T = np.asarray(T_world_cam, dtype=np.float64).reshape(4, 4)
        rot, up = T[:3, :3], np.array([0.0, 0.0, 1.0])
    else:
        rot, up = np.eye(3), np.array([0.0, -1.0, 0.0])
    for i, box in enumerate(boxes):
        ys, xs = _box_slices(box, w, h)
        m = masks[i] if i < len(masks) else None
        if m is not None:
            sel = np.asarray(m, dtype=bool)[ys, xs]
        else:
            sel = np.ones((ys.stop - ys.start, xs.stop - xs.start), bool)
        if not sel.any():
            continue
        dd = d[ys, xs]
        ok = sel & (dd > 0) & np.isfinite(dd)
        r, c = np.nonzero(ok)
        if len(r) < 10:
            continue
        step = max(1, len(r) // MAX_POINTS)
        r, c = r[::step], c[::step]
        z = dd[r, c].astype(np.float64)
        u, v = c + xs.start + 0.5, r + ys.start + 0.5
        p = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], 1) @ rot.T
        q = p - np.median(p, 0)
        keep = np.linalg.norm(q, axis=1) < 5 * np.median(np.linalg.norm(q, axis=1)) + 1e-6   # flying pixels
        q = q[keep] - q[keep].mean(0)
        ev, vec = np.linalg.eigh(q.T @ q / max(len(q), 1))
        s = 2 * np.sqrt(np.clip(ev[::-1], 0, None))                    # s1 >= s2 >= s3
        vec = vec[:, ::-1]
        hz = q @ up
        horiz = q - np.outer(hz, up)
        basis = np.linalg.svd(np.eye(3) - np.outer(up, up))[0][:, :2]
        xy = horiz @ basis
        hev = np.sqrt(np.clip(np.linalg.eigvalsh(np.cov(xy.T) if len(xy) > 2 else np.zeros((2, 2))), 0, None))[::-1]
        line, circ = _fit_residuals(xy)
        vz = np.percentile(hz, 95) - np.percentile(hz, 5)
        out[i] = [1.0, *(s / EXTENT_SCALE), s[1] / max(s[0], 1e-9), s[2] / max(s[0], 1e-9),
                  s[2] / max(s[1], 1e-9), abs(vec[:, 0] @ up), abs(vec[:, 2] @ up), vz / EXTENT_SCALE,
                  *(4 * hev / EXTENT_SCALE), line, circ, float(ok.sum()) / float(sel.sum())]
    return np.clip(out, 0.0, 1.0)



def mask_feature_size(features: AttributeFeatures) -> int:
    """Length of the mask-pooled vector: ``Kc + Kt + Kh + APPEARANCE_SIZE + SHAPE_SIZE``."""
    return sum(features.sizes) + APPEARANCE_SIZE + SHAPE_SIZE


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
    kc, kt, kh = features.sizes
    with torch.no_grad():
        s = frame_samples(rgb, b, features.settings)
        codes = (nearest_centre(s.lab.float(), features.colour_centres, 2048),
                 nearest_centre(s.texton.float(), features.texton_centres, 2048),
                 nearest_centre(s.hog.float(), features.hog_centres, 2048))
        bf = b.float()
        box = torch.cat([region_histograms(codes[0], s.pixel_xy, bf, kc).reshape(d, -1),
                         region_histograms(codes[1], s.pixel_xy, bf, kt).reshape(d, -1),
                         region_histograms(codes[2], s.hog_xy, bf, kh).reshape(d, -1)], 1)
    return BoxStage(rgb, b, s, codes, box.cpu().float())


def mask_stage(features: AttributeFeatures, st: BoxStage, masks: Optional[Sequence[Optional[np.ndarray]]] = None,
               depth: Optional[np.ndarray] = None, intrinsics: Optional[Sequence[float]] = None,
               T_world_cam: Optional[np.ndarray] = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The rest of :func:`pooled_features` once the masks are known: ``(box, pooled)`` features."""
    b, rgb = st.boxes, st.rgb
    d = b.shape[0]
    if d == 0:
        return st.box, torch.zeros(0, mask_feature_size(features))
    h, w = int(rgb.shape[-2]), int(rgb.shape[-1])
    kc, kt, kh = features.sizes
    s, codes = st.samples, st.codes
    with torch.no_grad():
        mt = _mask_tensor(masks, b.cpu(), h, w).to(b.device)
        px = mask_membership(s.pixel_xy, mt)
        hb = mask_membership(s.hog_xy, mt)
        pooled = torch.cat([mask_histograms(codes[0], px, kc), mask_histograms(codes[1], px, kt),
                            mask_histograms(codes[2], hb, kh)], 1).cpu()
    img = rgb[0].permute(1, 2, 0).cpu().numpy()
    bl = b.cpu().tolist()
    ml = [m.numpy() for m in mt.cpu()]
    app = appearance_statistics(img, ml, bl)
    shp = shape_statistics(depth, ml, bl, intrinsics, T_world_cam)
    extra = torch.from_numpy(np.concatenate([app, shp], 1)).float()
    return st.box, torch.cat([pooled, extra], 1)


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


HEAD_FORMAT = "aom_torch.attributes.mask_head"
HEAD_VERSION = 1
HEAD_KEY = "mask_head"
"""The head lives in the box model's two files: tensors ``mask_head.*`` in ``attributes.safetensors``
and a ``mask_head`` mapping in ``attributes.yaml`` (the box model's loader ignores both)."""
HEAD_TENSOR_NAMES = ("mask_head.weight_index", "mask_head.weight_value", "mask_head.bias")


class MaskAttributeHead:
    """Logistic regressions on ``[box features, mask-pooled features(, class one-hot)]`` for the
    attributes in ``use`` (the others keep the box model): ``P = sigmoid([X_box, X_mask, c] W^T + b)``.

    Stored in the box model's folder, in its two files (:data:`HEAD_KEY`): tensors
    ``mask_head.weight_index`` (int32 flat indices), ``mask_head.weight_value`` (float32) and
    ``mask_head.bias`` in ``attributes.safetensors``; a ``mask_head`` mapping in ``attributes.yaml``
    (``format``, ``version``, ``attributes``, ``use``, ``box_feature_size``, ``mask_feature_size``,
    ``appearance_size``, ``shape_size``, ``classes`` (the one-hot's classes; empty: none) and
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
                "appearance_size": APPEARANCE_SIZE, "shape_size": SHAPE_SIZE, "classes": list(self.classes),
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
        import yaml
        from safetensors import safe_open

        from aom_torch.attributes.model import META_FILE, TENSORS_FILE
        from aom_torch.core.errors import ModelFileError

        root = Path(folder)
        tfile, mfile = root / TENSORS_FILE, root / META_FILE
        try:
            meta = yaml.safe_load(mfile.read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError, UnicodeDecodeError):
            return None                      # the box model's loader reports its own files' problems
        if not isinstance(meta, dict) or HEAD_KEY not in meta:
            return None
        try:
            head = meta[HEAD_KEY]
            if not isinstance(head, dict) or head.get("format") != HEAD_FORMAT:
                raise ModelFileError(f"mask_head: not a mask head (format "
                                     f"{head.get('format') if isinstance(head, dict) else None!r})", mfile)
            if int(head.get("version", -1)) > HEAD_VERSION:
                raise ModelFileError(f"mask_head: version {head.get('version')} is newer than this aom_torch reads", mfile)
            sizes = (int(head["box_feature_size"]), int(head["mask_feature_size"]), int(head["appearance_size"]),
                     int(head["shape_size"]))
            want = (features.feature_size, mask_feature_size(features), APPEARANCE_SIZE, SHAPE_SIZE)
            if sizes != want:
                raise ModelFileError(f"mask_head: feature sizes {sizes} do not fit the codebooks and this version's "
                                     f"pooling {want}", mfile)
            with safe_open(str(tfile), framework="pt") as f:
                missing = [k for k in HEAD_TENSOR_NAMES if k not in f.keys()]
                if missing:
                    raise ModelFileError(f"mask head tensors {missing} are missing", tfile)
                idx, val, bias = (f.get_tensor(k) for k in HEAD_TENSOR_NAMES)
            names = [str(n) for n in head["attributes"]]
            classes = [str(c) for c in (head.get("classes") or [])]
            k, nf = len(names), sizes[0] + sizes[1] + len(classes)
            idx, val = idx.long(), val.float()
            if idx.shape != val.shape or (idx.numel() and (int(idx.min()) < 0 or int(idx.max()) >= k * nf)):
                raise ModelFileError(f"mask_head: weight_index/weight_value do not fit a ({k}, {nf}) weight matrix", tfile)
            w = torch.zeros(k * nf)
            w[idx] = val
            extra = {key: head[key] for key in ("training", "metrics") if key in head}
            return cls(w.view(k, nf), bias.float(), names, head.get("use", names), sizes[0], sizes[1], extra, classes)
        except ModelFileError:
            raise
        except Exception as exc:  # noqa: BLE001 - any malformed head is one clear error
            raise ModelFileError(f"malformed mask head ({type(exc).__name__}: {exc})".replace("\n", " "), mfile) from None
