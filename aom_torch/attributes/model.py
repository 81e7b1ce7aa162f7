"""Attribute classifiers (§4.2.2): ``P = sigmoid(Theta^T X)`` for all boxes of a frame at once.

The model holds the three codebooks (in :class:`~aom_torch.features.extractor.AttributeFeatures`)
and one L1-regularised logistic regression per attribute: weights ``W (K, F)`` and biases
``b (K,)``, i.e. eq. 4.6's ``Theta`` with its bias row. For ``D`` boxes the ``(D, F)`` feature
matrix gives all ``K x D`` scores in one matrix product (eq. 4.6) and the probabilities by the
logistic function (eq. 4.7); rows of the result are boxes (the transpose of eq. 4.7's ``P``).

Model files (a folder, never pickle; loading runs no code):

``attributes.safetensors``
    ``colour_centres (Kc, 3)``, ``texton_centres (Kt, T)``, ``hog_centres (Kh, 36)`` float32,
    ``weight_index (nnz,)`` int32 flat indices into ``W``, ``weight_value (nnz,)`` float32 (the
    weights are sparse), ``bias (K,)`` float32.
``attributes.yaml``
    ``format: aom_torch.attributes``, ``version``, ``attributes`` (names, in order), ``trained``
    (whether each attribute had labels), ``feature_size``, ``codebook_sizes``, ``settings``
    (:class:`~aom_torch.features.extractor.FeatureSettings`), and free-form ``training`` and
    ``metrics`` records.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import torch
import yaml
from torch import nn

from aom_torch.attributes.files import META_FILE, MODEL_FORMAT, MODEL_VERSION, TENSORS_FILE, default_model_dir  # noqa: F401
from aom_torch.core.errors import ModelFileError, PathLike
from aom_torch.features._checks import BoxesLike, ImageLike, check_shape
from aom_torch.features.extractor import AttributeFeatures, FeatureSettings
from aom_torch.features.histograms import NUM_REGIONS


def attribute_probabilities(features: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Eqs. 4.6-4.7 for all boxes: ``(D, F)`` features -> ``(D, K)`` probabilities.

    One matrix product ``X W^T + b`` (the ``K x D`` scores ``S = Theta^T X`` transposed) and the
    element-wise logistic function.

    >>> attribute_probabilities(torch.zeros(2, 3), torch.ones(4, 3), torch.zeros(4)).shape
    torch.Size([2, 4])
    """
    check_shape(features, "D,F", "features")
    check_shape(weight, "K,F", "weight")
    if features.shape[1] != weight.shape[1]:
        raise ModelFileError(f"features have {features.shape[1]} values but the attribute weights "
                             f"expect {weight.shape[1]}")
    return torch.sigmoid(torch.addmm(bias.to(features.dtype), features, weight.to(features.dtype).t()))


