"""Place categorization (appendix A): dictionaries, naive Bayes, scores, buildings, one tiny room.

References: scikit-learn's MultinomialNB / BernoulliNB and its metrics; counts derived by hand;
a slow loop version of the word counting; the simulator's own detections for the pipeline run.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from aom_torch.apps.places import (
    DICTIONARIES, TRIAL_NAMES, Dictionary, NaiveBayes, ObjectAttributeNB, PlaceBag, PlaceClassifier, PlaceScores,
    RoomObservations, bag_from_map,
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


# --------------------------------------------------------------------------------------------- objects, then attributes


def slow_oa_scores(m: ObjectAttributeNB, bag: PlaceBag) -> np.ndarray:
    """The object-attribute naive Bayes score of one bag by loops over places, objects and attributes."""
    d = m.dictionary
    P = len(m.places)
    out = np.zeros(P)
    for c in range(P):
        # refit the counts of place c by hand from the training bags kept on the model by the test
        out[c] = np.log(m._train_counts[c] / sum(m._train_counts)) if m.fit_prior else -np.log(P)
        for cls, row in zip(bag.classes, bag.probs):
            if d.uses_classes:
                num = m._obj[c].get(cls, 0) + m.alpha
                out[c] += np.log(num / (sum(m._obj[c].values()) + m.alpha * len(d.classes)))
            if not d.attributes or np.isnan(row).any():
                continue
            g = cls if d.kind.endswith("pairs") else None
            for a in d.attributes:
                p = row[bag.attributes.index(a)]
                if d.mode == "binary":
                    p = float(p >= d.threshold)
                s_all = sum(v for (c2, g2, a2), v in m._s.items() if g2 == g and a2 == a)
                n_all = sum(v for (c2, g2), v in m._n.items() if g2 == g)
                mu = (s_all + 1) / (n_all + 2)
                th = (m._s.get((c, g, a), 0.0) + m.beta * mu) / (m._n.get((c, g), 0) + m.beta)
                out[c] += m.attribute_weight * (p * np.log(th) + (1 - p) * np.log(1 - th))
    return out


def hand_fit(m: ObjectAttributeNB, bags, labels):
    """Counts of the training bags by loops (stored on the model for slow_oa_scores)."""
    d = m.dictionary
    m._train_counts = [labels.count(p) for p in m.places]
    m._obj = [dict() for _ in m.places]
    m._s, m._n = {}, {}
    for bag, lab in zip(bags, labels):
        c = m.places.index(lab)
        for cls, row in zip(bag.classes, bag.probs):
            m._obj[c][cls] = m._obj[c].get(cls, 0) + 1
            if np.isnan(row).any():
                continue
            g = cls if d.kind.endswith("pairs") else None
            m._n[(c, g)] = m._n.get((c, g), 0) + 1
            for a in d.attributes:
                p = row[bag.attributes.index(a)]
                p = float(p >= d.threshold) if d.mode == "binary" else p
                m._s[(c, g, a)] = m._s.get((c, g, a), 0.0) + p


@pytest.mark.parametrize("mode", ["expected", "binary"])
@pytest.mark.parametrize("kind", DICTIONARIES)
def test_object_attribute_nb_equals_a_loop_over_places_objects_and_attributes(kind, mode):
    rng = np.random.default_rng(11)
    classes, attrs = ("chair", "sofa", "stairway"), ("wood", "metal", "red")
    d = make_dictionary(kind, classes=classes, regular=attrs[:2], colour=attrs[2:], mode=mode)
    places = ("a", "b", "c")
    bags = [random_bag(rng, int(rng.integers(0, 4)), classes, attrs) for _ in range(12)]
    for b in bags:  # stairways have no OAD
        b.probs[[c == "stairway" for c in b.classes]] = np.nan
    labels = [places[i % 3] for i in range(12)]
    m = ObjectAttributeNB(d, attribute_weight=0.4, alpha=0.7, beta=3.0).fit(bags, labels, places)
    hand_fit(m, bags, labels)
    tests = [random_bag(rng, n, classes, attrs) for n in (0, 1, 3, 5)]
    tests[2].probs[0] = np.nan
    got = m.joint_log_likelihood(tests)
    np.testing.assert_allclose(got, np.stack([slow_oa_scores(m, b) for b in tests]), rtol=1e-10, atol=1e-10)
    lp = m.predict_log_proba(tests)
    np.testing.assert_allclose(np.exp(lp).sum(axis=1), 1.0)
    assert m.predict(tests) == [places[i] for i in got.argmax(axis=1)]


def test_object_attribute_nb_without_attribute_weight_is_the_objects_only_classifier():
    rng = np.random.default_rng(5)
    bags = [random_bag(rng, int(rng.integers(0, 5))) for _ in range(30)]
    labels = [("office", "kitchen", "lounge")[i % 3] for i in range(30)]
    ref = PlaceClassifier(make_dictionary("objects")).fit(bags, labels)
    tests = [random_bag(rng, n) for n in (0, 1, 2, 6)]
    want = ref.nb.joint_log_likelihood(make_dictionary("objects").matrix(tests))
    for kind in ("objects", "pairs", "regular_pairs", "colour_pairs"):
        m = ObjectAttributeNB(make_dictionary(kind), attribute_weight=0.0).fit(bags, labels)
        np.testing.assert_allclose(m.joint_log_likelihood(tests), want, atol=1e-12)
    # with attributes the scores change (the weight is used)
    m = ObjectAttributeNB(make_dictionary("pairs"), attribute_weight=0.5).fit(bags, labels)
    assert np.abs(m.joint_log_likelihood(tests[1:]) - want[1:]).max() > 1e-3


def test_a_map_object_counts_once_with_the_mean_evidence_of_its_views():
    # soft evidence is linear in p: one object with the mean OAD of n views scores the mean of the n views' scores
    rng = np.random.default_rng(2)
    bags = [random_bag(rng, 3, ("chair", "sofa"), ATTRS) for _ in range(20)]
    labels = [("office", "lounge")[i % 2] for i in range(20)]
    m = ObjectAttributeNB(make_dictionary("pairs", classes=("chair", "sofa"), mode="expected"), 0.3).fit(bags, labels)
    views = rng.random((7, len(ATTRS)))
    one = m.joint_log_likelihood([PlaceBag(("chair",), views.mean(axis=0, keepdims=True), ATTRS)])[0]
    each = m.joint_log_likelihood([PlaceBag(("chair",), v[None], ATTRS) for v in views])
    np.testing.assert_allclose(one, each.mean(axis=0), rtol=1e-12)
    # thresholded evidence (mode="binary") is not linear: the thresholded mean is not the mean of the thresholds
    m.dictionary = make_dictionary("pairs", classes=("chair", "sofa"), mode="binary")
    one = m.joint_log_likelihood([PlaceBag(("chair",), views.mean(axis=0, keepdims=True), ATTRS)])[0]
    each = m.joint_log_likelihood([PlaceBag(("chair",), v[None], ATTRS) for v in views])
    assert np.abs(one - each.mean(axis=0)).max() > 1e-3
    # the multinomial pair bag counts a chair once per present attribute: its class word weight varies with them
    d = make_dictionary("pairs", classes=("chair", "sofa"))
    lo, hi = np.full((1, len(ATTRS)), 0.1), np.full((1, len(ATTRS)), 0.9)
    assert d.counts(PlaceBag(("chair",), lo, ATTRS)).sum() == 0
    assert d.counts(PlaceBag(("chair",), hi, ATTRS)).sum() == len(ATTRS)


def test_a_stairway_without_oad_keeps_its_class_term_in_pair_dictionaries():
    attrs = ("wood",)
    d = make_dictionary("pairs", classes=("chair", "stairway"), regular=attrs, colour=())
    train = [PlaceBag(("stairway",), np.full((1, 1), np.nan), attrs), PlaceBag(("chair",), np.array([[0.5]]), attrs),
             PlaceBag(("chair",), np.array([[0.5]]), attrs)]
    labels = ["stairwell", "office", "office"]
    stair = PlaceBag(("stairway",), np.full((1, 1), np.nan), attrs)
    # the multinomial pair bag of a stairway is empty: it can only say the prior (office)
    assert PlaceClassifier(d).fit(train, labels).predict([stair]) == ["office"]
    assert ObjectAttributeNB(d, 1.0).fit(train, labels).predict([stair]) == ["stairwell"]


def test_attributes_separate_places_that_hold_the_same_objects():
    attrs = ("wood", "metal")
    d = make_dictionary("pairs", classes=("chair",), regular=attrs, colour=(), mode="expected")
    wood, metal = np.array([[0.9, 0.1]]), np.array([[0.1, 0.9]])
    train = [PlaceBag(("chair",), wood, attrs)] * 5 + [PlaceBag(("chair",), metal, attrs)] * 5
    labels = ["dining"] * 5 + ["kitchen"] * 5
    m = ObjectAttributeNB(d, 0.0).fit(train, labels)
    j = m.joint_log_likelihood([PlaceBag(("chair",), metal, attrs)])[0]
    assert j[0] == j[1]  # objects alone cannot tell them apart
    m.attribute_weight = 0.25
    assert m.predict([PlaceBag(("chair",), metal, attrs), PlaceBag(("chair",), wood, attrs)]) == ["kitchen", "dining"]
    # theta is shrunk towards the class mean over places (beta), never 0 or 1
    th = m.theta
    assert th.shape == (2, 1, 2) and np.all((th > 0) & (th < 1))
    np.testing.assert_allclose(th[0, 0, 0], (4.5 + 2.0 * (5.0 + 1) / (10 + 2)) / (5 + 2.0))


def test_object_attribute_nb_refuses_bad_input():
    d = make_dictionary("pairs", classes=("chair",), regular=("wood",), colour=())
    for bad in ({"attribute_weight": -1.0}, {"attribute_weight": float("nan")}, {"alpha": 0.0}, {"beta": 0.0}):
        with pytest.raises(InputError):
            ObjectAttributeNB(d, **bad)
    m = ObjectAttributeNB(d)
    with pytest.raises(InputError, match="not fitted"):
        m.predict([PlaceBag.empty(("wood",))])
    with pytest.raises(InputError, match="one label per bag"):
        m.fit([PlaceBag.empty(("wood",))], ["a", "b"])
    with pytest.raises(InputError, match="not in places"):
        m.fit([PlaceBag.empty(("wood",))], ["a"], places=("b",))
    m.fit([PlaceBag(("chair",), np.array([[0.2]]), ("wood",))], ["a"])
    with pytest.raises(InputError, match="sofa"):
        m.predict([PlaceBag(("sofa",), np.array([[0.2]]), ("wood",))])
    with pytest.raises(InputError, match="lacks attribute"):
        m.predict([PlaceBag(("chair",), np.array([[0.2]]), ("metal",))])


# ---------------------------------------------------------------------------------------------- the benchmark's choice


def _bench():
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_places.py"
    spec = importlib.util.spec_from_file_location("bench_places_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _rooms(rng, n_per_place=3):
    """Synthetic rooms: offices hold metal chairs, dining rooms wooden chairs (objects alone cannot tell them)."""
    attrs = ATTRS
    wood, metal = attrs.index("wood"), attrs.index("metal")
    rooms = []
    for place, hot in (("office", metal), ("diningroom", wood)):
        for _ in range(n_per_place):
            def obj(n):
                p = rng.random((n, len(attrs))) * 0.3
                p[:, hot] = 0.7 + 0.3 * rng.random(n)
                return p
            images = [PlaceBag(("chair",) * 2, obj(2), attrs) for _ in range(4)]
            rooms.append(RoomObservations(place, images, ("chair", "chair"), obj(2), np.array([8, 8]),
                                          np.array([True, True]), attrs))
    return rooms


def test_bench_leave_one_room_out_oa_equals_refitting_with_each_weight():
    bench = _bench()
    rng = np.random.default_rng(4)
    rooms = _rooms(rng)
    places = ["office", "diningroom"]
    cv = bench.leave_one_room_out_oa(rooms, places, 2, False, weights=(0.0, 0.25, 1.0))
    assert set(cv["objects"]) == {0.0} and set(cv["pairs"]) == {0.0, 0.25, 1.0}
    assert set(cv["attributes"]) == {0.25, 1.0}  # without objects, w = 0 would be the prior alone
    for w in (0.25, 1.0):  # the linear-in-w shortcut equals fitting with that weight, room by room
        pred, ll = [], []
        for k, o in enumerate(rooms):
            rest = rooms[:k] + rooms[k + 1:]
            bags = [b for r in rest for b in r.images]
            labels = [r.place for r in rest for _ in r.images]
            m = ObjectAttributeNB(make_dictionary("pairs", mode="expected"), w).fit(bags, labels, places)
            pred.append(m.predict_index([o.map_bag(2, False)])[0])
            ll.append(m.predict_log_proba([o.map_bag(2, False)])[0, places.index(o.place)])
        y = [places.index(o.place) for o in rooms]
        assert cv["pairs"][w][0].avg_precision == pytest.approx(score_predictions(y, pred, 2).avg_precision)
        assert cv["pairs"][w][1] == pytest.approx(np.mean(ll))
    # chairs in both places: objects only is at chance, the attributes separate them
    assert cv["pairs"][0.0][0].accuracy <= 0.5 and cv["pairs"][1.0][0].accuracy == 1.0


def test_bench_choose_oa_takes_the_weight_and_dictionary_of_best_loro_precision():
    bench = _bench()

    def sc(ap):
        return PlaceScores(np.array([ap, ap]), np.array([0.5, 0.5]), 0.5)

    cv = {"objects": {0.0: (sc(0.5), -1.0)},
          "attributes": {0.25: (sc(0.3), -1.5), 1.0: (sc(0.4), -1.6)},
          "regular": {0.25: (sc(0.2), -1.5)}, "colour": {0.25: (sc(0.2), -1.5)},
          "pairs": {0.0: (sc(0.5), -1.0), 0.25: (sc(0.6), -0.9), 1.0: (sc(0.6), -0.8)},
          "regular_pairs": {0.0: (sc(0.5), -1.0), 0.5: (sc(0.55), -0.7)},
          "colour_pairs": {0.0: (sc(0.5), -1.0), 0.5: (sc(0.45), -0.9)}}
    w, best = bench.choose_oa(cv)
    assert w["attributes"] == 1.0 and w["pairs"] == 1.0  # pairs: equal AP, the higher log posterior wins
    assert w["colour_pairs"] == 0.0 and w["objects"] == 0.0
    assert best == "pairs"
    cv["pairs"][1.0] = (sc(0.6), -0.9)
    assert bench.choose_oa(cv)[0]["pairs"] == 0.25  # a full tie: the smaller weight


def test_object_attribute_nb_fits_attributes_on_other_bags_each_object_once():
    rng = np.random.default_rng(9)
    places = ("office", "lounge")
    images = [random_bag(rng, 3) for _ in range(10)]
    labels = [places[i % 2] for i in range(10)]
    maps = [random_bag(rng, 2) for _ in range(4)]
    map_labels = ["office", "lounge", "lounge", "office"]
    d = make_dictionary("pairs", mode="expected")
    both = ObjectAttributeNB(d, 0.5).fit(images, labels, places, maps, map_labels)
    on_images = ObjectAttributeNB(d, 0.5).fit(images, labels, places)
    on_maps = ObjectAttributeNB(d, 0.5).fit(maps, map_labels, places)
    # prior and class term from the images, attribute evidence from the maps
    np.testing.assert_array_equal(both.class_count, on_images.class_count)
    np.testing.assert_array_equal(both.object_count, on_images.object_count)
    np.testing.assert_array_equal(both.attr_sum, on_maps.attr_sum)
    np.testing.assert_array_equal(both.attr_n, on_maps.attr_n)
    assert both.attr_n.sum() == 8 and on_images.attr_n.sum() == 30
    assert not np.allclose(both.theta, on_images.theta)
    with pytest.raises(InputError, match="attribute_labels"):
        ObjectAttributeNB(d).fit(images, labels, places, maps, map_labels[:3])
    with pytest.raises(InputError, match="not in places"):
        ObjectAttributeNB(d).fit(images, labels, places, maps, ["office", "attic", "lounge", "office"])


def test_bench_leave_one_room_out_oa_with_attributes_from_the_maps():
    bench = _bench()
    rooms = _rooms(np.random.default_rng(6))
    places = ["office", "diningroom"]
    cv = bench.leave_one_room_out_oa(rooms, places, 2, False, weights=(0.5,), attr_source="maps")
    pred = []
    for k, o in enumerate(rooms):
        rest = rooms[:k] + rooms[k + 1:]
        m = ObjectAttributeNB(make_dictionary("regular_pairs", mode="expected"), 0.5).fit(
            [b for r in rest for b in r.images], [r.place for r in rest for _ in r.images], places,
            [r.map_bag(2, False) for r in rest], [r.place for r in rest])
        pred.append(m.predict_index([o.map_bag(2, False)])[0])
    y = [places.index(o.place) for o in rooms]
    assert cv["regular_pairs"][0.5][0].accuracy == pytest.approx(score_predictions(y, pred, 2).accuracy)
    assert cv["regular_pairs"][0.5][0].accuracy == 1.0


def test_object_attribute_nb_round_trips_through_npz_and_yaml(tmp_path):
    rng = np.random.default_rng(13)
    bags = [random_bag(rng, int(rng.integers(0, 4))) for _ in range(15)]
    labels = [("office", "kitchen", "lounge")[i % 3] for i in range(15)]
    maps = [random_bag(rng, 3) for _ in range(3)]
    tests = [random_bag(rng, n) for n in (0, 1, 4)]
    for kind in ("regular_pairs", "colour"):
        m = ObjectAttributeNB(make_dictionary(kind, mode="expected"), 0.4, alpha=0.5, beta=3.0)
        m.fit(bags, labels, None, maps, ["office", "kitchen", "lounge"])
        npz, yml = m.save(tmp_path / kind)
        assert npz.name == f"{kind}.npz" and yml.name == f"{kind}.yaml"
        back = ObjectAttributeNB.load(tmp_path / f"{kind}.yaml")
        assert back.places == m.places and back.dictionary == m.dictionary
        assert (back.attribute_weight, back.alpha, back.beta) == (0.4, 0.5, 3.0)
        np.testing.assert_array_equal(back.joint_log_likelihood(tests), m.joint_log_likelihood(tests))
    # not an OA model, a wrong shape, a missing file: ModelFileError naming the file
    PlaceClassifier(make_dictionary("objects")).fit(bags, labels).save(tmp_path / "bow")
    with pytest.raises(ModelFileError, match="bow.yaml"):
        ObjectAttributeNB.load(tmp_path / "bow")
    with np.load(tmp_path / "colour.npz") as z:
        arrays = dict(z)
    arrays["attr_sum"] = arrays["attr_sum"][:, :, :3]
    np.savez(tmp_path / "colour.npz", **arrays)
    with pytest.raises(ModelFileError, match="colour.npz"):
        ObjectAttributeNB.load(tmp_path / "colour")
    with pytest.raises(ModelFileError, match="missing"):
        ObjectAttributeNB.load(tmp_path / "nothing")
    with pytest.raises(InputError, match="not fitted"):
        ObjectAttributeNB(make_dictionary("objects")).save(tmp_path / "x")
