"""Object Scale Histograms (§2.2.1): per class, where the object and the background lie in a box.

For each class, a foreground and a background histogram over ``(u_n, v_n, d_n)`` of eq. 2.1
(normalised position in the box and the object scale ``d * diag(box) / diag(image)``), with
``B x B x B`` bins (100 in the dissertation) over ``[0, 1] x [0, 1] x [0, scale_max]``.

Stages: :class:`OSHAccumulator` counts labelled pixels of training boxes ->
:class:`ObjectScaleHistograms` (counts + bin layout) -> :func:`save_osh` / :func:`load_osh` ->
:meth:`ObjectScaleHistograms.neg_log_tables` gives ``-ln OSH`` with a floor for empty bins,
the tables the backprojection of :mod:`aom_torch.segmentation.potentials` gathers from.

File format (never pickle): ``NAME.npz`` (``np.savez_compressed``) plus ``NAME.yaml`` beside it.

- YAML: ``format: aom_torch.osh``, ``version: 1``, ``bins``, ``scale_max``, ``classes`` (list),
  ``labels: [foreground, background]``, and a free ``training`` mapping (sources, seeds,
  numbers of boxes and pixels per class).
- NPZ, for each class ``c`` and label ``l`` in ``fg``/``bg``: ``c/l/delta`` (uint32, the sorted
  flat bin indices ``(iu * B + iv) * B + id`` of the non-empty bins, delta-encoded: first index,
  then differences) and ``c/l/count`` (uint32, the pixel counts of those bins); optionally
  ``c/l/nd_delta`` and ``c/l/nd_count``, the same for the ``(u_n, v_n)`` histogram of the
  box pixels *without* depth (flat index ``iu * B + iv``). Sparse and delta-encoded, six
  classes at 100^3 bins take a few MB.

Notes:
    Two departures from §2.2.1, both switchable:

    * Pixels without depth. The dissertation does not say what becomes of them. Here the
      training also counts them, per label, in a ``(u_n, v_n)`` "no depth" histogram, and both
      histograms of a label are normalised together by all of the label's pixels: the
      likelihood is over ``(u_n, v_n, d_n)`` plus the event "the sensor gave no depth", which is
      informative (screens, glass and black plastic drop out far more than walls). At test time
      a pixel without depth is looked up there. Models without that layer (``nodepth`` None)
      fall back to the ``(u_n, v_n)`` marginals of the 3D histograms.
    * Smoothing. :meth:`neg_log_tables` can blur the counts with a Gaussian of ``smoothing``
      bins first (0 = the dissertation's raw counts): with a few hundred training boxes per class
      most of the 10^6 bins are empty, and a pixel that lands in an empty bin of both histograms
      gets no information at all.
"""

from __future__ import annotations

import math
import tokenize
import zlib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, Sequence

import numpy as np
import yaml

from aom_torch.core.classes import CLASSES, canonical_class
from aom_torch.core.errors import InputError, ModelFileError, PathLike

FORMAT = "aom_torch.osh"
VERSION = 1
LABELS = ("fg", "bg")
#: Default upper edge of the d_n axis (eq. 2.1). With a 640x480 Kinect (diag 800 px, f = 525),
#: d_n ~ 0.66 x the object's metric size, so 3.0 covers objects up to ~4.5 m and backgrounds.
DEFAULT_SCALE_MAX = 3.0
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
#: The model shipped with the package.
DEFAULT_OSH_PATH = MODELS_DIR / "osh.npz"


