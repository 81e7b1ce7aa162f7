"""Attribute search on simulated scenes: does the object a query describes rank first?

Protocol (docs/apps/query.md):
    1. Maps built by the real pipeline on simulated sequences, each with its ground truth
       (``groundtruth.json``: target classes, boxes, 0/1 attributes).
    2. Each map object is associated with the nearest ground-truth target of its class whose
       box centre lies within ``--gate`` metres (several map objects may share one target:
       duplicates of an object count as that object).
    3. A query for a target ``t`` (not a stairway): its class, then 1-3 attributes picked
       greedily (ties broken by a seeded generator) among those that rule out the most other
       targets of that class in the map: an attribute ``t`` has and a competitor lacks, or the
       negation of one ``t`` lacks and a competitor has. It stops when no competitor is left;
       a target that three attributes cannot single out is skipped. Without competitors the
       query gets one or two random attributes of ``t``. Words are drawn from the synonyms
       (``wooden``, ``non-metal``, ``without arms``...), so the parser is exercised too.
    4. The query ranks every object of the map (:func:`aom_torch.apps.query.search`); a hit is a
       top-ranked object associated with ``t``. Objects tied at the top score (equal joint
       probability, e.g. an attribute whose OAD is the same for all of them) are not told apart
       by the query: the library's order among them (more observations first) is arbitrary for
       this purpose, so a query whose top is a tie of ``k`` objects, ``j`` of them associated
       with ``t``, counts ``j / k`` of a hit (the expected top-1 under a random tie-break).
    Rows: map OADs; ground-truth OADs in place of the associated objects' (upper bound);
    class only (a uniform draw among the objects of the class); random ranking (chance).

Usage::

    python benchmarks/bench_query.py [--pair MAP GROUNDTRUTH ...] [--queries 50] [--seed 0]

Default pairs: the demo map ``/tmp/demo_ref`` (when present) and maps of ``--scenes`` that the
script simulates (320x240, ``--frames``) and maps with ``aom map`` into ``--work`` (cached).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aom_torch.apps.query import SYNONYMS, load_map_any, parse_query, score_objects
from aom_torch.attributes.oad import ObjectAttributeDescriptor
from aom_torch.config import COLOUR_ATTRIBUTES
from aom_torch.core.classes import ALIASES

COLOURS = frozenset(COLOUR_ATTRIBUTES)
NEGATION_FORMS = ("not {}", "non-{}", "no {}", "without {}")


@dataclass
class Target:
    gt_id: int
    cls: str
    attrs: dict
    center: np.ndarray


def load_pair(map_path: Path, gt_path: Path, gate: float):
    amap = load_map_any(map_path)
    gt = json.loads(Path(gt_path).read_text())
    targets = [Target(o["id"], o["class"], o["attributes"], np.array(o["box"]["center"]))
               for o in gt["objects"]]
    assoc: dict[int, int] = {}
    for o in amap.objects:
        box = o.current_box()
        cands = [t for t in targets if t.cls == o.class_name]
        if box is None or not cands:
            continue
        d = [np.linalg.norm(t.center - box.center) for t in cands]
        k = int(np.argmin(d))
        if d[k] <= gate:
            assoc[o.id] = cands[k].gt_id
    return amap, targets, assoc


def _word(rng, attr: str) -> str:
    words = [attr.replace("_", " ")] + [w for w, a in SYNONYMS.items() if a == attr]
    return str(words[int(rng.integers(len(words)))])


def _class_word(rng, cls: str) -> str:
    words = [cls] + [a for a, c in ALIASES.items() if c == cls and "_" not in a]
    return str(words[int(rng.integers(len(words)))])


def make_query(rng, t: Target, competitors: list[Target], names: list[str]):
    """(text, terms) for target ``t`` or None if three terms cannot single it out."""
    left = list(competitors)
    terms: list[tuple[str, bool]] = []
    used = set()
    while left and len(terms) < 3:
        best, best_n = [], 0
        for a in names:
            if a in used:
                continue
            neg = not t.attrs.get(a, 0)
            n = sum(1 for c in left if bool(c.attrs.get(a, 0)) == neg)
            if n > best_n:
                best, best_n = [(a, neg)], n
            elif n == best_n and n > 0:
                best.append((a, neg))
        if not best:
            return None
        a, neg = best[int(rng.integers(len(best)))]
        terms.append((a, neg))
        used.add(a)
        left = [c for c in left if bool(c.attrs.get(a, 0)) != neg]
    if left:
        return None
    if not terms:
        pos = [a for a in names if t.attrs.get(a, 0)]
        k = int(rng.integers(1, 3))
        terms = [(a, False) for a in rng.choice(pos, size=min(k, len(pos)), replace=False)]
    order = rng.permutation(len(terms))
    parts = []
    for i in order:
        a, neg = terms[i]
        w = _word(rng, a)
        parts.append(NEGATION_FORMS[int(rng.integers(len(NEGATION_FORMS)))].format(w) if neg else w)
    pos_parts = [p for p, i in zip(parts, order) if not terms[i][1]]
    neg_parts = [p for p, i in zip(parts, order) if terms[i][1]]
    text = " ".join(pos_parts + [_class_word(rng, t.cls)]) + ("" if not neg_parts else ", " + ", ".join(neg_parts))
    return text, terms


def gt_map(amap, targets, assoc, names):
    """A copy of ``amap`` whose associated objects carry their target's 0/1 attributes as OAD."""
    import copy

    g = copy.deepcopy(amap)
    by_id = {t.gt_id: t for t in targets}
    for o in g.objects:
        if o.id in assoc and o.model.oad is not None:
            t = by_id[assoc[o.id]]
            o.model.oad = ObjectAttributeDescriptor(tuple(names), np.array([float(t.attrs.get(n, 0)) for n in names]),
                                                    max(o.model.oad.count, 1))
    return g


