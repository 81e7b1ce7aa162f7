"""Place categorization (appendix A): dictionaries, naive Bayes, scores, buildings, one tiny room.

References: scikit-learn's MultinomialNB / BernoulliNB and its metrics; counts derived by hand;
a slow loop version of the word counting; the simulator's own detections for the pipeline run.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from aom_torch.apps.places import (
    DICTIONARIES, TRIAL_NAMES, Dictionary, NaiveBayes, PlaceBag, PlaceClassifier, RoomObservations, bag_from_map,
    class_biased_baseline, confusion_matrix, make_dictionary, random_baseline, score_predictions,
)
from aom_torch.config import ATTRIBUTES_TABLE_1_1, COLOUR_ATTRIBUTES
from aom_torch.core.classes import CLASSES
from aom_torch.core.errors import InputError, ModelFileError
from aom_torch.sim.building import PLACE_TYPES, make_building, room_scene
from aom_torch.sim.rooms import ROOM_TYPES

sk_nb = pytest.importorskip("sklearn.naive_bayes")
sk_metrics = pytest.importorskip("sklearn.metrics")

ATTRS = tuple(ATTRIBUTES_TABLE_1_1) + tuple(COLOUR_ATTRIBUTES)


def random_bag(rng: np.random.Generator, n: int, classes=CLASSES, attrs=ATTRS) -> PlaceBag:
    cls = tuple(classes[i] for i in rng.integers(0, len(classes), n))
    return PlaceBag(cls, rng.random((n, len(attrs))), attrs)


def slow_counts(d: Dictionary, bag: PlaceBag) -> np.ndarray:
    """Word counts by looping over the objects and the words (obviously correct)."""
    out = np.zeros(len(d.words))
    for w, word in enumerate(d.words):
        for c, row in zip(bag.classes, bag.probs):
            if d.kind == "objects":
                out[w] += c == word
                continue
            cls, _, att = word.rpartition(":")
            if cls and cls != c:
                continue
            v = row[bag.attributes.index(att)]
            v = 0.0 if np.isnan(v) else v
            out[w] += (v >= d.threshold) if d.mode == "binary" else v
    return out


# ---------------------------------------------------------------------------------------------- dictionaries


def test_the_seven_dictionaries_have_the_sizes_of_our_classes_and_attributes():
    sizes = {k: len(make_dictionary(k)) for k in DICTIONARIES}
    C, R, K = len(CLASSES), len(ATTRIBUTES_TABLE_1_1), len(COLOUR_ATTRIBUTES)
    assert (C, R, K) == (6, 20, 10)
    assert sizes == {"objects": C, "attributes": R + K, "regular": R, "colour": K, "pairs": C * (R + K),
                     "regular_pairs": C * R, "colour_pairs": C * K}
    assert list(TRIAL_NAMES) == list(DICTIONARIES)


def test_trial_names_are_the_rows_of_the_published_table():
    from pathlib import Path

    refs = [Path(__file__).resolve().parents[3] / "shared" / "reference" / "seed-tables.json",
            Path("/work/shared/reference/seed-tables.json")]
    ref = next((r for r in refs if r.is_file()), None)
    if ref is None:
        pytest.skip("seed-tables.json not available (../shared/reference next to the checkout)")
    table = json.loads(ref.read_text())["table_a_2_place_categorization"]
    assert all(TRIAL_NAMES[k] in table for k in DICTIONARIES)


@pytest.mark.parametrize("mode", ["binary", "expected"])
@pytest.mark.parametrize("kind", DICTIONARIES)
def test_word_counts_equal_a_slow_loop_over_objects_and_words(kind, mode):
    rng = np.random.default_rng(3)
    d = make_dictionary(kind, mode=mode)
    for n in (0, 1, 2, 7):
        bag = random_bag(rng, n)
        if n:
            bag.probs[0, 3] = np.nan
        np.testing.assert_allclose(d.counts(bag), slow_counts(d, bag))


def test_hand_counted_bag_over_pairs_and_pooled_attributes():
    bag = PlaceBag(("chair", "chair", "sofa"), np.array([[0.9, 0.5], [0.49, 0.6], [0.1, 0.8]]), ("wood", "red"))
    pairs = make_dictionary("pairs", classes=("chair", "sofa"), regular=("wood",), colour=("red",))
    assert pairs.words == ("chair:wood", "chair:red", "sofa:wood", "sofa:red")
    # 0.5 is present (>= threshold), 0.49 is not
    assert pairs.counts(bag).tolist() == [1.0, 2.0, 0.0, 1.0]
    pooled = make_dictionary("attributes", classes=("chair", "sofa"), regular=("wood",), colour=("red",))
    assert pooled.counts(bag).tolist() == [1.0, 3.0]
    colour = make_dictionary("colour", classes=("chair", "sofa"), regular=("wood",), colour=("red",))
    assert colour.counts(bag).tolist() == [3.0]
    expected = make_dictionary("regular", classes=("chair", "sofa"), regular=("wood",), colour=("red",), mode="expected")
    np.testing.assert_allclose(expected.counts(bag), [0.9 + 0.49 + 0.1])
    objects = make_dictionary("objects", classes=("chair", "sofa"))
    assert objects.counts(bag).tolist() == [2.0, 1.0]


def test_a_stairway_without_attributes_gives_its_class_word_only():
    bag = PlaceBag(("stairway",), np.full((1, len(ATTRS)), np.nan), ATTRS)
    assert make_dictionary("attributes").counts(bag).sum() == 0
    assert make_dictionary("pairs").counts(bag).sum() == 0
    obj = make_dictionary("objects")
    assert obj.counts(bag)[obj.words.index("stairway")] == 1


def test_bad_bags_and_dictionaries_raise_input_error():
    with pytest.raises(InputError, match="probs"):
        PlaceBag(("chair",), np.zeros((2, 3)), ("a", "b", "c"))
    with pytest.raises(InputError, match=r"\[0, 1\]"):
        PlaceBag(("chair",), np.array([[1.5]]), ("a",))
    with pytest.raises(InputError, match="dictionary kind"):
        make_dictionary("nouns")
    with pytest.raises(InputError, match="threshold"):
        make_dictionary("colour", threshold=0.0)
    with pytest.raises(InputError, match="'lamp'"):
        make_dictionary("objects").counts(PlaceBag(("lamp",), np.zeros((1, len(ATTRS))), ATTRS))
    with pytest.raises(InputError, match="lacks attribute"):
        make_dictionary("colour").counts(PlaceBag(("chair",), np.zeros((1, 1)), ("wood",)))


# ---------------------------------------------------------------------------------------------- naive Bayes


@pytest.mark.parametrize("seed", range(6))
def test_multinomial_naive_bayes_agrees_with_scikit_learn(seed):
    rng = np.random.default_rng(seed)
    M, V, P = int(rng.integers(5, 40)), int(rng.integers(1, 30)), int(rng.integers(2, 6))
    X = rng.poisson(rng.uniform(0.2, 3.0, (1, V)), (M, V)).astype(float)
    y = np.concatenate([np.arange(P), rng.integers(0, P, M - P)])
    alpha = float(rng.choice([1.0, 0.5, 2.0]))
    ours = NaiveBayes("multinomial", alpha).fit(X, y, P)
    ref = sk_nb.MultinomialNB(alpha=alpha).fit(X, y)
    np.testing.assert_allclose(ours.feature_log_prob, ref.feature_log_prob_, rtol=1e-12)
    np.testing.assert_allclose(ours.class_log_prior, ref.class_log_prior_, rtol=1e-12)
    Xt = rng.poisson(1.0, (9, V)).astype(float)
    np.testing.assert_allclose(ours.predict_log_proba(Xt), ref.predict_log_proba(Xt), rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(ours.predict(Xt), ref.predict(Xt))


@pytest.mark.parametrize("seed", range(6))
def test_bernoulli_naive_bayes_agrees_with_scikit_learn(seed):
    rng = np.random.default_rng(100 + seed)
    M, V, P = int(rng.integers(5, 40)), int(rng.integers(1, 30)), int(rng.integers(2, 6))
    X = rng.poisson(0.7, (M, V)).astype(float)
    y = np.concatenate([np.arange(P), rng.integers(0, P, M - P)])
    ours = NaiveBayes("bernoulli", 1.0).fit(X, y, P)
    ref = sk_nb.BernoulliNB(alpha=1.0, binarize=0.0).fit(X, y)
    np.testing.assert_allclose(ours.feature_log_prob, ref.feature_log_prob_, rtol=1e-12)
    Xt = rng.poisson(0.7, (9, V)).astype(float)
    np.testing.assert_allclose(ours.predict_log_proba(Xt), ref.predict_log_proba(Xt), rtol=1e-9, atol=1e-9)


def test_laplace_smoothing_by_hand():
    # office: one bag {chair: 2}; lounge: one bag {sofa: 1}; V = 2 words, alpha = 1
    nb = NaiveBayes().fit(np.array([[2.0, 0.0], [0.0, 1.0]]), np.array([0, 1]))
    np.testing.assert_allclose(np.exp(nb.feature_log_prob), [[3 / 4, 1 / 4], [1 / 3, 2 / 3]])
    np.testing.assert_allclose(np.exp(nb.class_log_prior), [0.5, 0.5])
    # an empty bag is labelled by the prior alone; a place never seen in training is never chosen
    nb = NaiveBayes().fit(np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), np.array([0, 0, 1]), n_classes=3)
    assert nb.predict(np.zeros((1, 2))).tolist() == [0]
    assert np.isneginf(nb.class_log_prior[2]) and 2 not in nb.predict(np.eye(2) * 5).tolist()


def test_naive_bayes_refuses_bad_input():
    with pytest.raises(InputError, match="alpha"):
        NaiveBayes(alpha=0.0)
    with pytest.raises(InputError, match="model"):
        NaiveBayes("gaussian")
    with pytest.raises(InputError, match="not fitted"):
        NaiveBayes().predict(np.zeros((1, 2)))
    with pytest.raises(InputError, match="non-negative"):
        NaiveBayes().fit(np.array([[-1.0]]), np.array([0]))
    with pytest.raises(InputError, match="labels"):
        NaiveBayes().fit(np.ones((2, 2)), np.array([0, 3]), n_classes=2)
    nb = NaiveBayes().fit(np.ones((2, 2)), np.array([0, 1]))
    with pytest.raises(InputError, match="expected 2 words"):
        nb.predict(np.ones((1, 3)))


def test_classifier_learns_places_from_hand_made_word_bags():
    # offices: plastic chairs and monitors; lounges: cloth sofas; kitchens: glass bottles and wooden tables
    attrs = ("plastic", "cloth", "glass", "wood")
    recipes = {"office": [("chair", 0), ("tvmonitor", 0)], "lounge": [("sofa", 1), ("sofa", 1)],
               "kitchen": [("bottle", 2), ("diningtable", 3)]}
    rng = np.random.default_rng(0)

    def bag(place):
        objs = recipes[place]
        probs = np.where(np.eye(4)[[a for _, a in objs]] > 0, rng.uniform(0.6, 1, (len(objs), 4)),
                         rng.uniform(0, 0.4, (len(objs), 4)))
        return PlaceBag(tuple(c for c, _ in objs), probs, attrs)

    train = [(bag(p), p) for p in recipes for _ in range(3)]
    test = [(bag(p), p) for p in recipes for _ in range(4)]
    for kind in ("objects", "regular", "regular_pairs"):
        d = make_dictionary(kind, classes=("bottle", "chair", "sofa", "diningtable", "tvmonitor"), regular=attrs,
                            colour=())
        clf = PlaceClassifier(d).fit([b for b, _ in train], [p for _, p in train])
        assert clf.places == ("kitchen", "lounge", "office")
        assert clf.predict([b for b, _ in test]) == [p for _, p in test]


def test_classifier_round_trips_through_npz_and_yaml(tmp_path):
    rng = np.random.default_rng(5)
    bags = [random_bag(rng, int(rng.integers(0, 5))) for _ in range(20)]
    labels = [PLACE_TYPES[i % 4] for i in range(20)]
    clf = PlaceClassifier(make_dictionary("colour_pairs"), NaiveBayes("bernoulli", 0.5)).fit(bags, labels)
    npz, yml = clf.save(tmp_path / "places")
    assert npz.name == "places.npz" and yml.name == "places.yaml"
    with np.load(npz, allow_pickle=False) as z:
        assert set(z.files) >= {"class_count", "feature_count"}
    back = PlaceClassifier.load(tmp_path / "places.yaml")
    assert back.places == clf.places and back.dictionary == clf.dictionary and back.nb.model == "bernoulli"
    test = [random_bag(rng, 3) for _ in range(10)]
    assert back.predict(test) == clf.predict(test)


def test_loading_a_bad_classifier_names_the_file(tmp_path):
    clf = PlaceClassifier(make_dictionary("objects")).fit([PlaceBag(("chair",), np.zeros((1, 30)), ATTRS)], ["office"])
    clf.save(tmp_path / "c")
    (tmp_path / "c.yaml").write_text("format: something_else\n")
    with pytest.raises(ModelFileError, match="c.yaml"):
        PlaceClassifier.load(tmp_path / "c")
    with pytest.raises(ModelFileError, match="missing"):
        PlaceClassifier.load(tmp_path / "nothing")
    clf.save(tmp_path / "d")
    np.savez(tmp_path / "d.npz", class_count=np.ones(2), feature_count=np.ones((2, 6)))
    with pytest.raises(ModelFileError, match="shapes"):
        PlaceClassifier.load(tmp_path / "d")


# ---------------------------------------------------------------------------------------------- scores


@pytest.mark.parametrize("seed", range(4))
def test_scores_agree_with_scikit_learn_metrics(seed):
    rng = np.random.default_rng(seed)
    P = 7
    y = rng.integers(0, P, 60)
    p = np.where(rng.random(60) < 0.5, y, rng.integers(0, 4, 60))  # places 4..6 rarely predicted
    s = score_predictions(y, p, P)
    labels = list(range(P))
    prec, rec, _, _ = sk_metrics.precision_recall_fscore_support(y, p, labels=labels, zero_division=0)
    np.testing.assert_allclose(s.precision, prec)
    np.testing.assert_allclose(s.recall, rec)
    assert s.accuracy == pytest.approx(sk_metrics.accuracy_score(y, p))
    np.testing.assert_array_equal(s.confusion, sk_metrics.confusion_matrix(y, p, labels=labels))
    assert s.avg_precision == pytest.approx(prec.mean())


def test_random_and_class_biased_baselines_match_simulated_labelling():
    rng = np.random.default_rng(0)
    train = np.array([50, 20, 10, 20])
    test = np.array([30, 30, 20, 20])
    y = np.repeat(np.arange(4), test * 200)
    sims = {"random": rng.integers(0, 4, y.size), "proportional": rng.choice(4, y.size, p=train / train.sum()),
            "majority": np.zeros(y.size, int)}
    expect = {"random": random_baseline(test), "proportional": class_biased_baseline(train, test, "proportional"),
              "majority": class_biased_baseline(train, test, "majority")}
    for k, pred in sims.items():
        got = score_predictions(y, pred, 4)
        np.testing.assert_allclose(got.row(), expect[k].row(), atol=0.01, err_msg=k)
    assert random_baseline(np.ones(9)).avg_precision == pytest.approx(1 / 9)  # the appendix's 0.1111
    assert expect["majority"].accuracy == pytest.approx(0.3)
    with pytest.raises(InputError, match="test_counts"):
        random_baseline([0, 0])
    with pytest.raises(InputError, match="rule"):
        class_biased_baseline(train, test, "always")
    with pytest.raises(InputError, match=r"\[0, 3\)"):
        confusion_matrix([0, 3], [0, 1], 3)


# ---------------------------------------------------------------------------------------------- map bags


def test_bag_from_map_json_uses_the_exported_objects(tmp_path):
    doc = {"frame": "world", "objects": [
        {"id": 0, "class": "chair", "observations": 12, "attributes": {"wood": 0.8, "red": 0.2}},
        {"id": 1, "class": "stairway", "observations": 30, "parameters": {"num_steps": 5}},
        {"id": 2, "class": "bottle", "observations": 1, "modeled": False, "attributes": {"wood": 0.1, "red": 0.9}}]}
    (tmp_path / "map.json").write_text(json.dumps(doc))
    bag = bag_from_map(tmp_path, attributes=("wood", "red"))
    assert bag.classes == ("chair", "stairway")
    np.testing.assert_allclose(bag.probs[0], [0.8, 0.2])
    assert np.isnan(bag.probs[1]).all()
    assert bag_from_map(tmp_path / "map.json", ("wood", "red"), all_objects=True).classes[-1] == "bottle"
    with pytest.raises(InputError, match="no map.json"):
        bag_from_map(tmp_path / "missing")
    (tmp_path / "map.json").write_text("{not json")
    with pytest.raises(InputError, match="map.json"):
        bag_from_map(tmp_path)


def test_room_observations_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    images = [random_bag(rng, n) for n in (0, 2, 1)]
    obs = RoomObservations("kitchen", images, ("bottle", "stairway"), np.vstack([rng.random(30), np.full(30, np.nan)]),
                           np.array([5, 12]), np.array([False, True]), ATTRS)
    back = RoomObservations.load(obs.save(tmp_path / "r.npz"))
    assert back.place == "kitchen" and [b.classes for b in back.images] == [b.classes for b in images]
    np.testing.assert_allclose(back.images[1].probs, images[1].probs)
    assert back.map_bag(0, modeled_only=True).classes == ("stairway",)
    assert back.map_bag(6, modeled_only=False).classes == ("stairway",)
    assert back.map_bag(0, modeled_only=False).classes == ("bottle", "stairway")
    with pytest.raises(InputError, match="r2.npz"):
        RoomObservations.load(tmp_path / "r2.npz")


# ---------------------------------------------------------------------------------------------- buildings


def test_buildings_are_deterministic_and_held_out_buildings_share_no_room():
    a = make_building("train", seed=1, rooms_per_type=3)
    assert a == make_building("train", seed=1, rooms_per_type=3)
    b = make_building("test", seed=2, rooms_per_type=3)
    assert [r.room_type for r in a] == [t for t in PLACE_TYPES for _ in range(3)]
    assert set(PLACE_TYPES) <= set(ROOM_TYPES)
    assert not {r.seed for r in a} & {r.seed for r in b}
    assert len({r.key for r in a + b}) == len(a) + len(b)
    assert all(r.spec.required == {} and r.spec.room_type == r.room_type for r in a)
    c = make_building("x", counts={"office": 2, "kitchen": 0}, room_types=("office", "kitchen", "lounge"))
    assert [r.room_type for r in c] == ["office", "office"] + ["lounge"] * 4
    assert room_scene("corridor").trajectory.style == "line"


def test_bad_building_arguments_raise_input_error():
    with pytest.raises(InputError, match="room_types"):
        make_building(room_types=("attic",))
    with pytest.raises(InputError, match="counts"):
        make_building(room_types=("office",), counts={"lounge": 1})
    with pytest.raises(InputError, match="num_frames"):
        room_scene("office", num_frames=0)


# ---------------------------------------------------------------------------------------------- one tiny room


def test_one_tiny_room_through_the_pipeline_keeps_every_detection_and_builds_a_map():
    import torch

    from aom_torch.apps.places import observe_room
    from aom_torch.config import load_config
    from aom_torch.sim.building import room_simulator

    torch.set_num_threads(1)
    room = make_building("unit", seed=0, rooms_per_type=1, room_types=("kitchen",), num_frames=4)[0]  # builds fast
    sim = room_simulator(room, 160, 120)
    cfg = load_config(None)
    cfg.general.threads = 1
    obs = observe_room(sim, cfg, segmentation="box", stairs=False)
    assert obs.place == "kitchen" and len(obs.images) == 4
    truth = [[d["class"] for d in sim.frame(i).detections] for i in range(4)]
    assert [list(b.classes) for b in obs.images] == truth  # the simulator's detections, every one
    assert sum(map(len, truth)) > 0
    for b in obs.images:
        assert np.all((b.probs >= 0) & (b.probs <= 1))
    assert set(obs.map_classes) <= {c for t in truth for c in t}
    assert 0 < obs.map_observations.sum() <= sum(map(len, truth))
    # a map object's OAD is the mean of the probabilities of its observations: within their range
    allp = np.vstack([b.probs for b in obs.images if len(b)])
    assert np.all(obs.map_probs >= allp.min(axis=0) - 1e-9) and np.all(obs.map_probs <= allp.max(axis=0) + 1e-9)
