"""Run every ``benchmarks/bench_*.py`` script in turn (each prints its own figures and ratios).

Usage: ``python benchmarks/run_all.py [NAME_SUBSTRING ...]``
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    here = Path(__file__).resolve().parent
    scripts = sorted(p for p in here.glob("bench_*.py") if not argv or any(a in p.name for a in argv))
    failed = []
    for s in scripts:
        print(f"=== {s.name}", flush=True)
        if subprocess.run([sys.executable, str(s)]).returncode != 0:
            failed.append(s.name)
    if failed:
        print(f"failed: {', '.join(failed)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