def osh_bins_numpy(depth: np.ndarray, box: Sequence[int], image_size: tuple[int, int], bins: int,
                   scale_max: float) -> np.ndarray:
    """Flat 3D bin index of every pixel of one box (the numpy twin of ``osh_bin_index``).

    Args:
        depth: ``(h, w)`` depth crop of the box, metres.
        box: ``[x0, y0, x1, y1]``; image_size: ``(W, H)``.
    Returns:
        ``(h, w)`` int64.
    """
    h, w = depth.shape
    bw, bh = box[2] - box[0], box[3] - box[1]
    if (bw, bh) != (w, h):
        raise InputError(f"depth crop is {w}x{h} but the box is {bw}x{bh}")
    un = (np.arange(w, dtype=np.float32) + np.float32(0.5)) / np.float32(w)
    vn = (np.arange(h, dtype=np.float32) + np.float32(0.5)) / np.float32(h)
    diag = np.float32(math.sqrt(w * w + h * h) / math.sqrt(image_size[0] ** 2 + image_size[1] ** 2))
    dn = depth.astype(np.float32) * diag
    iu = np.clip(np.floor(un * bins), 0, bins - 1).astype(np.int64)[None, :]
    iv = np.clip(np.floor(vn * bins), 0, bins - 1).astype(np.int64)[:, None]
    idd = np.clip(np.floor(dn * np.float32(1.0 / scale_max) * bins), 0, bins - 1).astype(np.int64)
    return (iu * bins + iv) * bins + idd


