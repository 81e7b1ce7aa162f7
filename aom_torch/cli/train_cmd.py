"""``aom train``: train the project's models (attribute classifiers, Object Scale Histograms).

``aom train attributes --out MODEL_DIR`` renders (or reads) simulated sequences, trains the
three k-means codebooks on them, computes the 9688-d features of every labelled box and fits
all attribute classifiers together (L1-regularised logistic regression, chapter 4). With
``--apascal FILE --images DIR`` it trains on data in the aPascal/aYahoo format instead.
``aom train osh`` is the segmentation stage's (chapter 2).

The training code lives in the source checkout's ``training/`` folder and needs the ``train``
extra (``pip install aom-torch[train]``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aom_torch.cli.common import NotBuiltError, add_config_arg


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("train", help="train models (attributes, osh) on simulator or user data",
                       description="Train the project's models on the simulator or on user data.")
    p.add_argument("what", choices=["attributes", "osh"], help="which model to train")
    p.add_argument("--out", metavar="MODEL_DIR", help="output folder of the model (required for attributes)")
    p.add_argument("--data", metavar="DIR",
                   help="simulated sequences: `aom sim` folders inside DIR of the requested scene/seed pairs "
                        "are used as they are, missing pairs are rendered into DIR (default: MODEL_DIR/data)")
    p.add_argument("--scene", action="append", metavar="NAME",
                   help="simulator scene(s) to train on (repeatable; default: office, lounge, kitchen, "
                        "bedroom, diningroom, random)")
    p.add_argument("--seeds", default=None, metavar="LIST",
                   help="seeds of the training sequences, e.g. 100-107 or 1,2,5 (default 100-107; with --data "
                        "and neither --seeds nor --scene, every sequence in DIR)")
    p.add_argument("--frames", type=int, default=30, help="frames per rendered sequence (default 30)")
    p.add_argument("--apascal", action="append", metavar="FILE",
                   help="train on aPascal/aYahoo annotation file(s) instead of the simulator (repeatable)")
    p.add_argument("--images", action="append", metavar="DIR", help="image folder(s) for --apascal (repeatable)")
    p.add_argument("--codebooks", default=None, metavar="KC,KT,KH",
                   help="codebook sizes (default: attributes.colour_centres, texton_centres, hog_centres)")
    p.add_argument("--l1", type=float, default=None, metavar="ALPHA",
                   help="L1 strength of eq. 4.2 per sample (default: attributes.l1_strength)")
    p.add_argument("--max-steps", type=int, default=2000, help="most optimiser steps (default 2000)")
    p.add_argument("--val-fraction", type=float, default=0.2, help="objects held out for validation (default 0.2)")
    p.add_argument("--device", default=None, help="torch device for codebooks and features (default: attributes.device)")
    p.add_argument("--fast-dev-run", action="store_true", help="one optimiser step (smoke test)")
    add_config_arg(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)
    return p


def parse_seeds(text: str) -> list[int]:
    """``"100-103,7"`` -> ``[100, 101, 102, 103, 7]``.

    >>> parse_seeds("100-103,7")
    [100, 101, 102, 103, 7]
    """
    import re

    out: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m or (m.group(2) is not None and int(m.group(2)) < int(m.group(1))):
            raise argparse.ArgumentTypeError(f"--seeds: expected seeds or ranges like 100-107, got {text!r}")
        out.extend(range(int(m.group(1)), int(m.group(2) or m.group(1)) + 1))
    return out


def _import_training():
    """``training`` is a folder of the source checkout, beside the package."""
    try:
        import training.attributes  # noqa: F401
    except ModuleNotFoundError as exc:
        root = Path(__file__).resolve().parents[2]
        if (root / "training" / "attributes.py").is_file() and str(root) not in sys.path:
            sys.path.insert(0, str(root))
            try:
                import training.attributes  # noqa: F401,F811
                return
            except ModuleNotFoundError as exc2:
                exc = exc2
        missing = exc.name or "training"
        if missing.split(".")[0] in ("lightning", "sklearn"):
            raise NotBuiltError(f"training needs the 'train' extra ({missing} is missing): "
                                "pip install aom-torch[train]") from None
        raise NotBuiltError("training code not found: run `aom train` from a source checkout "
                            "(it lives in the repository's training/ folder)") from None


def run(args: argparse.Namespace) -> int:
    if args.what == "osh":
        try:
            from aom_torch.segmentation import training_entry  # type: ignore[attr-defined]
        except ImportError:
            raise NotBuiltError("training of osh is not built in this version yet") from None
        return int(training_entry(args) or 0)
    return _train_attributes(args)


def _train_attributes(args: argparse.Namespace) -> int:
    from aom_torch.config import load_config, save_config
    from aom_torch.core.errors import InputError

    if not args.out:
        raise InputError("aom train attributes needs --out MODEL_DIR")
    cfg = load_config(args.config)
    a = cfg.attributes
    sizes = (a.colour_centres, a.texton_centres, a.hog_centres)
    if args.codebooks:
        try:
            sizes = tuple(int(v) for v in args.codebooks.split(","))
        except ValueError:
            sizes = ()
        if len(sizes) != 3 or min(sizes) < 1:
            raise InputError(f"--codebooks: expected three positive sizes KC,KT,KH, got {args.codebooks!r}")
    l1 = a.l1_strength if args.l1 is None else float(args.l1)
    if not l1 >= 0:
        raise InputError(f"--l1: must be >= 0, got {args.l1}")
    if not 0 <= args.val_fraction < 1:
        raise InputError(f"--val-fraction: must lie in [0, 1), got {args.val_fraction}")
    if args.apascal and not args.images:
        raise InputError("--apascal needs --images DIR (where the annotation's image files are)")
    try:
        seeds = None if args.seeds is None else parse_seeds(args.seeds)
    except argparse.ArgumentTypeError as exc:
        raise InputError(str(exc)) from None
    device = args.device or a.device
    _import_training()
    from training.attributes import train_attribute_model

    out = Path(args.out)
    model, report = train_attribute_model(
        cfg, out, sizes=sizes, l1_strength=l1, data=Path(args.data) if args.data else None,
        scenes=args.scene, seeds=seeds, frames=args.frames, apascal=args.apascal, images=args.images,
        max_steps=args.max_steps, val_fraction=args.val_fraction, device=device,
        fast_dev_run=args.fast_dev_run, progress=not args.quiet)
    save_config(cfg, out / "config.yaml")
    print(report)
    print(f"model: {out}")
    return 0
