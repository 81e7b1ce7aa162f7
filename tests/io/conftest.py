"""Shared fixtures for the io tests: tiny synthetic TUM folders and the real-frame paths."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np
import pytest

from aom_torch.io.images import write_depth, write_rgb

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"
if not REAL.is_dir():  # the repository may be checked out elsewhere than /work/main
    REAL = Path("/work/shared/data/real")

TUM_HEADER = "# color images\n# file: 'synthetic'\n# timestamp filename\n"
GT_HEADER = "# ground truth trajectory\n# file: 'synthetic'\n# timestamp tx ty tz qx qy qz qw\n"


def write_tum(root: Path, rgb_stamps: Sequence[float], depth_stamps: Optional[Sequence[float]] = None,
              groundtruth: Optional[Sequence[Sequence[float]]] = None, size: tuple[int, int] = (8, 6),
              depth_size: Optional[tuple[int, int]] = None, images: bool = True) -> Path:
    """A TUM folder: 3 comment lines at the top of every list, so data starts at line 4.

    Image ``k`` has colour value ``k`` in all channels and depth ``(k + 1) / 10`` metres.
    """
    root.mkdir(parents=True, exist_ok=True)
    depth_stamps = rgb_stamps if depth_stamps is None else depth_stamps
    (root / "rgb").mkdir(exist_ok=True)
    (root / "depth").mkdir(exist_ok=True)
    w, h = size
    dw, dh = depth_size or size
    lines = [TUM_HEADER]
    for k, t in enumerate(rgb_stamps):
        name = f"rgb/{t:.6f}.png"
        lines.append(f"{t:.6f} {name}\n")
        if images:
            write_rgb(root / name, np.full((h, w, 3), k % 256, dtype=np.uint8))
    (root / "rgb.txt").write_text("".join(lines))
    lines = [TUM_HEADER.replace("color", "depth")]
    for k, t in enumerate(depth_stamps):
        name = f"depth/{t:.6f}.png"
        lines.append(f"{t:.6f} {name}\n")
        if images:
            write_depth(root / name, np.full((dh, dw), (k + 1) / 10.0, dtype=np.float32))
    (root / "depth.txt").write_text("".join(lines))
    if groundtruth is not None:
        body = "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in groundtruth)
        (root / "groundtruth.txt").write_text(GT_HEADER + body)
    return root


@pytest.fixture
def make_tum(tmp_path: Path) -> Callable[..., Path]:
    """``make_tum(rgb_stamps, depth_stamps=None, groundtruth=None, name="seq", **kw)`` -> folder."""
    def _make(rgb_stamps, depth_stamps=None, groundtruth=None, name="seq", **kw):
        return write_tum(tmp_path / name, rgb_stamps, depth_stamps, groundtruth, **kw)
    return _make


@pytest.fixture(scope="session")
def real_dir() -> Path:
    if not REAL.is_dir():
        pytest.skip(f"real test frames not found at {REAL}")
    return REAL
