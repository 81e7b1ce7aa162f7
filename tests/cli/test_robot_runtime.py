"""The robot runtime (docs/robot.md): ``aom map --backend onnxruntime`` without torch.

The slow test builds a real torch-free virtual environment (scripts/make_robot_env.py: ``python -m
venv`` plus links to the distributions of requirements/robot.txt and what they depend on, as they
are installed in this environment — nothing is downloaded), where ``import torch`` fails; it maps a small simulated
sequence in it and compares the map with the torch backend's. The others block torch, kornia and
lightning in ``sys.modules`` and check the one-line errors of the settings that need them.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
TORCH_STACK = ("torch", "kornia", "lightning", "open3d")
"""Packages the robot runtime must never import (Open3D included: a 400 MB wheel it does not need)."""

# run `aom map ...` and report which heavy packages got imported
RUN_MAP = """
import json, sys
from aom_torch.cli.main import main
rc = main(sys.argv[1:])
loaded = sorted(m for m in sys.modules if m.split(".")[0] in {names!r})
print("LOADED " + json.dumps(loaded), file=sys.stderr)
sys.exit(rc)
"""

BLOCKED = """
import sys
for m in ("torch", "kornia", "lightning"):
    sys.modules[m] = None
from aom_torch.cli.main import main
sys.exit(main(sys.argv[1:]))
"""

# the help of `aom` and of every command, in one process
HELP_ALL = """
from aom_torch.cli.main import build_parser
parser = build_parser()
print(parser.format_help())
for name, sub in parser._subparsers._group_actions[0].choices.items():
    print(sub.format_help())
