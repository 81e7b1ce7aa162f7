"""Throughput of ``aom map``: this checkout against an earlier revision, torch and onnxruntime backends, and the torch-free robot runtime.

Each round runs ``aom map SEQ --out DIR --fresh --quiet`` once per variant, the variants
alternating, so that all see the same load; it prints the frame loop's stage sum (ms a frame),
frames per second over the process's wall time (start-up, the last refits and ``map.json``
included), the frame loop's rate (1000 / the stage sum: frames a second once running, the rate a
camera stream is kept up with) and the process's CPU time (user + sys), per run and as medians. ``--baseline REV``
adds the code of a git revision (checked out with ``git worktree`` into a temporary folder and
run with the same virtual environment). The onnxruntime variant needs ``aom export attributes``
first; it is skipped with a note when the graph is missing. ``--torch-free`` adds ``aom map --backend
onnxruntime`` in a torch-free virtual environment (scripts/make_robot_env.py, made in a
temporary folder from the installed packages: the robot runtime of docs/robot.md).

Usage::

    python benchmarks/bench_map_throughput.py --seq /tmp/demo/sequence --rounds 2 --baseline 8613cd3
    python benchmarks/bench_map_throughput.py --seq /tmp/demo/sequence --rounds 3 --torch-free
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN = "import sys; from aom_torch.cli.main import main; sys.exit(main(sys.argv[1:]))"


def run_map(code: Path, seq: Path, out: Path, extra: list[str], python: str = sys.executable) -> dict:
    """One ``aom map`` of ``code`` (a checkout) on ``seq`` with ``python``: stage sum, wall, CPU, objects."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    # run from a neutral folder: python -c puts the working directory first on sys.path
    r = subprocess.run([python, "-c", RUN, "map", str(seq), "--out", str(out), "--fresh", "--quiet", *extra],
                       cwd=tempfile.gettempdir(), env={**os.environ, "PYTHONPATH": str(code)},
                       capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"aom map failed ({code}): {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else r.returncode}")
    m = re.search(r"(\d+) frames, .* -> (\d+) objects; ms per frame: (.*) \(total ([\d.]+)\)", r.stderr)
    if m is None:
        raise SystemExit(f"no timing line in the output of aom map ({code})")
    return {"frames": int(m.group(1)), "objects": int(m.group(2)), "ms": float(m.group(4)), "stages": m.group(3),
            "wall": wall, "cpu": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seq", required=True, help="a TUM sequence with detections (e.g. aom demo's OUT/sequence)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--baseline", help="git revision to compare with (run from a temporary worktree)")
    ap.add_argument("--no-onnxruntime", action="store_true", help="skip the onnxruntime backend")
    ap.add_argument("--torch-free", action="store_true",
                    help="also run --backend onnxruntime in a torch-free virtual environment (scripts/make_robot_env.py)")
    ap.add_argument("--no-torch-baseline", action="store_true", help="skip this checkout's torch backend")
    ap.add_argument("--variant", action="append", default=[], metavar="LABEL=YAML",
                    help="also run this checkout with a configuration file (repeatable), e.g. "
                         "'prefetch=/tmp/prefetch.yaml'")
    args = ap.parse_args(argv)
    seq = Path(args.seq)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        variants: list[tuple[str, Path, list[str], str]] = []
        if args.baseline:
            wt = tmp / "baseline"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt), args.baseline],
                           check=True, capture_output=True)
            variants.append((f"baseline {args.baseline}", wt, [], sys.executable))
            # numba caches its kernels per source path: compile the worktree's before the first timed run
            subprocess.run([sys.executable, "-m", "aom_torch.core.jit"], cwd=tempfile.gettempdir(),
                           env={**os.environ, "PYTHONPATH": str(wt)}, capture_output=True)
        if not args.no_torch_baseline:
            variants.append(("this checkout, torch", ROOT, [], sys.executable))
        from aom_torch.attributes.files import ONNX_FILE, default_model_dir

        if not args.no_onnxruntime:
            if (default_model_dir() / ONNX_FILE).is_file():
                cfg = tmp / "ort.yaml"
                cfg.write_text("attributes:\n  backend: onnxruntime\n")
                variants.append(("this checkout, onnxruntime", ROOT, ["--config", str(cfg)], sys.executable))
            else:
                print("note: no onnxruntime graph (run `aom export attributes`): backend skipped")
        for v in args.variant:
            label, sep, path = v.partition("=")
            if not sep or not Path(path).is_file():
                raise SystemExit(f"--variant {v!r}: expected LABEL=YAML with an existing file")
            variants.append((f"this checkout, {label}", ROOT, ["--config", path], sys.executable))
        if args.torch_free:
            sys.path.insert(0, str(ROOT / "scripts"))
            from make_robot_env import make_robot_env

            variants.append(("torch-free env, onnxruntime", ROOT, ["--backend", "onnxruntime"],
                             str(make_robot_env(tmp / "robot_env"))))
        results: dict[str, list[dict]] = {name: [] for name, _, _, _ in variants}
        try:
            for r in range(args.rounds):
                for i, (name, code, extra, python) in enumerate(variants):
                    res = run_map(code, seq, tmp / f"out{i}", extra, python)
                    results[name].append(res)
                    print(f"round {r + 1}  {name:<28} {res['ms']:6.1f} ms a frame ({1000 / res['ms']:5.2f} fps in the loop)  "
                          f"{res['frames'] / res['wall']:5.2f} fps (wall {res['wall']:.1f} s)  CPU {res['cpu']:.1f} s  "
                          f"{res['objects']} objects  [{res['stages']}]", flush=True)
        finally:
            if args.baseline:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tmp / "baseline")],
                               capture_output=True)
    print(f"\nmedians over {args.rounds} rounds ({seq}):")
    first = None
    for name, rs in results.items():
        ms = statistics.median(x["ms"] for x in rs)
        fps = statistics.median(x["frames"] / x["wall"] for x in rs)
        cpu = statistics.median(x["cpu"] for x in rs)
        first = first or ms
        print(f"  {name:<28} {ms:6.1f} ms a frame ({1000 / ms:5.2f} fps in the loop)  {fps:5.2f} fps over the wall time  "
              f"CPU {cpu:6.1f} s  ratio to the first {ms / first:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
