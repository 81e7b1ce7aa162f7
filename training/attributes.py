"""Training entry points for the attribute model: fit, evaluate, assemble the model file.

``fit_attributes`` runs the Lightning trainer on a data module; ``assemble_model`` puts the
trained weights next to the codebooks into an :class:`~aom_torch.attributes.model.AttributeModel`
that ``aom`` loads (safetensors + YAML).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import lightning.pytorch as pl
import torch

from aom_torch.attributes.model import AttributeModel
from aom_torch.features.extractor import AttributeFeatures
from training.attribute_data import AttributeDataModule, AttributeFeatureSet
from training.attribute_model import L1LogisticRegression
from training.metrics import roc_auc

DEFAULT_SEEDS: tuple[int, ...] = tuple(range(100, 108))
"""Seeds of the simulated training sequences when none are given (held-out ones are 9000+)."""


@dataclass
class FitResult:
    """The trained module, wall time of ``trainer.fit`` and the steps it ran."""

    module: L1LogisticRegression
    seconds: float
    steps: int
    history: list = field(default_factory=list)


def fit_attributes(datamodule: AttributeDataModule, l1_strength: float = 1e-3, max_steps: int = 600,
                   tol: float = 0.02, accelerator: str = "auto", progress: bool = False, fast_dev_run: bool = False,
                   validate_every: Optional[int] = None) -> FitResult:
    """Train all attributes of ``datamodule`` together (full batch, FISTA).

    Args:
        datamodule: any :class:`AttributeDataModule`.
        l1_strength: alpha of eq. 4.2 (per-sample mean loss).
        max_steps: most FISTA iterations.
        tol: convergence tolerance, a fraction of ``l1_strength`` (see :class:`L1LogisticRegression`).
        accelerator: Lightning accelerator (``auto``, ``cpu``, ``gpu``).
        validate_every: run validation every this many epochs (None: only at the end).
    """
    datamodule.setup("fit")
    data = datamodule.train_set
    module = L1LogisticRegression(data.features.shape[1], data.names, l1_strength, tol)
    epochs = max(1, -(-max_steps // datamodule.steps_per_epoch))
    trainer = pl.Trainer(accelerator=accelerator, devices=1, max_steps=max_steps, max_epochs=epochs,
                         logger=False, enable_checkpointing=False, enable_progress_bar=progress,
                         enable_model_summary=False, num_sanity_val_steps=0, fast_dev_run=fast_dev_run,
                         check_val_every_n_epoch=validate_every or 10 ** 9, log_every_n_steps=10 ** 9)
    t = time.perf_counter()
    trainer.fit(module, datamodule=datamodule)
    seconds = time.perf_counter() - t
    return FitResult(module, seconds, int(trainer.global_step))


def evaluate(module: L1LogisticRegression, data: AttributeFeatureSet) -> torch.Tensor:
    """``(K,)`` ROC-AUC of the trained module on ``data`` (NaN where an attribute lacks support)."""
    with torch.no_grad():
        z = torch.addmm(module.bias.cpu(), data.features, module.weight.cpu().t())
    return roc_auc(z, data.labels, data.known)


def assemble_model(features: AttributeFeatures, module: L1LogisticRegression, names: Sequence[str],
                   training: Optional[dict] = None, metrics: Optional[dict] = None) -> AttributeModel:
    """The model file's content: codebooks + the trained weights (in ``names`` order)."""
    trained_names = list(module.hparams.attributes)
    order = [trained_names.index(n) for n in names]
    w = module.weight.detach().cpu()[order]
    b = module.bias.detach().cpu()[order]
    trained = [bool(module.trained[i]) for i in order]
    meta = {}
    if training:
        meta["training"] = training
    if metrics:
        meta["metrics"] = metrics
    return AttributeModel(features.cpu(), w, b, names, trained, meta)


def support_table(names: Sequence[str], train: AttributeFeatureSet, auc: torch.Tensor, module: L1LogisticRegression,
                  reference: Optional[dict] = None) -> str:
    """Plain-text table: attribute, positives/negatives in training, AUC, non-zero weights."""
    rows = [("attribute", "train +/-", "AUC", "non-zero")]
    idx = {n: i for i, n in enumerate(module.hparams.attributes)}
    pos = (train.labels * train.known).sum(0)
    neg = ((1 - train.labels) * train.known).sum(0)
    for j, n in enumerate(names):
        i = idx[n]
        a = float(auc[j])
        nz = int((module.weight[i] != 0).sum())
        rows.append((n, f"{int(pos[i])}/{int(neg[i])}", "-" if a != a else f"{a:.3f}", str(nz)))
    widths = [max(len(r[c]) for r in rows) for c in range(4)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)


