"""Place categorization (appendix A, Table A.2): single images vs the attributed object map.

Synthetic buildings (aom_torch.sim.building): a training building (seed 1) and held-out test
buildings (seeds 2 and 3, pooled and each alone) with other rooms (other seeds) of the same seven
types, every room built under its type's room style (aom_torch.sim.styles: per-type material and
colour distributions; --unstyled for the earlier dataset). Every room is a short robot
tour rendered at 320x240 and run through the real pipeline (synthetic detector -> shipped
attribute model -> box segmentation -> lifting -> mapper, stairways from depth;
aom_torch.apps.places.observe_room). Each room gives

* single-image bags: one per frame, that frame's detections and their attribute probabilities;
* a map bag: the objects of the room's map, each once, with its OAD.

For each of the seven dictionaries of Table A.2 a multinomial naive Bayes (Laplace smoothing) is
trained on the training building and tested on the held-out building(s): image-wise (train on
images, test on images, as the appendix), map-wise with the images' classifier (test on maps), map-
wise with a classifier trained on the training maps, and by a per-room majority vote of the
single-image labels. Printed: the Table A.2 analogue beside the published figures, random and
class-biased baselines (expected values), a sensitivity to the map's object selection and to a
Bernoulli model, paired bootstraps over test rooms (map vs single image; the map's attribute
dictionary vs its objects-only one). The map method (NB of the training images or of the training
maps) and its attribute dictionary are chosen by leave-one-room-out cross-validation inside the
*training* building before the test buildings are scored; written: OUT/places_results.json and
OUT/places_confusion.png (OUT = docs/apps unless --out; not written with --quick).

The chosen map method is the object-attribute naive Bayes (aom_torch.apps.places.ObjectAttributeNB: one class
term per object, its attributes as soft Bernoulli evidence given class and place, weighted by w) fitted on the
training images; its w per dictionary, where its attribute probabilities are fitted (the training images'
detections or the training maps' objects, --oa-sources) and its attribute dictionary are chosen by the same
leave-one-room-out on the training building(s). The bag-of-words columns and their protocol are kept beside it.

Rooms are cached (one npz each) in --cache (default ~/.cache/aom_places), so a rerun only
evaluates. Usage:

    .venv/bin/python benchmarks/bench_places.py --workers 2     # full run (69 rooms x 40 frames, ~30 min here)
    .venv/bin/python benchmarks/bench_places.py --train-seed 1 6 --test-seed 4 5 --workers 2   # run 2 (docs/apps)
    .venv/bin/python benchmarks/bench_places.py --quick         # 1 room per type, 8 frames (smoke)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aom_torch.apps.places import (  # noqa: E402
    DICTIONARIES, TRIAL_NAMES, NaiveBayes, ObjectAttributeNB, PlaceClassifier, RoomObservations, class_biased_baseline,
    make_dictionary, random_baseline, score_predictions,
)
from aom_torch.sim.building import PLACE_TYPES, make_building  # noqa: E402

CACHE_VERSION = 2
"""2: rooms are built under their type's room style (aom_torch.sim.styles); the key says so."""
TRAIN_COUNTS = {"office": 5, "lounge": 4, "kitchen": 4, "corridor": 3, "bedroom": 4, "stairwell": 3, "diningroom": 4}
"""Training rooms per type: unequal, as the appendix's places (class-biased labelling is then not 1/P)."""
TEST_PER_TYPE = 3
MODE_NAMES = {"image": "single image", "map_img_nb": "map, NB of the images", "map": "map, NB of the maps",
              "image_vote": "image vote per room", "image_oa": "single image, object-attribute NB",
              "map_oa": "map, object-attribute NB of the images"}
OA_WEIGHTS = (0.0, 1 / 32, 1 / 16, 1 / 8, 1 / 4, 1 / 2, 1.0)
"""Attribute weights w of the object-attribute naive Bayes tried by the leave-one-room-out (0: objects only)."""
OA_BETA = 2.0
"""Shrinkage of the object-attribute NB's attribute probabilities towards the class mean (fixed, not tuned)."""


def _cache_path(cache: Path, room, args) -> Path:
    return cache / f"{room.key}_{args.frames}f_{args.width}x{args.height}_{args.segmentation}_v{CACHE_VERSION}.npz"


def _observe(job) -> str:
    room, path, args = job
    import torch

    torch.set_num_threads(1)
    from aom_torch.apps.places import observe_room
    from aom_torch.config import load_config
    from aom_torch.sim.building import room_simulator

    cfg = load_config(None)
    cfg.general.threads = 1
    sim = room_simulator(room, args.width, args.height)
    observe_room(sim, cfg, segmentation=args.segmentation, stairs=True).save(path)
    return str(path)


def collect(rooms, args) -> list[RoomObservations]:
    from tqdm import tqdm

    cache = Path(args.cache).expanduser()
    cache.mkdir(parents=True, exist_ok=True)
    jobs = [(r, _cache_path(cache, r, args), args) for r in rooms]
    todo = [j for j in jobs if not j[1].is_file()]
    if todo:
        bar = tqdm(total=len(todo), desc="rooms", unit="room")
        if args.workers > 1:
            import multiprocessing as mp

            with mp.get_context("spawn").Pool(args.workers) as pool:
                for _ in pool.imap_unordered(_observe, todo):
                    bar.update()
        else:
            for j in todo:
                _observe(j)
                bar.update()
        bar.close()
    return [RoomObservations.load(p) for _, p, _ in jobs]