@dataclass
class ObjectScaleHistograms:
    """Foreground and background counts per class.

    Attributes:
        classes: class names, in the order of the first axis of ``counts``.
        counts: ``(C, 2, B, B, B)`` float32 pixel counts (exact up to 2^24 per bin), label 0 foreground, 1 background;
            axes ``u_n, v_n, d_n``.
        scale_max: upper edge of the ``d_n`` axis.
        training: free description of the training data (stored in the YAML).
        nodepth: ``(C, 2, B, B)`` counts of the box pixels without depth over ``(u_n, v_n)``, or
            None when the model did not record them.
    """

    classes: tuple[str, ...]
    counts: np.ndarray
    scale_max: float = DEFAULT_SCALE_MAX
    training: dict[str, Any] = field(default_factory=dict)
    nodepth: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        self.classes = tuple(self.classes)
        c = np.asarray(self.counts)
        if c.ndim != 5 or c.shape[0] != len(self.classes) or c.shape[1] != 2 or not (c.shape[2] == c.shape[3] == c.shape[4]):
            raise InputError(f"counts must have shape (C={len(self.classes)}, 2, B, B, B), got {c.shape}")
        if len(set(self.classes)) != len(self.classes):
            raise InputError(f"classes must be distinct, got {list(self.classes)}")
        if not self.scale_max > 0:
            raise InputError(f"scale_max must be > 0, got {self.scale_max}")
        self.counts = c
        if self.nodepth is not None:
            nd = np.asarray(self.nodepth)
            if nd.shape != c.shape[:4]:
                raise InputError(f"nodepth must have shape {c.shape[:4]}, got {nd.shape}")
            self.nodepth = nd

    @property
    def bins(self) -> int:
        return int(self.counts.shape[2])

    def class_index(self, name: str) -> int:
        """Row of a class in the tables, or -1 when the model has no histogram for it."""
        try:
            return self.classes.index(canonical_class(name))
        except ValueError:
            return -1

    def totals(self) -> np.ndarray:
        """``(C, 2)`` number of training pixels per class and label (with and without depth)."""
        t = self.counts.reshape(len(self.classes), 2, -1).sum(axis=2, dtype=np.float64)
        if self.nodepth is not None:
            t = t + self.nodepth.reshape(len(self.classes), 2, -1).sum(axis=2, dtype=np.float64)
        return t

    def neg_log_tables(self, floor: float = 1e-6, smoothing: float = 0.0,
                       use_nodepth: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """``-ln OSH`` for the backprojection, with ``floor`` for empty bins instead of ``-inf``.

        Each label's histogram is normalised by its number of points (§2.2.1; with the no-depth
        layer, by the pixels with and without depth together), optionally blurred first with a
        Gaussian of ``smoothing`` bins (0 = off), and floored at ``floor``.

        Returns:
            ``(C, 2, B^3)`` float32 for pixels with depth, and ``(C, 2, B^2)`` float32 for pixels
            without: the no-depth layer (with ``use_nodepth`` and a model that has it), else the
            ``(u_n, v_n)`` marginals of the 3D histograms. A label without any pixels gives a flat
            table (``-ln floor``: no preference).
        """
        if not floor > 0:
            raise InputError(f"floor must be > 0, got {floor}")
        nc, b = len(self.classes), self.bins
        nd_all = self.nodepth if use_nodepth else None
        t3 = np.empty((nc, 2, b ** 3), dtype=np.float32)
        t2 = np.empty((nc, 2, b ** 2), dtype=np.float32)
        for ci in range(nc):  # one histogram at a time keeps the peak memory low
            for li in range(2):
                c = self.counts[ci, li].astype(np.float64)
                nd = None if nd_all is None else nd_all[ci, li].astype(np.float64)
                if smoothing > 0:
                    from scipy.ndimage import gaussian_filter

                    c = gaussian_filter(c, sigma=smoothing, mode="nearest", truncate=3.0)
                    if nd is not None:
                        nd = gaussian_filter(nd, sigma=smoothing, mode="nearest", truncate=3.0)
                tot = c.sum() + (0.0 if nd is None else nd.sum())
                p3 = c / tot if tot > 0 else np.zeros_like(c)
                p2 = p3.sum(axis=2) if nd is None else (nd / tot if tot > 0 else np.zeros_like(nd))
                t3[ci, li] = -np.log(np.maximum(p3, floor)).reshape(-1)
                t2[ci, li] = -np.log(np.maximum(p2, floor)).reshape(-1)
        return t3, t2


class OSHAccumulator:
    """Counts training pixels into per-class foreground / background histograms.

    Args:
        bins: bins per axis (``segmentation.osh_bins``, 100 in the dissertation).
        scale_max: upper edge of the ``d_n`` axis.
        classes: the classes to train (others are ignored by :meth:`add`).
    """

    def __init__(self, bins: int = 100, scale_max: float = DEFAULT_SCALE_MAX,
                 classes: Sequence[str] = CLASSES):
        if not 2 <= bins <= 1000:
            raise InputError(f"bins must lie in [2, 1000], got {bins}")
        if not scale_max > 0:
            raise InputError(f"scale_max must be > 0, got {scale_max}")
        self.bins, self.scale_max = int(bins), float(scale_max)
        self.classes = tuple(canonical_class(c) for c in classes)
        self._counts: dict[str, np.ndarray] = {}
        self._nodepth: dict[str, np.ndarray] = {}
        self.boxes: dict[str, int] = {c: 0 for c in self.classes}

    def add(self, class_name: str, depth: np.ndarray, foreground: np.ndarray, box: Sequence[int],
            image_size: tuple[int, int]) -> bool:
        """Count one labelled box.

        Args:
            class_name: its class; depth: ``(H, W)`` image-size metres; foreground: ``(H, W)``
                bool, the object's pixels; box: ``[x0, y0, x1, y1]`` integer, inside the image;
                image_size: ``(W, H)``.
        Returns:
            False when the class is not trained or the box is empty. Pixels without depth go to
            the no-depth ``(u_n, v_n)`` histogram.
        """
        cls = canonical_class(class_name)
        if cls not in self.classes:
            return False
        x0, y0, x1, y1 = (int(v) for v in box)
        d = depth[y0:y1, x0:x1]
        fg = foreground[y0:y1, x0:x1]
        if d.size == 0:
            return False
        idx = osh_bins_numpy(d, (x0, y0, x1, y1), image_size, self.bins, self.scale_max)
        ok = d > 0
        n = self.bins ** 3
        counts = self._counts.get(cls)
        if counts is None:
            counts = self._counts[cls] = np.zeros((2, n), dtype=np.int64)
            self._nodepth[cls] = np.zeros((2, self.bins ** 2), dtype=np.int64)
        counts[0] += np.bincount(idx[ok & fg], minlength=n)
        counts[1] += np.bincount(idx[ok & ~fg], minlength=n)
        idx2 = idx // self.bins  # (iu * B + iv): the d_n bin of a depth-less pixel is 0
        nd = self._nodepth[cls]
        nd[0] += np.bincount(idx2[~ok & fg], minlength=self.bins ** 2)
        nd[1] += np.bincount(idx2[~ok & ~fg], minlength=self.bins ** 2)
        self.boxes[cls] += 1
        return True

    def result(self, training: Optional[Mapping[str, Any]] = None) -> ObjectScaleHistograms:
        """The histograms of the classes that got at least one box."""
        names = tuple(c for c in self.classes if c in self._counts)
        b = self.bins
        if names:
            counts = np.stack([self._counts[c] for c in names]).reshape(len(names), 2, b, b, b).astype(np.float32)
            nodepth = np.stack([self._nodepth[c] for c in names]).reshape(len(names), 2, b, b).astype(np.float32)
        else:
            counts, nodepth = np.zeros((0, 2, b, b, b), np.float32), np.zeros((0, 2, b, b), np.float32)
        info = dict(training or {})
        info["boxes"] = {c: int(self.boxes[c]) for c in names}
        info["pixels_with_depth"] = {c: [int(self._counts[c][0].sum()), int(self._counts[c][1].sum())] for c in names}
        info["pixels_without_depth"] = {c: [int(self._nodepth[c][0].sum()), int(self._nodepth[c][1].sum())]
                                        for c in names}
        return ObjectScaleHistograms(names, counts, self.scale_max, info, nodepth)


# --------------------------------------------------------------------------- files


def _yaml_path(npz: Path) -> Path:
    return npz.with_suffix(".yaml")


def save_osh(osh: ObjectScaleHistograms, path: PathLike) -> tuple[Path, Path]:
    """Write ``path`` (.npz) and its ``.yaml`` beside it (see the module docstring for the format).

    Returns:
        the two paths written.
    """
    p = Path(path)
    if p.suffix != ".npz":
        raise InputError("an OSH model file must end in .npz", p)
    arrays: dict[str, np.ndarray] = {}
    for ci, cls in enumerate(osh.classes):
        for li, lab in enumerate(LABELS):
            flat = osh.counts[ci, li].reshape(-1)
            idx = np.flatnonzero(flat).astype(np.int64)
            cnt = np.rint(flat[idx])
            if cnt.size and cnt.max() > np.iinfo(np.uint32).max:
                raise InputError(f"class {cls}: a bin count exceeds uint32")
            arrays[f"{cls}/{lab}/delta"] = np.diff(idx, prepend=0).astype(np.uint32)
            arrays[f"{cls}/{lab}/count"] = cnt.astype(np.uint32)
            if osh.nodepth is not None:
                flat2 = osh.nodepth[ci, li].reshape(-1)
                idx2 = np.flatnonzero(flat2).astype(np.int64)
                arrays[f"{cls}/{lab}/nd_delta"] = np.diff(idx2, prepend=0).astype(np.uint32)
                arrays[f"{cls}/{lab}/nd_count"] = np.rint(flat2[idx2]).astype(np.uint32)
    meta = {"format": FORMAT, "version": VERSION, "bins": osh.bins, "scale_max": float(osh.scale_max),
            "classes": list(osh.classes), "labels": ["foreground", "background"],
            "nodepth": osh.nodepth is not None,
            "training": _plain(osh.training)}
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.stem + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    ytmp = _yaml_path(p).with_name(p.stem + ".tmp.yaml")
    ytmp.write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")
    tmp.replace(p)
    ytmp.replace(_yaml_path(p))
    return p, _yaml_path(p)


def _plain(x: Any) -> Any:
    """Plain YAML types (numpy scalars and tuples turned into Python ones)."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def load_osh(path: Optional[PathLike] = None) -> ObjectScaleHistograms:
    """Read an OSH model (``.npz`` + ``.yaml``); ``None`` gives the model shipped with the package.

    Raises:
        ModelFileError: a missing or unreadable file, another format or version, a missing or
            malformed array (the message names the file and the key).
    """
    p = Path(path) if path is not None else DEFAULT_OSH_PATH
    if p.suffix != ".npz":
        raise ModelFileError("an OSH model file must end in .npz", p)
    yp = _yaml_path(p)
    for f in (p, yp):
        if not f.is_file():
            raise ModelFileError("OSH model file is missing (train one with `python -m training.train_osh`)", f)
    try:
        meta = yaml.safe_load(yp.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"not valid YAML ({type(exc).__name__})", yp) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise ModelFileError(f"not an OSH model: expected format {FORMAT!r}, got {got!r}", yp)
    if meta.get("version") != VERSION:
        raise ModelFileError(f"OSH model version {meta.get('version')!r} is not supported (expected {VERSION})", yp)
    try:
        bins = int(meta["bins"])
        scale_max = float(meta["scale_max"])
        classes = [str(c) for c in meta["classes"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"key {exc} is missing or malformed", yp) from None
    if not 2 <= bins <= 1000 or not scale_max > 0:
        raise ModelFileError(f"bins must lie in [2, 1000] and scale_max be > 0, got {bins}, {scale_max}", yp)
    n = bins ** 3
    has_nd = bool(meta.get("nodepth", False))
    counts = np.zeros((len(classes), 2, n), dtype=np.float32)
    nodepth = np.zeros((len(classes), 2, bins * bins), dtype=np.float32) if has_nd else None
    try:
        with np.load(p, allow_pickle=False) as z:
            for ci, cls in enumerate(classes):
                for li, lab in enumerate(LABELS):
                    key = f"{cls}/{lab}"
                    counts[ci, li] = _sparse(z, f"{key}/delta", f"{key}/count", n, p)
                    if nodepth is not None:
                        nodepth[ci, li] = _sparse(z, f"{key}/nd_delta", f"{key}/nd_count", bins * bins, p)
    except ModelFileError:
        raise
    except (OSError, ValueError, EOFError, KeyError, TypeError, SyntaxError, tokenize.TokenError, zlib.error,
            zipfile.BadZipFile, NotImplementedError) as exc:  # what a damaged .npz raises through zipfile/numpy
        raise ModelFileError(f"OSH model file is unreadable ({type(exc).__name__}: {exc})", p) from None
    training = meta.get("training") if isinstance(meta.get("training"), dict) else {}
    return ObjectScaleHistograms(tuple(classes), counts.reshape(len(classes), 2, bins, bins, bins),
                                 scale_max, training,
                                 None if nodepth is None else nodepth.reshape(len(classes), 2, bins, bins))


def _sparse(z: Any, dkey: str, ckey: str, n: int, p: Path) -> np.ndarray:
    """Dense ``(n,)`` float32 counts from a delta-encoded index array and its count array."""
    if dkey not in z or ckey not in z:
        raise ModelFileError(f"arrays {dkey} and {ckey} are missing", p)
    delta, cnt = z[dkey], z[ckey]
    if delta.ndim != 1 or delta.shape != cnt.shape or delta.dtype.kind not in "ui" or cnt.dtype.kind not in "uif":
        raise ModelFileError(f"arrays {dkey} and {ckey} must be 1-D of equal length", p)
    idx = np.cumsum(delta.astype(np.int64))
    if idx.size and (idx[-1] >= n or idx.min() < 0 or (idx.size > 1 and np.any(delta[1:] <= 0))):
        raise ModelFileError(f"array {dkey} holds bin indices outside [0, {n}) or repeated", p)
    if cnt.size and not (np.all(np.isfinite(cnt)) and cnt.min() >= 0):
        raise ModelFileError(f"array {ckey} must hold finite non-negative counts", p)
    out = np.zeros(n, dtype=np.float32)
    out[idx] = cnt
    return out


def merge_osh(models: Iterable[ObjectScaleHistograms]) -> ObjectScaleHistograms:
    """Sum the counts of models with the same bin layout (e.g. trained on separate shards)."""
    models = list(models)
    if not models:
        raise InputError("merge_osh needs at least one model")
    b, s = models[0].bins, models[0].scale_max
    names: list[str] = []
    for m in models:
        if m.bins != b or m.scale_max != s:
            raise InputError("models to merge must have the same bins and scale_max")
        names += [c for c in m.classes if c not in names]
    counts = np.zeros((len(names), 2, b, b, b), np.float32)
    with_nd = all(m.nodepth is not None for m in models)
    nodepth = np.zeros((len(names), 2, b, b), np.float32) if with_nd else None
    for m in models:
        for ci, c in enumerate(m.classes):
            counts[names.index(c)] += m.counts[ci]
            if nodepth is not None:
                nodepth[names.index(c)] += m.nodepth[ci]  # type: ignore[index]
    return ObjectScaleHistograms(tuple(names), counts, s, {"merged": len(models)}, nodepth)
