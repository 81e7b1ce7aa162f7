"""A torch-free virtual environment for the robot runtime, from the packages already installed here.

``python -m venv`` makes the environment; the distributions of ``requirements/robot.txt`` and
what they depend on (as this environment has them installed) are linked into a folder on its
path, with this checkout: nothing is downloaded, and torch, kornia, lightning and Open3D are not
there (``import torch`` fails). tests/cli/test_robot_runtime.py and
benchmarks/bench_map_throughput.py (``--torch-free``) use it; on a robot, install the same
requirements with pip instead (docs/robot.md).

Usage::

    python scripts/make_robot_env.py /tmp/robot_env
    /tmp/robot_env/venv/bin/python -m aom_torch.cli.main map SEQ --out OUT --backend onnxruntime
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROBOT_REQUIREMENTS = ROOT / "requirements" / "robot.txt"


def requirement_names(path: Path = ROBOT_REQUIREMENTS) -> list[str]:
    """Distribution names of a requirements file (versions, markers and comments dropped)."""
    names = []
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            names.append(re.split(r"[<>=!~;\[ ]", line, maxsplit=1)[0])
    return names


def dependency_closure(names: list[str]) -> set[str]:
    """``names`` and every distribution they require (markers evaluated, no extras), as installed
    in this environment; normalised lower-case names."""
    from packaging.requirements import Requirement

    seen: set[str] = set()
    todo = list(names)
    while todo:
        dist = metadata.distribution(todo.pop())
        key = dist.metadata["Name"].lower().replace("_", "-")
        if key in seen:
            continue
        seen.add(key)
        for spec in dist.requires or []:
            req = Requirement(spec)
            if req.marker is None or req.marker.evaluate({"extra": ""}):
                todo.append(req.name)
    return seen


def make_robot_env(where: Path, requirements: Path = ROBOT_REQUIREMENTS) -> Path:
    """Create ``where/venv`` (and ``where/site``, the links) and return the environment's python."""
    where = Path(where)
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(where / "venv")], check=True)
    python = where / "venv" / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    links = where / "site"
    links.mkdir(parents=True, exist_ok=True)
    for name in sorted(dependency_closure(requirement_names(requirements))):
        dist = metadata.distribution(name)
        for top in sorted({Path(str(f)).parts[0] for f in dist.files or []}):
            src = Path(str(dist.locate_file(top)))
            if top in ("..", "__pycache__") or top.endswith(".pth") or not src.exists() or (links / top).exists():
                continue
            (links / top).symlink_to(src)
    (site / "aom_robot.pth").write_text(f"{links}\n{ROOT}\n", encoding="utf-8")
    return python


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", help="folder to create (the environment is OUT/venv)")
    args = ap.parse_args(argv)
    if Path(args.out).exists() and any(Path(args.out).iterdir()):
        raise SystemExit(f"{args.out}: exists and is not empty")
    python = make_robot_env(Path(args.out))
    r = subprocess.run([str(python), "-c", "import torch"], capture_output=True)
    print(f"{python} (import torch fails: {r.returncode != 0})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