def _images(obs: list[RoomObservations]):
    bags, labels, room = [], [], []
    for k, o in enumerate(obs):
        bags += o.images
        labels += [o.place] * len(o.images)
        room += [k] * len(o.images)
    return bags, labels, np.array(room)


def evaluate(train: list[RoomObservations], test: list[RoomObservations], places, min_obs: int, modeled_only: bool,
             model: str = "multinomial", oa_weights: dict | None = None, oa_beta: float = OA_BETA,
             oa_mode: str = "expected", oa_source: str = "images", oa_attr_source: dict | None = None):
    """Every dictionary, image-wise and map-wise; returns rows and the predictions.

    With ``oa_weights`` (dictionary -> attribute weight w) also the object-attribute naive Bayes
    (:class:`ObjectAttributeNB`, fitted on the training images, or on the training maps with
    ``oa_source="maps"``) on the test maps ("map_oa") and the test images ("image_oa"); ``oa_attr_source``
    (dictionary -> "images" or "maps") says where its attribute probabilities are fitted: the same bags, or the
    training maps (each object once, with its OAD)."""
    P = len(places)
    idx = {p: i for i, p in enumerate(places)}
    tr_img, tr_img_y, _ = _images(train)
    te_img, te_img_y, te_room = _images(test)
    tr_map = [o.map_bag(min_obs, modeled_only) for o in train]
    te_map = [o.map_bag(min_obs, modeled_only) for o in test]
    tr_map_y = [o.place for o in train]
    te_map_y = [o.place for o in test]
    modes = ["image", "map", "image_vote", "map_img_nb"] + (["image_oa", "map_oa"] if oa_weights else [])
    out = {m: {} for m in modes}
    preds = {m: {} for m in modes}
    for kind in DICTIONARIES:
        d = make_dictionary(kind)
        ci = PlaceClassifier(d, NaiveBayes(model)).fit(tr_img, tr_img_y, places)
        pi = ci.predict_index(te_img)
        yi = np.array([idx[v] for v in te_img_y])
        out["image"][kind] = score_predictions(yi, pi, P)
        preds["image"][kind] = (yi, pi)
        # a room from its single images: the place most of its frames vote for (ties: lower index)
        pv = np.array([np.bincount(pi[te_room == k], minlength=P).argmax() for k in range(len(test))])
        ym = np.array([idx[v] for v in te_map_y])
        out["image_vote"][kind] = score_predictions(ym, pv, P)
        preds["image_vote"][kind] = (ym, pv)
        cm = PlaceClassifier(d, NaiveBayes(model)).fit(tr_map, tr_map_y, places)
        pm = cm.predict_index(te_map)
        out["map"][kind] = score_predictions(ym, pm, P)
        preds["map"][kind] = (ym, pm)
        # the map's bag, classified by the naive Bayes of the training *images* (more training data)
        pmi = ci.predict_index(te_map)
        out["map_img_nb"][kind] = score_predictions(ym, pmi, P)
        preds["map_img_nb"][kind] = (ym, pmi)
        if oa_weights:
            oa = ObjectAttributeNB(make_dictionary(kind, mode="binary" if oa_mode == "binary" else "expected"),
                                   oa_weights[kind], beta=oa_beta)
            by_map = (oa_attr_source or {}).get(kind, "images") == "maps"
            if oa_source == "images":
                oa.fit(tr_img, tr_img_y, places, *((tr_map, tr_map_y) if by_map else ()))
            else:
                oa.fit(tr_map, tr_map_y, places)
            po = oa.predict_index(te_map)
            out["map_oa"][kind] = score_predictions(ym, po, P)
            preds["map_oa"][kind] = (ym, po)
            pio = oa.predict_index(te_img)
            out["image_oa"][kind] = score_predictions(yi, pio, P)
            preds["image_oa"][kind] = (yi, pio)
    return out, preds


def bootstrap_difference(preds, places, n_test_rooms: int, room_of_image: np.ndarray, kind: str, draws: int = 1000,
                         seed: int = 0, map_mode: str = "map_img_nb", image_mode: str = "image",
                         image_kind: str | None = None) -> tuple[float, float, float]:
    """Paired bootstrap over test rooms: share of draws where the map's average precision beats the
    single images' (each draw resamples rooms; a room brings its map and all its images), and the 5 / 95 %
    quantiles of the difference."""
    P = len(places)
    yi, pi = preds[image_mode][kind if image_kind is None else image_kind]
    ym, pm = preds[map_mode][kind]
    rng = np.random.default_rng(seed)
    rows = [np.flatnonzero(room_of_image == k) for k in range(n_test_rooms)]
    diffs = []
    for _ in range(draws):
        pick = rng.integers(0, n_test_rooms, n_test_rooms)
        img = np.concatenate([rows[k] for k in pick])
        d = score_predictions(ym[pick], pm[pick], P).avg_precision - score_predictions(yi[img], pi[img], P).avg_precision
        diffs.append(d)
    diffs = np.array(diffs)
    return float(np.mean(diffs > 0)), float(np.quantile(diffs, 0.05)), float(np.quantile(diffs, 0.95))


