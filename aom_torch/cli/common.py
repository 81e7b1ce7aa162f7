"""Argument helpers shared by the commands."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from aom_torch.core.errors import AomError, InputError


class NotBuiltError(AomError):
    """A pipeline stage that this version does not have yet."""


def add_config_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="YAML configuration (any subset of configs/default.yaml)")


def add_intrinsics_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--intrinsics", metavar="FILE",
                   help="camera intrinsics: ROS camera_info YAML or Open3D camera JSON "
                        "(overrides SEQ/camera.yaml; default Kinect fx=fy=525, cx=319.5, cy=239.5)")


def prepare_out_dir(path: str, fresh: bool = False) -> Path:
    """Create ``OUT`` (or empty it with ``fresh``), with a clear error if it cannot be written."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError("output path exists and is not a folder", out)
    if fresh and out.exists():
        shutil.rmtree(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".aom-write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"output folder is not writable ({exc.strerror})", out) from None
    return out


def clear_previous_map(out: Path) -> None:
    """Remove the map files of an earlier demo run in ``out`` (only those: nothing else is touched)."""
    for name in ("map.db", "map.db-wal", "map.db-shm", "map.json", "run.json", "report.html",
                 "report_occupancy.pgm", "report_occupancy.yaml"):
        (out / name).unlink(missing_ok=True)
    for name in ("map.points", "objects"):
        if (out / name).is_dir():
            shutil.rmtree(out / name)


def parse_box(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"box must be X0,Y0,X1,Y1 numbers, got {text!r}") from None
    if len(vals) != 4:
        raise argparse.ArgumentTypeError(f"box must have 4 values X0,Y0,X1,Y1, got {len(vals)}")
    return vals
