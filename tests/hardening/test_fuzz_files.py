"""Fuzzed model files, maps and configs: mutations of valid files raise the project's one-line
errors (InputError and its subclasses) and nothing else (issue 10).

Each property starts from a *valid* file written by the project itself, so that the mutations
reach deep into the loaders instead of failing at the first byte.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aom_torch.core.errors import InputError

# CI runs a few dozen cases per property; AOM_FUZZ_EXAMPLES=1000 for a long hunt.
EXAMPLES = int(os.environ.get("AOM_FUZZ_EXAMPLES", "25"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                             HealthCheck.function_scoped_fixture])

# JSON-ish values a hostile or broken file may put anywhere.
LEAF = st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=True, allow_infinity=True),
                 st.text(max_size=8), st.sampled_from(["../../etc/passwd", "/etc/passwd", "chair", "stairway", "nan"]))
VALUE = st.recursive(LEAF, lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(st.text(max_size=6), c,
                                                                                            max_size=4)), max_leaves=8)


BYTE_OPS = st.lists(st.tuples(st.integers(0, 3), st.integers(0, 2**31), st.integers(0, 255)), min_size=1, max_size=6)


def _paths(d):
    """Every (path, key) position of a nested dict/list, for structural mutations."""
    out = []

    def walk(x, path):
        out.append(path)
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, path + (k,))
        elif isinstance(x, list):
            for i, v in enumerate(x[:6]):
                walk(v, path + (i,))
    walk(d, ())
    return out


def _set(d, path, value, delete=False):
    if not path:
        return value
    x = d
    for k in path[:-1]:
        x = x[k]
    if delete and isinstance(x, dict):
        del x[path[-1]]
    elif delete and isinstance(x, list):
        x.pop(path[-1])
    else:
        x[path[-1]] = value
    return d


STRUCT_OPS = st.lists(st.tuples(st.integers(0, 10**6), st.booleans(), VALUE), min_size=1, max_size=3)


def _mutate_tree(doc, ops):
    import copy
    doc = copy.deepcopy(doc)
    for pick, delete, value in ops:
        paths = _paths(doc)
        path = paths[pick % len(paths)]
        if not path and delete:
            continue
        doc = _set(doc, path, value, delete=delete)
    return doc


def only_input_errors(fn, *args):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fn(*args)
        except InputError as exc:
            msg = str(exc)
            assert "\n" not in msg, msg
            return msg
    return None


# ---------------------------------------------------------------- model files
@pytest.fixture(scope="module")
def attribute_model_dir(tmp_path_factory):
    from aom_torch.attributes.model import default_model_dir
    d = tmp_path_factory.mktemp("attr") / "model"
    shutil.copytree(default_model_dir(), d)
    return d


@SETTINGS
@given(ops=STRUCT_OPS)
def test_attribute_model_yaml_mutations(attribute_model_dir, ops):
    from aom_torch.attributes.model import META_FILE, AttributeModel
    meta = yaml.safe_load((attribute_model_dir / META_FILE).read_text())
    with tempfile.TemporaryDirectory() as t:
        d = Path(t) / "m"
        shutil.copytree(attribute_model_dir, d)
        (d / META_FILE).write_text(yaml.safe_dump(_mutate_tree(meta, ops)))
        only_input_errors(AttributeModel.load, d)


@SETTINGS
@given(ops=BYTE_OPS)
def test_attribute_model_tensor_bytes_mutations(attribute_model_dir, ops, mutate_bytes):
    from aom_torch.attributes.model import TENSORS_FILE, AttributeModel
    raw = (attribute_model_dir / TENSORS_FILE).read_bytes()
    with tempfile.TemporaryDirectory() as t:
        d = Path(t) / "m"
        shutil.copytree(attribute_model_dir, d)
        (d / TENSORS_FILE).write_bytes(mutate_bytes(raw, ops))
        only_input_errors(AttributeModel.load, d)


@SETTINGS
@given(ops=BYTE_OPS)
def test_attribute_model_header_mutations(attribute_model_dir, ops, mutate_bytes):
    """safetensors keeps a JSON header in front: mutate only there (dtype, shape, offsets)."""
    from aom_torch.attributes.model import TENSORS_FILE, AttributeModel
    raw = (attribute_model_dir / TENSORS_FILE).read_bytes()
    n = int.from_bytes(raw[:8], "little")
    header = mutate_bytes(raw[8:8 + n], ops)
    with tempfile.TemporaryDirectory() as t:
        d = Path(t) / "m"
        shutil.copytree(attribute_model_dir, d)
        (d / TENSORS_FILE).write_bytes(len(header).to_bytes(8, "little") + header + raw[8 + n:])
        only_input_errors(AttributeModel.load, d)


@pytest.fixture(scope="module")
def osh_files(tmp_path_factory):
    from aom_torch.segmentation.osh import DEFAULT_OSH_PATH
    d = tmp_path_factory.mktemp("osh")
    shutil.copy(DEFAULT_OSH_PATH, d / "osh.npz")
    shutil.copy(DEFAULT_OSH_PATH.with_suffix(".yaml"), d / "osh.yaml")
    return d


@SETTINGS
@given(ops=STRUCT_OPS)
def test_osh_yaml_mutations(osh_files, ops):
    from aom_torch.segmentation.osh import load_osh
    meta = yaml.safe_load((osh_files / "osh.yaml").read_text())
    with tempfile.TemporaryDirectory() as t:
        shutil.copy(osh_files / "osh.npz", Path(t) / "osh.npz")
        (Path(t) / "osh.yaml").write_text(yaml.safe_dump(_mutate_tree(meta, ops)))
        only_input_errors(load_osh, Path(t) / "osh.npz")


@SETTINGS
@given(ops=BYTE_OPS)
def test_osh_npz_byte_mutations(osh_files, ops, mutate_bytes):
    from aom_torch.segmentation.osh import load_osh
    raw = (osh_files / "osh.npz").read_bytes()
    with tempfile.TemporaryDirectory() as t:
        (Path(t) / "osh.npz").write_bytes(mutate_bytes(raw, ops))
        shutil.copy(osh_files / "osh.yaml", Path(t) / "osh.yaml")
        only_input_errors(load_osh, Path(t) / "osh.npz")


@SETTINGS
@given(arrays=st.dictionaries(st.sampled_from(["counts", "index", "values", "nodepth", "fg", "bg", "x"]),
                              st.tuples(st.sampled_from(["f4", "f2", "i8", "u1", "U3", "O"]),
                                        st.lists(st.integers(0, 5), max_size=3)), max_size=4))
def test_osh_npz_with_arrays_of_wrong_kind(osh_files, arrays):
    """An npz holding other arrays (object arrays included: they need pickle, which is refused)."""
    from aom_torch.segmentation.osh import load_osh
    with tempfile.TemporaryDirectory() as t:
        data = {}
        for k, (dt, shape) in arrays.items():
            if dt == "O":
                data[k] = np.array([{"a": 1}, None], dtype=object)
            else:
                data[k] = np.zeros(shape, dtype=dt)
        np.savez(Path(t) / "osh.npz", **data)
        shutil.copy(osh_files / "osh.yaml", Path(t) / "osh.yaml")
        only_input_errors(load_osh, Path(t) / "osh.npz")


# ---------------------------------------------------------------- configs
@SETTINGS
@given(ops=STRUCT_OPS)
def test_config_mutations(ops):
    from aom_torch.config import default_yaml, load_config
    doc = yaml.safe_load(default_yaml())
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "c.yaml"
        p.write_text(yaml.safe_dump(_mutate_tree(doc, ops)))
        only_input_errors(load_config, p)


@SETTINGS
@given(ops=BYTE_OPS)
def test_config_byte_mutations(ops, mutate_bytes):
    from aom_torch.config import default_yaml, load_config
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "c.yaml"
        p.write_bytes(mutate_bytes(default_yaml().encode(), ops))
        only_input_errors(load_config, p)


# ---------------------------------------------------------------- maps
@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    """A map with a chair (points) and a stairway, saved as map.json and map.db."""
    from aom_torch.mapping.objects import AttributedObjectMap, Box3D
    from aom_torch.mapping.store import MapStore
    d = tmp_path_factory.mktemp("map")
    amap = AttributedObjectMap(attribute_names=("wood", "metal"))
    chair = amap.new_object("chair")
    rng = np.random.default_rng(0)
    chair.model.points = rng.random((50, 3))
    chair.model.weights = np.ones(50)
    chair.model.box = Box3D.from_points(chair.model.points)
    chair.modeled = True
    chair.number_of_observations = 7
    stair = amap.new_object("stairway")
    stair.model.box = Box3D(np.array([2.0, 0, 0.4]), np.array([1.0, 1.2, 0.8]), yaw=0.3)
    stair.model.parameters = {"step_height": 0.17, "step_depth": 0.28, "num_steps": 5}
    stair.modeled = True
    amap.save_json(d)
    with MapStore(d / "map.db") as store:
        store.save_refit([chair, stair])
    return d


@SETTINGS
@given(ops=STRUCT_OPS)
def test_map_json_mutations(small_map, ops):
    from aom_torch.mapping.objects import AttributedObjectMap
    doc = json.loads((small_map / "map.json").read_text())
    with tempfile.TemporaryDirectory() as t:
        d = Path(t)
        shutil.copytree(small_map / "objects", d / "objects")
        (d / "map.json").write_text(json.dumps(_mutate_tree(doc, ops), allow_nan=True))
        only_input_errors(AttributedObjectMap.load_json, d / "map.json")


@SETTINGS
@given(ops=BYTE_OPS)
def test_map_json_byte_mutations(small_map, ops, mutate_bytes):
    from aom_torch.mapping.objects import AttributedObjectMap
    with tempfile.TemporaryDirectory() as t:
        d = Path(t)
        shutil.copytree(small_map / "objects", d / "objects")
        (d / "map.json").write_bytes(mutate_bytes((small_map / "map.json").read_bytes(), ops))
        only_input_errors(AttributedObjectMap.load_json, d / "map.json")


@SETTINGS
@given(ops=BYTE_OPS)
def test_ply_byte_mutations(small_map, ops, mutate_bytes):
    from aom_torch.io.ply import read_ply
    ply = next((small_map / "objects").glob("*.ply"))
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "o.ply"
        p.write_bytes(mutate_bytes(ply.read_bytes(), ops))
        only_input_errors(read_ply, p)


@SETTINGS
@given(ops=BYTE_OPS)
def test_map_db_byte_mutations(small_map, ops, mutate_bytes):
    from aom_torch.mapping.store import MapStore
    raw = (small_map / "map.db").read_bytes()

    def load(p):
        with MapStore(p, readonly=True) as s:
            s.load_map(include_tentative=True)

    def extend(p):  # what `aom map` does with the map.db of an earlier run
        with MapStore(p) as s:
            amap = s.load_map()
            s.save_refit(amap.objects)
    with tempfile.TemporaryDirectory() as t:
        d = Path(t)
        shutil.copytree(small_map / "map.points", d / "map.points")
        (d / "map.db").write_bytes(mutate_bytes(raw, ops))
        only_input_errors(load, d / "map.db")
        only_input_errors(extend, d / "map.db")


SQL_COLUMNS = ["class", "modeled", "number_of_observations", "box_cx", "box_sx", "box_yaw", "points", "num_points",
               "has_weights", "oad_count", "parameters", "uncertainty", "traversable", "revision"]


@SETTINGS
@given(col=st.sampled_from(SQL_COLUMNS), value=st.one_of(LEAF.filter(lambda v: not isinstance(v, int) or
                                                                         abs(v) < 2**63),
                                                          st.binary(max_size=8)))
def test_map_db_row_mutations(small_map, col, value):
    """Rows of a map.db from elsewhere: any column holding anything (SQLite is dynamically typed)."""
    import sqlite3

    from aom_torch.mapping.store import MapStore
    if isinstance(value, bool):
        value = int(value)

    def load(p):
        with MapStore(p, readonly=True) as s:
            s.load_map(include_tentative=True)
    with tempfile.TemporaryDirectory() as t:
        d = Path(t)
        shutil.copytree(small_map / "map.points", d / "map.points")
        shutil.copy(small_map / "map.db", d / "map.db")
        con = sqlite3.connect(d / "map.db")
        try:
            con.execute(f"UPDATE objects SET {col} = ?", (value,))  # column name from the fixed list above
            con.commit()
        except sqlite3.IntegrityError:  # NOT NULL columns: SQLite itself refuses the edit
            return
        finally:
            con.close()
        only_input_errors(load, d / "map.db")


# ---------------------------------------------------------------- images
@SETTINGS
@given(ops=BYTE_OPS)
def test_png_mutations(ops, mutate_bytes):
    import cv2

    from aom_torch.io.images import read_depth, read_rgb
    rng = np.random.default_rng(1)
    ok_rgb, rgb = cv2.imencode(".png", rng.integers(0, 255, (24, 32, 3), dtype=np.uint8))
    ok_d, dep = cv2.imencode(".png", rng.integers(0, 60000, (24, 32), dtype=np.uint16))
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / "a.png"
        p.write_bytes(mutate_bytes(rgb.tobytes(), ops))
        only_input_errors(read_rgb, p)
        p.write_bytes(mutate_bytes(dep.tobytes(), ops))
        only_input_errors(read_depth, p)