def train_attribute_model(cfg, out, sizes=(128, 256, 1000), l1_strength: float = 1e-3, data=None, scenes=None,
                          seeds=None, frames: int = 30, apascal=None, images=None, max_steps: int = 2000,
                          val_fraction: float = 0.2, device: str = "cpu", fast_dev_run: bool = False,
                          progress: bool = True):
    """What ``aom train attributes`` does; returns the saved model and a text report."""
    from pathlib import Path

    from aom_torch.features.extractor import FeatureSettings
    from training.attribute_data import APascalDataModule
    from aom_torch.core.errors import InputError
    from training.sim_attributes import (TRAIN_SCENES, RenderSettings, SimAttributeDataModule, find_sequences,
                                         read_sequence, render_sequence, train_codebooks)

    out = Path(out)
    names = tuple(cfg.general.attributes)
    settings = FeatureSettings.from_config(cfg.attributes)
    if apascal:
        probe = APascalDataModule(apascal, images, None, names)  # type: ignore[arg-type]
        features = train_codebooks(probe.items(), tuple(sizes), settings, device=device, progress=progress)
        dm = APascalDataModule(apascal, images, features, names, val_fraction=val_fraction)
        source = {"kind": "apascal", "annotations": [str(a) for a in apascal]}
    else:
        root = Path(data) if data is not None else out / "data"
        existing = find_sequences(root) if data is not None else []
        folders = None
        explicit = scenes is not None or seeds is not None
        if existing and not explicit:
            folders = existing                    # --data alone: every sequence in it, as it is
        elif existing:
            # only the requested (scene, seed) pairs (held-out sequences in the same folder stay out)
            want = {(s, int(d)) for s in (scenes or TRAIN_SCENES) for d in (seeds or DEFAULT_SEEDS)}
            found = {}
            for f in existing:
                meta = read_sequence(f)
                if (meta.get("scene"), int(meta.get("seed", -1))) in want:
                    found[(meta["scene"], int(meta["seed"]))] = f
            for pair in sorted(want - set(found)):
                try:
                    found[pair] = render_sequence(root, pair[0], pair[1], RenderSettings(frames=frames))
                except InputError:                # no camera path for this seed
                    continue
            folders = [found[k] for k in sorted(found)]
            if not folders:
                raise InputError(f"no sequence of scenes {sorted({s for s, _ in want})} and seeds "
                                 f"{sorted({d for _, d in want})} in {root} or renderable")
        seeds = tuple(seeds or DEFAULT_SEEDS)
        dm = SimAttributeDataModule(root, tuple(scenes or TRAIN_SCENES), seeds, None, tuple(sizes), settings,
                                    names, RenderSettings(frames=frames), val_fraction=val_fraction,
                                    progress=progress, folders=folders)
        source = {"kind": "simulator", "root": str(root), "scenes": list(scenes or TRAIN_SCENES),
                  "seeds": list(seeds) if folders is None or explicit else "all in --data",
                  "frames": frames}
        if folders is not None:
            source["sequences"] = [f.name for f in folders]
    t0 = time.perf_counter()
    dm.setup("fit")
    t_data = time.perf_counter() - t0
    features = dm.features
    if features is not None and device != "cpu":
        features = features.cpu()
    result = fit_attributes(dm, l1_strength, max_steps, fast_dev_run=fast_dev_run, progress=progress)
    val = dm.val_set if dm.val_set is not None else dm.train_set
    auc = evaluate(result.module, val)
    order = [list(result.module.hparams.attributes).index(n) for n in names]
    auc = auc[order]
    ok = auc[~torch.isnan(auc)]
    metrics = {"validation_auc": {n: (None if float(a) != float(a) else round(float(a), 4)) for n, a in zip(names, auc)},
               "validation_mean_auc": round(float(ok.mean()), 4) if ok.numel() else None,
               "nonzero_fraction": round(float((result.module.weight[result.module.trained] != 0).float().mean()), 5)
               if bool(result.module.trained.any()) else 0.0}
    training = {"source": source, "boxes": len(dm.data), "train_boxes": len(dm.train_set),
                "validation_boxes": 0 if dm.val_set is None else len(dm.val_set), "l1_strength": l1_strength,
                "optimiser": "FISTA (proximal gradient) on a KKT-checked working set",
                "steps": result.steps, "fit_seconds": round(result.seconds, 2), "data_seconds": round(t_data, 1)}
    model = assemble_model(features, result.module, names, training, metrics)
    model.save(out)
    report = support_table(names, dm.train_set, auc, result.module)
    report += (f"\n{len(dm.train_set)} training / {training['validation_boxes']} validation boxes; fit "
               f"{result.seconds:.1f} s, {result.steps} steps; mean validation AUC "
               f"{metrics['validation_mean_auc']}; non-zero weights {metrics['nonzero_fraction']:.3%}")
    return model, report