class AttributeModel(nn.Module):
    """Codebooks + per-attribute logistic regressions.

    Args:
        features: the feature extractor with its codebooks.
        weight: ``(K, F)`` weights, ``F = features.feature_size``.
        bias: ``(K,)``.
        names: the K attribute names.
        trained: per attribute, whether it was fit on labels (else it predicts its prior).
        meta: the model file's free-form ``training`` and ``metrics`` records.
    """

    def __init__(self, features: AttributeFeatures, weight: torch.Tensor, bias: torch.Tensor,
                 names: Sequence[str], trained: Optional[Sequence[bool]] = None,
                 meta: Optional[dict[str, Any]] = None) -> None:
        super().__init__()
        names = tuple(str(n) for n in names)
        if weight.dim() != 2 or weight.shape[0] != len(names) or tuple(bias.shape) != (len(names),):
            raise ModelFileError(f"attribute model: expected weight ({len(names)}, F) and bias ({len(names)},), "
                                 f"got {tuple(weight.shape)} and {tuple(bias.shape)}")
        if weight.shape[1] != features.feature_size:
            kc, kt, kh = features.sizes
            raise ModelFileError(
                f"attribute model has {weight.shape[1]} weights per attribute but its codebooks give "
                f"{NUM_REGIONS} x ({kc} + {kt} + {kh}) = {features.feature_size} features")
        self.features = features
        self.register_buffer("weight", weight.detach().float().clone())
        self.register_buffer("bias", bias.detach().float().clone())
        self.names = names
        self.trained = tuple(bool(t) for t in (trained if trained is not None else [True] * len(names)))
        self.meta = dict(meta or {})

    @property
    def num_attributes(self) -> int:
        return len(self.names)

    def forward(self, rgb: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        """Prepared inputs (``rgb (1, 3, H, W)`` float in [0, 1], ``boxes (D, 4)`` clamped) ->
        ``(D, K)`` probabilities. This is the graph that ONNX export traces."""
        return attribute_probabilities(self.features(rgb, boxes), self.weight, self.bias)

    def predict(self, image: ImageLike, boxes: BoxesLike, profile: Optional[dict] = None) -> torch.Tensor:
        """Checked entry point: any accepted image and pixel boxes -> ``(D, K)`` probabilities.

        ``profile``, if given, receives seconds per stage (features, then ``scores``).
        """
        dev = self.weight.device
        x = self.features.extract(image, boxes, profile)      # the same input checks and clamping
        if x.shape[0] == 0:
            return torch.zeros(0, self.num_attributes, device=dev)
        with torch.no_grad():
            if profile is None:
                return attribute_probabilities(x, self.weight, self.bias)
            import time
            if dev.type == "cuda":
                torch.cuda.synchronize()
            t = time.perf_counter()
            p = attribute_probabilities(x, self.weight, self.bias)
            if dev.type == "cuda":
                torch.cuda.synchronize()
            profile["scores"] = profile.get("scores", 0.0) + time.perf_counter() - t
            return p

    def sparsity(self) -> float:
        """Fraction of non-zero weights (of trained attributes)."""
        rows = [i for i, t in enumerate(self.trained) if t]
        if not rows:
            return 0.0
        return float((self.weight[rows] != 0).float().mean())

    # ---- files ---------------------------------------------------------------------------
    def save(self, folder: PathLike, float16_weights: bool = False) -> Path:
        """Write ``attributes.safetensors`` + ``attributes.yaml`` into ``folder`` (atomically)."""
        from safetensors.torch import save_file

        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        w = self.weight.detach().cpu()
        flat = w.reshape(-1)
        nz = flat.nonzero()[:, 0]
        values = flat[nz]
        if float16_weights:
            values = values.half().float()
        tensors = {
            "colour_centres": self.features.colour_centres.detach().cpu().contiguous(),
            "texton_centres": self.features.texton_centres.detach().cpu().contiguous(),
            "hog_centres": self.features.hog_centres.detach().cpu().contiguous(),
            "weight_index": nz.to(torch.int32).contiguous(),
            "weight_value": values.contiguous(),
            "bias": self.bias.detach().cpu().contiguous(),
        }
        meta = {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "attributes": list(self.names),
            "trained": list(self.trained),
            "feature_size": int(self.features.feature_size),
            "codebook_sizes": {"colour": self.features.sizes[0], "texton": self.features.sizes[1],
                               "hog": self.features.sizes[2]},
            "settings": self.features.settings.to_dict(),
            "nonzero_weights": int(nz.numel()),
        }
        meta.update(_plain(self.meta))
        _atomic_write(out / TENSORS_FILE, lambda p: save_file(tensors, str(p)))
        _atomic_write(out / META_FILE, lambda p: Path(p).write_text(
            yaml.safe_dump(meta, sort_keys=False), encoding="utf-8"))
        return out

    @classmethod
    def load(cls, folder: PathLike, device: str | torch.device = "cpu") -> "AttributeModel":
        """Read a model folder; every inconsistency is a :class:`ModelFileError` naming the file."""
        try:
            return cls._load(folder, device)
        except ModelFileError:
            raise
        except (TypeError, ValueError, KeyError, AttributeError, OverflowError, RuntimeError) as exc:
            # a value of the wrong type somewhere in the YAML or a tensor of the wrong dtype/shape
            raise ModelFileError(f"malformed attribute model ({type(exc).__name__}: {exc})".replace("\n", " "),
                                 Path(folder) / META_FILE) from None

    @classmethod
    def _load(cls, folder: PathLike, device: str | torch.device = "cpu") -> "AttributeModel":
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        from aom_torch.attributes.files import read_model_meta

        tfile, meta = read_model_meta(folder)
        mfile = tfile.parent / META_FILE
        try:
            t = load_file(str(tfile))
        except (SafetensorError, OSError, ValueError) as exc:
            raise ModelFileError(f"cannot read safetensors ({exc})", tfile) from None
        need = ("colour_centres", "texton_centres", "hog_centres", "weight_index", "weight_value", "bias")
        missing = [k for k in need if k not in t]
        if missing:
            raise ModelFileError(f"missing tensors {missing}", tfile)
        names = meta.get("attributes")
        if not isinstance(names, list) or not names:
            raise ModelFileError("attributes: expected a list of names", mfile)
        try:
            settings = FeatureSettings.from_dict(meta.get("settings") or {})
            features = AttributeFeatures(t["colour_centres"], t["texton_centres"], t["hog_centres"], settings)
        except (ValueError, TypeError) as exc:
            raise ModelFileError(str(exc), tfile) from None
        k, f = len(names), features.feature_size
        if int(meta.get("feature_size", f)) != f:
            kc, kt, kh = features.sizes
            raise ModelFileError(f"feature_size is {meta.get('feature_size')} but the codebooks give "
                                 f"{NUM_REGIONS} x ({kc} + {kt} + {kh}) = {f}", mfile)
        idx, val = t["weight_index"].long(), t["weight_value"].float()
        if idx.shape != val.shape or (idx.numel() and (int(idx.min()) < 0 or int(idx.max()) >= k * f)):
            raise ModelFileError(f"weight_index/weight_value do not fit a ({k}, {f}) weight matrix", tfile)
        if tuple(t["bias"].shape) != (k,):
            raise ModelFileError(f"bias has shape {tuple(t['bias'].shape)}, expected ({k},) for {k} attributes", tfile)
        weight = torch.zeros(k * f)
        weight[idx] = val
        extra = {key: meta[key] for key in ("training", "metrics") if key in meta}
        model = cls(features, weight.view(k, f), t["bias"].float(), names, meta.get("trained"), extra)
        return model.to(device)


def load_attribute_model(folder: Optional[PathLike] = None, device: str | torch.device = "cpu") -> AttributeModel:
    """Load ``folder`` or, if None, the shipped simulator model."""
    return AttributeModel.load(default_model_dir() if folder is None else folder, device)


def _plain(x: Any) -> Any:
    """Numbers, strings, lists and dicts only (safe YAML)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, torch.Tensor):
        return _plain(x.tolist())
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)                  # mkstemp makes 0600; model files are shipped and shared
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