def top1_credit(matches, assoc, gt_id, tol: float = 1e-12) -> tuple[float, int]:
    """(share of the objects tied at the top score that are associated with ``gt_id``, how many tie)."""
    if not matches:
        return 0.0, 0
    best = matches[0].log_score
    tied = [m for m in matches if abs(m.log_score - best) <= tol * max(1.0, abs(best))]
    return sum(1 for m in tied if assoc.get(m.object_id) == gt_id) / len(tied), len(tied)


def rank_of(matches, assoc, gt_id):
    for m in matches:
        if assoc.get(m.object_id) == gt_id:
            return m.rank
    return None


def build_pair(work: Path, scene: str, seed: int, frames: int) -> tuple[Path, Path]:
    """Simulate ``scene`` (320x240) and map it with ``aom map`` into ``work``, unless cached there."""
    import subprocess

    from aom_torch.sim.writer import generate_sequence

    seq, out = work / f"seq_{scene}", work / f"map_{scene}"
    if not (seq / "groundtruth.json").is_file():
        print(f"simulating {scene} seed {seed} ...", flush=True)
        generate_sequence(seq, scene, seed=seed, num_frames=frames, width=320, height=240, workers=1,
                          progress=False, overwrite=True)
    if not (out / "map.db").is_file():
        print(f"mapping {scene} ...", flush=True)
        cfg = work / "threads1.yaml"
        cfg.write_text("general:\n  threads: 1\n")
        subprocess.run([sys.executable, "-m", "aom_torch.cli.main", "map", str(seq), "--out", str(out), "--fresh",
                        "--quiet", "--config", str(cfg)], check=True, stdout=subprocess.DEVNULL)
    return out / "map.db", seq / "groundtruth.json"


