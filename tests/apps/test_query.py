"""Attribute search (aom_torch.apps.query, ``aom query``): parser, probabilistic score, map files, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from aom_torch.apps.query import load_map_any, parse_query, score_objects, search
from aom_torch.attributes.oad import ObjectAttributeDescriptor
from aom_torch.cli.main import main
from aom_torch.config import ATTRIBUTES_TABLE_1_1, COLOUR_ATTRIBUTES
from aom_torch.core.errors import InputError
from aom_torch.mapping.objects import AttributedObjectMap, Box3D

NAMES = tuple(ATTRIBUTES_TABLE_1_1 + COLOUR_ATTRIBUTES)


def _q(p: float, eps: float = 0.01) -> float:
    """The probability an OAD value ``p`` contributes: the noise channel of the module docstring."""
    return eps + (1 - 2 * eps) * p


def _map(specs) -> AttributedObjectMap:
    """``specs``: (class, centre, {attribute: value}) -> a map whose other OAD values are 0.2."""
    amap = AttributedObjectMap(attribute_names=NAMES)
    for cls, centre, attrs in specs:
        o = amap.new_object(cls)
        o.modeled = True
        o.number_of_observations = 12
        o.model.box = Box3D(centre, [0.1, 0.1, 0.3])
        if o.model.oad is not None:
            vals = {n: 0.2 for n in NAMES}
            vals.update(attrs)
            o.model.oad = ObjectAttributeDescriptor.from_dict(vals, 12, NAMES)
    return amap


@pytest.fixture
def bottles() -> AttributedObjectMap:
    return _map([
        ("bottle", [0, 0, 0.8], {"clear": 0.9, "shiny": 0.8, "glass": 0.7, "metal": 0.1}),   # 0: the clear one
        ("bottle", [1, 0, 0.8], {"clear": 0.1, "shiny": 0.7, "metal": 0.9}),                  # 1: a metal can
        ("bottle", [2, 0, 0.8], {"clear": 0.3, "shiny": 0.3, "plastic": 0.8, "red": 0.9}),   # 2: red plastic
        ("chair", [3, 0, 0.4], {"clear": 0.99, "shiny": 0.99, "wood": 0.9}),                 # 3: not a bottle
        ("stairway", [4, 0, 0.5], {}),                                                        # 4: no OAD
    ])


# ------------------------------------------------------------------------------ parsing
@pytest.mark.parametrize("text, cls, labels", [
    ("shiny clear bottle", "bottle", ["shiny", "clear"]),
    ("wooden chair, not metal", "chair", ["wood", "not metal"]),
    ("a non-metallic see-through bottle", "bottle", ["not metal", "clear"]),
    ("sofa without arms", "sofa", ["not furniture_arm"]),
    ("couch with no screen", "sofa", ["not screen"]),
    ("grey 3d boxy tv", "tvmonitor", ["gray", "3d_boxy"]),
    ("dining table with legs", "diningtable", ["furniture_leg"]),
    ("Chairs that are Leather", "chair", ["leather"]),
    ("vertical cylinder", None, ["vertical_cylinder"]),
    ("transparent vertical_cylinder thing", None, ["clear", "vertical_cylinder"]),
    ("stairs", "stairway", []),
    ("not a chair", "chair", []),
])
def test_queries_parse_into_a_class_and_attribute_terms(text, cls, labels):
    q = parse_query(text, NAMES)
    assert q.class_name == cls
    assert [t.label for t in q.terms] == labels


def test_a_negated_class_is_kept_as_negated():
    q = parse_query("not a chair, wooden", NAMES)
    assert (q.class_name, q.class_negated, [t.label for t in q.terms]) == ("chair", True, ["wood"])


def test_an_unknown_word_is_one_error_line_with_close_matches():
    with pytest.raises(InputError, match=r"unknown word 'shinny'; did you mean shiny"):
        parse_query("shinny bottle", NAMES)
    with pytest.raises(InputError, match="unknown word 'zzzq'") as exc:
        parse_query("zzzq", NAMES)
    assert "\n" not in str(exc.value)


def test_lenient_parsing_ignores_unknown_words():
    q = parse_query("shinny clear bottle", NAMES, lenient=True)
    assert q.ignored == ("shinny",) and [t.label for t in q.terms] == ["clear"]


@pytest.mark.parametrize("text, msg", [
    ("bottle chair", "two classes"),
    ("clear not", "negation"),
    ("the a an", "no class and no attribute"),
    ("", "no class and no attribute"),
])
def test_malformed_queries_are_refused(text, msg):
    with pytest.raises(InputError, match=msg):
        parse_query(text, NAMES)


def test_synonyms_only_offer_attributes_of_the_vocabulary():
    with pytest.raises(InputError, match="unknown word 'wooden'"):
        parse_query("wooden chair", ["metal", "clear"])


# ------------------------------------------------------------------------------ scoring
def test_the_clear_shiny_bottle_ranks_first_with_the_product_of_its_probabilities(bottles):
    q = parse_query("shiny clear bottle", NAMES)
    m = score_objects(bottles, q)
    assert [x.object_id for x in m[:3]] == [0, 2, 1]     # 0.8*0.9 > 0.3*0.3 > 0.7*0.1
    # by hand: P(class) = 1 - 0.001, shiny 0.8, clear 0.9 (each through the noise channel)
    assert m[0].joint == pytest.approx(0.999 * _q(0.8) * _q(0.9))
    assert m[0].score == pytest.approx((0.999 * _q(0.8) * _q(0.9)) ** (1 / 3))
    assert m[1].joint == pytest.approx(0.999 * _q(0.3) * _q(0.3))
    assert m[2].joint == pytest.approx(0.999 * _q(0.7) * _q(0.1))
    # the chair is clearer and shinier but not a bottle: 0.001 * q(0.99) * q(0.99)
    chair = next(x for x in m if x.object_id == 3)
    assert chair.joint == pytest.approx(0.001 * _q(0.99) * _q(0.99))
    assert dict(m[0].evidence) == pytest.approx({"bottle": 0.999, "shiny": _q(0.8), "clear": _q(0.9)})
    assert m[0].evidence[0][0] == "shiny"    # worst term first


def test_negation_uses_one_minus_the_oad_value(bottles):
    m = score_objects(bottles, parse_query("shiny bottle, not metal", NAMES))
    assert m[0].object_id == 0
    assert dict(m[0].evidence)["not metal"] == pytest.approx(_q(0.9))
    assert dict(next(x for x in m if x.object_id == 1).evidence)["not metal"] == pytest.approx(_q(0.1))


def test_probabilities_stay_within_eps_and_objects_without_oad_get_one_half(bottles):
    bottles.objects[2].model.oad.values[:] = 0.0
    bottles.objects[1].model.oad.values[:] = 1.0
    q = parse_query("red bottle", NAMES)
    m = {x.object_id: x for x in score_objects(bottles, q, eps=0.05)}
    assert dict(m[2].evidence)["red"] == pytest.approx(0.05)
    assert dict(m[1].evidence)["red"] == pytest.approx(0.95)
    assert dict(m[4].evidence)["red"] == pytest.approx(0.5)
    assert m[4].joint == pytest.approx(0.001 * 0.5)
    neg = {x.object_id: x for x in score_objects(bottles, parse_query("bottle, not red", NAMES), eps=0.05)}
    assert dict(neg[2].evidence)["not red"] == pytest.approx(0.95)
    assert dict(neg[4].evidence)["not red"] == pytest.approx(0.5)


def test_small_oad_differences_are_not_lost_at_the_floor():
    # Both OAD values are far below eps: a clip would tie them and the tie-break (more
    # observations) would put the object with less evidence for the attribute first.
    amap = _map([("bottle", [0, 0, 0.8], {"green": 0.002}), ("bottle", [1, 0, 0.8], {"green": 0.004})])
    amap.objects[0].number_of_observations = 50
    m = score_objects(amap, parse_query("green bottle", NAMES))
    assert [x.object_id for x in m] == [1, 0]
    assert m[0].joint / m[1].joint == pytest.approx(_q(0.004) / _q(0.002))
    neg = score_objects(amap, parse_query("bottle, not green", NAMES))
    assert [x.object_id for x in neg] == [0, 1]


def test_attribute_only_queries_rank_across_classes(bottles):
    m = score_objects(bottles, parse_query("wooden", NAMES))
    assert m[0].object_id == 3 and m[0].class_name == "chair"
    assert m[0].score == pytest.approx(_q(0.9))


def test_ranks_are_dense_and_top_keeps_the_best(bottles):
    m = score_objects(bottles, parse_query("bottle", NAMES), top=2)
    assert [x.rank for x in m] == [1, 2] and len(m) == 2
    full = score_objects(bottles, parse_query("bottle", NAMES))
    assert [x.rank for x in full] == list(range(1, 6))
    assert all(full[i].log_score >= full[i + 1].log_score for i in range(4))


def test_scores_agree_with_a_loop_over_random_maps():
    rng = np.random.default_rng(3)
    for trial in range(20):
        specs = [(str(rng.choice(["bottle", "chair"])), rng.uniform(0, 5, 3),
                  {n: float(rng.uniform(0, 1)) for n in NAMES}) for _ in range(6)]
        amap = _map(specs)
        attrs = rng.choice(NAMES, size=3, replace=False)
        neg = rng.random(3) < 0.4
        text = "chair " + " ".join(("not " if n else "") + a for a, n in zip(attrs, neg))
        m = score_objects(amap, parse_query(text, NAMES))
        for x in m:
            cls, _, vals = specs[x.object_id]
            logp = math.log(0.999 if cls == "chair" else 0.001)
            for a, n in zip(attrs, neg):
                q = 1 - vals[a] if n else vals[a]
                logp += math.log(0.01 + 0.98 * q)
            assert x.log_score == pytest.approx(logp)


def test_an_attribute_the_map_does_not_have_is_refused(bottles):
    q = parse_query("bottle wobbly", list(NAMES) + ["wobbly"])
    with pytest.raises(InputError, match="no attribute wobbly"):
        score_objects(bottles, q)


# ------------------------------------------------------------------------------ maps and CLI
@pytest.fixture
def stored(tmp_path, bottles):
    from aom_torch.mapping.store import MapStore

    out = tmp_path / "run"
    with MapStore(out / "map.db") as store:
        store.set_map_info(frame="world", attribute_names=NAMES)
        store.save_map(bottles)
    bottles.save_json(out)
    return out


def test_map_db_map_json_and_the_folder_give_the_same_ranking(stored, bottles):
    want = [(m.object_id, round(m.score, 9)) for m in search(bottles, "clear shiny bottle")[1]]
    for p in (stored / "map.db", stored / "map.json", stored):
        got = [(m.object_id, round(m.score, 9)) for m in search(p, "clear shiny bottle")[1]]
        assert got == want, p
    assert len(load_map_any(stored / "map.db").objects) == 5


def test_missing_and_bad_map_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="missing"):
        load_map_any(tmp_path / "nope.db")
    with pytest.raises(InputError, match="no map.db or map.json"):
        load_map_any(tmp_path)
    bad = tmp_path / "map.db"
    bad.write_text("not sqlite")
    with pytest.raises(InputError, match="not an SQLite file"):
        load_map_any(bad)


def test_cli_prints_a_ranked_table(stored, capsys):
    assert main(["query", str(stored / "map.db"), "shiny clear bottle", "--top", "3"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "query: bottle & shiny & clear"
    assert out[1].split()[:4] == ["rank", "id", "class", "score"]
    first = out[2].split()
    assert first[:4] == ["1", "0", "bottle", f"{(0.999 * _q(0.8) * _q(0.9)) ** (1 / 3):.3f}"]
    assert f"clear {_q(0.9):.2f}" in out[2] and len(out) == 5


def test_cli_json_is_machine_readable(stored, capsys):
    assert main(["query", str(stored), "bottle not metal", "--json", "--top", "0"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["class"] == "bottle" and doc["terms"] == [{"attribute": "metal", "negated": True, "words": "metal"}]
    assert [r["id"] for r in doc["results"]][:2] == [0, 2] and len(doc["results"]) == 5
    assert doc["results"][0]["box"]["center"] == [0.0, 0.0, 0.8]
    assert doc["results"][0]["evidence"]["not metal"] == pytest.approx(_q(0.9), abs=1e-4)


def test_cli_unknown_word_is_one_line_and_exit_2_or_a_warning_with_lenient(stored, capsys):
    assert main(["query", str(stored), "shinny bottle"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean shiny" in err
    assert main(["query", str(stored), "shinny bottle", "--lenient"]) == 0
    cap = capsys.readouterr()
    assert "ignored unknown word 'shinny'" in cap.err and cap.out.startswith("query: bottle")


def test_cli_vocabulary_lists_the_synonyms(stored, capsys):
    assert main(["query", str(stored), "--vocabulary"]) == 0
    lines = dict(line.split(": ", 1) for line in capsys.readouterr().out.splitlines())
    assert "wooden" in lines["wood"].split(", ") and "transparent" in lines["clear"].split(", ")
    assert "couch" in lines["sofa"].split(", ")


# ------------------------------------------------------------------------------ benchmark
def _bench():
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_query.py"
    spec = importlib.util.spec_from_file_location("bench_query_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod                     # its dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_bench_query_counts_a_tie_at_the_top_as_a_share_of_a_hit():
    bench = _bench()
    # four chairs with the same OAD for the queried attribute: a four-way tie
    amap = _map([("chair", [i, 0, 0.4], {"wool": 0.0001}) for i in range(4)] + [("bottle", [9, 0, 0.8], {})])
    amap.objects[0].number_of_observations = 80        # first in the library's order
    m = score_objects(amap, parse_query("woollen chair", NAMES))
    assert m[0].object_id == 0
    assoc = {0: 10, 1: 11, 2: 12, 3: 12, 4: 13}         # objects 2 and 3: duplicates of target 12
    assert bench.top1_credit(m, assoc, 11) == (pytest.approx(1 / 4), 4)
    assert bench.top1_credit(m, assoc, 12) == (pytest.approx(2 / 4), 4)
    assert bench.top1_credit(m, assoc, 10) == (pytest.approx(1 / 4), 4)
    assert bench.top1_credit(m, assoc, 13) == (0.0, 4)
    # no tie: all or nothing
    amap.objects[1].model.oad = ObjectAttributeDescriptor.from_dict({**{n: 0.2 for n in NAMES}, "wool": 0.3}, 12, NAMES)
    m = score_objects(amap, parse_query("woollen chair", NAMES))
    assert bench.top1_credit(m, assoc, 11) == (1.0, 1)
    assert bench.top1_credit(m, assoc, 10) == (0.0, 1)
    assert bench.top1_credit([], assoc, 10) == (0.0, 0)
