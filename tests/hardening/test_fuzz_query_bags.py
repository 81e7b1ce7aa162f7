"""Fuzzed query texts and ROS bags (issue 10): only the project's one-line errors come out."""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aom_torch.config import load_config
from aom_torch.core.classes import CLASSES
from aom_torch.core.errors import InputError

EXAMPLES = int(os.environ.get("AOM_FUZZ_EXAMPLES", "25"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
ATTRS = tuple(load_config().general.attributes)
WORDS = st.sampled_from(list(ATTRS) + list(CLASSES) + ["not", "no", "non", "without", "and", ",", "-", "wooden",
                                                      "metallic", "glass", "couch", "tv", "very", "NOT", "",
                                                      "not not", "3d", "2D_boxy", "é", "\x00", "'", '"'])
TEXT = st.one_of(st.lists(WORDS, max_size=8).map(" ".join), st.text(max_size=40))


@SETTINGS
@given(text=TEXT, lenient=st.booleans())
def test_query_texts(text, lenient):
    from aom_torch.apps.query import parse_query
    try:
        q = parse_query(text, ATTRS, CLASSES, lenient=lenient)
    except InputError as exc:
        assert "\n" not in str(exc)
        return
    assert q is not None


@pytest.fixture(scope="module")
def bags(fault_seq, tmp_path_factory):
    pytest.importorskip("rosbags")
    from aom_torch.ros.bag_writer import write_tum_bag
    d = tmp_path_factory.mktemp("bags")
    out = {}
    out["ros1"] = write_tum_bag(fault_seq, d / "s.bag", "ros1", max_frames=3)
    m = write_tum_bag(fault_seq, d / "m", "mcap", max_frames=3)
    out["mcap"] = next(m.glob("*.mcap"))
    return out


BYTE_OPS = st.lists(st.tuples(st.integers(0, 3), st.integers(0, 2**31), st.integers(0, 255)), min_size=1, max_size=5)


@SETTINGS
@given(fmt=st.sampled_from(["ros1", "mcap"]), ops=BYTE_OPS)
def test_bag_byte_mutations(bags, mutate_bytes, fmt, ops):
    from aom_torch.io.rosbag import BagSequence
    src = bags[fmt]
    with tempfile.TemporaryDirectory() as t:
        p = Path(t) / src.name
        p.write_bytes(mutate_bytes(src.read_bytes(), ops))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                seq = BagSequence(p)
                for i in range(len(seq)):
                    seq[i]
            except InputError as exc:
                assert "\n" not in str(exc)