def bootstrap_dictionaries(preds, places, mode: str, kind_a: str, kind_b: str, draws: int = 1000,
                           seed: int = 0) -> tuple[float, float, float]:
    """Paired bootstrap over test rooms of one map method: share of draws where dictionary ``kind_a`` has the
    higher average precision than ``kind_b`` (same resampled rooms), and the 5 / 95 % quantiles of the difference."""
    return bootstrap_rooms(preds, places, (mode, kind_a), (mode, kind_b), draws, seed)


def bootstrap_rooms(preds, places, a: tuple[str, str], b: tuple[str, str], draws: int = 1000,
                    seed: int = 0) -> tuple[float, float, float]:
    """Paired bootstrap over test rooms of two room-level labellings ``(mode, kind)`` (maps or image votes):
    share of draws where ``a`` has the higher average precision, and the 5 / 95 % quantiles of the difference."""
    P = len(places)
    ya, pa = preds[a[0]][a[1]]
    yb, pb = preds[b[0]][b[1]]
    if not np.array_equal(ya, yb):
        raise ValueError("bootstrap_rooms: both labellings must be of the same rooms")
    rng = np.random.default_rng(seed)
    n = len(ya)
    diffs = []
    for _ in range(draws):
        pick = rng.integers(0, n, n)
        diffs.append(score_predictions(ya[pick], pa[pick], P).avg_precision
                     - score_predictions(yb[pick], pb[pick], P).avg_precision)
    diffs = np.array(diffs)
    return float(np.mean(diffs > 0)), float(np.quantile(diffs, 0.05)), float(np.quantile(diffs, 0.95))


def choose_protocol(cv: dict) -> tuple[str, str]:
    """The map method and its attribute dictionary, chosen on the *training* building's leave-one-room-out:
    the map protocol ("map_img_nb": NB of the training images; "map": NB of the training maps) of higher mean
    average precision over the seven dictionaries, then its attribute dictionary (any but objects-only) of
    highest average precision."""
    mean = {m: float(np.mean([cv[k][m].avg_precision for k in DICTIONARIES])) for m in ("map_img_nb", "map")}
    mode = max(mean, key=lambda m: (mean[m], m == "map_img_nb"))
    attr = [k for k in DICTIONARIES if k != "objects"]
    best = max(attr, key=lambda k: cv[k][mode].avg_precision)
    return mode, best


def leave_one_room_out(rooms: list[RoomObservations], places, min_obs: int, modeled_only: bool) -> dict:
    """Cross-validation inside one building: every room is tested by classifiers trained on the others."""
    P = len(places)
    idx = {p: i for i, p in enumerate(places)}
    out = {}
    for kind in DICTIONARIES:
        d = make_dictionary(kind)
        yi, pi, ym, pm, pmi, pv = [], [], [], [], [], []
        for k, o in enumerate(rooms):
            rest = rooms[:k] + rooms[k + 1:]
            tr_img, tr_y, _ = _images(rest)
            ci = PlaceClassifier(d).fit(tr_img, tr_y, places)
            pi += list(ci.predict_index(o.images))
            yi += [idx[o.place]] * len(o.images)
            cm = PlaceClassifier(d).fit([r.map_bag(min_obs, modeled_only) for r in rest], [r.place for r in rest], places)
            pm += list(cm.predict_index([o.map_bag(min_obs, modeled_only)]))
            pmi += list(ci.predict_index([o.map_bag(min_obs, modeled_only)]))
            pv.append(np.bincount(ci.predict_index(o.images), minlength=P).argmax())
            ym.append(idx[o.place])
        out[kind] = {"image": score_predictions(yi, pi, P), "map": score_predictions(ym, pm, P),
                     "map_img_nb": score_predictions(ym, pmi, P), "image_vote": score_predictions(ym, pv, P)}
    return out


def leave_one_room_out_oa(rooms: list[RoomObservations], places, min_obs: int, modeled_only: bool,
                          weights=OA_WEIGHTS, beta: float = OA_BETA, mode: str = "expected",
                          source: str = "images", attr_source: str = "images") -> dict:
    """Leave-one-room-out of the object-attribute naive Bayes on one building's maps, for every dictionary and
    attribute weight: ``{kind: {w: (PlaceScores, mean log posterior of the true place)}}`` (w = 0, the objects-only
    classifier, is tried for the pair dictionaries, not for the ones without objects).

    The model is fitted once per left-out room (fitting does not depend on ``w``); the map's joint
    log-likelihood is linear in ``w``, so every weight is scored from the two fits w = 0 and w = 1.
    ``attr_source="maps"``: the attribute probabilities are fitted on the other rooms' maps (each object once)
    while the prior and the class term come from ``source``."""
    P = len(places)
    idx = {p: i for i, p in enumerate(places)}
    y = np.array([idx[o.place] for o in rooms])
    out = {}
    for kind in DICTIONARIES:
        d = make_dictionary(kind, mode="binary" if mode == "binary" else "expected")
        j0, j1 = [], []
        for k, o in enumerate(rooms):
            rest = rooms[:k] + rooms[k + 1:]
            maps = [r.map_bag(min_obs, modeled_only) for r in rest], [r.place for r in rest]
            if source == "images":
                bags, labels, _ = _images(rest)
            else:
                bags, labels = maps
            m = ObjectAttributeNB(d, 1.0, beta=beta).fit(bags, labels, places, *(maps if attr_source == "maps" else ()))
            bag = [o.map_bag(min_obs, modeled_only)]
            j1.append(m.joint_log_likelihood(bag)[0])
            m.attribute_weight = 0.0
            j0.append(m.joint_log_likelihood(bag)[0])
        j0, j1 = np.array(j0), np.array(j1)
        out[kind] = {}
        # objects only has no attribute term; without objects, w = 0 would leave the prior alone (not a classifier)
        ws = (0.0,) if kind == "objects" else weights if d.uses_classes else tuple(w for w in weights if w > 0)
        for w in ws:
            j = j0 + w * (j1 - j0)
            lp = j - np.logaddexp.reduce(j, axis=1, keepdims=True)
            out[kind][float(w)] = (score_predictions(y, j.argmax(axis=1), P), float(lp[np.arange(len(y)), y].mean()))
    return out


