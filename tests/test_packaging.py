"""What a wheel of aom_torch carries: every data file the package reads at run time."""

import fnmatch
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _package_data_globs() -> list[str]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        tomllib = pytest.importorskip("tomli")
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    return meta["tool"]["setuptools"]["package-data"]["aom_torch"]


def test_every_tracked_data_file_of_the_package_is_package_data():
    """A non-editable install (the robot runtime's `pip install --no-deps .`) gets only the
    package-data files: the shipped models, their ONNX graph, the OSH, the query calibration."""
    try:
        files = subprocess.run(["git", "ls-files", "aom_torch"], cwd=ROOT, capture_output=True, text=True,
                               check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    data = [f[len("aom_torch/"):] for f in files if not f.endswith(".py")]
    assert "models/attributes_sim/attributes_box_stage.onnx" in data
    globs = _package_data_globs()
    missing = [f for f in data if not any(fnmatch.fnmatch(f, g) and f.count("/") == g.count("/") for g in globs)]
    assert not missing, f"tracked data files a wheel would leave out: {missing}"
