"""Per-attribute OAD calibration of the attribute search (aom_torch.apps.query_calibration, ``--calibration``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aom_torch.apps.query import parse_query, score_objects, search
from aom_torch.apps.query_calibration import FORMAT, Calibration, fit_platt, load_calibration
from aom_torch.attributes.oad import ObjectAttributeDescriptor
from aom_torch.cli.main import main
from aom_torch.config import ATTRIBUTES_TABLE_1_1, COLOUR_ATTRIBUTES
from aom_torch.core.errors import InputError
from aom_torch.mapping.objects import AttributedObjectMap, Box3D

NAMES = tuple(ATTRIBUTES_TABLE_1_1 + COLOUR_ATTRIBUTES)
SHIPPED = Path(__file__).resolve().parents[2] / "aom_torch" / "apps" / "query_calibration_sim.yaml"


def _random_map(rng, n=8) -> AttributedObjectMap:
    amap = AttributedObjectMap(attribute_names=NAMES)
    for i in range(n):
        o = amap.new_object(str(rng.choice(["bottle", "chair"])))
        o.modeled = True
        o.number_of_observations = 10
        o.model.box = Box3D(rng.uniform(0, 5, 3), [0.1, 0.1, 0.3])
        vals = {a: float(v) for a, v in zip(NAMES, rng.uniform(0, 1, len(NAMES)) ** 2)}
        o.model.oad = ObjectAttributeDescriptor.from_dict(vals, 10, NAMES)
    return amap


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# ------------------------------------------------------------------------------ the map itself
def test_fitted_calibration_is_strictly_increasing_on_every_attribute():
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.uniform(0, 1, 60), [1e-4, 0.9999]])
    cases = {
        "informative": (rng.uniform(0, 1, q.size) < q).astype(float),
        "over-confident": (rng.uniform(0, 1, q.size) < 0.3 + 0.4 * q).astype(float),
        "backwards": (rng.uniform(0, 1, q.size) < 1 - q).astype(float),   # alpha held at min_alpha
        "all negative": np.zeros(q.size),
    }
    grid = np.linspace(0, 1, 401)
    for name, y in cases.items():
        a, b = fit_platt(q, y, prior=1.0)
        assert a > 0, name
        vals = [Calibration({"x": (a, b)})("x", g) for g in grid]
        assert np.all(np.diff(vals) > 0), name
        assert all(0 < v < 1 for v in vals), name
    a, _ = fit_platt(q, cases["backwards"], prior=1.0, min_alpha=0.05)
    assert a == pytest.approx(0.05)
    a, _ = fit_platt(q, cases["over-confident"], prior=1.0)
    assert a < 1          # an attribute whose OAD over-states it is flattened


def test_fit_recovers_known_parameters_and_a_strong_prior_keeps_the_identity():
    rng = np.random.default_rng(1)
    q = rng.uniform(0.001, 0.999, 20000)
    x = np.log(q / (1 - q))
    y = (rng.uniform(0, 1, q.size) < 1 / (1 + np.exp(-(0.5 * x - 1.0)))).astype(float)
    a, b = fit_platt(q, y, prior=1e-3)
    assert a == pytest.approx(0.5, abs=0.05) and b == pytest.approx(-1.0, abs=0.08)
    a, b = fit_platt(q[:30], y[:30], prior=1e6)
    assert a == pytest.approx(1.0, abs=1e-3) and b == pytest.approx(0.0, abs=1e-3)


def test_identity_calibration_gives_the_old_ranking_exactly(tmp_path):
    rng = np.random.default_rng(2)
    ident = Calibration({a: (1.0, 0.0) for a in NAMES})
    path = tmp_path / "ident.yaml"
    ident.to_yaml(path)
    for _ in range(15):
        amap = _random_map(rng)
        attrs = rng.choice(NAMES, size=3, replace=False)
        text = "chair " + " ".join(("not " if rng.random() < 0.4 else "") + a for a in attrs)
        q = parse_query(text, NAMES)
        old = [(m.object_id, m.log_score) for m in score_objects(amap, q)]
        assert [(m.object_id, m.log_score) for m in score_objects(amap, q, calibration=ident)] == old
        assert [(m.object_id, m.log_score) for m in score_objects(amap, q, calibration=path)] == old


def test_a_calibration_changes_the_terms_as_documented():
    rng = np.random.default_rng(4)
    amap = _random_map(rng, 5)
    cal = Calibration({"metal": (0.5, -1.0)})
    q = parse_query("chair, not metal, wooden", NAMES)
    for m in score_objects(amap, q, calibration=cal):
        o = amap.objects[m.object_id]
        p = o.model.oad.as_dict()
        pm = 1 / (1 + math.exp(-(0.5 * math.log(p["metal"] / (1 - p["metal"])) - 1.0)))
        want = math.log(0.999 if o.class_name == "chair" else 0.001) + math.log(0.01 + 0.98 * (1 - pm)) \
            + math.log(0.01 + 0.98 * p["wood"])          # wood is not in the file: unchanged
        assert m.log_score == pytest.approx(want)


# ------------------------------------------------------------------------------ files
@pytest.mark.parametrize("text, msg", [
    ("format: [unclosed\n", "not valid YAML"),
    ("just a string\n", "not a query calibration file"),
    (f"format: {FORMAT}\nmethod: isotonic\nattributes: {{}}\n", "unknown calibration method"),
    (f"format: {FORMAT}\n", "no 'attributes' mapping"),
    (f"format: {FORMAT}\nattributes:\n  metal: {{alpha: 1.0}}\n", "attribute 'metal': needs numbers"),
    (f"format: {FORMAT}\nattributes:\n  metal: {{alpha: -0.5, beta: 0}}\n", "alpha must be a finite number > 0"),
    (f"format: {FORMAT}\nattributes:\n  metal: {{alpha: .nan, beta: 0}}\n", "alpha must be a finite number > 0"),
])
def test_a_bad_calibration_file_is_one_line_naming_the_file(tmp_path, text, msg):
    p = _write(tmp_path / "cal.yaml", text)
    with pytest.raises(InputError, match=msg) as e:
        load_calibration(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_a_missing_calibration_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="calibration file is missing"):
        load_calibration(tmp_path / "nope.yaml")


def test_a_written_calibration_reads_back(tmp_path):
    cal = Calibration({"metal": (0.7, -0.2), "wood": (1.3, 0.4)}, {"fitted_on": ["office:12"]})
    cal.to_yaml(tmp_path / "c.yaml", {"metal": {"n": 5, "positives": 2}})
    back = load_calibration(tmp_path / "c.yaml")
    assert back.params == {"metal": (0.7, -0.2), "wood": (1.3, 0.4)}
    assert back.meta["fitted_on"] == ["office:12"]


@pytest.mark.skipif(not SHIPPED.is_file(), reason="no shipped calibration")
def test_the_shipped_calibration_loads_and_is_monotone():
    cal = load_calibration(SHIPPED)
    assert set(cal.params) == set(NAMES)
    grid = np.linspace(0, 1, 101)
    for a in NAMES:
        assert np.all(np.diff([cal(a, g) for g in grid]) > 0), a
    assert not {"default:0", "diningroom:1", "kitchen:3", "office:2"} & set(cal.meta["fitted_on"])


# ------------------------------------------------------------------------------ CLI
def test_cli_calibration_flag_and_its_bad_file_error(tmp_path, capsys):
    from aom_torch.mapping.store import MapStore

    amap = _random_map(np.random.default_rng(5), 4)
    out = tmp_path / "run"
    with MapStore(out / "map.db") as store:
        store.set_map_info(frame="world", attribute_names=NAMES)
        store.save_map(amap)
    cal = tmp_path / "cal.yaml"
    Calibration({"metal": (0.5, -1.0)}).to_yaml(cal)
    assert main(["query", str(out), "chair metal", "--json", "--calibration", str(cal)]) == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    want = [m.object_id for m in search(out, "chair metal", top=10, calibration=cal)[1]]
    assert [r["id"] for r in doc["results"]] == want
    bad = _write(tmp_path / "bad.yaml", "format: nope\n")
    assert main(["query", str(out), "chair metal", "--calibration", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err and "not a query calibration file" in err