def default_pairs(work: Path, scenes: str, frames: int, demo: Path = Path("/tmp/demo_ref")) -> list[tuple[Path, Path]]:
    """The demo map ``demo`` (if present) and maps of ``scenes`` ("name:seed,...") built in ``work``."""
    pairs = []
    if (demo / "map.db").is_file():
        gts = sorted(demo.glob("**/groundtruth.json"))
        if gts:
            pairs.append((demo / "map.db", gts[0]))
    work.mkdir(parents=True, exist_ok=True)
    for item in filter(None, (x.strip() for x in scenes.split(","))):
        name, _, seed = item.partition(":")
        pairs.append(build_pair(work, name, int(seed or 0), frames))
    return pairs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pair", nargs=2, action="append", metavar=("MAP", "GROUNDTRUTH"),
                    help="a map (map.db / map.json / folder) and the groundtruth.json of its sequence")
    ap.add_argument("--work", default="/tmp/aom_bench_query", help="cache of the sequences and maps built here")
    ap.add_argument("--scenes", default="diningroom:1,kitchen:3,office:2",
                    help="scenes (name:seed) to simulate and map at 320x240 besides the demo map")
    ap.add_argument("--frames", type=int, default=150, help="frames of each built sequence")
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gate", type=float, default=1.0, help="association gate, metres")
    ap.add_argument("--class-eps", type=float, default=None, help="score_objects class_eps (default: the library's)")
    ap.add_argument("--calibration", metavar="FILE", default=None,
                    help="also rank with this per-attribute OAD calibration (aom query --calibration) and "
                         "print its row beside the uncalibrated one")
    ap.add_argument("--rows", action="store_true", help="print every query")
    ap.add_argument("--demo", default="/tmp/demo_ref", help="an `aom demo` output folder to include (if present)")
    args = ap.parse_args(argv)
    pairs = [(Path(a), Path(b)) for a, b in (args.pair or [])] or default_pairs(Path(args.work), args.scenes,
                                                                                   args.frames, Path(args.demo))
    if not pairs:
        print("no maps: pass --pair MAP GROUNDTRUTH", file=sys.stderr)
        return 2
    calib = None
    if args.calibration:
        from aom_torch.apps.query_calibration import load_calibration

        calib = load_calibration(args.calibration)
    rng = np.random.default_rng(args.seed)
    loaded = []
    for mp, gp in pairs:
        amap, targets, assoc = load_pair(mp, gp, args.gate)
        names = list(amap.attribute_names)
        present = {g for g in assoc.values()}
        pool = [t for t in targets if t.gt_id in present and t.cls != "stairway"]
        loaded.append((mp, amap, targets, assoc, names, pool, gt_map(amap, targets, assoc, names)))
        print(f"map {mp}: {len(amap.objects)} objects, {len(assoc)} associated with {len(present)} of "
              f"{len(targets)} targets; {len(pool)} query targets")
    rows = []
    seen = set()
    tries = 0
    while len(rows) < args.queries and tries < 50 * args.queries:
        tries += 1
        mp, amap, targets, assoc, names, pool, gmap = loaded[len(rows) % len(loaded)] if tries < 10 * args.queries \
            else loaded[int(rng.integers(len(loaded)))]
        if not pool:
            continue
        t = pool[int(rng.integers(len(pool)))]
        comp = [c for c in pool if c.cls == t.cls and c.gt_id != t.gt_id]
        made = make_query(rng, t, comp, names)
        if made is None:
            continue
        text, terms = made
        key = (str(mp), t.gt_id, tuple(sorted(terms)))
        if key in seen:
            continue
        seen.add(key)
        q = parse_query(text, names)
        assert q.class_name == t.cls and sorted((x.attribute, x.negated) for x in q.terms) == sorted(terms), text
        kw = {} if args.class_eps is None else {"class_eps": args.class_eps}
        m = score_objects(amap, q, **kw)
        mg = score_objects(gmap, q, **kw)
        n_t = sum(1 for g in assoc.values() if g == t.gt_id)
        n_cls = sum(1 for o in amap.objects if o.class_name == t.cls)
        hit, n_tied = top1_credit(m, assoc, t.gt_id)
        hit_gt, _ = top1_credit(mg, assoc, t.gt_id)
        mc = score_objects(amap, q, calibration=calib, **kw) if calib is not None else m
        hit_c, _ = top1_credit(mc, assoc, t.gt_id)
        rows.append(dict(map=mp.parent.name, text=text, gt=t.gt_id, cls=t.cls, rank=rank_of(m, assoc, t.gt_id),
                         rank_gt=rank_of(mg, assoc, t.gt_id), rank_c=rank_of(mc, assoc, t.gt_id), hit_c=hit_c,
                         hit=hit, hit_gt=hit_gt, tied=n_tied, score=m[0].score,
                         chance=n_t / len(amap.objects), class_only=min(1.0, n_t / n_cls),
                         colour=any(a in COLOURS for a, _ in terms), competitors=len(comp) > 0))
    n = len(rows)
    if args.rows:
        cal_head = (" rank, calibrated |", "---|") if calib is not None else ("", "")
        print("\n| # | map | query | target (gt id) | rank, map OAD | rank, gt OAD |" + cal_head[0])
        print("|---|---|---|---|---|---|" + cal_head[1])
        for i, r in enumerate(rows, 1):
            tie = f" (tie of {r['tied']} at the top: {r['hit']:.2f} of a hit)" if r["tied"] > 1 else ""
            cal = f" {r['rank_c']} |" if calib is not None else ""
            print(f"| {i} | {r['map']} | {r['text']} | {r['cls']} {r['gt']} | {r['rank']}{tie} | {r['rank_gt']} |{cal}")
    top1 = np.mean([r["hit"] for r in rows])
    top3 = np.mean([r["rank"] is not None and r["rank"] <= 3 for r in rows])
    mrr = np.mean([1.0 / r["rank"] if r["rank"] else 0.0 for r in rows])
    g1 = np.mean([r["hit_gt"] for r in rows])
    g3 = np.mean([r["rank_gt"] is not None and r["rank_gt"] <= 3 for r in rows])
    gm = np.mean([1.0 / r["rank_gt"] if r["rank_gt"] else 0.0 for r in rows])
    n_ties = sum(1 for r in rows if r["tied"] > 1)
    print(f"\n{n} queries on {len(loaded)} maps (seed {args.seed}); {n_ties} with a tie at the top "
          f"(top-1 counts j/k of a hit there; top-3 and MRR use the library's order)\n")
    print("| ranking | top-1 | top-3 | MRR |")
    print("|---|---|---|---|")
    print(f"| map OADs (aom query) | {100 * top1:.1f} % | {100 * top3:.0f} % | {mrr:.3f} |")
    if calib is not None:
        c1 = np.mean([r["hit_c"] for r in rows])
        c3 = np.mean([r["rank_c"] is not None and r["rank_c"] <= 3 for r in rows])
        cm = np.mean([1.0 / r["rank_c"] if r["rank_c"] else 0.0 for r in rows])
        print(f"| map OADs, calibrated ({Path(args.calibration).name}) | {100 * c1:.1f} % | {100 * c3:.0f} % | "
              f"{cm:.3f} |")
        changed = sum(1 for r in rows if r["hit_c"] != r["hit"])
        print(f"(calibration changes the top-1 credit of {changed} queries: "
              f"{sum(1 for r in rows if r['hit_c'] > r['hit'])} up, {sum(1 for r in rows if r['hit_c'] < r['hit'])} down)")
    print(f"| ground-truth attributes as OAD (upper bound) | {100 * g1:.0f} % | {100 * g3:.0f} % | {gm:.3f} |")
    print(f"| class only, uniform within the class | {100 * np.mean([r['class_only'] for r in rows]):.0f} % | - | - |")
    print(f"| random ranking (chance) | {100 * np.mean([r['chance'] for r in rows]):.0f} % | - | - |")
    print("\n| subset | queries | top-1, map OAD | top-1, gt OAD |")
    print("|---|---|---|---|")
    for label, sel in (("target has others of its class in the map", lambda r: r["competitors"]),
                       ("target alone in its class", lambda r: not r["competitors"]),
                       ("query with a colour attribute", lambda r: r["colour"]),
                       ("query without colour attributes", lambda r: not r["colour"])):
        sub = [r for r in rows if sel(r)]
        if sub:
            print(f"| {label} | {len(sub)} | {100 * np.mean([r['hit'] for r in sub]):.0f} % | "
                  f"{100 * np.mean([r['hit_gt'] for r in sub]):.0f} % |")
    goal = top1 >= 0.9
    print(f"\ngoal: target first in >= 90 % of queries: {'met' if goal else 'NOT met'} ({100 * top1:.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
