"""kill -9 at random points of ``aom map``, many trials: the map.db always opens, passes SQLite's
integrity and foreign-key checks and the point-file check, and holds every refit committed
before the kill.

Each trial starts ``aom map`` on the same small simulated sequence and the same output folder
(so later trials resume and extend the map of the earlier ones), waits a random time drawn
uniformly over the length of a full run, reads how many refits are committed, and sends SIGKILL.

Usage::

    python benchmarks/bench_kill.py --trials 50
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
CACHE = ROOT / "benchmarks" / ".cache"


def refits(db: Path) -> int:
    from aom_torch.mapping.store import MapStore
    try:
        with MapStore(db, readonly=True) as st:
            return st.refits
    except Exception:
        return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--work", default="/tmp/aom_kill")
    ap.add_argument("--docs", default=str(ROOT / "docs" / "hardening"))
    args = ap.parse_args(argv)
    from aom_torch.mapping.store import MapStore
    from aom_torch.sim import generate_sequence

    seq = CACHE / f"kill_default_{args.frames}_160x120"
    if not (seq / "rgb.txt").is_file():
        generate_sequence(seq, scene="default", seed=5, num_frames=args.frames, width=160, height=120,
                          progress=False, overwrite=True)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    cfg = work / "c.yaml"
    cfg.write_text("mapping:\n  modeling_period: 2\n")
    out = work / "out"
    import shutil
    if out.exists():
        shutil.rmtree(out)
    cmd = [sys.executable, "-m", "aom_torch.cli.main", "map", str(seq), "--out", str(out), "--config", str(cfg),
           "--quiet", "--segmentation", "box", "--no-attributes"]
    t = time.time()
    ref = subprocess.Popen(cmd + ["--fresh"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = None
    while ref.poll() is None:  # when does the first refit commit (after imports and model loading)?
        if first is None and refits(out / "map.db") > 0:
            first = time.time() - t
        time.sleep(0.02)
    full = time.time() - t
    first = first or 0.0
    per_run = refits(out / "map.db")  # commits of one pass over the sequence
    shutil.rmtree(out)
    rng = random.Random(args.seed)
    rows, failures, killed = [], 0, 0
    for trial in range(args.trials):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # kill after a random number of this run's commits (0: during start-up), then a random
        # fraction of a second more, so that kills land inside transactions as well as between them
        start = refits(out / "map.db")
        target = start + rng.randint(0, max(per_run - 1, 0))
        t0 = time.time()
        while proc.poll() is None and refits(out / "map.db") < target:
            time.sleep(0.01)
        time.sleep(rng.uniform(0.0, 0.5))
        delay = time.time() - t0
        committed = refits(out / "map.db")
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            killed += 1
        proc.wait()
        ok, why = True, ""
        try:
            with MapStore(out / "map.db") as st:
                probs = st.check()
                amap = st.load_map()
                n_ref = st.refits
            if probs:
                ok, why = False, f"check: {probs[:2]}"
            elif n_ref < committed:
                ok, why = False, f"refits {n_ref} < {committed} committed before the kill"
            elif any(not o.modeled or len(o.model.points) == 0 for o in amap.objects if not o.parametric):
                ok, why = False, "an object without points"
        except Exception as exc:  # a map that does not open is the failure this counts
            ok, why = False, f"{type(exc).__name__}: {exc}"
        failures += not ok
        rows.append({"trial": trial, "delay_s": round(delay, 2), "refits_before_kill": committed,
                     "refits_after": n_ref if ok else None, "objects": len(amap.objects) if ok else None,
                     "ok": ok, "why": why})
        print(f"trial {trial:3d}  kill after {delay:5.2f} s  refits {committed:4d} -> "
              f"{rows[-1]['refits_after']}  objects {rows[-1]['objects']}  {'ok' if ok else 'FAILED ' + why}",
              flush=True)
    res = {"trials": args.trials, "killed": killed, "failed_to_open_or_check": failures,
           "full_run_s": round(full, 2), "first_commit_s": round(first, 2), "commits_per_run": per_run, "sequence_frames": args.frames}
    print(json.dumps(res))
    docs = Path(args.docs)
    docs.mkdir(parents=True, exist_ok=True)
    (docs / "kill.json").write_text(json.dumps({"summary": res, "trials": rows}, indent=1) + "\n")
    return 0 if failures == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
