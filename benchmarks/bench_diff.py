"""``aom diff`` on two simulated mapping runs of one place, the second after scene edits.

For each trial: the simulator renders a scene (run A) and the same scene after edits
(:mod:`aom_torch.sim.edits`: one target moved ~1 m, one removed, one added; run B), both are
mapped by the real pipeline (``aom map``, default segmentation and attributes, 320x240), and the
two maps are compared (:func:`aom_torch.apps.diff.diff_maps`, default settings).

Expected changes come from the ground truth: each map object is associated with the nearest
ground-truth target of its class (box centres within ``--gate`` m); the removed target's map
object(s) of run A must be reported removed, the added target's map object of run B added, the
moved target's pair moved, and nothing else may be reported as added, removed or moved.
"Exact" means the reported set equals the expected set. Attribute changes are counted apart.

Usage::

    python benchmarks/bench_diff.py [--work /tmp/aom_bench_diff] [--trials default,office,diningroom,default_s2]

Sequences and maps are cached in ``--work`` (delete it to start over).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from aom_torch.apps.diff import diff_maps, format_diff
from aom_torch.apps.query import load_map_any
from aom_torch.sim.edits import AddObject, MoveObject, RemoveObject

#: name -> (scene, seed, frames or None, edits)
TRIALS = {
    "default": ("default", 0, None, [MoveObject(4, distance=1.0), RemoveObject(7), AddObject("chair", seed=1)]),
    "office": ("office", 2, 300, [MoveObject(5, distance=1.0), RemoveObject(1), AddObject("sofa", seed=2)]),
    "diningroom": ("diningroom", 1, 300, [MoveObject(3, distance=1.0), RemoveObject(2), AddObject("chair", seed=3)]),
    "default_s2": ("default", 2, None, [MoveObject(3, distance=1.0), RemoveObject(9), AddObject("sofa", seed=5)]),
}
WIDTH, HEIGHT = 320, 240


def ensure_run(work: Path, name: str, edited: bool) -> tuple[Path, Path]:
    from aom_torch.sim.writer import generate_sequence

    scene, seed, frames, edits = TRIALS[name]
    tag = f"{name}_{'B' if edited else 'A'}"
    seq, out = work / f"seq_{tag}", work / f"map_{tag}"
    if not (seq / "groundtruth.json").is_file():
        print(f"simulating {tag} ...", flush=True)
        generate_sequence(seq, scene, seed=seed, num_frames=frames, width=WIDTH, height=HEIGHT, workers=1,
                          progress=False, overwrite=True, edits=edits if edited else None)
    if not (out / "map.db").is_file():
        print(f"mapping {tag} ...", flush=True)
        cfg = work / "threads1.yaml"
        cfg.write_text("general:\n  threads: 1\n")
        subprocess.run([sys.executable, "-m", "aom_torch.cli.main", "map", str(seq), "--out", str(out), "--fresh",
                        "--quiet", "--config", str(cfg)], check=True, stdout=subprocess.DEVNULL)
    return seq, out


def associate(amap, gt: dict, gate: float) -> dict[int, int]:
    """map object id -> ground-truth target id (nearest of its class within ``gate``)."""
    out = {}
    for o in amap.objects:
        box = o.current_box()
        cands = [t for t in gt["objects"] if t["class"] == o.class_name]
        if box is None or not cands:
            continue
        d = [np.linalg.norm(np.array(t["box"]["center"]) - box.center) for t in cands]
        k = int(np.argmin(d))
        if d[k] <= gate:
            out[o.id] = cands[k]["id"]
    return out


def _gt_at(gt: dict, cls: str, center) -> int:
    c = np.array(center)
    return min((t for t in gt["objects"] if t["class"] == cls),
               key=lambda t: np.linalg.norm(np.array(t["box"]["center"]) - c))["id"]


def evaluate(name: str, work: Path, gate: float) -> dict:
    seq_a, map_a = ensure_run(work, name, False)
    seq_b, map_b = ensure_run(work, name, True)
    gt_a = json.loads((seq_a / "groundtruth.json").read_text())
    gt_b = json.loads((seq_b / "groundtruth.json").read_text())
    a, b = load_map_any(map_a / "map.db"), load_map_any(map_b / "map.db")
    as_a, as_b = associate(a, gt_a, gate), associate(b, gt_b, gate)
    exp_removed, exp_added, exp_moved = set(), set(), set()
    per_edit = []   # (edit, expected items or None when the maps lack the object)
    true_move = None
    for e in gt_b["edits"]:
        if e["edit"] == "remove":
            items = {("removed", oid) for oid, g in as_a.items() if g == e["target"]}
            exp_removed |= items
        elif e["edit"] == "add":
            g = _gt_at(gt_b, e["class"], e["center_after"])
            items = {("added", oid) for oid, gg in as_b.items() if gg == g}
            exp_added |= items
        else:
            gb = _gt_at(gt_b, e["class"], e["center_after"])
            ia = [oid for oid, g in as_a.items() if g == e["target"]]
            ib = [oid for oid, g in as_b.items() if g == gb]
            items = {("moved", x, y) for x in ia for y in ib}
            exp_moved |= items
            true_move = float(np.linalg.norm(np.subtract(e["center_after"], e["center_before"])))
        per_edit.append((f"{e['edit']} {e['class']}", items))
    d = diff_maps(a, b)
    got = {("removed", c.id_a) for c in d.removed} | {("added", c.id_b) for c in d.added} | \
        {("moved", c.id_a, c.id_b) for c in d.moved}
    status = [f"{name}: " + ("not in the maps" if not items else ("reported" if items <= got else "MISSED"))
              for name, items in per_edit]
    # attribute noise: largest OAD difference of each pair that shows one unedited target in both runs
    edited = {e["target"] for e in gt_b["edits"] if e["target"] is not None}
    ga_centre = {t["id"]: np.array(t["box"]["center"]) for t in gt_a["objects"]}
    noise = []
    for oa in a.objects:
        g = as_a.get(oa.id)
        if g is None or g in edited or oa.model.oad is None:
            continue
        gb = _gt_at(gt_b, oa.class_name, ga_centre[g])
        for ob in b.objects:
            if as_b.get(ob.id) == gb and ob.model.oad is not None:
                noise.append(float(np.max(np.abs(oa.model.oad.values - ob.model.oad.values))))
    expected = exp_removed | exp_added | exp_moved
    moved_d = [c.distance for c in d.moved if ("moved", c.id_a, c.id_b) in exp_moved]
    print(f"\n--- {name}: A {len(a.objects)} objects, B {len(b.objects)} objects; edits {gt_b['edits']}")
    print(format_diff(d))
    d2 = diff_maps(a, b, any_class_fragments=True)
    got2 = {("removed", c.id_a) for c in d2.removed} | {("added", c.id_b) for c in d2.added} | \
        {("moved", c.id_a, c.id_b) for c in d2.moved}
    print("edits: " + "; ".join(status))
    return dict(name=name, status=status, fp2=len(got2 - expected), fn2=len(expected - got2),
                exact2=expected == got2 and bool(expected), noise=noise, n_edits=len(per_edit),
                n_reported=sum(s.endswith("reported") for s in status), expected=expected, got=got, tp=len(expected & got), fp=len(got - expected),
                fn=len(expected - got), exact=expected == got and bool(expected), changed=len(d.changed),
                fragments=len(d.fragments), moved_err=(abs(moved_d[0] - true_move) if moved_d and true_move else None),
                true_move=true_move, moved_d=moved_d[0] if moved_d else None)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--work", default="/tmp/aom_bench_diff", help="cache of sequences and maps")
    ap.add_argument("--trials", default=",".join(TRIALS), help=f"comma-separated, from {', '.join(TRIALS)}")
    ap.add_argument("--gate", type=float, default=1.0, help="association with the ground truth, metres")
    args = ap.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = [evaluate(n.strip(), work, args.gate) for n in args.trials.split(",") if n.strip()]
    print("\n| trial | scene edits reported | expected changes (objects in the maps) | reported add/remove/move | "
          "correct | false | missed | exact | moved: reported / true distance | attribute changes | fragments |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        md = "-" if r["moved_d"] is None else f"{r['moved_d']:.2f} / {r['true_move']:.2f} m"
        print(f"| {r['name']} | {r['n_reported']} / {r['n_edits']} | {len(r['expected'])} | {len(r['got'])} | "
              f"{r['tp']} | {r['fp']} | {r['fn']} | {'yes' if r['exact'] else 'no'} | {md} | {r['changed']} | "
              f"{r['fragments']} |")
    for r in rows:
        print(f"{r['name']}: " + "; ".join(r["status"]) + f"; with any_class_fragments: false {r['fp2']}, "
              f"missed {r['fn2']}, exact {'yes' if r['exact2'] else 'no'}")
    noise = np.array([x for r in rows for x in r["noise"]])
    if len(noise):
        print(f"\nlargest |OAD A - OAD B| of the {len(noise)} unedited objects mapped in both runs: median "
              f"{np.median(noise):.2f}, 90th percentile {np.percentile(noise, 90):.2f}, max {noise.max():.2f}; "
              + ", ".join(f"above {t}: {int((noise > t).sum())}" for t in (0.25, 0.3, 0.4, 0.5)))
    n_exact = sum(r["exact"] for r in rows)
    print(f"\nexact in {n_exact} of {len(rows)} trials")
    return 0


if __name__ == "__main__":
    sys.exit(main())