def choose_oa(cv_oa: dict) -> tuple[dict, str]:
    """Per dictionary, the attribute weight of highest leave-one-room-out average precision (ties: higher mean
    log posterior of the true place, then the smaller weight); then the attribute dictionary (any but objects-only)
    of highest average precision at its weight (same ties). Returns ``({kind: w}, chosen kind)``; where the keys
    of ``cv_oa[kind]`` are ``(attribute source, w)`` pairs, the chosen pair."""
    def key(kind, w):
        s, ll = cv_oa[kind][w]
        if isinstance(w, tuple):  # (attribute source, w): then the smaller w, then the images (the simpler fit)
            return (round(s.avg_precision, 12), round(ll, 12), -w[1], w[0] == "images")
        return (round(s.avg_precision, 12), round(ll, 12), -w)

    weights = {kind: max(cv_oa[kind], key=lambda w: key(kind, w)) for kind in cv_oa}
    attr = [k for k in DICTIONARIES if k != "objects"]
    best = max(attr, key=lambda k: key(k, weights[k]))
    return weights, best


def baselines(train_labels, test_labels, places):
    tr = np.array([train_labels.count(p) for p in places], float)
    te = np.array([test_labels.count(p) for p in places], float)
    return {"random": random_baseline(te), "class_biased": class_biased_baseline(tr, te, "majority"),
            "class_proportional": class_biased_baseline(tr, te, "proportional")}


def _fmt(v) -> str:
    return f"{v:.4f}" if v is not None else "  -   "