"""


# ---------------------------------------------------------------------- the torch-free environment

def _robot_env_script():
    spec = importlib.util.spec_from_file_location("make_robot_env", ROOT / "scripts" / "make_robot_env.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


robot_env = _robot_env_script()
requirement_names, dependency_closure, make_robot_env = (robot_env.requirement_names, robot_env.dependency_closure,
                                                         robot_env.make_robot_env)


def test_requirements_of_the_robot_runtime_name_no_torch_stack():
    names = {n.lower() for n in requirement_names()}
    assert {"onnxruntime", "pymaxflow", "numpy", "scipy"} <= names
    closure = dependency_closure(requirement_names())
    assert not closure & {"torch", "kornia", "lightning", "torchvision", "triton", "open3d", "sympy"}


@pytest.fixture(scope="module")
def small_seq(tmp_path_factory):
    from aom_torch.sim import generate_sequence

    return generate_sequence(tmp_path_factory.mktemp("robot_seq") / "s", scene="default", seed=3, num_frames=16,
                             width=320, height=240, progress=False)


def _map_json(out: Path) -> dict:
    return json.loads((out / "map.json").read_text(encoding="utf-8"))


@pytest.mark.slow
def test_aom_map_runs_in_a_torch_free_environment_and_gives_the_torch_map(small_seq, tmp_path):
    t0 = time.perf_counter()
    python = make_robot_env(tmp_path)
    no_torch = subprocess.run([str(python), "-c", "import torch"], capture_output=True, text=True)
    assert no_torch.returncode != 0 and "No module named 'torch'" in no_torch.stderr
    assert subprocess.run([str(python), "-c", "import open3d"], capture_output=True).returncode != 0

    cfg = tmp_path / "c.yaml"
    cfg.write_text("mapping:\n  modeling_period: 3\n", encoding="utf-8")
    code = RUN_MAP.format(names=set(TORCH_STACK))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    robot = subprocess.run([str(python), "-c", code, "map", str(small_seq), "--out", str(tmp_path / "robot"),
                            "--backend", "onnxruntime", "--config", str(cfg), "--quiet"],
                           capture_output=True, text=True, cwd=tmp_path, env=env, timeout=240)
    assert robot.returncode == 0, robot.stderr[-2000:]
    loaded = json.loads(robot.stderr.split("LOADED ", 1)[1].splitlines()[0])
    assert loaded == [], f"the robot runtime imported {loaded}"
    t_robot = time.perf_counter() - t0

    from aom_torch.cli.main import main

    assert main(["map", str(small_seq), "--out", str(tmp_path / "torch"), "--config", str(cfg), "--quiet"]) == 0
    ref, got = _map_json(tmp_path / "torch"), _map_json(tmp_path / "robot")
    assert ref["objects"], "the torch backend modeled no object"
    assert [(o["id"], o["class"], o["observations"]) for o in got["objects"]] == \
        [(o["id"], o["class"], o["observations"]) for o in ref["objects"]]
    for a, b in zip(ref["objects"], got["objects"]):
        for key in ("center", "size"):
            np.testing.assert_allclose(b["box"][key], a["box"][key], atol=1e-3, err_msg=f"object {a['id']} {key}")
        assert a["attributes"].keys() == b["attributes"].keys()
        np.testing.assert_allclose([b["attributes"][k] for k in a["attributes"]],
                                   [a["attributes"][k] for k in a["attributes"]], atol=2e-3,
                                   err_msg=f"object {a['id']} OAD")
        assert (tmp_path / "robot" / b["points"]).is_file()
    saved = (tmp_path / "robot" / "config.yaml").read_text(encoding="utf-8")
    assert "backend: onnxruntime" in saved           # the resolved configuration repeats the run
    print(f"torch-free environment + map: {t_robot:.1f} s")


# ---------------------------------------------------------------------- clear errors without torch

def test_every_command_registers_and_shows_help_with_torch_blocked(tmp_path):
    script = tmp_path / "help.py"
    script.write_text(BLOCKED.replace("sys.exit(main(sys.argv[1:]))", HELP_ALL), encoding="utf-8")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr[-2000:]
    from aom_torch.cli.main import COMMANDS

    assert r.stdout.count("usage: aom") == len(COMMANDS) + 1
    assert "--backend {torch,onnxruntime}" in r.stdout and "torch" not in r.stderr


@pytest.fixture
def without_torch(monkeypatch):
    """torch, kornia and lightning unimportable (modules that already hold them keep them)."""
    for m in ("torch", "kornia", "lightning"):
        monkeypatch.setitem(sys.modules, m, None)


@pytest.mark.parametrize("setting, args, expected", [
    ("", [], "attributes.backend: torch needs the torch package"),
    ("reconstruction:\n  knn_backend: torch\n", ["--no-attributes"],
     "reconstruction.knn_backend: torch needs the torch package"),
    ("", ["--no-attributes", "--segmentation", "hcsn"], "segmentation method hcsn (its normal term) needs the torch"),
    ("reconstruction:\n  knn_backend: torch\n", ["--backend", "onnxruntime"], "reconstruction.knn_backend is torch"),
    ("", ["--backend", "onnxruntime", "--segmentation", "hcsn"], "segmentation hcsn needs torch"),
])
def test_a_torch_only_setting_without_torch_is_a_one_line_error(without_torch, small_seq, tmp_path, capsys,
                                                                 setting, args, expected):
    from aom_torch.cli.main import main

    cfg = tmp_path / "c.yaml"
    cfg.write_text(setting or "{}\n", encoding="utf-8")
    out = tmp_path / "out"
    assert main(["map", str(small_seq), "--out", str(out), "--config", str(cfg), "--quiet", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("aom map: error: ") and expected in err, err
    assert "pip install" in err or "set it to" in err or "use hcs" in err
    assert not out.exists(), "nothing may be written before the configuration is checked"


def test_a_torch_only_command_without_torch_is_a_one_line_error(without_torch, tmp_path, capsys):
    from aom_torch.cli.main import main

    rc = main(["export", "attributes", "--out", str(tmp_path / "a.onnx")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "torch" in err and "pip install" in err, err


def test_auto_knn_backend_falls_back_to_scipy_without_open3d_and_numba(monkeypatch):
    from aom_torch.config import ReconstructionConfig
    from aom_torch.reconstruction import knn_grid
    from aom_torch.reconstruction.multiview import remove_outliers_weighted
    from aom_torch.reconstruction.outliers_numpy import cpu_knn_backend

    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.normal(size=(400, 3)) * 0.05, rng.uniform(-2, 2, size=(20, 3))])
    w = rng.integers(1, 5, size=len(pts)).astype(float)
    cfg = ReconstructionConfig()
    default = remove_outliers_weighted(pts, w, cfg)            # the grid search where numba is installed
    monkeypatch.setattr(knn_grid, "AVAILABLE", False)
    assert cpu_knn_backend("auto") == "open3d"
    np.testing.assert_array_equal(remove_outliers_weighted(pts, w, cfg), default)
    monkeypatch.setitem(sys.modules, "open3d", None)
    assert cpu_knn_backend("auto") == "scipy"
    np.testing.assert_array_equal(remove_outliers_weighted(pts, w, cfg), default)


def test_the_onnxruntime_backend_does_not_import_torch_where_torch_is_installed(small_seq, tmp_path):
    """`aom map --backend onnxruntime` runs no tensor stage, so it must not pay torch's import (~2.5 s)."""
    code = RUN_MAP.format(names={"torch", "kornia"})
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run([sys.executable, "-c", code, "map", str(small_seq), "--out", str(tmp_path / "o"),
                          "--backend", "onnxruntime", "--quiet"], capture_output=True, text=True, cwd=ROOT,
                         env=env, timeout=240)
    assert run.returncode == 0, run.stderr[-2000:]
    assert json.loads(run.stderr.split("LOADED ", 1)[1].splitlines()[0]) == []