def table_oa(out, weights, cv_oa, published) -> str:
    """The seven rows of Table A.2: published, single image and map with both classifiers (average precision /
    average recall / overall accuracy), the attribute weight chosen on the training building and its LORO AP."""
    lines = ["| trial | published (single images, ImageCLEF) | single image, bag of words | single image, "
             "object-attribute NB | map, bag of words (NB of the images) | **map, object-attribute NB** | w (attributes "
             "from) "
             "| LORO AP, map OA-NB |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for kind in DICTIONARIES:
        pub = published.get(TRIAL_NAMES[kind])
        cells = [" / ".join(_fmt(v) for v in pub) if pub else ""]
        for m in ("image", "image_oa", "map_img_nb", "map_oa"):
            cells.append(" / ".join(_fmt(v) for v in out[m][kind].row()))
        key = weights[kind]
        w = f"{key[1]:g} ({key[0]})" if isinstance(key, tuple) else f"{key:g}"
        cells += [w if kind != "objects" else "-", f"{cv_oa[kind][key][0].avg_precision:.3f}"]
        lines.append(f"| {TRIAL_NAMES[kind]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table(out, base_img, base_map, published) -> str:
    lines = ["| trial | published (single images, ImageCLEF) | single image | map, NB of the images "
             "| map, NB of the maps | image vote per room |",
             "| --- | --- | --- | --- | --- | --- |"]
    for kind in DICTIONARIES:
        pub = published.get(TRIAL_NAMES[kind])
        cells = [" / ".join(_fmt(v) for v in pub) if pub else ""]
        for m in ("image", "map_img_nb", "map", "image_vote"):
            cells.append(" / ".join(_fmt(v) for v in out[m][kind].row()))
        lines.append(f"| {TRIAL_NAMES[kind]} | " + " | ".join(cells) + " |")
    pub_r = f"{_fmt(published.get('random_precision'))} / - / -"
    pub_c = f"- / - / {_fmt(published.get('class_biased_accuracy'))}"
    for name, pub in (("random", pub_r), ("class_biased", pub_c), ("class_proportional", "")):
        bi, bm = base_img[name].row(), base_map[name].row()
        lines.append(f"| {name} (expected) | {pub} | " + " / ".join(_fmt(v) for v in bi) + " | "
                     + " | ".join([" / ".join(_fmt(v) for v in bm)] * 3) + " |")
    return "\n".join(lines)


def plot(preds, places, path: Path, kinds=("objects", "pairs")) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    modes = [("image", "single images"), ("map_img_nb", "maps, bag of words"), ("map_oa", "maps, object-attribute NB")]
    fig, axes = plt.subplots(len(kinds), len(modes), figsize=(14.5, 4.6 * len(kinds)))
    axes = np.atleast_2d(axes)
    P = len(places)
    for r, kind in enumerate(kinds):
        for c, (mode, title) in enumerate(modes):
            y, p = preds[mode][kind]
            cm = score_predictions(y, p, P).confusion.astype(float)
            cmn = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
            ax = axes[r, c]
            ax.imshow(cmn, vmin=0, vmax=1, cmap="Blues")
            for i in range(P):
                for j in range(P):
                    if cm[i, j]:
                        ax.text(j, i, f"{int(cm[i, j])}", ha="center", va="center", fontsize=7,
                                color="white" if cmn[i, j] > 0.5 else "black")
            ax.set_xticks(range(P), places, rotation=45, ha="right", fontsize=8)
            ax.set_yticks(range(P), places, fontsize=8)
            s = score_predictions(y, p, P)
            ax.set_title(f"{TRIAL_NAMES[kind]}\n{title}: avg P {s.avg_precision:.2f}, acc {s.accuracy:.2f}",
                         fontsize=9)
            ax.set_xlabel("predicted", fontsize=8)
            ax.set_ylabel("true", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", default=os.path.join("~", ".cache", "aom_places"), help="room cache folder")
    ap.add_argument("--train-seed", type=int, nargs="+", default=[1],
                    help="seed(s) of the training building(s); several seeds pool their rooms")
    ap.add_argument("--oa-sources", nargs="+", choices=("images", "maps"), default=["images", "maps"],
                    help="where the object-attribute NB may fit its attribute probabilities (the training images' "
                         "detections, or the training maps' objects, each once); the LORO chooses among them")
    ap.add_argument("--test-seed", type=int, nargs="+", default=[2, 3],
                    help="seed(s) of the held-out test building(s); several seeds pool their rooms")
    ap.add_argument("--frames", type=int, default=40, help="frames per room (2 fps tour)")
    ap.add_argument("--unstyled", action="store_true",
                    help="rooms without room styles (materials independent of the room type, the v1 dataset)")
    ap.add_argument("--collect-only", action="store_true", help="simulate and cache the rooms, evaluate nothing")
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--segmentation", default="box", help="segmenter of the map (box: valid depth in the box)")
    ap.add_argument("--min-observations", type=int, default=2,
                    help="map objects with fewer observations are left out (single false detections)")
    ap.add_argument("--modeled-only", action="store_true",
                    help="use only the modeled map objects (>= k observations, map.json's default export) instead "
                         "of every object with --min-observations")
    ap.add_argument("--demo-map", metavar="MAP_JSON",
                    help="also categorize this map (e.g. the map.json of `aom demo`, a lounge)")
    ap.add_argument("--workers", type=int, default=1, help="processes simulating rooms")
    ap.add_argument("--quick", action="store_true", help="1 room per type, 8 frames (smoke test)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "apps"), help="folder for places_results.json and the plot")
    args = ap.parse_args(argv)
    if args.quick:
        args.frames = 8
    places = list(PLACE_TYPES)
    train_counts = {t: 1 for t in places} if args.quick else TRAIN_COUNTS
    styled = not args.unstyled
    train_rooms = [r for seed in args.train_seed
                   for r in make_building("train", seed, counts=train_counts, num_frames=args.frames, styled=styled)]
    test_rooms = {seed: make_building("test", seed, rooms_per_type=1 if args.quick else TEST_PER_TYPE,
                                      num_frames=args.frames, styled=styled) for seed in args.test_seed}
    t0 = time.time()
    train = collect(train_rooms, args)
    test_by_seed = {seed: collect(rooms, args) for seed, rooms in test_rooms.items()}
    test = [o for seed in args.test_seed for o in test_by_seed[seed]]
    if args.collect_only:
        print(f"rooms: {len(train)} train, {len(test)} test cached in {args.cache} ({time.time() - t0:.0f} s)")
        return 0
    print(f"rooms: {len(train)} train, {len(test)} test ({time.time() - t0:.0f} s to simulate/load)")
    modeled_only = args.modeled_only
    # the map protocol and attribute dictionary are chosen on the training building only (leave-one-room-out)
    print("leave-one-room-out inside the training building: avg precision single image | map, NB of the maps | "
          "map, NB of the images | image vote")
    cv = leave_one_room_out(train, places, args.min_observations, modeled_only)
    res_cv = {}
    for kind in DICTIONARIES:
        res_cv[kind] = {m: dict(zip(("avg_precision", "avg_recall", "overall_accuracy"), cv[kind][m].row()))
                        for m in cv[kind]}
        print(f"  {TRIAL_NAMES[kind]:36s} " + " | ".join(f"{cv[kind][m].avg_precision:.3f}" for m in
                                                          ("image", "map", "map_img_nb", "image_vote")))
    mode, best_attr = choose_protocol(cv)
    print(f"chosen on the training building: map method {mode!r} ({MODE_NAMES[mode]}), "
          f"attribute dictionary {best_attr!r} ({TRIAL_NAMES[best_attr]})\n")
    # the object-attribute naive Bayes of the training images: its attribute weight w per dictionary and the attribute
    # dictionary are chosen by the same leave-one-room-out on the training building (never on the test buildings)
    cv_oa = {kind: {} for kind in DICTIONARIES}  # {kind: {(attribute source, w): (scores, mean log posterior)}}
    for src in args.oa_sources:
        for kind, row in leave_one_room_out_oa(train, places, args.min_observations, modeled_only,
                                               attr_source=src).items():
            cv_oa[kind].update({(src, w): v for w, v in row.items()})
    oa_choice, oa_best = choose_oa(cv_oa)
    oa_w = {k: v[1] for k, v in oa_choice.items()}
    oa_src = {k: v[0] for k, v in oa_choice.items()}
    res_cv_oa = {}
    for src in args.oa_sources:
        print(f"leave-one-room-out inside the training building(s), map, object-attribute NB of the images, attributes "
              f"fitted on the training {src}: avg precision (mean log posterior of the true place) for w = "
              + ", ".join(f"{w:g}" for w in OA_WEIGHTS))
        for kind in DICTIONARIES:
            row = {w: v for (s_, w), v in cv_oa[kind].items() if s_ == src}
            res_cv_oa.setdefault(kind, {})[src] = {
                f"{w:g}": {"avg_precision": sc.avg_precision, "avg_recall": sc.avg_recall,
                           "overall_accuracy": sc.accuracy, "mean_log_posterior": ll} for w, (sc, ll) in row.items()}
            print(f"  {TRIAL_NAMES[kind]:36s} " + "  ".join(f"{sc.avg_precision:.3f} ({ll:.2f})"
                                                              for sc, ll in row.values()))
    print("chosen on the training building(s): object-attribute NB, (attributes from, w) = "
          + ", ".join(f"{k} ({oa_src[k]}, {oa_w[k]:g})" for k in DICTIONARIES if k != "objects")
          + f"; attribute dictionary {oa_best!r} ({TRIAL_NAMES[oa_best]}, LORO AP "
            f"{cv_oa[oa_best][oa_choice[oa_best]][0].avg_precision:.3f} vs objects only "
            f"{cv_oa['objects'][oa_choice['objects']][0].avg_precision:.3f})\n")
    out, preds = evaluate(train, test, places, args.min_observations, modeled_only, oa_weights=oa_w,
                          oa_attr_source=oa_src)
    tr_img_y = [o.place for o in train for _ in o.images]
    te_img_y = [o.place for o in test for _ in o.images]
    base_img = baselines(tr_img_y, te_img_y, places)
    base_map = baselines([o.place for o in train], [o.place for o in test], places)
    ref = json.loads((ROOT.parent / "shared" / "reference" / "seed-tables.json").read_text()) \
        if (ROOT.parent / "shared" / "reference" / "seed-tables.json").is_file() else {}
    published = ref.get("table_a_2_place_categorization", {})
    n_img = sum(len(o.images) for o in test)
    empty = sum(len(b) == 0 for o in test for b in o.images)
    map_sizes = [len(o.map_bag(args.min_observations, modeled_only)) for o in test]
    print(f"test: {n_img} images ({empty} without detections), {len(test)} maps "
          f"(objects per map: mean {np.mean(map_sizes):.1f}, min {min(map_sizes)})")
    print(table(out, base_img, base_map, published))
    print("\nTable A.2 with the object-attribute NB (avg precision / avg recall / overall accuracy):")
    print(table_oa(out, oa_choice, cv_oa, published))
    res = {"settings": {k: v for k, v in vars(args).items() if k != "cache"},
           "places": places, "train_rooms": len(train), "test_rooms": len(test), "test_images": n_img,
           "test_images_without_detections": int(empty), "map_objects_mean": float(np.mean(map_sizes)),
           "modeled_only": modeled_only, "published": published, "loro_train_building": res_cv,
           "chosen_map_method": mode, "chosen_attribute_dictionary": best_attr,
           "loro_train_building_oa": res_cv_oa, "oa_weights": oa_w, "oa_attribute_source": oa_src,
           "oa_beta": OA_BETA,
           "oa_chosen_dictionary": oa_best}
    for m in out:
        res[m] = {kind: dict(zip(("avg_precision", "avg_recall", "overall_accuracy"), s.row()))
                  for kind, s in out[m].items()}
    res["baselines_image"] = {k: dict(zip(("avg_precision", "avg_recall", "overall_accuracy"), s.row()))
                              for k, s in base_img.items()}
    res["baselines_map"] = {k: dict(zip(("avg_precision", "avg_recall", "overall_accuracy"), s.row()))
                            for k, s in base_map.items()}
    if len(args.test_seed) > 1:  # every held-out building alone
        res["per_building"] = {}
        for seed in args.test_seed:
            o1, _ = evaluate(train, test_by_seed[seed], places, args.min_observations, modeled_only, oa_weights=oa_w,
                             oa_attr_source=oa_src)
            res["per_building"][str(seed)] = {m: {k: dict(zip(("avg_precision", "avg_recall", "overall_accuracy"),
                                                               sc.row())) for k, sc in o1[m].items()} for m in o1}
            print(f"\ntest building seed {seed} alone ({len(test_by_seed[seed])} rooms): avg precision single image "
                  f"| {MODE_NAMES[mode]} | single image, object-attribute NB | map, object-attribute NB")
            for kind in DICTIONARIES:
                print(f"  {TRIAL_NAMES[kind]:36s} {o1['image'][kind].avg_precision:.3f} | "
                      f"{o1[mode][kind].avg_precision:.3f} | {o1['image_oa'][kind].avg_precision:.3f} | "
                      f"{o1['map_oa'][kind].avg_precision:.3f}")
    # sensitivity (not used to choose the defaults above): which map objects, Bernoulli model
    variants = {"map_modeled_only (>= k observations)": (args.min_observations, True, "multinomial"),
                "map_all_objects (>= 1 observation)": (1, False, "multinomial"),
                "bernoulli": (args.min_observations, modeled_only, "bernoulli")}
    res["variants"] = {}
    print("\nsensitivity: avg precision, objects-only / all pairs (single image | map, NB of images | map, NB of maps "
          "| image vote)")
    for name, (mo, mod, model) in variants.items():
        o2, _ = evaluate(train, test, places, mo, mod, model)
        res["variants"][name] = {m: {k: dict(zip(("avg_precision", "avg_recall", "overall_accuracy"), s.row()))
                                     for k, s in o2[m].items()} for m in o2}
        print(f"  {name:40s} " + " | ".join(f"{o2[m]['objects'].avg_precision:.3f} / {o2[m]['pairs'].avg_precision:.3f}"
                                             for m in ("image", "map_img_nb", "map", "image_vote")))
    # sensitivity of the object-attribute NB (not used to choose): each variant makes its own leave-one-room-out choice
    oa_variants = {"oa_beta_10": dict(beta=10.0), "oa_binary_evidence": dict(mode="binary"),
                   "oa_fitted_on_training_maps": dict(source="maps"),
                   "oa_map_modeled_only (>= k observations)": dict(modeled_only=True)}
    res["variants_oa"] = {}
    print("\nsensitivity of the object-attribute NB (each variant chooses w and the dictionary by its own LORO): "
          "chosen dictionary, w, LORO AP | test AP map OA-NB chosen / objects only / single image OA-NB chosen")
    for name, kw in oa_variants.items():
        mod = kw.get("modeled_only", modeled_only)
        beta, md, src = kw.get("beta", OA_BETA), kw.get("mode", "expected"), kw.get("source", "images")
        cv2 = leave_one_room_out_oa(train, places, args.min_observations, mod, beta=beta, mode=md, source=src)
        w2, b2 = choose_oa(cv2)
        o3, _ = evaluate(train, test, places, args.min_observations, mod, oa_weights=w2, oa_beta=beta, oa_mode=md,
                         oa_source=src)
        res["variants_oa"][name] = {"dictionary": b2, "w": w2[b2], "loro_ap": cv2[b2][w2[b2]][0].avg_precision,
                                    "loro_ap_objects": cv2["objects"][0.0][0].avg_precision,
                                    "map_oa_ap": o3["map_oa"][b2].avg_precision,
                                    "map_oa_objects_ap": o3["map_oa"]["objects"].avg_precision,
                                    "image_oa_ap": o3["image_oa"][b2].avg_precision}
        v = res["variants_oa"][name]
        print(f"  {name:40s} {b2:13s} w {w2[b2]:<6g} LORO {v['loro_ap']:.3f} (objects {v['loro_ap_objects']:.3f}) | "
              f"{v['map_oa_ap']:.3f} / {v['map_oa_objects_ap']:.3f} / {v['image_oa_ap']:.3f}")
    print(f"\npaired bootstrap over the test rooms (1000 draws): P({MODE_NAMES[mode]} avg precision > single image), "
          "90% interval of the difference")
    _, _, room_of_image = _images(test)
    res["bootstrap_map_minus_image"] = {}
    for kind in DICTIONARIES:
        share, lo, hi = bootstrap_difference(preds, places, len(test), room_of_image, kind, map_mode=mode)
        res["bootstrap_map_minus_image"][kind] = {"p_map_better": share, "q05": lo, "q95": hi}
        print(f"  {TRIAL_NAMES[kind]:36s} {share:.2f}  [{lo:+.3f}, {hi:+.3f}]")
    share, lo, hi = bootstrap_dictionaries(preds, places, mode, best_attr, "objects")
    res["bootstrap_map_attr_minus_objects"] = {"dictionary": best_attr, "p_attr_better": share, "q05": lo, "q95": hi}
    print(f"paired bootstrap, {MODE_NAMES[mode]}: {TRIAL_NAMES[best_attr]} minus objects only: P(better) {share:.2f} "
          f"[{lo:+.3f}, {hi:+.3f}]")
    res["bootstrap_map_dictionary_minus_objects"] = {}
    print(f"every attribute dictionary minus objects only, {MODE_NAMES[mode]} (for transparency; only the one "
          f"chosen above counts for the goal):")
    for kind in DICTIONARIES:
        if kind == "objects":
            continue
        share, lo, hi = bootstrap_dictionaries(preds, places, mode, kind, "objects")
        res["bootstrap_map_dictionary_minus_objects"][kind] = {"p_attr_better": share, "q05": lo, "q95": hi}
        print(f"  {TRIAL_NAMES[kind]:36s} {share:.2f}  [{lo:+.3f}, {hi:+.3f}]")
    m_attr = out[mode][best_attr].avg_precision
    m_obj = out[mode]["objects"].avg_precision
    i_attr = out["image"][best_attr].avg_precision
    i_best = max(out["image"][k].avg_precision for k in DICTIONARIES)
    holds = bool(m_attr > i_attr and m_attr > m_obj)
    res["goal"] = {"map_attr_ap": m_attr, "image_attr_ap": i_attr, "map_objects_ap": m_obj,
                   "image_best_ap": i_best, "holds": holds}
    print(f"\nprevious protocol, bag of words ({MODE_NAMES[mode]}, {TRIAL_NAMES[best_attr]}): avg precision "
          f"{m_attr:.3f} vs single image {i_attr:.3f} (best single-image dictionary {i_best:.3f}) and map objects-only "
          f"{m_obj:.3f}: {'holds' if holds else 'does not hold'}")
    res["goal_bag_of_words"] = res.pop("goal")
    # the object-attribute NB (chosen method): bootstraps and the goal
    k = oa_best
    res["bootstrap_oa"] = {}
    print(f"\npaired bootstrap over the test rooms (1000 draws), map, object-attribute NB: P(a > b), 90% interval of "
          f"the difference a - b (a: map, OA-NB with the dictionary of the row)")
    print("  trial | - single image (bag of words) | - single image (OA-NB) | - map objects only | - map bag of words")
    for kind in DICTIONARIES:
        r = {"minus_image": bootstrap_difference(preds, places, len(test), room_of_image, kind, map_mode="map_oa"),
             "minus_image_oa": bootstrap_difference(preds, places, len(test), room_of_image, kind, map_mode="map_oa",
                                                    image_mode="image_oa"),
             "minus_map_objects": bootstrap_rooms(preds, places, ("map_oa", kind), ("map_oa", "objects")),
             "minus_map_bag_of_words": bootstrap_rooms(preds, places, ("map_oa", kind), ("map_img_nb", kind))}
        res["bootstrap_oa"][kind] = {n: {"p_better": v[0], "q05": v[1], "q95": v[2]} for n, v in r.items()}
        print(f"  {TRIAL_NAMES[kind]:36s} " + " | ".join(f"{v[0]:.2f} [{v[1]:+.3f}, {v[2]:+.3f}]" for v in r.values()))
    # the best single-image labelling of any dictionary and classifier, and the image vote
    i_any = max((out[m][kk].avg_precision, m, kk) for m in ("image", "image_oa") for kk in DICTIONARIES)
    r_any = bootstrap_difference(preds, places, len(test), room_of_image, k, map_mode="map_oa", image_mode=i_any[1],
                                 image_kind=i_any[2])
    res["bootstrap_oa_minus_best_image"] = {"image_mode": i_any[1], "image_dictionary": i_any[2], "p_better": r_any[0],
                                            "q05": r_any[1], "q95": r_any[2]}
    mo_attr, mo_obj = out["map_oa"][k].avg_precision, out["map_oa"]["objects"].avg_precision
    i_attr_k, io_attr = out["image"][k].avg_precision, out["image_oa"][k].avg_precision
    holds_oa = bool(mo_attr > i_attr_k and mo_attr > io_attr and mo_attr > mo_obj)
    res["goal"] = {"method": "map, object-attribute NB of the training images", "dictionary": k, "w": oa_w[k],
                   "attribute_source": oa_src[k],
                   "map_attr_ap": mo_attr, "image_attr_ap": i_attr_k, "image_oa_attr_ap": io_attr,
                   "map_objects_ap": mo_obj, "image_best_ap": i_any[0], "image_best": [i_any[1], i_any[2]],
                   "holds": holds_oa}
    print(f"\nGOAL (map, object-attribute NB, {TRIAL_NAMES[k]}, w = {oa_w[k]:g}, attributes fitted on the training "
          f"{oa_src[k]}): avg precision {mo_attr:.3f} vs "
          f"single image {i_attr_k:.3f} (bag of words) / {io_attr:.3f} (OA-NB), best single image of any dictionary "
          f"{i_any[0]:.3f} ({MODE_NAMES[i_any[1]]}, {TRIAL_NAMES[i_any[2]]}; bootstrap {r_any[0]:.2f} "
          f"[{r_any[1]:+.3f}, {r_any[2]:+.3f}]) and map objects-only {mo_obj:.3f}: "
          f"{'HOLDS' if holds_oa else 'DOES NOT HOLD'}")
    if args.demo_map:
        from aom_torch.apps.places import bag_from_map

        bag = bag_from_map(args.demo_map, train[0].attributes)
        tr_img, tr_y, _ = _images(train)
        res["demo_map"] = {"path": str(args.demo_map), "objects": list(bag.classes)}
        print(f"\n{args.demo_map}: {len(bag)} modeled objects {sorted(set(bag.classes))}")
        for kind in DICTIONARIES:
            d = make_dictionary(kind)
            a = PlaceClassifier(d).fit(tr_img, tr_y, places).predict([bag])[0]
            b = PlaceClassifier(d).fit([o.map_bag(args.min_observations, modeled_only) for o in train],
                                       [o.place for o in train], places).predict([bag])[0]
            c = ObjectAttributeNB(make_dictionary(kind, mode="expected"), oa_w[kind]).fit(
                tr_img, tr_y, places, *(([o.map_bag(args.min_observations, modeled_only) for o in train],
                                         [o.place for o in train]) if oa_src[kind] == "maps" else ()))
            c = c.predict([bag])[0]
            res["demo_map"][kind] = {"map_img_nb": a, "map": b, "map_oa": c}
            print(f"  {TRIAL_NAMES[kind]:36s} NB of the images: {a:10s} NB of the maps: {b:10s} "
                  f"object-attribute NB: {c}")
    outdir = Path(args.out)
    if not args.quick:
        outdir.mkdir(parents=True, exist_ok=True)
        (outdir / "places_results.json").write_text(json.dumps(res, indent=1))
        plot(preds, places, outdir / "places_confusion.png", kinds=tuple(dict.fromkeys(("objects", oa_best))))
        print(f"wrote {outdir / 'places_results.json'} and {outdir / 'places_confusion.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
